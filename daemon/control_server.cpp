#include "daemon/control_server.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <stdexcept>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>

namespace comand::daemon {
namespace {

// Bytes read from one client per poll round, so that one fast client cannot starve the others.
constexpr std::size_t kMaxReadPerRound = std::size_t{256} * 1024;

std::string errno_text(int err) {
  return std::strerror(err);
}

[[noreturn]] void fail(const std::string& message) {
  throw std::runtime_error(message);
}

sockaddr_un make_address(const std::filesystem::path& path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::string& s = path.native();
  if (s.empty()) fail("control socket: socket_path is empty");
  if (s.size() >= sizeof addr.sun_path) {
    fail("control socket path " + s + " is too long (" + std::to_string(s.size()) +
         " bytes; at most " + std::to_string(sizeof addr.sun_path - 1) + ")");
  }
  std::memcpy(addr.sun_path, s.c_str(), s.size() + 1);
  return addr;
}

// Whether something accepts connections on the socket file at `addr`.
bool socket_is_live(const sockaddr_un& addr, const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) fail("control socket: socket(): " + errno_text(errno));
  const int rc = ::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr);
  const int err = errno;
  ::close(fd);
  if (rc == 0) return true;
  if (err == ECONNREFUSED || err == ENOENT) return false;
  if (err == EAGAIN) return true;  // listening, backlog full
  fail("cannot check whether socket " + path + " is in use: " + errno_text(err));
}

// Creates the missing directories above `path` with mode 0750; returns them, deepest last.
std::vector<std::filesystem::path> create_parents(const std::filesystem::path& path) {
  std::vector<std::filesystem::path> missing;
  for (std::filesystem::path p = path.parent_path(); !p.empty() && p != p.root_path();
       p = p.parent_path()) {
    std::error_code ec;
    if (std::filesystem::exists(p, ec)) break;
    missing.push_back(p);
  }
  std::vector<std::filesystem::path> created;
  for (auto it = missing.rbegin(); it != missing.rend(); ++it) {
    if (::mkdir(it->c_str(), 0750) != 0 && errno != EEXIST) {
      const int err = errno;
      for (auto c = created.rbegin(); c != created.rend(); ++c) ::rmdir(c->c_str());
      fail("cannot create the control socket's directory " + it->string() + ": " + errno_text(err));
    }
    ::chmod(it->c_str(), 0750);  // mkdir's mode is masked by the umask
    created.push_back(*it);
  }
  return created;
}

// Sends what fits without blocking; the rest is dropped (used only for a final error message).
void send_best_effort(int fd, const std::string& data) {
  (void)::send(fd, data.data(), data.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
}

}  // namespace

bool peer_allowed(const PeerCredentials& peer, uid_t self, std::optional<gid_t> group,
                  std::span<const gid_t> peer_groups) {
  if (peer.uid == 0 || peer.uid == self) return true;
  if (!group) return false;
  if (peer.gid == *group) return true;
  return std::find(peer_groups.begin(), peer_groups.end(), *group) != peer_groups.end();
}

std::vector<gid_t> peer_supplementary_groups(int fd) {
  std::vector<gid_t> groups(64);
  for (int attempt = 0; attempt < 4; ++attempt) {
    socklen_t len = static_cast<socklen_t>(groups.size() * sizeof(gid_t));
    if (::getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups.data(), &len) == 0) {
      groups.resize(len / sizeof(gid_t));
      return groups;
    }
    if (errno != ERANGE) return {};
    groups.resize(len / sizeof(gid_t) + 1);  // the kernel reported the size it needs
  }
  return {};
}

namespace {
using Clock = std::chrono::steady_clock;
}  // namespace

