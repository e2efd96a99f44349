#include "control/controller.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include <Eigen/SVD>

namespace comand::control {
namespace {

using Clock = std::chrono::steady_clock;

double micros(Clock::time_point a, Clock::time_point b) noexcept {
  return std::chrono::duration<double, std::micro>(b - a).count();
}

}  // namespace

const char* to_string(ControllerStatus status) noexcept {
  switch (status) {
    case ControllerStatus::kOk:
      return "ok";
    case ControllerStatus::kNotReset:
      return "not_reset";
    case ControllerStatus::kEstimatorFailed:
      return "estimator_failed";
    case ControllerStatus::kWbcFailed:
      return "wbc_failed";
  }
  return "unknown";
}

std::array<Eigen::Vector3d, 2> free_roll_axes(const Robot& robot) {
  std::array<Eigen::Vector3d, 2> axes{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  const Model& m = robot.model;
  Data data(m);
  if (forward_kinematics(m, data, robot.indices.nominal_q) != DynamicsStatus::ok) return axes;
  for (std::size_t f = 0; f < 2; ++f) {
    const int frame = robot.indices.sole_frames[f];
    Matrix6X jac(6, m.nv());
    if (frame_jacobian(m, data, frame, ReferenceFrame::local_world_aligned, jac) != DynamicsStatus::ok) continue;
    Eigen::MatrixXd leg(6, 0);
    for (const int j : robot.indices.leg_joints[f]) {
      if (m.joint(j).is_mimic()) continue;
      Eigen::VectorXd col = jac.col(6 + j);
      for (const int k : robot.indices.leg_joints[f])
        if (m.joint(k).mimic_leader == j) col += m.joint(k).mimic_multiplier * jac.col(6 + k);
      leg.conservativeResize(6, leg.cols() + 1);
      leg.col(leg.cols() - 1) = col;
    }
    if (leg.cols() >= 6) continue;
    const Eigen::JacobiSVD<Eigen::MatrixXd> svd(leg, Eigen::ComputeFullU);
    for (int k = static_cast<int>(leg.cols()); k < 6; ++k) {
      const Eigen::Vector3d w = svd.matrixU().col(k).tail<3>();
      if (w.norm() < 1e-6 || std::abs(w.normalized().z()) > std::cos(20.0 * std::numbers::pi / 180.0)) continue;
      const Eigen::Vector3d a = w.normalized() * (w.normalized().x() < 0.0 ? -1.0 : 1.0);
      axes[f] = data.frame_placement(frame).rotation.transpose() * a;  // sole frame
      break;
    }
  }
  return axes;
}

WbcStructure wbc_structure(const Robot& robot) {
  WbcStructure s;
  for (const auto& leg : robot.indices.leg_joints)
    s.leg_joints.insert(s.leg_joints.end(), leg.begin(), leg.end());
  s.upper_joints = robot.indices.upper_body_joints;
  s.sole_frame = robot.indices.sole_frames;
  for (std::size_t f = 0; f < 2; ++f) {
    const SoleRectangle& r = robot.description.soles[f];
    s.sole_center[f] = Eigen::Vector2d(0.5 * (r.x_min_m + r.x_max_m), 0.5 * (r.y_min_m + r.y_max_m));
    s.sole_half_size[f] = Eigen::Vector2d(0.5 * (r.x_max_m - r.x_min_m), 0.5 * (r.y_max_m - r.y_min_m));
  }
  s.free_roll_axis = free_roll_axes(robot);
  return s;
}

void Controller::validate_delay(const ControllerConfig& config) {
  const double max_delay = (kMaxDelayCycles - 1) * config.period_s;
  if (!(std::isfinite(config.delay_compensation_s) && config.delay_compensation_s >= 0.0 &&
        config.delay_compensation_s <= max_delay + 1e-12)) {
    throw std::invalid_argument("controller parameter 'delay_compensation_s' = " +
                                std::to_string(config.delay_compensation_s) + ": expected in [0, " +
                                std::to_string(max_delay) + "] s");
  }
}

int Controller::delay_cycles() const noexcept {
  const int d = static_cast<int>(std::lround(config_.delay_compensation_s / config_.period_s));
  return std::clamp(d, 0, kMaxDelayCycles - 1);
}

GaitParams Controller::gait_params(const Robot& robot, const ControllerConfig& config,
                                   const GainScaling& scale) {
  GaitParams p = config.gait;
  if (config.gains_from_model) scale_gains(scale, p);
  if (!(std::isfinite(config.com_height_offset_m) && config.com_height_offset_m >= -0.2 &&
        config.com_height_offset_m <= 0.05)) {
    throw std::invalid_argument("controller parameter 'com_height_offset_m' = " +
                                std::to_string(config.com_height_offset_m) +
                                ": expected in [-0.2, 0.05] m");
  }
  if (config.com_height_from_model) {
    Data data(robot.model);
    if (forward_kinematics(robot.model, data, robot.indices.nominal_q) != DynamicsStatus::ok ||
        center_of_mass(robot.model, data) != DynamicsStatus::ok) {
      throw std::invalid_argument(
          "controller: the nominal posture of robot.yaml is not a valid configuration");
    }
    const double sole_z =
        0.5 * (data.frame_placement(robot.indices.sole_frames[0]).translation.z() +
               data.frame_placement(robot.indices.sole_frames[1]).translation.z());
    p.mpc.com_height_m = data.com().z() - sole_z + config.com_height_offset_m;
  }
  if (config.step_geometry_from_model) {
    const StepGeometry g = step_geometry(robot);
    p.mpc.half_step_width_m = g.half_step_width_m;
    p.mpc.min_step_width_m = g.min_step_width_m;
    p.mpc.max_step_length_m = g.max_step_length_m;
    p.mpc.max_step_width_m = g.max_step_width_m;
  }
  return p;
}

WbcParams Controller::wbc_params(const ControllerConfig& config) const noexcept {
  WbcParams p = config.wbc;
  if (config.gains_from_model) scale_gains(scale_, p);
  return p;
}

ContactEstimatorParams Controller::contact_params(const ControllerConfig& config) const noexcept {
  ContactEstimatorParams p = config.contact;
  if (config.gains_from_model) scale_gains(scale_, p);
  return p;
}

namespace {
// Forward kinematics of robot.yaml's nominal posture with the base at the origin.
void nominal_kinematics(const Robot& robot, Data& data) {
  Eigen::VectorXd q = robot.indices.nominal_q;
  q.head<7>() << 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0;
  if (forward_kinematics(robot.model, data, q) != DynamicsStatus::ok) {
    throw std::invalid_argument("controller: the nominal posture of robot.yaml is not a valid configuration");
  }
}
}  // namespace

StepGeometry step_geometry(const Robot& robot) {
  Data data(robot.model);
  nominal_kinematics(robot, data);
  StepGeometry g;
  double sole_half_width = 0.0;
  double sole_width_sum = 0.0;
  std::array<double, 2> centre_y{};
  for (std::size_t f = 0; f < 2; ++f) {
    const SoleRectangle& r = robot.description.soles[f];
    const Se3& sole = data.frame_placement(robot.indices.sole_frames[f]);
    centre_y[f] = (sole.translation + sole.rotation * Vector3(0.5 * (r.x_min_m + r.x_max_m),
                                                              0.5 * (r.y_min_m + r.y_max_m), 0.0)).y();
    sole_half_width = std::max(sole_half_width, 0.5 * (r.y_max_m - r.y_min_m));
    sole_width_sum += r.y_max_m - r.y_min_m;
  }
  g.half_step_width_m = 0.5 * std::abs(centre_y[0] - centre_y[1]);
  // Feet under the hips at the nominal posture, but the soles' inner edges kept kSoleGap apart.
  g.half_step_width_m = std::max(g.half_step_width_m, sole_half_width + 0.5 * StepGeometry::kSoleGap_m);
  g.min_step_width_m = 0.5 * sole_width_sum + StepGeometry::kCrossingClearance_m;
  // Leg length: height of the first leg joint above the sole, straight legs (all joints at zero).
  const Eigen::VectorXd zero = robot.model.neutral_configuration();
  if (forward_kinematics(robot.model, data, zero) != DynamicsStatus::ok) {
    throw std::logic_error("forward_kinematics failed on the neutral configuration");
  }
  double leg = 0.0;
  for (std::size_t f = 0; f < 2; ++f) {
    const Vector3 hip = data.body_placement(robot.indices.leg_joints[f].front() + 1).translation;
    const Vector3 sole = data.frame_placement(robot.indices.sole_frames[f]).translation;
    leg += 0.5 * (hip.z() - sole.z());
  }
  g.leg_length_m = leg;
  g.max_step_length_m = StepGeometry::kStepLengthPerLeg * leg;
  g.max_step_width_m = 2.0 * g.half_step_width_m + StepGeometry::kStepOutwardPerLeg * leg;
  return g;
}

TurnAuthority turn_authority(const Robot& robot) {
  Data data(robot.model);
  nominal_kinematics(robot, data);
  TurnAuthority t;
  Matrix6X jac(6, robot.model.nv());
  static constexpr std::array<const char*, 2> kSide{"left", "right"};
  std::string legs;
  for (std::size_t f = 0; f < 2; ++f) {
    if (frame_jacobian(robot.model, data, robot.indices.sole_frames[f], ReferenceFrame::local_world_aligned, jac) !=
        DynamicsStatus::ok) {
      throw std::logic_error("frame_jacobian failed at the nominal posture");
    }
    for (int j : robot.indices.leg_joints[f]) t.per_leg[f] = std::max(t.per_leg[f], std::abs(jac(5, 6 + j)));
    if (t.per_leg[f] < TurnAuthority::kMinTurnAuthority) {
      std::string joints;
      for (int j : robot.indices.leg_joints[f]) joints += (joints.empty() ? "" : ", ") + robot.model.joint(j).name;
      legs += std::string(legs.empty() ? "" : "; ") + "the " + kSide[f] + " leg (" + joints + ") turns its sole about the vertical by at most " +
              std::to_string(t.per_leg[f]) + " rad/s per rad/s of a joint";
    }
  }
  t.can_turn = legs.empty();
  if (!t.can_turn) {
    t.reason = "robot '" + robot.description.name + "' cannot turn on its feet: " + legs +
               " at the nominal posture (no hip yaw joint); only a yaw rate of 0 is accepted";
  }
  return t;
}

Controller::Controller(const Robot& robot, const ControllerConfig& config)
    : robot_(robot),
      wbc_structure_([&] {
        WbcStructure s = wbc_structure(robot);
        s.period_s = config.period_s;
        return s;
      }()),
      config_(config),
      turn_(turn_authority(robot)),
      scale_(control::gain_scaling(robot)),
      estimator_(robot.model, robot.indices, config.estimator),
      gait_(gait_params(robot, config, scale_)),
      wbc_(robot.model, wbc_structure_, wbc_params(config)),
      estimate_(robot.model),
      contact_est_(robot.model.nv(), contact_params(config)),
      torque_history_(Eigen::MatrixXd::Zero(robot.model.num_joints(), kMaxDelayCycles)),
      qdd_history_(Eigen::MatrixXd::Zero(robot.model.nv(), kMaxDelayCycles)),
      q_pred_(robot.indices.nominal_q),
      v_pred_(Eigen::VectorXd::Zero(robot.model.nv())),
      applied_torque_(Eigen::VectorXd::Zero(robot.model.num_joints())),
      passive_scratch_(Eigen::VectorXd::Zero(robot.model.num_joints())),
      held_response_(robot.model.nv()),
      held_dtau_(Eigen::VectorXd::Zero(robot.model.num_joints())),
      held_force_(Eigen::VectorXd::Zero(robot.model.nv())),
      held_dqdd_(Eigen::VectorXd::Zero(robot.model.nv())) {
  if (!(config.period_s > 0.0 && config.period_s <= 0.1)) {
    throw std::invalid_argument("controller parameter 'period_s' = " +
                                std::to_string(config.period_s) + ": expected in (0, 0.1] s");
  }
  validate_delay(config);
  contact_est_.set_mimic_joints(robot.model);
  for (int j : robot.indices.upper_body_joints)
    upper_posture_.push_back(robot.indices.nominal_q(7 + j));
}

void Controller::set_params(const ControllerConfig& config) {
  if (config.period_s != config_.period_s) {
    throw std::invalid_argument("controller parameter 'period_s' cannot change at run time");
  }
  // Validate everything before changing anything.
  const WbcParams wbc = wbc_params(config);
  const ContactEstimatorParams contact = contact_params(config);
  validate(config.estimator);
  validate(contact);
  validate_delay(config);
  const GaitParams gait = gait_params(robot_, config, scale_);
  validate(gait);
  validate(wbc);
  wbc_.set_params(wbc);
  estimator_.set_params(config.estimator);
  contact_est_.set_params(contact);
  gait_.set_params(gait);
  config_ = config;
}

namespace {
bool same_mpc(const FootstepMpcParams& a, const FootstepMpcParams& b) noexcept {
  return a.com_height_m == b.com_height_m && a.gravity_mps2 == b.gravity_mps2 &&
         a.step_duration_s == b.step_duration_s && a.half_step_width_m == b.half_step_width_m &&
         a.horizon == b.horizon && a.weight_com_midpoint == b.weight_com_midpoint &&
         a.weight_com_velocity == b.weight_com_velocity && a.weight_footstep == b.weight_footstep &&
         a.weight_footstep_delta == b.weight_footstep_delta &&
         a.friction_constraint == b.friction_constraint && a.friction_mu == b.friction_mu &&
         a.friction_at_touchdown == b.friction_at_touchdown &&
         a.crossing_constraint == b.crossing_constraint && a.min_step_width_m == b.min_step_width_m &&
         a.reach_constraint == b.reach_constraint && a.max_step_length_m == b.max_step_length_m &&
         a.max_step_width_m == b.max_step_width_m;
}
}  // namespace

bool Controller::is_live_change(const ControllerConfig& from, const ControllerConfig& to) noexcept {
  return to.period_s == from.period_s && to.com_height_from_model == from.com_height_from_model &&
         to.step_geometry_from_model == from.step_geometry_from_model &&
         to.gains_from_model == from.gains_from_model &&
         to.com_height_offset_m == from.com_height_offset_m &&
         same_mpc(to.gait.mpc, from.gait.mpc);
}

bool Controller::set_live_params(const ControllerConfig& config) noexcept {
  if (!is_live_change(config_, config)) return false;
  // Validated by the caller: these setters copy and do not throw or allocate for valid values.
  try {
    wbc_.set_params(wbc_params(config));
    estimator_.set_params(config.estimator);
    contact_est_.set_params(contact_params(config));
    GaitParams gait = config.gait;
    if (config.gains_from_model) scale_gains(scale_, gait);
    gait_.set_params_keep_mpc(gait);
  } catch (...) {
    return false;
  }
  config_ = config;
  return true;
}

EstimatorStatus Controller::estimate(const ControllerInput& in) noexcept {
  EstimatorInput ei;
  ei.dt_s = config_.period_s;
  ei.joint_position_rad = in.joint_position_rad;
  ei.joint_velocity_rad_s = in.joint_velocity_rad_s;
  ei.imu_orientation = in.imu_orientation;
  ei.imu_angular_velocity_rad_s = in.imu_angular_velocity_rad_s;
  ei.imu_linear_acceleration_m_s2 = in.imu_linear_acceleration_m_s2;
  ei.imu_acceleration_saturated = in.imu_acceleration_saturated;
  // The sensors are delay_compensation_s old: give the estimator the contact schedule of then.
  const DelayedCycle& then =
      history_[static_cast<std::size_t>((history_head_ - delay_cycles() + kMaxDelayCycles) % kMaxDelayCycles)];
  ei.contact = then.contact;
  ei.contact_weight = then.weight;
  if (config_.load_weighted_odometry && contact_est_.ready()) {
    // Feet that carry load (contact estimator of the previous cycle, the same sensor age): a
    // landing foot still in the air is not a no-slip contact yet, a lifted foot still carrying
    // the robot is one still; velocities weighted by the normal forces.
    const double level = contact_est_.params().liftoff_fraction * contact_est_.params().touchdown_force_n;
    std::array<bool, 2> c{false, false};
    std::array<double, 2> w{0.0, 0.0};
    for (std::size_t f = 0; f < 2; ++f) {
      const double fz = contact_est_.normal_force(static_cast<int>(f));
      c[f] = (then.contact[f] || odometry_contact_[f]) && fz > level;
      w[f] = c[f] ? fz : 0.0;
    }
    if (c[0] || c[1]) {
      ei.contact = c;
      ei.contact_weight = w;
    }
  }
  odometry_contact_ = ei.contact;
  if (config_.contact_point_odometry) ei.contact_point = then.contact_point;
  return estimator_.update(ei, estimate_);
}

ControllerStatus Controller::reset(const ControllerInput& in) noexcept {
  reset_done_ = false;
  const int nj = robot_.model.num_joints();
  if (static_cast<int>(in.joint_position_rad.size()) != nj)
    return ControllerStatus::kEstimatorFailed;
  // Start from the nominal base pose with the measured joints; the IMU fixes the orientation and
  // leg odometry the position from the first update on.
  Eigen::VectorXd& q = estimate_.q;  // sized for the model; used as scratch here
  q = robot_.indices.nominal_q;
  for (int j = 0; j < nj; ++j) q(7 + j) = in.joint_position_rad[static_cast<std::size_t>(j)];
  if (!robot_.model.mimic_joints().empty()) {
    Eigen::VectorXd& v = estimate_.v;  // scratch as q
    v.setZero();
    robot_.model.apply_mimic(q.tail(nj), v.tail(nj));
  }
  contact_ = {true, true};
  odometry_contact_ = {true, true};
  contact_weight_ = {0.5, 0.5};
  contact_point_ = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  history_.fill(DelayedCycle{});
  torque_history_.setZero();
  qdd_history_.setZero();
  history_head_ = 0;
  if (estimator_.reset(q, contact_) != EstimatorStatus::ok)
    return ControllerStatus::kEstimatorFailed;
  const EstimatorStatus es = estimate(in);
  if (es != EstimatorStatus::ok) return ControllerStatus::kEstimatorFailed;
  q_pred_ = estimate_.q;
  v_pred_ = estimate_.v;
  if (wbc_.prepare(q_pred_, v_pred_) != WbcStatus::kOk) return ControllerStatus::kWbcFailed;
  contact_est_.reset(wbc_.data().mass_matrix(), estimate_.v);
  gait_input(VelocityCommand{}, false);
  gait_.reset(gait_in_);
  reset_done_ = true;
  return ControllerStatus::kOk;
}

void Controller::gait_input(const VelocityCommand& command, bool walk) noexcept {
  const Data& d = wbc_.data();
  gait_in_.com_p = d.com();
  gait_in_.com_v = d.com_velocity();
  const Eigen::Quaterniond base_q(q_pred_(6), q_pred_(3), q_pred_(4), q_pred_(5));
  gait_in_.base_q = base_q.normalized();
  gait_in_.base_w = gait_in_.base_q * v_pred_.segment<3>(3);
  for (int f = 0; f < 2; ++f) {
    FootMeasurement& m = gait_in_.foot[static_cast<std::size_t>(f)];
    const Se3& pose = wbc_.foot_pose(f);
    const Vector6& vel = wbc_.foot_velocity(f);
    m.p = pose.translation;
    m.q = Eigen::Quaterniond(pose.rotation);
    m.v = vel.head<3>();
    m.w = vel.tail<3>();
  }
  gait_in_.command = command;
  gait_in_.walk = walk;
  gait_in_.touchdown_valid = contact_est_.ready();
  for (int f = 0; f < 2; ++f) {
    gait_in_.touchdown[static_cast<std::size_t>(f)] = contact_est_.in_contact(f);
    gait_in_.loaded[static_cast<std::size_t>(f)] =
        contact_est_.normal_force(f) >
        contact_est_.params().liftoff_fraction * contact_est_.params().touchdown_force_n;
  }
}

void Controller::predict_state() noexcept {
  q_pred_ = estimate_.q;
  v_pred_ = estimate_.v;
  // The estimate is delay_cycles() old: replay the accelerations commanded since (oldest first),
  // semi-implicit Euler like the model's own integration. The stance feet stay put to first order
  // because the commanded accelerations satisfy the contact constraints.
  const int d = delay_cycles();
  const double dt = config_.period_s;
  for (int i = d - 1; i >= 0; --i) {
    const int k = (history_head_ - i + kMaxDelayCycles) % kMaxDelayCycles;
    v_pred_ += dt * qdd_history_.col(k);
    if (integrate(robot_.model, q_pred_, v_pred_, dt, q_pred_) != DynamicsStatus::ok) {
      q_pred_ = estimate_.q;  // cannot happen for a finite state; fall back to no prediction
      v_pred_ = estimate_.v;
      return;
    }
  }
}

ControllerStatus Controller::update(const ControllerInput& in, const VelocityCommand& command,
                                    bool walk, std::span<double> torque_nm) noexcept {
  if (!reset_done_) return ControllerStatus::kNotReset;
  if (static_cast<int>(torque_nm.size()) != robot_.model.num_joints())
    return ControllerStatus::kWbcFailed;
  const auto t0 = Clock::now();
  const EstimatorStatus es = estimate(in);
  if (es != EstimatorStatus::ok && es != EstimatorStatus::no_contact)
    return ControllerStatus::kEstimatorFailed;
  const auto t1 = Clock::now();
  predict_state();
  wbc_status_ = wbc_.prepare(q_pred_, v_pred_);
  if (wbc_status_ != WbcStatus::kOk) return ControllerStatus::kWbcFailed;
  // Contact estimation from the torques that acted on the sensed state (the mass matrix and bias
  // forces of the predicted state: they change little over the delay).
  {
    const int nj = robot_.model.num_joints();
    if (static_cast<int>(in.applied_torque_nm.size()) == nj) {
      for (int j = 0; j < nj; ++j) applied_torque_(j) = in.applied_torque_nm[static_cast<std::size_t>(j)];
    } else {
      applied_torque_ = torque_history_.col((history_head_ - delay_cycles() + kMaxDelayCycles) % kMaxDelayCycles);
    }
    // The joints' own damping and friction (as far as the controller models them, WbcParams) act
    // against the drives: what moved the robot is the applied torque minus them.
    wbc_.passive_torque(estimate_.v, passive_scratch_);
    applied_torque_ -= passive_scratch_;
    std::array<Eigen::Matrix3d, 2> rot{wbc_.foot_pose(0).rotation, wbc_.foot_pose(1).rotation};
    contact_est_.update(wbc_.data().mass_matrix(), wbc_.data().nonlinear_effects(), estimate_.v,
                    applied_torque_, {&wbc_.foot_jacobian(0), &wbc_.foot_jacobian(1)}, rot,
                    config_.period_s);
  }
  const auto t2 = Clock::now();
  if (turn_.can_turn) {
    gait_input(command, walk);
  } else {
    gait_input(VelocityCommand{command.vx_mps, command.vy_mps, 0.0}, walk);  // it cannot turn: hold the heading
  }
  gait_.update(gait_in_, config_.period_s, gait_out_);
  const auto t3 = Clock::now();
  task_.com_acc = gait_out_.com_acc;
  task_.base_angular_acc = gait_out_.base_angular_acc;
  task_.foot_acc = gait_out_.foot_acc;
  task_.contact = gait_out_.contact;
  task_.support_weight = gait_out_.support_weight;
  // The upper-body drives between their slots act with the torque they hold (fix_held_torques).
  wbc_status_ = wbc_.solve(task_, upper_posture_, WbcHeldTorques{in.torque_commanded, in.applied_torque_nm});
  const auto t4 = Clock::now();
  contact_ = gait_out_.contact;
  contact_weight_ = gait_out_.support_weight;
  // Contact point of each foot for the next odometry sample: its estimated centre of pressure,
  // inside the sole rectangle (sole frame).
  {
    const WbcStructure& st = wbc_structure_;
    for (int f = 0; f < 2; ++f) {
      auto& cp = contact_point_[static_cast<std::size_t>(f)];
      if (config_.contact_point_odometry && contact_est_.ready() && contact_est_.normal_force(f) >
                                      contact_est_.params().liftoff_fraction * contact_est_.params().touchdown_force_n) {
        const auto fi = static_cast<std::size_t>(f);
        const Eigen::Vector2d cop =
            contact_est_.cop(f).cwiseMax(-st.sole_half_size[fi]).cwiseMin(st.sole_half_size[fi]);
        cp = st.sole_center[fi] + cop;
      } else {
        cp = st.sole_center[static_cast<std::size_t>(f)];
      }
    }
  }
  timings_.estimator_us = micros(t0, t1);
  timings_.gait_us = micros(t2, t3);
  timings_.mpc_us = gait_out_.mpc_time_us;
  timings_.wbc_us = micros(t1, t2) + micros(t3, t4);
  timings_.cycle_us = micros(t0, t4);
  if (wbc_status_ != WbcStatus::kOk) return ControllerStatus::kWbcFailed;
  const Eigen::VectorXd& tau = wbc_.torque();
  for (std::size_t j = 0; j < torque_nm.size(); ++j)
    torque_nm[j] = tau(static_cast<Eigen::Index>(j));
  history_head_ = (history_head_ + 1) % kMaxDelayCycles;
  torque_history_.col(history_head_) = tau;
  qdd_history_.col(history_head_) = wbc_.joint_acceleration();
  // A joint commanded at a divided rate keeps its drive's last torque between its slots: replay the
  // motion of the torques that act, not of the ones computed (the QP assumed all of them act).
  const int nj = robot_.model.num_joints();
  if (delay_cycles() > 0 && static_cast<int>(in.torque_commanded.size()) == nj &&
      static_cast<int>(in.applied_torque_nm.size()) == nj) {
    bool held = false;
    for (int j = 0; j < nj; ++j) {
      const auto u = static_cast<std::size_t>(j);
      held_dtau_(j) = in.torque_commanded[u] != 0 ? 0.0 : in.applied_torque_nm[u] - tau(j);
      held = held || held_dtau_(j) != 0.0;
    }
    if (held) {
      torque_history_.col(history_head_) += held_dtau_;
      held_force_.head(6).setZero();
      held_force_.tail(nj) = held_dtau_;
      if (held_response_.solve(wbc_.data().mass_matrix(), {&wbc_.foot_jacobian(0), &wbc_.foot_jacobian(1)},
                               task_.contact, held_force_, held_dqdd_))
        qdd_history_.col(history_head_) += held_dqdd_;
    }
  }
  DelayedCycle& h = history_[static_cast<std::size_t>(history_head_)];
  h.contact = contact_;
  h.weight = contact_weight_;
  h.contact_point = contact_point_;
  return ControllerStatus::kOk;
}

}  // namespace comand::control
