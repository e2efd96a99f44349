#include "control/contact_response.hpp"

namespace comand::control {

ContactResponse::ContactResponse(int nv)
    : mass_llt_(nv), x_(Eigen::VectorXd::Zero(nv)), minv_jt_(Eigen::MatrixXd::Zero(nv, 12)), jmj_(12, 12),
      jmj_ldlt_(12) {}

bool ContactResponse::solve(const Eigen::MatrixXd& mass_matrix, const std::array<const Matrix6X*, 2>& jacobian,
                            const std::array<bool, 2>& contact, const Eigen::VectorXd& dforce,
                            Eigen::Ref<Eigen::VectorXd> dqdd) noexcept {
  // x = M^-1 dforce; df = -(J M^-1 J^T)^-1 J x; dqdd = x + M^-1 J^T df.
  mass_llt_.compute(mass_matrix);
  if (mass_llt_.info() != Eigen::Success) return false;
  x_ = dforce;
  mass_llt_.solveInPlace(x_);
  int k = 0;
  for (std::size_t f = 0; f < 2; ++f) {
    if (!contact[f]) continue;
    minv_jt_.middleCols(k, 6) = jacobian[f]->transpose();
    k += 6;
  }
  if (k > 0) {
    auto y = minv_jt_.leftCols(k);
    mass_llt_.solveInPlace(y);
    jmj_.resize(k, k);
    ContactVector b(k);
    int r = 0;
    for (std::size_t f = 0; f < 2; ++f) {
      if (!contact[f]) continue;
      jmj_.middleRows(r, 6).noalias() = *jacobian[f] * y;
      b.segment(r, 6).noalias() = *jacobian[f] * x_;
      r += 6;
    }
    jmj_ldlt_.compute(jmj_);
    if (jmj_ldlt_.info() != Eigen::Success || !jmj_ldlt_.isPositive()) return false;
    const ContactVector df = jmj_ldlt_.solve(b);
    x_.noalias() -= y * df;
  }
  dqdd = x_;
  return true;
}

}  // namespace comand::control
