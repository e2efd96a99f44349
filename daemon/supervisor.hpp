#pragma once
// The supervisor: the daemon's safety state machine (docs/daemon.md).
//
//   init ──boot ok──▶ ready ──arm──▶ arming ──ramp done──▶ standing ⇄ walking
//                                      ▲                       │ any fault
//   damping / estop ──reset (re-arm)───┘            damping ◀──┘ (latched)
//
// Faults (a HAL fault, event or persistent condition; a QP-failure streak; an estimator-failure
// streak; tilt beyond a limit; a deadline-miss streak or too many misses in a window; a stall; a
// non-finite torque) latch `damping` in the cycle they are seen; `estop` latches `estop` (CiA 402
// quick stop) from any state, init included. Faults never clear by themselves: only a reset
// request re-arms, it is refused while a HAL fault condition is present, and re-arming ramps the
// controller's torque in from the measured pose. Pure logic, no I/O: step() is
// real-time safe (noexcept, no allocation); transitions are reported as records the runtime logs
// off the RT thread.

#include <array>
#include <cstdint>
#include <string_view>

namespace comand::daemon {

enum class SupervisorState : std::uint8_t {
  kInit,      // configuring and booting the drives
  kReady,     // drives operational, zero torque, waiting to arm
  kArming,    // controller running, torque ramped in from the measured pose
  kStanding,  // balancing
  kWalking,   // walking (or coming to a stop)
  kDamping,   // latched fault: joints damped, torques limited
  kEstop,     // latched emergency stop: drives quick-stopped
};

[[nodiscard]] const char* to_string(SupervisorState s) noexcept;
[[nodiscard]] bool controller_active(SupervisorState s) noexcept;  // arming, standing, walking

enum class FaultCause : std::uint8_t {
  kNone,
  kHalFault,         // drive fault, lost node, heartbeat timeout, bus off, NMT state change
  kQpFailureStreak,  // the whole-body QP failed this many cycles in a row
  kEstimatorFailure, // the estimator failed this many cycles in a row
  kTilt,             // base tilt beyond the limit
  kDeadlineMisses,   // this many overruns in a row
  kControllerReset,  // the controller refused to start from the measured pose
  kEstopRequest,     // operator emergency stop
  kBootFailure,
  kDriveFault,       // a drive in CiA 402 Fault
  kNodeLost,         // a node's TPDOs stopped (tpdo_miss_limit)
  kHeartbeatTimeout, // a node's heartbeat stopped
  kBusOff,           // a CAN bus went bus-off
  kImuFault,         // the IMU reported an error (EMCY) or its data is invalid
  kHalEventsLost,    // the HAL's event queue overflowed: faults may have gone unseen
  kInvalidTorque,    // the command to write was not finite
  kStall,            // the cycle ran late by more than stall_timeout_s (process stopped, host stall)
  kDeadlineWindow,   // too many deadline misses within the window
};

[[nodiscard]] const char* to_string(FaultCause c) noexcept;

struct SupervisorLimits {
  double max_tilt_deg = 40.0;
  int qp_failure_streak = 5;
  int estimator_failure_streak = 5;
  int deadline_miss_streak = 10;
  double arm_ramp_s = 1.0;  // torque ramp when (re-)arming
  // Windowed deadline rule: at least deadline_window_misses overruns among the last
  // deadline_window_cycles cycles (not necessarily consecutive).
  int deadline_window_cycles = 1000;
  int deadline_window_misses = 100;
  // Stall detector: a cycle that starts this much later than due (wake-up latency, or the time
  // since the previous cycle beyond one period).
  double stall_timeout_s = 0.05;
  // Used by the runtime: a reset whose drives are not ready within arm_timeout_s is refused (with
  // the reason in status); SIGTERM stands a walking robot up within shutdown_stand_timeout_s,
  // then ramps the torque to zero over shutdown_ramp_s.
  double arm_timeout_s = 2.0;
  double shutdown_stand_timeout_s = 5.0;
  double shutdown_ramp_s = 1.0;
};

inline constexpr int kMaxDeadlineWindow = 100000;

// Throws std::invalid_argument naming the field and value.
void validate(const SupervisorLimits& limits);

// What the runtime observed in one cycle.
struct SupervisorInput {
  double dt_s = 0.001;
  bool hal_fault = false;            // a HAL fault event this cycle (cause kHalFault unless hal_cause)
  FaultCause hal_cause = FaultCause::kNone;  // a HAL fault condition present this cycle (level)
  double stall_s = 0.0;              // how late this cycle started, beyond its period
  bool qp_failed = false;            // controller update failed in the WBC
  bool estimator_failed = false;
  bool overrun = false;              // this cycle's deadline was missed
  double tilt_deg = 0.0;             // estimated base tilt (NaN counts as beyond the limit)
  bool gait_standing = true;         // the gait generator is back in its standing phase
  // Operator requests (at most one per cycle is acted on, in this order of priority).
  bool estop_request = false;
  bool reset_request = false;        // arm from ready, re-arm from damping/estop
  bool walk_request = false;
  bool stop_request = false;
};

struct SupervisorTransition {
  SupervisorState from = SupervisorState::kInit;
  SupervisorState to = SupervisorState::kInit;
  FaultCause cause = FaultCause::kNone;
  std::uint64_t cycle = 0;
};

class Supervisor {
 public:
  explicit Supervisor(const SupervisorLimits& limits);

