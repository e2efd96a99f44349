// Layer 2 + 3 in an ideal task-space world: the CoM, base and swing foot do exactly what the
// generator asks (double integrators), so these tests check the phase machine, the stepping
// pattern and the references, independently of the whole-body controller.
#include "control/gait_generator.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <vector>

#include "tests/support/alloc_counter.hpp"

namespace comand::control {
namespace {

constexpr double kDt = 0.001;

// The paper's fixed step timing: most tests here check properties of that phase machine (limit
// cycle from the first step, landing on the planned footsteps, heading hold); the step timing
// adaptation has its own test below.
GaitParams params() {
  GaitParams p;
  p.step_timing_adaptation = false;
  p.mpc.com_height_m = 0.48;
  p.mpc.step_duration_s = 0.4;
  p.mpc.half_step_width_m = 0.08;
  return p;
}

struct IdealWorld {
  GaitInput in;
  std::vector<Eigen::Vector2d> touchdowns;
  std::vector<Eigen::Vector2d> targets_at_touchdown;
  double min_swing_z = 1e9;
  double max_swing_z = -1e9;

  explicit IdealWorld(const GaitParams& p) {
    in.foot[kLeft].p = {0.0, p.mpc.half_step_width_m, 0.0};
    in.foot[kRight].p = {0.0, -p.mpc.half_step_width_m, 0.0};
    in.com_p = {0.0, 0.0, p.mpc.com_height_m};
  }

