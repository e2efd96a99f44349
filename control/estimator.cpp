#include "control/estimator.hpp"

#include "control/robot_description.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace comand::control {

namespace {

[[nodiscard]] bool finite3(const Vector3& x) noexcept { return x.allFinite(); }

// Rotation vector (body frame) to unit quaternion.
[[nodiscard]] Eigen::Quaterniond quat_exp(const Vector3& w) noexcept {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Quaterniond(1.0, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle));
}

}  // namespace

const char* to_string(EstimatorStatus status) noexcept {
  switch (status) {
    case EstimatorStatus::ok: return "ok";
    case EstimatorStatus::no_contact: return "no_contact";
    case EstimatorStatus::not_reset: return "not_reset";
    case EstimatorStatus::wrong_input_size: return "wrong_input_size";
    case EstimatorStatus::wrong_output_size: return "wrong_output_size";
    case EstimatorStatus::invalid_input: return "invalid_input";
    case EstimatorStatus::kinematics_failed: return "kinematics_failed";
  }
  return "unknown";
}

void validate(const EstimatorParams& params) {
  for (const EstimatorParamInfo& info : kEstimatorParamInfo) {
    const double value = params.*(info.field);
    if (!std::isfinite(value) || value < info.min || value > info.max) {
      std::ostringstream msg;
      msg << "estimator parameter '" << info.name << "': value " << value << " " << info.unit
          << " is outside [" << info.min << ", " << info.max << "] (" << info.doc << ")";
      throw std::invalid_argument(msg.str());
    }
  }
}

EstimatorOutput::EstimatorOutput(const Model& model)
    : q(Eigen::VectorXd::Zero(model.nq())), v(Eigen::VectorXd::Zero(model.nv())) {
  q(6) = 1.0;
}

StateEstimator::StateEstimator(const Model& model, const RobotIndices& indices, const EstimatorParams& params)
    : model_(model),
      params_(params),
      data_(model),
      q_rel_(model.neutral_configuration()),
      v_rel_(Eigen::VectorXd::Zero(model.nv())),
      qd_filtered_(Eigen::VectorXd::Zero(model.num_joints())),
      q_filtered_(Eigen::VectorXd::Zero(model.num_joints())) {
  validate(params);
  const auto check_frame = [&](int frame, const char* what) {
    if (frame < 0 || frame >= model.num_frames()) {
      std::ostringstream msg;
      msg << "estimator: " << what << " frame index " << frame << " is not a frame of model '" << model.name()
          << "' (" << model.num_frames() << " frames)";
      throw std::invalid_argument(msg.str());
    }
  };
  check_frame(indices.imu_frame, "IMU");
  check_frame(indices.sole_frames[kLeft], "left sole");
  check_frame(indices.sole_frames[kRight], "right sole");
  const FrameInfo& imu = model.frame(indices.imu_frame);
  // The IMU may sit on any body but a leg (e.g. on the torso behind waist joints): its pose and
  // rate relative to the base come from the measured joints in every update.
  for (int b = imu.body; b != 0; b = model.parent(b)) {
    for (const auto& leg : indices.leg_joints) {
      if (std::find(leg.begin(), leg.end(), b - 1) != leg.end()) {
        throw std::invalid_argument("estimator: IMU frame '" + imu.name + "' moves with leg joint '" +
                                    model.joint(b - 1).name + "'; mount it on the base link '" + model.body_link(0) +
                                    "' or on the upper body");
      }
    }
  }
  imu_frame_ = indices.imu_frame;
  imu_on_base_ = imu.body == 0;
  sole_frame_ = indices.sole_frames;
  base_R_imu_ = imu.placement.rotation;
  base_p_imu_ = imu.placement.translation;
  q_rel_.head<7>() << 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0;
}

void StateEstimator::set_params(const EstimatorParams& params) {
  validate(params);
  params_ = params;
}