struct ControlServer::Client {
  struct Slot {
    std::uint64_t id = 0;
    bool ready = false;
    std::string line;
  };
  std::uint64_t id = 0;
  int fd = -1;
  PeerCredentials peer;
  bool reserved = false;  // accepted beyond max_clients: immediate commands only
  std::string in;
  std::string out;
  std::deque<Slot> slots;  // answers in request order; not ready: with the worker
  std::uint64_t next_slot = 1;
  std::size_t queued = 0;  // slots with the worker
  Clock::time_point accepted_at;
  Clock::time_point last_request;    // idle timeout
  Clock::time_point partial_since;   // when `in` started holding an incomplete line
  Clock::time_point write_progress;  // last time `out` shrank (or became non-empty)
  bool closing = false;  // close once `out` is sent
  bool dead = false;     // close now
};

ControlServer::ControlServer(ControlServerOptions options, RequestHandler handler)
    : options_(std::move(options)), handler_(std::move(handler)) {}

ControlServer::~ControlServer() {
  try {
    stop();
  } catch (const std::exception& e) {  // stop() from the handler: a programming error
    spdlog::error("control socket: {}", e.what());
  }
}

bool ControlServer::immediate(std::string_view cmd) const {
  return std::find(options_.immediate_commands.begin(), options_.immediate_commands.end(), cmd) !=
         options_.immediate_commands.end();
}

void ControlServer::start() {
  if (running()) fail("control socket " + options_.socket_path.string() + " is already started");
  const std::string path = options_.socket_path.string();
  const sockaddr_un addr = make_address(options_.socket_path);
  if (options_.max_clients < 1) {
    fail("control socket: max_clients must be at least 1, got " +
         std::to_string(options_.max_clients));
  }
  if (options_.reserved_clients < 1) {
    fail("control socket: reserved_clients must be at least 1, got " +
         std::to_string(options_.reserved_clients));
  }
  if (options_.max_request_bytes < 16) {
    fail("control socket: max_request_bytes must be at least 16, got " +
         std::to_string(options_.max_request_bytes));
  }
  for (const int t : {options_.read_timeout_ms, options_.write_timeout_ms, options_.idle_timeout_ms}) {
    if (t < 1) fail("control socket: timeouts must be at least 1 ms, got " + std::to_string(t));
  }
  if (options_.max_queued_requests < 1 || options_.max_output_bytes < 1024)
    fail("control socket: max_queued_requests must be >= 1 and max_output_bytes >= 1024");

  std::vector<std::filesystem::path> created_dirs;
  try {
    created_dirs = create_parents(options_.socket_path);
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0) {
      if (!S_ISSOCK(st.st_mode))
        fail("control socket path " + path + " exists and is not a socket; refusing to replace it");
      if (socket_is_live(addr, path)) fail("socket " + path + " is in use by another process");
      if (::unlink(path.c_str()) != 0 && errno != ENOENT)
        fail("cannot remove the stale socket " + path + ": " + errno_text(errno));
      spdlog::info("control socket: removed stale socket file {}", path);
    }

    listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    if (listen_fd_ < 0) fail("control socket: socket(): " + errno_text(errno));
    if (::bind(listen_fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0)
      fail("cannot bind control socket " + path + ": " + errno_text(errno));
    if (::stat(path.c_str(), &st) != 0)
      fail("cannot stat control socket " + path + ": " + errno_text(errno));
    socket_dev_ = st.st_dev;
    socket_ino_ = st.st_ino;
    // Connections are impossible until listen(), so mode and group are in place before any peer.
    if (::chmod(path.c_str(), options_.mode & 07777) != 0)
      fail("cannot chmod control socket " + path + ": " + errno_text(errno));
    if (options_.group) {
      if (::chown(path.c_str(), static_cast<uid_t>(-1), *options_.group) != 0) {
        fail("cannot set group " + std::to_string(*options_.group) + " on control socket " + path +
             ": " + errno_text(errno));
      }
      effective_group_ = options_.group;
    } else if ((options_.mode & 0020) != 0) {
      effective_group_ = st.st_gid;  // group members may connect: the file's group
    } else {
      effective_group_.reset();
    }
    if (::listen(listen_fd_, options_.max_clients + options_.reserved_clients) != 0)
      fail("cannot listen on control socket " + path + ": " + errno_text(errno));
    wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (wake_fd_ < 0) fail("control socket: eventfd(): " + errno_text(errno));
    done_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (done_fd_ < 0) fail("control socket: eventfd(): " + errno_text(errno));
    accepted_ = 0;
    refused_ = 0;
    timed_out_ = 0;
    {
      const std::lock_guard lock(jobs_mutex_);
      worker_stop_ = false;
      jobs_.clear();
      done_.clear();
    }
    worker_ = std::thread([this] { work(); });
    thread_ = std::thread([this] { run(); });
  } catch (...) {
    if (worker_.joinable()) {
      {
        const std::lock_guard lock(jobs_mutex_);
        worker_stop_ = true;
      }
      jobs_cv_.notify_all();
      worker_.join();
    }
    cleanup_socket();
    for (auto c = created_dirs.rbegin(); c != created_dirs.rend(); ++c) ::rmdir(c->c_str());
    throw;
  }
  spdlog::info("control socket: listening on {} (mode {:o})", path, options_.mode & 07777);
}

