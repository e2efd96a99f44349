#include "campaign/campaign.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <set>
#include <sstream>
#include <stdexcept>

#include "control/params.hpp"
#include "sim/rng.hpp"

namespace comand::campaign {
namespace {

[[noreturn]] void fail(const std::string& origin, const std::string& key, const std::string& what) {
  throw std::runtime_error(origin + ": key '" + key + "': " + what);
}

std::string show(const YAML::Node& n) {
  if (!n.IsDefined() || n.IsNull()) return "null";
  return flow(n);
}

double as_number(const std::string& origin, const std::string& key, const YAML::Node& n) {
  try {
    if (!n.IsScalar()) throw YAML::Exception(YAML::Mark::null_mark(), "not a scalar");
    const double v = n.as<double>();
    if (!std::isfinite(v)) throw YAML::Exception(YAML::Mark::null_mark(), "not finite");
    return v;
  } catch (const YAML::Exception&) {
    fail(origin, key, "value '" + show(n) + "' is not a number");
  }
}

void allow_keys(const std::string& origin, const YAML::Node& n, const std::string& path,
                const std::vector<std::string>& allowed) {
  if (!n.IsMap()) fail(origin, path.empty() ? "(top level)" : path, "expected a map, got '" + show(n) + "'");
  for (const auto& kv : n) {
    const std::string k = kv.first.as<std::string>();
    if (std::find(allowed.begin(), allowed.end(), k) == allowed.end()) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
      fail(origin, path.empty() ? k : path + "." + k, "unknown key (expected one of: " + list + ")");
    }
  }
}

const std::vector<std::string> kPushFields{"time_s", "phase", "duration_s", "link", "force_n",
                                           "direction_deg", "offset_m"};

// One element of a dotted scenario key path: a map key and an optional sequence index.
struct PathPart {
  std::string key;
  std::optional<std::size_t> index;
};

std::vector<PathPart> split_path(const std::string& origin, const std::string& path) {
  std::vector<PathPart> parts;
  std::stringstream ss(path);
  std::string item;
  while (std::getline(ss, item, '.')) {
    PathPart p;
    const auto br = item.find('[');
    if (br != std::string::npos) {
      const auto close = item.find(']', br);
      if (close == std::string::npos || close + 1 != item.size() || close == br + 1)
        fail(origin, path, "malformed key path (expected name or name[index] parts joined by '.')");
      try {
        p.index = std::stoul(item.substr(br + 1, close - br - 1));
      } catch (const std::exception&) {
        fail(origin, path, "malformed index in key path");
      }
      item = item.substr(0, br);
    }
    if (item.empty()) fail(origin, path, "malformed key path (empty part)");
    p.key = item;
    parts.push_back(p);
  }
  if (parts.empty()) fail(origin, path, "empty key path");
  return parts;
}

// Sets `value` at `parts[i..]` below `node` (a map), creating maps on the way. No Node is ever
// reassigned (yaml-cpp assignment would overwrite the referenced node).
void set_path(const std::string& origin, const std::string& path, YAML::Node node,
              const std::vector<PathPart>& parts, std::size_t i, const YAML::Node& value) {
  const PathPart& p = parts[i];
  if (!node.IsMap()) fail(origin, path, "'" + p.key + "' is below a value that is not a map");
  const bool last = i + 1 == parts.size();
  if (!p.index) {
    if (last) {
      node[p.key] = YAML::Clone(value);
      return;
    }
    if (!node[p.key] || node[p.key].IsNull()) node[p.key] = YAML::Node(YAML::NodeType::Map);
    set_path(origin, path, node[p.key], parts, i + 1, value);
    return;
  }
  const YAML::Node seq = node[p.key];
  if (!seq || !seq.IsSequence() || *p.index >= seq.size())
    fail(origin, path, "index " + std::to_string(*p.index) + " of '" + p.key +
                           "' does not exist in the base scenario");
  if (last) {
    YAML::Node s = node[p.key];
    s[*p.index] = YAML::Clone(value);
    return;
  }
  set_path(origin, path, node[p.key][*p.index], parts, i + 1, value);
}

Axis parse_axis(const std::string& origin, const std::string& name, const YAML::Node& spec, Mode mode) {
  Axis a;
  a.name = name;
  a.keys = {name};
  const std::string key = "axes." + name;
  if (spec.IsSequence()) {
    for (const auto& v : spec) a.values.push_back(v);
  } else if (spec.IsMap()) {
    allow_keys(origin, spec, key, {"values", "linspace", "range", "uniform", "integers", "keys"});
    int forms = 0;
    for (const char* f : {"values", "linspace", "range", "uniform", "integers"}) forms += spec[f] ? 1 : 0;
    if (forms != 1)
      fail(origin, key, "expected exactly one of values, linspace, range, uniform, integers");
    if (const YAML::Node k = spec["keys"]) {
      if (!k.IsSequence() || k.size() == 0) fail(origin, key + ".keys", "expected a non-empty list of keys");
      a.keys.clear();
      for (const auto& e : k) a.keys.push_back(e.as<std::string>());
    }
    auto triple = [&](const char* f) {
      const YAML::Node t = spec[f];
      if (!t.IsSequence() || t.size() != (std::string(f) == "uniform" || std::string(f) == "integers" ? 2U : 3U))
        fail(origin, key + "." + f, "value '" + show(t) + "' has the wrong shape (linspace/range: [from, to, count/step]; uniform/integers: [low, high])");
      std::vector<double> out;
      for (std::size_t i = 0; i < t.size(); ++i) out.push_back(as_number(origin, key + "." + f, t[i]));
      return out;
    };
    if (const YAML::Node v = spec["values"]) {
      if (!v.IsSequence()) fail(origin, key + ".values", "value '" + show(v) + "' is not a list");
      for (const auto& e : v) a.values.push_back(e);
    } else if (spec["linspace"]) {
      const auto t = triple("linspace");
      const double n = t[2];
      if (n < 1 || n != std::floor(n) || n > 100000)
        fail(origin, key + ".linspace", "count '" + number_text(n) + "' is not an integer in [1, 100000]");
      for (int i = 0; i < static_cast<int>(n); ++i) {
        const double x = n == 1 ? t[0] : t[0] + (t[1] - t[0]) * i / (n - 1);
        a.values.emplace_back(number_text(x));
      }
    } else if (spec["range"]) {
      const auto t = triple("range");
      if (!(t[2] > 0) || (t[1] - t[0]) / t[2] > 100000)
        fail(origin, key + ".range", "step '" + number_text(t[2]) + "' must be > 0 (and at most 100000 values)");
      for (int i = 0; t[0] + i * t[2] <= t[1] + 1e-9 * t[2]; ++i) a.values.emplace_back(number_text(t[0] + i * t[2]));
    } else {
      const bool integers = static_cast<bool>(spec["integers"]);
      const auto t = triple(integers ? "integers" : "uniform");
      if (!(t[1] >= t[0])) fail(origin, key, "high must be >= low");
      if (integers && (t[0] != std::floor(t[0]) || t[1] != std::floor(t[1])))
        fail(origin, key + ".integers", "bounds must be integers");
      a.uniform = true;
      a.integer = integers;
      a.low = t[0];
      a.high = t[1];
      if (mode != Mode::random)
        fail(origin, key, std::string(integers ? "integers" : "uniform") + " ranges need mode: random (grids and bisections need values)");
    }
  } else {
    fail(origin, key, "value '" + show(spec) + "' is not a list of values or a map (values, linspace, range, uniform, integers)");
  }
  if (!a.uniform && a.values.empty()) fail(origin, key, "has no values");
  for (const auto& k : a.keys) {
    if (k.rfind("push.", 0) == 0) {
      const std::string f = k.substr(5);
      if (std::find(kPushFields.begin(), kPushFields.end(), f) == kPushFields.end()) {
        std::string list;
        for (const auto& x : kPushFields) list += (list.empty() ? "" : ", ") + x;
        fail(origin, key, "unknown push field '" + f + "' (expected one of: " + list + ")");
      }
    } else if (k.rfind("param.", 0) == 0) {
      const std::string p = k.substr(6);
      if (control::find_controller_param(p) == nullptr) {
        const std::string near = control::closest_controller_param(p);
        fail(origin, key, "unknown controller parameter '" + p + "'" +
                              (near.empty() ? std::string() : " (did you mean '" + near + "'?)"));
      }
    } else {
      (void)split_path(origin, k);  // syntax only; the scenario parser checks the keys
    }
  }
  return a;
}

PushTemplate parse_push(const std::string& origin, const YAML::Node& n) {
  allow_keys(origin, n, "push", kPushFields);
  PushTemplate p;
  if (n["time_s"]) p.time_s = as_number(origin, "push.time_s", n["time_s"]);
  if (n["phase"]) p.phase = as_number(origin, "push.phase", n["phase"]);
  if (n["duration_s"]) p.duration_s = as_number(origin, "push.duration_s", n["duration_s"]);
  if (n["force_n"]) p.force_n = as_number(origin, "push.force_n", n["force_n"]);
  if (n["direction_deg"]) p.direction_deg = as_number(origin, "push.direction_deg", n["direction_deg"]);
  if (n["link"]) p.link = n["link"].as<std::string>();
  if (const YAML::Node o = n["offset_m"]) {
    if (!o.IsSequence() || o.size() != 3) fail(origin, "push.offset_m", "value '" + show(o) + "' is not [x, y, z]");
    for (std::size_t i = 0; i < 3; ++i) p.offset_m[i] = as_number(origin, "push.offset_m", o[i]);
  }
  return p;
}

std::string origin_of(const Campaign& c) { return c.source.empty() ? c.name : c.source.string(); }

std::string describe(const std::vector<std::pair<std::string, YAML::Node>>& values) {
  std::string s;
  for (const auto& [k, v] : values) s += (s.empty() ? "" : ", ") + k + "=" + show(v);
  return s;
}

double clean(double x) { return std::abs(x) < 1e-12 ? 0.0 : x; }

}  // namespace

