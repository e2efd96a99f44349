#include "daemon/control_client.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace comand::daemon {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

int remaining_ms(Clock::time_point deadline) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
  return left.count() <= 0 ? 0 : static_cast<int>(left.count());
}

std::string hint(int err) {
  switch (err) {
    case ENOENT:
    case ECONNREFUSED:
      return " — is comand running?";
    case EACCES:
    case EPERM:
      return " — is your user in the socket's group?";
    default:
      return "";
  }
}

}  // namespace

std::filesystem::path default_socket_path() {
  const char* env = std::getenv("COMAND_SOCKET");
  if (env != nullptr && *env != '\0') return env;
  return "/run/comand/comand.sock";
}

ControlClient::ControlClient(std::filesystem::path socket_path, std::chrono::milliseconds timeout)
    : path_(std::move(socket_path)), timeout_(timeout) {}

ControlClient::~ControlClient() {
  close();
}

void ControlClient::close() noexcept {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  buffer_.clear();
}

void ControlClient::connect() {
  if (fd_ >= 0) return;
  const std::string& s = path_.native();
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (s.empty() || s.size() >= sizeof addr.sun_path) {
    throw ClientError("cannot connect to '" + s + "': not a valid socket path (1 to " +
                      std::to_string(sizeof addr.sun_path - 1) + " bytes)");
  }
  std::memcpy(addr.sun_path, s.c_str(), s.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw ClientError(std::string("socket(): ") + std::strerror(errno));
  // A daemon that stopped accepting with a full backlog makes connect() wait: bound that wait.
  const auto ms = timeout_.count();
  timeval tv{static_cast<time_t>(ms / 1000), static_cast<suseconds_t>((ms % 1000) * 1000)};
  (void)::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const int err = errno;
    ::close(fd);
    if (err == EAGAIN || err == EINPROGRESS) {
      throw ClientError("timed out after " + std::to_string(ms) + " ms connecting to " + s +
                        " (comand is not accepting connections)");
    }
    throw ClientError("cannot connect to " + s + ": " + std::strerror(err) + hint(err));
  }
  fd_ = fd;
}

bool ControlClient::send_all(const std::string& data, Clock::time_point deadline) {
  std::size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n =
        ::send(fd_, data.data() + sent, data.size() - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
    if (n > 0) {
      sent += static_cast<std::size_t>(n);
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      pollfd p{fd_, POLLOUT, 0};
      const int rc = ::poll(&p, 1, remaining_ms(deadline));
      if (rc == 0) {
        throw ClientError("timed out after " + std::to_string(timeout_.count()) +
                          " ms sending a request to " + path_.string());
      }
      continue;
    }
    if (n < 0 && (errno == EPIPE || errno == ECONNRESET)) return false;
    throw ClientError("cannot send to " + path_.string() + ": " + std::strerror(errno));
  }
  return true;
}

std::string ControlClient::read_line(Clock::time_point deadline) {
  for (;;) {
    if (const auto nl = buffer_.find('\n'); nl != std::string::npos) {
      std::string line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      return line;
    }
    pollfd p{fd_, POLLIN, 0};
    const int rc = ::poll(&p, 1, remaining_ms(deadline));
    if (rc < 0 && errno == EINTR) continue;
    if (rc == 0) {
      throw ClientError("no response from comand on " + path_.string() + " within " +
                        std::to_string(timeout_.count()) + " ms");
    }
    char buf[16 * 1024];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_DONTWAIT);
    if (n > 0) {
      buffer_.append(buf, static_cast<std::size_t>(n));
      if (buffer_.size() > (64u << 20)) {
        throw ClientError("malformed response from " + path_.string() +
                          ": more than 64 MiB without a newline");
      }
      continue;
    }
    if (n < 0 && (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK)) continue;
    if (n == 0 || errno == ECONNRESET)
      throw ClientError("comand closed the connection on " + path_.string() + " without answering");
    throw ClientError("cannot read from " + path_.string() + ": " + std::strerror(errno));
  }
}

std::string ControlClient::request_line(const std::string& line) {
  const auto deadline = Clock::now() + timeout_;
  try {
    connect();
    // When the peer is gone the server may have answered before reading (permission_denied):
    // read_line() returns that answer, or reports the closed connection.
    (void)send_all(line + "\n", deadline);
    return read_line(deadline);
  } catch (...) {
    close();
    throw;
  }
}

json ControlClient::request(const std::string& cmd, json args) {
  const std::uint64_t id = next_id_++;
  const json message = {{"cmd", cmd}, {"args", std::move(args)}, {"id", id}};
  const std::string line =
      request_line(message.dump(-1, ' ', false, json::error_handler_t::replace));
  auto malformed = [&](const std::string& why) {
    close();
    return ClientError("malformed response from " + path_.string() + ": " + why);
  };
  json response = json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (response.is_discarded()) throw malformed("not JSON: " + line.substr(0, 80));
  if (!response.is_object()) throw malformed("not a JSON object: " + line.substr(0, 80));
  const auto ok = response.find("ok");
  if (ok == response.end() || !ok->is_boolean()) throw malformed("no boolean \"ok\"");
  // A response without an id is an error sent before the request was read (permission_denied).
  if (const auto rid = response.find("id"); rid != response.end() && *rid != json(id))
    throw malformed("answers request id " + rid->dump() + ", expected " + std::to_string(id));
  if (ok->get<bool>()) {
    const auto result = response.find("result");
    if (result == response.end() || !result->is_object())
      throw malformed("\"ok\": true without a \"result\" object");
  } else {
    const auto error = response.find("error");
    if (error == response.end() || !error->is_object() || !error->contains("code") ||
        !(*error)["code"].is_string() || !error->contains("message") ||
        !(*error)["message"].is_string())
      throw malformed("\"ok\": false without an \"error\" {\"code\", \"message\"} object");
  }
  return response;
}

json ControlClient::call(const std::string& cmd, json args) {
  json response = request(cmd, std::move(args));
  if (!response["ok"].get<bool>()) {
    const json& error = response["error"];
    throw RemoteError(error["code"].get<std::string>(), error["message"].get<std::string>());
  }
  return std::move(response["result"]);
}

}  // namespace comand::daemon
