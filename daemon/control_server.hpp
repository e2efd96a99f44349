#pragma once
// The control socket's server: a Unix stream socket speaking the protocol of control_protocol.hpp.
// One I/O thread does poll() and non-blocking I/O for every client and answers the immediate
// commands (estop, status) itself; every other request is queued to one worker thread, so a slow
// request (gains set waiting for the RT loop, gains save's fsync) never delays an estop. Requests of
// one connection are answered in order; an estop takes effect when it is read, even behind a slow
// request of the same connection. Peers are checked with SO_PEERCRED / SO_PEERGROUPS on accept
// (peer_allowed()). Per connection: a read timeout (a started line must be completed), a write
// timeout (queued output must make progress), an idle timeout, a bounded output queue and a bound
// on queued requests. Beyond max_clients, `reserved_clients` more connections are accepted that
// serve only the immediate commands (the oldest is closed when they are all taken), so that idle or
// busy connections cannot lock out an estop. The handler runs on these two threads, never the RT
// thread. Not real-time code (docs/safety.md "Security").

#include <sys/types.h>

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <string_view>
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
  int max_clients = 16;        // general connections
  int reserved_clients = 2;    // more, for immediate commands only (estop, status)
  int read_timeout_ms = 5000;  // a started request line must be complete within this
  int write_timeout_ms = 5000; // queued output must make progress within this, else disconnect
  int idle_timeout_ms = 60000; // no request for this long: closed (reserved slots: read timeout)
  std::size_t max_output_bytes = std::size_t{1} << 20;  // no more requests read while queued
  std::size_t max_queued_requests = 32;                 // per connection, awaiting the worker
  // Served on the I/O thread; must never block (the handler's estop and status do not).
  std::vector<std::string> immediate_commands = {"estop", "status"};
};

// Whether a peer may use the socket: its uid is root or `self`, or `group` is set and equals the
// peer's primary gid or one of `peer_groups` (its supplementary groups).
[[nodiscard]] bool peer_allowed(const PeerCredentials& peer, uid_t self, std::optional<gid_t> group,
                                std::span<const gid_t> peer_groups);

// The supplementary groups of a connected peer (SO_PEERGROUPS: as of connect(); needs no /proc,
// which comand.service hides with ProtectProc=invisible). Empty when the kernel cannot tell.
std::vector<gid_t> peer_supplementary_groups(int fd);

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
  // Connections closed by a read, write or idle timeout, or by eviction from a reserved slot.
  [[nodiscard]] std::size_t connections_timed_out() const noexcept { return timed_out_.load(); }
  // Clients currently connected (updated by the I/O thread each round).
  [[nodiscard]] std::size_t clients() const noexcept { return clients_.load(); }

 private:
  struct Client;
  struct Job {
    std::uint64_t client = 0;
    std::uint64_t slot = 0;
    Request request;
  };
  struct Done {
    std::uint64_t client = 0;
    std::uint64_t slot = 0;
    std::string line;  // the response, newline-terminated
  };
  void run();
  void work();
  void accept_clients(std::vector<Client>& clients);
  void read_client(Client& c);
  void process_lines(Client& c);
  void flush_ready(Client& c);
  void write_client(Client& c);
  void collect_done(std::vector<Client>& clients);
  void cleanup_socket() noexcept;
  [[nodiscard]] bool immediate(std::string_view cmd) const;

  ControlServerOptions options_;
  RequestHandler handler_;
  std::optional<gid_t> effective_group_;  // the group peer_allowed() checks against
  int listen_fd_ = -1;
  int wake_fd_ = -1;  // eventfd: stop() writes, the poll loop wakes
  dev_t socket_dev_ = 0;
  ino_t socket_ino_ = 0;  // unlink only the file we created
  int done_fd_ = -1;  // eventfd: the worker wrote a result
  std::thread thread_;
  std::thread worker_;
  std::mutex jobs_mutex_;
  std::condition_variable jobs_cv_;
  std::deque<Job> jobs_;     // guarded by jobs_mutex_
  std::deque<Done> done_;    // guarded by jobs_mutex_
  bool worker_stop_ = false; // guarded by jobs_mutex_
  std::uint64_t next_client_id_ = 1;
  std::atomic<std::size_t> accepted_{0};
  std::atomic<std::size_t> refused_{0};
  std::atomic<std::size_t> timed_out_{0};
  std::atomic<std::size_t> clients_{0};
};

}  // namespace comand::daemon
