#include "control/wbc.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace comand::control {
namespace {

constexpr int kRowsPerContact = 11;
constexpr int kMaxReduced = 6 + 24;  // base + up to 24 leg joints
constexpr int kMaxEqualities = 6 + 6 * kNumFeet + 3;

void require(bool ok, const char* name, double value, const char* expected) {
  if (!ok) {
    throw std::invalid_argument(std::string("whole-body controller parameter '") + name +
                                "' = " + std::to_string(value) + ": expected " + expected);
  }
}

// Leg joints that mimic another leg joint (the QP's extra equalities).
int count_leg_mimics(const Model& model, const WbcStructure& structure) {
  int n = 0;
  for (const int j : structure.leg_joints)
    if (j >= 0 && j < model.num_joints() && model.joint(j).is_mimic()) ++n;
  return n;
}

}  // namespace

const char* to_string(WbcStatus status) noexcept {
  switch (status) {
    case WbcStatus::kOk:
      return "ok";
    case WbcStatus::kNoContact:
      return "no_contact";
    case WbcStatus::kDynamicsError:
      return "dynamics_error";
    case WbcStatus::kQpFailed:
      return "qp_failed";
  }
  return "unknown";
}

void validate(const WbcParams& p) {
  auto finite_in = [](double x, double lo, double hi) {
    return std::isfinite(x) && x >= lo && x <= hi;
  };
  require(finite_in(p.friction_mu, 0.01, 2.0), "friction_mu", p.friction_mu, "in [0.01, 2]");
  require(finite_in(p.yaw_friction_mu, 0.0, 0.5), "yaw_friction_mu", p.yaw_friction_mu,
          "in [0, 0.5] m");
  require(finite_in(p.min_normal_force_n, 0.0, 200.0), "min_normal_force_n", p.min_normal_force_n,
          "in [0, 200] N");
  require(finite_in(p.cop_margin_m, 0.0, 0.04), "cop_margin_m", p.cop_margin_m, "in [0, 0.04] m");
  require(finite_in(p.torque_limit_scale, 0.05, 1.0), "torque_limit_scale", p.torque_limit_scale,
          "in [0.05, 1]");
  require(finite_in(p.stance_damping, 0.0, 1000.0), "stance_damping", p.stance_damping,
          "in [0, 1000] 1/s");
  require(finite_in(p.w_qdd, 1e-9, 1e3), "w_qdd", p.w_qdd, "in [1e-9, 1e3]");
  require(finite_in(p.w_base_angular, 0.0, 1e4), "w_base_angular", p.w_base_angular, "in [0, 1e4]");
  require(finite_in(p.w_torque, 0.0, 1e2), "w_torque", p.w_torque, "in [0, 1e2]");
  require(finite_in(p.w_force, 1e-9, 1e2), "w_force", p.w_force, "in [1e-9, 1e2]");
  require(finite_in(p.w_moment, 1e-9, 1e3), "w_moment", p.w_moment, "in [1e-9, 1e3]");
  require(finite_in(p.w_sigma, 1e-3, 1e8), "w_sigma", p.w_sigma, "in [1e-3, 1e8]");
  require(finite_in(p.w_stance_slack, 0.0, 1e8), "w_stance_slack", p.w_stance_slack, "in [0, 1e8]");
  if (p.qp_max_iterations < 1 || p.qp_max_iterations > 100000) {
    throw std::invalid_argument("whole-body controller parameter 'qp_max_iterations' = " +
                                std::to_string(p.qp_max_iterations) + ": expected in [1, 100000]");
  }
  require(finite_in(p.w_swing, 0.0, 1e6), "w_swing", p.w_swing, "in [0, 1e6]");
  require(finite_in(p.w_swing_rotation, 0.0, 1e6), "w_swing_rotation", p.w_swing_rotation,
          "in [0, 1e6]");
  require(finite_in(p.upper_kp, 0.0, 5000.0), "upper_kp", p.upper_kp, "in [0, 5000] N m/rad");
  require(finite_in(p.upper_kd, 0.0, 500.0), "upper_kd", p.upper_kd, "in [0, 500] N m s/rad");
  require(finite_in(p.upper_acc_kp, 0.0, 1e4), "upper_acc_kp", p.upper_acc_kp, "in [0, 1e4] 1/s^2");
  require(finite_in(p.upper_acc_kd, 0.0, 1e3), "upper_acc_kd", p.upper_acc_kd, "in [0, 1e3] 1/s");
  require(finite_in(p.joint_damping_fraction, 0.0, 1.5), "joint_damping_fraction", p.joint_damping_fraction,
          "in [0, 1.5]");
  require(finite_in(p.joint_friction_fraction, 0.0, 1.5), "joint_friction_fraction",
          p.joint_friction_fraction, "in [0, 1.5]");
  require(finite_in(p.friction_velocity_rad_s, 1e-4, 10.0), "friction_velocity_rad_s",
          p.friction_velocity_rad_s, "in [1e-4, 10] rad/s");
}

