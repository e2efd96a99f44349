#include "daemon/daemon_config.hpp"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <initializer_list>
#include <set>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace comand::daemon {

const char* to_string(Backend b) noexcept {
  switch (b) {
    case Backend::kInprocSim:
      return "inproc_sim";
    case Backend::kSocketCan:
      return "socketcan";
  }
  return "?";
}

bool is_loopback_address(const std::string& a) noexcept {
  return a == "localhost" || a == "::1" || a.rfind("127.", 0) == 0;
}

namespace {

namespace fs = std::filesystem;

constexpr std::initializer_list<const char*> kLogLevels{"trace", "debug", "info",    "warn",
                                                        "error", "critical", "off"};

class Reader {
 public:
  explicit Reader(fs::path origin) : origin_(std::move(origin)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(origin_.string() + ": key '" + key + "': " + what);
  }

  static std::string shown(const YAML::Node& n) {
    if (n.IsScalar()) return "'" + n.Scalar() + "'";
    if (n.IsSequence()) return "a list";
    if (n.IsMap()) return "a map";
    return "null";
  }

  void only_keys(const YAML::Node& map, const std::string& prefix,
                 std::initializer_list<const char*> keys) const {
    for (const auto& kv : map) {
      const std::string k = kv.first.as<std::string>();
      bool known = false;
      std::string list;
      for (const char* a : keys) {
        known = known || k == a;
        list += std::string(list.empty() ? "" : ", ") + a;
      }
      if (!known) fail(prefix + k, "unknown key (expected one of: " + list + ")");
    }
  }

  YAML::Node map(const YAML::Node& parent, const std::string& prefix, const char* key) const {
    const YAML::Node n = parent[key];
    if (n && !n.IsMap()) fail(prefix + key, "expected a map, got " + shown(n));
    return n;
  }

  std::string string(const YAML::Node& n, const std::string& key) const {
    if (!n.IsScalar() || n.Scalar().empty()) fail(key, "expected a non-empty string, got " + shown(n));
    return n.Scalar();
  }

  double number(const YAML::Node& n, const std::string& key, double lo, double hi,
                const char* unit) const {
    const std::string expected = "a number in [" + fmt(lo) + ", " + fmt(hi) + "]" +
                                 (unit[0] != '\0' ? std::string(" ") + unit : "");
    if (!n.IsScalar()) fail(key, "expected " + expected + ", got " + shown(n));
    double v = 0.0;
    const std::string& t = n.Scalar();
    const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size() || !std::isfinite(v) || v < lo || v > hi)
      fail(key, "expected " + expected + ", got '" + t + "'");
    return v;
  }

  long integer(const YAML::Node& n, const std::string& key, long lo, long hi) const {
    const std::string expected = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!n.IsScalar()) fail(key, "expected " + expected + ", got " + shown(n));
    long v = 0;
    const std::string& t = n.Scalar();
    int base = 10;
    const char* first = t.data();
    if (t.size() > 1 && t[0] == '0' && t.find_first_not_of("01234567") == std::string::npos) {
      base = 8;  // 0660 style modes
    }
    const auto r = std::from_chars(first, t.data() + t.size(), v, base);
    if (r.ec != std::errc() || r.ptr != t.data() + t.size() || v < lo || v > hi)
      fail(key, "expected " + expected + ", got '" + t + "'");
    return v;
  }

  bool boolean(const YAML::Node& n, const std::string& key) const {
    if (n.IsScalar()) {
      const std::string& t = n.Scalar();
      if (t == "true" || t == "yes" || t == "on") return true;
      if (t == "false" || t == "no" || t == "off") return false;
    }
    fail(key, "expected true or false, got " + shown(n));
  }

  fs::path path(const YAML::Node& n, const std::string& key, bool must_exist) const {
    fs::path p = string(n, key);
    if (p.is_relative()) p = origin_.parent_path() / p;
    p = p.lexically_normal();
    if (must_exist && !fs::exists(p)) fail(key, "file '" + p.string() + "' does not exist");
    return p;
  }

 private:
  static std::string fmt(double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  }
  fs::path origin_;
};

void check_duplicates(const YAML::Node& node, const std::string& prefix, const fs::path& origin) {
  if (node.IsMap()) {
    std::set<std::string> keys;
    for (const auto& kv : node) {
      const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : std::string("<complex key>");
      if (!keys.insert(key).second) {
        const YAML::Mark m = kv.first.Mark();
        throw std::runtime_error(origin.string() + ":" + std::to_string(m.line + 1) + ":" +
                                 std::to_string(m.column + 1) + ": key '" + prefix + key +
                                 "' is given twice");
      }
      check_duplicates(kv.second, prefix + key + ".", origin);
    }
  } else if (node.IsSequence()) {
    for (std::size_t i = 0; i < node.size(); ++i)
      check_duplicates(node[i], prefix + "[" + std::to_string(i) + "].", origin);
  }
}

}  // namespace

