#include "control/gait_generator.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace comand::control {
namespace {

void require(bool ok, const char* name, double value, const char* expected) {
  if (!ok) {
    throw std::invalid_argument(std::string("gait parameter '") + name +
                                "' = " + std::to_string(value) + ": expected " + expected);
  }
}

// A finite value in [lo, hi]; `expected` says so in the error.
void require_in(double value, double lo, double hi, const char* name, const char* expected) {
  require(std::isfinite(value) && value >= lo && value <= hi, name, value, expected);
}

void require_gains(const Eigen::Vector3d& g, const char* name, double max) {
  for (int k = 0; k < 3; ++k) {
    require(std::isfinite(g(k)) && g(k) >= 0.0 && g(k) <= max, name, g(k),
            "a finite gain in [0, max]");
  }
}

Sample3 quintic3(const Eigen::Vector3d& p0, const Eigen::Vector3d& v0, const Eigen::Vector3d& p1,
                 double duration_s, double t_s) noexcept {
  Sample3 out;
  for (int k = 0; k < 3; ++k) {
    const Sample1 s = quintic_to_rest(p0(k), v0(k), 0.0, p1(k), duration_s, t_s);
    out.p(k) = s.p;
    out.v(k) = s.v;
    out.a(k) = s.a;
  }
  return out;
}

}  // namespace

const char* to_string(GaitPhase phase) noexcept {
  switch (phase) {
    case GaitPhase::kStanding:
      return "standing";
    case GaitPhase::kStartShift:
      return "start_shift";
    case GaitPhase::kSingleSupport:
      return "single_support";
    case GaitPhase::kStopShift:
      return "stop_shift";
  }
  return "unknown";
}

void validate(const GaitParams& p) {
  FootstepMpc check(p.mpc);  // validates the MPC parameters
  require_in(p.start_shift_s, 0.05, 5.0, "start_shift_s", "in [0.05, 5] s");
  require_in(p.stop_shift_s, 0.05, 5.0, "stop_shift_s", "in [0.05, 5] s");
  require(p.stop_phases >= 1 && p.stop_phases <= 10, "stop_phases", p.stop_phases, "in [1, 10]");
  require_in(p.swing_clearance_m, 0.0, 0.3, "swing_clearance_m", "in [0, 0.3] m");
  require_in(p.max_terrain_tilt_rad, 0.0, 0.8, "max_terrain_tilt_rad", "in [0, 0.8] rad");
  require_in(p.heading_gain, 0.0, 10.0, "heading_gain", "in [0, 10] 1/s");
  require_in(p.max_heading_correction_radps, 0.0, 2.0, "max_heading_correction_radps", "in [0, 2] rad/s");
  require_in(p.speed_correction_gain, 0.0, 1.0, "speed_correction_gain", "in [0, 1]");
  require_in(p.max_speed_error_mps, 0.0, 1.0, "max_speed_error_mps", "in [0, 1] m/s");
  require_in(p.max_speed_correction_mps, 0.0, 0.5, "max_speed_correction_mps", "in [0, 0.5] m/s");
  require(std::isfinite(p.swing_freeze_s) && p.swing_freeze_s >= 0.0 &&
              p.swing_freeze_s < p.mpc.step_duration_s,
          "swing_freeze_s", p.swing_freeze_s, "in [0, step_duration_s) s");
  require_in(p.touchdown_min_progress, 0.0, 1.0, "touchdown_min_progress", "in [0, 1]");
  require_in(p.late_touchdown_max_s, 0.0, 1.0, "late_touchdown_max_s", "in [0, 1] s");
  require_in(p.touchdown_speed_mps, 0.0, 2.0, "touchdown_speed_mps", "in [0, 2] m/s");
  require_in(p.min_step_fraction, 0.25, 1.0, "min_step_fraction", "in [0.25, 1]");
  require_in(p.max_step_fraction, 1.0, 2.0, "max_step_fraction", "in [1, 2]");
  require_in(p.step_timing_resolution_s, 0.001, 0.2, "step_timing_resolution_s", "in [0.001, 0.2] s");
  require(p.step_timing_candidates >= 0 && p.step_timing_candidates <= kMaxStepTimingCandidates,
          "step_timing_candidates", p.step_timing_candidates, "in [0, 20]");
  require_in(p.step_timing_weight, 0.0, 1e6, "step_timing_weight", "in [0, 1e6]");
  require_gains(p.com_kp, "com_kp", 1e4);
  require_gains(p.com_kd, "com_kd", 1e3);
  require_gains(p.base_kp, "base_kp", 1e4);
  require_gains(p.base_kd, "base_kd", 1e3);
  require_gains(p.swing_kp, "swing_kp", 1e5);
  require_gains(p.swing_kd, "swing_kd", 1e3);
  require_gains(p.swing_rot_kp, "swing_rot_kp", 1e5);
  require_gains(p.swing_rot_kd, "swing_rot_kd", 1e3);
}

