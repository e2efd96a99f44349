// Layer 1 whole-body QP on the project's COMAN model.
#include "control/wbc.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand::control {
namespace {

const std::vector<std::string> kLegs = {"LHipSag", "LHipLat",  "LHipYaw", "LKneeSag",
                                        "LAnkLat", "LAnkSag",  "RHipSag", "RHipLat",
                                        "RHipYaw", "RKneeSag", "RAnkLat", "RAnkSag"};

struct Fixture {
  Model model;
  WbcStructure structure;
  Eigen::VectorXd q_nominal;
  std::vector<double> upper_posture;

  Fixture() : model(Model::from_urdf_file(test::source_dir() / "config/robots/coman/coman.urdf")) {
    for (const auto& name : kLegs) structure.leg_joints.push_back(model.joint_id(name));
    for (int j = 0; j < model.num_joints(); ++j) {
      if (std::find(structure.leg_joints.begin(), structure.leg_joints.end(), j) ==
          structure.leg_joints.end()) {
        structure.upper_joints.push_back(j);
      }
    }
    structure.sole_frame = {model.frame_id("l_sole"), model.frame_id("r_sole")};
    structure.sole_center = {Eigen::Vector2d(0.03, 0.0), Eigen::Vector2d(0.03, 0.0)};
    structure.sole_half_size = {Eigen::Vector2d(0.10, 0.05), Eigen::Vector2d(0.10, 0.05)};
    q_nominal = model.neutral_configuration();
    auto set = [&](const char* name, double value) { q_nominal(7 + model.joint_id(name)) = value; };
    for (const char* side : {"L", "R"}) {
      set((std::string(side) + "HipSag").c_str(), -0.3);
      set((std::string(side) + "KneeSag").c_str(), 0.6);
      set((std::string(side) + "AnkSag").c_str(), -0.3);
    }
    for (int j : structure.upper_joints) upper_posture.push_back(q_nominal(7 + j));
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

// Residual of the full equation of motion M q̈ + h − τ − Σ J_iᵀ λ_i at the controller's solution,
// base and leg rows (the upper-body rows differ from it by the posture PD, checked separately).
double eom_residual(const WholeBodyController& wbc, const Eigen::VectorXd& q,
                    const Eigen::VectorXd& v, double upper_kp = 0.0, double upper_kd = 0.0) {
  const Model& model = wbc.model();
  Data data(model);
  EXPECT_EQ(compute_all_terms(model, data, q, v), DynamicsStatus::ok);
  Eigen::VectorXd tau_full = Eigen::VectorXd::Zero(model.nv());
  tau_full.tail(model.num_joints()) = wbc.torque();
  Eigen::VectorXd residual =
      data.mass_matrix() * wbc.joint_acceleration() + data.nonlinear_effects() - tau_full;
  // The joints' damping and friction (URDF <dynamics>), which the controller compensates.
  residual.tail(model.num_joints()) += wbc.passive_torque();
  const WbcStructure& s = fixture().structure;
  for (int f = 0; f < kNumFeet; ++f) {
    Matrix6X jac(6, model.nv());
    EXPECT_EQ(
        frame_jacobian(model, data, s.sole_frame[f], ReferenceFrame::local_world_aligned, jac),
        DynamicsStatus::ok);
    const Vector3 r = data.frame_placement(s.sole_frame[f]).rotation *
                      Vector3(s.sole_center[f].x(), s.sole_center[f].y(), 0);
    jac.topRows<3>() -= skew(r) * jac.bottomRows<3>();
    residual -= jac.transpose() * wbc.contact_wrench(f);
  }
  // Upper rows: τ_U = (M q̈ + h − Jᵀλ)_U + PD, so the residual there is −PD (unclamped here).
  for (std::size_t i = 0; i < s.upper_joints.size(); ++i) {
    const int j = s.upper_joints[i];
    const double pd = upper_kp * (fixture().upper_posture[i] - q(7 + j)) - upper_kd * v(6 + j);
    residual(6 + j) += pd;
  }
  return residual.cwiseAbs().maxCoeff();
}

// Checks every contact inequality on the solution; returns the worst violation.
double contact_violation(const WholeBodyController& wbc, const WbcParams& p, const WbcTask& task) {
  const WbcStructure& s = fixture().structure;
  double worst = 0;
  for (int f = 0; f < kNumFeet; ++f) {
    const auto& w = wbc.contact_wrench(f);
    if (!task.contact[f]) {
      worst = std::max(worst, w.norm());
      continue;
    }
    const Matrix3 rt = wbc.foot_pose(f).rotation.transpose();
    const Vector3 force = rt * w.head<3>(), moment = rt * w.tail<3>();
    const double fz = force.z();
    const double hx = s.sole_half_size[f].x() - p.cop_margin_m,
                 hy = s.sole_half_size[f].y() - p.cop_margin_m;
    worst =
        std::max({worst, p.min_normal_force_n - fz, std::abs(force.x()) - p.friction_mu * fz,
                  std::abs(force.y()) - p.friction_mu * fz, std::abs(moment.y()) - hx * fz,
                  std::abs(moment.x()) - hy * fz, std::abs(moment.z()) - p.yaw_friction_mu * fz});
  }
  return worst;
}

TEST(WholeBodyController, StaticStandingIsGravityCompensation) {
  Fixture& fx = fixture();
  WbcParams p;
  WholeBodyController wbc(fx.model, fx.structure, p);
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk)
      << to_string(wbc.qp_status());
  const double mg = fx.model.total_mass() * 9.81;
  const Vector3 total = wbc.contact_wrench(0).head<3>() + wbc.contact_wrench(1).head<3>();
  EXPECT_NEAR(total.z(), mg, 1e-6 * mg);
  EXPECT_NEAR(total.head<2>().norm(), 0.0, 1e-6 * mg);
  EXPECT_LT(wbc.com_slack().norm(), 1e-6 * mg);
  // No CoM acceleration; only a small internal motion of the closed chain, traded by the QP
  // against the torque cost, remains.
  {
    Data d(fx.model);
    ASSERT_EQ(compute_all_terms(fx.model, d, fx.q_nominal, v), DynamicsStatus::ok);
    EXPECT_LT((d.com_jacobian() * wbc.joint_acceleration()).norm(), 1e-6);
  }
  EXPECT_LT(wbc.joint_acceleration().norm(), 1e-2);
  EXPECT_LT(eom_residual(wbc, fx.q_nominal, v), 1e-8);
  // With q̈ ≈ 0 the torques are the generalized gravity minus the contact forces' share.
  Data data(fx.model);
  ASSERT_EQ(generalized_gravity(fx.model, data, fx.q_nominal), DynamicsStatus::ok);
  Eigen::VectorXd tau_static = data.generalized_gravity().tail(fx.model.num_joints());
  ASSERT_EQ(forward_kinematics(fx.model, data, fx.q_nominal), DynamicsStatus::ok);
  for (int f = 0; f < kNumFeet; ++f) {
    Matrix6X jac(6, fx.model.nv());
    ASSERT_EQ(frame_jacobian(fx.model, data, fx.structure.sole_frame[f],
                             ReferenceFrame::local_world_aligned, jac),
              DynamicsStatus::ok);
    const Vector3 r =
        data.frame_placement(fx.structure.sole_frame[f]).rotation * Vector3(0.03, 0, 0);
    jac.topRows<3>() -= skew(r) * jac.bottomRows<3>();
    tau_static -= (jac.transpose() * wbc.contact_wrench(f)).tail(fx.model.num_joints());
  }
  EXPECT_LT((wbc.torque() - tau_static).cwiseAbs().maxCoeff(), 1e-3);
  // Both feet carry weight, the CoM being between them.
  EXPECT_GT(wbc.contact_wrench(0).z(), 0.25 * mg);
  EXPECT_GT(wbc.contact_wrench(1).z(), 0.25 * mg);
}

TEST(WholeBodyController, DoubleSupportLoadsTheFootNearerTheCoMMore) {
  Fixture& fx = fixture();
  WholeBodyController wbc(fx.model, fx.structure, WbcParams{});
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  task.support_weight = {0.8, 0.2};
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  const double left = wbc.contact_wrench(0).z(), right = wbc.contact_wrench(1).z();
  task.support_weight = {0.2, 0.8};
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  EXPECT_GT(left, wbc.contact_wrench(0).z() + 1.0);
  EXPECT_LT(right, wbc.contact_wrench(1).z() - 1.0);
}

TEST(WholeBodyController, EveryConstraintHoldsAtRandomStatesAndTasks) {
  Fixture& fx = fixture();
  WbcParams p;
  // The random states give every coordinate 0.3 rad/s, so the "stance" feet move at up to ~1 m/s;
  // the default k_d (70 /s) then asks for accelerations whose reaction saturates upper-body
  // torques, which are clamped after the QP (not constrained in it: docs/walking.md), and the EoM
  // residual below measures that clamp. The constraints are checked at the old k_d.
  p.stance_damping = 10.0;
  WholeBodyController wbc(fx.model, fx.structure, p);
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int solved = 0;
  for (int trial = 0; trial < 60; ++trial) {
    Eigen::VectorXd q = fx.q_nominal;
    for (int j : fx.structure.leg_joints) q(7 + j) += 0.15 * u(rng);
    Eigen::Quaterniond base(
        Eigen::AngleAxisd(0.1 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()));
    q.segment<4>(3) = base.coeffs();
    Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
    for (int k = 0; k < fx.model.nv(); ++k) v(k) = 0.3 * u(rng);
    WbcTask task;
    const int mode = trial % 3;  // double, left, right support
    task.contact = {mode != 2, mode != 1};
    task.com_acc = {2.0 * u(rng), 2.0 * u(rng), 1.0 * u(rng)};
    task.base_angular_acc = {5.0 * u(rng), 5.0 * u(rng), 5.0 * u(rng)};
    for (int f = 0; f < kNumFeet; ++f) {
      if (!task.contact[f]) {
        for (int c = 0; c < 6; ++c) task.foot_acc[f](c) = 3.0 * u(rng);
      }
    }
    task.support_weight = {0.5 + 0.4 * u(rng), 0.0};
    task.support_weight[1] = 1.0 - task.support_weight[0];
    const WbcStatus st = wbc.update(q, v, task, fx.upper_posture);
    ASSERT_EQ(st, WbcStatus::kOk) << "trial " << trial << ": " << to_string(wbc.qp_status());
    ++solved;
    EXPECT_LT(contact_violation(wbc, p, task), 1e-7) << "trial " << trial;
    for (int j : fx.structure.leg_joints) {
      EXPECT_LE(std::abs(wbc.torque()(j)), wbc.torque_limit()(j) + 1e-7) << "trial " << trial;
    }
    EXPECT_LT(eom_residual(wbc, q, v, p.upper_kp, p.upper_kd), 1e-7) << "trial " << trial;
    EXPECT_LT(wbc.qp_info().kkt.max(), 1e-6) << "trial " << trial;
  }
  EXPECT_EQ(solved, 60);
}

// Upper-body drives commanded at a divided rate hold their last torque between slots: with
// fix_held_torques the QP takes those torques as given, so its solution is the motion that the held
// torques and the computed ones produce together (full EoM, held rows included), and the contact
// constraints hold for it. The free upper joints keep their posture accelerations.
TEST(WholeBodyController, HeldUpperBodyTorquesAreFixedAndTheContactsHold) {
  Fixture& fx = fixture();
  WbcParams p;
  p.stance_damping = 10.0;  // as in EveryConstraintHoldsAtRandomStatesAndTasks
  p.fix_held_torques = true;
  WholeBodyController wbc(fx.model, fx.structure, p);
  WbcParams off = p;
  off.fix_held_torques = false;
  WholeBodyController free_wbc(fx.model, fx.structure, off);
  const int nj = fx.model.num_joints();
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<std::uint8_t> commanded(static_cast<std::size_t>(nj), 1);
  std::vector<double> held(static_cast<std::size_t>(nj), 0.0);
  double largest_change = 0.0;
  for (int trial = 0; trial < 30; ++trial) {
    Eigen::VectorXd q = fx.q_nominal;
    for (int j : fx.structure.leg_joints) q(7 + j) += 0.15 * u(rng);
    for (int j : fx.structure.upper_joints) q(7 + j) += 0.2 * u(rng);
    q.segment<4>(3) = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * u(rng), Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized())).coeffs();
    Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
    for (int k = 0; k < fx.model.nv(); ++k) v(k) = 0.3 * u(rng);
    WbcTask task;
    const int mode = trial % 3;
    task.contact = {mode != 2, mode != 1};
    task.com_acc = {1.0 * u(rng), 1.0 * u(rng), 0.5 * u(rng)};
    for (int f = 0; f < kNumFeet; ++f)
      if (!task.contact[f])
        for (int c = 0; c < 6; ++c) task.foot_acc[f](c) = 3.0 * u(rng);
    // The torques of the joints free this cycle, and for the held ones (about half, at random) a
    // held torque: what the free solve computes for them plus up to ±30 % of their effort limit.
    ASSERT_EQ(free_wbc.update(q, v, task, fx.upper_posture), WbcStatus::kOk);
    int n_held = 0;
    for (int j : fx.structure.upper_joints) {
      const auto ju = static_cast<std::size_t>(j);
      commanded[ju] = u(rng) < 0.0 ? 0 : 1;
      const double lim = free_wbc.torque_limit()(j);
      held[ju] = std::clamp(free_wbc.torque()(j) + 0.3 * lim * u(rng), -lim, lim);
      n_held += commanded[ju] == 0 ? 1 : 0;
    }
    ASSERT_EQ(wbc.prepare(q, v), WbcStatus::kOk);
    ASSERT_EQ(wbc.solve(task, fx.upper_posture, WbcHeldTorques{commanded, held}), WbcStatus::kOk)
        << "trial " << trial << ": " << to_string(wbc.qp_status());
    EXPECT_EQ(wbc.held_joints(), n_held);
    for (int j : fx.structure.upper_joints) {
      const auto ju = static_cast<std::size_t>(j);
      const int vi = 6 + j;
      if (commanded[ju] == 0) {
        EXPECT_NEAR(wbc.torque()(j), held[ju], 1e-7) << "trial " << trial << " joint " << j;
      } else {
        const auto i = static_cast<std::size_t>(std::find(fx.structure.upper_joints.begin(), fx.structure.upper_joints.end(), j) -
                                                fx.structure.upper_joints.begin());
        EXPECT_NEAR(wbc.joint_acceleration()(vi), p.upper_acc_kp * (fx.upper_posture[i] - q(7 + j)) - p.upper_acc_kd * v(vi), 1e-9);
      }
    }
    // The full equation of motion with the held torques in their rows, and every contact
    // inequality and leg torque limit, at the solution.
    EXPECT_LT(eom_residual(wbc, q, v), 1e-7) << "trial " << trial;
    EXPECT_LT(contact_violation(wbc, p, task), 1e-7) << "trial " << trial;
    for (int j : fx.structure.leg_joints) EXPECT_LE(std::abs(wbc.torque()(j)), wbc.torque_limit()(j) + 1e-7);
    EXPECT_LT(wbc.qp_info().kkt.max(), 1e-6) << "trial " << trial;
    // The stance feet stay on the ground under the torques that act: the soft no-slip rows' slack
    // stays small (the free solve uses up to 2e-3 at these random states, 10 /s × 0.3-1 m/s asked).
    EXPECT_LT(wbc.stance_slack(), 0.1) << "trial " << trial;
    largest_change = std::max(largest_change, (wbc.contact_wrench(0) + wbc.contact_wrench(1) - free_wbc.contact_wrench(0) -
                                               free_wbc.contact_wrench(1)).norm());
  }
  // The held torques move the contact wrenches the QP plans (it did plan around them).
  EXPECT_GT(largest_change, 1.0);
  // Off, or without a held joint, the solve is the free one.
  std::fill(commanded.begin(), commanded.end(), std::uint8_t{1});
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  ASSERT_EQ(wbc.prepare(fx.q_nominal, v), WbcStatus::kOk);
  ASSERT_EQ(wbc.solve(WbcTask{}, fx.upper_posture, WbcHeldTorques{commanded, held}), WbcStatus::kOk);
  EXPECT_EQ(wbc.held_joints(), 0);
  ASSERT_EQ(free_wbc.update(fx.q_nominal, v, WbcTask{}, fx.upper_posture), WbcStatus::kOk);
  EXPECT_LT((wbc.torque() - free_wbc.torque()).cwiseAbs().maxCoeff(), 1e-9);
}