WholeBodyController::WholeBodyController(const Model& model, const WbcStructure& structure,
                                         const WbcParams& params)
    : model_(model),
      structure_(structure),
      data_(model),
      nv_(model.nv()),
      nr_(6 + static_cast<int>(structure.leg_joints.size())),
      problem_({6 + static_cast<int>(structure.leg_joints.size()) + 6 * kNumFeet + 3 + 6 * kNumFeet,
                kMaxEqualities + count_leg_mimics(model, structure),
                kRowsPerContact * kNumFeet + static_cast<int>(structure.leg_joints.size())}),
      solver_(problem_.max_dims()) {
  validate(params);
  params_ = params;
  const int nj = model.num_joints();
  std::vector<int> seen(static_cast<std::size_t>(nj), 0);
  auto claim = [&](int j, const char* list) {
    if (j < 0 || j >= nj) {
      throw std::invalid_argument(std::string("whole-body controller: ") + list + " joint index " +
                                  std::to_string(j) + " out of range [0, " + std::to_string(nj) +
                                  ")");
    }
    if (seen[static_cast<std::size_t>(j)]++ != 0) {
      throw std::invalid_argument("whole-body controller: joint '" + model.joint(j).name +
                                  "' listed twice (legs and upper body)");
    }
  };
  if (structure.leg_joints.empty() || structure.leg_joints.size() > 24) {
    throw std::invalid_argument("whole-body controller: expected 1 to 24 leg joints, got " +
                                std::to_string(structure.leg_joints.size()));
  }
  for (int j : structure.leg_joints) claim(j, "leg");
  for (int j : structure.upper_joints) claim(j, "upper-body");
  for (int j = 0; j < nj; ++j) {
    if (seen[static_cast<std::size_t>(j)] == 0) {
      throw std::invalid_argument("whole-body controller: joint '" + model.joint(j).name +
                                  "' is neither a leg joint nor an upper-body joint");
    }
  }
  for (int f = 0; f < kNumFeet; ++f) {
    const int id = structure.sole_frame[static_cast<std::size_t>(f)];
    if (id < 0 || id >= model.num_frames()) {
      throw std::invalid_argument("whole-body controller: sole frame id " + std::to_string(id) +
                                  " out of range");
    }
  }
  for (const Eigen::Vector2d& h : structure.sole_half_size) {
    if (!(h.array() > params.cop_margin_m).all()) {
      throw std::invalid_argument("whole-body controller: sole half size must exceed the CoP margin");
    }
  }
  reduced_index_.resize(static_cast<std::size_t>(nr_));
  for (int k = 0; k < 6; ++k) reduced_index_[static_cast<std::size_t>(k)] = k;
  for (std::size_t i = 0; i < structure.leg_joints.size(); ++i)
    reduced_index_[6 + i] = 6 + structure.leg_joints[i];
  for (int j : structure.upper_joints) upper_v_index_.push_back(6 + j);
  upper_is_mimic_.assign(structure.upper_joints.size(), 0);
  for (std::size_t i = 0; i < structure.upper_joints.size(); ++i) {
    const JointInfo& info = model.joint(structure.upper_joints[i]);
    if (!info.is_mimic()) continue;
    const auto it = std::find(structure.upper_joints.begin(), structure.upper_joints.end(), info.mimic_leader);
    if (it == structure.upper_joints.end())
      throw std::invalid_argument("whole-body controller: mimic joint '" + info.name + "' follows '" +
                                  model.joint(info.mimic_leader).name +
                                  "', which is not an upper-body joint (mimic joints are supported in the upper body only)");
    upper_mimic_.push_back({i, static_cast<std::size_t>(it - structure.upper_joints.begin()), info.mimic_multiplier});
    upper_is_mimic_[i] = 1;
  }

  upper_group_of_.assign(structure.upper_joints.size(), -1);
  for (std::size_t i = 0; i < structure.upper_joints.size(); ++i) {
    if (upper_is_mimic_[i] != 0) continue;
    upper_group_of_[i] = static_cast<int>(upper_group_.size());
    upper_group_.push_back(i);
  }
  upper_group_weight_.assign(structure.upper_joints.size(), 1.0);
  for (const UpperMimic& um : upper_mimic_) {
    upper_group_of_[um.joint] = upper_group_of_[um.leader];
    upper_group_weight_[um.joint] = um.multiplier;
  }
  {
    const auto ng = static_cast<Eigen::Index>(upper_group_.size());
    held_.assign(upper_group_.size(), 0);
    held_mhr_.setZero(ng, nr_);
    held_inertia_.setIdentity(ng, ng);
    held_llt_ = Eigen::LLT<Eigen::MatrixXd>(ng);
    held_y_.setZero(ng, nr_);
    held_a0_.setZero(ng);
    held_w_.setZero(nr_, nr_);
    held_w0_.setZero(nr_);
  }

  for (std::size_t i = 0; i < structure.leg_joints.size(); ++i) {
    const JointInfo& info = model.joint(structure.leg_joints[i]);
    if (!info.is_mimic()) continue;
    const auto it = std::find(structure.leg_joints.begin(), structure.leg_joints.end(), info.mimic_leader);
    if (it == structure.leg_joints.end())
      throw std::invalid_argument("whole-body controller: leg mimic joint '" + info.name + "' follows '" +
                                  model.joint(info.mimic_leader).name + "', which is not a leg joint");
    leg_mimic_.push_back({static_cast<int>(i), static_cast<int>(it - structure.leg_joints.begin()), info.mimic_multiplier});
  }

  torque_limit_.resize(nj);
  for (int j = 0; j < nj; ++j) {
    const double e = model.joint(j).effort_limit;
    torque_limit_(j) =
        e > 0.0 ? e * params.torque_limit_scale : std::numeric_limits<double>::infinity();
  }
  for (auto& jac : jac_) jac.setZero(6, nv_);
  const int nl = static_cast<int>(structure.leg_joints.size());
  torque_map_.setZero(nl, problem_.max_dims().n);
  torque_offset_.setZero(nl);
  torque_.setZero(nj);
  passive_.setZero(nj);
  if (!(std::isfinite(structure.period_s) && structure.period_s > 0.0 && structure.period_s <= 0.1))
    throw std::invalid_argument("whole-body controller: period_s = " + std::to_string(structure.period_s) +
                                ": expected in (0, 0.1] s");
  damping_h_.setZero(nj);
  for (int j = 0; j < nj; ++j) {
    const double b = model.joint(j).damping;
    const Vector6& s = model.subspace(j + 1);
    const double inertia = s.dot(model.inertia(j + 1) * s);  // the joint's own body about its axis
    damping_h_(j) = inertia > 0.0 ? b / (1.0 + structure.period_s * b / inertia) : 0.0;
  }
  qdd_.setZero(nv_);
  qdd_upper_.setZero(nv_);
  q_.setZero(model.nq());
  v_.setZero(nv_);
  settings_.warm_start = true;
  settings_.max_iterations = params_.qp_max_iterations;
}

