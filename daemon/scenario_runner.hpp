#pragma once
// Headless scenario runner: the simulated COMAN (sim::World) driven in lockstep through the
// robot's sensors only, following the scenario's command profile, and a report of what happened.
// Every run goes through the daemon runtime (daemon::Runtime: emulated CiA 402 drives and IMU on
// in-process CAN buses, RobotHardware, supervisor, controller) — the code path of comand itself,
// with the drives' one-period actuation delay and unit quantisation. (The former `direct` path,
// the controller without HAL and supervisor, was removed: one closed-loop path under every test.)
//
// Thread contract: single-threaded; ScenarioSession and run_scenario() run the runtime's cycles
// on the calling thread (lockstep).

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "control/controller.hpp"
#include "control/robot_description.hpp"
#include "daemon/runtime.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"

namespace comand::daemon {

struct Percentiles {
  double p50 = 0.0;
  double p99 = 0.0;
  double max = 0.0;
};

// A stretch of time the supervisor spent in damping or estop.
struct DampingEpisode {
  std::string state;   // "damping" or "estop"
  std::string cause;   // the supervisor's fault cause (docs/daemon.md)
  double start_s = 0.0;
  double end_s = -1.0;  // -1: still damping at the end of the run
};

struct ScenarioReport {
  std::string scenario;
  std::uint64_t seed = 0;
  bool fell = false;
  double fall_time_s = -1.0;  // -1 when it did not fall
  std::string fall_reason;    // "base_low" (base height above the terrain under it), "tilt",
                              // "non_foot_contact", "simulation_unstable"
  double sim_time_s = 0.0;
  double wall_time_s = 0.0;
  double distance_m = 0.0;   // CoM, horizontal, start to end
  double mean_vx_mps = 0.0;  // steady part (second half), heading frame
  double mean_vy_mps = 0.0;
  double mean_wz_radps = 0.0;
  double velocity_tracking_rmse = 0.0;  // m/s, 0.8 s windows after the first 2 s, heading frame
  int steps = 0;
  double max_tilt_deg = 0.0;
  // Mimic joints (simulator truth): largest and RMS |q_m − k q_l − b| over the run, rad (m for
  // a prismatic one); 0 without mimic joints.
  double max_mimic_error = 0.0;
  double rms_mimic_error = 0.0;
  Percentiles cycle_us, mpc_us, qp_us;
  std::uint64_t qp_failures = 0;  // cycles whose controller update failed
  std::uint64_t estimator_failures = 0;
  // Controller cycles whose accelerometer sample was clipped at the IMU's range on some axis.
  std::uint64_t imu_saturated_samples = 0;
  std::string path = "daemon";          // always the daemon runtime (kept for report readers)
  std::string daemon_config;            // the daemon configuration file, or "(built-in daemon defaults)"
  std::string bus_plan;                 // the plan file, or "bus plan generated from <robot.yaml>"
  std::string supervisor_state;         // at the end
  std::string supervisor_fault;         // first fault cause, "" if none
  double supervisor_fault_time_s = -1.0;
  std::vector<DampingEpisode> damping_episodes;  // every episode, oldest first
  bool left_standing_walking = false;  // the supervisor was ever outside standing/walking
};

class ScenarioSession;

struct ScenarioRunOptions {
  // Daemon configuration for the runtime path (bus plan, supervisor limits); default:
  // ../comand/sim.yaml next to the scenario file. Its simulation/telemetry settings are replaced.
  std::filesystem::path daemon_config;
  // run_scenario() calls this once the session is armed (t_s = 0) and after every step (t_s: the
  // scenario time reached), on its own thread (coman-scenario --view: the live view, pacing).
  std::function<void(ScenarioSession&, double t_s)> on_step;
  // Called once at the end of the run, while the session still exists (coman-scenario --view:
  // --view-hold, then the live view is stopped before the runtime goes).
  std::function<void(ScenarioSession&)> on_finish;
};

// Base height above the terrain directly under the base origin, m.
[[nodiscard]] double base_height_above_terrain_m(const sim::GroundTruth& truth,
                                                 const sim::Terrain& terrain) noexcept;
// The report's fall rule: "base_low" when the base is below 60 % of its start height above the
// terrain under it (start_height_m; a long descent is no fall), "tilt" over 45°,
// "non_foot_contact" when a link other than a foot touches the ground; nullptr: no fall.
[[nodiscard]] const char* fall_reason(const sim::GroundTruth& truth, const sim::Terrain& terrain,
                                      double start_height_m) noexcept;

// A scenario run through the daemon runtime in lockstep, one control period per step(): boots the
// emulated drives, arms without a ramp (the scenario starts standing; the virtual gantry releases
// when standing) and follows the commands given to step(). The simulated time of the world starts
// when the robot stands. Throws std::runtime_error on configuration errors or when the daemon does
// not arm.
class ScenarioSession {
 public:
  ScenarioSession(const sim::Scenario& scenario, const control::ControllerConfig& config,
                  const ScenarioRunOptions& options = {});