void reject_duplicate_keys(const std::string& yaml_text, const fs::path& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(origin.string() + ": not valid YAML: " + e.what());
  }
  check_duplicates(root, "", origin);
}

DaemonConfig parse_daemon_config(const std::string& yaml_text, const fs::path& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(origin.string() + ": not valid YAML: " + e.what());
  }
  if (!root.IsMap()) {
    throw std::runtime_error(origin.string() + ": expected a map at the top level, got " +
                             Reader::shown(root));
  }
  check_duplicates(root, "", origin);
  const Reader r(origin);
  r.only_keys(root, "", {"robot", "bus_plan", "controller_params", "backend", "simulation",
                         "interfaces", "period_s", "read_timeout_us", "realtime", "supervisor",
                         "damping", "control_socket", "gains_files", "telemetry", "testing", "viewer",
                         "log_level"});
  DaemonConfig c;
  c.source = origin;
  for (const char* required : {"robot", "backend"}) {
    if (!root[required]) r.fail(required, "missing (required)");
  }
  c.robot = r.path(root["robot"], "robot", true);
  // No bus_plan: one is generated from the robot description (daemon/bus_plan_generator.hpp).
  if (root["bus_plan"]) c.bus_plan = r.path(root["bus_plan"], "bus_plan", true);
  if (root["controller_params"]) {
    c.controller_params = r.path(root["controller_params"], "controller_params", true);
    std::ifstream in(c.controller_params);
    std::stringstream ss;
    ss << in.rdbuf();
    reject_duplicate_keys(ss.str(), c.controller_params);  // control/params merges a repeated map
  }
  const std::string backend = r.string(root["backend"], "backend");
  if (backend == "inproc_sim") {
    c.backend = Backend::kInprocSim;
  } else if (backend == "socketcan") {
    c.backend = Backend::kSocketCan;
  } else {
    r.fail("backend", "expected inproc_sim or socketcan, got '" + backend + "'");
  }
  if (const YAML::Node sim = r.map(root, "", "simulation")) {
    r.only_keys(sim, "simulation.", {"scenario"});
    if (sim["scenario"]) {
      c.scenario = r.path(sim["scenario"], "simulation.scenario", true);
      std::ifstream in(c.scenario);
      std::stringstream ss;
      ss << in.rdbuf();
      reject_duplicate_keys(ss.str(), c.scenario);  // the scenario loader keeps the first silently
    }
  }
  if (c.backend == Backend::kInprocSim && c.scenario.empty()) {
    r.fail("simulation.scenario", "missing (required with backend inproc_sim)");
  }
  if (c.backend == Backend::kSocketCan && root["simulation"]) {
    r.fail("simulation", "only valid with backend inproc_sim");
  }
  if (const YAML::Node ifs = r.map(root, "", "interfaces")) {
    for (const auto& kv : ifs) {
      const std::string bus = kv.first.as<std::string>();
      c.interfaces[bus] = r.string(kv.second, "interfaces." + bus);
    }
  }
  if (root["period_s"]) c.period_s = r.number(root["period_s"], "period_s", 1e-4, 0.1, "s");
  if (root["read_timeout_us"]) {
    c.read_timeout_us = r.integer(root["read_timeout_us"], "read_timeout_us", 0, 100000);
  }
  if (const YAML::Node rt = r.map(root, "", "realtime")) {
    r.only_keys(rt, "realtime.", {"priority", "cpu", "lock_memory"});
    if (rt["priority"]) c.realtime.priority = static_cast<int>(r.integer(rt["priority"], "realtime.priority", 0, 99));
    if (rt["cpu"]) c.realtime.cpu = static_cast<int>(r.integer(rt["cpu"], "realtime.cpu", -1, 1023));
    if (rt["lock_memory"]) c.realtime.lock_memory = r.boolean(rt["lock_memory"], "realtime.lock_memory");
  }
  if (const YAML::Node s = r.map(root, "", "supervisor")) {
    r.only_keys(s, "supervisor.", {"max_tilt_deg", "qp_failure_streak", "estimator_failure_streak",
                                   "deadline_miss_streak", "arm_ramp_s", "auto_arm",
                                   "deadline_window_cycles", "deadline_window_misses", "stall_timeout_s",
                                   "arm_timeout_s", "shutdown_stand_timeout_s", "shutdown_ramp_s"});
    SupervisorLimits& l = c.supervisor;
    if (s["max_tilt_deg"]) l.max_tilt_deg = r.number(s["max_tilt_deg"], "supervisor.max_tilt_deg", 1.0, 90.0, "deg");
    if (s["qp_failure_streak"])
      l.qp_failure_streak = static_cast<int>(r.integer(s["qp_failure_streak"], "supervisor.qp_failure_streak", 1, 1000));
    if (s["estimator_failure_streak"])
      l.estimator_failure_streak = static_cast<int>(
          r.integer(s["estimator_failure_streak"], "supervisor.estimator_failure_streak", 1, 1000));
    if (s["deadline_miss_streak"])
      l.deadline_miss_streak =
          static_cast<int>(r.integer(s["deadline_miss_streak"], "supervisor.deadline_miss_streak", 1, 100000));
    if (s["arm_ramp_s"]) l.arm_ramp_s = r.number(s["arm_ramp_s"], "supervisor.arm_ramp_s", 0.0, 10.0, "s");
    if (s["auto_arm"]) c.auto_arm = r.boolean(s["auto_arm"], "supervisor.auto_arm");
    if (s["deadline_window_cycles"])
      l.deadline_window_cycles = static_cast<int>(
          r.integer(s["deadline_window_cycles"], "supervisor.deadline_window_cycles", 1, kMaxDeadlineWindow));
    if (s["deadline_window_misses"])
      l.deadline_window_misses = static_cast<int>(
          r.integer(s["deadline_window_misses"], "supervisor.deadline_window_misses", 1, l.deadline_window_cycles));
    if (s["stall_timeout_s"])
      l.stall_timeout_s = r.number(s["stall_timeout_s"], "supervisor.stall_timeout_s", 0.001, 10.0, "s");
    if (s["arm_timeout_s"]) l.arm_timeout_s = r.number(s["arm_timeout_s"], "supervisor.arm_timeout_s", 0.01, 60.0, "s");
    if (s["shutdown_stand_timeout_s"])
      l.shutdown_stand_timeout_s =
          r.number(s["shutdown_stand_timeout_s"], "supervisor.shutdown_stand_timeout_s", 0.0, 60.0, "s");
    if (s["shutdown_ramp_s"])
      l.shutdown_ramp_s = r.number(s["shutdown_ramp_s"], "supervisor.shutdown_ramp_s", 0.0, 10.0, "s");
  }
  if (const YAML::Node d = r.map(root, "", "damping")) {
    r.only_keys(d, "damping.", {"kd_nm_s_rad", "max_torque_nm"});
    if (d["kd_nm_s_rad"]) c.damping.kd_nm_s_rad = r.number(d["kd_nm_s_rad"], "damping.kd_nm_s_rad", 0.0, 100.0, "N m s/rad");
    if (d["max_torque_nm"]) c.damping.max_torque_nm = r.number(d["max_torque_nm"], "damping.max_torque_nm", 0.0, 200.0, "N m");
  }
  if (const YAML::Node s = r.map(root, "", "control_socket")) {
    r.only_keys(s, "control_socket.", {"path", "mode", "group", "max_clients", "read_timeout_ms",
                                       "write_timeout_ms", "idle_timeout_ms"});
    if (s["path"]) {
      c.socket.path = r.string(s["path"], "control_socket.path");
      if (c.socket.path.is_relative()) r.fail("control_socket.path", "expected an absolute path, got '" + c.socket.path.string() + "'");
    }
    if (s["mode"]) c.socket.mode = static_cast<mode_t>(r.integer(s["mode"], "control_socket.mode", 0, 0777));
    if (s["group"]) c.socket.group = r.string(s["group"], "control_socket.group");
    if (s["max_clients"])
      c.socket.max_clients = static_cast<int>(r.integer(s["max_clients"], "control_socket.max_clients", 1, 1024));
    for (auto [key, field] : {std::pair{"read_timeout_ms", &c.socket.read_timeout_ms},
                              std::pair{"write_timeout_ms", &c.socket.write_timeout_ms},
                              std::pair{"idle_timeout_ms", &c.socket.idle_timeout_ms}}) {
      if (s[key])
        *field = static_cast<int>(r.integer(s[key], std::string("control_socket.") + key, 10, 3600000));
    }
  }
  if (const YAML::Node g = r.map(root, "", "gains_files")) {
    r.only_keys(g, "gains_files.", {"directories", "max_bytes"});
    if (const YAML::Node d = g["directories"]) {
      if (!d.IsSequence()) r.fail("gains_files.directories", "expected a list of directories, got " + Reader::shown(d));
      for (std::size_t i = 0; i < d.size(); ++i) {
        const std::string key = "gains_files.directories[" + std::to_string(i) + "]";
        fs::path dir = fs::absolute(r.path(d[i], key, false)).lexically_normal();
        if (!dir.has_filename()) dir = dir.parent_path();
        c.gains_files.directories.push_back(dir);
      }
    }
    if (g["max_bytes"])
      c.gains_files.max_bytes = static_cast<std::size_t>(r.integer(g["max_bytes"], "gains_files.max_bytes", 1024, 16 << 20));
  } else if (!c.controller_params.empty()) {
    c.gains_files.directories.push_back(fs::absolute(c.controller_params).lexically_normal().parent_path());
  }
  if (const YAML::Node t = r.map(root, "", "telemetry")) {
    r.only_keys(t, "telemetry.", {"enabled", "directory", "max_file_mb", "max_files", "decimation"});
    if (t["enabled"]) c.telemetry.enabled = r.boolean(t["enabled"], "telemetry.enabled");
    if (t["directory"]) {
      c.telemetry.directory = r.string(t["directory"], "telemetry.directory");
      if (c.telemetry.directory.is_relative())
        r.fail("telemetry.directory", "expected an absolute path, got '" + c.telemetry.directory.string() + "'");
    }
    if (t["max_file_mb"]) c.telemetry.max_file_mb = static_cast<std::size_t>(r.integer(t["max_file_mb"], "telemetry.max_file_mb", 1, 100000));
    if (t["max_files"]) c.telemetry.max_files = static_cast<int>(r.integer(t["max_files"], "telemetry.max_files", 1, 1000));
    if (t["decimation"]) c.telemetry.decimation = static_cast<int>(r.integer(t["decimation"], "telemetry.decimation", 1, 100000));
  }
  if (const YAML::Node t = r.map(root, "", "testing")) {
    r.only_keys(t, "testing.", {"fault_injection"});
    if (t["fault_injection"]) c.testing.fault_injection = r.boolean(t["fault_injection"], "testing.fault_injection");
  }
  if (const YAML::Node v = r.map(root, "", "viewer")) {
    r.only_keys(v, "viewer.", {"enabled", "address", "port", "token", "read_only", "web_root",
                               "rate_hz", "max_clients"});
    ViewerConfig& w = c.viewer;
    if (v["enabled"]) w.enabled = r.boolean(v["enabled"], "viewer.enabled");
    if (v["address"]) w.address = r.string(v["address"], "viewer.address");
    if (v["port"]) w.port = static_cast<int>(r.integer(v["port"], "viewer.port", 0, 65535));
    if (v["token"]) {
      w.token = r.string(v["token"], "viewer.token");
      if (w.token.size() < 16 || w.token.find_first_of(" ;,=&\"'") != std::string::npos) {
        r.fail("viewer.token", "expected at least 16 characters without spaces or ;,=&\"' (got " +
                                   std::to_string(w.token.size()) + " characters)");
      }
    }
    if (v["read_only"]) w.read_only = r.boolean(v["read_only"], "viewer.read_only");
    if (v["web_root"]) w.web_root = r.path(v["web_root"], "viewer.web_root", true);
    if (v["rate_hz"]) w.rate_hz = r.number(v["rate_hz"], "viewer.rate_hz", 1.0, 200.0, "Hz");
    if (v["max_clients"]) w.max_clients = static_cast<int>(r.integer(v["max_clients"], "viewer.max_clients", 1, 64));
    if (w.enabled && w.web_root.empty()) r.fail("viewer.web_root", "missing (required when viewer.enabled is true)");
    if (w.enabled && !fs::exists(w.web_root / "index.html")) {
      r.fail("viewer.web_root", "'" + w.web_root.string() + "' has no index.html");
    }
    if (w.enabled && !is_loopback_address(w.address) && w.token.empty()) {
      r.fail("viewer.token", "missing: required when viewer.address ('" + w.address +
                                 "') is not a loopback address");
    }
  }
  if (root["log_level"]) {
    c.log_level = r.string(root["log_level"], "log_level");
    bool ok = false;
    std::string list;
    for (const char* l : kLogLevels) {
      ok = ok || c.log_level == l;
      list += std::string(list.empty() ? "" : ", ") + l;
    }
    if (!ok) r.fail("log_level", "expected one of " + list + ", got '" + c.log_level + "'");
  }
  return c;
}

DaemonConfig load_daemon_config(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("config file '" + file.string() + "' cannot be read (does it exist?)");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_daemon_config(ss.str(), file);
}

}  // namespace comand::daemon