void WholeBodyController::set_params(const WbcParams& params) {
  validate(params);
  for (const Eigen::Vector2d& h : structure_.sole_half_size) {
    if (!(h.array() > params.cop_margin_m).all()) {
      throw std::invalid_argument(
          "whole-body controller parameter 'cop_margin_m' = " + std::to_string(params.cop_margin_m) +
          ": expected below the sole half size");
    }
  }
  params_ = params;
  settings_.max_iterations = params_.qp_max_iterations;
  for (int j = 0; j < model_.num_joints(); ++j) {
    const double e = model_.joint(j).effort_limit;
    torque_limit_(j) =
        e > 0.0 ? e * params.torque_limit_scale : std::numeric_limits<double>::infinity();
  }
}

void WholeBodyController::passive_torque(const Eigen::Ref<const Eigen::VectorXd>& v,
                                         Eigen::Ref<Eigen::VectorXd> out) const noexcept {
  const double kd = params_.joint_damping_fraction;
  const double kf = params_.joint_friction_fraction;
  const double vs = params_.friction_velocity_rad_s;
  for (int j = 0; j < model_.num_joints(); ++j) {
    const JointInfo& info = model_.joint(j);
    const double qd = v(6 + j);
    out(j) = kd * damping_h_(j) * qd + (info.friction > 0.0 ? kf * info.friction * std::tanh(qd / vs) : 0.0);
  }
}

void WholeBodyController::foot_terms(int foot) noexcept {
  const auto fi = static_cast<std::size_t>(foot);
  const int frame = structure_.sole_frame[fi];
  Matrix6X& jac = jac_[fi];
  (void)frame_jacobian(model_, data_, frame, ReferenceFrame::local_world_aligned, jac);
  Vector6 jdq;
  (void)frame_jdot_qdot(model_, data_, frame, jdq);
  Vector6 vel;
  (void)frame_velocity(model_, data_, frame, ReferenceFrame::local_world_aligned, vel);
  // Move the reference point from the sole frame origin to the sole centre (offset r, world).
  const Se3& sole = data_.frame_placement(frame);
  const Vector3 r =
      sole.rotation * Vector3(structure_.sole_center[fi].x(), structure_.sole_center[fi].y(), 0.0);
  const Matrix3 rx = skew(r);
  jac.topRows<3>().noalias() -= rx * jac.bottomRows<3>();  // rows do not overlap
  const Vector3 w = vel.tail<3>();
  jdq.head<3>() += jdq.tail<3>().cross(r) + w.cross(w.cross(r));
  vel.head<3>() += w.cross(r);
  jdot_qdot_[fi] = jdq;
  foot_velocity_[fi] = vel;
  foot_pose_[fi] = Se3{sole.rotation, sole.translation + r};
}