  void integrate(const GaitOutput& out) {
    in.com_v += out.com_acc * kDt;
    in.com_p += in.com_v * kDt;
    in.base_w += out.base_angular_acc * kDt;
    const Eigen::Vector3d step = in.base_w * kDt;
    if (step.norm() > 0)
      in.base_q =
          (Eigen::Quaterniond(Eigen::AngleAxisd(step.norm(), step.normalized())) * in.base_q)
              .normalized();
    for (int s = 0; s < 2; ++s) {
      FootMeasurement& f = in.foot[s];
      if (out.contact[s]) {
        f.v.setZero();
        f.w.setZero();
        continue;
      }
      f.v += out.foot_acc[s].head<3>() * kDt;
      f.p += f.v * kDt;
      f.w += out.foot_acc[s].tail<3>() * kDt;
      const Eigen::Vector3d r = f.w * kDt;
      if (r.norm() > 0)
        f.q = (Eigen::Quaterniond(Eigen::AngleAxisd(r.norm(), r.normalized())) * f.q).normalized();
      min_swing_z = std::min(min_swing_z, f.p.z());
      max_swing_z = std::max(max_swing_z, f.p.z());
    }
  }
};

// Runs `seconds` of control; `walk_until` < 0 walks throughout.
struct RunResult {
  std::vector<double> com_x, com_y, base_yaw, t;
  int steps = 0;
  GaitPhase final_phase = GaitPhase::kStanding;
};

RunResult run(GaitGenerator& gait, IdealWorld& world, double seconds, VelocityCommand cmd,
              double walk_until_s) {
  RunResult r;
  GaitOutput out;
  const int ticks = static_cast<int>(std::lround(seconds / kDt));
  GaitPhase prev_phase = gait.phase();
  Support prev_support = Support::kRight;
  for (int k = 0; k < ticks; ++k) {
    const double t = k * kDt;
    world.in.command = cmd;
    world.in.walk = walk_until_s < 0 || t < walk_until_s;
    gait.update(world.in, kDt, out);
    EXPECT_EQ(out.mpc_status, FootstepMpcStatus::kOk);
    if (prev_phase == GaitPhase::kSingleSupport &&
        (out.phase != GaitPhase::kSingleSupport || out.support != prev_support)) {
      // The foot that swung has landed at the end of the last phase.
      const int landed = 1 - side_index(prev_support);
      world.touchdowns.push_back(world.in.foot[landed].p.head<2>());
    }
    if (out.phase == GaitPhase::kSingleSupport &&
        out.phase_time_s + 1.5 * kDt > out.phase_duration_s) {
      world.targets_at_touchdown.push_back(out.plan.footstep_m[1]);
    }
    prev_phase = out.phase;
    prev_support = out.support;
    world.integrate(out);
    r.com_x.push_back(world.in.com_p.x());
    r.com_y.push_back(world.in.com_p.y());
    r.base_yaw.push_back(yaw_of(world.in.base_q));
    r.t.push_back(t);
    r.steps = out.steps;
  }
  r.final_phase = gait.phase();
  return r;
}

TEST(GaitGenerator, StandsStillWithoutACommand) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  world.in.com_p.x() += 0.01;  // starts a little off the middle
  gait.reset(world.in);
  const RunResult r = run(gait, world, 3.0, {}, 0.0);
  EXPECT_EQ(r.final_phase, GaitPhase::kStanding);
  EXPECT_EQ(r.steps, 0);
  EXPECT_NEAR(world.in.com_p.x(), 0.0, 1e-4);
  EXPECT_NEAR(world.in.com_p.y(), 0.0, 1e-4);
  EXPECT_NEAR(world.in.com_p.z(), params().mpc.com_height_m, 1e-4);
}

TEST(GaitGenerator, WalksForwardAtTheCommandedSpeedAndLandsOnThePlannedFootsteps) {
  for (double v : {0.2, 0.4, -0.2}) {
    GaitGenerator gait(params());
    IdealWorld world(params());
    gait.reset(world.in);
    const RunResult r = run(gait, world, 12.0, {v, 0.0, 0.0}, -1.0);
    // 12 s minus the 0.4 s start shift at 0.4 s per step.
    EXPECT_GE(r.steps, 28) << "v=" << v;
    // Mean speed over the last 6 s (whole strides: 15 steps of 0.4 s).
    const std::size_t n = r.com_x.size();
    const std::size_t from = n - 6000;
    const double speed = (r.com_x[n - 1] - r.com_x[from]) / (r.t[n - 1] - r.t[from]);
    EXPECT_NEAR(speed, v, 0.03 * std::abs(v)) << "v=" << v;
    // Lateral sway: the limit cycle's, about d (1 - 1/cosh(Δt/2τ)) either side of the centre
    // line, which stays where it started (the MPC references are relative to the stance foot,
    // so nothing else would pull a drift back).
    double y_min = 1e9, y_max = -1e9;
    for (std::size_t i = from; i < n; ++i) {
      y_min = std::min(y_min, r.com_y[i]);
      y_max = std::max(y_max, r.com_y[i]);
    }
    const double tau = std::sqrt(0.48 / 9.81);
    const double sway = 0.08 * (1.0 - 1.0 / std::cosh(0.2 / tau));
    EXPECT_NEAR(y_max - y_min, 2 * sway, 0.005) << "v=" << v;
    EXPECT_NEAR(0.5 * (y_max + y_min), 0.0, 0.01) << "v=" << v;
    // Each swing ends on the target the MPC gave just before touchdown (frozen late in the swing).
    ASSERT_GE(world.touchdowns.size(), 20U);
    for (std::size_t i = 0; i < world.touchdowns.size() && i < world.targets_at_touchdown.size();
         ++i) {
      EXPECT_LT((world.touchdowns[i] - world.targets_at_touchdown[i]).norm(), 2e-3) << "step " << i;
    }
    // The swing foot clears the ground by about z_cl and never goes below it.
    EXPECT_GT(world.min_swing_z, -1e-3);
    EXPECT_NEAR(world.max_swing_z, params().swing_clearance_m, 0.01);
  }
}

TEST(GaitGenerator, SteersAtTheCommandedYawRate) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  gait.reset(world.in);
  const double wz = 0.3;
  const RunResult r = run(gait, world, 10.0, {0.2, 0.0, wz}, -1.0);
  // Base yaw rate over the last 4 s (unwrapped).
  double yaw_change = 0;
  for (std::size_t i = r.base_yaw.size() - 4000; i < r.base_yaw.size(); ++i) {
    double d = r.base_yaw[i] - r.base_yaw[i - 1];
    if (d > M_PI) d -= 2 * M_PI;
    if (d < -M_PI) d += 2 * M_PI;
    yaw_change += d;
  }
  EXPECT_NEAR(yaw_change / 4.0, wz, 0.03);
  // The feet turn with the base.
  EXPECT_NEAR(std::remainder(yaw_of(world.in.foot[kLeft].q) - r.base_yaw.back(), 2 * M_PI), 0.0,
              0.15);
}

TEST(GaitGenerator, StopsBackToStandingWithTheCoMBetweenTheFeet) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  gait.reset(world.in);
  const RunResult r = run(gait, world, 10.0, {0.3, 0.0, 0.0}, 4.0);
  EXPECT_EQ(r.final_phase, GaitPhase::kStanding);
  const Eigen::Vector3d mid = 0.5 * (world.in.foot[kLeft].p + world.in.foot[kRight].p);
  EXPECT_LT((world.in.com_p.head<2>() - mid.head<2>()).norm(), 2e-3);
  EXPECT_LT(world.in.com_v.norm(), 1e-2);
  // Feet side by side, 2d apart, after the zero-command phases.
  const Eigen::Vector3d lr = world.in.foot[kLeft].p - world.in.foot[kRight].p;
  EXPECT_NEAR(lr.head<2>().norm(), 2 * params().mpc.half_step_width_m, 0.01);
  EXPECT_GT(r.com_x.back(), 0.5);  // it did walk
}