std::string number_text(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.12g", v == 0.0 ? 0.0 : v);
  return buf;
}

std::string flow(const YAML::Node& node) {
  YAML::Emitter e;
  e << YAML::Flow << node;
  return e.c_str();
}

std::string fnv1a_hex(const std::string& text) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (const unsigned char ch : text) {
    h ^= ch;
    h *= 0x100000001b3ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

Campaign parse_campaign(const std::string& yaml_text, const std::string& origin,
                        const std::filesystem::path& base_dir) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(origin + ": YAML syntax error: " + e.what());
  }
  allow_keys(origin, root, "", {"name", "scenario", "duration_s", "set", "params_file", "params",
                                "daemon_config", "direct", "push", "mode", "samples", "seed",
                                "axes", "bisect"});
  Campaign c;
  c.source = origin;
  auto path_of = [&](const char* k) {
    const std::filesystem::path p = root[k].as<std::string>();
    return p.is_absolute() ? p : (base_dir / p).lexically_normal();
  };
  c.name = root["name"] ? root["name"].as<std::string>() : std::filesystem::path(origin).stem().string();
  if (!root["scenario"]) fail(origin, "scenario", "missing (expected the path of the base scenario file)");
  c.scenario_file = path_of("scenario");
  {
    std::ifstream in(c.scenario_file);
    if (!in) fail(origin, "scenario", "value '" + c.scenario_file.string() + "': cannot open the file");
    std::stringstream ss;
    ss << in.rdbuf();
    try {
      c.base = YAML::Load(ss.str());
    } catch (const YAML::Exception& e) {
      throw std::runtime_error(c.scenario_file.string() + ": YAML syntax error: " + e.what());
    }
    (void)sim::parse_scenario(ss.str(), c.scenario_file.string(), c.scenario_file.parent_path());
  }
  if (root["duration_s"]) {
    const double d = as_number(origin, "duration_s", root["duration_s"]);
    c.base["duration_s"] = number_text(d);
  }
  if (const YAML::Node set = root["set"]) {
    if (!set.IsMap()) fail(origin, "set", "expected a map of scenario key paths to values");
    for (const auto& kv : set) {
      const std::string k = kv.first.as<std::string>();
      set_path(origin, "set." + k, c.base, split_path(origin, "set." + k), 1, kv.second);
    }
  }
  if (root["params_file"]) c.params_file = path_of("params_file");
  if (!c.params_file.empty()) c.base_config = control::load_controller_params(c.params_file, c.base_config);
  if (const YAML::Node p = root["params"]) {
    if (!p.IsMap()) fail(origin, "params", "expected a map of parameter names to values");
    for (const auto& kv : p) {
      const std::string k = kv.first.as<std::string>();
      if (control::find_controller_param(k) == nullptr) {
        const std::string near = control::closest_controller_param(k);
        fail(origin, "params." + k, "unknown controller parameter" +
                                        (near.empty() ? std::string() : " (did you mean '" + near + "'?)"));
      }
      c.base_params.emplace_back(k, as_number(origin, "params." + k, kv.second));
    }
  }
  if (root["daemon_config"]) c.daemon_config = path_of("daemon_config");
  if (root["direct"]) {
    // The controller-only path was retired: every run goes through the daemon runtime.
    if (root["direct"].as<bool>())
      fail(origin, "direct", "the direct path (controller without HAL) was removed; every run uses the daemon runtime");
  }
  if (root["push"]) c.push = parse_push(origin, root["push"]);
  if (const YAML::Node m = root["mode"]) {
    const std::string mode = m.as<std::string>();
    if (mode == "grid") c.mode = Mode::grid;
    else if (mode == "random") c.mode = Mode::random;
    else if (mode == "bisect") c.mode = Mode::bisect;
    else fail(origin, "mode", "value '" + mode + "' is not one of grid, random, bisect");
  }
  if (root["seed"]) c.seed = root["seed"].as<std::uint64_t>();
  if (root["samples"]) {
    const double s = as_number(origin, "samples", root["samples"]);
    if (s < 1 || s != std::floor(s) || s > 1e7) fail(origin, "samples", "value '" + show(root["samples"]) + "' is not an integer in [1, 1e7]");
    c.samples = static_cast<std::size_t>(s);
  }
  if (c.mode == Mode::random && c.samples == 0) fail(origin, "samples", "missing (mode: random needs the number of samples)");
  if (c.mode != Mode::random && root["samples"]) fail(origin, "samples", "only valid with mode: random");
  if (const YAML::Node axes = root["axes"]) {
    if (!axes.IsMap()) fail(origin, "axes", "expected a map of axis names to values");
    for (const auto& kv : axes) c.axes.push_back(parse_axis(origin, kv.first.as<std::string>(), kv.second, c.mode));
  }
  if (c.mode == Mode::bisect) {
    const YAML::Node b = root["bisect"];
    if (!b) fail(origin, "bisect", "missing (mode: bisect needs {axis, low, high, tolerance})");
    allow_keys(origin, b, "bisect", {"axis", "low", "high", "tolerance"});
    for (const char* k : {"axis", "low", "high", "tolerance"})
      if (!b[k]) fail(origin, std::string("bisect.") + k, "missing");
    c.bisect.axis = b["axis"].as<std::string>();
    c.bisect.low = as_number(origin, "bisect.low", b["low"]);
    c.bisect.high = as_number(origin, "bisect.high", b["high"]);
    c.bisect.tolerance = as_number(origin, "bisect.tolerance", b["tolerance"]);
    if (!(c.bisect.high > c.bisect.low)) fail(origin, "bisect.high", "value '" + number_text(c.bisect.high) + "' must be > bisect.low");
    if (!(c.bisect.tolerance > 0)) fail(origin, "bisect.tolerance", "value '" + number_text(c.bisect.tolerance) + "' must be > 0");
    for (const auto& a : c.axes)
      if (a.name == c.bisect.axis) fail(origin, "bisect.axis", "value '" + c.bisect.axis + "' is also listed under axes");
    // Validates the key like an axis.
    (void)parse_axis(origin, c.bisect.axis, YAML::Load("[0]"), Mode::grid);
  } else if (root["bisect"]) {
    fail(origin, "bisect", "only valid with mode: bisect");
  }
  std::set<std::string> names;
  for (const auto& a : c.axes) {
    for (const auto& k : a.keys)
      if (k.rfind("push.", 0) == 0 && !c.push)
        fail(origin, "axes." + a.name, "sets '" + k + "' but the campaign has no 'push:' section");
  }
  if (c.mode == Mode::bisect && c.bisect.axis.rfind("push.", 0) == 0 && !c.push)
    fail(origin, "bisect.axis", "value '" + c.bisect.axis + "' needs a 'push:' section");
  // Resolve the first run so that bad values fail now, not in a worker.
  std::vector<std::pair<std::string, YAML::Node>> first;
  for (const auto& a : c.axes) first.emplace_back(a.name, a.uniform ? YAML::Node(number_text(a.low)) : a.values.front());
  if (c.mode == Mode::bisect) first.emplace_back(c.bisect.axis, YAML::Node(number_text(c.bisect.low)));
  (void)resolve_run(c, first);
  return c;
}

