// Layer 3 footstep MPC (paper Eq. 9-16).
#include "control/footstep_mpc.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>

#include "control/qp/qp_problem.hpp"
#include "control/qp/qp_solver.hpp"
#include "tests/support/alloc_counter.hpp"

namespace comand::control {
namespace {

constexpr double kG = 9.81;

FootstepMpcParams default_params() {
  FootstepMpcParams p;
  p.com_height_m = 0.48;
  p.gravity_mps2 = kG;
  p.step_duration_s = 0.4;
  p.half_step_width_m = 0.08;
  p.horizon = 5;
  return p;
}

// RK4 integration of Eq. 9, one axis.
void integrate_lipm(double& p, double& v, double foot, double omega2, double duration, int steps) {
  const double h = duration / steps;
  for (int k = 0; k < steps; ++k) {
    auto acc = [&](double pos) { return omega2 * (pos - foot); };
    const double k1p = v, k1v = acc(p);
    const double k2p = v + 0.5 * h * k1v, k2v = acc(p + 0.5 * h * k1p);
    const double k3p = v + 0.5 * h * k2v, k3v = acc(p + 0.5 * h * k2p);
    const double k4p = v + h * k3v, k4v = acc(p + h * k3p);
    p += h / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p);
    v += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
  }
}

TEST(Lipm, DiscreteStepMatchesIntegratingEq9) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  const double z0 = 0.48;
  const double tau = lipm_time_constant_s(z0, kG);
  for (int trial = 0; trial < 20; ++trial) {
    const double duration = 0.05 + 0.5 * (u(rng) + 0.3);
    double p = u(rng), v = u(rng);
    const double foot = u(rng);
    const LipmStep k = lipm_step(duration, tau);
    const double p_exact = k.position(p, v, foot);
    const double v_exact = k.velocity(p, v, foot);
    integrate_lipm(p, v, foot, kG / z0, duration, 4000);
    EXPECT_NEAR(p_exact, p, 1e-10);
    EXPECT_NEAR(v_exact, v, 1e-10);
  }
}

// The symmetric limit cycle of straight walking at speed v on a stance foot at x_f, y_f:
// CoM state at the start of the phase.
Eigen::Vector4d limit_cycle_start(const FootstepMpcParams& p, double v, Support support,
                                  const Eigen::Vector2d& foot) {
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  const LipmStep k = lipm_step(p.step_duration_s, tau);
  // x: symmetric about the foot, 2a = v Δt, entry speed u with a = tau S u / (1 + C).
  const double a = 0.5 * v * p.step_duration_s;
  const double ux = a * (1.0 + k.c) / (tau * k.s);
  // y: on the centre line at both phase ends; e = y0 - y_f, w = e (1 - C) / (tau S).
  const double side =
      support == Support::kRight ? 1.0 : -1.0;  // centre is to the left of a right foot
  const double e = side * p.half_step_width_m;
  const double wy = e * (1.0 - k.c) / (tau * k.s);
  return {foot.x() - a, foot.y() + e, ux, wy};
}

TEST(FootstepMpc, SteadyStraightWalkingHasZeroObjectiveAndKeepsTheReference) {
  const FootstepMpcParams p = default_params();
  FootstepMpc mpc(p);
  for (double v : {-0.2, 0.0, 0.1, 0.2, 0.4}) {
    for (Support support : {Support::kLeft, Support::kRight}) {
      const Eigen::Vector2d foot(0.3, support == Support::kRight ? -0.08 : 0.08);
      const Eigen::Vector4d start = limit_cycle_start(p, v, support, foot);
      // Check at the phase start and part-way through the phase.
      for (double elapsed : {0.0, 0.13, 0.29}) {
        Eigen::Vector4d q = start;
        const LipmStep k = lipm_step(elapsed, lipm_time_constant_s(p.com_height_m, kG));
        for (int axis = 0; axis < 2; ++axis) {
          const double pos = q(axis), vel = q(axis + 2);
          q(axis) = k.position(pos, vel, foot(axis));
          q(axis + 2) = k.velocity(pos, vel, foot(axis));
        }
        FootstepMpcInput in;
        in.com_position_m = q.head<2>();
        in.com_velocity_mps = q.tail<2>();
        in.stance_foot_m = foot;
        in.support = support;
        in.heading_rad = 0.0;
        in.remaining_s = p.step_duration_s - elapsed;
        in.command_vx_mps = v;
        FootstepPlan plan;
        ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
        // Zero up to rounding (residuals of ~1e-10 m); a state off the cycle gives ~1e-4 (below).
        EXPECT_LT(plan.objective, 1e-16) << "v=" << v << " elapsed=" << elapsed;
        for (int i = 1; i <= p.horizon; ++i) {
          EXPECT_NEAR((plan.footstep_m[i] - plan.reference_m[i]).norm(), 0.0, 1e-10);
          // One footstep per phase: the feet advance v Δt per phase and alternate sides.
          EXPECT_NEAR(plan.footstep_m[i].x() - plan.footstep_m[i - 1].x(), v * p.step_duration_s,
                      1e-10);
          EXPECT_NEAR(std::abs(plan.footstep_m[i].y() - plan.footstep_m[i - 1].y()),
                      2.0 * p.half_step_width_m, 1e-10);
        }
        in.command_vx_mps = v + 0.05;  // same state, different command: not on its limit cycle
        FootstepPlan off_cycle;
        ASSERT_EQ(mpc.solve(in, off_cycle), FootstepMpcStatus::kOk);
        EXPECT_GT(off_cycle.objective, 1e-6);
        // Average predicted CoM speed over the planned phases equals the command.
        const double travelled = plan.com_state[p.horizon + 1].x() - plan.com_state[1].x();
        EXPECT_NEAR(travelled / (p.horizon * p.step_duration_s), v, 1e-10);
      }
    }
  }
}

TEST(FootstepMpc, PrintedDoubleStepLengthIsNotSelfConsistent) {
  // With Δx = 2 v Δt (as printed) the reference footsteps would advance 2 v Δt per phase while
  // the LIPM limit cycle at speed v advances v Δt: the objective could not be zero. Our reference
  // advances v Δt; check the midpoints directly.
  const FootstepMpcParams p = default_params();
  FootstepMpc mpc(p);
  FootstepMpcInput in;
  in.command_vx_mps = 0.3;
  FootstepPlan plan;
  mpc.reference(in, plan);
  for (int i = 1; i <= p.horizon; ++i) {
    EXPECT_NEAR(plan.midpoint_m[i].x() - plan.midpoint_m[i - 1].x(), 0.3 * p.step_duration_s,
                1e-12);
  }
}