  // One control period. walk: a walk request with `command` (sent when it changes), else a stop
  // request once. Returns the controller's status of the cycle.
  control::ControllerStatus step(const control::VelocityCommand& command, bool walk);

  [[nodiscard]] const sim::GroundTruth& truth() const noexcept { return truth_; }
  [[nodiscard]] const control::Controller& controller() const noexcept {
    return runtime_.controller();
  }
  [[nodiscard]] SupervisorState state() const noexcept { return runtime_.supervisor().state(); }
  [[nodiscard]] const sim::Terrain& terrain() noexcept { return runtime_.world()->terrain(); }
  // Base height above the terrain directly under the base, m.
  [[nodiscard]] double base_height_above_terrain_m() noexcept;
  [[nodiscard]] Runtime& runtime() noexcept { return runtime_; }
  [[nodiscard]] double cycle_us() const noexcept { return cycle_us_; }
  // Damping/estop episodes so far and whether the supervisor ever left standing/walking after
  // arming.
  [[nodiscard]] const std::vector<DampingEpisode>& damping_episodes() const noexcept {
    return episodes_;
  }
  [[nodiscard]] bool left_standing_walking() const noexcept { return left_; }
  // Fills the supervisor fields of a report.
  void finish(ScenarioReport& r);

 private:
  static DaemonConfig make_config(const sim::Scenario& s, const ScenarioRunOptions& o);
  static RuntimeOptions runtime_options(const sim::Scenario& s, const control::ControllerConfig& c);

  Runtime runtime_;
  sim::GroundTruth truth_{};
  control::VelocityCommand sent_{};
  bool walking_ = false;
  std::string fault_;
  double fault_time_s_ = -1.0;
  double cycle_us_ = 0.0;
  std::vector<DampingEpisode> episodes_;
  bool left_ = false;
};

// Serialises the report as JSON (keys of the issue: fell, fall_time_s, sim_time_s, wall_time_s,
// distance_m, mean_velocity {x, y, yaw}, velocity_tracking_rmse, steps, max_tilt_deg,
// timing_us {cycle, mpc, qp: p50, p99, max}, qp_failures, supervisor {state, fault, fault_time_s,
// left_standing_walking, damping_episodes [{state, cause, start_s, end_s}]}). Timings are the only non-deterministic
// fields.
[[nodiscard]] std::string to_json(const ScenarioReport& report, bool with_timings = true);

// Runs the scenario to its end or to a fall. `log`, if not null, receives one CSV line per cycle
// (header first; columns in docs/scenarios.md). Throws std::runtime_error on configuration errors.
[[nodiscard]] ScenarioReport run_scenario(const sim::Scenario& scenario,
                                          const control::ControllerConfig& config,
                                          std::FILE* log = nullptr,
                                          const ScenarioRunOptions& options = {});

}  // namespace comand::daemon
