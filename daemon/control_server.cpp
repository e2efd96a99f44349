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
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include <spdlog/spdlog.h>

namespace comand::daemon {
namespace {

// Stop reading a client's requests while this much of its output is unsent (it does not read).
constexpr std::size_t kMaxPendingOutput = 1 << 20;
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

std::vector<gid_t> read_supplementary_groups(pid_t pid) {
  std::vector<gid_t> groups;
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("Groups:", 0) != 0) continue;
    std::istringstream s(line.substr(7));
    unsigned long g = 0;
    while (s >> g) groups.push_back(static_cast<gid_t>(g));
    break;
  }
  return groups;
}

struct ControlServer::Client {
  int fd = -1;
  PeerCredentials peer;
  std::string in;
  std::string out;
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

void ControlServer::start() {
  if (running()) fail("control socket " + options_.socket_path.string() + " is already started");
  const std::string path = options_.socket_path.string();
  const sockaddr_un addr = make_address(options_.socket_path);
  if (options_.max_clients < 1) {
    fail("control socket: max_clients must be at least 1, got " +
         std::to_string(options_.max_clients));
  }
  if (options_.max_request_bytes < 16) {
    fail("control socket: max_request_bytes must be at least 16, got " +
         std::to_string(options_.max_request_bytes));
  }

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
    if (::listen(listen_fd_, options_.max_clients) != 0)
      fail("cannot listen on control socket " + path + ": " + errno_text(errno));
    wake_fd_ = ::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
    if (wake_fd_ < 0) fail("control socket: eventfd(): " + errno_text(errno));
    accepted_ = 0;
    refused_ = 0;
    thread_ = std::thread([this] { run(); });
  } catch (...) {
    cleanup_socket();
    for (auto c = created_dirs.rbegin(); c != created_dirs.rend(); ++c) ::rmdir(c->c_str());
    throw;
  }
  spdlog::info("control socket: listening on {} (mode {:o})", path, options_.mode & 07777);
}

void ControlServer::stop() {
  if (thread_.joinable() && thread_.get_id() == std::this_thread::get_id())
    throw std::logic_error("ControlServer::stop() called from its own request handler");
  if (thread_.joinable()) {
    const std::uint64_t one = 1;
    (void)!::write(wake_fd_, &one, sizeof one);
    thread_.join();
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
  if (wake_fd_ >= 0) {
    ::close(wake_fd_);
    wake_fd_ = -1;
  }
  socket_ino_ = 0;
  socket_dev_ = 0;
}

void ControlServer::run() {
  std::vector<Client> clients;
  std::vector<pollfd> fds;
  try {
    for (;;) {
      fds.clear();
      fds.push_back({wake_fd_, POLLIN, 0});
      fds.push_back({listen_fd_, POLLIN, 0});
      for (const Client& c : clients) {
        short events = 0;
        if (!c.closing && c.out.size() < kMaxPendingOutput) events |= POLLIN;
        if (!c.out.empty()) events |= POLLOUT;
        fds.push_back({c.fd, events, 0});
      }
      const int n = ::poll(fds.data(), fds.size(), -1);
      if (n < 0) {
        if (errno == EINTR) continue;
        spdlog::error("control socket: poll(): {}; server stopped", errno_text(errno));
        break;
      }
      if ((fds[0].revents & POLLIN) != 0) break;
      const std::size_t polled = clients.size();  // accept may append
      for (std::size_t k = 0; k < polled; ++k) {
        Client& c = clients[k];
        const short re = fds[k + 2].revents;
        if ((re & (POLLIN | POLLHUP)) != 0) read_client(c);
        if ((re & POLLERR) != 0 || (re & POLLNVAL) != 0) c.dead = true;
        if (!c.dead && !c.out.empty()) write_client(c);
      }
      if ((fds[1].revents & POLLIN) != 0) accept_clients(clients);
      std::erase_if(clients, [](Client& c) {
        if (c.dead || (c.closing && c.out.empty())) {
          char drain[4096];  // unread input would turn the peer's EOF into ECONNRESET
          while (::recv(c.fd, drain, sizeof drain, MSG_DONTWAIT) > 0) {
          }
          ::close(c.fd);
          return true;
        }
        return false;
      });
    }
  } catch (const std::exception& e) {
    spdlog::error("control socket: server thread failed: {}", e.what());
  }
  for (Client& c : clients) ::close(c.fd);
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
    c.fd = fd;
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
      groups = read_supplementary_groups(c.peer.pid);
    if (!peer_allowed(c.peer, ::geteuid(), effective_group_, groups)) {
      ++refused_;
      spdlog::warn("control socket: refused connection from uid {} gid {} pid {}", c.peer.uid,
                   c.peer.gid, c.peer.pid);
      c.out = to_line(make_error_response(
          ErrorCode::permission_denied,
          "uid " + std::to_string(c.peer.uid) + " may not use " + options_.socket_path.string() +
              " (allowed: root, uid " + std::to_string(::geteuid()) +
              (effective_group_ ? ", group " + std::to_string(*effective_group_) : std::string()) +
              ")",
          nullptr));
      c.closing = true;
    } else if (static_cast<int>(clients.size()) >= options_.max_clients) {
      spdlog::warn("control socket: too many clients ({}); refused pid {}", options_.max_clients,
                   c.peer.pid);
      send_best_effort(fd, to_line(make_error_response(ErrorCode::internal,
                                                       "too many control connections (limit " +
                                                           std::to_string(options_.max_clients) +
                                                           "); try again later",
                                                       nullptr)));
      ::close(fd);
      continue;
    }
    write_client(c);
    clients.push_back(std::move(c));
  }
}