TEST(FootstepMpc, ReferenceAlternatesSidesAndTurnsWithHeading) {
  const FootstepMpcParams p = default_params();
  FootstepMpc mpc(p);
  FootstepMpcInput in;
  in.support = Support::kRight;
  in.stance_foot_m = {0.0, -0.08};
  in.command_vx_mps = 0.2;
  in.command_wz_radps = 0.5;
  FootstepPlan plan;
  mpc.reference(in, plan);
  EXPECT_NEAR(plan.midpoint_m[0].y(), 0.0, 1e-12);
  for (int i = 1; i <= p.horizon; ++i) {
    EXPECT_NEAR(plan.heading_rad[i], i * 0.5 * p.step_duration_s, 1e-12);
    // Footstep i lies at distance d from the midpoint, perpendicular to the heading, on the
    // left for odd i (right support now: the next step is the left foot).
    const Eigen::Vector2d off = plan.reference_m[i] - plan.midpoint_m[i];
    const Eigen::Vector2d left(-std::sin(plan.heading_rad[i]), std::cos(plan.heading_rad[i]));
    const double expected_side = (i % 2 == 1) ? 1.0 : -1.0;
    EXPECT_NEAR(off.dot(left), expected_side * p.half_step_width_m, 1e-12);
    EXPECT_NEAR(off.norm(), p.half_step_width_m, 1e-12);
  }
}

// Direct solve of Eq. 16 with states and footsteps as variables and the LIPM as equalities.
Eigen::VectorXd direct_kkt_footsteps(const FootstepMpcParams& p, const FootstepMpcInput& in,
                                     const FootstepPlan& ref) {
  const int n = p.horizon;
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  Eigen::Matrix4d a, a1;
  Eigen::Matrix<double, 4, 2> b, b1;
  lipm_matrices(lipm_step(p.step_duration_s, tau), a, b);
  lipm_matrices(lipm_step(in.remaining_s, tau), a1, b1);
  // Variables: x_1..x_{N+1} (4 each), u_1..u_N (2 each).
  const int nx = 4 * (n + 1), nu = 2 * n, nv = nx + nu;
  auto xi = [&](int k) { return 4 * (k - 1); };
  auto ui = [&](int k) { return nx + 2 * (k - 1); };
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(nv, nv);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(nv);
  auto add_term = [&](const Eigen::MatrixXd& jac, const Eigen::Vector2d& off,
                      const Eigen::Vector2d& w) {
    h += jac.transpose() * w.asDiagonal() * jac;
    g += jac.transpose() * w.asDiagonal() * off;
  };
  for (int i = 1; i <= n; ++i) {
    const double th = ref.heading_rad[i];
    const Eigen::Vector2d v = in.command_vx_mps * Eigen::Vector2d(std::cos(th), std::sin(th)) +
                              in.command_vy_mps * Eigen::Vector2d(-std::sin(th), std::cos(th));
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(2, nv);
    j.block(0, xi(i + 1), 2, 2).setIdentity();
    j.block(0, xi(i), 2, 2) += Eigen::Matrix2d::Identity();
    add_term(j, -2.0 * ref.midpoint_m[i], p.weight_com_midpoint);
    j.setZero();
    j.block(0, xi(i + 1), 2, 2).setIdentity();
    j.block(0, xi(i), 2, 2) -= Eigen::Matrix2d::Identity();
    add_term(j, -p.step_duration_s * v, p.weight_com_velocity);
    j.setZero();
    j.block(0, ui(i), 2, 2).setIdentity();
    add_term(j, -ref.reference_m[i], p.weight_footstep);
    if (i < n) {
      j.setZero();
      j.block(0, ui(i + 1), 2, 2).setIdentity();
      j.block(0, ui(i), 2, 2) -= Eigen::Matrix2d::Identity();
      add_term(j, -(ref.reference_m[i + 1] - ref.reference_m[i]), p.weight_footstep_delta);
    }
  }
  // Equalities: x_1 = A1 q0 + B1 p0; x_{k+1} = A x_k + B u_k.
  const int ne = 4 * (n + 1);
  Eigen::MatrixXd e = Eigen::MatrixXd::Zero(ne, nv);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(ne);
  Eigen::Vector4d q0;
  q0 << in.com_position_m, in.com_velocity_mps;
  e.block(0, xi(1), 4, 4).setIdentity();
  f.head<4>() = a1 * q0 + b1 * in.stance_foot_m;
  for (int k = 1; k <= n; ++k) {
    e.block(4 * k, xi(k + 1), 4, 4).setIdentity();
    e.block(4 * k, xi(k), 4, 4) = -a;
    e.block(4 * k, ui(k), 4, 2) = -b;
  }
  Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(nv + ne, nv + ne);
  kkt.topLeftCorner(nv, nv) = h;
  kkt.topRightCorner(nv, ne) = e.transpose();
  kkt.bottomLeftCorner(ne, nv) = e;
  Eigen::VectorXd rhs(nv + ne);
  rhs << -g, f;
  const Eigen::VectorXd sol = kkt.fullPivLu().solve(rhs);
  return sol.segment(nx, nu);
}

TEST(FootstepMpc, CondensedSolutionEqualsDirectKktSolve) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  FootstepMpcParams p = default_params();
  for (int trial = 0; trial < 30; ++trial) {
    p.horizon = 1 + trial % 8;
    p.weight_com_midpoint = {1.0 + u(rng) * 0.5, 2.0 + u(rng)};
    p.weight_footstep_delta = {5.0 + 4 * u(rng), 5.0 + 4 * u(rng)};
    FootstepMpc mpc(p);
    FootstepMpcInput in;
    in.com_position_m = {0.1 * u(rng), 0.05 * u(rng)};
    in.com_velocity_mps = {0.3 * u(rng), 0.3 * u(rng)};
    in.stance_foot_m = {0.05 * u(rng), 0.08 + 0.02 * u(rng)};
    in.support = trial % 2 ? Support::kLeft : Support::kRight;
    in.heading_rad = u(rng);
    in.remaining_s = 0.2 + 0.2 * u(rng);
    in.command_vx_mps = 0.3 * u(rng);
    in.command_vy_mps = 0.1 * u(rng);
    in.command_wz_radps = 0.5 * u(rng);
    FootstepPlan plan;
    ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
    const Eigen::VectorXd direct = direct_kkt_footsteps(p, in, plan);
    for (int i = 1; i <= p.horizon; ++i) {
      EXPECT_NEAR((plan.footstep_m[i] - direct.segment<2>(2 * (i - 1))).norm(), 0.0, 1e-9)
          << "trial " << trial << " step " << i;
    }
  }
}

TEST(FootstepMpc, CoMPerturbationMovesTheNextFootstepInTheSameCycle) {
  const FootstepMpcParams p = default_params();
  FootstepMpc mpc(p);
  const Eigen::Vector2d foot(0.0, -0.08);
  const Eigen::Vector4d start = limit_cycle_start(p, 0.2, Support::kRight, foot);
  FootstepMpcInput in;
  in.com_position_m = start.head<2>();
  in.com_velocity_mps = start.tail<2>();
  in.stance_foot_m = foot;
  in.support = Support::kRight;
  in.remaining_s = p.step_duration_s;
  in.command_vx_mps = 0.2;
  FootstepPlan nominal, pushed_left, pushed_forward;
  ASSERT_EQ(mpc.solve(in, nominal), FootstepMpcStatus::kOk);
  in.com_velocity_mps.y() += 0.15;
  ASSERT_EQ(mpc.solve(in, pushed_left), FootstepMpcStatus::kOk);
  in.com_velocity_mps.y() -= 0.15;
  in.com_velocity_mps.x() += 0.15;
  ASSERT_EQ(mpc.solve(in, pushed_forward), FootstepMpcStatus::kOk);
  // A push steps into its direction, immediately.
  EXPECT_GT(pushed_left.footstep_m[1].y() - nominal.footstep_m[1].y(), 0.01);
  EXPECT_GT(pushed_forward.footstep_m[1].x() - nominal.footstep_m[1].x(), 0.01);
  EXPECT_GT(pushed_left.objective, nominal.objective);
}