void ControlServer::stop() {
  const auto self = std::this_thread::get_id();
  if ((thread_.joinable() && thread_.get_id() == self) ||
      (worker_.joinable() && worker_.get_id() == self))
    throw std::logic_error("ControlServer::stop() called from its own request handler");
  if (thread_.joinable()) {
    const std::uint64_t one = 1;
    (void)!::write(wake_fd_, &one, sizeof one);
    thread_.join();
  }
  if (worker_.joinable()) {
    {
      const std::lock_guard lock(jobs_mutex_);
      worker_stop_ = true;
      jobs_.clear();
    }
    jobs_cv_.notify_all();
    worker_.join();  // waits for the request in progress, if any
  }
  cleanup_socket();
}

void ControlServer::cleanup_socket() noexcept {
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    listen_fd_ = -1;
    struct stat st {};
    // Unlink only our own file: a newer daemon may have replaced it.
    if (::lstat(options_.socket_path.c_str(), &st) == 0 && st.st_dev == socket_dev_ &&
        st.st_ino == socket_ino_)
      ::unlink(options_.socket_path.c_str());
  }
  for (int* fd : {&wake_fd_, &done_fd_}) {
    if (*fd >= 0) {
      ::close(*fd);
      *fd = -1;
    }
  }
  socket_ino_ = 0;
  socket_dev_ = 0;
  clients_ = 0;
}

void ControlServer::work() {
  std::unique_lock lock(jobs_mutex_);
  for (;;) {
    jobs_cv_.wait(lock, [this] { return worker_stop_ || !jobs_.empty(); });
    if (worker_stop_) return;
    Job job = std::move(jobs_.front());
    jobs_.pop_front();
    lock.unlock();
    const nlohmann::json response = run_handler(job.request, handler_);
    spdlog::debug("control socket: pid {} {} -> {}", job.request.peer.pid, job.request.cmd,
                  response.value("ok", false) ? "ok" : "error");
    std::string line = to_line(response);
    lock.lock();
    done_.push_back({job.client, job.slot, std::move(line)});
    const std::uint64_t one = 1;
    (void)!::write(done_fd_, &one, sizeof one);
  }
}

