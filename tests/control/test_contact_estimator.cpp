// Contact estimation from joint torques and the model (control/contact_estimator.*, issue 12):
// a momentum observer and the split of the external generalized force into foot wrenches.
#include "control/contact_estimator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "control/dynamics.hpp"
#include "control/robot_description.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand::control {
namespace {

const Robot& robot() {
  static const Robot r = load_robot(test::source_dir() / "config/robots/coman/robot.yaml");
  return r;
}

using Matrix6X = ContactEstimator::Matrix6X;
using Wrench = ContactEstimator::Vector6;

// Static robot at the nominal posture with given foot wrenches (world axes, at the sole origins):
// the joint torques that hold it, τ = (h − Jᵀw)_joints, with the base rows balanced by choosing
// the wrenches consistently (least squares on the base rows around the requested split).
struct StaticCase {
  Eigen::MatrixXd m;
  Eigen::VectorXd h;
  Eigen::VectorXd v;
  Eigen::VectorXd tau;
  std::array<Matrix6X, 2> jac;
  std::array<Eigen::Matrix3d, 2> rot;
  std::array<Wrench, 2> wrench;
};

StaticCase static_case(double left_share) {
  const Robot& rb = robot();
  const Model& model = rb.model;
  Data data(model);
  const Eigen::VectorXd q = rb.indices.nominal_q;
  StaticCase c;
  c.v = Eigen::VectorXd::Zero(model.nv());
  EXPECT_EQ(compute_all_terms(model, data, q, c.v), DynamicsStatus::ok);
  c.m = data.mass_matrix();
  c.h = data.nonlinear_effects();
  for (int f = 0; f < 2; ++f) {
    c.jac[f].resize(6, model.nv());
    EXPECT_EQ(frame_jacobian(model, data, rb.indices.sole_frames[f], ReferenceFrame::local_world_aligned,
                             c.jac[f]),
              DynamicsStatus::ok);
    c.rot[f] = data.frame_placement(rb.indices.sole_frames[f]).rotation;
  }
  // Base rows: h_b = J_Lbᵀ w_L + J_Rbᵀ w_R. Vertical forces split by left_share, the rest
  // (moments) solved for.
  const double weight = model.total_mass() * 9.81;
  Eigen::Matrix<double, 6, 12> a;
  a.leftCols<6>() = c.jac[0].leftCols<6>().transpose();
  a.rightCols<6>() = c.jac[1].leftCols<6>().transpose();
  Eigen::Matrix<double, 12, 1> w0 = Eigen::Matrix<double, 12, 1>::Zero();
  w0(2) = left_share * weight;
  w0(8) = (1.0 - left_share) * weight;
  const Eigen::Matrix<double, 6, 1> residual = c.h.head<6>() - a * w0;
  // Minimal correction in the moments of the loaded feet only.
  if (left_share > 0.0 && left_share < 1.0) {
    Eigen::Matrix<double, 6, 6> am;
    am.leftCols<3>() = a.middleCols<3>(3);
    am.rightCols<3>() = a.middleCols<3>(9);
    const Eigen::Matrix<double, 6, 1> dm = am.completeOrthogonalDecomposition().solve(residual);
    w0.segment<3>(3) += dm.head<3>();
    w0.segment<3>(9) += dm.tail<3>();
  } else {
    const int o = left_share == 1.0 ? 3 : 9;
    const Eigen::Matrix<double, 6, 3> am = a.middleCols<3>(o);
    w0.segment<3>(o) += am.colPivHouseholderQr().solve(residual);
  }
  c.wrench = {w0.head<6>(), w0.tail<6>()};
  const Eigen::VectorXd tau_full =
      c.h - c.jac[0].transpose() * c.wrench[0] - c.jac[1].transpose() * c.wrench[1];
  c.tau = tau_full.tail(model.nv() - 6);
  return c;
}

TEST(ContactEstimator, RecoversTheFootWrenchesOfAStaticRobot) {
  const StaticCase c = static_case(0.3);
  // The case itself: base rows balanced (the robot would stay still).
  const Eigen::VectorXd tau_ext = c.jac[0].transpose() * c.wrench[0] + c.jac[1].transpose() * c.wrench[1];
  ASSERT_LT((c.h.head<6>() - tau_ext.head<6>()).norm(), 1e-9);
  ContactEstimator est(robot().model.nv(), ContactEstimatorParams{});
  est.reset(c.m, c.v);
  for (int k = 0; k < 300; ++k)
    est.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);
  ASSERT_TRUE(est.ready());
  // After 0.3 s (18 observer time constants) the residual equals τ_ext and the fit is exact.
  EXPECT_LT((est.residual() - tau_ext).norm(), 1e-6 * tau_ext.norm());
  for (int f = 0; f < 2; ++f) {
    EXPECT_LT((est.wrench(f) - c.wrench[f]).norm(), 1e-3 * c.wrench[f].norm() + 1e-6) << f;
    EXPECT_NEAR(est.normal_force(f), (c.rot[f].transpose() * c.wrench[f].head<3>()).z(), 0.1) << f;
    EXPECT_TRUE(est.in_contact(f));
  }
  // A first-order low-pass: after one time constant about 63 % of a step in τ_ext.
  ContactEstimator fresh(robot().model.nv(), ContactEstimatorParams{});
  fresh.reset(c.m, c.v);
  const int tc = static_cast<int>(std::lround(1.0 / ContactEstimatorParams{}.observer_gain / 0.001));
  for (int k = 0; k < tc; ++k)
    fresh.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);
  const double ratio = fresh.residual().dot(tau_ext) / tau_ext.squaredNorm();
  EXPECT_NEAR(ratio, 1.0 - std::exp(-1.0), 0.03);
}