GaitGenerator::GaitGenerator(const GaitParams& params) {
  set_params(params);
}

void GaitGenerator::set_params(const GaitParams& params) {
  validate(params);
  mpc_.configure(params.mpc);
  params_ = params;
}

void GaitGenerator::set_params_keep_mpc(const GaitParams& params) {
  const FootstepMpcParams mpc = params_.mpc;
  params_ = params;
  params_.mpc = mpc;  // the MPC was configured from these
}

Eigen::Vector3d GaitGenerator::feet_midpoint(const GaitInput& in) const noexcept {
  return 0.5 * (in.foot[kLeft].p + in.foot[kRight].p);
}

void GaitGenerator::reset(const GaitInput& in) noexcept {
  steps_ = 0;
  walk_time_s_ = 0.0;
  events_ = GaitEvents{};
  ground_normal_ = Eigen::Vector3d::UnitZ();
  ground_tilt_ = Eigen::Quaterniond::Identity();
  enter_standing(in);
  // Start the standing reference from the measured CoM so re-arming does not jump.
  shift_p0_ = in.com_p;
  shift_v0_.setZero();
  phase_duration_s_ = params_.stop_shift_s;
}

void GaitGenerator::enter_standing(const GaitInput& in) noexcept {
  phase_ = GaitPhase::kStanding;
  phase_time_s_ = 0.0;
  phase_duration_s_ = 0.0;
  stop_countdown_ = -1;
  const Eigen::Vector3d mid = feet_midpoint(in);
  com_height_ground_z_ = mid.z();
  shift_target_ = {mid.x(), mid.y(), mid.z() + params_.mpc.com_height_m};
  shift_p0_ = shift_target_;
  shift_v0_.setZero();
  const double yaw =
      std::atan2(std::sin(yaw_of(in.foot[kLeft].q)) + std::sin(yaw_of(in.foot[kRight].q)),
                 std::cos(yaw_of(in.foot[kLeft].q)) + std::cos(yaw_of(in.foot[kRight].q)));
  base_q0_ = base_q1_ = yaw_rotation(yaw);
  heading_ref_rad_ = yaw;
  heading_correction_radps_ = 0.0;
  step_sample_count_ = 0;
  speed_correction_.setZero();
}

