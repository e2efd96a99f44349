// comanctl: command and tune a running comand daemon over its control socket (docs/comanctl.md).
//
//   comanctl [--socket PATH] [--json] [--timeout-ms MS] <command>
//     status | walk [--vx X] [--vy Y] [--wz Z] | stop | estop | reset | bus | log-level LEVEL
//     gains list [PREFIX] | gains get NAME | gains set NAME=VALUE... | gains save [PATH]
//     gains load PATH
//     fault drive-fault JOINT | fault silence NODE | fault bus-off BUS | fault imu-fault [--code C]
//     fault imu-bad-data | fault clear        (testing only: the daemon refuses unless testing.fault_injection)
//     output NODE OBJECT VALUE                (an output of a node of role other: bus plan nodes[].rpdo)
//     calibrate --bus-plan PLAN [--pose POSE] [--out FILE] [--interface-prefix P] [--emulate] [--dry-run]
//                                             (no daemon: with comand stopped, talks to the drives itself)
//
// Exit codes (daemon/tools/tool_cli.hpp): 0 ok, 1 the daemon refused the request, 2 bad command
// line, 3 cannot reach the daemon (not running, timeout, malformed response).
//
// Human output rounds real numbers to 6 significant digits and shows integer and boolean
// parameters' bounds as integers and false/true; --json prints the daemon's result unchanged.

#include "daemon/control_client.hpp"
#include "daemon/control_protocol.hpp"
#include "daemon/tools/comanctl_calibrate.hpp"
#include "daemon/tools/tool_cli.hpp"

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace {

using comand::daemon::ClientError;
using comand::daemon::ControlClient;
using comand::daemon::RemoteError;
using nlohmann::json;

constexpr int kExitRefused = comand::tools::kExitInput;
constexpr int kExitUnreachable = 3;

// A bad command line found after parsing (NAME=VALUE syntax): exit code 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// ---- parsing NAME=VALUE ------------------------------------------------------------------------

json parse_gain_value(const std::string& name, const std::string& text) {
  if (text == "true") return true;
  if (text == "false") return false;
  if (!text.empty()) {
    std::int64_t i = 0;
    const char* last = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), last, i);
    if (ec == std::errc() && ptr == last) return i;  // integers stay integers (counts, indices)
    errno = 0;
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (end == text.c_str() + text.size() && errno == 0 && std::isfinite(v)) return v;
  }
  throw UsageError("gains set: value of '" + name + "' must be a number or true/false, got '" +
                   text + "'");
}

json parse_assignments(const std::vector<std::string>& items) {
  json values = json::object();
  for (const std::string& item : items) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0)
      throw UsageError("gains set: expected NAME=VALUE, got '" + item + "'");
    const std::string name = item.substr(0, eq);
    if (values.contains(name)) throw UsageError("gains set: '" + name + "' is given twice");
    values[name] = parse_gain_value(name, item.substr(eq + 1));
  }
  return values;
}

// ---- rendering ---------------------------------------------------------------------------------

// Display width of UTF-8 text (code points; good enough for names, units and docs).
std::size_t width(const std::string& s) {
  return static_cast<std::size_t>(std::count_if(
      s.begin(), s.end(), [](char c) { return (static_cast<unsigned char>(c) & 0xC0) != 0x80; }));
}

std::string text(const json& v);