TEST(GaitGenerator, FollowsACommandChangeMidWalk) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  gait.reset(world.in);
  run(gait, world, 6.0, {0.1, 0.0, 0.0}, -1.0);
  const RunResult r = run(gait, world, 8.0, {0.35, 0.0, 0.0}, -1.0);
  const std::size_t n = r.com_x.size();
  const double speed = (r.com_x[n - 1] - r.com_x[n - 4000]) / 4.0;
  EXPECT_NEAR(speed, 0.35, 0.02);
}

TEST(GaitGenerator, DoubleSupportWeightsTheFootNearerTheCoM) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  gait.reset(world.in);
  GaitOutput out;
  world.in.com_p.y() = 0.04;  // towards the left foot
  gait.update(world.in, kDt, out);
  EXPECT_GT(out.support_weight[kLeft], out.support_weight[kRight]);
  EXPECT_NEAR(out.support_weight[kLeft] + out.support_weight[kRight], 1.0, 1e-12);
}

// Blind walking up a 10° slope in the ideal world: a landed foot takes the ground's pose (it
// conforms, as a compliant ankle does). The swing foot lands on the plane of the stance sole: at
// touchdown its height is the ground's within a few mm and its tilt within the dead band, where a
// level-ground guess misses by the rise of the step.
TEST(GaitGenerator, SwingFootLandsOnThePlaneOfTheStanceSole) {
  const double slope = 10.0 * M_PI / 180.0;
  const Eigen::Quaterniond ground_q(Eigen::AngleAxisd(-slope, Eigen::Vector3d::UnitY()));
  auto ground_z = [&](double x) { return std::tan(slope) * x; };
  for (const double max_tilt : {0.35, 0.0}) {
    GaitParams p = params();
    p.max_terrain_tilt_rad = max_tilt;
    GaitGenerator gait(p);
    IdealWorld world(p);
    for (auto& f : world.in.foot) f.q = ground_q;
    gait.reset(world.in);
    GaitOutput out;
    double worst_dz = 0.0, worst_tilt = 0.0;
    int touchdowns = 0;
    Support prev_support = Support::kRight;
    GaitPhase prev_phase = GaitPhase::kStanding;
    for (int k = 0; k < 6000; ++k) {
      world.in.command = {0.2, 0.0, 0.0};
      world.in.walk = true;
      gait.update(world.in, kDt, out);
      if (prev_phase == GaitPhase::kSingleSupport && out.phase == GaitPhase::kSingleSupport &&
          out.support != prev_support) {
        FootMeasurement& landed = world.in.foot[side_index(prev_support) == kLeft ? kRight : kLeft];
        if (k > 2000) {  // after the first steps
          worst_dz = std::max(worst_dz, std::abs(landed.p.z() - ground_z(landed.p.x())));
          worst_tilt = std::max(
              worst_tilt, landed.q.angularDistance(
                              ground_q * Eigen::Quaterniond(Eigen::AngleAxisd(
                                             yaw_of(landed.q), Eigen::Vector3d::UnitZ()))));
          ++touchdowns;
        }
        // The ground catches the foot: on the slope, conforming to it.
        landed.p.z() = ground_z(landed.p.x());
        landed.q = ground_q * Eigen::Quaterniond(Eigen::AngleAxisd(yaw_of(landed.q), Eigen::Vector3d::UnitZ()));
        landed.v.setZero();
        landed.w.setZero();
      }
      prev_phase = out.phase;
      prev_support = out.support;
      world.integrate(out);
      // The CoM rides up the slope with the stance foot (the generator holds z0 above it).
    }
    std::printf("max terrain tilt %.2f: %d touchdowns, worst height error %.4f m, tilt error %.3f rad\n",
                max_tilt, touchdowns, worst_dz, worst_tilt);
    EXPECT_GT(touchdowns, 5);
    if (max_tilt > 0.0) {
      EXPECT_LT(worst_dz, 0.006);
      EXPECT_LT(worst_tilt, 0.05 + 0.01);  // the 0.05 rad dead band
    } else {
      EXPECT_GT(worst_dz, 0.01);  // level guess: misses by the rise of the step
      EXPECT_GT(worst_tilt, slope - 0.01);
    }
  }
}

