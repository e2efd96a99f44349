#include "daemon/sim_config.hpp"

#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;

constexpr std::array<const char*, 7> kLogLevels{"trace", "debug",    "info", "warn",
                                                "error", "critical", "off"};

[[noreturn]] void fail_key(const fs::path& file, const std::string& key, const std::string& what) {
  throw std::runtime_error(file.string() + ": key '" + key + "': " + what);
}

std::string show(const YAML::Node& n) {
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a list";
  if (n.IsMap()) return "a map";
  return "null";
}

std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

std::string scalar_string(const fs::path& file, const std::string& key, const YAML::Node& n) {
  if (!n.IsScalar() || n.Scalar().empty())
    fail_key(file, key, "expected a non-empty string, got " + show(n));
  return n.Scalar();
}

template <std::size_t N>
void check_keys(const fs::path& file, const std::string& prefix, const YAML::Node& map,
                const std::array<const char*, N>& keys) {
  for (const auto& kv : map) {
    const std::string k = kv.first.as<std::string>();
    bool known = false;
    for (const char* a : keys) known = known || k == a;
    if (!known) {
      std::string list;
      for (const char* a : keys) list += std::string(list.empty() ? "" : ", ") + a;
      fail_key(file, prefix + k, "unknown key (expected one of: " + list + ")");
    }
  }
}

// A number in [lo, hi]; `what` says what it is, in the error.
double number(const fs::path& file, const std::string& key, const YAML::Node& n, double lo,
              double hi, const std::string& what) {
  double v = std::numeric_limits<double>::quiet_NaN();
  try {
    if (n.IsScalar()) v = n.as<double>();
  } catch (const YAML::Exception&) {
  }
  if (!n.IsScalar() || !std::isfinite(v) || v < lo || v > hi)
    fail_key(file, key, "expected " + what + ", got " + show(n));
  return v;
}

bool boolean(const fs::path& file, const std::string& key, const YAML::Node& n) {
  bool v = false;
  bool ok = n.IsScalar();
  try {
    if (ok) v = n.as<bool>();
  } catch (const YAML::Exception&) {
    ok = false;
  }
  if (!ok) fail_key(file, key, "expected true or false, got " + show(n));
  return v;
}

sim::HomingFixture load_fixture(const fs::path& file, const std::string& key, const YAML::Node& n) {
  if (!n.IsMap())
    fail_key(file, key,
             "expected a map {negative_limit_rad, positive_limit_rad, home_switch_rad, "
             "home_switch_upper_rad, index_pulse, index_phase_counts}, got " + show(n));
  static constexpr std::array<const char*, 6> kFixtureKeys{
      "negative_limit_rad", "positive_limit_rad", "home_switch_rad",
      "home_switch_upper_rad", "index_pulse", "index_phase_counts"};
  check_keys(file, key + ".", n, kFixtureKeys);
  sim::HomingFixture fx;
  constexpr double kMaxRad = 100.0;  // joint angles: a few turns at most
  const std::string angle = "a joint angle in [-100, 100] rad";
  auto rad = [&](const char* k, double& out) {
    if (const YAML::Node v = n[k]) out = number(file, key + "." + k, v, -kMaxRad, kMaxRad, angle);
  };
  rad("negative_limit_rad", fx.negative_limit_rad);
  rad("positive_limit_rad", fx.positive_limit_rad);
  rad("home_switch_rad", fx.home_switch_rad);
  rad("home_switch_upper_rad", fx.home_switch_upper_rad);
  if (const YAML::Node v = n["index_pulse"]) fx.index_pulse = boolean(file, key + ".index_pulse", v);
  if (const YAML::Node v = n["index_phase_counts"]) {
    const double c = number(file, key + ".index_phase_counts", v, 0.0, 2147483647.0,
                            "a whole number of encoder counts >= 0");
    if (c != std::floor(c))
      fail_key(file, key + ".index_phase_counts",
               "expected a whole number of encoder counts >= 0, got " + show(v));
    fx.index_phase_counts = static_cast<std::int32_t>(c);
  }
  if (std::isfinite(fx.negative_limit_rad) && std::isfinite(fx.positive_limit_rad) &&
      fx.negative_limit_rad >= fx.positive_limit_rad)
    fail_key(file, key + ".positive_limit_rad",
             "value " + num(fx.positive_limit_rad) +
                 " rad is not above negative_limit_rad " + num(fx.negative_limit_rad) + " rad");
  if (std::isfinite(fx.home_switch_upper_rad)) {
    if (!std::isfinite(fx.home_switch_rad))
      fail_key(file, key + ".home_switch_upper_rad",
               "value " + num(fx.home_switch_upper_rad) +
                   " rad needs home_switch_rad (the cam's lower edge) as well");
    if (fx.home_switch_upper_rad <= fx.home_switch_rad)
      fail_key(file, key + ".home_switch_upper_rad",
               "value " + num(fx.home_switch_upper_rad) + " rad is not above home_switch_rad " +
                   num(fx.home_switch_rad) + " rad (the cam's lower edge)");
  }
  return fx;
}

}  // namespace