// A real number for people: 6 significant digits, trailing zeros dropped, no exponent between
// 1e-4 and 1e15 (40.77499999999999 -> 40.775, 1000000.0 -> 1000000, 2.5e-05 -> 2.5e-05).
std::string format_real(double v) {
  if (!std::isfinite(v)) return std::isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf");
  if (v == 0.0) return "0";
  const double a = std::fabs(v);
  char buf[64];
  if (a >= 1e-4 && a < 1e15) {
    const int digits_before = static_cast<int>(std::floor(std::log10(a))) + 1;
    const int decimals = std::max(0, 6 - digits_before);
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
    std::string out = buf;
    if (out.find('.') != std::string::npos) {
      while (out.back() == '0') out.pop_back();
      if (out.back() == '.') out.pop_back();
    }
    if (out == "-0") out = "0";
    return out;
  }
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

// Integer and boolean parameters carry real bounds on the wire (the registry stores doubles):
// `parent`'s `key` shown as an integer or false/true when `parent` is such a parameter.
json display_value(const json& parent, const std::string& key, const json& value) {
  if (!value.is_number_float() || (key != "min" && key != "max" && key != "default")) return value;
  const auto kind = parent.find("kind");
  if (kind == parent.end() || !kind->is_string()) return value;
  const double v = value.get<double>();
  if (*kind == "boolean") return v != 0.0;
  if (*kind == "integer" && std::isfinite(v) && std::fabs(v) < 9e18)
    return static_cast<std::int64_t>(std::llround(v));
  return value;
}

std::string inline_array(const json& a) {
  std::string out = "[";
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (k) out += ", ";
    out += a[k].is_string() ? a[k].dump() : text(a[k]);
  }
  return out + "]";
}

std::string text(const json& v) {
  if (v.is_null()) return "-";
  if (v.is_string()) return v.get<std::string>();
  if (v.is_array()) return inline_array(v);
  if (v.is_number_float()) return format_real(v.get<double>());
  return v.dump(-1, ' ', false, json::error_handler_t::replace);  // integers, booleans, objects
}

bool is_table(const json& v) {
  return v.is_array() && !v.empty() &&
         std::all_of(v.begin(), v.end(), [](const json& e) { return e.is_object(); });
}

using Row = std::vector<std::pair<std::string, std::string>>;

// Nested objects flattened with dots: {"com": {"x": 1}} -> ("com.x", "1"). Arrays of objects are
// set aside in `tables` (when given) or shown inline.
void flatten(const json& object, const std::string& prefix, Row& rows,
             std::vector<std::pair<std::string, const json*>>* tables) {
  for (const auto& [key, value] : object.items()) {
    std::string name = prefix;
    if (!name.empty()) name += '.';
    name += key;
    if (value.is_object() && !value.empty()) {
      flatten(value, name, rows, tables);
    } else if (tables != nullptr && is_table(value)) {
      tables->emplace_back(name, &value);
    } else {
      rows.emplace_back(name, value.is_object() ? "{}" : text(display_value(object, key, value)));
    }
  }
}

void print_pairs(const Row& rows) {
  std::size_t w = 0;
  for (const auto& r : rows) w = std::max(w, width(r.first));
  for (const auto& [key, value] : rows)
    std::cout << key << std::string(w - width(key) + 2, ' ') << value << '\n';
}

// Columns: the usual leading keys in a fixed order, then the others as first seen, docs last.
std::vector<std::string> column_order(const std::vector<Row>& rows) {
  static const std::vector<std::string> kFirst = {"name", "id",  "value",  "unit",
                                                  "min",  "max", "default"};
  static const std::vector<std::string> kLast = {"doc", "description"};
  std::vector<std::string> seen;
  for (const Row& r : rows) {
    for (const auto& cell : r)
      if (std::find(seen.begin(), seen.end(), cell.first) == seen.end()) seen.push_back(cell.first);
  }
  std::vector<std::string> columns;
  for (const auto& k : kFirst)
    if (std::find(seen.begin(), seen.end(), k) != seen.end()) columns.push_back(k);
  for (const auto& k : seen) {
    if (std::find(kFirst.begin(), kFirst.end(), k) == kFirst.end() &&
        std::find(kLast.begin(), kLast.end(), k) == kLast.end())
      columns.push_back(k);
  }
  for (const auto& k : kLast)
    if (std::find(seen.begin(), seen.end(), k) != seen.end()) columns.push_back(k);
  return columns;
}

