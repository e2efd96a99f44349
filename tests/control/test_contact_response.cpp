// The joint-space response to a generalized force change with stance feet held
// (control/contact_response.*): what a drive's held torque does to the QP's commanded motion.
#include "control/contact_response.hpp"

#include <gtest/gtest.h>

#include "control/dynamics.hpp"
#include "control/robot_description.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand::control {
namespace {

struct Case {
  Eigen::MatrixXd m;
  std::array<Matrix6X, 2> jac;
  int nv = 0;
  int nj = 0;
};

// COMAN at its nominal posture, moving (so M and J are those of a general state).
Case coman_case() {
  static const Robot rb = load_robot(test::source_dir() / "config/robots/coman/robot.yaml");
  const Model& model = rb.model;
  Data data(model);
  Eigen::VectorXd q = rb.indices.nominal_q;
  for (int j = 0; j < model.num_joints(); ++j) q(7 + j) += 0.05 * std::sin(1.3 * j);
  const Eigen::VectorXd v = Eigen::VectorXd::LinSpaced(model.nv(), -0.4, 0.6);
  Case c;
  c.nv = model.nv();
  c.nj = model.num_joints();
  EXPECT_EQ(compute_all_terms(model, data, q, v), DynamicsStatus::ok);
  c.m = data.mass_matrix();
  for (int f = 0; f < 2; ++f) {
    c.jac[f].resize(6, model.nv());
    EXPECT_EQ(frame_jacobian(model, data, rb.indices.sole_frames[f], ReferenceFrame::local_world_aligned, c.jac[f]),
              DynamicsStatus::ok);
  }
  return c;
}

// An upper-body torque change (what a drive commanded at a divided rate holds).
Eigen::VectorXd upper_body_force(const Case& c) {
  Eigen::VectorXd force = Eigen::VectorXd::Zero(c.nv);
  for (int j = 12; j < c.nj; ++j) force(6 + j) = 0.7 * std::cos(0.9 * j);
  return force;
}

TEST(ContactResponse, HoldsTheStanceFeetAndSatisfiesTheEquationOfMotion) {
  const Case c = coman_case();
  const Eigen::VectorXd force = upper_body_force(c);
  ContactResponse response(c.nv);
  for (const std::array<bool, 2> contact : {std::array<bool, 2>{true, true}, std::array<bool, 2>{true, false},
                                            std::array<bool, 2>{false, true}}) {
    Eigen::VectorXd dqdd = Eigen::VectorXd::Zero(c.nv);
    ASSERT_TRUE(response.solve(c.m, {&c.jac[0], &c.jac[1]}, contact, force, dqdd));
    // Stance feet do not accelerate; M dqdd - dforce is a contact wrench J^T df (least squares
    // residual zero) and the swing foot moves.
    Eigen::MatrixXd jt(c.nv, 0);
    for (int f = 0; f < 2; ++f) {
      if (!contact[static_cast<std::size_t>(f)]) {
        EXPECT_GT((c.jac[f] * dqdd).norm(), 1e-3) << "foot " << f;
        continue;
      }
      EXPECT_LT((c.jac[f] * dqdd).norm(), 1e-9) << "foot " << f;
      jt.conservativeResize(c.nv, jt.cols() + 6);
      jt.rightCols(6) = c.jac[f].transpose();
    }
    const Eigen::VectorXd r = c.m * dqdd - force;
    const Eigen::VectorXd df = jt.colPivHouseholderQr().solve(r);
    EXPECT_LT((jt * df - r).norm(), 1e-9 * (1.0 + r.norm()));
    EXPECT_GT(dqdd.norm(), 1e-3);
  }
}

TEST(ContactResponse, WithoutContactItIsTheFreeFloatingResponse) {
  const Case c = coman_case();
  const Eigen::VectorXd force = upper_body_force(c);
  ContactResponse response(c.nv);
  Eigen::VectorXd dqdd = Eigen::VectorXd::Zero(c.nv);
  ASSERT_TRUE(response.solve(c.m, {&c.jac[0], &c.jac[1]}, {false, false}, force, dqdd));
  EXPECT_LT((c.m * dqdd - force).norm(), 1e-9);
}

TEST(ContactResponse, RefusesASingularMassMatrixAndDoesNotAllocate) {
  const Case c = coman_case();
  const Eigen::VectorXd force = upper_body_force(c);
  ContactResponse response(c.nv);
  Eigen::VectorXd dqdd = Eigen::VectorXd::Constant(c.nv, 7.0);
  const Eigen::MatrixXd singular = Eigen::MatrixXd::Zero(c.nv, c.nv);
  {
    test::AllocationCounter counter;
    EXPECT_FALSE(response.solve(singular, {&c.jac[0], &c.jac[1]}, {true, true}, force, dqdd));
    EXPECT_EQ(dqdd, Eigen::VectorXd::Constant(c.nv, 7.0));  // untouched
    EXPECT_TRUE(response.solve(c.m, {&c.jac[0], &c.jac[1]}, {true, true}, force, dqdd));
    EXPECT_TRUE(response.solve(c.m, {&c.jac[0], &c.jac[1]}, {true, false}, force, dqdd));
    EXPECT_EQ(counter.count(), 0U);
  }
}

}  // namespace
}  // namespace comand::control
