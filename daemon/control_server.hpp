#pragma once
// The control socket's server: a Unix stream socket speaking the protocol of control_protocol.hpp,
// served by one thread with poll() and non-blocking I/O, so a slow or stuck client never blocks the
// others. Peers are checked with SO_PEERCRED on accept (peer_allowed()). The request handler runs
// on the server thread, never the RT thread. Not real-time code.

#include <sys/types.h>

#include <atomic>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <span>
#include <thread>
#include <vector>

#include "daemon/control_protocol.hpp"

namespace comand::daemon {

struct ControlServerOptions {
  std::filesystem::path socket_path;
  mode_t mode = 0660;          // permission bits of the socket file
  std::optional<gid_t> group;  // chown the socket to this group; else as created
  std::size_t max_request_bytes =
      std::size_t{64} * 1024;  // a longer line is answered too_large and closed
  int max_clients = 16;        // more connections are refused (code internal)
};

// Whether a peer may use the socket: its uid is root or `self`, or `group` is set and equals the
// peer's primary gid or one of `peer_groups` (its supplementary groups).
[[nodiscard]] bool peer_allowed(const PeerCredentials& peer, uid_t self, std::optional<gid_t> group,
                                std::span<const gid_t> peer_groups);

// The supplementary groups of a process from /proc/<pid>/status ("Groups:"); empty when the file
// cannot be read (the process is gone).
std::vector<gid_t> read_supplementary_groups(pid_t pid);

class ControlServer {
 public:
  ControlServer(ControlServerOptions options, RequestHandler handler);
  ~ControlServer();
  ControlServer(const ControlServer&) = delete;
  ControlServer& operator=(const ControlServer&) = delete;

  // Creates the socket and starts the server thread. Creates a missing parent directory (0750),
  // replaces a stale socket file nobody listens on, sets mode and group. Throws std::runtime_error
  // naming the path and the reason: "socket X is in use by another process", a path that exists and
  // is not a socket, a path too long, chown/chmod/bind failures. Nothing is left behind on failure.
  void start();
  // Wakes the server thread, closes every client and unlinks the socket file. Idempotent. Must not
  // be called from the handler (throws std::logic_error).
  void stop();

  [[nodiscard]] bool running() const noexcept { return thread_.joinable(); }
  [[nodiscard]] const std::filesystem::path& socket_path() const noexcept {
    return options_.socket_path;
  }
  // Connections accepted since start() (refused peers included); for tests and status.
  [[nodiscard]] std::size_t connections_accepted() const noexcept { return accepted_.load(); }
  // Peers refused by the permission check since start().
  [[nodiscard]] std::size_t connections_refused() const noexcept { return refused_.load(); }

 private:
  struct Client;
  void run();
  void accept_clients(std::vector<Client>& clients);
  void read_client(Client& c);
  void write_client(Client& c);
  void cleanup_socket() noexcept;

  ControlServerOptions options_;
  RequestHandler handler_;
  std::optional<gid_t> effective_group_;  // the group peer_allowed() checks against
  int listen_fd_ = -1;
  int wake_fd_ = -1;  // eventfd: stop() writes, the poll loop wakes
  dev_t socket_dev_ = 0;
  ino_t socket_ino_ = 0;  // unlink only the file we created
  std::thread thread_;
  std::atomic<std::size_t> accepted_{0};
  std::atomic<std::size_t> refused_{0};
};

}  // namespace comand::daemon