// robot.yaml may give each foot its own contact rectangle: the CoP of each foot stays in its own.
TEST(WholeBodyController, EachFootKeepsItsCopInsideItsOwnRectangle) {
  Fixture& fx = fixture();
  WbcStructure st = fx.structure;
  st.sole_center[1] = {0.01, 0.0};     // the right foot: a short rectangle, shifted back
  st.sole_half_size[1] = {0.03, 0.03};
  const WbcParams p;
  WholeBodyController wbc(fx.model, st, p);
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  std::array<double, kNumFeet> largest_cop_x{};
  for (int f = 0; f < kNumFeet; ++f) {
    for (const double ax : {-3.0, 3.0}) {
      WbcTask task;
      task.contact = {f == 0, f == 1};
      task.com_acc = {ax, 0.0, 0.0};
      ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
      const Matrix3 rt = wbc.foot_pose(f).rotation.transpose();
      const Vector3 force = rt * wbc.contact_wrench(f).head<3>(), moment = rt * wbc.contact_wrench(f).tail<3>();
      ASSERT_GT(force.z(), 0.0);
      const double cop_x = -moment.y() / force.z(), cop_y = moment.x() / force.z();  // from the rectangle centre
      EXPECT_LE(std::abs(cop_x), st.sole_half_size[f].x() - p.cop_margin_m + 1e-7) << "foot " << f << " a_x " << ax;
      EXPECT_LE(std::abs(cop_y), st.sole_half_size[f].y() - p.cop_margin_m + 1e-7) << "foot " << f << " a_x " << ax;
      largest_cop_x[f] = std::max(largest_cop_x[f], std::abs(cop_x));
    }
  }
  // The demand drives both CoPs to their bounds: the left one beyond the right rectangle's.
  EXPECT_NEAR(largest_cop_x[1], st.sole_half_size[1].x() - p.cop_margin_m, 1e-6);
  EXPECT_GT(largest_cop_x[0], st.sole_half_size[1].x() + 0.02);
}