void print_table(const json& array) {
  std::vector<Row> rows;
  for (const json& element : array) {
    Row r;
    flatten(element, "", r, nullptr);
    rows.push_back(std::move(r));
  }
  const std::vector<std::string> columns = column_order(rows);
  std::vector<std::vector<std::string>> cells;
  std::vector<std::size_t> w(columns.size());
  for (std::size_t c = 0; c < columns.size(); ++c) w[c] = width(columns[c]);
  for (const Row& r : rows) {
    std::vector<std::string> line(columns.size(), "");
    for (const auto& [key, value] : r) {
      const auto c = static_cast<std::size_t>(std::find(columns.begin(), columns.end(), key) -
                                              columns.begin());
      line[c] = value;
      w[c] = std::max(w[c], width(value));
    }
    cells.push_back(std::move(line));
  }
  auto print_line = [&](const std::vector<std::string>& line) {
    std::string out;
    for (std::size_t c = 0; c < line.size(); ++c) {
      out += line[c];
      if (c + 1 < line.size()) out += std::string(w[c] - width(line[c]) + 2, ' ');
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    std::cout << out << '\n';
  };
  print_line(columns);
  for (const auto& line : cells) print_line(line);
}

// VALUE of `comanctl output`: a finite number, or an integer in 0x hex.
double parse_output_value(const std::string& text) {
  const bool hex = text.size() > 2 && text[0] == '0' && (text[1] == 'x' || text[1] == 'X');
  if (hex) {
    std::uint64_t v = 0;
    const char* end = text.data() + text.size();
    const auto r = std::from_chars(text.data() + 2, end, v, 16);
    if (r.ec != std::errc() || r.ptr != end || v > 0xFFFFFFFFULL) {
      throw UsageError("output: VALUE '" + text + "' is not a hex integer 0x0..0xFFFFFFFF");
    }
    return static_cast<double>(v);
  }
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno == ERANGE || !std::isfinite(v)) {
    throw UsageError("output: VALUE '" + text + "' is not a finite number");
  }
  return v;
}

void print_human(const json& result) {
  Row rows;
  std::vector<std::pair<std::string, const json*>> tables;
  flatten(result, "", rows, &tables);
  if (rows.empty() && tables.empty()) {
    std::cout << "ok\n";
    return;
  }
  print_pairs(rows);
  const bool headings = !rows.empty() || tables.size() > 1;
  for (std::size_t k = 0; k < tables.size(); ++k) {
    if (!rows.empty() || k > 0) std::cout << '\n';
    if (headings) std::cout << tables[k].first << ":\n";
    print_table(*tables[k].second);
  }
}

}  // namespace