Campaign load_campaign(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file.string() + ": cannot open campaign file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_campaign(ss.str(), file.string(), file.parent_path());
}

RunSpec resolve_run(const Campaign& c, const std::vector<std::pair<std::string, YAML::Node>>& values) {
  const std::string origin = origin_of(c) + " (run " + describe(values) + ")";
  YAML::Node scen = YAML::Clone(c.base);
  std::optional<PushTemplate> push = c.push;
  std::vector<std::pair<std::string, double>> params = c.base_params;
  RunSpec run;
  for (const auto& [name, value] : values) {
    const Axis* axis = nullptr;
    for (const auto& a : c.axes)
      if (a.name == name) axis = &a;
    const std::vector<std::string> keys = axis != nullptr ? axis->keys : std::vector<std::string>{name};
    for (const auto& k : keys) {
      const std::string key = "axes." + name;
      if (k.rfind("push.", 0) == 0) {
        const std::string f = k.substr(5);
        if (f == "link") push->link = value.as<std::string>();
        else if (f == "offset_m") {
          if (!value.IsSequence() || value.size() != 3) fail(origin, key, "value '" + show(value) + "' is not [x, y, z]");
          for (std::size_t i = 0; i < 3; ++i) push->offset_m[i] = as_number(origin, key, value[i]);
        } else {
          const double v = as_number(origin, key, value);
          if (f == "time_s") push->time_s = v;
          else if (f == "phase") push->phase = v;
          else if (f == "duration_s") push->duration_s = v;
          else if (f == "force_n") push->force_n = v;
          else if (f == "direction_deg") push->direction_deg = v;
        }
      } else if (k.rfind("param.", 0) == 0) {
        params.emplace_back(k.substr(6), as_number(origin, key, value));
      } else {
        set_path(origin, key + " -> " + k, scen, split_path(origin, k), 0, value);
      }
    }
    run.axes.emplace_back(name, flow(value));
  }
  control::ControllerConfig config;
  try {
    config = control::with_controller_params(c.base_config, params);
  } catch (const std::exception& e) {
    throw std::runtime_error(origin + ": " + e.what());
  }
  if (push) {
    if (!(push->phase >= 0.0 && push->phase <= 1.0)) fail(origin, "push.phase", "value '" + number_text(push->phase) + "' out of range [0, 1]");
    const double step_s = control::get_controller_param(config, "gait.mpc.step_duration_s");
    const double a = push->direction_deg * std::numbers::pi / 180.0;
    YAML::Node p(YAML::NodeType::Map);
    p["time_s"] = number_text(push->time_s + push->phase * step_s);
    p["duration_s"] = number_text(push->duration_s);
    p["link"] = push->link;
    p["force_n"] = number_text(push->force_n);
    YAML::Node dir(YAML::NodeType::Sequence);
    dir.push_back(number_text(clean(std::cos(a))));
    dir.push_back(number_text(clean(std::sin(a))));
    dir.push_back("0");
    p["direction"] = dir;
    if (push->offset_m != std::array<double, 3>{0.0, 0.0, 0.0}) {
      YAML::Node off(YAML::NodeType::Sequence);
      for (double x : push->offset_m) off.push_back(number_text(x));
      p["offset_m"] = off;
    }
    if (!scen["pushes"]) scen["pushes"] = YAML::Node(YAML::NodeType::Sequence);
    YAML::Node pushes = scen["pushes"];
    pushes.push_back(p);
  }
  YAML::Emitter e;
  e << scen;
  run.scenario_yaml = e.c_str();
  run.params_yaml = control::controller_params_yaml(config);
  // The scenario parser checks every key and value (errors name the run).
  (void)sim::parse_scenario(run.scenario_yaml, origin, c.scenario_file.parent_path());
  run.hash = fnv1a_hex("comand-campaign run v1\n" + run.scenario_yaml + "\n--- params\n" + run.params_yaml +
                       "\n--- options\ndirect=" + (c.direct ? "1" : "0") +
                       "\ndaemon_config=" + c.daemon_config.filename().string() + "\n");
  return run;
}