TEST(WholeBodyController, InfeasibleCoMAccelerationIsAbsorbedBySlack) {
  Fixture& fx = fixture();
  WbcParams p;
  WholeBodyController wbc(fx.model, fx.structure, p);
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  task.com_acc = {20.0, -15.0, 0.0};  // far beyond μ g
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  EXPECT_GT(wbc.com_slack().head<2>().norm(), 100.0);  // N: most of the demand is not met
  EXPECT_LT(contact_violation(wbc, p, task), 1e-7);
  // The feasible part is pushed to the friction limit in the demanded direction.
  const Vector3 total = wbc.contact_wrench(0).head<3>() + wbc.contact_wrench(1).head<3>();
  EXPECT_GT(total.x(), 0.5 * p.friction_mu * total.z());
  EXPECT_LT(total.y(), -0.5 * p.friction_mu * total.z());
}

TEST(WholeBodyController, TorqueLimitsAreNeverExceeded) {
  Fixture& fx = fixture();
  WbcParams p;
  WholeBodyController free_wbc(fx.model, fx.structure, p);
  Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  task.contact = {false, true};  // single support on the right foot
  task.com_acc = {0.0, -1.0, 0.0};
  task.foot_acc[0] << 0.0, 0.0, 2.0, 0.0, 0.0, 0.0;
  ASSERT_EQ(free_wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  double max_ratio = 0;
  for (int j : fx.structure.leg_joints) {
    max_ratio = std::max(max_ratio, std::abs(free_wbc.torque()(j)) / free_wbc.torque_limit()(j));
  }
  ASSERT_GT(max_ratio, 0.05);
  // Cap the limits below what the unconstrained solution used: some torque sits on its bound.
  p.torque_limit_scale = std::max(0.05, 0.85 * max_ratio);
  WholeBodyController wbc(fx.model, fx.structure, p);
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk)
      << to_string(wbc.qp_status());
  double at_bound = 0;
  for (int j : fx.structure.leg_joints) {
    const double ratio = std::abs(wbc.torque()(j)) / wbc.torque_limit()(j);
    EXPECT_LE(ratio, 1.0 + 1e-9);
    at_bound = std::max(at_bound, ratio);
  }
  EXPECT_NEAR(at_bound, 1.0, 1e-6);
}