EstimatorStatus StateEstimator::reset(const Eigen::Ref<const Eigen::VectorXd>& q_guess,
                                      std::array<bool, 2> contact) noexcept {
  if (q_guess.size() != model_.nq()) return EstimatorStatus::wrong_input_size;
  if (!q_guess.allFinite()) return EstimatorStatus::invalid_input;
  const DynamicsStatus fk = forward_kinematics(model_, data_, q_guess);
  if (fk == DynamicsStatus::invalid_quaternion) return EstimatorStatus::invalid_input;
  if (fk != DynamicsStatus::ok) return EstimatorStatus::kinematics_failed;
  for (int foot = 0; foot < 2; ++foot) {
    anchor_[static_cast<std::size_t>(foot)] = data_.frame_placement(sole_frame_[static_cast<std::size_t>(foot)]).translation;
  }
  position_ = q_guess.head<3>();
  velocity_.setZero();
  foot_estimate_ = {position_, position_};  // the anchors are consistent with the guess
  base_orientation_ = Eigen::Quaterniond(q_guess(6), q_guess(3), q_guess(4), q_guess(5)).normalized();
  contact_prev_ = contact;
  kf_x_.head<3>() = position_;
  kf_x_.tail<3>().setZero();
  kf_p_.setZero();
  kf_p_.topLeftCorner<3, 3>().diagonal().setConstant(params_.kf_initial_position_std_m * params_.kf_initial_position_std_m);
  kf_p_.bottomRightCorner<3, 3>().diagonal().setConstant(params_.kf_initial_velocity_std_m_s *
                                                        params_.kf_initial_velocity_std_m_s);
  reset_done_ = true;
  first_sample_ = true;
  return EstimatorStatus::ok;
}

bool StateEstimator::input_valid(const EstimatorInput& in) const noexcept {
  if (!std::isfinite(in.dt_s) || in.dt_s <= 0.0) return false;
  for (std::size_t j = 0; j < in.joint_position_rad.size(); ++j) {
    if (!std::isfinite(in.joint_position_rad[j]) || !std::isfinite(in.joint_velocity_rad_s[j])) return false;
  }
  if (!in.imu_orientation.coeffs().allFinite()) return false;
  if (std::abs(in.imu_orientation.norm() - 1.0) > params_.max_imu_quaternion_norm_error ||
      in.imu_orientation.norm() < 1e-6) {
    return false;
  }
  if (!finite3(in.imu_angular_velocity_rad_s) || !finite3(in.imu_linear_acceleration_m_s2)) return false;
  for (const double w : in.contact_weight) {
    if (!std::isfinite(w) || w < 0.0) return false;
  }
  for (const Eigen::Vector2d& c : in.contact_point) {
    if (!c.allFinite() || c.norm() > 1.0) return false;  // a contact point on the sole, not metres away
  }
  return true;
}

