#pragma once
// Headless scenario runner: the simulated COMAN (sim::World) driven in lockstep through the
// robot's sensors only, following the scenario's command profile, and a report of what happened.
// By default through the daemon runtime (daemon::Runtime: emulated CiA 402 drives and IMU on
// in-process CAN buses, RobotHardware, supervisor, controller) — the code path of comand itself,
// with the drives' one-period actuation delay and unit quantisation. `direct` calls the controller
// without the HAL (daemon::SimLoop), for comparisons.

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "control/controller.hpp"
#include "control/robot_description.hpp"
#include "sim/scenario.hpp"

namespace comand::daemon {

struct Percentiles {
  double p50 = 0.0;
  double p99 = 0.0;
  double max = 0.0;
};

struct ScenarioReport {
  std::string scenario;
  std::uint64_t seed = 0;
  bool fell = false;
  double fall_time_s = -1.0;  // -1 when it did not fall
  std::string fall_reason;    // "base_low", "tilt", "non_foot_contact"
  double sim_time_s = 0.0;
  double wall_time_s = 0.0;
  double distance_m = 0.0;   // CoM, horizontal, start to end
  double mean_vx_mps = 0.0;  // steady part (second half), heading frame
  double mean_vy_mps = 0.0;
  double mean_wz_radps = 0.0;
  double velocity_tracking_rmse = 0.0;  // m/s, 0.8 s windows after the first 2 s, heading frame
  int steps = 0;
  double max_tilt_deg = 0.0;
  Percentiles cycle_us, mpc_us, qp_us;
  std::uint64_t qp_failures = 0;  // cycles whose controller update failed
  std::uint64_t estimator_failures = 0;
  std::string path = "daemon";          // "daemon" (runtime + HAL) or "direct"
  std::string supervisor_state;         // at the end (daemon path)
  std::string supervisor_fault;         // first fault cause, "" if none (daemon path)
  double supervisor_fault_time_s = -1.0;
};

struct ScenarioRunOptions {
  bool direct = false;  // controller without HAL/supervisor (daemon::SimLoop)
  // Daemon configuration for the runtime path (bus plan, supervisor limits); default:
  // ../comand/sim.yaml next to the scenario file. Its simulation/telemetry settings are replaced.
  std::filesystem::path daemon_config;
};

// Serialises the report as JSON (keys of the issue: fell, fall_time_s, sim_time_s, wall_time_s,
// distance_m, mean_velocity {x, y, yaw}, velocity_tracking_rmse, steps, max_tilt_deg,
// timing_us {cycle, mpc, qp: p50, p99, max}, qp_failures). Timings are the only non-deterministic
// fields.
[[nodiscard]] std::string to_json(const ScenarioReport& report, bool with_timings = true);

// Runs the scenario to its end or to a fall. `log`, if not null, receives one CSV line per cycle
// (header first; columns in docs/scenarios.md). Throws std::runtime_error on configuration errors.
[[nodiscard]] ScenarioReport run_scenario(const sim::Scenario& scenario,
                                          const control::ControllerConfig& config,
                                          std::FILE* log = nullptr,
                                          const ScenarioRunOptions& options = {});

}  // namespace comand::daemon