// Issue 12 (no avoidable damping): when the limits cannot hold the stance foot still, the hard
// no-slip equality makes the QP infeasible; the stance slack keeps it feasible, every limit still
// holds and the foot is asked to accelerate as little as possible.
TEST(WholeBodyController, StanceSlackKeepsTheQpFeasibleWhenTheFootCannotBeHeld) {
  Fixture& fx = fixture();
  Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  task.contact = {false, true};  // single support on the right foot
  // With 5 % of the torque limits the legs can neither hold the robot still nor let the foot
  // carry 200 N inside the CoP and friction bounds.
  WbcParams p;
  p.min_normal_force_n = 200.0;
  p.torque_limit_scale = 0.05;
  p.cop_margin_m = 0.04;
  p.w_stance_slack = 0.0;
  WholeBodyController hard(fx.model, fx.structure, p);
  EXPECT_EQ(hard.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kQpFailed);
  p.w_stance_slack = WbcParams{}.w_stance_slack;
  WholeBodyController soft(fx.model, fx.structure, p);
  ASSERT_EQ(soft.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk)
      << to_string(soft.qp_status());
  EXPECT_GT(soft.stance_slack(), 1e-3);
  for (int j : fx.structure.leg_joints) {
    EXPECT_LE(std::abs(soft.torque()(j)), soft.torque_limit()(j) * (1.0 + 1e-9));
  }
  EXPECT_GE(soft.contact_wrench(1)(2), p.min_normal_force_n - 1e-6);
  // In a feasible case the slack stays (numerically) unused.
  WholeBodyController normal(fx.model, fx.structure, WbcParams{});
  ASSERT_EQ(normal.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  EXPECT_LT(normal.stance_slack(), 1e-3);
}

// Issue 13: the QP work per control cycle is bounded by wbc.qp_max_iterations; a solve that needs
// more active-set changes fails (and the supervisor counts it) instead of running on.
TEST(WholeBodyController, IterationCapBoundsTheSolveAndFailsBeyondIt) {
  Fixture& fx = fixture();
  Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask task;
  task.contact = {false, true};
  task.com_acc = {0.0, -1.0, 0.0};
  task.foot_acc[0] << 0.0, 0.0, 2.0, 0.0, 0.0, 0.0;
  WbcParams p;
  p.torque_limit_scale = 0.3;  // some limits bind: the active set changes
  WholeBodyController wbc(fx.model, fx.structure, p);
  ASSERT_EQ(wbc.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  const int needed = wbc.qp_info().iterations;
  ASSERT_GE(needed, 2) << "the case must need several active-set changes";
  p.qp_max_iterations = needed;
  WholeBodyController enough(fx.model, fx.structure, p);
  EXPECT_EQ(enough.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kOk);
  p.qp_max_iterations = needed - 1;
  WholeBodyController capped(fx.model, fx.structure, p);
  EXPECT_EQ(capped.update(fx.q_nominal, v, task, fx.upper_posture), WbcStatus::kQpFailed);
  EXPECT_EQ(capped.qp_status(), qp::QpStatus::kIterationLimit);
  p.qp_max_iterations = 0;
  EXPECT_THROW(WholeBodyController(fx.model, fx.structure, p), std::invalid_argument);
}

TEST(WholeBodyController, UpdateDoesNotAllocate) {
  Fixture& fx = fixture();
  WholeBodyController wbc(fx.model, fx.structure, WbcParams{});
  Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask ds, ss;
  ss.contact = {true, false};
  ASSERT_EQ(wbc.update(fx.q_nominal, v, ds, fx.upper_posture), WbcStatus::kOk);
  ASSERT_EQ(wbc.update(fx.q_nominal, v, ss, fx.upper_posture), WbcStatus::kOk)
      << to_string(wbc.qp_status()) << " iterations " << wbc.qp_info().iterations;
  test::AllocationCounter counter;
  for (int k = 0; k < 20; ++k) {
    v(6 + fx.structure.leg_joints[0]) = 0.01 * k;
    ASSERT_EQ(wbc.update(fx.q_nominal, v, k % 2 ? ss : ds, fx.upper_posture), WbcStatus::kOk);
  }
  EXPECT_EQ(counter.count(), 0U);
  // With held upper-body torques (half of the upper joints between their slots).
  WbcParams p;
  p.fix_held_torques = true;
  wbc.set_params(p);
  const auto nj = static_cast<std::size_t>(fx.model.num_joints());
  std::vector<std::uint8_t> commanded(nj, 1);
  std::vector<double> held(nj, 0.0);
  for (std::size_t i = 0; i < fx.structure.upper_joints.size(); i += 2) {
    commanded[static_cast<std::size_t>(fx.structure.upper_joints[i])] = 0;
    held[static_cast<std::size_t>(fx.structure.upper_joints[i])] = 0.5;
  }
  test::AllocationCounter held_counter;
  for (int k = 0; k < 20; ++k) {
    v(6 + fx.structure.leg_joints[0]) = 0.01 * k;
    ASSERT_EQ(wbc.prepare(fx.q_nominal, v), WbcStatus::kOk);
    ASSERT_EQ(wbc.solve(k % 2 ? ss : ds, fx.upper_posture, WbcHeldTorques{commanded, held}), WbcStatus::kOk);
    ASSERT_GT(wbc.held_joints(), 0);
  }
  EXPECT_EQ(held_counter.count(), 0U);
}

TEST(WholeBodyController, ReportsNoContactAndBadInput) {
  Fixture& fx = fixture();
  WholeBodyController wbc(fx.model, fx.structure, WbcParams{});
  Eigen::VectorXd v = Eigen::VectorXd::Zero(fx.model.nv());
  WbcTask flight;
  flight.contact = {false, false};
  EXPECT_EQ(wbc.update(fx.q_nominal, v, flight, fx.upper_posture), WbcStatus::kNoContact);
  Eigen::VectorXd bad_q = fx.q_nominal;
  bad_q.segment<4>(3).setZero();
  EXPECT_EQ(wbc.update(bad_q, v, WbcTask{}, fx.upper_posture), WbcStatus::kDynamicsError);
  std::vector<double> short_posture(2, 0.0);
  EXPECT_EQ(wbc.update(fx.q_nominal, v, WbcTask{}, short_posture), WbcStatus::kDynamicsError);
}

TEST(WholeBodyController, RejectsInconsistentStructureAndParameters) {
  Fixture& fx = fixture();
  WbcStructure s = fx.structure;
  s.upper_joints.push_back(s.leg_joints[0]);
  EXPECT_THROW(WholeBodyController(fx.model, s, WbcParams{}), std::invalid_argument);
  s = fx.structure;
  s.upper_joints.pop_back();
  EXPECT_THROW(WholeBodyController(fx.model, s, WbcParams{}), std::invalid_argument);
  WbcParams p;
  p.friction_mu = -0.1;
  try {
    WholeBodyController wbc(fx.model, fx.structure, p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("friction_mu"), std::string::npos);
  }
}

}  // namespace
}  // namespace comand::control