// Closed loop on the LIPM itself: every millisecond the MPC replans, the swing foot lands on
// footstep[1] at the end of the phase.
struct LipmWalk {
  double mean_forward_speed = 0;             // along the final heading, last half of the walk
  double left_stride = 0, right_stride = 0;  // mean distance between consecutive same-foot steps
  double max_com_foot_distance = 0;
};

LipmWalk walk_lipm(const FootstepMpcParams& p, double vx, double wz, int phases) {
  FootstepMpc mpc(p);
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  const double dt = 0.001;
  const int ticks = static_cast<int>(std::lround(p.step_duration_s / dt));
  const LipmStep tick = lipm_step(dt, tau);
  Eigen::Vector2d com(0.0, 0.0), vel(0.0, 0.0);
  Eigen::Vector2d stance(0.0, -p.half_step_width_m);
  Support support = Support::kRight;
  double heading = 0.0;
  std::vector<Eigen::Vector2d> left_steps, right_steps;
  std::vector<double> times;
  std::vector<Eigen::Vector2d> com_log;
  LipmWalk out;
  FootstepPlan plan;
  for (int phase = 0; phase < phases; ++phase) {
    for (int t = 0; t < ticks; ++t) {
      FootstepMpcInput in;
      in.com_position_m = com;
      in.com_velocity_mps = vel;
      in.stance_foot_m = stance;
      in.support = support;
      in.heading_rad = heading;
      in.remaining_s = (ticks - t) * dt;
      in.command_vx_mps = vx;
      in.command_wz_radps = wz;
      EXPECT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
      for (int axis = 0; axis < 2; ++axis) {
        const double pos = com(axis), v = vel(axis);
        com(axis) = tick.position(pos, v, stance(axis));
        vel(axis) = tick.velocity(pos, v, stance(axis));
      }
      out.max_com_foot_distance = std::max(out.max_com_foot_distance, (com - stance).norm());
    }
    com_log.push_back(com);
    stance = plan.footstep_m[1];
    support = other(support);
    heading += wz * p.step_duration_s;
    (support == Support::kLeft ? left_steps : right_steps).push_back(stance);
  }
  const int half = phases / 2;
  const Eigen::Vector2d travelled = com_log.back() - com_log[half];
  const Eigen::Vector2d forward(std::cos(heading), std::sin(heading));
  out.mean_forward_speed =
      wz == 0.0 ? travelled.dot(forward) / ((phases - 1 - half) * p.step_duration_s) : 0.0;
  auto stride = [&](const std::vector<Eigen::Vector2d>& s) {
    double sum = 0;
    int count = 0;
    for (size_t i = s.size() / 2; i + 1 < s.size(); ++i, ++count) sum += (s[i + 1] - s[i]).norm();
    return sum / count;
  };
  out.left_stride = stride(left_steps);
  out.right_stride = stride(right_steps);
  return out;
}

TEST(FootstepMpc, ClosedLoopLipmWalksAtTheCommandedSpeed) {
  const FootstepMpcParams p = default_params();
  for (double v : {-0.2, 0.2, 0.4}) {
    const LipmWalk w = walk_lipm(p, v, 0.0, 40);
    EXPECT_NEAR(w.mean_forward_speed, v, 0.02 * std::abs(v)) << "v=" << v;
    EXPECT_LT(w.max_com_foot_distance, 0.3);
  }
}

TEST(FootstepMpc, SteeringMakesTheOuterFootTakeLongerSteps) {
  const FootstepMpcParams p = default_params();
  const LipmWalk left_turn = walk_lipm(p, 0.2, 0.4, 40);
  EXPECT_GT(left_turn.right_stride, left_turn.left_stride + 0.01);
  const LipmWalk right_turn = walk_lipm(p, 0.2, -0.4, 40);
  EXPECT_GT(right_turn.left_stride, right_turn.right_stride + 0.01);
}

TEST(FootstepMpc, SolveDoesNotAllocate) {
  FootstepMpc mpc(default_params());
  FootstepMpcInput in;
  in.command_vx_mps = 0.2;
  FootstepPlan plan;
  ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);  // warm
  test::AllocationCounter counter;
  for (int k = 0; k < 100; ++k) {
    in.remaining_s = 0.4 - 0.003 * k;
    ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
  }
  EXPECT_EQ(counter.count(), 0U);
}

TEST(FootstepMpc, RejectsBadParametersByName) {
  FootstepMpcParams p = default_params();
  p.horizon = 0;
  try {
    FootstepMpc mpc(p);
    FAIL() << "horizon 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("horizon"), std::string::npos) << e.what();
  }
  p = default_params();
  p.step_duration_s = -1.0;
  EXPECT_THROW(FootstepMpc{p}, std::invalid_argument);
  p = default_params();
  p.weight_footstep = {0.0, 0.0};
  p.weight_com_midpoint = {0.0, 0.0};
  p.weight_com_velocity = {0.0, 0.0};
  p.weight_footstep_delta = {0.0, 0.0};
  EXPECT_THROW(FootstepMpc{p}, std::invalid_argument);
  p = default_params();
  p.com_height_m = std::nan("");
  EXPECT_THROW(FootstepMpc{p}, std::invalid_argument);
}

// Issue 12: the step timing adaptation scores candidate remaining times with timing_cost(): at
// the input's own remaining time and without a box violation it is the plan's objective.
TEST(FootstepMpc, TimingCostIsTheObjectiveOfTheUnconstrainedPlan) {
  FootstepMpc mpc(default_params());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 50; ++k) {
    FootstepMpcInput in;
    in.com_position_m = {0.05 * u(rng), 0.05 * u(rng)};
    in.com_velocity_mps = {0.3 * u(rng), 0.3 * u(rng)};
    in.stance_foot_m = {0.0, k % 2 ? 0.08 : -0.08};
    in.support = k % 2 ? Support::kLeft : Support::kRight;
    in.remaining_s = 0.05 + 0.35 * (0.5 + 0.5 * u(rng));
    in.command_vx_mps = 0.2;
    FootstepPlan plan;
    ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
    const double cost = mpc.timing_cost(in, 0.0);
    EXPECT_NEAR(cost, plan.objective, 1e-9 * std::max(1.0, plan.objective)) << k;
    // The violation term only adds.
    EXPECT_GE(mpc.timing_cost(in, 1e4), cost);
  }
  FootstepMpcInput bad;
  bad.remaining_s = 10.0;
  EXPECT_TRUE(std::isinf(mpc.timing_cost(bad, 0.0)));
  EXPECT_TRUE(std::isinf(FootstepMpc().timing_cost(FootstepMpcInput{}, 0.0)));
}

