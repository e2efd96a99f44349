#pragma once
// The daemon runtime (docs/daemon.md): the HAL (RobotHardware over in-process or SocketCAN
// buses), the three-layer controller and the supervisor, run one cycle at a time:
//
//   [in-process simulator: clock tick] → sync → [in-process simulator: drives sample, physics
//   steps] → read → HAL events → operator requests and gains (at the cycle boundary) → controller
//   → supervisor → controller / damping / zero torque → write → status snapshot → telemetry record
//   (runtime_cycle.cpp, Runtime::cycle; runtime_status.cpp, Runtime::publish)
//
// cycle() is the real-time part (noexcept, no allocation, no locks, no logging). Everything else
// (construction, boot, requests, service) runs on normal threads. comand runs cycle() on its RT
// thread against the wall clock; coman-scenario and the tests run it in lockstep with a simulated
// clock, so every scenario exercises this same code path.
//
// The implementation is split by job, each file stating its thread contract:
//   runtime.cpp           wiring: construction, boot, shutdown (normal thread, RT loop not running)
//   runtime_gantry.*      the in-process simulator and its virtual gantry (RT thread after boot)
//   runtime_cycle.cpp     the tick (RT thread only)
//   runtime_status.cpp    status snapshot and telemetry record packing (RT thread only)
//   runtime_log.cpp       formatting the RT side's events for the log (one normal thread)
//   runtime_requests.cpp  operator requests and gains (request threads) → request_mailbox.hpp

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "control/controller.hpp"
#include "control/estimator.hpp"
#include "control/params.hpp"
#include "control/robot_description.hpp"
#include "daemon/daemon_config.hpp"
#include "daemon/fault_injector.hpp"
#include "daemon/latest.hpp"
#include "daemon/request_mailbox.hpp"
#include "daemon/runtime_gantry.hpp"
#include "daemon/spsc_ring.hpp"
#include "daemon/supervisor.hpp"
#include "daemon/telemetry.hpp"
#include "hal/bus_plan.hpp"
#include "hal/can_log.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"

namespace comand::hal {
class CanTransport;
struct InprocBuses;
}  // namespace comand::hal

namespace comand::sim {
class World;
class DriveNetwork;
struct Scenario;
struct GroundTruth;
}  // namespace comand::sim

namespace comand::daemon {

struct RuntimeOptions {
  // Lockstep: cycle() is called by the caller as fast as it likes (coman-scenario, tests), no
  // pacing during boot, gains applied synchronously. Requires the in-process simulator. (With the
  // in-process simulator the HAL and the emulated drives always run on simulated time, one period
  // per cycle, lockstep or not: the simulated robot does not notice a stalled process.)
  bool lockstep = false;
  // Wall clock of the stall detector (ns). Default: CLOCK_MONOTONIC, except in lockstep where
  // only cycle()'s latency argument counts (simulated time does not stall). Tests pass a fake one.
  std::function<std::int64_t()> stall_clock;
  bool telemetry = true;  // honour config.telemetry.enabled (false: never write telemetry)
  // Overrides the simulated world (lockstep runs of a given scenario); default: config.scenario.
  const sim::Scenario* scenario = nullptr;
  // Controller parameters to start from instead of config.controller_params / defaults.
  std::optional<control::ControllerConfig> controller;
  // `comand --check`: build and validate everything but open no CAN socket (SocketCAN backend:
  // in-process stand-ins carry the plan's frame formats). The runtime must not be started.
  bool offline = false;
  // `comand --can-log FILE`: every frame of every bus in candump -L format (hal/can_log.hpp).
  std::filesystem::path can_log;
};

// Why an arm (reset) request has not started arming yet.
enum class ArmBlocker : std::uint8_t {
  kNone,
  kDriveNotEnabled,  // a drive is not (yet) in Operation Enabled
  kNoData,           // a joint has not delivered a TPDO since boot, or its data is not current
  kHalFault,         // a HAL fault condition is present (see hal_fault)
  kImuInvalid,       // the IMU's data is not valid (or never arrived)
  kControllerBusy,   // a structural gains change holds the controller
};
[[nodiscard]] const char* to_string(ArmBlocker b) noexcept;

// The SIGTERM sequence (request_shutdown): stop walking, stand, ramp the torque to zero.
enum class ShutdownPhase : std::uint8_t { kNone, kStopping, kRampDown, kDone };
[[nodiscard]] const char* to_string(ShutdownPhase p) noexcept;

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
  // TPDO misses per node (RobotHardware::tpdo_misses): plan joint j at j, the IMU at the index
  // after the last joint; the first kStatusNodes nodes (the bus request reports them per node).
  static constexpr std::size_t kStatusNodes = 64;
  std::array<std::uint64_t, kStatusNodes> hal_tpdo_misses{};
  // The mapped TPDO values of the plan's other nodes (role other, plan.nodes order; the first
  // kStatusOtherNodes), as read this cycle (hal::HardwareState::nodes). Their TPDO misses are in
  // hal_tpdo_misses after the joints and the IMU.
  static constexpr std::size_t kStatusOtherNodes = 8;
  std::array<hal::OtherNodeData, kStatusOtherNodes> other_nodes{};
  std::uint64_t requests_deferred = 0;
  std::uint64_t params_applied = 0;
  // Live in every state: in arming/standing/walking from the controller's estimator, otherwise
  // from a monitoring estimator run on the measurements (com, com_velocity, base_rpy, tilt_deg).
  bool estimate_valid = false;
  FaultCause hal_fault = FaultCause::kNone;  // HAL fault condition present now (level), or none
  std::int16_t hal_fault_joint = -1;         // plan joint of it (-1 bus level, -2 the IMU)
  bool arm_pending = false;                  // a reset was accepted and waits for the drives
  ArmBlocker arm_blocker = ArmBlocker::kNone;  // why it waits (or why it was refused)
  std::int16_t arm_blocker_joint = -1;
  bool arm_refused = false;  // the last reset timed out (arm_timeout_s) for arm_blocker
  std::uint64_t held_cycles = 0;     // failed controller cycles that held the previous torque
  std::uint64_t invalid_torques = 0; // cycles whose command was not finite (never written)
  double max_stall_s = 0.0;          // largest lateness of a cycle start seen
  ShutdownPhase shutdown = ShutdownPhase::kNone;
  int injected_faults = 0;  // faults injected by request_fault() active now (testing only)
};