sim::Scenario scenario_of(const Campaign& c, const RunSpec& run) {
  sim::Scenario s = sim::parse_scenario(run.scenario_yaml, origin_of(c) + " run " + run.hash,
                                        c.scenario_file.parent_path());
  s.source = c.scenario_file;  // the runner finds ../comand/sim.yaml next to it
  return s;
}

control::ControllerConfig config_of(const Campaign& c, const RunSpec& run) {
  control::ControllerConfig config =
      control::parse_controller_params(run.params_yaml, origin_of(c) + " run " + run.hash, {});
  return config;
}

std::vector<RunSpec> expand(const Campaign& c) {
  if (c.mode == Mode::bisect) throw std::logic_error("expand(): bisect campaigns are planned by Planner");
  std::vector<RunSpec> runs;
  if (c.mode == Mode::grid) {
    std::size_t total = 1;
    for (const auto& a : c.axes) total *= a.values.size();
    if (total > 10'000'000) throw std::runtime_error(origin_of(c) + ": key 'axes': the grid has more than 1e7 runs");
    for (std::size_t i = 0; i < total; ++i) {
      std::vector<std::pair<std::string, YAML::Node>> vals;
      std::size_t rest = i;
      std::vector<std::size_t> idx(c.axes.size());
      for (std::size_t k = c.axes.size(); k-- > 0;) {
        idx[k] = rest % c.axes[k].values.size();
        rest /= c.axes[k].values.size();
      }
      for (std::size_t k = 0; k < c.axes.size(); ++k) vals.emplace_back(c.axes[k].name, c.axes[k].values[idx[k]]);
      RunSpec r = resolve_run(c, vals);
      r.index = r.group = i;
      runs.push_back(std::move(r));
    }
  } else {
    sim::Rng rng(c.seed);
    for (std::size_t i = 0; i < c.samples; ++i) {
      std::vector<std::pair<std::string, YAML::Node>> vals;
      for (const auto& a : c.axes) {
        if (!a.uniform) {
          vals.emplace_back(a.name, a.values[rng.next() % a.values.size()]);
        } else if (a.integer) {
          const auto span = static_cast<std::uint64_t>(a.high - a.low) + 1;
          vals.emplace_back(a.name, YAML::Node(number_text(a.low + static_cast<double>(rng.next() % span))));
        } else {
          vals.emplace_back(a.name, YAML::Node(number_text(a.low + (a.high - a.low) * rng.uniform())));
        }
      }
      RunSpec r = resolve_run(c, vals);
      r.index = r.group = i;
      runs.push_back(std::move(r));
    }
  }
  return runs;
}

