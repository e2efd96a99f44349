// Status packing: the RT side's snapshot (RuntimeStatus, read by status()) and the telemetry
// record of each cycle.
//
// Thread contract: publish() runs only on the cycle thread (real-time code: no allocation, no
// lock); status() may be called from any normal thread (readers are serialised by a mutex the
// RT thread never takes; the snapshot itself crosses through the lock-free Latest<>).
#include <algorithm>
#include <cmath>
#include <numbers>

#include "daemon/runtime.hpp"

namespace comand::daemon {

namespace {

std::array<double, 3> rpy_of(const Eigen::Quaterniond& q) noexcept {
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  return {std::atan2(r(2, 1), r(2, 2)), pitch, std::atan2(r(1, 0), r(0, 0))};
}

}  // namespace

void Runtime::publish(const SupervisorState state, bool overrun, double cycle_us,
                      std::int64_t latency_ns) noexcept {
  RuntimeStatus& s = stat_;
  s.cycle = cycle_;
  s.time_s = static_cast<double>(cycle_) * config_.period_s;
  s.state = state;
  if (state == SupervisorState::kDamping || state == SupervisorState::kEstop) {
    if (s.fault != supervisor_.last_fault()) s.fault_cycle = cycle_;
    s.fault = supervisor_.last_fault();
  } else if (controller_active(state)) {
    s.fault = FaultCause::kNone;
  }
  if (overrun) ++s.overruns;
  s.cycle_us = cycle_us;
  s.torque_scale = controller_active(state) ? supervisor_.torque_scale() : 0.0;
  s.command = {command_.vx_mps, command_.vy_mps, command_.wz_radps};
  s.sim_time_s = sim_ && !sim_->frozen() ? s.sim_time_s + config_.period_s : s.sim_time_s;
  for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) {
    s.hal_events[k] = hw_->event_count(static_cast<hal::HalEventKind>(k));
  }
  const bool active = controller_active(state);
  // The estimate is live in every state: the controller's while it runs, else the monitor's.
  const control::EstimatorOutput* est = nullptr;
  if (active) {
    est = &controller_->estimate();
    s.estimate_valid = true;
    const control::GaitOutput& g = controller_->gait();
    s.gait_phase = static_cast<std::uint8_t>(g.phase);
    s.support = static_cast<std::uint8_t>(g.support);
    s.steps = g.steps;
    s.timings = controller_->timings();
  } else if (s.estimate_valid) {
    est = &monitor_out_;
  }
  if (est != nullptr) {
    s.com = {est->com.x(), est->com.y(), est->com.z()};
    s.com_velocity = {est->com_velocity.x(), est->com_velocity.y(), est->com_velocity.z()};
    const Eigen::Quaterniond base(est->q(6), est->q(3), est->q(4), est->q(5));
    s.base_rpy = rpy_of(base);
    const double cz = std::clamp(base.normalized().toRotationMatrix()(2, 2), -1.0, 1.0);
    s.tilt_deg = std::acos(cz) * 180.0 / std::numbers::pi;
  }
  status_.publish(s);

  if (telemetry_) {
    TelemetryRecord r{};
    {
      r.cycle = cycle_;
      r.time_s = s.time_s;
      r.supervisor_state = static_cast<std::uint8_t>(state);
      r.gait_phase = s.gait_phase;
      r.support = s.support;
      r.controller_status = static_cast<std::uint8_t>(s.controller_status);
      r.overruns = static_cast<std::uint32_t>(s.overruns);
      r.cycle_us = static_cast<float>(cycle_us);
      r.latency_us = static_cast<float>(1e-3 * static_cast<double>(latency_ns));
      r.cmd_vx = static_cast<float>(command_.vx_mps);
      r.cmd_vy = static_cast<float>(command_.vy_mps);
      r.cmd_wz = static_cast<float>(command_.wz_radps);
      if (active) {
        const control::EstimatorOutput& ce = controller_->estimate();
        const control::GaitOutput& g = controller_->gait();
        const control::ControllerTimings& tm = controller_->timings();
        r.contact_mask = static_cast<std::uint8_t>((g.contact[0] ? 1U : 0U) | (g.contact[1] ? 2U : 0U));
        r.qp_status = static_cast<std::uint8_t>(controller_->wbc().qp_status());
        r.estimator_us = static_cast<float>(tm.estimator_us);
        r.mpc_us = static_cast<float>(tm.mpc_us);
        r.wbc_us = static_cast<float>(tm.wbc_us);
        for (int k = 0; k < 3; ++k) {
          const auto i = static_cast<std::size_t>(k);
          r.com[i] = static_cast<float>(ce.com(k));
          r.com_vel[i] = static_cast<float>(ce.com_velocity(k));
          r.com_ref[i] = static_cast<float>(g.com_ref(k));
          r.base_rpy[i] = static_cast<float>(s.base_rpy[i]);
          r.foot_l[i] = static_cast<float>(ce.sole[0].translation(k));
          r.foot_r[i] = static_cast<float>(ce.sole[1].translation(k));
        }
        if (g.plan.horizon > 0) {
          r.next_step = {static_cast<float>(g.plan.footstep_m[1].x()),
                         static_cast<float>(g.plan.footstep_m[1].y())};
        }
      }
      const std::size_t n = std::min(q_.size(), kTelemetryMaxJoints);
      r.num_joints = static_cast<std::uint8_t>(n);
      for (std::size_t j = 0; j < n; ++j) {
        r.q[j] = static_cast<float>(q_[j]);
        r.qd[j] = static_cast<float>(qd_[j]);
        r.tau[j] = static_cast<float>(tau_plan_[static_cast<std::size_t>(plan_of_model_[j])]);
      }
    }
    (void)telemetry_->publish(r);
  }
}

RuntimeStatus Runtime::status() const {
  const std::lock_guard lock(status_read_mutex_);
  return status_.read();
}

}  // namespace comand::daemon
