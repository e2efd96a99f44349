#include "daemon/scenario_runner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "control/params.hpp"
#include "sim/world.hpp"

namespace comand::daemon {
namespace {

Percentiles percentiles(std::vector<double>& samples) {
  Percentiles p;
  if (samples.empty()) return p;
  std::sort(samples.begin(), samples.end());
  auto at = [&](double f) {
    const auto i = static_cast<std::size_t>(std::min<double>(
        f * static_cast<double>(samples.size() - 1), static_cast<double>(samples.size() - 1)));
    return samples[i];
  };
  p.p50 = at(0.5);
  p.p99 = at(0.99);
  p.max = samples.back();
  return p;
}

double yaw_of(const sim::Quat& q) {
  const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
  const Eigen::Vector3d x = b * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

double tilt_of(const sim::Quat& q) {
  const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
  return std::acos(std::clamp((b * Eigen::Vector3d::UnitZ()).z(), -1.0, 1.0));
}

}  // namespace

std::string to_json(const ScenarioReport& r, bool with_timings) {
  nlohmann::ordered_json j;
  j["scenario"] = r.scenario;
  j["seed"] = r.seed;
  j["fell"] = r.fell;
  j["fall_time_s"] =
      r.fell ? nlohmann::ordered_json(r.fall_time_s) : nlohmann::ordered_json(nullptr);
  j["fall_reason"] = r.fall_reason;
  j["sim_time_s"] = r.sim_time_s;
  if (with_timings) j["wall_time_s"] = r.wall_time_s;
  j["distance_m"] = r.distance_m;
  j["mean_velocity"] = {{"x", r.mean_vx_mps}, {"y", r.mean_vy_mps}, {"yaw", r.mean_wz_radps}};
  j["velocity_tracking_rmse"] = r.velocity_tracking_rmse;
  j["steps"] = r.steps;
  j["max_tilt_deg"] = r.max_tilt_deg;
  j["mimic_error"] = {{"max", r.max_mimic_error}, {"rms", r.rms_mimic_error}};
  if (with_timings) {
    auto pj = [](const Percentiles& p) {
      return nlohmann::ordered_json{{"p50", p.p50}, {"p99", p.p99}, {"max", p.max}};
    };
    j["timing_us"] = {{"cycle", pj(r.cycle_us)}, {"mpc", pj(r.mpc_us)}, {"qp", pj(r.qp_us)}};
  }
  j["qp_failures"] = r.qp_failures;
  j["estimator_failures"] = r.estimator_failures;
  j["imu_saturated_samples"] = r.imu_saturated_samples;
  j["path"] = r.path;
  j["daemon_config"] = r.daemon_config;
  j["bus_plan"] = r.bus_plan;
  nlohmann::ordered_json episodes = nlohmann::ordered_json::array();
  for (const DampingEpisode& e : r.damping_episodes) {
    episodes.push_back({{"state", e.state},
                        {"cause", e.cause},
                        {"start_s", e.start_s},
                        {"end_s", e.end_s >= 0 ? nlohmann::ordered_json(e.end_s)
                                               : nlohmann::ordered_json(nullptr)}});
  }
  j["supervisor"] = {{"state", r.supervisor_state},
                     {"fault", r.supervisor_fault},
                     {"fault_time_s", r.supervisor_fault_time_s >= 0
                                          ? nlohmann::ordered_json(r.supervisor_fault_time_s)
                                          : nlohmann::ordered_json(nullptr)},
                     {"left_standing_walking", r.left_standing_walking},
                     {"damping_episodes", episodes}};
  return j.dump(2);
}

ScenarioSession::ScenarioSession(const sim::Scenario& s, const control::ControllerConfig& c,
                                 const ScenarioRunOptions& o)
    : runtime_(make_config(s, o), runtime_options(s, c)) {
  runtime_.boot();
  // Arm (no ramp: the scenario starts standing); the virtual gantry releases when standing.
  for (int i = 0; i < 5000 && runtime_.supervisor().state() != SupervisorState::kStanding; ++i) {
    runtime_.cycle();
    if (runtime_.supervisor().state() == SupervisorState::kDamping) break;
  }
  (void)runtime_.service();
  if (runtime_.supervisor().state() != SupervisorState::kStanding) {
    throw std::runtime_error("scenario '" + s.name + "': the daemon did not arm (state " +
                             to_string(runtime_.supervisor().state()) + ", fault " +
                             to_string(runtime_.supervisor().last_fault()) + ")");
  }
  runtime_.world()->ground_truth(truth_);
}

control::ControllerStatus ScenarioSession::step(const control::VelocityCommand& cmd, bool walk) {
  const bool changed = cmd.vx_mps != sent_.vx_mps || cmd.vy_mps != sent_.vy_mps ||
                       cmd.wz_radps != sent_.wz_radps;
  const SupervisorState st = runtime_.supervisor().state();
  if (walk && (changed || !walking_) &&
      (st == SupervisorState::kStanding || st == SupervisorState::kWalking)) {
    if (!runtime_.request_walk(cmd)) {
      sent_ = cmd;
      walking_ = true;
    }
  } else if (!walk && walking_) {
    (void)runtime_.request_stop();
    walking_ = false;
    sent_ = {};
  }
  runtime_.cycle();
  runtime_.world()->ground_truth(truth_);
  const RuntimeStatus s = runtime_.status();
  const bool faulted = s.state == SupervisorState::kDamping || s.state == SupervisorState::kEstop;
  if (s.state != SupervisorState::kStanding && s.state != SupervisorState::kWalking) left_ = true;
  if (fault_.empty() && faulted) {
    fault_ = to_string(s.fault);
    fault_time_s_ = truth_.time_s;
  }
  const bool in_episode = !episodes_.empty() && episodes_.back().end_s < 0.0;
  if (faulted && !in_episode) {
    episodes_.push_back({to_string(s.state), to_string(s.fault), truth_.time_s, -1.0});
  } else if (!faulted && in_episode) {
    episodes_.back().end_s = truth_.time_s;
  }
  cycle_us_ = s.cycle_us;
  return s.controller_status;
}

double ScenarioSession::base_height_above_terrain_m() noexcept {
  return daemon::base_height_above_terrain_m(truth_, runtime_.world()->terrain());
}

double base_height_above_terrain_m(const sim::GroundTruth& truth, const sim::Terrain& terrain) noexcept {
  const auto& b = truth.base.translation;
  return b[2] - terrain.height_m(b[0], b[1]);
}

const char* fall_reason(const sim::GroundTruth& truth, const sim::Terrain& terrain,
                        double start_height_m) noexcept {
  const char* reason = nullptr;
  if (base_height_above_terrain_m(truth, terrain) < 0.6 * start_height_m) reason = "base_low";
  if (tilt_of(truth.base.rotation) > std::numbers::pi / 4.0) reason = "tilt";
  if (truth.other_contact_points > 0) reason = "non_foot_contact";
  return reason;
}

void ScenarioSession::finish(ScenarioReport& r) {
  (void)runtime_.service();
  r.path = "daemon";
  r.daemon_config = runtime_.config().source.string();
  r.bus_plan = runtime_.bus_plan().source;
  r.supervisor_state = to_string(runtime_.supervisor().state());
  r.supervisor_fault = fault_;
  r.supervisor_fault_time_s = fault_time_s_;
  r.damping_episodes = episodes_;
  r.left_standing_walking = left_;
}

RuntimeOptions ScenarioSession::runtime_options(const sim::Scenario& s,
                                               const control::ControllerConfig& c) {
  RuntimeOptions r;
  r.lockstep = true;
  r.telemetry = false;
  r.scenario = &s;
  r.controller = c;
  return r;
}

DaemonConfig ScenarioSession::make_config(const sim::Scenario& s, const ScenarioRunOptions& o) {
  std::filesystem::path file = o.daemon_config;
  if (file.empty()) {
    if (s.source.empty()) {
      throw std::runtime_error("scenario '" + s.name +
                               "': no daemon configuration given (ScenarioRunOptions::daemon_config)");
    }
    file = (s.source.parent_path() / "../comand/sim.yaml").lexically_normal();
  }
  // A robot without a daemon configuration of its own: the defaults, and a bus plan generated
  // from its robot description (docs/new-robot.md).
  DaemonConfig c = o.daemon_config.empty() && !std::filesystem::exists(file)
                       ? parse_daemon_config("robot: '" + std::filesystem::absolute(s.robot_yaml).string() +
                                                 "'\nbackend: inproc_sim\nsimulation: {scenario: '" +
                                                 std::filesystem::absolute(s.source).string() + "'}\n",
                                             s.source.parent_path() / "(built-in daemon defaults)")
                       : load_daemon_config(file);
  c.backend = Backend::kInprocSim;
  c.robot = s.robot_yaml;
  c.period_s = s.physics.control_period_s;
  c.telemetry.enabled = false;
  c.auto_arm = true;
  c.supervisor.arm_ramp_s = 0.0;
  return c;
}

ScenarioReport run_scenario(const sim::Scenario& scenario, const control::ControllerConfig& base_config,
                            std::FILE* log, const ScenarioRunOptions& options) {
  // The scenario's own controller parameters (its robot setup, e.g. the known loop delay).
  control::ControllerConfig config;
  try {
    config = control::with_controller_params(base_config, scenario.controller_params);
  } catch (const std::exception& e) {
    throw std::runtime_error("scenario '" + scenario.name + "': parameters: " + e.what());
  }
  if (std::abs(config.period_s - scenario.physics.control_period_s) > 1e-12) {
    throw std::runtime_error("scenario '" + scenario.name + "': control period " +
                             std::to_string(scenario.physics.control_period_s) +
                             " s differs from the controller's " + std::to_string(config.period_s) +
                             " s");
  }
  auto stepper = std::make_unique<ScenarioSession>(scenario, config, options);
  const double dt = scenario.physics.control_period_s;
  const control::Controller& controller = stepper->controller();
  ScenarioReport r;
  r.scenario = scenario.name;
  r.seed = scenario.seed;
  const sim::GroundTruth& truth = stepper->truth();
  const double h0 = stepper->base_height_above_terrain_m();
  const double x0 = truth.com_m[0], y0 = truth.com_m[1];
  const auto ticks = static_cast<std::size_t>(std::llround(scenario.duration_s / dt));
  std::vector<double> cycle_us, mpc_us, qp_us;
  cycle_us.reserve(ticks);
  mpc_us.reserve(ticks);
  qp_us.reserve(ticks);
  // Heading-frame CoM velocity, integrated for the steady part and per 0.8 s window.
  const std::size_t half = ticks / 2;
  double sum_vx = 0, sum_vy = 0, yaw_change = 0;
  const auto window = static_cast<std::size_t>(std::llround(0.8 / dt));
  const auto skip = static_cast<std::size_t>(std::llround(2.0 / dt));
  double win_vx = 0, win_vy = 0, win_cx = 0, win_cy = 0, sq = 0, mimic_sq = 0;
  int windows = 0;
  double prev_yaw = yaw_of(truth.base.rotation);
  if (log != nullptr) {
    std::fprintf(
        log,
        "t_s,com_x,com_y,com_z,com_vx,com_vy,com_vz,left_x,left_y,right_x,right_y,next_step_x,"
        "next_step_y,cmd_vx,cmd_vy,cmd_wz,phase,support,status,qp_status,qp_iterations,"
        "phase_time_s,phase_duration_s,left_fz_est,right_fz_est,left_touchdown,right_touchdown,"
        "left_fz,right_fz,est_com_vx,est_com_vy,est_com_x,est_com_y,left_z,right_z,left_ground_z,"
        "right_ground_z,left_tilt_deg,right_tilt_deg,base_tilt_deg,swing_ref_z,est_left_z,"
        "est_right_z,left_points,right_points,base_vx,base_vy,base_vz,est_base_vx,est_base_vy,"
        "est_base_vz,est_contact_l,est_contact_r\n");
  }
  const auto wall0 = std::chrono::steady_clock::now();
  if (options.on_step) options.on_step(*stepper, 0.0);
  std::size_t k = 0;
  for (; k < ticks; ++k) {
    const double t = static_cast<double>(k) * dt;
    const sim::VelocityCommand c = sim::command_at(scenario.command, t);
    const control::VelocityCommand cmd{c.vx_m_s, c.vy_m_s, c.wz_rad_s};
    const bool walk = std::abs(c.vx_m_s) + std::abs(c.vy_m_s) + std::abs(c.wz_rad_s) > 1e-3;
    const control::ControllerStatus st = stepper->step(cmd, walk);
    if (options.on_step) options.on_step(*stepper, t + dt);
    if (st == control::ControllerStatus::kEstimatorFailed) {
      ++r.estimator_failures;
    } else if (st == control::ControllerStatus::kWbcFailed) {
      ++r.qp_failures;
    }
    const control::ControllerTimings& tm = controller.timings();
    cycle_us.push_back(stepper->cycle_us());
    mpc_us.push_back(tm.mpc_us);
    qp_us.push_back(tm.wbc_us);
    const double tilt = tilt_of(truth.base.rotation);
    r.max_tilt_deg = std::max(r.max_tilt_deg, tilt * 180.0 / std::numbers::pi);
    r.max_mimic_error = std::max(r.max_mimic_error, truth.mimic_error);
    mimic_sq += truth.mimic_error * truth.mimic_error;
    const double yaw = yaw_of(truth.base.rotation);
    const double vx =
        std::cos(yaw) * truth.com_velocity_m_s[0] + std::sin(yaw) * truth.com_velocity_m_s[1];
    const double vy =
        -std::sin(yaw) * truth.com_velocity_m_s[0] + std::cos(yaw) * truth.com_velocity_m_s[1];
    if (k >= half) {
      sum_vx += vx;
      sum_vy += vy;
      yaw_change += std::remainder(yaw - prev_yaw, 2.0 * std::numbers::pi);
    }
    prev_yaw = yaw;
    if (k >= skip) {
      win_vx += vx, win_vy += vy, win_cx += c.vx_m_s, win_cy += c.vy_m_s;
      if ((k - skip + 1) % window == 0) {
        const double n = static_cast<double>(window);
        sq += std::pow(win_vx / n - win_cx / n, 2) + std::pow(win_vy / n - win_cy / n, 2);
        ++windows;
        win_vx = win_vy = win_cx = win_cy = 0;
      }
    }
    if (log != nullptr) {
      const control::GaitOutput& g = controller.gait();
      std::fprintf(log,
                   "%.4f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%.4f,%.4f,%."
                   "4f,%s,%s,%s,%s,%d,%.4f,%.4f,%.1f,%.1f,%d,%d,%.1f,%.1f,%.5f,%.5f,%.5f,%.5f",
                   t + dt, truth.com_m[0], truth.com_m[1], truth.com_m[2],
                   truth.com_velocity_m_s[0], truth.com_velocity_m_s[1], truth.com_velocity_m_s[2],
                   truth.left_sole.translation[0], truth.left_sole.translation[1],
                   truth.right_sole.translation[0], truth.right_sole.translation[1],
                   g.plan.footstep_m[1].x(), g.plan.footstep_m[1].y(), c.vx_m_s, c.vy_m_s,
                   c.wz_rad_s, control::to_string(g.phase),
                   g.support == control::Support::kLeft ? "left" : "right", control::to_string(st),
                   control::qp::to_string(controller.wbc().qp_status()),
                   controller.wbc().qp_info().iterations, g.phase_time_s, g.phase_duration_s,
                   controller.contact_estimator().normal_force(0),
                   controller.contact_estimator().normal_force(1),
                   controller.contact_estimator().in_contact(0) ? 1 : 0,
                   controller.contact_estimator().in_contact(1) ? 1 : 0,
                   truth.left_foot.force_n[2], truth.right_foot.force_n[2],
                   controller.gait_input().com_v.x(), controller.gait_input().com_v.y(),
                   controller.gait_input().com_p.x(), controller.gait_input().com_p.y());
      const sim::Terrain& ground = stepper->terrain();
      constexpr double kDeg = 180.0 / std::numbers::pi;
      std::fprintf(log, ",%.5f,%.5f,%.5f,%.5f,%.2f,%.2f,%.2f,%.5f,%.5f,%.5f,%zu,%zu",
                   truth.left_sole.translation[2], truth.right_sole.translation[2],
                   ground.height_m(truth.left_sole.translation[0], truth.left_sole.translation[1]),
                   ground.height_m(truth.right_sole.translation[0], truth.right_sole.translation[1]),
                   tilt_of(truth.left_sole.rotation) * kDeg, tilt_of(truth.right_sole.rotation) * kDeg,
                   tilt_of(truth.base.rotation) * kDeg, g.swing_ref.p.z(),
                   controller.gait_input().foot[0].p.z(), controller.gait_input().foot[1].p.z(),
                   truth.left_foot.point_count, truth.right_foot.point_count);
      const Eigen::Vector3d& vb = controller.estimate().base_velocity_world;
      std::fprintf(log, ",%.5f,%.5f,%.5f,%.5f,%.5f,%.5f,%d,%d\n", truth.base_linear_velocity_m_s[0],
                   truth.base_linear_velocity_m_s[1], truth.base_linear_velocity_m_s[2], vb.x(), vb.y(),
                   vb.z(), controller.estimate().contact[0] ? 1 : 0, controller.estimate().contact[1] ? 1 : 0);
    }
    const char* reason = fall_reason(truth, stepper->terrain(), h0);
    if (reason != nullptr) {
      r.fell = true;
      r.fall_reason = reason;
      r.fall_time_s = t + dt;
      ++k;
      break;
    }
  }
  r.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  r.sim_time_s = static_cast<double>(k) * dt;
  r.distance_m = std::hypot(truth.com_m[0] - x0, truth.com_m[1] - y0);
  const double steady_n = static_cast<double>(k > half ? k - half : 0);
  if (steady_n > 0) {
    r.mean_vx_mps = sum_vx / steady_n;
    r.mean_vy_mps = sum_vy / steady_n;
    r.mean_wz_radps = yaw_change / (steady_n * dt);
  }
  r.velocity_tracking_rmse = windows > 0 ? std::sqrt(sq / windows) : 0.0;
  r.steps = controller.gait().steps;
  r.imu_saturated_samples = controller.state_estimator().saturated_samples();
  r.rms_mimic_error = k > 0 ? std::sqrt(mimic_sq / static_cast<double>(k)) : 0.0;
  r.cycle_us = percentiles(cycle_us);
  r.mpc_us = percentiles(mpc_us);
  r.qp_us = percentiles(qp_us);
  stepper->finish(r);
  if (options.on_finish) options.on_finish(*stepper);
  return r;
}

}  // namespace comand::daemon