WbcStatus WholeBodyController::update(const Eigen::Ref<const Eigen::VectorXd>& q,
                                      const Eigen::Ref<const Eigen::VectorXd>& v, const WbcTask& task,
                                      std::span<const double> upper_posture) noexcept {
  const WbcStatus st = prepare(q, v);
  if (st != WbcStatus::kOk) return st;
  return solve(task, upper_posture);
}

WbcStatus WholeBodyController::prepare(const Eigen::Ref<const Eigen::VectorXd>& q,
                                       const Eigen::Ref<const Eigen::VectorXd>& v) noexcept {
  prepared_ = false;
  if (q.size() != model_.nq() || v.size() != nv_) return WbcStatus::kDynamicsError;
  if (compute_all_terms(model_, data_, q, v) != DynamicsStatus::ok) return WbcStatus::kDynamicsError;
  for (int f = 0; f < kNumFeet; ++f) foot_terms(f);
  q_ = q;
  v_ = v;
  passive_torque(v_, passive_);
  prepared_ = true;
  return WbcStatus::kOk;
}

bool WholeBodyController::prepare_held(const WbcHeldTorques& held) noexcept {
  n_held_ = 0;
  std::fill(held_.begin(), held_.end(), std::uint8_t{0});
  const auto nj = static_cast<std::size_t>(model_.num_joints());
  if (!params_.fix_held_torques || held.commanded.size() != nj || held.torque_nm.size() != nj) return false;
  for (std::size_t g = 0; g < upper_group_.size(); ++g) {
    const auto j = static_cast<std::size_t>(upper_v_index_[upper_group_[g]] - 6);
    if (held.commanded[j] == 0 && std::isfinite(held.torque_nm[j])) held_[g] = 1, ++n_held_;
  }
  if (n_held_ == 0) return false;
  const Eigen::MatrixXd& m = data_.mass_matrix();
  const Eigen::VectorXd& h = data_.nonlinear_effects();
  // q̈ = [x_r | q̈_F | Σ e_g a_g]: q̈_F the free upper joints' posture accelerations (qdd_upper_
  // with the held ones zeroed), a_g the held ones. Each held joint's row of the EoM,
  //   e_gᵀ (M q̈ + h + τ_p) = τ_held,g   (the feet do not hang on upper-body joints: no λ term),
  // gives G a = c − M_hr x_r, G = EᵀME, c = τ_held − Eᵀ(h + τ_p + M q̈_F).
  held_mhr_.setZero();
  held_inertia_.setIdentity();
  held_a0_.setZero();
  for (std::size_t g = 0; g < upper_group_.size(); ++g)
    if (held_[g] != 0) held_inertia_(static_cast<Eigen::Index>(g), static_cast<Eigen::Index>(g)) = 0.0;
  for (std::size_t i = 0; i < upper_v_index_.size(); ++i) {
    const auto g = static_cast<Eigen::Index>(upper_group_of_[i]);
    if (held_[static_cast<std::size_t>(g)] == 0) continue;
    const int vi = upper_v_index_[i];
    const double e = upper_group_weight_[i];
    if (upper_is_mimic_[i] == 0) held_a0_(g) += held.torque_nm[static_cast<std::size_t>(vi - 6)];
    double c = h(vi) + passive_(vi - 6);
    for (std::size_t i2 = 0; i2 < upper_v_index_.size(); ++i2) {
      if (held_[static_cast<std::size_t>(upper_group_of_[i2])] != 0) continue;
      c += m(vi, upper_v_index_[i2]) * qdd_upper_(upper_v_index_[i2]);
    }
    held_a0_(g) -= e * c;
    for (int k = 0; k < nr_; ++k) held_mhr_(g, k) += e * m(vi, reduced_index_[static_cast<std::size_t>(k)]);
    for (std::size_t i2 = 0; i2 < upper_v_index_.size(); ++i2) {
      const auto g2 = static_cast<Eigen::Index>(upper_group_of_[i2]);
      if (held_[static_cast<std::size_t>(g2)] == 0) continue;
      held_inertia_(g, g2) += e * upper_group_weight_[i2] * m(vi, upper_v_index_[i2]);
    }
  }
  held_llt_.compute(held_inertia_);
  if (held_llt_.info() != Eigen::Success) {
    n_held_ = 0;
    std::fill(held_.begin(), held_.end(), std::uint8_t{0});
    return false;
  }
  for (std::size_t i = 0; i < upper_v_index_.size(); ++i)  // q̈_F: the held ones come from the solve
    if (held_[static_cast<std::size_t>(upper_group_of_[i])] != 0) qdd_upper_(upper_v_index_[i]) = 0.0;
  held_llt_.solveInPlace(held_a0_);  // a0 = G⁻¹ c
  held_y_ = held_mhr_;
  held_llt_.solveInPlace(held_y_);   // Y = G⁻¹ M_hr
  // The held joints' M_·h a in the reduced rows: M_rh (a0 − Y x_r) = w0 + W x_r.
  const auto ng = static_cast<Eigen::Index>(upper_group_.size());
  for (int r = 0; r < nr_; ++r) {
    double w0 = 0.0;
    for (Eigen::Index g = 0; g < ng; ++g) w0 += held_mhr_(g, r) * held_a0_(g);
    held_w0_(r) = w0;
    for (int k = 0; k < nr_; ++k) {
      double w = 0.0;
      for (Eigen::Index g = 0; g < ng; ++g) w -= held_mhr_(g, r) * held_y_(g, k);
      held_w_(r, k) = w;
    }
  }
  return true;
}