EstimatorStatus StateEstimator::update(const EstimatorInput& in, EstimatorOutput& out) noexcept {
  const auto n = static_cast<std::size_t>(model_.num_joints());
  const auto reject = [&](EstimatorStatus s) {
    ++rejected_;
    return s;
  };
  if (!reset_done_) return reject(EstimatorStatus::not_reset);
  if (in.joint_position_rad.size() != n || in.joint_velocity_rad_s.size() != n) {
    return reject(EstimatorStatus::wrong_input_size);
  }
  if (out.q.size() != model_.nq() || out.v.size() != model_.nv()) return reject(EstimatorStatus::wrong_output_size);
  if (!input_valid(in)) return reject(EstimatorStatus::invalid_input);
  const double dt = in.dt_s;

  // Kinematics of the measured joints relative to the base (base at the origin, zero base twist).
  const Eigen::Map<const Eigen::VectorXd> qj(in.joint_position_rad.data(), static_cast<Eigen::Index>(n));
  const Eigen::Map<const Eigen::VectorXd> qdj(in.joint_velocity_rad_s.data(), static_cast<Eigen::Index>(n));
  Eigen::VectorXd& qd = qd_filtered_;
  // Keep the previous filter state until the sample is accepted by the model.
  if (params_.joint_velocity_cutoff_hz > 0.0 && !first_sample_) {
    const double tau = 1.0 / (2.0 * std::numbers::pi * params_.joint_velocity_cutoff_hz);
    const double alpha = dt / (tau + dt);
    v_rel_.tail(static_cast<Eigen::Index>(n)) = qd + alpha * (qdj - qd);
  } else {
    v_rel_.tail(static_cast<Eigen::Index>(n)) = qdj;
  }
  if (params_.joint_position_time_constant_s > 0.0 && !first_sample_) {
    // Predict with the joint rates (trapezoid of the previous and the current rate), correct
    // towards the encoders.
    const double alpha = dt / (params_.joint_position_time_constant_s + dt);
    for (Eigen::Index j = 0; j < static_cast<Eigen::Index>(n); ++j) {
      const double predicted =
          q_filtered_(j) + 0.5 * dt * (qd_filtered_(j) + v_rel_(model_.nv() - static_cast<Eigen::Index>(n) + j));
      q_rel_(model_.nq() - static_cast<Eigen::Index>(n) + j) = predicted + alpha * (qj(j) - predicted);
    }
  } else {
    q_rel_.tail(static_cast<Eigen::Index>(n)) = qj;
  }
  // Mimic joints have no sensor of their own: they follow their leaders (q_m = k q_l + b).
  model_.apply_mimic(q_rel_.tail(static_cast<Eigen::Index>(n)), v_rel_.tail(static_cast<Eigen::Index>(n)));
  if (forward_kinematics(model_, data_, q_rel_, v_rel_) != DynamicsStatus::ok ||
      center_of_mass(model_, data_) != DynamicsStatus::ok) {
    return reject(EstimatorStatus::kinematics_failed);
  }
  std::array<Vector3, 2> r{};       // sole origin relative to the base, base axes
  std::array<Vector3, 2> r_dot{};   // its rate from the joints, base axes
  std::array<Matrix3, 2> r_rot{};   // sole orientation in the base frame
  std::array<Vector3, 2> r_c{};     // contact point relative to the base, base axes
  std::array<Vector3, 2> r_c_dot{}; // its rate from the joints, base axes
  for (std::size_t f = 0; f < 2; ++f) {
    Vector6 vel;
    if (frame_velocity(model_, data_, sole_frame_[f], ReferenceFrame::local_world_aligned, vel) != DynamicsStatus::ok) {
      return reject(EstimatorStatus::kinematics_failed);
    }
    const Se3& m = data_.frame_placement(sole_frame_[f]);
    r[f] = m.translation;
    r_rot[f] = m.rotation;
    r_dot[f] = vel.head<3>();
    const Vector3 offset = m.rotation * Vector3(in.contact_point[f].x(), in.contact_point[f].y(), 0.0);
    r_c[f] = r[f] + offset;
    r_c_dot[f] = r_dot[f] + vel.tail<3>().cross(offset);
  }
  // IMU off the base (torso): its placement and its angular velocity relative to the base from
  // the measured joints (base at the origin, so world axes are base axes here).
  Vector3 omega_rel = Vector3::Zero();  // IMU body rate relative to the base, base axes
  Vector3 imu_rel_velocity = Vector3::Zero();  // IMU origin's velocity relative to the base, base axes
  if (!imu_on_base_) {
    Vector6 vel;
    if (frame_velocity(model_, data_, imu_frame_, ReferenceFrame::local_world_aligned, vel) != DynamicsStatus::ok) {
      return reject(EstimatorStatus::kinematics_failed);
    }
    base_R_imu_ = data_.frame_placement(imu_frame_).rotation;
    base_p_imu_ = data_.frame_placement(imu_frame_).translation;
    omega_rel = vel.tail<3>();
    imu_rel_velocity = vel.head<3>();
  }
  qd = v_rel_.tail(static_cast<Eigen::Index>(n));
  q_filtered_ = q_rel_.tail(static_cast<Eigen::Index>(n));

  // Orientation: world_R_base = world_R_imu · imu_R_base; gyro rotated into the base frame.
  const Eigen::Quaterniond q_imu = in.imu_orientation.normalized();
  const Eigen::Quaterniond q_meas(q_imu.toRotationMatrix() * base_R_imu_.transpose());
  const Vector3 omega = base_R_imu_ * in.imu_angular_velocity_rad_s - omega_rel;  // base frame
  if (params_.orientation_time_constant_s > 0.0 && !first_sample_) {
    // Trapezoidal gyro integration (body frame), then a first-order pull towards the IMU.
    Eigen::Quaterniond predicted = base_orientation_ * quat_exp(0.5 * (omega + omega_prev_) * dt);
    if (predicted.dot(q_meas) < 0.0) predicted.coeffs() = -predicted.coeffs();
    const double alpha = dt / (params_.orientation_time_constant_s + dt);
    base_orientation_ = predicted.slerp(alpha, q_meas).normalized();
  } else {
    // Keep the output quaternion in one hemisphere from sample to sample (q and −q are the same).
    base_orientation_ = (!first_sample_ && base_orientation_.dot(q_meas) < 0.0)
                            ? Eigen::Quaterniond(-q_meas.w(), -q_meas.x(), -q_meas.y(), -q_meas.z())
                            : q_meas;
  }
  omega_prev_ = omega;
  const Matrix3 R = base_orientation_.toRotationMatrix();
  const Vector3 omega_world = R * omega;

  // Contact bookkeeping. Weights are only used among feet in contact.
  const std::array<bool, 2> c = in.contact;
  std::array<double, 2> w{c[0] ? in.contact_weight[0] : 0.0, c[1] ? in.contact_weight[1] : 0.0};
  if (c[0] && c[1] && w[0] + w[1] <= 0.0) w = {0.5, 0.5};
  if (c[0] != c[1]) w = {c[0] ? 1.0 : 0.0, c[1] ? 1.0 : 0.0};
  const double w_sum = w[0] + w[1];
  const bool any_contact = c[0] || c[1];

  // Velocity measurement from every foot in contact (the no-slip constraint needs no anchor).
  Vector3 v_odo = Vector3::Zero();
  if (any_contact) {
    for (std::size_t f = 0; f < 2; ++f) {
      if (c[f]) v_odo += (w[f] / w_sum) * (-(R * (omega.cross(r_c[f]) + r_c_dot[f])));
    }
  }

  // Position measurement from the feet held in contact since the previous sample. When a foot
  // lifts, the remaining foot is re-anchored by its offset from the previous estimate, so the mean
  // does not jump to the remaining foot's own estimate.
  const std::array<bool, 2> held{c[0] && contact_prev_[0], c[1] && contact_prev_[1]};
  const bool lifted = (contact_prev_[0] && !c[0]) || (contact_prev_[1] && !c[1]);
  const bool have_position = held[0] || held[1];
  std::array<Vector3, 2> anchor = anchor_;
  Vector3 p_odo = Vector3::Zero();
  if (have_position) {
    std::array<double, 2> wh{held[0] ? w[0] : 0.0, held[1] ? w[1] : 0.0};
    if (wh[0] + wh[1] <= 0.0) wh = {held[0] ? 1.0 : 0.0, held[1] ? 1.0 : 0.0};
    const double sum = wh[0] + wh[1];
    for (std::size_t f = 0; f < 2; ++f) {
      if (!held[f]) continue;
      if (lifted) anchor[f] -= foot_estimate_[f] - position_;
      // The foot turns about its contact point: the latched sole origin rolls with it
      // (P_o ← P_o + (R_f,prev − R_f) c; telescopes, so orientation noise does not accumulate).
      const Vector3 c_local(in.contact_point[f].x(), in.contact_point[f].y(), 0.0);
      anchor[f] += (foot_rotation_prev_[f] - R * r_rot[f]) * c_local;
      p_odo += (wh[f] / sum) * (anchor[f] - R * r[f]);
    }
  }

  Vector3 position;
  Vector3 velocity;
  if (params_.use_kalman) {
    // Predict with the IMU: world acceleration of the IMU origin, moved to the base origin. The
    // IMU point moves at v_imu = v_base + u with u = ω × R r_imu + R ṙ_imu (lever arm, and the
    // motion of an upper-body IMU relative to the base); u's rate is taken as its difference over
    // the sample, so the velocity it removes telescopes to exactly u_k − u_0. (Only the
    // centripetal ω × (ω × r) was removed before: the tangential ω̇ × r of an impact — the pelvis
    // gyro jumps by ~1 rad/s in a few ms when a foot lands hard — then stayed in the velocity as
    // a Δω × r error of several cm/s.)
    const Matrix3 R_imu = R * base_R_imu_;
    const Vector3 lever = R * base_p_imu_;
    const Vector3 a_imu = R_imu * in.imu_linear_acceleration_m_s2 + model_.gravity();
    const Vector3 u = omega_world.cross(lever) + R * imu_rel_velocity;
    const Vector3 a_base = a_imu - (u - imu_lever_velocity_prev_) / dt;  // not used on the first sample
    imu_lever_velocity_prev_ = u;
    if (first_sample_) {
      // The reset guess only placed the anchors: start the filter on the first odometry sample.
      if (have_position) kf_x_.head<3>() = p_odo;
      if (any_contact) kf_x_.tail<3>() = v_odo;
    } else {
      kf_x_.head<3>() += dt * kf_x_.tail<3>() + 0.5 * dt * dt * a_base;
      kf_x_.tail<3>() += dt * a_base;
      Matrix6d F = Matrix6d::Identity();
      F.topRightCorner<3, 3>().diagonal().setConstant(dt);
      const double s2 = params_.kf_accel_noise_m_s2 * params_.kf_accel_noise_m_s2;
      Matrix6d Q = Matrix6d::Zero();
      Q.topLeftCorner<3, 3>().diagonal().setConstant(s2 * dt * dt * dt * dt / 4.0);
      Q.topRightCorner<3, 3>().diagonal().setConstant(s2 * dt * dt * dt / 2.0);
      Q.bottomLeftCorner<3, 3>().diagonal().setConstant(s2 * dt * dt * dt / 2.0);
      Q.bottomRightCorner<3, 3>().diagonal().setConstant(s2 * dt * dt);
      const auto& clipped = in.imu_acceleration_saturated;
      const bool any_clipped = clipped[0] || clipped[1] || clipped[2];
      if (any_clipped) ++saturated_;
      const double extra = params_.kf_saturation_noise_m_s2 * params_.kf_saturation_noise_m_s2 - s2;
      if (any_clipped && extra > 0.0) {
        // The clipped axes (IMU frame) carry the larger noise; rotated into the world axes.
        Vector3 d = Vector3::Zero();
        for (int k = 0; k < 3; ++k) {
          if (clipped[static_cast<std::size_t>(k)]) d(k) = extra;
        }
        const Matrix3 qa = R_imu * d.asDiagonal() * R_imu.transpose();
        Q.topLeftCorner<3, 3>() += qa * (dt * dt * dt * dt / 4.0);
        Q.topRightCorner<3, 3>() += qa * (dt * dt * dt / 2.0);
        Q.bottomLeftCorner<3, 3>() += qa * (dt * dt * dt / 2.0);
        Q.bottomRightCorner<3, 3>() += qa * (dt * dt);
      }
      kf_p_ = F * kf_p_ * F.transpose() + Q;
    }
    double rp = params_.kf_position_noise_m * params_.kf_position_noise_m;
    double rv = params_.kf_velocity_noise_m_s * params_.kf_velocity_noise_m_s;
    if (any_contact && params_.kf_innovation_gate > 0.0 && !first_sample_) {
      // Mahalanobis distance of the velocity innovation against its predicted spread; beyond the
      // gate both odometry noises are scaled by d / gate (Huber weight).
      Eigen::Matrix3d S = kf_p_.bottomRightCorner<3, 3>();
      S.diagonal().array() += rv;
      const Vector3 nu = v_odo - kf_x_.tail<3>();
      const double d2 = nu.dot(S.inverse() * nu);
      const double gate = params_.kf_innovation_gate;
      if (d2 > gate * gate) {
        const double scale = std::sqrt(d2) / gate;
        rp *= scale;
        rv *= scale;
        ++gated_;
      }
    }
    if (have_position) {
      Vector6d z;
      z << p_odo, v_odo;
      Matrix6d S = kf_p_;
      S.topLeftCorner<3, 3>().diagonal().array() += rp;
      S.bottomRightCorner<3, 3>().diagonal().array() += rv;
      const Matrix6d K = kf_p_ * S.inverse();  // fixed-size inverse: no allocation
      kf_x_ += K * (z - kf_x_);
      kf_p_ = (Matrix6d::Identity() - K) * kf_p_;
    } else if (any_contact) {
      // Velocity only: H = [0 I].
      Eigen::Matrix3d S = kf_p_.bottomRightCorner<3, 3>();
      S.diagonal().array() += rv;
      const Eigen::Matrix<double, 6, 3> K = kf_p_.rightCols<3>() * S.inverse();
      kf_x_ += K * (v_odo - kf_x_.tail<3>());
      Eigen::Matrix<double, 3, 6> H = Eigen::Matrix<double, 3, 6>::Zero();
      H.rightCols<3>().setIdentity();
      kf_p_ = (Matrix6d::Identity() - K * H) * kf_p_;
    }
    kf_p_ = 0.5 * (kf_p_ + kf_p_.transpose()).eval();
    position = kf_x_.head<3>();
    velocity = kf_x_.tail<3>();
  } else {
    velocity = any_contact ? v_odo : velocity_;
    position = have_position ? p_odo : Vector3(position_ + dt * velocity_);
    kf_x_ << position, velocity;
  }

  // Feet that touched down are anchored at the estimate (no jump); held feet keep their anchor.
  for (std::size_t f = 0; f < 2; ++f) {
    if (c[f] && !contact_prev_[f]) anchor[f] = position + R * r[f];
    foot_estimate_[f] = anchor[f] - R * r[f];
    foot_rotation_prev_[f] = R * r_rot[f];
  }
  anchor_ = anchor;
  contact_prev_ = c;
  position_ = position;
  velocity_ = velocity;
  first_sample_ = false;

  // Outputs.
  out.q.head<3>() = position;
  out.q.segment<4>(3) = base_orientation_.coeffs();
  out.q.tail(static_cast<Eigen::Index>(n)) = q_filtered_;
  out.v.head<3>() = R.transpose() * velocity;
  out.v.segment<3>(3) = omega;
  out.v.tail(static_cast<Eigen::Index>(n)) = qd;
  const Vector3 com_rel = data_.com();
  out.com = position + R * com_rel;
  out.com_velocity = velocity + R * (omega.cross(com_rel) + data_.com_velocity());
  out.base_velocity_world = velocity;
  for (std::size_t f = 0; f < 2; ++f) {
    out.sole[f].rotation = R * r_rot[f];
    out.sole[f].translation = position + R * r[f];
    out.sole_anchor[f] = anchor[f];
  }
  out.contact = c;
  out.status = any_contact ? EstimatorStatus::ok : EstimatorStatus::no_contact;
  if (!any_contact) ++no_contact_;
  out.healthy = any_contact;
  return out.status;
}

}  // namespace comand::control
