#pragma once
// comand's live view (docs/viewer.md): an HTTP + WebSocket server (Boost.Beast) on its own thread
// that serves the web page (web/) and speaks the Foxglove WebSocket protocol with JSON messages.
//
// Thread contract: everything runs on the server's one thread (start() launches it, stop() joins
// it). It reads the RT side only through Runtime::live_record() and Runtime::status() (lock-free
// buffers the RT thread never waits on; daemon/web/viewer_source.hpp) and sends requests through the same RequestHandler as the
// control socket (same parsing, validation and mailbox). A client that does not read its socket
// gets frames dropped (counted), never queued without bound: a stalled browser costs the RT loop
// nothing and the server a bounded amount of memory.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "daemon/control_protocol.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/runtime.hpp"
#include "daemon/web/viewer_source.hpp"

namespace comand::daemon::web {

struct ViewerStats {
  std::uint64_t clients = 0;          // open WebSocket sessions
  std::uint64_t sessions_total = 0;   // WebSocket sessions accepted since start
  std::uint64_t frames_sent = 0;      // state/transform/scene frames handed to a socket
  std::uint64_t frames_dropped = 0;   // not sent because the client had not read the last ones
  std::uint64_t http_requests = 0;
  std::uint64_t unauthorized = 0;     // requests refused for a missing or wrong token
  std::uint64_t requests = 0;         // service calls (commands) handled
};

class ViewerServer {
 public:
  // Binds and listens (throws std::runtime_error naming the address and port on failure); nothing
  // runs until start(). `handler` answers the service calls (the control socket's handler).
  ViewerServer(const ViewerConfig& config, Runtime& runtime, RequestHandler handler);
  // The same for any source (coman-view: a ReplaySource). Requests the source answers itself
  // (ViewerSource::local_request) do not reach `handler`.
  ViewerServer(const ViewerConfig& config, std::shared_ptr<ViewerSource> source, RequestHandler handler);
  ~ViewerServer();  // stop()
  ViewerServer(const ViewerServer&) = delete;
  ViewerServer& operator=(const ViewerServer&) = delete;

  void start();
  void stop();  // idempotent

  [[nodiscard]] std::uint16_t port() const noexcept { return port_; }  // the bound port
  [[nodiscard]] ViewerStats stats() const noexcept;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
  std::uint16_t port_ = 0;
  std::thread thread_;
  bool started_ = false;
};

// Commands a read-only viewer may send: status, gains_list, gains_get, bus, and estop (an observer
// can always stop the robot).
[[nodiscard]] bool read_only_allowed(const std::string& cmd) noexcept;

}  // namespace comand::daemon::web