WbcStatus WholeBodyController::solve(const WbcTask& task, std::span<const double> upper_posture,
                                     const WbcHeldTorques& held) noexcept {
  n_held_ = 0;
  if (!prepared_ || upper_posture.size() != upper_v_index_.size()) return WbcStatus::kDynamicsError;
  if (!task.contact[0] && !task.contact[1]) return WbcStatus::kNoContact;
  // Upper-body posture accelerations (known before the QP: they enter its constants).
  qdd_upper_.setZero();
  for (std::size_t i = 0; i < upper_v_index_.size(); ++i) {
    const int vi = upper_v_index_[i];
    if (upper_is_mimic_[i] != 0) continue;
    qdd_upper_(vi) =
        params_.upper_acc_kp * (upper_posture[i] - q_(vi + 1)) - params_.upper_acc_kd * v_(vi);
  }
  for (const UpperMimic& um : upper_mimic_)  // leaders are independent joints: set above
    qdd_upper_(upper_v_index_[um.joint]) = um.multiplier * qdd_upper_(upper_v_index_[um.leader]);
  const bool fixed = prepare_held(held);
  build_qp(task);
  const qp::QpStatus st = solver_.solve(problem_, settings_);
  if (st != qp::QpStatus::kOptimal) return WbcStatus::kQpFailed;
  const Eigen::VectorXd& q = q_;
  const Eigen::VectorXd& v = v_;

  const auto x = solver_.x();
  if (fixed) {
    // The held joints' accelerations at the solution: a = a0 − Y x_r.
    for (std::size_t i = 0; i < upper_v_index_.size(); ++i) {
      const auto g = static_cast<std::size_t>(upper_group_of_[i]);
      if (held_[g] == 0) continue;
      const auto gi = static_cast<Eigen::Index>(g);
      double a = held_a0_(gi);
      for (int k = 0; k < nr_; ++k) a -= held_y_(gi, k) * x(k);
      qdd_upper_(upper_v_index_[i]) = upper_group_weight_[i] * a;
    }
  }
  const Eigen::MatrixXd& m = data_.mass_matrix();
  const Eigen::VectorXd& h = data_.nonlinear_effects();
  qdd_.setZero();
  for (int k = 0; k < nr_; ++k) qdd_(reduced_index_[static_cast<std::size_t>(k)]) = x(k);
  for (const int vi : upper_v_index_) qdd_(vi) = qdd_upper_(vi);
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    if (wrench_offset_[fi] >= 0) {
      wrench_[fi] = x.segment<6>(wrench_offset_[fi]);
    } else {
      wrench_[fi].setZero();
    }
  }
  sigma_ = x.segment<3>(sigma_offset_);
  max_stance_slack_.setZero();
  if (stance_slack_offset_ >= 0) {
    for (int k = stance_slack_offset_; k < problem_.dims().n; ++k) {
      const int c = (k - stance_slack_offset_) % 6;
      max_stance_slack_(c) = std::max(max_stance_slack_(c), std::abs(x(k)));
    }
  }
  // Leg torques from the EoM rows (exactly what the QP constrained).
  const int nl = static_cast<int>(structure_.leg_joints.size());
  const int n = problem_.dims().n;
  for (int i = 0; i < nl; ++i) {
    const int j = structure_.leg_joints[static_cast<std::size_t>(i)];
    torque_(j) = torque_map_.row(i).head(n).dot(x) + torque_offset_(i);
  }
  // Upper body: full-model compensation at the solved accelerations plus a posture PD.
  for (std::size_t i = 0; i < upper_v_index_.size(); ++i) {
    const int vi = upper_v_index_[i];
    double t = h(vi) + passive_(vi - 6);
    for (int k = 0; k < nr_; ++k) t += m(vi, reduced_index_[static_cast<std::size_t>(k)]) * x(k);
    for (const int vu : upper_v_index_) t += m(vi, vu) * qdd_upper_(vu);
    for (int f = 0; f < kNumFeet; ++f) {
      const auto fi = static_cast<std::size_t>(f);
      if (wrench_offset_[fi] >= 0) t -= jac_[fi].col(vi).dot(wrench_[fi]);
    }
    if (upper_is_mimic_[i] == 0 && held_[static_cast<std::size_t>(upper_group_of_[i])] == 0)
      t += params_.upper_kp * (upper_posture[i] - q(vi + 1)) - params_.upper_kd * v(vi);
    torque_(vi - 6) = t;
  }
  // A mimic joint's torque is the mechanism's: by virtual work (δq_m = k δq_l) the leader's
  // actuator supplies k τ_m, and the mimic joint gets no command of its own.
  for (const UpperMimic& um : upper_mimic_) {
    const int jm = upper_v_index_[um.joint] - 6;
    const int jl = upper_v_index_[um.leader] - 6;
    torque_(jl) += um.multiplier * torque_(jm);
    torque_(jm) = 0.0;
  }
  for (const int vi : upper_v_index_) {
    const int j = vi - 6;
    torque_(j) = std::clamp(torque_(j), -torque_limit_(j), torque_limit_(j));
  }
  return WbcStatus::kOk;
}

