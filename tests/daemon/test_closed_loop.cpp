// Closed loop: the whole controller (estimator → L3 → L2 → L1) drives the Bullet COMAN through its
// sensors only, through the daemon runtime (emulated drives on in-process CAN, RobotHardware,
// supervisor) in lockstep (daemon::ScenarioSession). Every test also asserts that the supervisor
// never left standing/walking.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "control/params.hpp"
#include "daemon/scenario_runner.hpp"
#include "sim/scenario.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

sim::Scenario scenario(const std::string& file, const std::vector<sim::Push>& pushes = {}) {
  sim::Scenario s = sim::load_scenario(test::source_dir() / "config/scenarios" / file);
  s.pushes.insert(s.pushes.end(), pushes.begin(), pushes.end());
  return s;
}

// Largest base tilt accepted while walking: 10°, as the walking scenario tests (the robot walks
// with a few degrees; 17-29° is a robot about to fall).
constexpr double kMaxWalkTiltRad = 10.0 * M_PI / 180.0;

double tilt_of(const sim::GroundTruth& truth) {
  const auto& q = truth.base.rotation;
  const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
  return std::acos(std::clamp((b * Eigen::Vector3d::UnitZ()).z(), -1.0, 1.0));
}

struct Loop {
  daemon::ScenarioSession sim;  // armed and standing once constructed
  sim::GroundTruth truth;
  double min_com_z = 1e9;  // lowest CoM height seen by run()

  explicit Loop(const std::string& file, const std::vector<sim::Push>& pushes = {})
      : sim(scenario(file, pushes), control::ControllerConfig{}), truth(sim.truth()) {}

  // Runs `seconds`; returns the number of cycles the controller failed.
  int run(double seconds, control::VelocityCommand cmd, bool walk, double& min_base_z,
          double& max_tilt_rad) {
    int failures = 0;
    const int ticks = static_cast<int>(std::lround(seconds / 0.001));
    for (int k = 0; k < ticks; ++k) {
      if (sim.step(cmd, walk) != control::ControllerStatus::kOk) ++failures;
      truth = sim.truth();
      min_base_z = std::min(min_base_z, truth.base.translation[2]);
      min_com_z = std::min(min_com_z, truth.com_m[2]);
      max_tilt_rad = std::max(max_tilt_rad, tilt_of(truth));
    }
    EXPECT_FALSE(sim.left_standing_walking())
        << "supervisor " << daemon::to_string(sim.state()) << ", fault "
        << daemon::to_string(sim.runtime().supervisor().last_fault());
    return failures;
  }
};

TEST(ClosedLoop, ComanStandsThirtySecondsOnFlatGround) {
  Loop loop("stand_flat.yaml");
  const double com_z0 = loop.truth.com_m[2];
  const double com_x0 = loop.truth.com_m[0], com_y0 = loop.truth.com_m[1];
  double min_z = 1e9, tilt = 0;
  const int failures = loop.run(30.0, {}, false, min_z, tilt);
  EXPECT_EQ(failures, 0);
  // The controller lowers the CoM by |com_height_offset_m| from the nominal posture on purpose;
  // beyond that (plus 1.5 cm) it must not sink.
  const double lowering = -control::ControllerConfig{}.com_height_offset_m;
  EXPECT_GT(loop.min_com_z, com_z0 - lowering - 0.015);
  // The CoM holds the LIPM height z0 above the soles.
  const double sole_z =
      0.5 * (loop.truth.left_sole.translation[2] + loop.truth.right_sole.translation[2]);
  EXPECT_NEAR(loop.truth.com_m[2] - sole_z,
              loop.sim.controller().gait_generator().params().mpc.com_height_m, 0.01);
  EXPECT_LT(tilt, 0.05);
  EXPECT_LT(std::hypot(loop.truth.com_m[0] - com_x0, loop.truth.com_m[1] - com_y0), 0.02);
  EXPECT_EQ(loop.truth.other_contact_points, 0U);
}

TEST(ClosedLoop, ComanStandsThroughTenNewtonPushesFromEightDirections) {
  for (int k = 0; k < 8; ++k) {
    const double a = k * M_PI / 4.0;
    sim::Push push;
    push.start_s = 1.0;
    push.duration_s = 0.3;
    push.link = "torso";
    push.force_n = 10.0;
    push.direction = {std::cos(a), std::sin(a), 0.0};
    Loop loop("stand_flat.yaml", {push});
    // Standing CoM height: the nominal posture's, lowered by the controller on purpose.
    const double com_z_standing = loop.truth.com_m[2] + control::ControllerConfig{}.com_height_offset_m;
    double min_z = 1e9, tilt = 0;
    EXPECT_EQ(loop.run(4.0, {}, false, min_z, tilt), 0) << "direction " << k;
    EXPECT_GT(loop.min_com_z, 0.9 * com_z_standing) << "direction " << k;
    EXPECT_LT(tilt, 0.2) << "direction " << k;
    EXPECT_EQ(loop.truth.other_contact_points, 0U) << "direction " << k;
  }
}