void GaitGenerator::update_speed_correction(const GaitInput& in) noexcept {
  // Called at each touchdown while walking, before the next phase starts.
  StepSample now;
  now.t_s = walk_time_s_;
  now.com = in.com_p.head<2>();
  now.command = {in.command.vx_mps, in.command.vy_mps};
  now.heading_rad = heading_ref_rad_;
  if (step_sample_count_ < 3) {
    step_samples_[static_cast<std::size_t>(step_sample_count_++)] = now;
  } else {
    step_samples_[0] = step_samples_[1];
    step_samples_[1] = step_samples_[2];
    step_samples_[2] = now;
  }
  if (step_sample_count_ < 3 || !(params_.speed_correction_gain > 0.0)) return;
  const StepSample& a = step_samples_[0];
  const StepSample& m = step_samples_[1];
  const double dt = now.t_s - a.t_s;
  if (!(dt > 1e-3)) return;
  // A stride whose command changed is a transient, not a steady error.
  if ((a.command - now.command).cwiseAbs().maxCoeff() > 0.02 ||
      (m.command - now.command).cwiseAbs().maxCoeff() > 0.02)
    return;
  // Mean velocity over the stride in the heading frame of its middle touchdown.
  const Eigen::Vector2d v_world = (now.com - a.com) / dt;
  const double cm = std::cos(m.heading_rad);
  const double sm = std::sin(m.heading_rad);
  const Eigen::Vector2d v(cm * v_world.x() + sm * v_world.y(), -sm * v_world.x() + cm * v_world.y());
  const Eigen::Vector2d command = (a.command + m.command + now.command) / 3.0;
  const double e_max = params_.max_speed_error_mps;
  const Eigen::Vector2d error = (command - v).cwiseMax(-e_max).cwiseMin(e_max);
  const double b_max = params_.max_speed_correction_mps;
  speed_correction_ =
      (speed_correction_ + params_.speed_correction_gain * error).cwiseMax(-b_max).cwiseMin(b_max);
}

void GaitGenerator::enter_start_shift(const GaitInput& in) noexcept {
  phase_ = GaitPhase::kStartShift;
  phase_time_s_ = 0.0;
  phase_duration_s_ = params_.start_shift_s;
  // The first swing foot is the one on the side of the lateral command (or of the turn);
  // by default the left foot swings first (right support).
  const VelocityCommand& c = in.command;
  if (c.vy_mps < 0.0 || (c.vy_mps == 0.0 && c.wz_radps < 0.0)) {
    support_ = Support::kLeft;
  } else {
    support_ = Support::kRight;
  }
  const Eigen::Vector3d& stance = in.foot[side_index(support_)].p;
  const Eigen::Vector3d mid = feet_midpoint(in);
  // Rest point of the lateral limit cycle: mid-phase, |y - y_foot| = d / cosh(Δt / 2τ).
  const FootstepMpcParams& mp = params_.mpc;
  const double tau = lipm_time_constant_s(mp.com_height_m, mp.gravity_mps2);
  const double f = 1.0 - 1.0 / std::cosh(0.5 * mp.step_duration_s / tau);
  shift_p0_ = in.com_p;
  shift_v0_ = in.com_v;
  shift_target_ = {mid.x() + f * (stance.x() - mid.x()), mid.y() + f * (stance.y() - mid.y()),
                   mid.z() + params_.mpc.com_height_m};
  com_height_ground_z_ = mid.z();
}

void GaitGenerator::enter_single_support(const GaitInput& in, Support support,
                                         double duration_s) noexcept {
  phase_ = GaitPhase::kSingleSupport;
  support_ = support;
  phase_time_s_ = 0.0;
  phase_duration_s_ = duration_s;
  const int stance = side_index(support);
  const int swing = 1 - stance;
  stance_heading_rad_ = yaw_of(in.foot[stance].q);
  const double heading_error = std::remainder(heading_ref_rad_ - stance_heading_rad_, 2.0 * std::numbers::pi);
  heading_correction_radps_ =
      std::clamp(params_.heading_gain * heading_error, -params_.max_heading_correction_radps,
                 params_.max_heading_correction_radps);
  const double wz = ((stop_countdown_ >= 0 || !in.walk) ? 0.0 : in.command.wz_radps) +
                    heading_correction_radps_;
  base_q0_ = base_q1_;  // continue from the previous reference
  base_q1_ = yaw_rotation(stance_heading_rad_ + wz * phase_duration_s_);
  swing_.start(in.foot[swing].p, phase_duration_s_, params_.swing_freeze_s);
  swing_ground_z_ = in.foot[stance].p.z();
  swing_q0_ = in.foot[swing].q;
  swing_progress_ = 0.0;
  swing_unloaded_ = false;
  retimed_ = false;
  landing_z_ = in.foot[swing].p.z();
  landing_xy_ = in.foot[swing].p.head<2>();

  com_height_ground_z_ = in.foot[stance].p.z();
}