bool valid_sim_log_level(const std::string& s) {
  for (const char* l : kLogLevels)
    if (s == l) return true;
  return false;
}

std::string sim_log_level_list() {
  std::string out;
  for (const char* l : kLogLevels) out += std::string(out.empty() ? "" : ", ") + l;
  return out;
}

SimConfig load_sim_config(const fs::path& file) {
  if (!fs::exists(file)) throw std::runtime_error("config file '" + file.string() + "' not found");
  YAML::Node root;
  try {
    root = YAML::LoadFile(file.string());
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(file.string() + ": not valid YAML: " + e.what());
  }
  SimConfig c;
  c.source = file;
  if (!root.IsMap())
    throw std::runtime_error(file.string() + ": expected a map at the top level, got " +
                             show(root));
  static constexpr std::array<const char*, 9> kKeys{
      "scenario",           "bus_plan",             "interfaces",
      "log_level",          "status_period_s",      "hold_until_enabled",
      "hold_release_delay_s", "free_run_after_s",   "homing_fixtures"};
  check_keys(file, "", root, kKeys);
  const fs::path dir = file.parent_path();
  auto path_key = [&](const char* key) {
    const YAML::Node n = root[key];
    if (!n) fail_key(file, key, "missing (a file path, relative to this file)");
    const fs::path p = scalar_string(file, key, n);
    return p.is_absolute() ? p : (dir / p).lexically_normal();
  };
  c.scenario = path_key("scenario");
  c.bus_plan = path_key("bus_plan");
  if (const YAML::Node n = root["interfaces"]) {
    if (!n.IsMap())
      fail_key(file, "interfaces", "expected a map of bus name to interface, got " + show(n));
    for (const auto& kv : n) {
      const std::string bus = kv.first.as<std::string>();
      c.interfaces[bus] = scalar_string(file, "interfaces." + bus, kv.second);
    }
  }
  if (const YAML::Node n = root["log_level"]) {
    c.log_level = scalar_string(file, "log_level", n);
    if (!valid_sim_log_level(c.log_level))
      fail_key(file, "log_level", "value " + show(n) + " is not one of " + sim_log_level_list());
  }
  if (const YAML::Node n = root["status_period_s"])
    c.status_period_s = number(file, "status_period_s", n, 0.0, 86400.0,
                               "a number in [0, 86400] s (0 = no status line)");
  if (const YAML::Node n = root["hold_until_enabled"])
    c.hold_until_enabled = boolean(file, "hold_until_enabled", n);
  if (const YAML::Node n = root["hold_release_delay_s"])
    c.hold_release_delay_s =
        number(file, "hold_release_delay_s", n, 0.0, 60.0,
               "a number in [0, 60] s (SYNC time from the first torque to the release)");
  if (const YAML::Node n = root["free_run_after_s"])
    c.free_run_after_s = number(file, "free_run_after_s", n, 0.0, 60.0,
                                "a number in [0, 60] s (no SYNC this long: the physics runs on in "
                                "real time; 0 = only on SYNC)");
  if (const YAML::Node n = root["homing_fixtures"]) {
    if (!n.IsMap())
      fail_key(file, "homing_fixtures",
               "expected a map of joint name to fixture {negative_limit_rad, ...}, got " + show(n));
    for (const auto& kv : n) {
      const std::string joint = kv.first.as<std::string>();
      c.homing_fixtures[joint] = load_fixture(file, "homing_fixtures." + joint, kv.second);
    }
  }
  return c;
}

void check_homing_fixtures(const SimConfig& cfg, const hal::BusPlan& plan) {
  for (const auto& [joint, fx] : cfg.homing_fixtures) {
    const hal::JointConfig* found = nullptr;
    for (const hal::JointConfig& j : plan.joints) found = j.name == joint ? &j : found;
    if (found == nullptr) {
      std::string names;
      for (const hal::JointConfig& j : plan.joints) names += std::string(names.empty() ? "" : ", ") + j.name;
      fail_key(cfg.source, "homing_fixtures." + joint,
               "'" + joint + "' is not a joint of " + plan.source + " (joints: " + names + ")");
    }
    if (static_cast<double>(fx.index_phase_counts) >= found->scaling.counts_per_rev)
      fail_key(cfg.source, "homing_fixtures." + joint + ".index_phase_counts",
               "value " + std::to_string(fx.index_phase_counts) +
                   " is not below the joint's counts per motor revolution (" +
                   num(found->scaling.counts_per_rev) + ", " + plan.source + ")");
  }
}

void apply_homing_fixtures(const SimConfig& cfg, const hal::BusPlan& plan, sim::DriveNetwork& net) {
  check_homing_fixtures(cfg, plan);
  for (std::size_t j = 0; j < plan.joints.size() && j < net.drive_count(); ++j) {
    const auto it = cfg.homing_fixtures.find(plan.joints[j].name);
    if (it != cfg.homing_fixtures.end()) net.drive(j).homing_fixture = it->second;
  }
}

}  // namespace comand::daemon