void ControlServer::run() {
  std::vector<Client> clients;
  std::vector<pollfd> fds;
  try {
    for (;;) {
      // Lines held back by backpressure are answered as soon as there is room; afterwards each
      // client either has no complete line, or waits for POLLOUT, or for the worker.
      bool more = false;  // a client still has answerable lines: poll without waiting
      for (Client& c : clients) {
        for (int k = 0; k < 64 && !c.dead; ++k) {
          const std::size_t before = c.in.size();
          process_lines(c);
          if (!c.out.empty()) write_client(c);
          if (c.in.size() == before || !c.out.empty()) break;
        }
        more = more || (!c.dead && c.in.find('\n') != std::string::npos &&
                        c.out.size() < options_.max_output_bytes &&
                        c.queued < options_.max_queued_requests);
      }
      const auto now = Clock::now();
      // Timeouts; the poll below wakes for the nearest one.
      Clock::time_point next = Clock::time_point::max();
      const auto ms = [](int v) { return std::chrono::milliseconds(v); };
      for (Client& c : clients) {
        if (c.dead) continue;
        const int idle_ms = c.reserved ? std::min(options_.idle_timeout_ms, options_.read_timeout_ms)
                                       : options_.idle_timeout_ms;
        std::optional<std::string> why;
        if (!c.out.empty()) {
          const auto t = c.write_progress + ms(options_.write_timeout_ms);
          if (now >= t) {
            c.dead = true;  // it does not read its answers: nothing more can be sent
            spdlog::warn("control socket: pid {} did not read its answers for {} ms; disconnected",
                         c.peer.pid, options_.write_timeout_ms);
            ++timed_out_;
            continue;
          }
          next = std::min(next, t);
        }
        if (c.closing) continue;
        if (!c.in.empty() && c.in.find('\n') == std::string::npos) {
          const auto t = c.partial_since + ms(options_.read_timeout_ms);
          if (now >= t) {
            why = "request not completed within " + std::to_string(options_.read_timeout_ms) +
                  " ms; connection closed";
          } else {
            next = std::min(next, t);
          }
        } else if (c.in.empty() && c.slots.empty() && c.out.empty()) {
          const auto t = c.last_request + ms(idle_ms);
          if (now >= t) {
            why = "no request for " + std::to_string(idle_ms) + " ms; connection closed";
          } else {
            next = std::min(next, t);
          }
        }
        if (why) {
          ++timed_out_;
          c.in.clear();
          c.slots.push_back({c.next_slot++, true,
                             to_line(make_error_response(ErrorCode::bad_request, *why, nullptr))});
          c.closing = true;
          flush_ready(c);
          write_client(c);
        }
      }
      std::erase_if(clients, [](Client& c) {
        if (c.dead || (c.closing && c.out.empty() && c.slots.empty() &&
                       c.in.find('\n') == std::string::npos)) {
          char drain[4096];  // unread input would turn the peer's EOF into ECONNRESET
          while (::recv(c.fd, drain, sizeof drain, MSG_DONTWAIT) > 0) {
          }
          ::close(c.fd);
          return true;
        }
        return false;
      });
      clients_ = clients.size();

      fds.clear();
      fds.push_back({wake_fd_, POLLIN, 0});
      fds.push_back({done_fd_, POLLIN, 0});
      fds.push_back({listen_fd_, POLLIN, 0});
      for (const Client& c : clients) {
        short events = 0;
        // Backpressure: no more input while answers pile up or the worker holds many requests.
        if (!c.closing && c.out.size() < options_.max_output_bytes &&
            c.queued < options_.max_queued_requests && c.in.size() <= options_.max_request_bytes)
          events |= POLLIN;
        if (!c.out.empty()) events |= POLLOUT;
        fds.push_back({c.fd, events, 0});
      }
      int timeout_ms = -1;
      if (more) {
        timeout_ms = 0;
      } else if (next != Clock::time_point::max()) {
        const auto d = std::chrono::ceil<std::chrono::milliseconds>(next - Clock::now()).count();
        timeout_ms = static_cast<int>(std::clamp<long long>(d, 0, 60'000));
      }
      const int n = ::poll(fds.data(), fds.size(), timeout_ms);
      if (n < 0) {
        if (errno == EINTR) continue;
        spdlog::error("control socket: poll(): {}; server stopped", errno_text(errno));
        break;
      }
      if ((fds[0].revents & POLLIN) != 0) break;
      if ((fds[1].revents & POLLIN) != 0) collect_done(clients);
      const std::size_t polled = clients.size();  // accept may append
      for (std::size_t k = 0; k < polled; ++k) {
        Client& c = clients[k];
        const short re = fds[k + 3].revents;
        if ((re & (POLLIN | POLLHUP)) != 0) read_client(c);
        if ((re & POLLERR) != 0 || (re & POLLNVAL) != 0) c.dead = true;
        if (!c.dead) process_lines(c);
        if (!c.dead && !c.out.empty()) write_client(c);
      }
      if ((fds[2].revents & POLLIN) != 0) accept_clients(clients);
    }
  } catch (const std::exception& e) {
    spdlog::error("control socket: server thread failed: {}", e.what());
  }
  for (Client& c : clients) ::close(c.fd);
  clients_ = 0;
}

void ControlServer::collect_done(std::vector<Client>& clients) {
  std::uint64_t count = 0;
  (void)!::read(done_fd_, &count, sizeof count);
  std::deque<Done> done;
  {
    const std::lock_guard lock(jobs_mutex_);
    done.swap(done_);
  }
  for (Done& d : done) {
    const auto it = std::find_if(clients.begin(), clients.end(),
                                 [&](const Client& c) { return c.id == d.client; });
    if (it == clients.end()) continue;  // the client left meanwhile
    for (Client::Slot& s : it->slots) {
      if (s.id == d.slot) {
        s.ready = true;
        s.line = std::move(d.line);
        --it->queued;
        break;
      }
    }
    flush_ready(*it);
    process_lines(*it);  // lines held back by the queue bound
    if (!it->dead && !it->out.empty()) write_client(*it);
  }
}

void ControlServer::accept_clients(std::vector<Client>& clients) {
  for (;;) {
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno == EINTR || errno == ECONNABORTED) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK)
        spdlog::warn("control socket: accept(): {}", errno_text(errno));
      return;
    }
    ++accepted_;
    Client c;
    c.id = next_client_id_++;
    c.fd = fd;
    c.accepted_at = c.last_request = c.partial_since = c.write_progress = Clock::now();
    ucred cred{};
    socklen_t len = sizeof cred;
    if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) != 0) {
      spdlog::warn("control socket: SO_PEERCRED failed ({}); connection closed", errno_text(errno));
      ::close(fd);
      continue;
    }
    c.peer = {cred.pid, cred.uid, cred.gid};
    std::vector<gid_t> groups;
    if (c.peer.uid != 0 && c.peer.uid != ::geteuid() && effective_group_)
      groups = peer_supplementary_groups(fd);
    if (!peer_allowed(c.peer, ::geteuid(), effective_group_, groups)) {
      ++refused_;
      spdlog::warn("control socket: refused connection from uid {} gid {} pid {}", c.peer.uid,
                   c.peer.gid, c.peer.pid);
      send_best_effort(
          fd, to_line(make_error_response(
                  ErrorCode::permission_denied,
                  "uid " + std::to_string(c.peer.uid) + " may not use " +
                      options_.socket_path.string() + " (allowed: root, uid " +
                      std::to_string(::geteuid()) +
                      (effective_group_ ? ", group " + std::to_string(*effective_group_)
                                        : std::string()) +
                      ")",
                  nullptr)));
      ::close(fd);  // a refused peer holds no slot
      continue;
    }
    const auto general = static_cast<int>(
        std::count_if(clients.begin(), clients.end(), [](const Client& x) { return !x.reserved; }));
    if (general >= options_.max_clients) {
      c.reserved = true;
      const auto reserved = static_cast<int>(clients.size()) - general;
      if (reserved >= options_.reserved_clients) {
        // Every reserved slot is taken: close the oldest, so a new estop always gets in.
        auto oldest = clients.end();
        for (auto it = clients.begin(); it != clients.end(); ++it) {
          if (it->reserved && !it->dead && (oldest == clients.end() || it->accepted_at < oldest->accepted_at))
            oldest = it;
        }
        if (oldest != clients.end()) {
          send_best_effort(oldest->fd,
                           to_line(make_error_response(
                               ErrorCode::internal,
                               "too many control connections; this reserved one was closed for a "
                               "newer one",
                               nullptr)));
          oldest->dead = true;
          ++timed_out_;
        }
      }
      spdlog::warn("control socket: {} connections in use; pid {} gets a reserved slot (estop, status only)",
                   options_.max_clients, c.peer.pid);
    }
    clients.push_back(std::move(c));
  }
}

