#include "daemon/supervisor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace comand::daemon {

const char* to_string(SupervisorState s) noexcept {
  switch (s) {
    case SupervisorState::kInit:
      return "init";
    case SupervisorState::kReady:
      return "ready";
    case SupervisorState::kArming:
      return "arming";
    case SupervisorState::kStanding:
      return "standing";
    case SupervisorState::kWalking:
      return "walking";
    case SupervisorState::kDamping:
      return "damping";
    case SupervisorState::kEstop:
      return "estop";
  }
  return "?";
}

bool controller_active(SupervisorState s) noexcept {
  return s == SupervisorState::kArming || s == SupervisorState::kStanding ||
         s == SupervisorState::kWalking;
}

const char* to_string(FaultCause c) noexcept {
  switch (c) {
    case FaultCause::kNone:
      return "none";
    case FaultCause::kHalFault:
      return "hal_fault";
    case FaultCause::kQpFailureStreak:
      return "qp_failure_streak";
    case FaultCause::kEstimatorFailure:
      return "estimator_failure";
    case FaultCause::kTilt:
      return "tilt";
    case FaultCause::kDeadlineMisses:
      return "deadline_misses";
    case FaultCause::kControllerReset:
      return "controller_reset_failed";
    case FaultCause::kEstopRequest:
      return "estop_request";
    case FaultCause::kBootFailure:
      return "boot_failure";
    case FaultCause::kDriveFault:
      return "drive_fault";
    case FaultCause::kNodeLost:
      return "node_lost";
    case FaultCause::kHeartbeatTimeout:
      return "heartbeat_timeout";
    case FaultCause::kBusOff:
      return "bus_off";
    case FaultCause::kImuFault:
      return "imu_fault";
    case FaultCause::kHalEventsLost:
      return "hal_events_lost";
    case FaultCause::kInvalidTorque:
      return "invalid_torque";
    case FaultCause::kStall:
      return "stall";
    case FaultCause::kDeadlineWindow:
      return "deadline_window";
  }
  return "?";
}

void validate(const SupervisorLimits& l) {
  auto fail = [](const char* name, double v, const char* expected) {
    throw std::invalid_argument(std::string("supervisor limit '") + name + "' = " +
                                std::to_string(v) + ": expected " + expected);
  };
  if (!(l.max_tilt_deg > 0.0 && l.max_tilt_deg <= 90.0))
    fail("max_tilt_deg", l.max_tilt_deg, "in (0, 90] deg");
  if (l.qp_failure_streak < 1 || l.qp_failure_streak > 1000)
    fail("qp_failure_streak", l.qp_failure_streak, "an integer in [1, 1000]");
  if (l.estimator_failure_streak < 1 || l.estimator_failure_streak > 1000)
    fail("estimator_failure_streak", l.estimator_failure_streak, "an integer in [1, 1000]");
  if (l.deadline_miss_streak < 1 || l.deadline_miss_streak > 100000)
    fail("deadline_miss_streak", l.deadline_miss_streak, "an integer in [1, 100000]");
  if (!(l.arm_ramp_s >= 0.0 && l.arm_ramp_s <= 10.0)) fail("arm_ramp_s", l.arm_ramp_s, "in [0, 10] s");
  if (l.deadline_window_cycles < 1 || l.deadline_window_cycles > kMaxDeadlineWindow)
    fail("deadline_window_cycles", l.deadline_window_cycles, "an integer in [1, 100000]");
  if (l.deadline_window_misses < 1 || l.deadline_window_misses > l.deadline_window_cycles)
    fail("deadline_window_misses", l.deadline_window_misses,
         "an integer in [1, deadline_window_cycles]");
  if (!(l.stall_timeout_s > 0.0 && l.stall_timeout_s <= 10.0))
    fail("stall_timeout_s", l.stall_timeout_s, "in (0, 10] s");
  if (!(l.arm_timeout_s > 0.0 && l.arm_timeout_s <= 60.0)) fail("arm_timeout_s", l.arm_timeout_s, "in (0, 60] s");
  if (!(l.shutdown_stand_timeout_s >= 0.0 && l.shutdown_stand_timeout_s <= 60.0))
    fail("shutdown_stand_timeout_s", l.shutdown_stand_timeout_s, "in [0, 60] s");
  if (!(l.shutdown_ramp_s >= 0.0 && l.shutdown_ramp_s <= 10.0))
    fail("shutdown_ramp_s", l.shutdown_ramp_s, "in [0, 10] s");
}

Supervisor::Supervisor(const SupervisorLimits& limits) : limits_(limits) { validate(limits_); }

void Supervisor::go(SupervisorState to, FaultCause cause, std::uint64_t cycle) noexcept {
  if (to == state_) return;
  const SupervisorTransition t{state_, to, cause, cycle};
  if (log_size_ == log_.size()) {
    log_head_ = (log_head_ + 1) % log_.size();  // keep the newest
    --log_size_;
    ++dropped_;
  }
  log_[(log_head_ + log_size_) % log_.size()] = t;
  ++log_size_;
  if (to == SupervisorState::kDamping || to == SupervisorState::kEstop) {
    last_fault_ = cause;
    walk_ = false;
  }
  if (to == SupervisorState::kArming) {
    arm_time_s_ = 0.0;
    arm_started_ = true;
    qp_streak_ = estimator_streak_ = overrun_streak_ = 0;
    window_bits_.fill(0);
    window_pos_ = window_misses_ = 0;
    walk_ = false;
  }
  state_ = to;
}