void ControlServer::read_client(Client& c) {
  char buf[16 * 1024];
  std::size_t total = 0;
  bool eof = false;
  while (!c.closing && total < kMaxReadPerRound) {
    const ssize_t n = ::recv(c.fd, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      c.in.append(buf, static_cast<std::size_t>(n));
      total += static_cast<std::size_t>(n);
      if (c.in.size() > options_.max_request_bytes && c.in.find('\n') == std::string::npos)
        break;  // over the limit without a newline: answered below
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

  // Answer every complete line, in order.
  std::size_t start = 0;
  const PeerCredentials peer = c.peer;
  auto answer = [&](std::string_view line) {
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) return;  // blank line
    const auto response = respond(line, peer, handler_);
    spdlog::debug("control socket: pid {} {} -> {}", peer.pid, line.substr(0, 200),
                  response.value("ok", false) ? "ok" : "error");
    c.out += to_line(response);
  };
  auto too_large = [&](std::size_t bytes) {
    c.out += to_line(make_error_response(
        ErrorCode::too_large,
        "request of " + std::to_string(bytes) + (bytes > options_.max_request_bytes ? "+" : "") +
            " bytes exceeds the limit of " + std::to_string(options_.max_request_bytes) +
            " bytes; connection closed",
        nullptr));
    c.closing = true;
    c.in.clear();
    start = 0;
  };
  for (;;) {
    const std::size_t nl = c.in.find('\n', start);
    if (nl == std::string::npos) break;
    if (nl - start > options_.max_request_bytes) {
      too_large(nl - start);
      return;
    }
    answer(std::string_view(c.in).substr(start, nl - start));
    start = nl + 1;
  }
  c.in.erase(0, start);
  if (c.in.size() > options_.max_request_bytes) {
    too_large(c.in.size());
    return;
  }
  if (eof) {
    if (!c.in.empty()) answer(c.in);  // a last request without its newline
    c.in.clear();
    c.closing = true;
  }
}

void ControlServer::write_client(Client& c) {
  while (!c.out.empty()) {
    const ssize_t n = ::send(c.fd, c.out.data(), c.out.size(), MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      c.out.erase(0, static_cast<std::size_t>(n));
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return;
    c.dead = true;  // EPIPE, ECONNRESET: the peer is gone
    return;
  }
}

}  // namespace comand::daemon