// Error of an operator request, mapped to the control protocol's codes.
struct RequestFailure {
  std::string code;  // invalid_argument, wrong_state, internal
  std::string message;
};
using RequestOutcome = std::optional<RequestFailure>;  // nullopt: accepted

// One line for the log (produced on the RT side, formatted by service()).
struct RuntimeEvent {
  enum class Kind : std::uint8_t {
    kTransition,
    kHal,
    kParamsApplied,
    kRequestDeferred,
    kArmRefused,     // arm_blocker in `code`, joint in hal.joint
    kHalEventsLost,  // HAL event queue overflow: count in hal.code
    kShutdown,       // shutdown phase in `code`
  } kind{};
  SupervisorTransition transition{};
  hal::HalEvent hal{};
  std::uint64_t cycle = 0;
  std::uint32_t code = 0;
};

// control::load_controller_params() that also refuses a key given twice at any depth (it merges a
// repeated map silently), with file, line and column. Throws std::runtime_error.
[[nodiscard]] control::ControllerConfig load_controller_params_strict(
    const std::filesystem::path& file, const control::ControllerConfig& base);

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
  // bus/node on failure (the supervisor is then in damping with kBootFailure). An estop requested
  // before or during boot aborts it: the drives are disabled again, the supervisor is in estop and
  // std::runtime_error says so.
  void boot();
  // One control cycle. latency_ns: wake-up lateness; overrun: this cycle's deadline was missed.
  // Real-time safe.
  void cycle(std::int64_t latency_ns = 0, bool overrun = false) noexcept;
  // Drives disabled, nodes pre-operational (not real-time).
  void shutdown();
  // SIGTERM: the RT side stops a walking robot, waits until it stands (at most
  // shutdown_stand_timeout_s), then ramps the controller's torque to zero over
  // shutdown_ramp_s; shutdown_done() is then true and shutdown() may disable the drives. In any
  // other state (ready, damping, estop) it is done at once. Thread-safe.
  void request_shutdown() noexcept { shutdown_requested_.store(true); }
  [[nodiscard]] bool shutdown_done() const noexcept { return shutdown_done_.load(); }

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
  // Traffic and error counters of plan bus b as the master sees them (any thread).
  [[nodiscard]] hal::BusTraffic bus_traffic(std::size_t b) const noexcept { return measured_[b]->traffic(); }
  // The frame time of --can-log and of measured loads: simulated with the in-process simulator.
  [[nodiscard]] std::int64_t clock_ns() const noexcept { return now_ns(); }
  [[nodiscard]] const control::Robot& robot() const noexcept { return *robot_; }
  [[nodiscard]] std::uint64_t progress() const noexcept {
    return progress_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] std::optional<TelemetryStats> telemetry_stats() const;
  // The newest telemetry record of the RT side (every cycle, whether or not a log is written):
  // the live view's source. Thread-safe (readers are serialised; the RT side never waits).
  [[nodiscard]] TelemetryRecord live_record() const;
  [[nodiscard]] std::uint64_t live_records() const noexcept {
    return live_count_.load(std::memory_order_relaxed);
  }
  [[nodiscard]] const std::string& run_id() const noexcept { return run_id_; }

  // RT-thread / lockstep-only views (not thread-safe against cycle()).
  [[nodiscard]] const control::Controller& controller() const noexcept { return *controller_; }
  [[nodiscard]] const Supervisor& supervisor() const noexcept { return supervisor_; }
  [[nodiscard]] hal::RobotHardware& hardware() noexcept { return *hw_; }
  [[nodiscard]] sim::World* world() noexcept { return sim_ ? &sim_->world() : nullptr; }
  [[nodiscard]] sim::DriveNetwork* drives() noexcept { return sim_ ? &sim_->drives() : nullptr; }
  [[nodiscard]] InprocSimulator* simulator() noexcept { return sim_.get(); }  // in-process sim
  [[nodiscard]] bool simulation_frozen() const noexcept;
  [[nodiscard]] std::span<const double> commanded_torque() const noexcept { return tau_plan_; }

  // Fault injection for tests and HIL drills: the next n cycles count as whole-body QP failures
  // (the controller runs; its result is discarded as if the QP had failed). Thread-safe.
  void inject_qp_failures(int n) noexcept { injected_qp_failures_.fetch_add(n); }
  // Fault injection for tests: the next cycle's controller torque of the first model joint is NaN
  // (as a numerical failure inside the controller would make it). Thread-safe.
  void inject_invalid_torque() noexcept { injected_invalid_torque_.store(true); }
  // Fault injection into the HAL's view of the buses (daemon/fault_injector.hpp) for HIL drills
  // and tests; `comanctl fault`. Only with testing.fault_injection: true in the configuration,
  // refused (wrong_state) otherwise. kind: drive_fault (target: a joint), silence (a joint or the
  // IMU's name), bus_off (a bus), imu_fault (code: EMCY error code, 0 = 0x5000), imu_bad_data
  // (zero orientation quaternion, no EMCY), clear (every injected fault ends; no target). Thread-safe; takes effect in the next cycle.
  RequestOutcome request_fault(const std::string& kind, const std::string& target,
                               std::uint16_t code = 0);
  // Set output `object` ("0xIIII:SS") of the other node `node` (bus plan nodes[].rpdo) to
  // `value`: checked here (hal::resolve_output: unknown node or object, read-only, not mapped,
  // out of range → invalid_argument), then handed to the RT side, which sends it from the next
  // cycle on in the node's RPDO, in every state of the supervisor. Thread-safe.
  RequestOutcome request_output(const std::string& node, const std::string& object, double value);

 private:
  [[nodiscard]] std::int64_t now_ns() const noexcept;
  void check_boot_estop() const;
  void apply_requests(SupervisorInput& in) noexcept;
  void build_input() noexcept;
  void publish(const SupervisorState state, bool overrun, double cycle_us,
               std::int64_t latency_ns) noexcept;
  void push_event(const RuntimeEvent& e) noexcept;
  void apply_injections() noexcept;
  [[nodiscard]] FaultCause hal_events(SupervisorInput& in) noexcept;
  [[nodiscard]] ArmBlocker arm_blocker(std::int16_t& joint, const hal::HalFaultStatus& hf) const noexcept;
  [[nodiscard]] double stall_s(std::int64_t t0, std::int64_t latency_ns) noexcept;
  void damping_torques() noexcept;
  // Targets of the CSP/CSV joints: from the controller (integrated accelerations) or, when it is
  // not in charge, the measured position and zero velocity (the drives' loops then damp).
  void drive_targets(bool from_controller) noexcept;
  void update_monitor(SupervisorState state) noexcept;
  [[nodiscard]] double shutdown_scale(SupervisorState state, SupervisorInput& in) noexcept;
  RequestOutcome apply_config(const control::ControllerConfig& next);

  DaemonConfig config_;
  RuntimeOptions options_;
  std::unique_ptr<control::Robot> robot_;
  hal::BusPlan plan_;
  std::vector<int> plan_of_model_;  // plan joint index of each model joint

  std::unique_ptr<InprocSimulator> sim_;  // backend inproc_sim

  std::vector<std::unique_ptr<hal::InprocBus>> offline_buses_;  // --check: stand-ins for SocketCAN
  std::vector<std::unique_ptr<hal::CanTransport>> master_ends_;
  // testing.fault_injection: one per bus between the HAL and the bus (else empty).
  std::vector<std::unique_ptr<FaultInjectingTransport>> injectors_;
  std::unique_ptr<hal::CanLog> can_log_;
  std::vector<std::unique_ptr<hal::LoggingTransport>> measured_;  // wraps every master end
  std::unique_ptr<hal::RobotHardware> hw_;
  hal::HardwareState hw_state_;

  std::unique_ptr<control::Controller> controller_;
  Supervisor supervisor_;
  std::unique_ptr<TelemetryWriter> telemetry_;

  // RT-side working data.
  std::vector<double> q_, qd_, tau_model_, tau_plan_;
  std::vector<double> tau_applied_;  // model order: the torque each drive acts with (tau_held_)
  std::vector<double> tau_held_;     // plan order: the last torque sent to each drive (kept between its slots)
  std::vector<std::uint8_t> commanded_;  // model order: 1 if this cycle's write sends the joint's command
  // CSP/CSV joints (bus plan key mode): the desired motion (model order), the controller's joint
  // accelerations integrated from the measured state at arming, and the targets (plan order).
  bool target_modes_ = false;
  std::vector<double> q_des_, v_des_, pos_plan_, vel_plan_;
  std::vector<std::uint8_t> ever_fresh_;  // per plan joint: a TPDO arrived since boot
  control::StateEstimator monitor_;       // live estimate while the controller is inactive
  control::EstimatorOutput monitor_out_;
  Eigen::VectorXd monitor_q_;
  bool monitor_reset_ = false;
  std::uint64_t hal_dropped_seen_ = 0;
  std::uint64_t arm_pending_since_ = 0;
  int failed_cycles_ = 0;                 // consecutive failed controller cycles
  std::int64_t last_cycle_ns_ = 0;        // wall-clock start of the previous cycle (stall detector)
  ShutdownPhase shutdown_phase_ = ShutdownPhase::kNone;
  double shutdown_t_s_ = 0.0;
  bool imu_ever_fresh_ = false;
  control::ControllerInput input_{};
  control::VelocityCommand command_{};
  std::uint64_t cycle_ = 0;
  bool boot_done_ = false;
  bool booting_ = false;
  bool hal_fault_latched_ = false;
  bool estop_sent_ = false;
  bool reset_pending_ = false;
  RuntimeStatus stat_{};

  // Shared with request threads.
  RequestMailbox mailbox_;
  std::atomic<bool> server_owns_controller_{false};
  std::atomic<bool> arm_intent_{false};
  std::atomic<SupervisorState> state_pub_{SupervisorState::kInit};
  std::atomic<std::uint64_t> progress_{0};
  std::atomic<int> injected_qp_failures_{0};
  std::atomic<bool> shutdown_requested_{false};
  std::atomic<bool> injected_invalid_torque_{false};
  std::atomic<bool> shutdown_done_{false};
  mutable std::mutex request_mutex_;            // serialises request threads (never taken by RT)
  control::ControllerConfig current_params_{};  // guarded by request_mutex_
  mutable Latest<RuntimeStatus> status_;
  mutable std::mutex status_read_mutex_;  // Latest has one reader: serialise readers
  SpscRing<RuntimeEvent, 512> events_;
  struct PendingInjection {
    InjectedFault fault = InjectedFault::kDriveFault;
    bool clear = false;
    std::int16_t bus = 0;
    std::uint8_t node = 0;
    std::uint16_t code = 0;
  };
  SpscRing<PendingInjection, 32> injections_;  // request threads (under request_mutex_) -> RT
  struct PendingOutput {
    int node = -1;
    int output = -1;
    std::uint32_t raw = 0;
    double value = 0.0;
  };
  SpscRing<PendingOutput, 64> outputs_;  // request threads (under request_mutex_) -> RT
  void apply_outputs() noexcept;
  // Live view: the cycle's telemetry record (lock-free triple buffer, one reader at a time).
  mutable Latest<TelemetryRecord> live_;
  mutable std::mutex live_read_mutex_;
  std::atomic<std::uint64_t> live_count_{0};
  std::unique_ptr<sim::GroundTruth> truth_;  // RT side: simulator ground truth buffer
  std::vector<int> sim_of_model_;             // simulator joint index of each model joint
  std::string run_id_;
  std::atomic<std::uint64_t> events_dropped_{0};
};

}  // namespace comand::daemon