static int run_comanctl(int argc, char** argv) {
  CLI::App app{"Command and tune a running comand walking controller.", "comanctl"};
  app.footer(
      "Exit codes: 0 ok, 1 the daemon refused the request, 2 bad command line, 3 cannot reach the "
      "daemon.");
  std::string socket = comand::daemon::default_socket_path().string();
  bool json_output = false;
  int timeout_ms = 2000;
  app.add_option("--socket", socket, "control socket (env COMAND_SOCKET)")->capture_default_str();
  app.add_flag("--json", json_output, "print the result as JSON");
  app.add_option("--timeout-ms", timeout_ms, "how long to wait for the daemon")
      ->check(CLI::Range(1, 3600000))
      ->capture_default_str();
  comand::tools::init_app(app, "comanctl");
  app.require_subcommand(1);
  app.fallthrough();  // global options are accepted after the subcommand too

  auto* status = app.add_subcommand("status", "supervisor state, estimate, command, timing");
  auto* walk = app.add_subcommand("walk", "walk at a velocity (unset components are 0)");
  double vx = 0.0;
  double vy = 0.0;
  double wz = 0.0;
  walk->add_option("--vx", vx, "forward velocity, m/s");
  walk->add_option("--vy", vy, "lateral velocity, m/s");
  walk->add_option("--wz", wz, "yaw rate, rad/s");
  auto* stop = app.add_subcommand("stop", "stop walking and stand");
  auto* estop = app.add_subcommand("estop", "emergency stop (CiA 402 quick stop)");
  auto* reset = app.add_subcommand("reset", "leave damping: re-arm from the measured pose");
  auto* bus = app.add_subcommand("bus", "bus loads and error counters");
  auto* log_level = app.add_subcommand("log-level", "set the daemon's log level");
  std::string level;
  std::vector<std::string> levels;
  for (std::string_view l : comand::daemon::log_levels()) levels.emplace_back(l);
  log_level->add_option("LEVEL", level, "trace|debug|info|warn|error|critical|off")
      ->required()
      ->check(CLI::IsMember(levels));

  auto* gains = app.add_subcommand("gains", "list, read, set, save and load parameters");
  gains->require_subcommand(1);
  auto* gains_list = gains->add_subcommand("list", "list parameters (optionally by name prefix)");
  std::optional<std::string> prefix;
  gains_list->add_option("PREFIX", prefix, "only names starting with this");
  auto* gains_get = gains->add_subcommand("get", "show one parameter");
  std::string name;
  gains_get->add_option("NAME", name, "parameter name")->required();
  auto* gains_set = gains->add_subcommand("set", "set parameters together (all or none)");
  std::vector<std::string> assignments;
  gains_set->add_option("NAME=VALUE", assignments, "number or true/false")->required();
  auto* gains_save = gains->add_subcommand("save", "write parameters to YAML (default: daemon's)");
  std::optional<std::string> save_path;
  gains_save->add_option("PATH", save_path, "file to write");
  auto* gains_load = gains->add_subcommand("load", "read parameters from a YAML file");
  std::string load_path;
  gains_load->add_option("PATH", load_path, "file to read")->required();

  auto* fault = app.add_subcommand(
      "fault", "inject a fault into the daemon's view of the buses (test setups only)");
  fault->footer("The daemon refuses this unless its configuration says testing: {fault_injection: true}.");
  std::string fault_kind;
  std::optional<std::string> fault_target;
  std::optional<int> fault_code;
  fault->add_option("KIND", fault_kind,
                    "drive-fault JOINT | silence JOINT-or-IMU | bus-off BUS | imu-fault | imu-bad-data | clear")
      ->required()
      ->check(CLI::IsMember({"drive-fault", "silence", "bus-off", "imu-fault", "imu-bad-data", "clear"}));
  fault->add_option("TARGET", fault_target, "joint, node or bus name");
  fault->add_option("--code", fault_code, "imu-fault: EMCY error code (default 0x5000)")
      ->check(CLI::Range(1, 65535));

  auto* output = app.add_subcommand(
      "output", "set an output of a node of role other (its bus plan rpdo), sent every cycle");
  output->footer(
      "OBJECT is \"0xIIII:SS\" as in the bus plan's rpdo; VALUE a number (decimal, or 0x hex for "
      "integers). The daemon checks the node, the object (in its EDS, writable, mapped) and the "
      "range (the EDS's LowLimit/HighLimit, else the data type's).");
  std::string output_node, output_object, output_value;
  output->add_option("NODE", output_node, "node name (bus plan nodes[].name)")->required();
  output->add_option("OBJECT", output_object, "object \"0xIIII:SS\"")->required();
  output->add_option("VALUE", output_value, "the value")->required();

  auto* calibrate = app.add_subcommand(
      "calibrate", "store joint offsets from a known pose (comand stopped: talks to the drives itself)");
  comand::tools::CalibrateArgs cal;
  calibrate->add_option("--bus-plan", cal.plan, "bus plan YAML")->required();
  calibrate->add_option("--pose", cal.pose, "pose YAML {joints: {NAME: rad}} (default: every joint at 0)");
  calibrate->add_option("--out", cal.out, "offsets file to write (default: the plan's offsets_file)");
  calibrate->add_option("--interface-prefix", cal.interface_prefix, "plan bus k on interface PREFIX<k>");
  calibrate->add_flag("--emulate", cal.emulate, "emulated drives at the pose instead of the CAN buses (dry run)");
  calibrate->add_flag("--dry-run", cal.dry_run, "print the offsets, write nothing");

  std::string cmd;
  json args = json::object();
  if (const auto rc = comand::tools::parse(app, "comanctl", argc, argv)) return *rc;
  if (*calibrate) return comand::tools::run_calibrate(cal);
  try {
    // Paths are resolved here: the daemon's working directory is not the user's.
    const auto absolute = [](const std::string& p) {
      return std::filesystem::absolute(p).lexically_normal().string();
    };
    if (*status) {
      cmd = "status";
    } else if (*walk) {
      cmd = "walk";
      for (const auto& [flag, v] : {std::pair{"--vx", vx}, {"--vy", vy}, {"--wz", wz}}) {
        if (!std::isfinite(v)) {
          throw UsageError(std::string("walk: ") + flag + " must be a finite number, got " +
                           std::to_string(v));
        }
      }
      args = {{"vx", vx}, {"vy", vy}, {"wz", wz}};
    } else if (*stop) {
      cmd = "stop";
    } else if (*estop) {
      cmd = "estop";
    } else if (*reset) {
      cmd = "reset";
    } else if (*bus) {
      cmd = "bus";
    } else if (*log_level) {
      cmd = "log_level";
      args = {{"level", level}};
    } else if (*gains_list) {
      cmd = "gains_list";
      if (prefix) args["prefix"] = *prefix;
    } else if (*gains_get) {
      cmd = "gains_get";
      args = {{"name", name}};
    } else if (*gains_set) {
      cmd = "gains_set";
      args = {{"values", parse_assignments(assignments)}};
    } else if (*gains_save) {
      cmd = "gains_save";
      if (save_path) args["path"] = absolute(*save_path);
    } else if (*gains_load) {
      cmd = "gains_load";
      args = {{"path", absolute(load_path)}};
    } else if (*fault) {
      cmd = "fault";
      std::string kind = fault_kind;
      std::replace(kind.begin(), kind.end(), '-', '_');
      const bool needs_target = kind == "drive_fault" || kind == "silence" || kind == "bus_off";
      if (needs_target && !fault_target) throw UsageError("fault " + fault_kind + ": TARGET is required");
      if (kind == "clear" && fault_target)
        throw UsageError("fault " + fault_kind + ": takes no TARGET, got '" + *fault_target + "'");
      if (fault_code && kind != "imu_fault") throw UsageError("fault " + fault_kind + ": --code is only for imu-fault");
      args = {{"kind", kind}};
      if (fault_target) args["target"] = *fault_target;
      if (fault_code) args["code"] = *fault_code;
    } else if (*output) {
      cmd = "output";
      args = {{"node", output_node}, {"object", output_object}, {"value", parse_output_value(output_value)}};
    }
  } catch (const UsageError& e) {
    return comand::tools::usage_error("comanctl", e.what());
  }

  try {
    ControlClient client(socket, std::chrono::milliseconds(timeout_ms));
    const json result = client.call(cmd, std::move(args));
    if (json_output) {
      std::cout << result.dump(2, ' ', false, json::error_handler_t::replace) << '\n';
    } else {
      print_human(result);
    }
    return 0;
  } catch (const RemoteError& e) {
    std::cerr << "comanctl: " << e.code << ": " << e.what() << '\n';
    return kExitRefused;
  } catch (const ClientError& e) {
    std::cerr << "comanctl: " << e.what() << '\n';
    return kExitUnreachable;
  }
}

int main(int argc, char** argv) {
  try {
    return run_comanctl(argc, argv);
  } catch (const std::exception& e) {  // not expected: a failing file system call, no memory
    std::cerr << "comanctl: " << e.what() << '\n';
    return kExitUnreachable;
  }
}