TEST(ContactEstimator, DetectsLiftOffAndTouchdownWithHysteresis) {
  const StaticCase both = static_case(0.5);
  const StaticCase right_only = static_case(0.0);
  for (const StaticCase* c : {&both, &right_only}) {
    const Eigen::VectorXd ext = c->jac[0].transpose() * c->wrench[0] + c->jac[1].transpose() * c->wrench[1];
    ASSERT_LT((c->h.head<6>() - ext.head<6>()).norm(), 1e-9);  // a static case
  }
  ContactEstimatorParams p;
  ContactEstimator est(robot().model.nv(), p);
  est.reset(both.m, both.v);
  const auto run = [&](const StaticCase& c, int cycles) {
    for (int k = 0; k < cycles; ++k)
      est.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);
  };
  run(both, 200);
  EXPECT_TRUE(est.in_contact(0));
  EXPECT_TRUE(est.in_contact(1));
  run(right_only, 200);  // the left foot is unloaded: lift-off
  EXPECT_FALSE(est.in_contact(0));
  EXPECT_TRUE(est.in_contact(1));
  EXPECT_LT(std::abs(est.normal_force(0)), 1.0);
  // Touchdown needs the force above touchdown_force_n for touchdown_cycles cycles: the observer
  // rises with its time constant, so not in the very first cycles after the load returns.
  run(both, p.touchdown_cycles);
  EXPECT_FALSE(est.in_contact(0));
  run(both, 200);
  EXPECT_TRUE(est.in_contact(0));
}

TEST(ContactEstimator, UpdateDoesNotAllocateAndBadInputChangesNothing) {
  const StaticCase c = static_case(0.5);
  ContactEstimator est(robot().model.nv(), ContactEstimatorParams{});
  est.reset(c.m, c.v);
  for (int k = 0; k < 10; ++k) est.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);
  const Eigen::VectorXd before = est.residual();
  {
    test::AllocationCounter counter;
    for (int k = 0; k < 100; ++k) est.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);
    EXPECT_EQ(counter.count(), 0U);
  }
  const Eigen::VectorXd settled = est.residual();
  const Eigen::VectorXd short_tau = c.tau.head(3);
  est.update(c.m, c.h, c.v, short_tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.001);  // wrong size
  est.update(c.m, c.h, c.v, c.tau, {nullptr, &c.jac[1]}, c.rot, 0.001);          // no Jacobian
  est.update(c.m, c.h, c.v, c.tau, {&c.jac[0], &c.jac[1]}, c.rot, 0.0);          // bad dt
  EXPECT_EQ((est.residual() - settled).norm(), 0.0);
  EXPECT_GT((settled - before).norm(), 0.0);  // the good updates did move it
}

TEST(ContactEstimator, RejectsInvalidParametersByName) {
  const auto message = [](const ContactEstimatorParams& p) {
    try {
      validate(p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  ContactEstimatorParams p;
  p.observer_gain = 0.0;
  EXPECT_NE(message(p).find("observer_gain"), std::string::npos);
  p = {};
  p.liftoff_fraction = 1.5;
  EXPECT_NE(message(p).find("liftoff_fraction"), std::string::npos);
  p = {};
  p.touchdown_cycles = 0;
  EXPECT_NE(message(p).find("touchdown_cycles"), std::string::npos);
  EXPECT_THROW(ContactEstimator(3, ContactEstimatorParams{}), std::invalid_argument);
}

}  // namespace
}  // namespace comand::control
