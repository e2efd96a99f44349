#pragma once
// Client side of the control socket (control_protocol.hpp): used by comanctl and by tests. One
// connection, opened on the first request and reused; requests are answered in order. Not
// real-time code.

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

namespace comand::daemon {

// The daemon could not be reached or answered something that is not a protocol response:
// "cannot connect to /run/comand/comand.sock: No such file or directory — is comand running?",
// a timeout, a closed connection, a malformed response.
struct ClientError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The daemon answered {"ok": false, ...}; thrown by ControlClient::call().
struct RemoteError : std::runtime_error {
  RemoteError(std::string error_code, const std::string& message)
      : std::runtime_error(message), code(std::move(error_code)) {}
  std::string code;  // "invalid_argument", "wrong_state", ...
};

// The socket comanctl uses when none is given: $COMAND_SOCKET, else /run/comand/comand.sock.
std::filesystem::path default_socket_path();

class ControlClient {
 public:
  explicit ControlClient(std::filesystem::path socket_path,
                         std::chrono::milliseconds timeout = std::chrono::milliseconds(2000));
  ~ControlClient();
  ControlClient(const ControlClient&) = delete;
  ControlClient& operator=(const ControlClient&) = delete;

  // Connects now (request() connects on first use). Throws ClientError.
  void connect();
  // Sends {"cmd", "args", "id"} and returns the whole response object, checked to be a protocol
  // response: {"ok": true, "result": {...}} or {"ok": false, "error": {"code", "message"}}.
  // `timeout` bounds the whole exchange. Throws ClientError; after one the connection is closed
  // and the next request reconnects.
  nlohmann::json request(const std::string& cmd, nlohmann::json args = nlohmann::json::object());
  // request(), then the result object; throws RemoteError when the daemon refused.
  nlohmann::json call(const std::string& cmd, nlohmann::json args = nlohmann::json::object());
  // Sends one raw line (a '\n' is appended) and returns the raw response line; for tests of
  // malformed requests. Throws ClientError.
  std::string request_line(const std::string& line);

  void close() noexcept;
  [[nodiscard]] const std::filesystem::path& socket_path() const noexcept { return path_; }

 private:
  // False when the peer closed the connection.
  bool send_all(const std::string& data, std::chrono::steady_clock::time_point deadline);
  std::string read_line(std::chrono::steady_clock::time_point deadline);

  std::filesystem::path path_;
  std::chrono::milliseconds timeout_;
  int fd_ = -1;
  std::string buffer_;  // bytes received after the last line
  std::uint64_t next_id_ = 1;
};

}  // namespace comand::daemon