// Heading hold: both feet slip 0.2 rad in yaw while walking straight; the walk turns back to
// the commanded (integrated) heading. Without it the new heading is kept.
TEST(GaitGenerator, HeadingHoldUndoesAYawSlipOfTheFeet) {
  for (const double gain : {1.0, 0.0}) {
    GaitParams p = params();
    p.heading_gain = gain;
    GaitGenerator gait(p);
    IdealWorld world(p);
    gait.reset(world.in);
    (void)run(gait, world, 3.0, {0.2, 0.0, 0.0}, -1.0);
    const Eigen::Quaterniond slip(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()));
    for (auto& f : world.in.foot) f.q = slip * f.q;
    const RunResult r = run(gait, world, 6.0, {0.2, 0.0, 0.0}, -1.0);
    std::printf("heading gain %.1f: base yaw after the slip %.3f rad\n", gain, r.base_yaw.back());
    if (gain > 0.0) {
      EXPECT_NEAR(r.base_yaw.back(), 0.0, 0.03);
    } else {
      EXPECT_NEAR(r.base_yaw.back(), 0.2, 0.03);
    }
  }
}

// Issue 12, step timing adaptation: steady walking keeps the paper's Δt exactly (the MPC
// objective is zero at the nominal time), while a sideways push towards the stance side ends the
// current step early so that the other leg can step out sooner; with the adaptation off the phase
// keeps its duration.
TEST(GaitGenerator, StepTimingAdaptsToAPushAndKeepsTheNominalTimingOtherwise) {
  for (const bool adapt : {true, false}) {
    GaitParams p = params();
    p.step_timing_adaptation = adapt;
    GaitGenerator gait(p);
    IdealWorld world(p);
    gait.reset(world.in);
    GaitOutput out;
    int retimed_before_push = -1;
    double shortest_after_push = 1e9;
    bool pushed = false;
    for (int k = 0; k < 9000; ++k) {
      world.in.command = {0.2, 0.0, 0.0};
      world.in.walk = true;
      gait.update(world.in, kDt, out);
      if (!pushed && k * kDt > 6.0 && out.phase == GaitPhase::kSingleSupport &&
          out.phase_time_s > 0.1 && out.phase_time_s < 0.102) {
        // Towards the stance side, 0.25 m/s: the swing foot cannot step there (crossing).
        const double side = out.support == Support::kLeft ? 1.0 : -1.0;
        world.in.com_v.y() += side * 0.25;
        retimed_before_push = out.events.retimed_phases;
        pushed = true;
      }
      if (pushed && out.phase == GaitPhase::kSingleSupport && shortest_after_push == 1e9) {
        shortest_after_push = out.phase_duration_s;  // the pushed phase, as (re)planned
      }
      if (pushed && out.phase == GaitPhase::kSingleSupport) {
        shortest_after_push = std::min(shortest_after_push, out.phase_duration_s);
      }
      world.integrate(out);
    }
    ASSERT_TRUE(pushed);
    if (adapt) {
      // Retimed at most during the start (the first full phases settle the limit cycle).
      EXPECT_LE(retimed_before_push, 3);
      EXPECT_LT(shortest_after_push, p.mpc.step_duration_s - 0.05);
      EXPECT_GE(shortest_after_push, p.min_step_fraction * p.mpc.step_duration_s - 1e-9);
      EXPECT_GT(out.events.retimed_phases, retimed_before_push);
    } else {
      EXPECT_EQ(out.events.retimed_phases, 0);
      EXPECT_DOUBLE_EQ(shortest_after_push, p.mpc.step_duration_s);
    }
    // Either way the ideal LIPM walk recovers: the CoM is back near the centre line.
    EXPECT_LT(std::abs(world.in.com_p.y()), 0.15) << "adapt " << adapt;
  }
}

TEST(GaitGenerator, UpdateDoesNotAllocate) {
  GaitGenerator gait(params());
  IdealWorld world(params());
  gait.reset(world.in);
  GaitOutput out;
  world.in.walk = true;
  world.in.command = {0.2, 0.0, 0.1};
  test::AllocationCounter counter;
  for (int k = 0; k < 3000; ++k) {
    gait.update(world.in, kDt, out);
    world.integrate(out);
  }
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_GT(out.steps, 3);
}

TEST(GaitGenerator, RejectsInvalidParametersByName) {
  GaitParams p = params();
  p.swing_clearance_m = -0.01;
  try {
    GaitGenerator g(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("swing_clearance_m"), std::string::npos);
  }
  p = params();
  p.swing_freeze_s = 0.5;  // longer than the phase
  EXPECT_THROW(GaitGenerator{p}, std::invalid_argument);
  p = params();
  p.com_kp.x() = -1;
  EXPECT_THROW(GaitGenerator{p}, std::invalid_argument);
}

}  // namespace
}  // namespace comand::control
