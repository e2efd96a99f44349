#include "sim/scenario.hpp"

#include "sim/rng.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace comand::sim {

VelocityCommand command_at(const std::vector<CommandPoint>& profile, double t_s) noexcept {
  VelocityCommand cur{};
  for (const CommandPoint& p : profile) {
    if (t_s < p.time_s) break;
    const double a = (p.ramp_s > 0.0) ? std::min(1.0, (t_s - p.time_s) / p.ramp_s) : 1.0;
    cur.vx_m_s += a * (p.vx_m_s - cur.vx_m_s);
    cur.vy_m_s += a * (p.vy_m_s - cur.vy_m_s);
    cur.wz_rad_s += a * (p.wz_rad_s - cur.wz_rad_s);
  }
  return cur;
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Strict reader: every map is checked for unknown keys, every scalar for type and range; errors
// name the origin (file), the key path, the value and the expectation.
class Reader {
 public:
  explicit Reader(std::string origin) : origin_(std::move(origin)) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw std::runtime_error(origin_ + ": key '" + key + "': " + what);
  }

  std::string show(const YAML::Node& n) const {
    if (n.IsScalar()) return "'" + n.Scalar() + "'";
    if (n.IsSequence()) return "a list";
    if (n.IsMap()) return "a map";
    return "null";
  }

  void require_map(const YAML::Node& n, const std::string& key) const {
    if (!n.IsMap()) fail(key, "expected a map, got " + show(n));
  }

  void allow_keys(const YAML::Node& n, const std::string& key,
                  std::initializer_list<const char*> allowed) const {
    require_map(n, key);
    for (const auto& kv : n) {
      const std::string k = kv.first.as<std::string>();
      if (std::none_of(allowed.begin(), allowed.end(), [&](const char* a) { return k == a; })) {
        std::string list;
        for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
        fail(join(key, k), "unknown key (expected one of: " + list + ")");
      }
    }
  }

  static std::string join(const std::string& a, const std::string& b) {
    return a.empty() ? b : a + "." + b;
  }

  double number(const YAML::Node& n, const std::string& key, double lo, double hi) const {
    if (!n.IsScalar()) fail(key, "expected a number, got " + show(n));
    double v = 0.0;
    try {
      v = n.as<double>();
    } catch (const YAML::Exception&) {
      fail(key, "expected a number, got " + show(n));
    }
    if (!std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream os;
      os << "value " << show(n) << " out of range [" << lo << ", " << hi << "]";
      fail(key, os.str());
    }
    return v;
  }

  void opt(const YAML::Node& m, const std::string& path, const char* k, double& out, double lo,
           double hi) const {
    if (const YAML::Node n = m[k]) out = number(n, join(path, k), lo, hi);
  }

  void opt_int(const YAML::Node& m, const std::string& path, const char* k, int& out, int lo,
               int hi) const {
    if (const YAML::Node n = m[k]) {
      const double v = number(n, join(path, k), lo, hi);
      if (v != std::floor(v)) fail(join(path, k), "expected an integer, got " + show(n));
      out = static_cast<int>(v);
    }
  }

  void opt_u64(const YAML::Node& m, const std::string& path, const char* k,
               std::uint64_t& out) const {
    if (const YAML::Node n = m[k]) {
      if (!n.IsScalar()) fail(join(path, k), "expected a non-negative integer, got " + show(n));
      try {
        out = n.as<std::uint64_t>();
      } catch (const YAML::Exception&) {
        fail(join(path, k), "expected a non-negative integer, got " + show(n));
      }
    }
  }

  void opt_bool(const YAML::Node& m, const std::string& path, const char* k, bool& out) const {
    if (const YAML::Node n = m[k]) {
      if (!n.IsScalar()) fail(join(path, k), "expected true or false, got " + show(n));
      try {
        out = n.as<bool>();
      } catch (const YAML::Exception&) {
        fail(join(path, k), "expected true or false, got " + show(n));
      }
    }
  }

  std::string string(const YAML::Node& n, const std::string& key) const {
    if (!n.IsScalar()) fail(key, "expected a string, got " + show(n));
    return n.Scalar();
  }

  template <std::size_t N>
  std::array<double, N> vec(const YAML::Node& n, const std::string& key, double lo,
                            double hi) const {
    if (!n.IsSequence() || n.size() != N)
      fail(key, "expected a list of " + std::to_string(N) + " numbers, got " + show(n));
    std::array<double, N> out{};
    for (std::size_t i = 0; i < N; ++i)
      out[i] = number(n[i], key + "[" + std::to_string(i) + "]", lo, hi);
    return out;
  }

  const std::string& origin() const { return origin_; }

 private:
  std::string origin_;
};