bool GaitGenerator::settled(const GaitInput& in) const noexcept {
  // At the end of a phase with a zero command: feet side by side and the CoM nearly at rest
  // along the heading (lateral speed is the limit cycle's and is absorbed by the stop shift).
  const Eigen::Vector2d heading(std::cos(stance_heading_rad_), std::sin(stance_heading_rad_));
  const Eigen::Vector2d stagger = in.foot[kLeft].p.head<2>() - in.foot[kRight].p.head<2>();
  return std::abs(stagger.dot(heading)) < 0.02 && std::abs(in.com_v.head<2>().dot(heading)) < 0.05;
}

void GaitGenerator::enter_stop_shift(const GaitInput& in) noexcept {
  phase_ = GaitPhase::kStopShift;
  phase_time_s_ = 0.0;
  phase_duration_s_ = params_.stop_shift_s;
  stop_countdown_ = -1;
  const Eigen::Vector3d mid = feet_midpoint(in);
  shift_p0_ = in.com_p;
  shift_v0_ = in.com_v;
  shift_target_ = {mid.x(), mid.y(), mid.z() + params_.mpc.com_height_m};
  com_height_ground_z_ = mid.z();
  base_q0_ = base_q1_;
}

void GaitGenerator::update(const GaitInput& in, double dt_s, GaitOutput& out) noexcept {
  // Transitions happen at the start of a cycle, on fixed timing.
  switch (phase_) {
    case GaitPhase::kStanding:
      if (in.walk) enter_start_shift(in);
      break;
    case GaitPhase::kStartShift:
      if (phase_time_s_ >= phase_duration_s_ - 0.5 * dt_s) {
        enter_single_support(in, support_, 0.5 * params_.mpc.step_duration_s);
      }
      break;
    case GaitPhase::kSingleSupport: {
      // Touchdown detection: the swing foot, once seen unloaded in this phase, touches down.
      const int swing = 1 - side_index(support_);
      const bool detect = params_.touchdown_detection && in.touchdown_valid;
      if (detect && !in.touchdown[static_cast<std::size_t>(swing)]) swing_unloaded_ = true;
      const bool touched =
          detect && swing_unloaded_ &&
          (in.touchdown[static_cast<std::size_t>(swing)] ||
           (phase_time_s_ > phase_duration_s_ && in.loaded[static_cast<std::size_t>(swing)])) &&
          phase_time_s_ >= params_.touchdown_min_progress * phase_duration_s_;
      const bool due = phase_time_s_ >= phase_duration_s_ - 0.5 * dt_s;
      bool end_phase = touched;
      if (touched && !due) ++events_.early_touchdowns;
      if (!touched && due) {
        const double over = phase_time_s_ - phase_duration_s_;
        if (detect && swing_unloaded_ && over < params_.late_touchdown_max_s - 0.5 * dt_s) {
          if (over < 0.5 * dt_s) ++events_.late_touchdowns;  // first cycle past the end
        } else {
          if (detect && swing_unloaded_) ++events_.forced_touchdowns;
          end_phase = true;
        }
      }
      if (end_phase) {
        ++steps_;
        if (in.walk) {
          stop_countdown_ = -1;
          update_speed_correction(in);
        } else if (stop_countdown_ < 0) {
          stop_countdown_ = 0;  // zero-command phases since the stop request
        } else {
          ++stop_countdown_;
        }
        if (stop_countdown_ >= params_.stop_phases &&
            (settled(in) || stop_countdown_ >= params_.stop_phases + 6)) {
          enter_stop_shift(in);
        } else {
          enter_single_support(in, other(support_), params_.mpc.step_duration_s);
        }
      }
      break;
    }
    case GaitPhase::kStopShift:
      if (phase_time_s_ >= phase_duration_s_ - 0.5 * dt_s) enter_standing(in);
      break;
  }

  out.foot_acc[kLeft].setZero();
  out.foot_acc[kRight].setZero();
  if (phase_ == GaitPhase::kSingleSupport) {
    single_support_outputs(in, dt_s, out);
  } else {
    double_support_outputs(in, out);
  }
  if (phase_ != GaitPhase::kStanding && in.walk && stop_countdown_ < 0) {
    heading_ref_rad_ = std::remainder(heading_ref_rad_ + in.command.wz_radps * dt_s, 2.0 * std::numbers::pi);
  }
  out.phase = phase_;
  out.support = support_;
  out.phase_time_s = phase_time_s_;
  out.phase_duration_s = phase_duration_s_;
  out.steps = steps_;
  out.late_touchdown_s = phase_ == GaitPhase::kSingleSupport
                             ? std::max(0.0, phase_time_s_ - phase_duration_s_)
                             : 0.0;
  out.events = events_;
  out.speed_correction = speed_correction_;
  phase_time_s_ += dt_s;
  walk_time_s_ += dt_s;
}