TEST(FootstepMpc, RejectsBadInputWithAStatus) {
  FootstepMpc unconfigured;
  FootstepMpcInput in;
  FootstepPlan plan;
  EXPECT_EQ(unconfigured.solve(in, plan), FootstepMpcStatus::kNotConfigured);
  FootstepMpc mpc(default_params());
  in.com_velocity_mps.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kInvalidInput);
  in.com_velocity_mps.x() = 0;
  in.remaining_s = 1.0;  // longer than the longest (retimed) phase, 2 Δt
  EXPECT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kInvalidInput);
}

// ---------------------------------------------------------------------------------------------
// Constraints (friction octagon, leg crossing, reach).

FootstepMpcParams constrained_params(bool friction, bool crossing, bool reach) {
  FootstepMpcParams p = default_params();
  p.friction_constraint = friction;
  p.crossing_constraint = crossing;
  p.reach_constraint = reach;
  return p;
}

// Input on the straight-walking limit cycle at speed v, `elapsed` into a phase, plus a CoM
// velocity perturbation.
FootstepMpcInput limit_cycle_input(const FootstepMpcParams& p, double v, Support support,
                                   double elapsed, const Eigen::Vector2d& push_mps) {
  const Eigen::Vector2d foot(0.1, support == Support::kRight ? -0.08 : 0.08);
  Eigen::Vector4d q = limit_cycle_start(p, v, support, foot);
  const LipmStep k = lipm_step(elapsed, lipm_time_constant_s(p.com_height_m, p.gravity_mps2));
  for (int axis = 0; axis < 2; ++axis) {
    const double pos = q(axis), vel = q(axis + 2);
    q(axis) = k.position(pos, vel, foot(axis));
    q(axis + 2) = k.velocity(pos, vel, foot(axis));
  }
  FootstepMpcInput in;
  in.com_position_m = q.head<2>();
  in.com_velocity_mps = q.tail<2>() + push_mps;
  in.stance_foot_m = foot;
  in.support = support;
  in.remaining_s = p.step_duration_s - elapsed;
  in.command_vx_mps = v;
  return in;
}

// Largest value of |n_dᵀ e| − μ z0 cos(π/8) over the octagon rows of every planned phase end
// (the end of phases 1..N, and their start with friction_at_touchdown), from the plan's states.
double friction_excess(const FootstepMpcParams& p, const FootstepPlan& plan) {
  const double rho = p.friction_mu * p.com_height_m * std::cos(std::numbers::pi / 8.0);
  double worst = -rho;
  for (int i = 1; i <= p.horizon; ++i) {
    for (int k = p.friction_at_touchdown ? i : i + 1; k <= i + 1; ++k) {
      const Eigen::Vector2d e = plan.com_state[k].head<2>() - plan.footstep_m[i];
      for (int d = 0; d < 4; ++d) {
        const double a = d * std::numbers::pi / 4.0;
        worst = std::max(worst, std::abs(std::cos(a) * e.x() + std::sin(a) * e.y()) - rho);
      }
    }
  }
  return worst;
}

// Step i in the heading frame θ[i]: forward and lateral (positive on footstep i's own side).
Eigen::Vector2d step_in_heading_frame(const FootstepPlan& plan, Support support, int i) {
  const double th = plan.heading_rad[i];
  const Eigen::Vector2d step = plan.footstep_m[i] - plan.footstep_m[i - 1];
  const double side = ((support == Support::kRight) == (i % 2 == 1)) ? 1.0 : -1.0;
  return {std::cos(th) * step.x() + std::sin(th) * step.y(),
          side * (-std::sin(th) * step.x() + std::cos(th) * step.y())};
}

// The constrained problem posed independently: states x_1..x_{N+1} and footsteps u_1..u_N as
// variables, the LIPM (Eq. 12-13) as equalities, the cost of Eq. 16, the constraint rows on the
// states, solved with QpSolver. Returns the footsteps, or an empty vector if not optimal.
Eigen::VectorXd direct_constrained_qp(const FootstepMpcParams& p, const FootstepMpcInput& in,
                                      const FootstepPlan& ref) {
  const int n = p.horizon;
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  Eigen::Matrix4d a, a1;
  Eigen::Matrix<double, 4, 2> b, b1;
  lipm_matrices(lipm_step(p.step_duration_s, tau), a, b);
  lipm_matrices(lipm_step(in.remaining_s, tau), a1, b1);
  const int nx = 4 * (n + 1), nu = 2 * n, nv = nx + nu;
  auto xi = [&](int k) { return 4 * (k - 1); };
  auto ui = [&](int k) { return nx + 2 * (k - 1); };
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(nv, nv);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(nv);
  auto add_term = [&](const Eigen::MatrixXd& jac, const Eigen::Vector2d& off,
                      const Eigen::Vector2d& w) {
    h += jac.transpose() * w.asDiagonal() * jac;
    g += jac.transpose() * w.asDiagonal() * off;
  };
  for (int i = 1; i <= n; ++i) {
    const double th = ref.heading_rad[i];
    const Eigen::Vector2d v = in.command_vx_mps * Eigen::Vector2d(std::cos(th), std::sin(th)) +
                              in.command_vy_mps * Eigen::Vector2d(-std::sin(th), std::cos(th));
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(2, nv);
    j.block(0, xi(i + 1), 2, 2).setIdentity();
    j.block(0, xi(i), 2, 2) += Eigen::Matrix2d::Identity();
    add_term(j, -2.0 * ref.midpoint_m[i], p.weight_com_midpoint);
    j.setZero();
    j.block(0, xi(i + 1), 2, 2).setIdentity();
    j.block(0, xi(i), 2, 2) -= Eigen::Matrix2d::Identity();
    add_term(j, -p.step_duration_s * v, p.weight_com_velocity);
    j.setZero();
    j.block(0, ui(i), 2, 2).setIdentity();
    add_term(j, -ref.reference_m[i], p.weight_footstep);
    if (i < n) {
      j.setZero();
      j.block(0, ui(i + 1), 2, 2).setIdentity();
      j.block(0, ui(i), 2, 2) -= Eigen::Matrix2d::Identity();
      add_term(j, -(ref.reference_m[i + 1] - ref.reference_m[i]), p.weight_footstep_delta);
    }
  }
  struct Row {
    Eigen::VectorXd c;
    double lower, upper;
  };
  std::vector<Row> rows;
  const double rho = p.friction_mu * p.com_height_m * std::cos(std::numbers::pi / 8.0);
  if (p.friction_constraint) {
    for (int i = 1; i <= n; ++i) {
      for (int k = p.friction_at_touchdown ? i : i + 1; k <= i + 1; ++k) {
        for (int d = 0; d < 4; ++d) {
          const double ang = d * std::numbers::pi / 4.0;
          Row r{Eigen::VectorXd::Zero(nv), -rho, rho};
          r.c(xi(k)) = std::cos(ang);
          r.c(xi(k) + 1) = std::sin(ang);
          r.c(ui(i)) = -std::cos(ang);
          r.c(ui(i) + 1) = -std::sin(ang);
          rows.push_back(r);
        }
      }
    }
  }
  const double s = in.support == Support::kRight ? 1.0 : -1.0;
  for (int i = 1; i <= n; ++i) {
    const double th = ref.heading_rad[i];
    const double side = (i % 2 == 1) ? s : -s;
    const Eigen::Vector2d fwd(std::cos(th), std::sin(th));
    const Eigen::Vector2d lat = side * Eigen::Vector2d(-std::sin(th), std::cos(th));
    auto step_row = [&](const Eigen::Vector2d& dir, double lower, double upper) {
      Row r{Eigen::VectorXd::Zero(nv), lower, upper};
      r.c.segment<2>(ui(i)) = dir;
      if (i > 1) {
        r.c.segment<2>(ui(i - 1)) = -dir;
      } else {
        r.lower += dir.dot(in.stance_foot_m);
        r.upper += dir.dot(in.stance_foot_m);
      }
      rows.push_back(r);
    };
    if (p.reach_constraint) step_row(fwd, -p.max_step_length_m, p.max_step_length_m);
    if (p.reach_constraint || p.crossing_constraint) {
      step_row(lat, p.crossing_constraint ? p.min_step_width_m : -qp::kInf,
               p.reach_constraint ? p.max_step_width_m : qp::kInf);
    }
  }
  const int ne = 4 * (n + 1);
  const int ni = static_cast<int>(rows.size());
  qp::QpProblem problem(qp::QpDimensions{nv, ne, ni});
  problem.H() = h;
  problem.g() = g;
  Eigen::Vector4d q0;
  q0 << in.com_position_m, in.com_velocity_mps;
  problem.A().block(0, xi(1), 4, 4).setIdentity();
  problem.b().head<4>() = a1 * q0 + b1 * in.stance_foot_m;
  for (int k = 1; k <= n; ++k) {
    problem.A().block(4 * k, xi(k + 1), 4, 4).setIdentity();
    problem.A().block(4 * k, xi(k), 4, 4) = -a;
    problem.A().block(4 * k, ui(k), 4, 2) = -b;
  }
  for (int r = 0; r < ni; ++r) {
    problem.C().row(r) = rows[static_cast<size_t>(r)].c.transpose();
    problem.l()(r) = rows[static_cast<size_t>(r)].lower;
    problem.u()(r) = rows[static_cast<size_t>(r)].upper;
  }
  qp::QpSolver solver(qp::QpDimensions{nv, ne, ni});
  if (solver.solve(problem, qp::QpSettings{}) != qp::QpStatus::kOptimal) return {};
  return solver.x().segment(nx, nu);
}