double require_time(const Reader& r, const YAML::Node& m, const std::string& path, const char* k) {
  const YAML::Node n = m[k];
  if (!n) r.fail(Reader::join(path, k), "missing (expected a time in seconds >= 0)");
  return r.number(n, Reader::join(path, k), 0.0, 1e6);
}

// A key given twice in one map, at any depth, is an error (yaml-cpp keeps the first silently).
void reject_duplicate_keys(const YAML::Node& node, const std::string& path, const std::string& origin) {
  if (node.IsMap()) {
    std::vector<std::string> keys;
    for (const auto& kv : node) {
      const std::string key = kv.first.IsScalar() ? kv.first.Scalar() : std::string("<complex key>");
      const std::string at = path.empty() ? key : path + "." + key;
      if (std::find(keys.begin(), keys.end(), key) != keys.end()) {
        const YAML::Mark m = kv.first.Mark();
        throw std::runtime_error(origin + ":" + std::to_string(m.line + 1) + ":" +
                                 std::to_string(m.column + 1) + ": key '" + at + "' is given twice");
      }
      keys.push_back(key);
      reject_duplicate_keys(kv.second, at, origin);
    }
  } else if (node.IsSequence()) {
    for (std::size_t i = 0; i < node.size(); ++i) {
      reject_duplicate_keys(node[i], path + "[" + std::to_string(i) + "]", origin);
    }
  }
}

}  // namespace