void GaitGenerator::double_support_outputs(const GaitInput& in, GaitOutput& out) noexcept {
  // Quintic from where the phase started to its target, at rest at the end (standing: the
  // middle of the feet, reached smoothly from where the reference started).
  const Sample3 ref =
      quintic3(shift_p0_, shift_v0_, shift_target_, phase_duration_s_, phase_time_s_);
  out.com_ref = ref.p;
  out.com_acc = pd_acceleration(ref, in.com_p, in.com_v, params_.com_kp, params_.com_kd);
  out.base_ref = slerp(base_q0_, base_q1_, min_jerk(phase_time_s_, phase_duration_s_));
  out.base_angular_acc =
      pd_angular_acceleration(out.base_ref, in.base_q, in.base_w, params_.base_kp, params_.base_kd);
  out.contact = {true, true};
  // Weight the foot nearer the CoM more (paper section II, after [25]).
  const Eigen::Vector2d l = in.foot[kLeft].p.head<2>();
  const Eigen::Vector2d r = in.foot[kRight].p.head<2>();
  const Eigen::Vector2d lr = r - l;
  const double len2 = lr.squaredNorm();
  const double alpha =
      len2 > 1e-12 ? std::clamp((in.com_p.head<2>() - l).dot(lr) / len2, 0.0, 1.0) : 0.5;
  out.support_weight = {1.0 - alpha, alpha};
  out.swing_ref = Sample3{};
  out.mpc_status = FootstepMpcStatus::kOk;
  out.mpc_time_us = 0.0;
}