TEST(ClosedLoop, ComanWalksForwardAtTwentyCentimetresPerSecond) {
  Loop loop("stand_flat.yaml");
  const double z0 = loop.truth.base.translation[2];
  double min_z = 1e9, tilt = 0;
  EXPECT_EQ(loop.run(1.0, {}, false, min_z, tilt), 0);
  const double x_start = loop.truth.com_m[0];
  EXPECT_EQ(loop.run(10.0, {0.2, 0.0, 0.0}, true, min_z, tilt), 0);
  const double speed = (loop.truth.com_m[0] - x_start) / 10.0;
  std::printf("walk: mean speed %.3f m/s, steps %d, min base z %.3f (z0 %.3f), max tilt %.3f rad\n",
              speed, loop.sim.controller().gait().steps, min_z, z0, tilt);
  EXPECT_GT(min_z, 0.6 * z0);
  EXPECT_LT(tilt, kMaxWalkTiltRad);
  EXPECT_EQ(loop.truth.other_contact_points, 0U);
  EXPECT_NEAR(speed, 0.2, 0.04);
}

struct WalkResult {
  double speed = 0, yaw_rate = 0, min_z = 1e9, tilt = 0, z0 = 0;
  int failures = 0, steps = 0;
  std::size_t other_contacts = 0;
};

WalkResult walk(const std::string& file, control::VelocityCommand cmd, double seconds,
                const std::vector<sim::Push>& pushes = {}) {
  Loop loop(file, pushes);
  WalkResult r;
  r.z0 = loop.truth.base.translation[2];
  r.failures += loop.run(1.0, {}, false, r.min_z, r.tilt);
  auto yaw = [&] {
    const auto& q = loop.truth.base.rotation;
    const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
    const Eigen::Vector3d x = b * Eigen::Vector3d::UnitX();
    return std::atan2(x.y(), x.x());
  };
  // Mean velocity over the last half, in the frame of the start heading.
  r.failures += loop.run(seconds / 2, cmd, true, r.min_z, r.tilt);
  const double x0 = loop.truth.com_m[0], y0 = loop.truth.com_m[1], yaw0 = yaw();
  double unwrapped = 0, prev = yaw0;
  const int chunks = 20;
  for (int c = 0; c < chunks; ++c) {
    r.failures += loop.run(seconds / 2 / chunks, cmd, true, r.min_z, r.tilt);
    const double now = yaw();
    unwrapped += std::remainder(now - prev, 2 * M_PI);
    prev = now;
  }
  // Signed: the chord's component along the heading at the start of the measurement (a robot
  // walking backwards has a negative speed; no sign is forced).
  const double dx = loop.truth.com_m[0] - x0, dy = loop.truth.com_m[1] - y0;
  const double chord = std::hypot(dx, dy);
  const double along = std::cos(yaw0) * dx + std::sin(yaw0) * dy;
  r.speed = (along >= 0.0 ? chord : -chord) / (seconds / 2);
  r.yaw_rate = unwrapped / (seconds / 2);
  r.steps = loop.sim.controller().gait().steps;
  r.other_contacts = loop.truth.other_contact_points;
  std::printf(
      "walk vx %.2f vy %.2f wz %.2f: speed %.3f m/s, yaw rate %.3f rad/s, steps %d, min z "
      "%.3f/%.3f, tilt %.3f, failures %d\n",
      cmd.vx_mps, cmd.vy_mps, cmd.wz_radps, r.speed, r.yaw_rate, r.steps, r.min_z, r.z0, r.tilt,
      r.failures);
  return r;
}

