// Joint-space response of a floating-base robot to a change of generalized force while stance feet
// stay in contact: what a torque that differs from the whole-body QP's one does to the motion.
#pragma once

#include <array>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "control/spatial.hpp"

namespace comand::control {

class ContactResponse {
 public:
  // nv: velocity dimension of the model. Allocates here only.
  explicit ContactResponse(int nv);

  // dqdd (nv) = the acceleration change of the generalized force change dforce (nv) with the feet
  // of `contact` held (their 6-D accelerations unchanged), from
  //   [M  -J^T] [dqdd]   [dforce]
  //   [J   0  ] [df  ] = [  0   ]        (Eq. 1-2 of the paper with the force change)
  // M: mass matrix (nv x nv, full symmetric); jacobian[f]: 6 x nv sole Jacobian of foot f.
  // Returns false (dqdd untouched) when M or J M^-1 J^T is not positive definite.
  // Real-time safe: noexcept, no allocation.
  [[nodiscard]] bool solve(const Eigen::MatrixXd& mass_matrix, const std::array<const Matrix6X*, 2>& jacobian,
                           const std::array<bool, 2>& contact, const Eigen::VectorXd& dforce,
                           Eigen::Ref<Eigen::VectorXd> dqdd) noexcept;

 private:
  using ContactMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 12, 12>;
  using ContactVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 12, 1>;
  Eigen::LLT<Eigen::MatrixXd> mass_llt_;
  Eigen::VectorXd x_;           // nv
  Eigen::MatrixXd minv_jt_;     // nv x 12: M^-1 J^T of the feet in contact
  ContactMatrix jmj_;           // J M^-1 J^T
  Eigen::LDLT<ContactMatrix> jmj_ldlt_;
};

}  // namespace comand::control
