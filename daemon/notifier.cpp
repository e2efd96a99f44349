#include "daemon/notifier.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>

#if defined(COMAND_HAVE_SYSTEMD)
#include <systemd/sd-daemon.h>
#else
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#endif

namespace comand::daemon {

namespace {

#if !defined(COMAND_HAVE_SYSTEMD)
// Minimal sd_notify(3) for builds without libsystemd: one datagram to $NOTIFY_SOCKET
// (a path, or an abstract name starting with '@'). Returns > 0 sent, 0 not under systemd, < 0
// error.
int notify_fallback(const std::string& message) {
  const char* path = std::getenv("NOTIFY_SOCKET");
  if (path == nullptr || path[0] == '\0') return 0;
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::size_t len = std::strlen(path);
  if (len >= sizeof addr.sun_path) return -EINVAL;
  std::memcpy(addr.sun_path, path, len);
  if (addr.sun_path[0] == '@') addr.sun_path[0] = '\0';
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -errno;
  const auto addr_len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + len);
  const ssize_t n = ::sendto(fd, message.data(), message.size(), MSG_NOSIGNAL,
                             reinterpret_cast<const sockaddr*>(&addr), addr_len);
  const int err = errno;
  ::close(fd);
  return n < 0 ? -err : 1;
}

std::optional<std::chrono::microseconds> watchdog_fallback() {
  const char* usec = std::getenv("WATCHDOG_USEC");
  if (usec == nullptr) return std::nullopt;
  if (const char* pid = std::getenv("WATCHDOG_PID")) {
    long p = 0;
    std::from_chars(pid, pid + std::strlen(pid), p);
    if (p != static_cast<long>(::getpid())) return std::nullopt;
  }
  long long v = 0;
  const auto r = std::from_chars(usec, usec + std::strlen(usec), v);
  if (r.ec != std::errc{} || v <= 0) return std::nullopt;
  return std::chrono::microseconds(v);
}
#endif

}  // namespace

bool SystemdNotifier::available() {
  const char* path = std::getenv("NOTIFY_SOCKET");
  return path != nullptr && path[0] != '\0';
}

void SystemdNotifier::send(const std::string& message) {
  if (!available()) return;
#if defined(COMAND_HAVE_SYSTEMD)
  const int rc = ::sd_notify(0, message.c_str());
#else
  const int rc = notify_fallback(message);
#endif
  if (rc >= 0) return;
  std::lock_guard lock(mutex_);
  if (errors_++ == 0) {
    spdlog::warn("sd_notify('{}') failed: {} (further failures are counted, not logged)",
                 message.substr(0, message.find('\n')), std::strerror(-rc));
}
}

void SystemdNotifier::ready() {
  send("READY=1");
}

void SystemdNotifier::status(std::string_view text) {
  std::string clean(text);
  std::replace(clean.begin(), clean.end(), '\n', ' ');  // one assignment per line in the protocol
  send("STATUS=" + clean);
}

void SystemdNotifier::watchdog() {
  send("WATCHDOG=1");
}

void SystemdNotifier::stopping() {
  send("STOPPING=1");
}

std::optional<std::chrono::microseconds> SystemdNotifier::watchdog_interval() const {
#if defined(COMAND_HAVE_SYSTEMD)
  std::uint64_t usec = 0;
  if (::sd_watchdog_enabled(0, &usec) > 0 && usec > 0)
    return std::chrono::microseconds(static_cast<std::int64_t>(usec));
  return std::nullopt;
#else
  return watchdog_fallback();
#endif
}

std::size_t SystemdNotifier::errors() const {
  std::lock_guard lock(mutex_);
  return errors_;
}

void RecordingNotifier::record(Kind kind, std::string_view text) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(mutex_);
  events_.push_back(Event{kind, std::string(text), now});
}

std::vector<RecordingNotifier::Event> RecordingNotifier::events() const {
  std::lock_guard lock(mutex_);
  return events_;
}

std::size_t RecordingNotifier::count(Kind kind) const {
  std::lock_guard lock(mutex_);
  return static_cast<std::size_t>(std::count_if(events_.begin(), events_.end(),
                                                [kind](const Event& e) { return e.kind == kind; }));
}

std::size_t RecordingNotifier::count_between(Kind kind, std::chrono::steady_clock::time_point from,
                                             std::chrono::steady_clock::time_point to) const {
  std::lock_guard lock(mutex_);
  return static_cast<std::size_t>(std::count_if(
      events_.begin(), events_.end(),
      [&](const Event& e) { return e.kind == kind && e.time >= from && e.time < to; }));
}

std::optional<std::string> RecordingNotifier::last_status() const {
  std::lock_guard lock(mutex_);
  for (auto it = events_.rbegin(); it != events_.rend(); ++it)
    if (it->kind == Kind::status) return it->text;
  return std::nullopt;
}

}  // namespace comand::daemon