void WholeBodyController::build_qp(const WbcTask& task) noexcept {
  const Eigen::MatrixXd& m = data_.mass_matrix();
  const Eigen::VectorXd& h = data_.nonlinear_effects();
  const int nl = static_cast<int>(structure_.leg_joints.size());
  int contacts = 0;
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    wrench_offset_[fi] = task.contact[fi] ? nr_ + 6 * contacts++ : -1;
  }
  sigma_offset_ = nr_ + 6 * contacts;
  stance_slack_offset_ = params_.w_stance_slack > 0.0 ? sigma_offset_ + 3 : -1;
  const int n = sigma_offset_ + 3 + (stance_slack_offset_ >= 0 ? 6 * contacts : 0);
  const int n_mimic = static_cast<int>(leg_mimic_.size());
  (void)problem_.resize({n, 6 + 6 * contacts + 3 + n_mimic, kRowsPerContact * contacts + nl});
  problem_.H().setZero();
  problem_.g().setZero();
  problem_.A().setZero();
  problem_.b().setZero();
  problem_.C().setZero();
  problem_.l().setConstant(-qp::kInf);
  problem_.u().setConstant(qp::kInf);

  auto H = problem_.H();
  auto g = problem_.g();
  auto A = problem_.A();
  auto b = problem_.b();
  auto C = problem_.C();
  auto l = problem_.l();
  auto u = problem_.u();

  // Equation of motion, base rows: M_br q̈_r − Σ J_ibᵀ λ_i = −h_b.
  for (int r = 0; r < 6; ++r) {
    for (int k = 0; k < nr_; ++k) A(r, k) = m(r, reduced_index_[static_cast<std::size_t>(k)]);
    b(r) = -h(r);
    for (const int vu : upper_v_index_) b(r) -= m(r, vu) * qdd_upper_(vu);
    if (n_held_ > 0) {  // the held upper-body joints' M_bh a = w0 + W x_r
      for (int k = 0; k < nr_; ++k) A(r, k) += held_w_(r, k);
      b(r) -= held_w0_(r);
    }
  }
  // Leg torques τ_L = T x + t0.
  torque_map_.setZero();
  for (int i = 0; i < nl; ++i) {
    const int vi = 6 + structure_.leg_joints[static_cast<std::size_t>(i)];
    for (int k = 0; k < nr_; ++k)
      torque_map_(i, k) = m(vi, reduced_index_[static_cast<std::size_t>(k)]);
    torque_offset_(i) = h(vi) + passive_(vi - 6);
    for (const int vu : upper_v_index_) torque_offset_(i) += m(vi, vu) * qdd_upper_(vu);
    if (n_held_ > 0) {
      for (int k = 0; k < nr_; ++k) torque_map_(i, k) += held_w_(6 + i, k);
      torque_offset_(i) += held_w0_(6 + i);
    }
  }
  int row = 6;
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    const Matrix6X& jac = jac_[fi];
    const int o = wrench_offset_[fi];
    if (o < 0) {
      // Swing foot: weighted cost ‖J q̈ + J̇q̇ − ẍ_des‖² (added with the costs below).
      continue;
    }
    // Stance foot: J q̈ = −J̇q̇ − k_d v (no slip, damped).
    for (int r = 0; r < 6; ++r) {
      for (int k = 0; k < nr_; ++k)
        A(row + r, k) = jac(r, reduced_index_[static_cast<std::size_t>(k)]);
    }
    b.segment<6>(row) = -jdot_qdot_[fi] - params_.stance_damping * foot_velocity_[fi];
    if (stance_slack_offset_ >= 0) {
      const int so = stance_slack_offset_ + (o - nr_);  // same order as the wrenches
      for (int r = 0; r < 6; ++r) A(row + r, so + r) = 1.0;
    }
    if (structure_.free_roll_axis[fi].squaredNorm() > 0.0 && stance_slack_offset_ >= 0) {
      // A leg that cannot rotate its sole about a (world): the angular rows in a basis (a, e1, e2);
      // the row about a keeps only its slack (which its cost keeps at zero).
      const Vector3 a = foot_pose_[fi].rotation * structure_.free_roll_axis[fi];
      Vector3 e1 = a.cross(Vector3::UnitZ());
      if (e1.norm() < 1e-6) e1 = a.cross(Vector3::UnitX());
      e1.normalize();
      const Vector3 e2 = a.cross(e1);
      Matrix3 p;
      p.row(0) = a.transpose();
      p.row(1) = e1.transpose();
      p.row(2) = e2.transpose();
      for (int k = 0; k < nr_; ++k) {
        const Vector3 c = p * Vector3(A(row + 3, k), A(row + 4, k), A(row + 5, k));
        A(row + 3, k) = 0.0, A(row + 4, k) = c(1), A(row + 5, k) = c(2);
      }
      const Vector3 bb = p * b.segment<3>(row + 3);
      b(row + 3) = 0.0, b(row + 4) = bb(1), b(row + 5) = bb(2);
    }
    row += 6;
    // Contact wrench enters the base EoM rows and the leg torques.
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 6; ++c) A(r, o + c) = -jac(c, r);
    }
    for (int i = 0; i < nl; ++i) {
      const int vi = 6 + structure_.leg_joints[static_cast<std::size_t>(i)];
      for (int c = 0; c < 6; ++c) torque_map_(i, o + c) = -jac(c, vi);
    }
  }
  // Soft CoM dynamics: Σ f_i − σ = m (p̈_des − g).
  const Vector3 com_rhs = model_.total_mass() * (task.com_acc - model_.gravity());
  for (int f = 0; f < kNumFeet; ++f) {
    const int o = wrench_offset_[static_cast<std::size_t>(f)];
    if (o < 0) continue;
    for (int c = 0; c < 3; ++c) A(row + c, o + c) = 1.0;
  }
  for (int c = 0; c < 3; ++c) A(row + c, sigma_offset_ + c) = -1.0;
  b.segment<3>(row) = com_rhs;
  row += 3;
  // Leg mimic joints: q̈_m = k q̈_l (the relation is linear in q: no velocity term); the mimic
  // joint's torque row is the mechanism's, carried by the leader's actuator (virtual work): the
  // leader's row becomes τ_l + k τ_m (its limit and cost act on that).
  for (const LegMimic& lm : leg_mimic_) {
    A(row, 6 + lm.joint) = 1.0;
    A(row, 6 + lm.leader) = -lm.multiplier;
    ++row;
    torque_map_.row(lm.leader) += lm.multiplier * torque_map_.row(lm.joint);
    torque_offset_(lm.leader) += lm.multiplier * torque_offset_(lm.joint);
  }

  // Contact inequalities in the foot frame, coefficients rotated to the world-axes wrench.
  const double mu = params_.friction_mu;
  const double mu_rot = params_.yaw_friction_mu;
  int irow = 0;
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    const int o = wrench_offset_[fi];
    if (o < 0) continue;
    const double hx = structure_.sole_half_size[fi].x() - params_.cop_margin_m;
    const double hy = structure_.sole_half_size[fi].y() - params_.cop_margin_m;
    const Matrix3& rot = foot_pose_[fi].rotation;
    // Local rows over [f; m] (foot frame): coefficient vectors and bounds.
    Eigen::Matrix<double, kRowsPerContact, 6> a_local =
        Eigen::Matrix<double, kRowsPerContact, 6>::Zero();
    Eigen::Matrix<double, kRowsPerContact, 1> lo, hi;
    lo.setConstant(-qp::kInf);
    hi.setConstant(qp::kInf);
    a_local(0, 2) = 1.0;  // f_z ≥ f_min
    lo(0) = params_.min_normal_force_n;
    a_local(1, 0) = 1.0, a_local(1, 2) = -mu, hi(1) = 0.0;  // f_x ≤ μ f_z
    a_local(2, 0) = 1.0, a_local(2, 2) = mu, lo(2) = 0.0;   // f_x ≥ −μ f_z
    a_local(3, 1) = 1.0, a_local(3, 2) = -mu, hi(3) = 0.0;
    a_local(4, 1) = 1.0, a_local(4, 2) = mu, lo(4) = 0.0;
    // CoP x = −m_y / f_z ∈ [−hx, hx]; CoP y = m_x / f_z ∈ [−hy, hy].
    a_local(5, 4) = -1.0, a_local(5, 2) = -hx, hi(5) = 0.0;
    a_local(6, 4) = -1.0, a_local(6, 2) = hx, lo(6) = 0.0;
    a_local(7, 3) = 1.0, a_local(7, 2) = -hy, hi(7) = 0.0;
    a_local(8, 3) = 1.0, a_local(8, 2) = hy, lo(8) = 0.0;
    a_local(9, 5) = 1.0, a_local(9, 2) = -mu_rot, hi(9) = 0.0;  // |m_z| ≤ μ_rot f_z
    a_local(10, 5) = 1.0, a_local(10, 2) = mu_rot, lo(10) = 0.0;
    for (int r = 0; r < kRowsPerContact; ++r) {
      C.row(irow).segment<3>(o) = rot * a_local.row(r).head<3>().transpose();
      C.row(irow).segment<3>(o + 3) = rot * a_local.row(r).tail<3>().transpose();
      l(irow) = lo(r);
      u(irow) = hi(r);
      ++irow;
    }
  }
  // Leg torque limits on T x + t0.
  for (int i = 0; i < nl; ++i) {
    const int j = structure_.leg_joints[static_cast<std::size_t>(i)];
    C.row(irow) = torque_map_.row(i).head(n);
    l(irow) = -torque_limit_(j) - torque_offset_(i);
    u(irow) = torque_limit_(j) - torque_offset_(i);
    ++irow;  // a mimic joint: the linkage's torque, within its URDF effort limit (its rating)
  }
  for (const LegMimic& lm : leg_mimic_) {  // no command of its own: out of the cost and the output
    torque_map_.row(lm.joint).setZero();
    torque_offset_(lm.joint) = 0.0;
  }

  // Costs.
  const Matrix3& base_rot = data_.body_placement(0).rotation;
  const Vector3 base_acc_local = base_rot.transpose() * task.base_angular_acc;
  for (int k = 0; k < nr_; ++k) H(k, k) = params_.w_qdd;
  for (int k = 0; k < 3; ++k) {
    H(3 + k, 3 + k) = params_.w_base_angular + params_.w_qdd;
    g(3 + k) = -params_.w_base_angular * base_acc_local(k);
  }
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    const int o = wrench_offset_[fi];
    if (o < 0) continue;
    // Double support: the foot nearer the CoM (larger support weight) is cheaper to load.
    const double scale = contacts == 2 ? 0.5 / std::max(task.support_weight[fi], 0.05) : 0.5;
    for (int c = 0; c < 3; ++c) H(o + c, o + c) = params_.w_force * scale;
    for (int c = 3; c < 6; ++c) H(o + c, o + c) = params_.w_moment * scale;
  }
  for (int c = 0; c < 3; ++c) H(sigma_offset_ + c, sigma_offset_ + c) = params_.w_sigma;
  if (stance_slack_offset_ >= 0) {
    for (int k = stance_slack_offset_; k < n; ++k) H(k, k) = params_.w_stance_slack;
  }
  for (int f = 0; f < kNumFeet; ++f) {
    const auto fi = static_cast<std::size_t>(f);
    if (wrench_offset_[fi] >= 0) continue;
    // Swing task as a cost: ½ w ‖J_r q̈_r + J̇q̇ − ẍ_des‖².
    const Matrix6X& jac = jac_[fi];
    Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxReduced> jr(6, nr_);
    for (int k = 0; k < nr_; ++k) jr.col(k) = jac.col(reduced_index_[static_cast<std::size_t>(k)]);
    const Vector6 e = jdot_qdot_[fi] - task.foot_acc[fi];
    Eigen::Matrix<double, 6, 1> w;
    w << Eigen::Vector3d::Constant(params_.w_swing),
        Eigen::Vector3d::Constant(params_.w_swing_rotation);
    H.topLeftCorner(nr_, nr_).noalias() += jr.transpose() * w.asDiagonal() * jr;
    g.head(nr_).noalias() += jr.transpose() * w.asDiagonal() * e;
  }
  if (params_.w_torque > 0.0) {
    const auto t = torque_map_.topLeftCorner(nl, n);
    H.noalias() += params_.w_torque * (t.transpose() * t);
    g.noalias() += params_.w_torque * (t.transpose() * torque_offset_);
  }
}

}  // namespace comand::control
