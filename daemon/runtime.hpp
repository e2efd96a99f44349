#pragma once
// The daemon runtime (docs/daemon.md): the HAL (RobotHardware over in-process or SocketCAN
// buses), the three-layer controller and the supervisor, run one cycle at a time:
//
//   sync → [in-process simulator: drives sample, physics steps] → read → HAL events → operator
//   requests and gains (at the cycle boundary) → supervisor → controller / damping / zero torque
//   → write → telemetry record → status snapshot
//
// cycle() is the real-time part (noexcept, no allocation, no locks, no logging). Everything else
// (construction, boot, requests, service) runs on normal threads. comand runs cycle() on its RT
// thread against the wall clock; coman-scenario and the tests run it in lockstep with a simulated
// clock, so every scenario exercises this same code path.

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "control/controller.hpp"
#include "control/params.hpp"
#include "control/robot_description.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/latest.hpp"
#include "daemon/spsc_ring.hpp"
#include "daemon/supervisor.hpp"
#include "daemon/telemetry.hpp"
#include "hal/bus_plan.hpp"
#include "hal/robot_hardware.hpp"

namespace comand::hal {
class CanTransport;
struct InprocBuses;
}  // namespace comand::hal

namespace comand::sim {
class World;
class WorldPhysicsPort;
class DriveNetwork;
struct Scenario;
}  // namespace comand::sim

namespace comand::daemon {

struct RuntimeOptions {
  // Lockstep: cycle() is called by the caller as fast as it likes (coman-scenario, tests), no
  // pacing during boot, gains applied synchronously. Requires the in-process simulator. (With the
  // in-process simulator the HAL and the emulated drives always run on simulated time, one period
  // per cycle, lockstep or not: the simulated robot does not notice a stalled process.)
  bool lockstep = false;
  bool telemetry = true;  // honour config.telemetry.enabled (false: never write telemetry)
  // Overrides the simulated world (lockstep runs of a given scenario); default: config.scenario.
  const sim::Scenario* scenario = nullptr;
  // Controller parameters to start from instead of config.controller_params / defaults.
  std::optional<control::ControllerConfig> controller;
};

// Snapshot of the runtime, published by the RT side every cycle (trivially copyable).
struct RuntimeStatus {
  std::uint64_t cycle = 0;
  double time_s = 0.0;       // since boot, control periods × period
  double sim_time_s = 0.0;   // in-process simulator world time (0 when frozen / not simulated)
  SupervisorState state = SupervisorState::kInit;
  FaultCause fault = FaultCause::kNone;
  std::uint64_t fault_cycle = 0;
  control::ControllerStatus controller_status = control::ControllerStatus::kNotReset;
  std::uint8_t gait_phase = 0;
  std::uint8_t support = 0;
  int steps = 0;
  std::array<double, 3> command{};  // vx, vy, wz in effect
  std::array<double, 3> com{};
  std::array<double, 3> com_velocity{};
  std::array<double, 3> base_rpy{};
  double tilt_deg = 0.0;
  double torque_scale = 0.0;
  control::ControllerTimings timings{};
  double cycle_us = 0.0;
  std::uint64_t overruns = 0;
  std::uint64_t qp_failures = 0;
  std::uint64_t estimator_failures = 0;
  std::uint64_t hal_incomplete_cycles = 0;
  std::array<std::uint64_t, hal::kHalEventKinds> hal_events{};
  std::uint64_t requests_deferred = 0;
  std::uint64_t params_applied = 0;
};

// Error of an operator request, mapped to the control protocol's codes.
struct RequestFailure {
  std::string code;  // invalid_argument, wrong_state, internal
  std::string message;
};
using RequestOutcome = std::optional<RequestFailure>;  // nullopt: accepted

// One line for the log (produced on the RT side, formatted by service()).
struct RuntimeEvent {
  enum class Kind : std::uint8_t { kTransition, kHal, kParamsApplied, kRequestDeferred } kind{};
  SupervisorTransition transition{};
  hal::HalEvent hal{};
  std::uint64_t cycle = 0;
};

class Runtime {
 public:
  // Loads the robot, the bus plan, the controller parameters and (in-process simulator) the world;
  // builds the HAL, the controller and the supervisor. Throws std::runtime_error naming the file,
  // key or joint at fault (a bus plan joint unknown to the robot, a period mismatch, ...).
  Runtime(DaemonConfig config, RuntimeOptions options = {});
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;

  // Configures and activates the HAL (boots every drive, checks PDO mappings); the supervisor goes
  // to ready (and, with auto_arm, an arm request is queued). Throws std::runtime_error naming the
  // bus/node on failure (the supervisor is then in damping with kBootFailure).
  void boot();
  // One control cycle. latency_ns: wake-up lateness; overrun: this cycle's deadline was missed.
  // Real-time safe.
  void cycle(std::int64_t latency_ns = 0, bool overrun = false) noexcept;
  // Drives disabled, nodes pre-operational (not real-time).
  void shutdown();

  // Logs the RT side's events and transitions (spdlog), feeds the status line. Call from a normal
  // thread (comand's main loop; coman-scenario after running). Returns the number of events.
  std::size_t service();

  // Operator requests; thread-safe (any non-RT thread). Validated against the current state.
  RequestOutcome request_walk(const control::VelocityCommand& command);
  RequestOutcome request_stop();
  RequestOutcome request_estop();
  RequestOutcome request_reset();