// Runs `cycles` runtime cycles after 200 settling ones (Bullet builds its contact manifolds in
// the first steps after the gantry releases the robot: simulator, not daemon code), requesting
// `cmd` at cycle `walk_at`; asserts that every cycle's controller succeeded and that it walked
// (single support, MPC, swing all ran). Returns the allocations counted inside the cycles.
std::size_t allocations_while_walking(daemon::Runtime& rt, int cycles, int walk_at, control::VelocityCommand cmd) {
  for (int k = 0; k < 200; ++k) rt.cycle();
  std::size_t allocations = 0;
  for (int k = 0; k < cycles; ++k) {
    if (k == walk_at) {
      EXPECT_FALSE(rt.request_walk(cmd));
    }
    {
      test::AllocationCounter counter;
      rt.cycle();
      allocations += counter.count();
    }
    EXPECT_EQ(rt.status().controller_status, control::ControllerStatus::kOk) << "cycle " << k;
    if (rt.status().controller_status != control::ControllerStatus::kOk) break;
  }
  EXPECT_EQ(rt.supervisor().state(), daemon::SupervisorState::kWalking);
  EXPECT_GT(rt.controller().gait().steps, 3);
  return allocations;
}

TEST(ClosedLoop, RuntimeCycleDoesNotAllocateWhileStandingAndWalking) {
  Loop loop("stand_flat.yaml");
  // From standing through the start of the walk and 2.5 s of walking.
  EXPECT_EQ(allocations_while_walking(loop.sim.runtime(), 3000, 500, {0.2, 0.0, 0.1}), 0U) << "over 3000 cycles";
}

// The same with the delay compensation on (20 ms sensor delay told to the controller): the
// prediction replays the held torques of the upper-body drives (rate_divider 4) through the
// contact-constrained response, every cycle, without allocating.
TEST(ClosedLoop, RuntimeCycleWithDelayCompensationDoesNotAllocate) {
  const sim::Scenario s = scenario("delay_20ms_0p2.yaml");
  const control::ControllerConfig c = control::with_controller_params(control::ControllerConfig{}, s.controller_params);
  ASSERT_GT(c.delay_compensation_s, 0.0);
  daemon::ScenarioSession session(s, c);
  EXPECT_EQ(allocations_while_walking(session.runtime(), 2500, 300, {0.2, 0.0, 0.0}), 0U) << "over 2500 cycles";
}

// The same with the held upper-body torques fixed in the whole-body QP (wbc.fix_held_torques, no
// delay told): every cycle some of the 250 Hz upper-body drives hold their torque.
TEST(ClosedLoop, RuntimeCycleWithHeldTorquesInTheQpDoesNotAllocate) {
  const sim::Scenario s = scenario("stand_flat.yaml");
  control::ControllerConfig c = control::with_controller_params(control::ControllerConfig{}, s.controller_params);
  c.wbc.fix_held_torques = true;
  daemon::ScenarioSession session(s, c);
  EXPECT_EQ(allocations_while_walking(session.runtime(), 2500, 300, {0.2, 0.0, 0.1}), 0U) << "over 2500 cycles";
  EXPECT_GT(session.runtime().controller().wbc().held_joints(), 0);
}

void expect_upright(const WalkResult& r) {
  EXPECT_EQ(r.failures, 0);
  EXPECT_GT(r.min_z, 0.6 * r.z0);
  EXPECT_LT(r.tilt, kMaxWalkTiltRad);
  EXPECT_EQ(r.other_contacts, 0U);
}

TEST(ClosedLoop, WalksBackwardAndSlowlyAtTheCommandedSpeed) {
  for (double v : {-0.2, 0.1}) {
    const WalkResult r = walk("stand_flat.yaml", {v, 0, 0}, 12.0);
    expect_upright(r);
    EXPECT_NEAR(r.speed, v, 0.2 * std::abs(v)) << "v=" << v;
    EXPECT_NEAR(r.yaw_rate, 0.0, 0.02);
  }
}

TEST(ClosedLoop, SteersWhileWalking) {
  const WalkResult r = walk("stand_flat.yaml", {0.2, 0, 0.3}, 12.0);
  expect_upright(r);
  EXPECT_NEAR(r.yaw_rate, 0.3, 0.06);
  // r.speed is the chord over the 6 s measured: on an arc of angle θ at 0.2 m/s the chord speed
  // is 0.2 sin(θ/2) / (θ/2).
  const double half_angle = 0.5 * r.yaw_rate * 6.0;
  EXPECT_NEAR(r.speed, 0.2 * std::sin(half_angle) / half_angle, 0.04);
}

TEST(ClosedLoop, RecoversFromALateralTenNewtonPushWhileWalking) {
  for (double side : {1.0, -1.0}) {
    sim::Push push;
    push.start_s = 5.0;
    push.duration_s = 0.3;
    push.link = "torso";
    push.force_n = 10.0;
    push.direction = {0.0, side, 0.0};
    const WalkResult r = walk("stand_flat.yaml", {0.2, 0, 0}, 12.0, {push});
    expect_upright(r);
    EXPECT_NEAR(r.speed, 0.2, 0.04);
  }
}

}  // namespace
}  // namespace comand