Planner::Planner(const Campaign& c, std::size_t slice, std::size_t slice_count) : c_(&c) {
  if (slice_count == 0 || slice >= slice_count) throw std::invalid_argument("Planner: bad slice");
  if (c.mode != Mode::bisect) {
    for (auto& r : expand(c))
      if (r.index % slice_count == slice) static_runs_.push_back(std::move(r));
    expected_total_ = static_runs_.size();
    return;
  }
  std::size_t total = 1;
  for (const auto& a : c.axes) total *= a.values.size();
  const double ratio = (c.bisect.high - c.bisect.low) / c.bisect.tolerance;
  const std::size_t per_group = 2 + static_cast<std::size_t>(ratio > 1 ? std::ceil(std::log2(ratio)) : 0);
  for (std::size_t i = 0; i < total; ++i) {
    if (i % slice_count != slice) continue;
    Group g;
    g.id = i;
    std::size_t rest = i;
    std::vector<std::size_t> idx(c.axes.size());
    for (std::size_t k = c.axes.size(); k-- > 0;) {
      idx[k] = rest % c.axes[k].values.size();
      rest /= c.axes[k].values.size();
    }
    for (std::size_t k = 0; k < c.axes.size(); ++k) g.others.emplace_back(c.axes[k].name, c.axes[k].values[idx[k]]);
    g.lo = c.bisect.low;
    g.hi = c.bisect.high;
    groups_.push_back(std::move(g));
    expected_total_ += per_group;
  }
}