void Supervisor::boot_done(bool ok, std::uint64_t cycle) noexcept {
  if (state_ != SupervisorState::kInit) return;
  go(ok ? SupervisorState::kReady : SupervisorState::kDamping,
     ok ? FaultCause::kNone : FaultCause::kBootFailure, cycle);
}

void Supervisor::arm_failed(std::uint64_t cycle) noexcept {
  go(SupervisorState::kDamping, FaultCause::kControllerReset, cycle);
}

void Supervisor::fault(FaultCause cause, std::uint64_t cycle) noexcept {
  if (state_ == SupervisorState::kEstop || state_ == SupervisorState::kDamping) return;
  go(SupervisorState::kDamping, cause, cycle);
}

double Supervisor::torque_scale() const noexcept {
  if (state_ != SupervisorState::kArming || limits_.arm_ramp_s <= 0.0) return 1.0;
  return std::clamp(arm_time_s_ / limits_.arm_ramp_s, 0.0, 1.0);
}

bool Supervisor::window_miss(bool overrun) noexcept {
  const auto word = static_cast<std::size_t>(window_pos_ / 64);
  const std::uint64_t bit = std::uint64_t{1} << static_cast<unsigned>(window_pos_ % 64);
  if ((window_bits_[word] & bit) != 0) --window_misses_;  // the cycle leaving the window
  if (overrun) {
    window_bits_[word] |= bit;
    ++window_misses_;
  } else {
    window_bits_[word] &= ~bit;
  }
  window_pos_ = (window_pos_ + 1) % limits_.deadline_window_cycles;
  return window_misses_ >= limits_.deadline_window_misses;
}

SupervisorState Supervisor::step(const SupervisorInput& in, std::uint64_t cycle) noexcept {
  arm_started_ = false;

  if (in.estop_request) {  // in every state, init included
    go(SupervisorState::kEstop, FaultCause::kEstopRequest, cycle);
    return state_;
  }
  if (state_ == SupervisorState::kInit) return state_;
  const bool hal_fault = in.hal_fault || in.hal_cause != FaultCause::kNone;
  const bool active = controller_active(state_);
  if (active || state_ == SupervisorState::kReady) {
    if (hal_fault) {
      go(SupervisorState::kDamping,
         in.hal_cause != FaultCause::kNone ? in.hal_cause : FaultCause::kHalFault, cycle);
      return state_;
    }
  }
  if (active) {
    qp_streak_ = in.qp_failed ? qp_streak_ + 1 : 0;
    estimator_streak_ = in.estimator_failed ? estimator_streak_ + 1 : 0;
    overrun_streak_ = in.overrun ? overrun_streak_ + 1 : 0;
    const bool window = window_miss(in.overrun);
    FaultCause cause = FaultCause::kNone;
    if (qp_streak_ >= limits_.qp_failure_streak) cause = FaultCause::kQpFailureStreak;
    if (estimator_streak_ >= limits_.estimator_failure_streak) cause = FaultCause::kEstimatorFailure;
    if (!(std::abs(in.tilt_deg) <= limits_.max_tilt_deg)) cause = FaultCause::kTilt;
    if (window) cause = FaultCause::kDeadlineWindow;
    if (overrun_streak_ >= limits_.deadline_miss_streak) cause = FaultCause::kDeadlineMisses;
    if (!(in.stall_s <= limits_.stall_timeout_s)) cause = FaultCause::kStall;
    if (cause != FaultCause::kNone) {
      go(SupervisorState::kDamping, cause, cycle);
      return state_;
    }
  }

  switch (state_) {
    case SupervisorState::kReady:
    case SupervisorState::kDamping:
    case SupervisorState::kEstop:
      // Never re-arm while a HAL fault condition is present.
      if (in.reset_request && !hal_fault) go(SupervisorState::kArming, FaultCause::kNone, cycle);
      break;
    case SupervisorState::kArming:
      arm_time_s_ += in.dt_s;
      if (arm_time_s_ >= limits_.arm_ramp_s) go(SupervisorState::kStanding, FaultCause::kNone, cycle);
      break;
    case SupervisorState::kStanding:
      if (in.walk_request) walk_ = true;
      if (walk_) go(SupervisorState::kWalking, FaultCause::kNone, cycle);
      break;
    case SupervisorState::kWalking:
      if (in.walk_request) walk_ = true;
      if (in.stop_request) walk_ = false;
      if (!walk_ && in.gait_standing) go(SupervisorState::kStanding, FaultCause::kNone, cycle);
      break;
    case SupervisorState::kInit:
      break;
  }
  if (in.stop_request) walk_ = false;
  return state_;
}

bool Supervisor::poll_transition(SupervisorTransition& out) noexcept {
  if (log_size_ == 0) return false;
  out = log_[log_head_];
  log_head_ = (log_head_ + 1) % log_.size();
  --log_size_;
  return true;
}

}  // namespace comand::daemon