bool plans_bitwise_equal(const FootstepPlan& a, const FootstepPlan& b, int n) {
  for (int i = 0; i <= n; ++i) {
    if ((a.footstep_m[i].array() != b.footstep_m[i].array()).any()) return false;
    if ((a.com_state[i + 1].array() != b.com_state[i + 1].array()).any()) return false;
  }
  return a.objective == b.objective;
}

TEST(FootstepMpcConstraints, OffGivesTheUnconstrainedSolutionBitwise) {
  // The constraint parameters have no effect while the constraints are off.
  FootstepMpcParams other = default_params();
  other.friction_mu = 0.01;
  other.min_step_width_m = 0.5;
  other.max_step_length_m = 0.01;
  other.max_step_width_m = 0.6;
  FootstepMpc plain(default_params()), with_values(other);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    FootstepMpcInput in =
        limit_cycle_input(default_params(), 0.2, trial % 2 ? Support::kLeft : Support::kRight, 0.15,
                          {0.8 * u(rng), 0.8 * u(rng)});
    in.heading_rad = u(rng);
    FootstepPlan a, b;
    ASSERT_EQ(plain.solve(in, a), FootstepMpcStatus::kOk);
    ASSERT_EQ(with_values.solve(in, b), FootstepMpcStatus::kOk);
    EXPECT_TRUE(plans_bitwise_equal(a, b, 5));
    EXPECT_EQ(a.constraint_status, FootstepConstraintStatus::kOff);
    EXPECT_EQ(b.constraint_status, FootstepConstraintStatus::kOff);
    EXPECT_EQ(a.qp_iterations, 0);
  }
  // And it is still the solution of Eq. 16 (direct KKT), as before the constraints existed.
  const FootstepMpcInput in =
      limit_cycle_input(default_params(), 0.2, Support::kRight, 0.1, {0.9, -0.4});
  FootstepPlan plan;
  ASSERT_EQ(plain.solve(in, plan), FootstepMpcStatus::kOk);
  const Eigen::VectorXd direct = direct_kkt_footsteps(default_params(), in, plan);
  for (int i = 1; i <= 5; ++i) {
    EXPECT_NEAR((plan.footstep_m[i] - direct.segment<2>(2 * (i - 1))).norm(), 0.0, 1e-9);
  }
}

// Closed loop on the LIPM (as walk_lipm) with an unconstrained and an all-constraints MPC side by
// side: every cycle both plans must be bitwise equal and the constraints inactive.
void expect_inactive_while_walking(double vx, double wz) {
  const FootstepMpcParams p = default_params();
  FootstepMpc plain(p), constrained(constrained_params(true, true, true));
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  const double dt = 0.001;
  const int ticks = static_cast<int>(std::lround(p.step_duration_s / dt));
  const LipmStep tick = lipm_step(dt, tau);
  // Start on the straight limit cycle of the command.
  Eigen::Vector2d stance(0.0, -p.half_step_width_m);
  const Eigen::Vector4d start = limit_cycle_start(p, vx, Support::kRight, stance);
  Eigen::Vector2d com = start.head<2>(), vel = start.tail<2>();
  Support support = Support::kRight;
  double heading = 0.0;
  FootstepPlan a, b;
  int mismatches = 0, not_inactive = 0;
  for (int phase = 0; phase < 16; ++phase) {
    for (int t = 0; t < ticks; ++t) {
      FootstepMpcInput in;
      in.com_position_m = com;
      in.com_velocity_mps = vel;
      in.stance_foot_m = stance;
      in.support = support;
      in.heading_rad = heading;
      in.remaining_s = (ticks - t) * dt;
      in.command_vx_mps = vx;
      in.command_wz_radps = wz;
      ASSERT_EQ(plain.solve(in, a), FootstepMpcStatus::kOk);
      ASSERT_EQ(constrained.solve(in, b), FootstepMpcStatus::kOk);
      mismatches += plans_bitwise_equal(a, b, p.horizon) ? 0 : 1;
      not_inactive += b.constraint_status == FootstepConstraintStatus::kInactive ? 0 : 1;
      for (int axis = 0; axis < 2; ++axis) {
        const double pos = com(axis), v = vel(axis);
        com(axis) = tick.position(pos, v, stance(axis));
        vel(axis) = tick.velocity(pos, v, stance(axis));
      }
    }
    stance = a.footstep_m[1];
    support = other(support);
    heading += wz * p.step_duration_s;
  }
  EXPECT_EQ(mismatches, 0) << "vx=" << vx << " wz=" << wz;
  EXPECT_EQ(not_inactive, 0) << "vx=" << vx << " wz=" << wz;
}