Scenario parse_scenario(const std::string& yaml_text, const std::string& origin,
                        const std::filesystem::path& base_dir) {
  const Reader r(origin);
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(origin + ": YAML syntax error: " + e.what());
  }
  reject_duplicate_keys(root, "", origin);
  r.allow_keys(root, "", {"name", "robot", "duration_s", "seed", "physics", "terrain", "initial",
                          "pushes", "extra_masses", "friction_changes", "sensors", "actuators",
                          "command", "random_command", "parameters"});
  Scenario s;
  if (root["name"]) s.name = r.string(root["name"], "name");
  if (!root["robot"]) r.fail("robot", "missing (expected the path of a robot.yaml)");
  const std::filesystem::path robot = r.string(root["robot"], "robot");
  s.robot_yaml = robot.is_absolute() ? robot : (base_dir / robot).lexically_normal();
  r.opt(root, "", "duration_s", s.duration_s, 0.0, 1e6);
  r.opt_u64(root, "", "seed", s.seed);

  if (const YAML::Node p = root["physics"]) {
    r.allow_keys(p, "physics", {"control_period_s", "substeps", "solver_iterations", "contact_erp",
                                "gravity_m_s2", "fixed_base", "self_collision", "joint_damping",
                                "joint_friction"});
    r.opt(p, "physics", "control_period_s", s.physics.control_period_s, 1e-5, 0.1);
    r.opt_int(p, "physics", "substeps", s.physics.substeps, 1, 100);
    r.opt_int(p, "physics", "solver_iterations", s.physics.solver_iterations, 1, 1000);
    r.opt(p, "physics", "contact_erp", s.physics.contact_erp, 0.0, 1.0);
    if (p["gravity_m_s2"]) s.physics.gravity_m_s2 = r.vec<3>(p["gravity_m_s2"], "physics.gravity_m_s2", -100.0, 100.0);
    r.opt_bool(p, "physics", "fixed_base", s.physics.fixed_base);
    r.opt_bool(p, "physics", "self_collision", s.physics.self_collision);
    r.opt_bool(p, "physics", "joint_damping", s.physics.joint_damping);
    r.opt_bool(p, "physics", "joint_friction", s.physics.joint_friction);
  }

  if (const YAML::Node t = root["terrain"]) {
    r.allow_keys(t, "terrain", {"type", "friction", "slope", "rough"});
    if (t["type"]) {
      const std::string type = r.string(t["type"], "terrain.type");
      if (type == "flat") s.terrain.kind = TerrainSettings::Kind::flat;
      else if (type == "slope") s.terrain.kind = TerrainSettings::Kind::slope;
      else if (type == "rough") s.terrain.kind = TerrainSettings::Kind::rough;
      else r.fail("terrain.type", "value '" + type + "' is not one of flat, slope, rough");
    }
    r.opt(t, "terrain", "friction", s.terrain.friction, 0.0, 10.0);
    if (const YAML::Node sl = t["slope"]) {
      r.allow_keys(sl, "terrain.slope", {"angle_deg", "direction_deg", "start_m"});
      if (sl["start_m"]) {
        s.terrain.slope_has_start = true;
        s.terrain.slope_start_m = r.number(sl["start_m"], "terrain.slope.start_m", -100.0, 100.0);
      }
      r.opt(sl, "terrain.slope", "angle_deg", s.terrain.slope_angle_deg, -45.0, 45.0);
      r.opt(sl, "terrain.slope", "direction_deg", s.terrain.slope_direction_deg, -360.0, 360.0);
    }
    if (const YAML::Node ro = t["rough"]) {
      r.allow_keys(ro, "terrain.rough", {"amplitude_m", "correlation_length_m", "resolution_m",
                                         "size_m", "flat_radius_m", "seed"});
      r.opt(ro, "terrain.rough", "amplitude_m", s.terrain.rough_amplitude_m, 0.0, 1.0);
      r.opt(ro, "terrain.rough", "correlation_length_m", s.terrain.rough_correlation_length_m, 1e-3, 10.0);
      r.opt(ro, "terrain.rough", "resolution_m", s.terrain.rough_resolution_m, 1e-3, 1.0);
      r.opt(ro, "terrain.rough", "size_m", s.terrain.rough_size_m, 0.1, 100.0);
      r.opt(ro, "terrain.rough", "flat_radius_m", s.terrain.rough_flat_radius_m, 0.0, 50.0);
      r.opt_u64(ro, "terrain.rough", "seed", s.terrain.rough_seed);
      if (s.terrain.rough_size_m / s.terrain.rough_resolution_m > 4000.0)
        r.fail("terrain.rough.size_m", "grid of more than 4000 x 4000 cells (size_m / resolution_m)");
    }
    if (s.terrain.kind != TerrainSettings::Kind::slope && t["slope"])
      r.fail("terrain.slope", "given but terrain.type is not 'slope'");
    if (s.terrain.kind != TerrainSettings::Kind::rough && t["rough"])
      r.fail("terrain.rough", "given but terrain.type is not 'rough'");
  }

  if (const YAML::Node in = root["initial"]) {
    r.allow_keys(in, "initial", {"base_xy_m", "base_yaw_deg", "drop_height_m", "posture",
                                 "joint_positions_rad", "feet_on_terrain"});
    r.opt_bool(in, "initial", "feet_on_terrain", s.initial.feet_on_terrain);
    if (in["base_xy_m"]) s.initial.base_xy_m = r.vec<2>(in["base_xy_m"], "initial.base_xy_m", -1e3, 1e3);
    double yaw_deg = 0.0;
    r.opt(in, "initial", "base_yaw_deg", yaw_deg, -360.0, 360.0);
    s.initial.base_yaw_rad = yaw_deg * 3.14159265358979323846 / 180.0;
    r.opt(in, "initial", "drop_height_m", s.initial.drop_height_m, 0.0, 10.0);
    if (in["posture"]) {
      const std::string p = r.string(in["posture"], "initial.posture");
      if (p == "nominal") s.initial.use_nominal_posture = true;
      else if (p == "zero") s.initial.use_nominal_posture = false;
      else r.fail("initial.posture", "value '" + p + "' is not one of nominal, zero");
    }
    if (const YAML::Node jp = in["joint_positions_rad"]) {
      r.require_map(jp, "initial.joint_positions_rad");
      for (const auto& kv : jp) {
        const std::string name = kv.first.as<std::string>();
        s.initial.joint_positions_rad[name] =
            r.number(kv.second, "initial.joint_positions_rad." + name, -10.0, 10.0);
      }
    }
  }

  if (const YAML::Node ps = root["pushes"]) {
    if (!ps.IsSequence()) r.fail("pushes", "expected a list, got " + r.show(ps));
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const std::string path = "pushes[" + std::to_string(i) + "]";
      const YAML::Node p = ps[i];
      r.allow_keys(p, path, {"time_s", "duration_s", "link", "force_n", "direction", "offset_m"});
      Push push;
      push.start_s = require_time(r, p, path, "time_s");
      if (!p["duration_s"]) r.fail(path + ".duration_s", "missing (expected seconds > 0)");
      push.duration_s = r.number(p["duration_s"], path + ".duration_s", 1e-6, 1e6);
      if (!p["link"]) r.fail(path + ".link", "missing (expected a link name)");
      push.link = r.string(p["link"], path + ".link");
      if (!p["force_n"]) r.fail(path + ".force_n", "missing (expected newtons >= 0)");
      push.force_n = r.number(p["force_n"], path + ".force_n", 0.0, 1e5);
      if (!p["direction"]) r.fail(path + ".direction", "missing (expected [x, y, z] in the world frame)");
      push.direction = r.vec<3>(p["direction"], path + ".direction", -1e3, 1e3);
      const double n = std::sqrt(push.direction[0] * push.direction[0] +
                                 push.direction[1] * push.direction[1] +
                                 push.direction[2] * push.direction[2]);
      if (!(n > 1e-9)) r.fail(path + ".direction", "must not be the zero vector");
      for (double& d : push.direction) d /= n;
      if (p["offset_m"]) push.offset_m = r.vec<3>(p["offset_m"], path + ".offset_m", -10.0, 10.0);
      s.pushes.push_back(push);
    }
  }

  if (const YAML::Node ms = root["extra_masses"]) {
    if (!ms.IsSequence()) r.fail("extra_masses", "expected a list, got " + r.show(ms));
    for (std::size_t i = 0; i < ms.size(); ++i) {
      const std::string path = "extra_masses[" + std::to_string(i) + "]";
      const YAML::Node m = ms[i];
      r.allow_keys(m, path, {"link", "mass_kg", "offset_m"});
      ExtraMass e;
      if (!m["link"]) r.fail(path + ".link", "missing (expected a link name)");
      e.link = r.string(m["link"], path + ".link");
      if (!m["mass_kg"]) r.fail(path + ".mass_kg", "missing (expected kilograms > 0)");
      e.mass_kg = r.number(m["mass_kg"], path + ".mass_kg", 1e-6, 1e3);
      if (m["offset_m"]) e.offset_m = r.vec<3>(m["offset_m"], path + ".offset_m", -10.0, 10.0);
      s.extra_masses.push_back(e);
    }
  }

  if (const YAML::Node fs = root["friction_changes"]) {
    if (!fs.IsSequence()) r.fail("friction_changes", "expected a list, got " + r.show(fs));
    for (std::size_t i = 0; i < fs.size(); ++i) {
      const std::string path = "friction_changes[" + std::to_string(i) + "]";
      r.allow_keys(fs[i], path, {"time_s", "friction"});
      FrictionChange f;
      f.time_s = require_time(r, fs[i], path, "time_s");
      if (!fs[i]["friction"]) r.fail(path + ".friction", "missing (expected μ >= 0)");
      f.friction = r.number(fs[i]["friction"], path + ".friction", 0.0, 10.0);
      s.friction_changes.push_back(f);
    }
    std::stable_sort(s.friction_changes.begin(), s.friction_changes.end(),
                     [](const auto& a, const auto& b) { return a.time_s < b.time_s; });
  }

  if (const YAML::Node se = root["sensors"]) {
    r.allow_keys(se, "sensors", {"encoder", "joint_velocity", "joint_torque", "imu"});
    constexpr int kMaxDelay = 1000;
    if (const YAML::Node e = se["encoder"]) {
      r.allow_keys(e, "sensors.encoder", {"noise_std_rad", "resolution_rad", "delay_periods"});
      r.opt(e, "sensors.encoder", "noise_std_rad", s.sensors.encoder_noise_std_rad, 0.0, 1.0);
      r.opt(e, "sensors.encoder", "resolution_rad", s.sensors.encoder_resolution_rad, 0.0, 0.1);
      r.opt_int(e, "sensors.encoder", "delay_periods", s.sensors.encoder_delay_periods, 0, kMaxDelay);
    }
    if (const YAML::Node v = se["joint_velocity"]) {
      r.allow_keys(v, "sensors.joint_velocity", {"noise_std_rad_s", "delay_periods"});
      r.opt(v, "sensors.joint_velocity", "noise_std_rad_s", s.sensors.velocity_noise_std_rad_s, 0.0, 100.0);
      r.opt_int(v, "sensors.joint_velocity", "delay_periods", s.sensors.velocity_delay_periods, 0, kMaxDelay);
    }
    if (const YAML::Node t = se["joint_torque"]) {
      r.allow_keys(t, "sensors.joint_torque", {"noise_std_nm", "delay_periods"});
      r.opt(t, "sensors.joint_torque", "noise_std_nm", s.sensors.torque_noise_std_nm, 0.0, 100.0);
      r.opt_int(t, "sensors.joint_torque", "delay_periods", s.sensors.torque_delay_periods, 0, kMaxDelay);
    }
    if (const YAML::Node im = se["imu"]) {
      r.allow_keys(im, "sensors.imu", {"orientation_noise_std_rad", "angular_velocity_noise_std_rad_s",
                                       "linear_acceleration_noise_std_m_s2", "delay_periods"});
      r.opt(im, "sensors.imu", "orientation_noise_std_rad", s.sensors.imu_orientation_noise_std_rad, 0.0, 1.0);
      r.opt(im, "sensors.imu", "angular_velocity_noise_std_rad_s", s.sensors.imu_gyro_noise_std_rad_s, 0.0, 100.0);
      r.opt(im, "sensors.imu", "linear_acceleration_noise_std_m_s2", s.sensors.imu_accel_noise_std_m_s2, 0.0, 100.0);
      r.opt_int(im, "sensors.imu", "delay_periods", s.sensors.imu_delay_periods, 0, kMaxDelay);
    }
  }

  if (const YAML::Node ac = root["actuators"]) {
    r.allow_keys(ac, "actuators", {"torque_delay_periods"});
    r.opt_int(ac, "actuators", "torque_delay_periods", s.actuators.torque_delay_periods, 0, 1000);
  }

  if (const YAML::Node ctl = root["parameters"]) {
    // Controller parameters of this robot setup (e.g. its known loop delay), by registry name;
    // nested maps join their keys with dots. Values: numbers or true/false. The names and bounds
    // are checked by the daemon against the parameter registry (the simulator does not know it).
    if (!ctl.IsMap()) r.fail("parameters", "expected a map of parameter names to values, got " + r.show(ctl));
    std::vector<std::pair<std::string, YAML::Node>> stack{{"", ctl}};
    while (!stack.empty()) {
      auto [prefix, node] = stack.back();
      stack.pop_back();
      for (const auto& kv : node) {
        const std::string key = prefix.empty() ? kv.first.as<std::string>()
                                               : prefix + "." + kv.first.as<std::string>();
        const YAML::Node& v = kv.second;
        if (v.IsMap()) {
          stack.emplace_back(key, v);
          continue;
        }
        if (!v.IsScalar()) r.fail("parameters." + key, "expected a number or true/false, got " + r.show(v));
        const std::string text = v.Scalar();
        double value = 0.0;
        if (text == "true") {
          value = 1.0;
        } else if (text == "false") {
          value = 0.0;
        } else {
          try {
            std::size_t used = 0;
            value = std::stod(text, &used);
            if (used != text.size() || !std::isfinite(value)) throw std::invalid_argument(text);
          } catch (const std::exception&) {
            r.fail("parameters." + key, "expected a number or true/false, got " + r.show(v));
          }
        }
        for (const auto& [name, old] : s.controller_params) {
          if (name == key) r.fail("parameters." + key, "given twice");
        }
        s.controller_params.emplace_back(key, value);
      }
    }
  }

  if (const YAML::Node cs = root["command"]) {
    if (!cs.IsSequence()) r.fail("command", "expected a list of set-points, got " + r.show(cs));
    double last_t = -kInf;
    for (std::size_t i = 0; i < cs.size(); ++i) {
      const std::string path = "command[" + std::to_string(i) + "]";
      r.allow_keys(cs[i], path, {"time_s", "vx_m_s", "vy_m_s", "wz_rad_s", "ramp_s"});
      CommandPoint c;
      c.time_s = require_time(r, cs[i], path, "time_s");
      if (c.time_s < last_t)
        r.fail(path + ".time_s", "value " + r.show(cs[i]["time_s"]) + " is earlier than the previous set-point");
      last_t = c.time_s;
      r.opt(cs[i], path, "vx_m_s", c.vx_m_s, -5.0, 5.0);
      r.opt(cs[i], path, "vy_m_s", c.vy_m_s, -5.0, 5.0);
      r.opt(cs[i], path, "wz_rad_s", c.wz_rad_s, -10.0, 10.0);
      r.opt(cs[i], path, "ramp_s", c.ramp_s, 0.0, 1e6);
      s.command.push_back(c);
    }
  }
  if (const YAML::Node rc = root["random_command"]) {
    if (root["command"]) r.fail("random_command", "given together with 'command' (use one of them)");
    r.allow_keys(rc, "random_command", {"start_s", "period_s", "ramp_s", "vx_m_s", "vy_m_s", "wz_rad_s"});
    RandomCommand c;
    r.opt(rc, "random_command", "start_s", c.start_s, 0.0, 1e6);
    r.opt(rc, "random_command", "period_s", c.period_s, 0.01, 1e6);
    r.opt(rc, "random_command", "ramp_s", c.ramp_s, 0.0, 1e6);
    if (c.ramp_s > c.period_s) r.fail("random_command.ramp_s", "longer than period_s");
    const auto range = [&](const char* k, std::array<double, 2>& out, double bound) {
      if (const YAML::Node n = rc[k]) {
        const std::string path = std::string("random_command.") + k;
        out = r.vec<2>(n, path, -bound, bound);
        if (out[0] > out[1]) r.fail(path, "expected [lo, hi] with lo <= hi, got " + r.show(n));
      }
    };
    range("vx_m_s", c.vx_m_s, 5.0);
    range("vy_m_s", c.vy_m_s, 5.0);
    range("wz_rad_s", c.wz_rad_s, 10.0);
    s.random_command = c;
    expand_random_command(s);
  }
  return s;
}

void expand_random_command(Scenario& s) {
  if (!s.random_command) return;
  const RandomCommand& c = *s.random_command;
  // The simulator's own generator (sim/rng.hpp): the same draws with every standard library.
  Rng rng(s.seed ^ 0x5eed'c0de'0000'0001ULL);
  const auto uniform = [&rng](const std::array<double, 2>& lohi) {
    return lohi[0] + rng.uniform() * (lohi[1] - lohi[0]);
  };
  s.command.clear();
  for (double t = c.start_s; t < s.duration_s; t += c.period_s) {
    CommandPoint p;
    p.time_s = t;
    p.ramp_s = c.ramp_s;
    p.vx_m_s = uniform(c.vx_m_s);
    p.vy_m_s = uniform(c.vy_m_s);
    p.wz_rad_s = uniform(c.wz_rad_s);
    s.command.push_back(p);
  }
}

Scenario load_scenario(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open scenario file");
  std::stringstream ss;
  ss << in.rdbuf();
  Scenario s = parse_scenario(ss.str(), file.string(), file.parent_path());
  s.source = file;
  if (s.name.empty()) s.name = file.stem().string();
  return s;
}

}  // namespace comand::sim