  // Boot finished (ok → ready, else → damping with kBootFailure).
  void boot_done(bool ok, std::uint64_t cycle) noexcept;
  // One cycle; returns the state the runtime must act in for THIS cycle (a fault seen now already
  // yields damping). Real-time safe.
  SupervisorState step(const SupervisorInput& in, std::uint64_t cycle) noexcept;
  // The controller could not be reset from the measured pose while arming.
  void arm_failed(std::uint64_t cycle) noexcept;
  // A fault found by the runtime after step() in the same cycle (e.g. a non-finite torque):
  // latches damping unless already damping or in estop. Real-time safe.
  void fault(FaultCause cause, std::uint64_t cycle) noexcept;

  [[nodiscard]] SupervisorState state() const noexcept { return state_; }
  [[nodiscard]] FaultCause last_fault() const noexcept { return last_fault_; }
  // Torque scale of the arming ramp in [0, 1] (1 outside arming).
  [[nodiscard]] double torque_scale() const noexcept;
  // True in the cycle an arm/re-arm starts: the runtime resets the controller from the measurement.
  [[nodiscard]] bool arm_started() const noexcept { return arm_started_; }
  [[nodiscard]] bool walking_requested() const noexcept { return walk_; }

  // Transitions since the last call, oldest first (bounded; overflow counted).
  [[nodiscard]] bool poll_transition(SupervisorTransition& out) noexcept;
  [[nodiscard]] std::uint64_t transitions_dropped() const noexcept { return dropped_; }
  [[nodiscard]] const SupervisorLimits& limits() const noexcept { return limits_; }

 private:
  void go(SupervisorState to, FaultCause cause, std::uint64_t cycle) noexcept;
  bool window_miss(bool overrun) noexcept;  // records this cycle; true when the window rule trips

  SupervisorLimits limits_;
  SupervisorState state_ = SupervisorState::kInit;
  FaultCause last_fault_ = FaultCause::kNone;
  int qp_streak_ = 0;
  int estimator_streak_ = 0;
  int overrun_streak_ = 0;
  // Deadline window: one bit per cycle, the last deadline_window_cycles cycles.
  std::array<std::uint64_t, (kMaxDeadlineWindow + 63) / 64> window_bits_{};
  int window_pos_ = 0;
  int window_misses_ = 0;
  double arm_time_s_ = 0.0;
  bool arm_started_ = false;
  bool walk_ = false;
  std::array<SupervisorTransition, 64> log_{};
  std::size_t log_head_ = 0;
  std::size_t log_size_ = 0;
  std::uint64_t dropped_ = 0;
};

}  // namespace comand::daemon