TEST(FootstepMpcConstraints, InactiveInSteadyWalkingGiveTheUnconstrainedPlan) {
  expect_inactive_while_walking(0.2, 0.0);
  expect_inactive_while_walking(0.2, 0.3);
  expect_inactive_while_walking(-0.2, 0.0);
}

TEST(FootstepMpcConstraints, PushViolatingFrictionGivesTheDirectQpSolution) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int checked = 0, infeasible = 0;
  for (int trial = 0; trial < 96; ++trial) {
    FootstepMpcParams p = constrained_params(true, false, false);
    p.friction_mu = 0.45;
    p.horizon = std::array{3, 5, 8}[static_cast<size_t>(trial % 3)];
    p.friction_at_touchdown = (trial / 3) % 2 == 0;
    const FootstepMpcParams off = [&] {
      FootstepMpcParams q = p;
      q.friction_constraint = false;
      return q;
    }();
    // A push of 0.5-0.9 m/s in a random direction, 0.15-0.3 s into the phase.
    const double angle = std::numbers::pi * u(rng);
    const double speed = 0.7 + 0.2 * u(rng);
    FootstepMpcInput in = limit_cycle_input(
        p, 0.2, trial % 2 ? Support::kLeft : Support::kRight, 0.225 + 0.075 * u(rng),
        speed * Eigen::Vector2d(std::cos(angle), std::sin(angle)));
    in.heading_rad = 0.3 * u(rng);
    in.command_wz_radps = 0.2 * u(rng);
    FootstepMpc unconstrained(off), constrained(p);
    FootstepPlan free_plan, plan;
    ASSERT_EQ(unconstrained.solve(in, free_plan), FootstepMpcStatus::kOk);
    ASSERT_EQ(constrained.solve(in, plan), FootstepMpcStatus::kOk);
    if (friction_excess(p, free_plan) < 1e-3) continue;  // this push is not strong enough
    if (plan.constraint_status == FootstepConstraintStatus::kInfeasible) {
      // Too strong to be caught within friction: the direct QP must agree.
      EXPECT_EQ(direct_constrained_qp(p, in, plan).size(), 0) << "trial " << trial;
      ++infeasible;
      continue;
    }
    ++checked;
    ASSERT_EQ(plan.constraint_status, FootstepConstraintStatus::kActive) << "trial " << trial;
    EXPECT_LE(friction_excess(p, plan), 1e-9) << "trial " << trial;
    bool any_flag = false;
    for (int i = 1; i <= p.horizon; ++i) any_flag = any_flag || plan.constraint_flags[i] != 0;
    EXPECT_TRUE(any_flag);
    EXPECT_GT(plan.objective, free_plan.objective);
    const Eigen::VectorXd direct = direct_constrained_qp(p, in, plan);
    ASSERT_EQ(direct.size(), 2 * p.horizon) << "direct QP not optimal, trial " << trial;
    for (int i = 1; i <= p.horizon; ++i) {
      EXPECT_NEAR((plan.footstep_m[i] - direct.segment<2>(2 * (i - 1))).norm(), 0.0, 1e-7)
          << "trial " << trial << " step " << i;
    }
  }
  EXPECT_GE(checked, 16) << infeasible << " infeasible";
}

TEST(FootstepMpcConstraints, AllConstraintsTogetherGiveTheDirectQpSolution) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int active = 0, infeasible = 0;
  for (int trial = 0; trial < 40; ++trial) {
    FootstepMpcParams p = constrained_params(trial % 3 != 0, trial % 3 != 1, trial % 3 != 2);
    p.horizon = 2 + trial % 9;
    const double angle = std::numbers::pi * u(rng);
    const double speed = 0.5 + 0.3 * u(rng);
    p.friction_at_touchdown = (trial / 3) % 2 == 0;
    FootstepMpcInput in = limit_cycle_input(
        p, 0.15, trial % 2 ? Support::kLeft : Support::kRight, 0.275 + 0.075 * u(rng),
        speed * Eigen::Vector2d(std::cos(angle), std::sin(angle)));
    in.heading_rad = u(rng);
    in.command_wz_radps = 0.3 * u(rng);
    FootstepMpc mpc(p);
    FootstepPlan plan;
    ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
    if (plan.constraint_status == FootstepConstraintStatus::kInfeasible) {
      EXPECT_EQ(direct_constrained_qp(p, in, plan).size(), 0) << "trial " << trial;
      ++infeasible;
    }
    if (plan.constraint_status != FootstepConstraintStatus::kActive) continue;
    ++active;
    const Eigen::VectorXd direct = direct_constrained_qp(p, in, plan);
    ASSERT_EQ(direct.size(), 2 * p.horizon) << "direct QP not optimal, trial " << trial;
    for (int i = 1; i <= p.horizon; ++i) {
      EXPECT_NEAR((plan.footstep_m[i] - direct.segment<2>(2 * (i - 1))).norm(), 0.0, 1e-7)
          << "trial " << trial << " step " << i << " N=" << p.horizon;
    }
  }
  EXPECT_GE(active, 12) << infeasible << " infeasible";
}

TEST(FootstepMpcConstraints, LateralPushTowardTheStanceSideDoesNotCrossTheLegs) {
  const FootstepMpcParams p = constrained_params(false, true, false);
  FootstepMpcParams off = p;
  off.crossing_constraint = false;
  for (Support support : {Support::kRight, Support::kLeft}) {
    // Push toward the stance foot's side: right stance -> push to the right (-y).
    const double toward_stance = support == Support::kRight ? -1.0 : 1.0;
    const FootstepMpcInput in = limit_cycle_input(p, 0.2, support, 0.1, {0.0, 0.5 * toward_stance});
    FootstepMpc unconstrained(off), constrained(p);
    FootstepPlan free_plan, plan;
    ASSERT_EQ(unconstrained.solve(in, free_plan), FootstepMpcStatus::kOk);
    ASSERT_EQ(constrained.solve(in, plan), FootstepMpcStatus::kOk);
    // Without the constraint the swing foot lands closer than the minimum width (or across).
    EXPECT_LT(step_in_heading_frame(free_plan, support, 1).y(), p.min_step_width_m - 0.02);
    ASSERT_EQ(plan.constraint_status, FootstepConstraintStatus::kActive);
    for (int i = 1; i <= p.horizon; ++i) {
      EXPECT_GE(step_in_heading_frame(plan, support, i).y(), p.min_step_width_m - 1e-9)
          << "step " << i;
    }
    EXPECT_TRUE(plan.constraint_flags[1] & FootstepConstraintFlag::kCrossing);
    // The swing foot is on its own side of the stance foot in the world frame too.
    const double swing_side = -toward_stance;  // left foot swings in right support
    EXPECT_GT(swing_side * (plan.footstep_m[1].y() - in.stance_foot_m.y()),
              p.min_step_width_m - 1e-9);
  }
}

