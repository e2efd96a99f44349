#include "daemon/web/viewer_source.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>

#include "daemon/control_protocol.hpp"
#include "hal/bus_plan.hpp"
#include "sim/world.hpp"

namespace comand::daemon::web {

using nlohmann::json;

namespace {

constexpr std::int64_t kBusWindowNs = 500'000'000;  // bus loads over >= 0.5 s of the control clock

// Heights as sent to the page: 0.01 mm steps (float text of 5 to 8 characters).
double round_height(double h) { return std::round(h * 1e5) / 1e5 + 0.0; }  // + 0.0: no "-0.0"

}  // namespace

json terrain_json(const sim::Terrain* t) {
  if (t == nullptr) return json{{"kind", "flat"}, {"known", false}};
  const sim::TerrainSettings& s = t->settings();
  json j{{"known", true}, {"friction", s.friction}};
  switch (t->kind()) {
    case sim::TerrainSettings::Kind::flat:
      j["kind"] = "flat";
      break;
    case sim::TerrainSettings::Kind::slope:
      j["kind"] = "slope";
      j["angle_deg"] = s.slope_angle_deg;
      j["direction_deg"] = s.slope_direction_deg;
      j["start_m"] = s.slope_has_start ? json(s.slope_start_m) : json(nullptr);
      break;
    case sim::TerrainSettings::Kind::rough: {
      j["kind"] = "rough";
      const int nx = t->samples_x(), ny = t->samples_y();
      const double dx = t->resolution_m();
      j["nx"] = nx;
      j["ny"] = ny;
      j["resolution_m"] = dx;
      j["x0"] = -0.5 * (nx - 1) * dx;  // sample (i, j) at (x0 + i dx, y0 + j dx)
      j["y0"] = -0.5 * (ny - 1) * dx;
      j["floor_m"] = t->floor_height_m();
      json h = json::array();
      for (double v : t->heights()) h.push_back(round_height(v));
      j["heights"] = std::move(h);
      break;
    }
  }
  return j;
}

json terrain_scene(const sim::Terrain* t, int max_samples) {
  if (t == nullptr) return nullptr;
  json points = json::array();
  json indices = json::array();
  const auto point = [&points](double x, double y, double z) {
    points.push_back({{"x", x}, {"y", y}, {"z", round_height(z)}});
    return static_cast<int>(points.size()) - 1;
  };
  const auto quad = [&indices](int a, int b, int c, int d) {  // a b c d counter-clockwise
    for (int i : {a, b, c, a, c, d}) indices.push_back(i);
  };
  const sim::TerrainSettings& s = t->settings();
  if (t->kind() == sim::TerrainSettings::Kind::rough) {
    const int nx = t->samples_x(), ny = t->samples_y();
    const double dx = t->resolution_m(), x0 = -0.5 * (nx - 1) * dx, y0 = -0.5 * (ny - 1) * dx;
    const int k = std::max(1, (std::max(nx, ny) - 1 + max_samples - 2) / (max_samples - 1));  // ceil((n - 1) / (max - 1))
    std::vector<int> is, js;
    for (int i = 0; i < nx; i += k) is.push_back(i);
    if (is.back() != nx - 1) is.push_back(nx - 1);
    for (int j = 0; j < ny; j += k) js.push_back(j);
    if (js.back() != ny - 1) js.push_back(ny - 1);
    const auto& h = t->heights();
    for (int j : js)
      for (int i : is) {
        (void)point(x0 + i * dx, y0 + j * dx, h[static_cast<std::size_t>(j) * static_cast<std::size_t>(nx) + static_cast<std::size_t>(i)]);
      }
    const int w = static_cast<int>(is.size());
    for (int b = 0; b + 1 < static_cast<int>(js.size()); ++b)
      for (int a = 0; a + 1 < w; ++a) quad(b * w + a, b * w + a + 1, (b + 1) * w + a + 1, (b + 1) * w + a);
    const double f = t->floor_height_m(), L = 20.0;
    quad(point(-L, -L, f), point(L, -L, f), point(L, L, f), point(-L, L, f));
  } else {
    const double L = 10.0;
    const double d = s.slope_direction_deg * std::numbers::pi / 180.0;
    const auto at = [&](double u, double v) {  // (along, across) -> world, on the surface
      const double x = u * std::cos(d) - v * std::sin(d), y = u * std::sin(d) + v * std::cos(d);
      return point(x, y, t->height_m(x, y));
    };
    std::vector<double> us{-L, L};
    if (t->kind() == sim::TerrainSettings::Kind::slope && s.slope_has_start) us = {-L, s.slope_start_m, L};
    for (std::size_t i = 0; i + 1 < us.size(); ++i) quad(at(us[i], -L), at(us[i + 1], -L), at(us[i + 1], L), at(us[i], L));
  }
  json tri{{"pose", {{"position", {{"x", 0}, {"y", 0}, {"z", 0}}}, {"orientation", {{"x", 0}, {"y", 0}, {"z", 0}, {"w", 1}}}}},
           {"points", points},
           {"color", {{"r", 0.54}, {"g", 0.5}, {"b", 0.42}, {"a", 1.0}}},
           {"colors", json::array()},
           {"indices", indices}};
  json e{{"timestamp", {{"sec", 0}, {"nsec", 0}}}, {"frame_id", "world"}, {"id", "terrain"},
         {"lifetime", {{"sec", 0}, {"nsec", 0}}}, {"frame_locked", false}, {"metadata", json::array()},
         {"arrows", json::array()}, {"cubes", json::array()}, {"spheres", json::array()},
         {"cylinders", json::array()}, {"lines", json::array()}, {"triangles", json::array({tri})},
         {"texts", json::array()}, {"models", json::array()}};
  return json{{"deletions", json::array()}, {"entities", json::array({e})}};
}

// ---- RuntimeSource ----

RuntimeSource::RuntimeSource(Runtime& runtime) : runtime_(runtime) {
  if (sim::World* w = runtime.world()) terrain_ = &w->terrain();
}

bool RuntimeSource::simulated() const { return runtime_.config().backend == Backend::kInprocSim; }

json RuntimeSource::extra_state() {
  const hal::BusPlan& plan = runtime_.bus_plan();
  const std::int64_t now = runtime_.clock_ns();
  if (window_start_.size() != plan.buses.size()) {
    window_start_.clear();
    for (std::size_t b = 0; b < plan.buses.size(); ++b) window_start_.push_back(runtime_.bus_traffic(b));
    window_start_ns_ = now;
  } else if (now - window_start_ns_ >= kBusWindowNs) {
    const double window_s = static_cast<double>(now - window_start_ns_) * 1e-9;
    json buses = json::array();
    for (std::size_t b = 0; b < plan.buses.size(); ++b) {
      const hal::BusConfig& bc = plan.buses[b];
      const hal::BusTraffic t = runtime_.bus_traffic(b);
      const hal::BusTraffic& t0 = window_start_[b];
      const double nominal = static_cast<double>(t.nominal_bits - t0.nominal_bits) / bc.bitrate;
      const double data = bc.fd() ? static_cast<double>(t.data_bits - t0.data_bits) / bc.data_bitrate : 0.0;
      buses.push_back({{"name", bc.name},
                       {"load_percent", std::round(1000.0 * (nominal + data) / window_s) / 10.0},
                       {"frames_per_s", std::round(static_cast<double>(t.frames - t0.frames) / window_s)},
                       {"errors", t.tx_errors + t.error_frames + t.tx_dropped + t.rx_dropped},
                       {"state", hal::to_string(t.state)},
                       {"window_s", window_s}});
      window_start_[b] = t;
    }
    window_start_ns_ = now;
    buses_ = std::move(buses);
  }
  return json{{"buses", buses_}};
}

json RuntimeSource::extra_config() const {
  json planned = json::array();
  const hal::BusPlan& plan = runtime_.bus_plan();
  const auto loads = hal::compute_bus_loads(plan);
  for (std::size_t b = 0; b < plan.buses.size(); ++b) {
    planned.push_back({{"name", plan.buses[b].name},
                       {"nodes", loads[b].nodes},
                       {"bitrate", plan.buses[b].bitrate},
                       {"peak_load_percent", 100.0 * loads[b].peak},
                       {"average_load_percent", 100.0 * loads[b].average}});
  }
  return json{{"mode", "live"}, {"buses", planned}};
}

// ---- ReplaySource ----

ReplaySource::ReplaySource(TelemetryLog log, std::shared_ptr<const control::Robot> robot,
                           std::unique_ptr<sim::Terrain> terrain, bool loop)
    : log_(std::move(log)), robot_(std::move(robot)), terrain_(std::move(terrain)), loop_(loop) {
  if (log_.records.empty()) throw std::runtime_error("replay: the log has no records");
  const control::Model& m = robot_->model;
  if (static_cast<int>(log_.joint_names.size()) != m.num_joints()) {
    throw std::runtime_error("replay: the log has " + std::to_string(log_.joint_names.size()) +
                             " joints, the robot model " + std::to_string(m.num_joints()));
  }
  for (int j = 0; j < m.num_joints(); ++j) {
    if (log_.joint_names[static_cast<std::size_t>(j)] != m.joint(j).name) {
      throw std::runtime_error("replay: joint " + std::to_string(j) + " of the log is '" +
                               log_.joint_names[static_cast<std::size_t>(j)] + "', of the robot model '" +
                               m.joint(j).name + "' (another robot?)");
    }
  }
  anchor_t_ = start_s();
}

bool ReplaySource::simulated() const { return log_.records.front().truth_valid != 0; }

double ReplaySource::now_s() {
  if (!playing_) return anchor_t_;
  const double t = anchor_t_ + speed_ * std::chrono::duration<double>(Clock::now() - anchor_wall_).count();
  if (t <= end_s()) return t;
  if (loop_ && end_s() > start_s()) {
    anchor_t_ = start_s();
    anchor_wall_ = Clock::now();
    return anchor_t_;
  }
  playing_ = false;
  anchor_t_ = end_s();
  return anchor_t_;
}

void ReplaySource::play(double speed) {
  anchor_t_ = now_s();
  if (anchor_t_ >= end_s()) anchor_t_ = start_s();  // play at the end starts over
  speed_ = speed;
  anchor_wall_ = Clock::now();
  playing_ = true;
}

void ReplaySource::pause() {
  anchor_t_ = now_s();
  playing_ = false;
}

void ReplaySource::seek(double t) {
  anchor_t_ = std::clamp(t, start_s(), end_s());
  anchor_wall_ = Clock::now();
}

const TelemetryRecord& ReplaySource::at(double t) const {
  const auto it = std::upper_bound(log_.records.begin(), log_.records.end(), t,
                                   [](double v, const TelemetryRecord& r) { return v < r.time_s; });
  return it == log_.records.begin() ? *it : *std::prev(it);
}

TelemetryRecord ReplaySource::record() { return at(now_s()); }

RuntimeStatus replay_status(const TelemetryRecord& r) {
  RuntimeStatus s;
  s.cycle = r.cycle;
  s.time_s = r.time_s;
  s.state = static_cast<SupervisorState>(r.supervisor_state);
  s.controller_status = static_cast<control::ControllerStatus>(r.controller_status);
  s.gait_phase = r.gait_phase;
  s.support = r.support;
  s.overruns = r.overruns;
  s.estimate_valid = true;
  return s;
}

RuntimeStatus ReplaySource::status() { return replay_status(at(now_s())); }

json ReplaySource::extra_state() {
  const double t = now_s();
  return json{{"replay", {{"time_s", t}, {"start_s", start_s()}, {"end_s", end_s()},
                          {"playing", playing_}, {"speed", speed_}, {"loop", loop_},
                          {"records", log_.records.size()}}}};
}

json ReplaySource::extra_config() const {
  json files = json::array();
  for (const auto& f : log_.files) files.push_back(f.filename().string());
  return json{{"mode", "replay"},
              {"buses", json::array()},
              {"replay", {{"files", files}, {"start_s", start_s()}, {"end_s", end_s()},
                          {"records", log_.records.size()}, {"start_utc", log_.start_utc},
                          {"skipped_runs", log_.skipped_runs}}}};
}

std::optional<json> ReplaySource::local_request(const json& request) {
  const json id = request.contains("id") ? request["id"] : json(nullptr);
  const std::string cmd = request.value("cmd", "");
  const json args = request.contains("args") && request["args"].is_object() ? request["args"] : json::object();
  const auto number = [&](const char* key, double& out) -> bool {
    if (!args.contains(key)) return false;
    if (!args[key].is_number()) throw RequestError(ErrorCode::invalid_argument, cmd + ": '" + key + "' must be a number");
    out = args[key].get<double>();
    if (!std::isfinite(out)) throw RequestError(ErrorCode::invalid_argument, cmd + ": '" + key + "' must be finite");
    return true;
  };
  try {
    if (cmd == "replay_play") {
      double speed = speed_;
      if (number("speed", speed) && (speed <= 0.0 || speed > 100.0)) {
        throw RequestError(ErrorCode::invalid_argument,
                           "replay_play: 'speed' = " + std::to_string(speed) + " out of range (0, 100]");
      }
      play(speed);
    } else if (cmd == "replay_pause") {
      pause();
    } else if (cmd == "replay_seek") {
      double t = 0.0;
      if (!number("time_s", t)) throw RequestError(ErrorCode::invalid_argument, "replay_seek: 'time_s' missing");
      seek(t);
    } else if (cmd == "status") {
      // below
    } else {
      throw RequestError(ErrorCode::wrong_state,
                         cmd + ": this is a replay of a recorded log (coman-view): there is no robot to command");
    }
  } catch (const RequestError& e) {
    return make_error_response(e.code, e.what(), id);
  }
  json result = extra_state()["replay"];
  result["state"] = to_string(static_cast<SupervisorState>(at(now_s()).supervisor_state));
  return make_ok_response(result, id);
}

}  // namespace comand::daemon::web