void ControlServer::read_client(Client& c) {
  char buf[16 * 1024];
  std::size_t total = 0;
  bool eof = false;
  const bool was_empty = c.in.empty();
  while (!c.closing && total < kMaxReadPerRound && c.in.size() <= options_.max_request_bytes) {
    const ssize_t n = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      c.in.append(buf, static_cast<std::size_t>(n));
      total += static_cast<std::size_t>(n);
      continue;
    }
    if (n == 0) {
      eof = true;
      break;
    }
    if (errno == EINTR) continue;
    if (errno != EAGAIN && errno != EWOULDBLOCK) c.dead = true;
    break;
  }
  if (c.dead) return;
  if (was_empty && !c.in.empty()) c.partial_since = Clock::now();
  if (eof) {
    if (!c.in.empty() && c.in.back() != '\n') c.in += '\n';  // a last request without its newline
    c.closing = true;  // after the answers to what was read
  }
}

void ControlServer::process_lines(Client& c) {
  if (c.dead) return;
  std::size_t start = 0;
  auto too_large = [&](std::size_t bytes) {
    c.slots.push_back(
        {c.next_slot++, true,
         to_line(make_error_response(
             ErrorCode::too_large,
             "request of " + std::to_string(bytes) +
                 (bytes > options_.max_request_bytes ? "+" : "") + " bytes exceeds the limit of " +
                 std::to_string(options_.max_request_bytes) + " bytes; connection closed",
             nullptr))});
    c.closing = true;
    c.in.clear();
    start = 0;
  };
  bool overflow = false;
  while (c.out.size() < options_.max_output_bytes && c.queued < options_.max_queued_requests) {
    const std::size_t nl = c.in.find('\n', start);
    if (nl == std::string::npos) break;
    if (nl - start > options_.max_request_bytes) {
      too_large(nl - start);
      overflow = true;
      break;
    }
    std::string_view line = std::string_view(c.in).substr(start, nl - start);
    start = nl + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) continue;  // blank line
    c.last_request = Clock::now();
    nlohmann::json id;
    Request request;
    try {
      request = parse_request(line, id);
    } catch (const RequestError& e) {
      c.slots.push_back({c.next_slot++, true, to_line(make_error_response(e.code, e.what(), id))});
      flush_ready(c);
      continue;
    }
    request.peer = c.peer;
    if (immediate(request.cmd)) {
      const nlohmann::json response = run_handler(request, handler_);
      spdlog::debug("control socket: pid {} {} -> {}", c.peer.pid, request.cmd,
                    response.value("ok", false) ? "ok" : "error");
      c.slots.push_back({c.next_slot++, true, to_line(response)});
    } else if (c.reserved) {
      c.slots.push_back(
          {c.next_slot++, true,
           to_line(make_error_response(
               ErrorCode::internal,
               request.cmd + ": too many control connections (limit " +
                   std::to_string(options_.max_clients) +
                   "); this one was accepted in a reserved slot, which serves only estop and "
                   "status; try again later",
               request.id))});
    } else {
      const std::uint64_t slot = c.next_slot++;
      c.slots.push_back({slot, false, {}});
      ++c.queued;
      {
        const std::lock_guard lock(jobs_mutex_);
        jobs_.push_back({c.id, slot, std::move(request)});
      }
      jobs_cv_.notify_one();
    }
    flush_ready(c);
  }
  if (!overflow) {
    c.in.erase(0, start);
    if (start > 0) c.partial_since = Clock::now();
    if (c.in.size() > options_.max_request_bytes && c.in.find('\n') == std::string::npos)
      too_large(c.in.size());
  }
  flush_ready(c);
}

void ControlServer::flush_ready(Client& c) {
  const bool was_empty = c.out.empty();
  while (!c.slots.empty() && c.slots.front().ready) {
    c.out += c.slots.front().line;
    c.slots.pop_front();
  }
  if (was_empty && !c.out.empty()) c.write_progress = Clock::now();
}

void ControlServer::write_client(Client& c) {
  while (!c.out.empty()) {
    const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      c.out.erase(0, static_cast<std::size_t>(n));
      c.write_progress = Clock::now();
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
    c.dead = true;  // EPIPE, ECONNRESET: the peer is gone
    return;
  }
}

}  // namespace comand::daemon
