// The tick: one control cycle of the runtime (Runtime::cycle and what it calls).
//
// Thread contract: runs only on the thread that runs the cycles (comand's RT thread, or the
// caller in lockstep), never concurrently with itself or with boot()/shutdown(). Real-time code:
// noexcept, no allocation, no lock, no logging; it talks to request threads only through
// mailbox_ and the atomics of runtime.hpp, and to the log only through events_.
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "daemon/runtime.hpp"
#include "daemon/runtime_internal.hpp"

namespace comand::daemon {

void Runtime::push_event(const RuntimeEvent& e) noexcept {
  if (!events_.try_push(e)) events_dropped_.fetch_add(1, std::memory_order_relaxed);
}

void Runtime::apply_injections() noexcept {
  PendingInjection p;
  while (injections_.try_pop(p)) {
    if (p.clear) {
      for (auto& i : injectors_) i->clear_all();
    } else if (static_cast<std::size_t>(p.bus) < injectors_.size()) {
      injectors_[static_cast<std::size_t>(p.bus)]->set(p.fault, p.node, true, p.code);
    }
  }
  int active = 0;
  for (const auto& i : injectors_) active += i->active();
  stat_.injected_faults = active;
}

void Runtime::apply_outputs() noexcept {
  PendingOutput p;
  while (outputs_.try_pop(p)) (void)hw_->set_output(p.node, p.output, p.raw, p.value);
}

void Runtime::apply_requests(SupervisorInput& in) noexcept {
  const RequestMailbox::Taken r = mailbox_.take();
  if (r.estop) {
    in.estop_request = true;
    reset_pending_ = false;
  }
  if (r.reset) {
    reset_pending_ = true;
    arm_pending_since_ = cycle_;
    stat_.arm_refused = false;
    hw_->request_fault_reset();
    hw_->enable();
  }
  if (r.walk) {
    command_ = r.command;
    in.walk_request = true;
  }
  if (r.stop) {
    command_ = {};
    in.stop_request = true;
  }
  if (const control::ControllerConfig* p = mailbox_.params_claim()) {
    if (controller_->set_live_params(*p)) {
      ++stat_.params_applied;
      push_event({RuntimeEvent::Kind::kParamsApplied, {}, {}, cycle_});
    }
    mailbox_.params_done();
  }
  if (reset_pending_) {
    std::int16_t joint = -1;
    const ArmBlocker blocker = arm_blocker(joint, hw_->fault_status());
    stat_.arm_blocker = blocker;
    stat_.arm_blocker_joint = joint;
    if (blocker == ArmBlocker::kNone) {
      arm_intent_.store(true);  // seq_cst: pairs with server_owns_controller_ in apply_config()
      if (server_owns_controller_.load()) {
        ++stat_.requests_deferred;  // a parameter change holds the controller; retry next cycle
        stat_.arm_blocker = ArmBlocker::kControllerBusy;
      } else {
        in.reset_request = true;
        reset_pending_ = false;
      }
    }
    const auto timeout = static_cast<std::uint64_t>(
        std::llround(config_.supervisor.arm_timeout_s / config_.period_s));
    if (reset_pending_ && cycle_ - arm_pending_since_ >= timeout) {
      // Refused, with the reason in status and the log: the operator fixes it and resets again.
      reset_pending_ = false;
      stat_.arm_refused = true;
      RuntimeEvent e{RuntimeEvent::Kind::kArmRefused, {}, {}, cycle_, static_cast<std::uint32_t>(stat_.arm_blocker)};
      e.hal.joint = stat_.arm_blocker_joint;
      push_event(e);
    }
  }
  stat_.arm_pending = reset_pending_;
}

ArmBlocker Runtime::arm_blocker(std::int16_t& joint, const hal::HalFaultStatus& hf) const noexcept {
  // Arm only with every drive enabled and delivering current data, no HAL fault condition and a
  // valid IMU. A joint whose TPDO never arrived since boot still holds the default state (angle
  // 0): the controller must not be reset from it.
  if (hf.any()) {
    joint = hf.joint;
    return ArmBlocker::kHalFault;
  }
  for (std::size_t j = 0; j < hw_state_.drive_state.size(); ++j) {
    joint = static_cast<std::int16_t>(j);
    if (hw_state_.valid[j] == 0 || ever_fresh_[j] == 0 || hw_state_.current[j] == 0) return ArmBlocker::kNoData;
    if (hw_state_.drive_state[j] != hal::cia402::State::kOperationEnabled) return ArmBlocker::kDriveNotEnabled;
  }
  joint = hal::kImuJoint;
  if (!hw_state_.imu_valid || !imu_ever_fresh_) return ArmBlocker::kImuInvalid;
  joint = -1;
  return ArmBlocker::kNone;
}

void Runtime::build_input() noexcept {
  for (std::size_t j = 0; j < q_.size(); ++j) {
    if (plan_of_model_[j] < 0) continue;  // a mimic joint: below
    const auto p = static_cast<std::size_t>(plan_of_model_[j]);
    q_[j] = hw_state_.position_rad[p];
    qd_[j] = hw_state_.velocity_rad_s[p];
  }
  for (const int m : robot_->model.mimic_joints()) {  // follows its leader (no sensor of its own)
    const control::JointInfo& info = robot_->model.joint(m);
    const auto l = static_cast<std::size_t>(info.mimic_leader);
    q_[static_cast<std::size_t>(m)] = info.mimic_multiplier * q_[l] + info.mimic_offset;
    qd_[static_cast<std::size_t>(m)] = info.mimic_multiplier * qd_[l];
  }
  input_.joint_position_rad = q_;
  input_.joint_velocity_rad_s = qd_;
  const auto& o = hw_state_.imu_orientation_wxyz;
  input_.imu_orientation = Eigen::Quaterniond(o[0], o[1], o[2], o[3]);
  const auto& w = hw_state_.imu_angular_velocity_rad_s;
  const auto& a = hw_state_.imu_acceleration_m_s2;
  input_.imu_angular_velocity_rad_s = {w[0], w[1], w[2]};
  input_.imu_linear_acceleration_m_s2 = {a[0], a[1], a[2]};
  input_.imu_acceleration_saturated = hw_state_.imu_acceleration_saturated;
  // The torques the drives act with (after ramps, damping, zeroing; a joint commanded at a divided
  // rate keeps its last one between its slots): the controller's contact estimator needs them, not
  // its own command, and its delay compensation which of this cycle's commands reach the drives.
  for (std::size_t j = 0; j < q_.size(); ++j) {
    const int p = plan_of_model_[j];  // -1: a mimic joint, no actuator
    const bool actuated = p >= 0 && static_cast<std::size_t>(p) < tau_held_.size();
    tau_applied_[j] = actuated ? tau_held_[static_cast<std::size_t>(p)] : 0.0;
    commanded_[j] = !actuated || hw_->joint_commanded_in_cycle(p) ? 1 : 0;
  }
  input_.applied_torque_nm = tau_applied_;
  input_.torque_commanded = commanded_;
}

namespace {

// The supervisor's cause for a HAL fault event (kNone: not a fault).
FaultCause cause_of(hal::HalEventKind k, bool estop) noexcept {
  if (!detail::is_fault_event(k, estop)) return FaultCause::kNone;
  switch (k) {
    case hal::HalEventKind::kDriveFault: return FaultCause::kDriveFault;
    case hal::HalEventKind::kNodeLost: return FaultCause::kNodeLost;
    case hal::HalEventKind::kHeartbeatTimeout: return FaultCause::kHeartbeatTimeout;
    case hal::HalEventKind::kBusOff: return FaultCause::kBusOff;
    default: return FaultCause::kHalFault;
  }
}

// The supervisor's cause for a persistent HAL fault condition (kNone: none present).
FaultCause cause_of(const hal::HalFaultStatus& f) noexcept {
  if (f.drive_fault) return FaultCause::kDriveFault;
  if (f.node_lost) return FaultCause::kNodeLost;
  if (f.heartbeat_timeout) return FaultCause::kHeartbeatTimeout;
  if (f.bus_off) return FaultCause::kBusOff;
  if (f.imu_fault) return FaultCause::kImuFault;
  if (f.node_fault) return FaultCause::kHalFault;  // an other node (bus plan nodes) reported an error
  return FaultCause::kNone;
}

}  // namespace

FaultCause Runtime::hal_events(SupervisorInput& in) noexcept {
  FaultCause first = FaultCause::kNone;
  hal::HalEvent e;
  while (hw_->poll_event(e)) {
    const FaultCause c = cause_of(e.kind, estop_sent_);
    if (c != FaultCause::kNone) {
      in.hal_fault = true;
      if (first == FaultCause::kNone) first = c;
    }
    push_event({RuntimeEvent::Kind::kHal, {}, e, cycle_});
  }
  // Events the HAL could not queue may have been faults: never assume they were not.
  const std::uint64_t dropped = hw_->events_dropped();
  if (dropped != hal_dropped_seen_) {
    RuntimeEvent r{RuntimeEvent::Kind::kHalEventsLost, {}, {}, cycle_};
    r.hal.code = static_cast<std::uint32_t>(dropped - hal_dropped_seen_);
    push_event(r);
    hal_dropped_seen_ = dropped;
    in.hal_fault = true;
    if (first == FaultCause::kNone) first = FaultCause::kHalEventsLost;
  }
  return first;
}

double Runtime::stall_s(std::int64_t t0, std::int64_t latency_ns) noexcept {
  double late_s = 1e-9 * static_cast<double>(latency_ns);
  if (options_.stall_clock || !options_.lockstep) {
    const std::int64_t now = options_.stall_clock ? options_.stall_clock() : t0;
    if (last_cycle_ns_ != 0) {
      // A process stopped inside a cycle wakes up with a small latency (the RT loop skips the
      // deadlines it missed): the gap between cycle starts sees the stall.
      late_s = std::max(late_s, 1e-9 * static_cast<double>(now - last_cycle_ns_) - config_.period_s);
    }
    last_cycle_ns_ = now;
  }
  stat_.max_stall_s = std::max(stat_.max_stall_s, late_s);
  return late_s;
}

void Runtime::damping_torques() noexcept {
  // τ = −kd·q̇ only where q̇ is current and the drive can apply it; a lost, stale or faulted joint
  // gets zero torque (its velocity is a held, stale value).
  const double kd = config_.damping.kd_nm_s_rad;
  const double lim = config_.damping.max_torque_nm;
  for (std::size_t p = 0; p < tau_plan_.size(); ++p) {
    const double v = hw_state_.velocity_rad_s[p];
    const bool usable = hw_state_.current[p] != 0 && std::isfinite(v) &&
                        hw_state_.drive_state[p] == hal::cia402::State::kOperationEnabled;
    tau_plan_[p] = usable ? std::clamp(-kd * v, -lim, lim) : 0.0;
  }
}

void Runtime::drive_targets(bool from_controller) noexcept {
  if (!target_modes_) return;
  if (from_controller) {
    // The whole-body controller's accelerations (v index 6 + j; the upper-body posture PD
    // included) integrated into the desired motion the drives' own loops follow.
    // The desired motion never leads the measurement by more than a window (anti-windup: while
    // the world is held on the gantry, a joint sits at its limit or a drive saturates, the
    // integral would run away and the drive jump when released).
    constexpr double kWindow_rad = 0.05, kWindow_rad_s = 0.5;
    const Eigen::VectorXd& qdd = controller_->wbc().joint_acceleration();
    const double dt = config_.period_s;
    for (std::size_t j = 0; j < q_des_.size(); ++j) {
      const double a = qdd(static_cast<Eigen::Index>(6 + j));
      q_des_[j] = std::clamp(q_des_[j] + v_des_[j] * dt + 0.5 * a * dt * dt, q_[j] - kWindow_rad, q_[j] + kWindow_rad);
      v_des_[j] = std::clamp(v_des_[j] + a * dt, qd_[j] - kWindow_rad_s, qd_[j] + kWindow_rad_s);
      if (plan_of_model_[j] < 0) continue;  // a mimic joint
      const auto p = static_cast<std::size_t>(plan_of_model_[j]);
      pos_plan_[p] = q_des_[j];
      vel_plan_[p] = v_des_[j];
    }
    return;
  }
  // Re-anchored on the measurement, so the controller's next cycle starts without a jump.
  for (std::size_t j = 0; j < q_des_.size(); ++j) {
    q_des_[j] = q_[j];
    v_des_[j] = qd_[j];
  }
  for (std::size_t p = 0; p < pos_plan_.size(); ++p) {
    pos_plan_[p] = hw_state_.position_rad[p];
    vel_plan_[p] = 0.0;
  }
}

void Runtime::update_monitor(SupervisorState state) noexcept {
  // While the controller runs, its estimator is the live estimate; otherwise this one runs on the
  // measurements (both feet assumed in contact: orientation and joint-derived values are live,
  // the odometry position is only as good as that assumption).
  if (controller_active(state)) {
    monitor_reset_ = false;
    return;
  }
  control::EstimatorInput ei;
  ei.dt_s = config_.period_s;
  ei.joint_position_rad = input_.joint_position_rad;
  ei.joint_velocity_rad_s = input_.joint_velocity_rad_s;
  ei.imu_orientation = input_.imu_orientation;
  ei.imu_angular_velocity_rad_s = input_.imu_angular_velocity_rad_s;
  ei.imu_linear_acceleration_m_s2 = input_.imu_linear_acceleration_m_s2;
  ei.imu_acceleration_saturated = input_.imu_acceleration_saturated;
  if (!hw_state_.imu_valid) {
    stat_.estimate_valid = false;
    return;
  }
  if (!monitor_reset_) {
    monitor_q_ = robot_->indices.nominal_q;
    for (std::size_t j = 0; j < q_.size(); ++j) monitor_q_(7 + static_cast<Eigen::Index>(j)) = q_[j];
    monitor_reset_ = monitor_.reset(monitor_q_, {true, true}) == control::EstimatorStatus::ok;
  }
  stat_.estimate_valid =
      monitor_reset_ && monitor_.update(ei, monitor_out_) == control::EstimatorStatus::ok;
}

double Runtime::shutdown_scale(SupervisorState state, SupervisorInput& in) noexcept {
  if (shutdown_phase_ == ShutdownPhase::kNone) {
    if (!shutdown_requested_.load(std::memory_order_relaxed)) return 1.0;
    shutdown_phase_ = ShutdownPhase::kStopping;
    shutdown_t_s_ = 0.0;
    reset_pending_ = false;  // no arming any more
    push_event({RuntimeEvent::Kind::kShutdown, {}, {}, cycle_, static_cast<std::uint32_t>(shutdown_phase_)});
  }
  const ShutdownPhase before = shutdown_phase_;
  shutdown_t_s_ += config_.period_s;
  in.reset_request = false;
  in.walk_request = false;
  if (!controller_active(state)) {
    shutdown_phase_ = ShutdownPhase::kDone;  // no torque to ramp (ready, damping, estop)
  } else if (shutdown_phase_ == ShutdownPhase::kStopping) {
    in.stop_request = true;
    command_ = {};
    if (state == SupervisorState::kStanding ||
        shutdown_t_s_ >= config_.supervisor.shutdown_stand_timeout_s) {
      shutdown_phase_ = ShutdownPhase::kRampDown;
      shutdown_t_s_ = 0.0;
    }
  } else if (shutdown_phase_ == ShutdownPhase::kRampDown &&
             shutdown_t_s_ >= config_.supervisor.shutdown_ramp_s) {
    shutdown_phase_ = ShutdownPhase::kDone;
  }
  if (shutdown_phase_ != before) {
    push_event({RuntimeEvent::Kind::kShutdown, {}, {}, cycle_, static_cast<std::uint32_t>(shutdown_phase_)});
  }
  if (shutdown_phase_ == ShutdownPhase::kDone) {
    shutdown_done_.store(true);
    return 0.0;
  }
  if (shutdown_phase_ == ShutdownPhase::kRampDown) {
    const double ramp = config_.supervisor.shutdown_ramp_s;
    return ramp > 0.0 ? std::clamp(1.0 - shutdown_t_s_ / ramp, 0.0, 1.0) : 0.0;
  }
  return 1.0;
}

void Runtime::cycle(std::int64_t latency_ns, bool overrun) noexcept {
  const std::int64_t t0 = detail::monotonic_ns();
  ++cycle_;
  if (!injectors_.empty()) apply_injections();
  apply_outputs();  // other nodes' outputs: sent by this cycle's write()
  if (sim_) sim_->tick();
  (void)hw_->sync();
  if (sim_) sim_->poll();
  const hal::CycleStatus rs = hw_->read(hw_state_);
  if (rs == hal::CycleStatus::kIncomplete) ++stat_.hal_incomplete_cycles;

  for (std::size_t j = 0; j < ever_fresh_.size(); ++j) ever_fresh_[j] |= hw_state_.fresh[j];
  imu_ever_fresh_ = imu_ever_fresh_ || hw_state_.imu_fresh;

  SupervisorInput in;
  in.dt_s = config_.period_s;
  in.overrun = overrun;
  in.stall_s = stall_s(t0, latency_ns);
  // HAL faults are level-triggered: the persistent conditions count every cycle they are present,
  // the events (a reboot, an NMT change, a lost event queue entry) in the cycle they are seen.
  const hal::HalFaultStatus hf = hw_->fault_status();
  const FaultCause level = cause_of(hf);
  const FaultCause event = hal_events(in);
  in.hal_cause = level != FaultCause::kNone ? level : event;
  stat_.hal_fault = level;
  stat_.hal_fault_joint = level != FaultCause::kNone ? hf.joint : std::int16_t{-1};
  apply_requests(in);
  build_input();

  // Run the controller first when armed, so that a failure seen now damps this very cycle.
  const SupervisorState before = supervisor_.state();
  const double shutdown = shutdown_scale(before, in);
  control::ControllerStatus cs = control::ControllerStatus::kNotReset;
  if (controller_active(before)) {
    cs = controller_->update(input_, command_, supervisor_.walking_requested(), tau_model_);
    if (injected_qp_failures_.load(std::memory_order_relaxed) > 0) {
      injected_qp_failures_.fetch_sub(1, std::memory_order_relaxed);
      cs = control::ControllerStatus::kWbcFailed;
    }
    if (injected_invalid_torque_.exchange(false, std::memory_order_relaxed) && !tau_model_.empty()) {
      tau_model_[0] = std::numeric_limits<double>::quiet_NaN();
    }
    in.qp_failed = cs == control::ControllerStatus::kWbcFailed;
    in.estimator_failed = cs == control::ControllerStatus::kEstimatorFailed;
    if (in.qp_failed) ++stat_.qp_failures;
    if (in.estimator_failed) ++stat_.estimator_failures;
    const Eigen::VectorXd& q = controller_->estimate().q;
    const Eigen::Quaterniond base(q(6), q(3), q(4), q(5));
    const double cz = std::clamp(base.normalized().toRotationMatrix()(2, 2), -1.0, 1.0);
    in.tilt_deg = std::acos(cz) * 180.0 / std::numbers::pi;
    in.gait_standing = controller_->gait().phase == control::GaitPhase::kStanding;
  }
  SupervisorState state = supervisor_.step(in, cycle_);
  if (supervisor_.arm_started()) {
    const control::ControllerStatus rst = controller_->reset(input_);
    if (rst != control::ControllerStatus::kOk) {
      supervisor_.arm_failed(cycle_);
      state = supervisor_.state();
    }
    cs = rst;
    estop_sent_ = false;  // drives re-enabled: a disabled drive is a fault again
    std::fill(tau_model_.begin(), tau_model_.end(), 0.0);
    command_ = {};
  }
  if (state == SupervisorState::kStanding && sim_) sim_->release();

  // Output.
  switch (state) {
    case SupervisorState::kArming:
    case SupervisorState::kStanding:
    case SupervisorState::kWalking: {
      if (cs == control::ControllerStatus::kOk || supervisor_.arm_started()) {
        failed_cycles_ = 0;
        const double scale = supervisor_.torque_scale() * shutdown;
        for (std::size_t j = 0; j < tau_model_.size(); ++j) {
          if (plan_of_model_[j] >= 0) tau_plan_[static_cast<std::size_t>(plan_of_model_[j])] = scale * tau_model_[j];
        }
        drive_targets(!supervisor_.arm_started());
      } else if (++failed_cycles_ == 1) {
        ++stat_.held_cycles;  // one failed cycle (below the streak limit) holds the previous command
      } else {
        damping_torques();  // never hold a torque longer: damp until the controller recovers
        drive_targets(false);
      }
      break;
    }
    case SupervisorState::kDamping:
      damping_torques();
      drive_targets(false);
      break;
    case SupervisorState::kEstop:
      if (before != SupervisorState::kEstop) {  // on entry only: a reset re-enables meanwhile
        hw_->quick_stop();
        estop_sent_ = true;
      }
      std::fill(tau_plan_.begin(), tau_plan_.end(), 0.0);
      drive_targets(false);
      break;
    case SupervisorState::kInit:
    case SupervisorState::kReady:
      std::fill(tau_plan_.begin(), tau_plan_.end(), 0.0);
      drive_targets(false);
      break;
  }
  // Nothing but finite torques reaches the drives: a NaN/inf is a fault, damped this cycle.
  bool finite = true;
  for (const double t : tau_plan_) finite = finite && std::isfinite(t);
  if (!finite) {
    ++stat_.invalid_torques;
    supervisor_.fault(FaultCause::kInvalidTorque, cycle_);
    state = supervisor_.state();
    if (state == SupervisorState::kEstop) {
      std::fill(tau_plan_.begin(), tau_plan_.end(), 0.0);
    } else {
      damping_torques();
    }
    drive_targets(false);
  }
  if (!controller_active(state)) arm_intent_.store(false);
  state_pub_.store(state, std::memory_order_release);
  // CSP/CSV joints get pos_plan_ / vel_plan_ (the HAL takes each joint's target by its mode).
  (void)hw_->write(tau_plan_, pos_plan_, vel_plan_);
  for (std::size_t j = 0; j < commanded_.size(); ++j) {  // build_input()'s mask: the same cycle
    const int p = plan_of_model_[j];
    if (p >= 0 && static_cast<std::size_t>(p) < tau_held_.size() && commanded_[j] != 0) tau_held_[static_cast<std::size_t>(p)] = tau_plan_[static_cast<std::size_t>(p)];
  }
  update_monitor(state);

  SupervisorTransition t;
  while (supervisor_.poll_transition(t)) push_event({RuntimeEvent::Kind::kTransition, t, {}, cycle_});
  stat_.controller_status = cs;
  stat_.shutdown = shutdown_phase_;
  const double cycle_us = 1e-3 * static_cast<double>(detail::monotonic_ns() - t0);
  publish(state, overrun, cycle_us, latency_ns);
  progress_.store(cycle_, std::memory_order_relaxed);
}

}  // namespace comand::daemon
