#include "daemon/control_protocol.hpp"

#include <algorithm>
#include <array>
#include <exception>
#include <utility>

namespace comand::daemon {
namespace {

using nlohmann::json;

constexpr std::array<std::pair<ErrorCode, std::string_view>, 7> kErrorNames{{
    {ErrorCode::bad_request, "bad_request"},
    {ErrorCode::unknown_command, "unknown_command"},
    {ErrorCode::invalid_argument, "invalid_argument"},
    {ErrorCode::wrong_state, "wrong_state"},
    {ErrorCode::internal, "internal"},
    {ErrorCode::permission_denied, "permission_denied"},
    {ErrorCode::too_large, "too_large"},
}};

constexpr std::array<ArgSpec, 3> kWalkArgs{{
    {"vx", ArgType::number, false},
    {"vy", ArgType::number, false},
    {"wz", ArgType::number, false},
}};
constexpr std::array<ArgSpec, 1> kGainsListArgs{{{"prefix", ArgType::string, false}}};
constexpr std::array<ArgSpec, 1> kGainsGetArgs{{{"name", ArgType::string, true}}};
constexpr std::array<ArgSpec, 1> kGainsSetArgs{{{"values", ArgType::gain_values, true}}};
constexpr std::array<ArgSpec, 1> kGainsSaveArgs{{{"path", ArgType::string, false}}};
constexpr std::array<ArgSpec, 1> kGainsLoadArgs{{{"path", ArgType::string, true}}};
constexpr std::array<ArgSpec, 1> kLogLevelArgs{{{"level", ArgType::string, true}}};

constexpr std::array<ArgSpec, 3> kFaultArgs{{
    {"kind", ArgType::string, true},
    {"target", ArgType::string, false},
    {"code", ArgType::number, false},
}};

constexpr std::array<ArgSpec, 3> kOutputArgs{{
    {"node", ArgType::string, true},
    {"object", ArgType::string, true},
    {"value", ArgType::number, true},
}};

constexpr std::array<CommandSpec, 14> kCommands{{
    {"status", {}, "supervisor state, estimate, command, timing"},
    {"walk", kWalkArgs, "walk with velocity vx, vy (m/s) and yaw rate wz (rad/s)"},
    {"stop", {}, "stop walking and stand"},
    {"estop", {}, "emergency stop: CiA 402 quick stop on every drive"},
    {"reset", {}, "leave damping: re-arm from the measured pose"},
    {"gains_list", kGainsListArgs, "list tunable parameters (optionally by name prefix)"},
    {"gains_get", kGainsGetArgs, "one parameter"},
    {"gains_set", kGainsSetArgs, "set several parameters together (all or none)"},
    {"gains_save", kGainsSaveArgs, "write the parameters to a YAML file"},
    {"gains_load", kGainsLoadArgs, "read parameters from a YAML file"},
    {"bus", {}, "bus loads and error counters"},
    {"log_level", kLogLevelArgs, "set the daemon's log level"},
    {"fault", kFaultArgs,
     "inject a fault (drive_fault, silence, bus_off, imu_fault) or clear them; only with "
     "testing.fault_injection"},
    {"output", kOutputArgs,
     "set an output (bus plan nodes[].rpdo object) of a node of role other, sent every cycle"},
}};

constexpr std::array<std::string_view, 7> kLogLevels{"trace", "debug",    "info", "warn",
                                                     "error", "critical", "off"};

std::string type_name(const json& j) {
  if (j.is_number()) return "number";
  if (j.is_boolean()) return "boolean";
  return j.type_name();  // null, object, array, string
}

// A short rendering of a value for error messages.
std::string quoted(const json& j) {
  std::string text = j.dump(-1, ' ', false, json::error_handler_t::replace);
  if (text.size() > 60) text = text.substr(0, 57) + "...";
  return text;
}

std::string expected_list(std::span<const ArgSpec> args) {
  if (args.empty()) return "no arguments";
  std::string out;
  for (const ArgSpec& a : args) {
    if (!out.empty()) out += ", ";
    out += a.name;
  }
  return out;
}

std::string command_list() {
  std::string out;
  for (const CommandSpec& c : kCommands) {
    if (!out.empty()) out += ", ";
    out += c.name;
  }
  return out;
}

std::string level_list() {
  std::string out;
  for (std::string_view l : kLogLevels) {
    if (!out.empty()) out += ", ";
    out += l;
  }
  return out;
}

[[noreturn]] void fail(ErrorCode code, const std::string& message) {
  throw RequestError(code, message);
}

void check_arg(const CommandSpec& cmd, const ArgSpec& spec, const json& value) {
  const std::string where = std::string(cmd.name) + ": args." + std::string(spec.name);
  switch (spec.type) {
    case ArgType::number:
      if (!value.is_number()) {
        fail(ErrorCode::bad_request,
             where + " must be a number, got " + type_name(value) + " " + quoted(value));
      }
      return;
    case ArgType::string:
      if (!value.is_string()) {
        fail(ErrorCode::bad_request,
             where + " must be a string, got " + type_name(value) + " " + quoted(value));
      }
      return;
    case ArgType::gain_values:
      if (!value.is_object()) {
        fail(ErrorCode::bad_request, where + " must be an object {name: number|bool, ...}, got " +
                                         type_name(value) + " " + quoted(value));
      }
      if (value.empty())
        fail(ErrorCode::invalid_argument, where + " is empty; expected at least one name: value");
      for (const auto& [name, v] : value.items()) {
        if (!v.is_number() && !v.is_boolean()) {
          std::string message = where;
          message += '.';
          message += name;
          message += " must be a number or a boolean, got " + type_name(v) + " " + quoted(v);
          fail(ErrorCode::bad_request, message);
        }
      }
      return;
  }
}

}  // namespace

std::string_view error_code_name(ErrorCode code) noexcept {
  for (const auto& [c, name] : kErrorNames)
    if (c == code) return name;
  return "internal";
}

std::optional<ErrorCode> parse_error_code(std::string_view name) noexcept {
  for (const auto& [c, n] : kErrorNames)
    if (n == name) return c;
  return std::nullopt;
}

std::span<const CommandSpec> commands() noexcept {
  return kCommands;
}

const CommandSpec* find_command(std::string_view name) noexcept {
  const auto it = std::find_if(kCommands.begin(), kCommands.end(),
                               [&](const CommandSpec& c) { return c.name == name; });
  return it == kCommands.end() ? nullptr : &*it;
}

std::span<const std::string_view> log_levels() noexcept {
  return kLogLevels;
}

Request parse_request(std::string_view line, json& id) {
  id = nullptr;
  json j = json::parse(line.begin(), line.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    fail(ErrorCode::bad_request,
         "request is not valid JSON; expected one object per line like {\"cmd\": \"status\"}");
  }
  if (!j.is_object())
    fail(ErrorCode::bad_request, "request must be a JSON object, got " + type_name(j));
  if (const auto it = j.find("id"); it != j.end()) id = *it;

  const auto cmd_it = j.find("cmd");
  if (cmd_it == j.end()) fail(ErrorCode::bad_request, "request has no \"cmd\" field");
  if (!cmd_it->is_string()) {
    fail(ErrorCode::bad_request,
         "\"cmd\" must be a string, got " + type_name(*cmd_it) + " " + quoted(*cmd_it));
  }
  Request request;
  request.cmd = cmd_it->get<std::string>();
  request.id = id;
  const CommandSpec* spec = find_command(request.cmd);
  if (spec == nullptr) {
    fail(ErrorCode::unknown_command,
         "unknown command '" + request.cmd + "'; expected one of " + command_list());
  }

  if (const auto args_it = j.find("args"); args_it != j.end() && !args_it->is_null()) {
    if (!args_it->is_object()) {
      fail(ErrorCode::bad_request, request.cmd + ": \"args\" must be an object, got " +
                                       type_name(*args_it) + " " + quoted(*args_it));
    }
    request.args = std::move(*args_it);
  }
  for (const auto& item : request.args.items()) {
    const std::string& name = item.key();
    const json& value = item.value();
    const auto it = std::find_if(spec->args.begin(), spec->args.end(),
                                 [&](const ArgSpec& a) { return a.name == name; });
    if (it == spec->args.end()) {
      fail(ErrorCode::invalid_argument, request.cmd + ": unknown argument '" + name +
                                            "'; expected " + expected_list(spec->args));
    }
    check_arg(*spec, *it, value);
  }
  for (const ArgSpec& a : spec->args) {
    if (a.required && !request.args.contains(a.name)) {
      fail(ErrorCode::bad_request,
           request.cmd + ": missing required argument args." + std::string(a.name));
    }
  }
  if (request.cmd == "walk") {
    for (const ArgSpec& a : kWalkArgs)
      if (!request.args.contains(a.name)) request.args[std::string(a.name)] = 0.0;
  } else if (request.cmd == "log_level") {
    const auto level = request.args["level"].get<std::string>();
    if (std::find(kLogLevels.begin(), kLogLevels.end(), level) == kLogLevels.end()) {
      fail(ErrorCode::invalid_argument,
           "log_level: unknown level '" + level + "'; expected one of " + level_list());
    }
  }
  return request;
}

json make_ok_response(json result, const json& id) {
  json r = {{"ok", true}, {"result", std::move(result)}};
  if (!id.is_null()) r["id"] = id;
  return r;
}

json make_error_response(ErrorCode code, std::string_view message, const json& id) {
  json r = {{"ok", false},
            {"error", {{"code", error_code_name(code)}, {"message", std::string(message)}}}};
  if (!id.is_null()) r["id"] = id;
  return r;
}

json run_handler(const Request& request, const RequestHandler& handler) {
  const json& id = request.id;
  try {
    json result = handler ? handler(request) : json::object();
    if (result.is_null()) result = json::object();
    if (!result.is_object()) {
      return make_error_response(
          ErrorCode::internal,
          request.cmd + ": the handler returned a " + type_name(result) + " instead of an object",
          id);
    }
    return make_ok_response(std::move(result), id);
  } catch (const RequestError& e) {
    return make_error_response(e.code, e.what(), id);
  } catch (const std::exception& e) {
    return make_error_response(ErrorCode::internal, request.cmd + ": " + e.what(), id);
  } catch (...) {
    return make_error_response(ErrorCode::internal, request.cmd + ": unknown exception", id);
  }
}

json respond(std::string_view line, const PeerCredentials& peer, const RequestHandler& handler) {
  json id;
  Request request;
  try {
    request = parse_request(line, id);
  } catch (const RequestError& e) {
    return make_error_response(e.code, e.what(), id);
  }
  request.peer = peer;
  return run_handler(request, handler);
}

std::string to_line(const json& message) {
  std::string line = message.dump(-1, ' ', false, json::error_handler_t::replace);
  line += '\n';
  return line;
}

}  // namespace comand::daemon