void GaitGenerator::single_support_outputs(const GaitInput& in, double dt_s,
                                           GaitOutput& out) noexcept {
  const int stance = side_index(support_);
  const int swing = 1 - stance;
  const FootstepMpcParams& mp = params_.mpc;
  const bool stopping = stop_countdown_ >= 0 || !in.walk;

  // Layer 3: the next footsteps from the current CoM state, every cycle.
  FootstepMpcInput mi;
  mi.com_position_m = in.com_p.head<2>();
  mi.com_velocity_mps = in.com_v.head<2>();
  mi.stance_foot_m = in.foot[stance].p.head<2>();
  mi.heading_rad = stance_heading_rad_;
  mi.support = support_;
  mi.command_vx_mps = stopping ? 0.0 : in.command.vx_mps + speed_correction_.x();
  mi.command_vy_mps = stopping ? 0.0 : in.command.vy_mps + speed_correction_.y();
  mi.command_wz_radps = (stopping ? 0.0 : in.command.wz_radps) + heading_correction_radps_;
  const auto t0 = std::chrono::steady_clock::now();
  mi.remaining_s = std::clamp(phase_duration_s_ - phase_time_s_, 1e-6, mpc_.max_remaining_s());
  if (params_.step_timing_adaptation && !swing_.frozen() && phase_time_s_ < phase_duration_s_) {
    adapt_step_timing(mi);
    mi.remaining_s = std::clamp(phase_duration_s_ - phase_time_s_, 1e-6, mpc_.max_remaining_s());
  }
  out.mpc_status = mpc_.solve(mi, plan_);
  out.mpc_time_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  out.plan = plan_;

  // CoM: LIPM in x-y (Eq. 3), PD to the constant height z0 above the stance foot.
  const double omega2 = mp.gravity_mps2 / mp.com_height_m;
  out.com_acc.head<2>() = omega2 * (in.com_p.head<2>() - in.foot[stance].p.head<2>());
  const double z_ref = com_height_ground_z_ + mp.com_height_m;
  out.com_acc.z() = params_.com_kp.z() * (z_ref - in.com_p.z()) - params_.com_kd.z() * in.com_v.z();
  out.com_ref = {in.com_p.x(), in.com_p.y(), z_ref};

  // Base: level, yaw rotated by ω Δt over the phase.
  out.base_ref = slerp(base_q0_, base_q1_, min_jerk(phase_time_s_, phase_duration_s_));
  out.base_angular_acc =
      pd_angular_acceleration(out.base_ref, in.base_q, in.base_w, params_.base_kp, params_.base_kd);

  // Swing foot: C2 reference to the moving footstep target plus the Eq. 8 arc.
  Eigen::Vector3d target(swing_.sample().p.x(), swing_.sample().p.y(), swing_ground_z_);
  if (out.mpc_status == FootstepMpcStatus::kOk) {
    target.head<2>() = plan_.footstep_m[1];
  }
  // The ground under the next footstep is guessed as the plane of the stance sole: its tilt less
  // a small dead band (a foot that has just landed, or rolls on its edge, is not the terrain),
  // limited, low-passed over ~0.1 s.
  {
    const Eigen::Vector3d n = in.foot[stance].q * Eigen::Vector3d::UnitZ();
    const double tilt = std::acos(std::clamp(n.z(), -1.0, 1.0));
    Eigen::Vector3d used = Eigen::Vector3d::UnitZ();
    const double kDeadBand = 0.05;
    if (tilt > kDeadBand) {
      const Eigen::Vector3d axis = Eigen::Vector3d::UnitZ().cross(n).normalized();
      used = Eigen::AngleAxisd(std::min(tilt - kDeadBand, params_.max_terrain_tilt_rad), axis) *
             Eigen::Vector3d::UnitZ();
    }
    const double alpha = dt_s / (0.1 + dt_s);
    ground_normal_ = (ground_normal_ + alpha * (used - ground_normal_)).normalized();
    ground_tilt_ = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), ground_normal_);
    ground_point_ = in.foot[stance].p;
  }
  // Landing height on the stance sole's plane: n · (p − p_stance) = 0.
  if (ground_normal_.z() > 0.1) {
    target.z() = ground_point_.z() - (ground_normal_.x() * (target.x() - ground_point_.x()) +
                                      ground_normal_.y() * (target.y() - ground_point_.y())) /
                                         ground_normal_.z();
  }
  Sample3 ref = swing_.advance(target, dt_s);
  const double over = phase_time_s_ + dt_s - phase_duration_s_;
  if (over > 0.0) {
    // Late touchdown: the foot has not met the ground where expected; keep descending from the
    // planned landing point until it does (or the extension runs out).
    if (over <= dt_s + 1e-12) {
      landing_z_ = ref.p.z();
      landing_xy_ = ref.p.head<2>();
    }
    ref.p.head<2>() = landing_xy_;
    const double speed = landing_speed(in);
    ref.p.z() = landing_z_ - speed * over;
    ref.v = Eigen::Vector3d(0.0, 0.0, -speed);
    ref.a.setZero();
    swing_progress_ = 1.0;
  } else {
    // Swing arc (Eq. 8) on a progress variable that reaches 1 at the (possibly retimed) end.
    const double remaining = std::max(phase_duration_s_ - phase_time_s_, dt_s);
    const double sdot = (1.0 - swing_progress_) / remaining;
    swing_progress_ = std::min(1.0, swing_progress_ + sdot * dt_s);
    const double w = std::numbers::pi;
    const double sn = std::sin(w * swing_progress_);
    const double cs = std::cos(w * swing_progress_);
    const double h = params_.swing_clearance_m;
    ref.p.z() += h * sn * sn * sn;
    ref.v.z() += 3.0 * h * w * sn * sn * cs * sdot;
    ref.a.z() += 3.0 * h * w * w * (2.0 * sn * cs * cs - sn * sn * sn) * sdot * sdot;
    // Landing speed: c(s) = v T (s² − s³) is zero at both ends with ċ(1) = −v (T = the phase).
    const double vt = landing_speed(in) * phase_duration_s_;
    const double s = swing_progress_;
    ref.p.z() += vt * (s * s - s * s * s);
    ref.v.z() += vt * (2.0 * s - 3.0 * s * s) * sdot;
    ref.a.z() += vt * (2.0 - 6.0 * s) * sdot * sdot;
  }
  out.swing_ref = ref;
  const double target_yaw =
      out.mpc_status == FootstepMpcStatus::kOk ? plan_.heading_rad[1] : yaw_of(swing_q0_);
  const OrientationSample foot_ref =
      slerp(swing_q0_, ground_tilt_ * yaw_rotation(target_yaw),
            min_jerk(phase_time_s_ + dt_s, phase_duration_s_));
  const FootMeasurement& f = in.foot[swing];
  out.foot_acc[swing].head<3>() =
      pd_acceleration(ref, f.p, f.v, params_.swing_kp, params_.swing_kd);
  out.foot_acc[swing].tail<3>() =
      pd_angular_acceleration(foot_ref, f.q, f.w, params_.swing_rot_kp, params_.swing_rot_kd);
  out.contact[stance] = true;
  out.contact[swing] = false;
  out.support_weight[stance] = 1.0;
  out.support_weight[swing] = 0.0;
}