TEST(FootstepMpcConstraints, ReachBoundsTheStep) {
  const FootstepMpcParams p = constrained_params(false, false, true);
  FootstepMpcParams off = p;
  off.reach_constraint = false;
  for (const Eigen::Vector2d& push :
       {Eigen::Vector2d(1.0, 0.0), Eigen::Vector2d(-1.0, 0.0), Eigen::Vector2d(0.0, 0.9),
        Eigen::Vector2d(0.0, -0.9), Eigen::Vector2d(0.7, 0.7)}) {
    const FootstepMpcInput in = limit_cycle_input(p, 0.2, Support::kRight, 0.1, push);
    FootstepMpc unconstrained(off), constrained(p);
    FootstepPlan free_plan, plan;
    ASSERT_EQ(unconstrained.solve(in, free_plan), FootstepMpcStatus::kOk);
    ASSERT_EQ(constrained.solve(in, plan), FootstepMpcStatus::kOk);
    double free_worst = 0.0;
    for (int i = 1; i <= p.horizon; ++i) {
      const Eigen::Vector2d s = step_in_heading_frame(free_plan, Support::kRight, i);
      free_worst =
          std::max({free_worst, std::abs(s.x()) - p.max_step_length_m, s.y() - p.max_step_width_m});
    }
    ASSERT_GT(free_worst, 0.01) << "push " << push.transpose() << " not strong enough";
    ASSERT_EQ(plan.constraint_status, FootstepConstraintStatus::kActive);
    for (int i = 1; i <= p.horizon; ++i) {
      const Eigen::Vector2d s = step_in_heading_frame(plan, Support::kRight, i);
      EXPECT_LE(std::abs(s.x()), p.max_step_length_m + 1e-9) << "step " << i;
      EXPECT_LE(s.y(), p.max_step_width_m + 1e-9) << "step " << i;
    }
    int flagged = 0;
    for (int i = 1; i <= p.horizon; ++i) {
      flagged += (plan.constraint_flags[i] & (FootstepConstraintFlag::kReachLength |
                                              FootstepConstraintFlag::kReachWidth)) != 0;
    }
    EXPECT_GE(flagged, 1);
  }
}

TEST(FootstepMpcConstraints, InfeasibleFrictionFallsBackToAFinitePlan) {
  FootstepMpcParams p = constrained_params(true, false, true);
  p.friction_mu = 0.05;  // octagon face 2.2 cm from the foot: no step can catch 0.8 m/s
  FootstepMpcParams off = p;
  off.friction_constraint = false;
  off.reach_constraint = false;
  const FootstepMpcInput in = limit_cycle_input(p, 0.2, Support::kRight, 0.1, {0.8, 0.0});
  FootstepMpc mpc(p), unconstrained(off);
  FootstepPlan plan, free_plan;
  ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
  ASSERT_EQ(unconstrained.solve(in, free_plan), FootstepMpcStatus::kOk);
  EXPECT_EQ(plan.constraint_status, FootstepConstraintStatus::kInfeasible);
  EXPECT_EQ(plan.qp_status, qp::QpStatus::kInfeasible);
  EXPECT_GT(plan.constraint_violation_m, 0.01);
  for (int i = 0; i <= p.horizon; ++i) {
    EXPECT_TRUE(plan.footstep_m[i].allFinite());
    EXPECT_TRUE(plan.com_state[i + 1].allFinite());
  }
  EXPECT_TRUE(std::isfinite(plan.objective));
  // The fallback keeps the reach constraint: it is the plan with reach alone.
  FootstepMpcParams reach_only = p;
  reach_only.friction_constraint = false;
  FootstepMpc reach_mpc(reach_only);
  FootstepPlan reach_plan;
  ASSERT_EQ(reach_mpc.solve(in, reach_plan), FootstepMpcStatus::kOk);
  ASSERT_EQ(reach_plan.constraint_status, FootstepConstraintStatus::kActive);
  for (int i = 1; i <= p.horizon; ++i) {
    const Eigen::Vector2d s = step_in_heading_frame(plan, Support::kRight, i);
    EXPECT_LE(std::abs(s.x()), p.max_step_length_m + 1e-9);
    EXPECT_LE(s.y(), p.max_step_width_m + 1e-9);
    EXPECT_NEAR((plan.footstep_m[i] - reach_plan.footstep_m[i]).norm(), 0.0, 1e-9);
  }

  // Friction alone: the fallback is the unconstrained plan itself.
  FootstepMpcParams friction_only = p;
  friction_only.reach_constraint = false;
  FootstepMpc mpc2(friction_only);
  FootstepPlan plan2;
  ASSERT_EQ(mpc2.solve(in, plan2), FootstepMpcStatus::kOk);
  EXPECT_EQ(plan2.constraint_status, FootstepConstraintStatus::kInfeasible);
  EXPECT_TRUE(plans_bitwise_equal(plan2, free_plan, p.horizon));
  // The current phase itself ends outside the octagon: reported at index 0.
  EXPECT_TRUE(plan2.constraint_flags[0] & FootstepConstraintFlag::kFrictionEnd);
}

TEST(FootstepMpcConstraints, WarmStartAndSupportChangeGiveTheColdSolution) {
  // Crossing and reach are always feasible: the pushed walk stays on the QP path.
  const FootstepMpcParams p = constrained_params(false, true, true);
  FootstepMpc warm(p);
  FootstepMpcInput in = limit_cycle_input(p, 0.2, Support::kRight, 0.25, {0.5, -0.4});
  int warm_iterations = 0, cold_iterations = 0, active_cycles = 0;
  FootstepPlan plan, fresh;
  Eigen::Vector2d com = in.com_position_m, vel = in.com_velocity_mps;
  const LipmStep tick = lipm_step(0.002, lipm_time_constant_s(p.com_height_m, p.gravity_mps2));
  bool changed_support = false;
  for (int k = 0; k < 300; ++k) {
    in.com_position_m = com;
    in.com_velocity_mps = vel;
    ASSERT_EQ(warm.solve(in, plan), FootstepMpcStatus::kOk);
    FootstepMpc cold(p);
    ASSERT_EQ(cold.solve(in, fresh), FootstepMpcStatus::kOk);
    ASSERT_EQ(plan.constraint_status, fresh.constraint_status) << "cycle " << k;
    for (int i = 1; i <= p.horizon; ++i) {
      ASSERT_NEAR((plan.footstep_m[i] - fresh.footstep_m[i]).norm(), 0.0, 1e-9) << "cycle " << k;
    }
    if (k > 0 && plan.constraint_status == FootstepConstraintStatus::kActive) {
      ++active_cycles;
      warm_iterations += plan.qp_iterations;
      cold_iterations += fresh.qp_iterations;
    }
    for (int axis = 0; axis < 2; ++axis) {
      const double pos = com(axis), v = vel(axis);
      com(axis) = tick.position(pos, v, in.stance_foot_m(axis));
      vel(axis) = tick.velocity(pos, v, in.stance_foot_m(axis));
    }
    in.remaining_s -= 0.002;
    if (in.remaining_s < 1e-9) {  // touchdown on the planned footstep
      in.stance_foot_m = plan.footstep_m[1];
      in.heading_rad = plan.heading_rad[1];
      in.support = other(in.support);
      in.remaining_s = p.step_duration_s;
      changed_support = true;
    }
  }
  EXPECT_TRUE(changed_support);
  EXPECT_GE(active_cycles, 50);
  EXPECT_LT(warm_iterations, cold_iterations);
}

