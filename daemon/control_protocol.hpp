#pragma once
// The control-socket protocol (docs/comanctl.md): newline-delimited JSON over a Unix stream socket,
// one request object per line, one response per request, in order.
//
//   request:  {"cmd": "<name>", "args": {...}, "id": <optional, echoed back>}
//   response: {"ok": true, "result": {...}, "id": ...}
//             {"ok": false, "error": {"code": "<code>", "message": "..."}, "id": ...}
//
// This file holds the message types, the command table with the shape of each command's arguments,
// and respond(): one request line in, one response out. Nothing here is real-time safe; it runs on
// the control server's thread.

#include <sys/types.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace comand::daemon {

// Error codes carried in {"ok": false, "error": {"code": ...}}.
enum class ErrorCode : std::uint8_t {
  bad_request,        // not JSON, not an object, a missing or mistyped field
  unknown_command,    // "cmd" names no command
  invalid_argument,   // unknown argument or parameter, out of bounds, bad value
  wrong_state,        // not allowed in the supervisor's current state
  internal,           // the handler failed unexpectedly; also: too many clients
  permission_denied,  // the peer's uid/groups may not use the socket
  too_large,          // a request line longer than the server's limit
};

// "bad_request", "unknown_command", ...
std::string_view error_code_name(ErrorCode code) noexcept;
// The inverse of error_code_name(); nullopt for an unknown name.
std::optional<ErrorCode> parse_error_code(std::string_view name) noexcept;

// Thrown by a request handler to refuse a request; the server answers with this code and message.
struct RequestError : std::runtime_error {
  RequestError(ErrorCode error_code, const std::string& message)
      : std::runtime_error(message), code(error_code) {}
  ErrorCode code;
};

// The connecting process as the kernel reports it (SO_PEERCRED).
struct PeerCredentials {
  pid_t pid = 0;
  uid_t uid = 0;
  gid_t gid = 0;
};

// One validated request as the handler sees it. `args` is always an object whose members have the
// command's declared types (walk's vx, vy, wz are filled in with 0 when absent).
struct Request {
  std::string cmd;
  nlohmann::json args = nlohmann::json::object();
  PeerCredentials peer;
  nlohmann::json id;  // the request's "id", null when absent
};

// Produces the "result" object for a request, or throws RequestError (any other exception is
// answered with code internal and its what() text). Runs on the server thread.
using RequestHandler = std::function<nlohmann::json(const Request&)>;

// The JSON type an argument must have.
enum class ArgType : std::uint8_t {
  number,       // a JSON number (integer or floating point)
  string,       // a JSON string
  gain_values,  // a non-empty object {name: number|bool, ...}
};

struct ArgSpec {
  std::string_view name;
  ArgType type;
  bool required;
};

struct CommandSpec {
  std::string_view name;
  std::span<const ArgSpec> args;
  std::string_view summary;  // one line, for help texts
};

// Every command the server accepts, in documentation order.
std::span<const CommandSpec> commands() noexcept;
// nullptr when `name` is not a command.
const CommandSpec* find_command(std::string_view name) noexcept;
// The levels log_level accepts: trace, debug, info, warn, error, critical, off.
std::span<const std::string_view> log_levels() noexcept;

// Parses one request line (without its newline) and checks its shape: a JSON object, "cmd" a known
// command, "args" (optional) an object with exactly the command's arguments and their types.
// Throws RequestError (bad_request, unknown_command, invalid_argument) with a message naming the
// field. `id` receives the request's "id" as soon as the line parses as an object, so that errors
// can echo it.
Request parse_request(std::string_view line, nlohmann::json& id);

// Builds a response object; `id` is included when not null.
nlohmann::json make_ok_response(nlohmann::json result, const nlohmann::json& id);
nlohmann::json make_error_response(ErrorCode code, std::string_view message,
                                   const nlohmann::json& id);

// One request line in, one response out: parse_request(), then the handler (its exceptions become
// error responses). The handler is not called when the request is malformed.
nlohmann::json respond(std::string_view line, const PeerCredentials& peer,
                       const RequestHandler& handler);

// Runs the handler on a parsed request; its exceptions become error responses (as respond()).
nlohmann::json run_handler(const Request& request, const RequestHandler& handler);

// A JSON value serialised on one line followed by '\n'; invalid UTF-8 in strings is replaced.
std::string to_line(const nlohmann::json& message);

}  // namespace comand::daemon
