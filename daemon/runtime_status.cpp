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
#include "sim/world.hpp"

namespace comand::daemon {

namespace {

std::array<double, 3> rpy_of(const Eigen::Quaterniond& q) noexcept {
  const Eigen::Matrix3d r = q.normalized().toRotationMatrix();
  const double pitch = std::asin(std::clamp(-r(2, 0), -1.0, 1.0));
  return {std::atan2(r(2, 1), r(2, 2)), pitch, std::atan2(r(1, 0), r(0, 0))};
}

// Centre of pressure (world x, y) of a wrench [f; m] (world axes, at the sole centre) on the
// sole plane; the sole centre itself when the normal force is below 1 N.
std::array<float, 2> cop_of(const Eigen::Matrix<double, 6, 1>& w, const control::Se3& sole) noexcept {
  const Eigen::Vector3d f = sole.rotation.transpose() * w.head<3>();
  const Eigen::Vector3d m = sole.rotation.transpose() * w.tail<3>();
  Eigen::Vector3d local = Eigen::Vector3d::Zero();
  if (f.z() > 1.0) local = {-m.y() / f.z(), m.x() / f.z(), 0.0};
  const Eigen::Vector3d c = sole.translation + sole.rotation * local;
  return {static_cast<float>(c.x()), static_cast<float>(c.y())};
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
  {
    const std::size_t joints = hw_->plan().joints.size();
    for (std::size_t j = 0; j < joints && j < RuntimeStatus::kStatusNodes; ++j) {
      s.hal_tpdo_misses[j] = hw_->tpdo_misses(static_cast<int>(j));
    }
    if (hw_->plan().imu.present && joints < RuntimeStatus::kStatusNodes) {
      s.hal_tpdo_misses[joints] = hw_->tpdo_misses(hal::kImuJoint);
    }
    const std::size_t first_other = joints + (hw_->plan().imu.present ? 1 : 0);
    for (std::size_t k = 0; k < hw_state_.nodes.size() && k < RuntimeStatus::kStatusOtherNodes; ++k) {
      s.other_nodes[k] = hw_state_.nodes[k];
      if (first_other + k < RuntimeStatus::kStatusNodes) {
        s.hal_tpdo_misses[first_other + k] = hw_->tpdo_misses(hal::other_node_ref(static_cast<int>(k)));
      }
    }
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

  TelemetryRecord r{};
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
  if (est != nullptr) {
    // The pose is live in every state (the monitor's estimate while the controller is off).
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::size_t>(k);
      r.base_pos[i] = static_cast<float>(est->q(k));
      r.base_rpy[i] = static_cast<float>(s.base_rpy[i]);
      r.foot_l[i] = static_cast<float>(est->sole[0].translation(k));
      r.foot_r[i] = static_cast<float>(est->sole[1].translation(k));
    }
    r.base_quat = {static_cast<float>(est->q(6)), static_cast<float>(est->q(3)),
                   static_cast<float>(est->q(4)), static_cast<float>(est->q(5))};
    for (std::size_t f = 0; f < 2; ++f) {
      const Eigen::Matrix3d& rot = est->sole[f].rotation;
      r.foot_yaw[f] = static_cast<float>(std::atan2(rot(1, 0), rot(0, 0)));
    }
  }
  if (active) {
    const control::EstimatorOutput& ce = controller_->estimate();
    const control::GaitOutput& g = controller_->gait();
    const control::ControllerTimings& tm = controller_->timings();
    const control::WholeBodyController& wbc = controller_->wbc();
    r.contact_mask = static_cast<std::uint8_t>((g.contact[0] ? 1U : 0U) | (g.contact[1] ? 2U : 0U));
    r.qp_status = static_cast<std::uint8_t>(wbc.qp_status());
    r.qp_iterations = static_cast<std::uint16_t>(std::clamp(wbc.qp_info().iterations, 0, 65535));
    r.estimator_us = static_cast<float>(tm.estimator_us);
    r.mpc_us = static_cast<float>(tm.mpc_us);
    r.wbc_us = static_cast<float>(tm.wbc_us);
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::size_t>(k);
      r.com[i] = static_cast<float>(ce.com(k));
      r.com_vel[i] = static_cast<float>(ce.com_velocity(k));
      r.com_ref[i] = static_cast<float>(g.com_ref(k));
      r.force_l[i] = static_cast<float>(wbc.contact_wrench(0)(k));
      r.force_r[i] = static_cast<float>(wbc.contact_wrench(1)(k));
      r.swing_ref[i] = static_cast<float>(g.swing_ref.p(k));
    }
    r.cop_l = cop_of(wbc.contact_wrench(0), ce.sole[0]);
    r.cop_r = cop_of(wbc.contact_wrench(1), ce.sole[1]);
    if (g.plan.horizon > 0) {
      r.next_step = {static_cast<float>(g.plan.footstep_m[1].x()),
                     static_cast<float>(g.plan.footstep_m[1].y())};
      const std::size_t n = std::min<std::size_t>(static_cast<std::size_t>(g.plan.horizon), kTelemetryPlanSteps);
      r.plan_steps = static_cast<std::uint8_t>(n);
      for (std::size_t i = 0; i < n; ++i) {
        r.plan[3 * i] = static_cast<float>(g.plan.footstep_m[i + 1].x());
        r.plan[3 * i + 1] = static_cast<float>(g.plan.footstep_m[i + 1].y());
        r.plan[3 * i + 2] = static_cast<float>(g.plan.heading_rad[i + 1]);
      }
    }
  }
  const std::size_t n = std::min(q_.size(), kTelemetryMaxJoints);
  r.num_joints = static_cast<std::uint8_t>(n);
  for (std::size_t j = 0; j < n; ++j) {
    r.q[j] = static_cast<float>(q_[j]);
    r.qd[j] = static_cast<float>(qd_[j]);
    r.tau[j] = plan_of_model_[j] >= 0 ? static_cast<float>(tau_plan_[static_cast<std::size_t>(plan_of_model_[j])]) : 0.0f;
  }
  if (sim_ && truth_) {
    sim::GroundTruth& t = *truth_;
    sim_->world().ground_truth(t);
    r.truth_valid = 1;
    for (std::size_t k = 0; k < 3; ++k) {
      r.truth_base_pos[k] = static_cast<float>(t.base.translation[k]);
      r.truth_com[k] = static_cast<float>(t.com_m[k]);
    }
    const auto& qr = t.base.rotation;  // x, y, z, w
    r.truth_base_quat = {static_cast<float>(qr[3]), static_cast<float>(qr[0]),
                         static_cast<float>(qr[1]), static_cast<float>(qr[2])};
    for (std::size_t j = 0; j < n; ++j) {
      const int sj = sim_of_model_[j];
      r.truth_q[j] = sj >= 0 ? static_cast<float>(t.joint_position_rad[static_cast<std::size_t>(sj)]) : 0.0F;
    }
  }
  live_.publish(r);
  live_count_.fetch_add(1, std::memory_order_relaxed);
  if (telemetry_) (void)telemetry_->publish(r);
}

TelemetryRecord Runtime::live_record() const {
  const std::lock_guard lock(live_read_mutex_);
  return live_.read();
}

RuntimeStatus Runtime::status() const {
  const std::lock_guard lock(status_read_mutex_);
  return status_.read();
}

}  // namespace comand::daemon
