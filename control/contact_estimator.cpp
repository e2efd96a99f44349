#include "control/contact_estimator.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>

namespace comand::control {
namespace {

void require(bool ok, const char* name, double value, const char* expected) {
  if (!ok) {
    throw std::invalid_argument(std::string("contact estimator parameter '") + name + "' = " +
                                std::to_string(value) + ": expected " + expected);
  }
}

}  // namespace

void validate(const ContactEstimatorParams& p) {
  require(std::isfinite(p.observer_gain) && p.observer_gain > 0.0 && p.observer_gain <= 1000.0,
          "observer_gain", p.observer_gain, "in (0, 1000] 1/s");
  require(std::isfinite(p.touchdown_force_n) && p.touchdown_force_n > 0.0 &&
              p.touchdown_force_n <= 1e4,
          "touchdown_force_n", p.touchdown_force_n, "in (0, 1e4] N");
  require(std::isfinite(p.liftoff_fraction) && p.liftoff_fraction >= 0.0 && p.liftoff_fraction <= 1.0,
          "liftoff_fraction", p.liftoff_fraction, "in [0, 1]");
  require(p.touchdown_cycles >= 1 && p.touchdown_cycles <= 100, "touchdown_cycles",
          p.touchdown_cycles, "in [1, 100]");
  require(std::isfinite(p.wrench_damping) && p.wrench_damping >= 0.0 && p.wrench_damping <= 1.0,
          "wrench_damping", p.wrench_damping, "in [0, 1]");
}

ContactEstimator::ContactEstimator(int nv, const ContactEstimatorParams& params)
    : nv_(nv),
      m_prev_(Eigen::MatrixXd::Zero(nv, nv)),
      p_hat_(Eigen::VectorXd::Zero(nv)),
      residual_(Eigen::VectorXd::Zero(nv)),
      scratch_(Eigen::VectorXd::Zero(nv)) {
  if (nv < 7) throw std::invalid_argument("contact estimator: nv must be at least 7");
  set_params(params);
  for (auto& w : wrench_) w.setZero();
}

void ContactEstimator::set_params(const ContactEstimatorParams& params) {
  validate(params);
  params_ = params;
}

void ContactEstimator::set_mimic_joints(const Model& model) {
  if (model.nv() != nv_) throw std::invalid_argument("contact estimator: the model's nv differs from the estimator's");
  mimic_.clear();
  for (const int m : model.mimic_joints())
    mimic_.push_back({6 + m, 6 + model.joint(m).mimic_leader, model.joint(m).mimic_multiplier});
  for (auto& j : jac_fold_) j.setZero(6, nv_);
}

void ContactEstimator::reset(const Eigen::MatrixXd& mass_matrix, const Eigen::VectorXd& v) noexcept {
  if (mass_matrix.rows() != nv_ || mass_matrix.cols() != nv_ || v.size() != nv_) {
    ready_ = false;
    return;
  }
  m_prev_ = mass_matrix;
  p_hat_.noalias() = mass_matrix * v;
  residual_.setZero();
  for (auto& w : wrench_) w.setZero();
  normal_force_ = {0.0, 0.0};
  contact_ = {true, true};
  above_ = {0, 0};
  cop_ = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  ready_ = true;
}

void ContactEstimator::update(const Eigen::MatrixXd& mass_matrix,
                              const Eigen::VectorXd& nonlinear_effects, const Eigen::VectorXd& v,
                              const Eigen::VectorXd& joint_torque,
                              const std::array<const Matrix6X*, 2>& foot_jacobian,
                              const std::array<Eigen::Matrix3d, 2>& sole_rotation,
                              double dt_s) noexcept {
  if (!ready_ || mass_matrix.rows() != nv_ || nonlinear_effects.size() != nv_ || v.size() != nv_ ||
      joint_torque.size() != nv_ - 6 || !(dt_s > 0.0) || foot_jacobian[0] == nullptr ||
      foot_jacobian[1] == nullptr || foot_jacobian[0]->cols() != nv_ ||
      foot_jacobian[1]->cols() != nv_) {
    return;
  }
  // p̂ ← p̂ + (M_k − M_{k−1}) v + dt (Sᵀτ − h + r)
  scratch_.noalias() = mass_matrix * v;
  scratch_.noalias() -= m_prev_ * v;
  p_hat_ += scratch_;
  p_hat_.tail(nv_ - 6) += dt_s * joint_torque;
  p_hat_ -= dt_s * nonlinear_effects;
  p_hat_ += dt_s * residual_;
  // r = K (M v − p̂)
  scratch_.noalias() = mass_matrix * v;
  residual_ = params_.observer_gain * (scratch_ - p_hat_);
  m_prev_ = mass_matrix;
  if (!residual_.allFinite()) {
    // A non-finite state (bad input) must not stick: start again from this cycle.
    reset(mass_matrix, v);
    return;
  }

  // Wrench fit: min ‖J_Lᵀ w_L + J_Rᵀ w_R − r‖² + λ ‖w‖².
  const Eigen::VectorXd* r = &residual_;
  std::array<const Matrix6X*, 2> jac = foot_jacobian;
  if (!mimic_.empty()) {  // independent coordinates: δq_m = k δq_l
    scratch_ = residual_;
    for (std::size_t f = 0; f < 2; ++f) {
      jac_fold_[f] = *foot_jacobian[f];
      jac[f] = &jac_fold_[f];
    }
    for (const Mimic& m : mimic_) {
      scratch_(m.leader_v) += m.multiplier * scratch_(m.v);
      scratch_(m.v) = 0.0;
      for (auto& j : jac_fold_) {
        j.col(m.leader_v) += m.multiplier * j.col(m.v);
        j.col(m.v).setZero();
      }
    }
    r = &scratch_;
  }
  const Matrix6X& jl = *jac[0];
  const Matrix6X& jr = *jac[1];
  Eigen::Matrix<double, 12, 12> n;
  n.topLeftCorner<6, 6>().noalias() = jl.lazyProduct(jl.transpose());
  n.topRightCorner<6, 6>().noalias() = jl.lazyProduct(jr.transpose());
  n.bottomLeftCorner<6, 6>() = n.topRightCorner<6, 6>().transpose();
  n.bottomRightCorner<6, 6>().noalias() = jr.lazyProduct(jr.transpose());
  Eigen::Matrix<double, 12, 1> rhs;
  rhs.head<6>().noalias() = jl.lazyProduct(*r);
  rhs.tail<6>().noalias() = jr.lazyProduct(*r);
  const double damping = params_.wrench_damping * (n.trace() / 12.0) + 1e-12;
  n.diagonal().array() += damping;
  const Eigen::LDLT<Eigen::Matrix<double, 12, 12>> ldlt(n);
  const Eigen::Matrix<double, 12, 1> w = ldlt.solve(rhs);
  if (!w.allFinite()) return;
  wrench_[0] = w.head<6>();
  wrench_[1] = w.tail<6>();

  for (std::size_t f = 0; f < 2; ++f) {
    const Eigen::Matrix3d& rot = sole_rotation[f];
    const Eigen::Vector3d force = rot.transpose() * wrench_[f].head<3>();
    const Eigen::Vector3d moment = rot.transpose() * wrench_[f].tail<3>();
    normal_force_[f] = force.z();
    if (force.z() > 10.0) {
      cop_[f] = Eigen::Vector2d(-moment.y() / force.z(), moment.x() / force.z());
    } else {
      cop_[f].setZero();
    }
    if (contact_[f]) {
      if (force.z() < params_.liftoff_fraction * params_.touchdown_force_n) {
        contact_[f] = false;
        above_[f] = 0;
      }
    } else {
      above_[f] = force.z() > params_.touchdown_force_n ? above_[f] + 1 : 0;
      if (above_[f] >= params_.touchdown_cycles) contact_[f] = true;
    }
  }
}

}  // namespace comand::control