RunSpec Planner::make_bisect_run(Group& g, double value) {
  auto vals = g.others;
  vals.emplace_back(c_->bisect.axis, YAML::Node(number_text(value)));
  RunSpec r = resolve_run(*c_, vals);
  r.group = g.id;
  r.index = g.step++;
  g.waiting = true;
  group_of_hash_[r.hash] = g.id;
  return r;
}

std::optional<RunSpec> Planner::next() {
  if (c_->mode != Mode::bisect) {
    if (cursor_ >= static_runs_.size()) return std::nullopt;
    ++outstanding_;
    return static_runs_[cursor_++];
  }
  for (auto& g : groups_) {
    if (g.waiting || g.stage == 3) continue;
    ++outstanding_;
    if (g.stage == 0) return make_bisect_run(g, g.lo);
    if (g.stage == 1) return make_bisect_run(g, g.hi);
    return make_bisect_run(g, std::stod(number_text(0.5 * (g.lo + g.hi))));
  }
  return std::nullopt;
}

void Planner::report(const RunSpec& run, bool survived) {
  if (outstanding_ > 0) --outstanding_;
  if (c_->mode != Mode::bisect) return;
  const auto it = group_of_hash_.find(run.hash);
  if (it == group_of_hash_.end()) return;
  for (auto& g : groups_) {
    if (g.id != it->second) continue;
    g.waiting = false;
    double value = 0.0;
    for (const auto& [k, v] : run.axes)
      if (k == c_->bisect.axis) value = std::stod(v);
    if (g.stage == 0) {
      g.stage = survived ? 1 : 3;  // the low end fails: the limit is below the range
    } else if (g.stage == 1) {
      g.stage = survived ? 3 : 2;  // the high end survives: the limit is above the range
    } else {
      (survived ? g.lo : g.hi) = value;
    }
    if (g.stage == 2 && g.hi - g.lo <= c_->bisect.tolerance) g.stage = 3;
  }
}

bool Planner::finished() const {
  if (c_->mode != Mode::bisect) return cursor_ >= static_runs_.size() && outstanding_ == 0;
  for (const auto& g : groups_)
    if (g.stage != 3) return false;
  return outstanding_ == 0;
}

}  // namespace comand::campaign