void GaitGenerator::adapt_step_timing(const FootstepMpcInput& mi) noexcept {
  // Candidates for the time left: the current one ± k × resolution, within the phase limits and
  // never into the swing freeze. The cost is the MPC objective with that time plus a penalty on
  // the change and on a first step outside the kinematic box.
  const GaitParams& p = params_;
  const double remaining = phase_duration_s_ - phase_time_s_;
  const double dt_nominal = p.mpc.step_duration_s;
  const double lo = std::max(p.min_step_fraction * dt_nominal - phase_time_s_, p.swing_freeze_s + 0.01);
  const double hi = std::min(p.max_step_fraction * dt_nominal - phase_time_s_, mpc_.max_remaining_s());
  if (!(hi >= lo) || remaining < lo) return;
  constexpr double kViolationWeight = 1e4;  // per m²: a step outside the box is never preferred
  // Candidate 0 is the current time left; then the changes in range.
  constexpr int kMaxCandidates = 2 * kMaxStepTimingCandidates + 1;
  std::array<double, kMaxCandidates> times{};
  std::array<double, kMaxCandidates> costs{};
  std::size_t count = 0;
  times[count++] = remaining;
  const int k_max = std::min(p.step_timing_candidates, kMaxStepTimingCandidates);
  for (int k = -k_max; k <= k_max; ++k) {
    const double r = remaining + k * p.step_timing_resolution_s;
    if (k != 0 && r >= lo && r <= hi) times[count++] = r;
  }
  mpc_.timing_costs(mi, {times.data(), count}, kViolationWeight, {costs.data(), count});
  double best = costs[0];
  double best_remaining = remaining;
  for (std::size_t i = 1; i < count; ++i) {
    const double change = times[i] - remaining;
    const double cost = costs[i] + p.step_timing_weight * change * change;
    if (cost < best) {
      best = cost;
      best_remaining = times[i];
    }
  }
  if (best_remaining != remaining) {
    phase_duration_s_ = phase_time_s_ + best_remaining;
    swing_.retime(best_remaining);
    if (!retimed_) ++events_.retimed_phases;
    retimed_ = true;
  }
}

}  // namespace comand::control