TEST(FootstepMpcConstraints, ActiveConstraintsDoNotAllocate) {
  // Crossing + reach (QP, warm start and its shift at support changes), friction alone (QP) and
  // all three with a tiny μ (infeasible QP, then the fallback QP), constructed before counting.
  FootstepMpc steps(constrained_params(false, true, true));
  FootstepMpcParams friction_params = constrained_params(true, false, false);
  friction_params.friction_mu = 0.45;
  FootstepMpc friction(friction_params);
  FootstepMpcParams tiny = constrained_params(true, true, true);
  tiny.friction_mu = 0.05;
  FootstepMpc infeasible(tiny);
  const FootstepMpcParams& p = friction_params;
  FootstepPlan plan;
  int active_steps = 0, active_friction = 0, fallback = 0;
  test::AllocationCounter counter;
  for (int k = 0; k < 100; ++k) {
    const Support support = k < 50 ? Support::kRight : Support::kLeft;
    const double toward_stance = support == Support::kRight ? -1.0 : 1.0;
    const double elapsed = 0.2 + 0.001 * (k % 50);
    FootstepMpcInput in = limit_cycle_input(p, 0.2, support, elapsed, {0.5, 0.4 * toward_stance});
    if (steps.solve(in, plan) != FootstepMpcStatus::kOk) ADD_FAILURE();
    active_steps += plan.constraint_status == FootstepConstraintStatus::kActive ? 1 : 0;
    if (infeasible.solve(in, plan) != FootstepMpcStatus::kOk) ADD_FAILURE();
    fallback += plan.constraint_status == FootstepConstraintStatus::kInfeasible ? 1 : 0;
    in = limit_cycle_input(p, 0.2, support, elapsed, {0.6, 0.0});
    if (friction.solve(in, plan) != FootstepMpcStatus::kOk) ADD_FAILURE();
    active_friction += plan.constraint_status == FootstepConstraintStatus::kActive ? 1 : 0;
  }
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_EQ(active_steps, 100);
  EXPECT_EQ(active_friction, 100);
  EXPECT_EQ(fallback, 100);
}

// Closed loop on the LIPM with every constraint on (defaults): after a 0.3 m/s push forward,
// backward or diagonally, or 0.2 m/s away from the stance side, every executed step respects
// crossing and reach, and the walk returns to the command with the constraints inactive. (Toward
// the stance side the fixed step timing needs a ~0.56 m wide second step once crossing is
// forbidden: beyond reach, the LIPM falls; docs/walking.md.)
TEST(FootstepMpcConstraints, ClosedLoopLipmRecoversFromPushesWithinTheStepLimits) {
  const FootstepMpcParams p = constrained_params(true, true, true);
  const double tau = lipm_time_constant_s(p.com_height_m, p.gravity_mps2);
  const double dt = 0.001;
  const int ticks = static_cast<int>(std::lround(p.step_duration_s / dt));
  const LipmStep tick = lipm_step(dt, tau);
  const double vx = 0.2;
  int total_active = 0;
  for (int dir = 0; dir <= 4; ++dir) {  // forward, forward-left, left, back-left, back
    const double angle = dir * std::numbers::pi / 4.0;
    const double speed = dir == 2 ? 0.2 : 0.3;
    const Eigen::Vector2d push = speed * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    FootstepMpc mpc(p);
    Eigen::Vector2d stance(0.0, -p.half_step_width_m);
    const Eigen::Vector4d start = limit_cycle_start(p, vx, Support::kRight, stance);
    Eigen::Vector2d com = start.head<2>(), vel = start.tail<2>();
    Support support = Support::kRight;
    FootstepPlan plan;
    int active = 0, fallback = 0, late_not_inactive = 0;
    const int phases = 24;
    double x_at_16 = 0.0;
    for (int phase = 0; phase < phases; ++phase) {
      if (phase == 16) x_at_16 = com.x();
      for (int t = 0; t < ticks; ++t) {
        if (phase == 4 && t == ticks / 2) vel += push;
        FootstepMpcInput in;
        in.com_position_m = com;
        in.com_velocity_mps = vel;
        in.stance_foot_m = stance;
        in.support = support;
        in.remaining_s = (ticks - t) * dt;
        in.command_vx_mps = vx;
        ASSERT_EQ(mpc.solve(in, plan), FootstepMpcStatus::kOk);
        active += plan.constraint_status == FootstepConstraintStatus::kActive;
        fallback += plan.constraint_status == FootstepConstraintStatus::kInfeasible;
        if (phase >= 16) {
          late_not_inactive += plan.constraint_status != FootstepConstraintStatus::kInactive;
        }
        for (int axis = 0; axis < 2; ++axis) {
          const double pos = com(axis), v = vel(axis);
          com(axis) = tick.position(pos, v, stance(axis));
          vel(axis) = tick.velocity(pos, v, stance(axis));
        }
      }
      // The step taken: footstep[1] of the last plan of the phase.
      const Eigen::Vector2d step = step_in_heading_frame(plan, support, 1);
      EXPECT_GE(step.y(), p.min_step_width_m - 1e-9) << "dir " << dir << " phase " << phase;
      EXPECT_LE(step.y(), p.max_step_width_m + 1e-9) << "dir " << dir << " phase " << phase;
      EXPECT_LE(std::abs(step.x()), p.max_step_length_m + 1e-9) << "dir " << dir;
      stance = plan.footstep_m[1];
      support = other(support);
    }
    EXPECT_EQ(fallback, 0) << "dir " << dir;
    total_active += active;
    EXPECT_EQ(late_not_inactive, 0) << "dir " << dir;
    EXPECT_NEAR((com.x() - x_at_16) / (8 * p.step_duration_s), vx, 0.02) << "dir " << dir;
  }
  EXPECT_GT(total_active, 500);  // the pushes did need the QP
}

TEST(FootstepMpcConstraints, RejectsBadConstraintParametersByName) {
  auto expect_named = [](FootstepMpcParams p, const char* name) {
    try {
      FootstepMpc mpc(p);
      ADD_FAILURE() << name << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  FootstepMpcParams p = constrained_params(true, true, true);
  p.friction_mu = 0.0;
  expect_named(p, "friction_mu");
  p = constrained_params(true, true, true);
  p.friction_mu = std::nan("");
  expect_named(p, "friction_mu");
  p = constrained_params(true, true, true);
  p.min_step_width_m = -0.1;
  expect_named(p, "min_step_width_m");
  p = constrained_params(true, true, true);
  p.max_step_length_m = 0.0;
  expect_named(p, "max_step_length_m");
  p = constrained_params(true, true, true);
  p.max_step_width_m = 0.05;  // below min_step_width_m
  expect_named(p, "max_step_width_m");
}

}  // namespace
}  // namespace comand::control