  // Gains (controller parameters). Thread-safe. set/load are all-or-none and applied at a cycle
  // boundary (live parameters), or immediately while the controller is disarmed (footstep MPC
  // parameters, which re-factor the MPC: refused with wrong_state while standing/walking).
  [[nodiscard]] control::ControllerConfig params() const;
  RequestOutcome set_params(const std::vector<std::pair<std::string, double>>& values);
  RequestOutcome load_params(const std::filesystem::path& file);
  // Writes every registered parameter as YAML atomically (temp file in the same directory, fsync,
  // rename, fsync of the directory). Empty path: config.controller_params. Returns the path written.
  std::filesystem::path save_params(const std::filesystem::path& file);

  [[nodiscard]] RuntimeStatus status() const;
  [[nodiscard]] const DaemonConfig& config() const noexcept { return config_; }
  [[nodiscard]] const hal::BusPlan& bus_plan() const noexcept { return plan_; }
  [[nodiscard]] const control::Robot& robot() const noexcept { return *robot_; }
  [[nodiscard]] std::uint64_t progress() const noexcept {
    return progress_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::optional<TelemetryStats> telemetry_stats() const;

  // RT-thread / lockstep-only views (not thread-safe against cycle()).
  [[nodiscard]] const control::Controller& controller() const noexcept { return *controller_; }
  [[nodiscard]] const Supervisor& supervisor() const noexcept { return supervisor_; }
  [[nodiscard]] hal::RobotHardware& hardware() noexcept { return *hw_; }
  [[nodiscard]] sim::World* world() noexcept { return world_.get(); }            // in-process sim
  [[nodiscard]] sim::DriveNetwork* drives() noexcept { return net_.get(); }      // in-process sim
  [[nodiscard]] bool simulation_frozen() const noexcept;
  [[nodiscard]] std::span<const double> commanded_torque() const noexcept { return tau_plan_; }

  // Fault injection for tests and HIL drills: the next n cycles count as whole-body QP failures
  // (the controller runs; its result is discarded as if the QP had failed). Thread-safe.
  void inject_qp_failures(int n) noexcept { injected_qp_failures_.fetch_add(n); }

 private:
  class FreezablePort;

  [[nodiscard]] std::int64_t now_ns() const noexcept;
  void apply_requests(SupervisorInput& in) noexcept;
  void build_input() noexcept;
  void publish(const SupervisorState state, bool overrun, double cycle_us,
               std::int64_t latency_ns) noexcept;
  void push_event(const RuntimeEvent& e) noexcept;
  RequestOutcome apply_config(const control::ControllerConfig& next);

  DaemonConfig config_;
  RuntimeOptions options_;
  std::unique_ptr<control::Robot> robot_;
  hal::BusPlan plan_;
  std::vector<int> plan_of_model_;  // plan joint index of each model joint

  // In-process simulator (kInprocSim).
  std::unique_ptr<sim::Scenario> scenario_;
  std::unique_ptr<sim::World> world_;
  std::unique_ptr<sim::WorldPhysicsPort> world_port_;
  std::unique_ptr<FreezablePort> port_;
  std::unique_ptr<hal::InprocBuses> inproc_;
  std::unique_ptr<sim::DriveNetwork> net_;

  std::vector<std::unique_ptr<hal::CanTransport>> master_ends_;
  std::unique_ptr<hal::RobotHardware> hw_;
  hal::HardwareState hw_state_;

  std::unique_ptr<control::Controller> controller_;
  Supervisor supervisor_;
  std::unique_ptr<TelemetryWriter> telemetry_;

  // RT-side working data.
  std::vector<double> q_, qd_, tau_model_, tau_plan_;
  std::vector<std::uint8_t> ever_fresh_;  // per plan joint: a TPDO arrived since boot
  bool imu_ever_fresh_ = false;
  control::ControllerInput input_{};
  control::VelocityCommand command_{};
  std::uint64_t cycle_ = 0;
  std::int64_t sim_clock_ns_ = 1'000'000'000;
  bool boot_done_ = false;
  bool hal_fault_latched_ = false;
  bool estop_sent_ = false;
  bool reset_pending_ = false;
  RuntimeStatus stat_{};
  std::uint64_t seen_walk_ = 0, seen_stop_ = 0, seen_estop_ = 0, seen_reset_ = 0, seen_params_ = 0;

  // Shared with request threads.
  std::atomic<std::uint64_t> walk_seq_{0}, stop_seq_{0}, estop_seq_{0}, reset_seq_{0};
  std::atomic<double> cmd_vx_{0.0}, cmd_vy_{0.0}, cmd_wz_{0.0};
  std::atomic<std::uint64_t> params_seq_{0}, params_applied_seq_{0};
  std::atomic<bool> server_owns_controller_{false};
  std::atomic<bool> arm_intent_{false};
  std::atomic<SupervisorState> state_pub_{SupervisorState::kInit};
  std::atomic<std::uint64_t> progress_{0};
  std::atomic<int> injected_qp_failures_{0};
  control::ControllerConfig pending_params_{};  // written by requests, read by RT after params_seq_
  mutable std::mutex request_mutex_;            // serialises request threads (never taken by RT)
  control::ControllerConfig current_params_{};  // guarded by request_mutex_
  mutable Latest<RuntimeStatus> status_;
  mutable std::mutex status_read_mutex_;  // Latest has one reader: serialise readers
  SpscRing<RuntimeEvent, 512> events_;
  std::atomic<std::uint64_t> events_dropped_{0};
};

}  // namespace comand::daemon
