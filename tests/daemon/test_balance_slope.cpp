// Issue 5: COMAN stands 30 s on a 10° slope (facing up, facing down, across it), in closed loop
// on the Bullet simulator through its sensors only, through the daemon runtime
// (daemon::ScenarioSession); the supervisor must stay standing. The scenario places the robot with both soles
// flat on the incline and the base upright (initial.feet_on_terrain).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "daemon/scenario_runner.hpp"
#include "sim/scenario.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

double tilt_of(const sim::Quat& q) {
  const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
  return std::acos(std::clamp((b * Eigen::Vector3d::UnitZ()).z(), -1.0, 1.0));
}

double horizontal_distance(const sim::Vec3& a, const sim::Vec3& b) {
  return std::hypot(a[0] - b[0], a[1] - b[1]);
}

class BalanceOnSlope : public ::testing::TestWithParam<const char*> {};

TEST_P(BalanceOnSlope, StandsThirtySecondsWithoutDriftOrTilt) {
  const sim::Scenario s =
      sim::load_scenario(test::source_dir() / "config/scenarios" / GetParam());
  ASSERT_TRUE(s.initial.feet_on_terrain);
  ASSERT_EQ(s.terrain.kind, sim::TerrainSettings::Kind::slope);
  ASSERT_NEAR(std::abs(s.terrain.slope_angle_deg), 10.0, 1e-9);
  daemon::ScenarioSession loop(s, control::ControllerConfig{});
  const sim::GroundTruth start = loop.truth();
  sim::GroundTruth settled = start;  // after the CoM has moved over the feet
  double max_tilt = 0.0, min_base_z = 1e9;
  int failures = 0;
  const auto ticks = static_cast<int>(std::lround(s.duration_s / s.physics.control_period_s));
  for (int k = 0; k < ticks; ++k) {
    if (loop.step({}, false) != control::ControllerStatus::kOk) ++failures;
    ASSERT_EQ(loop.state(), daemon::SupervisorState::kStanding) << "at " << k;
    const sim::GroundTruth& t = loop.truth();
    max_tilt = std::max(max_tilt, tilt_of(t.base.rotation));
    if (k >= 2000) min_base_z = std::min(min_base_z, t.base.translation[2]);
    ASSERT_EQ(t.other_contact_points, 0U) << "a non-foot link touched the ground at " << t.time_s;
    if (k == 2000) settled = t;
  }
  const sim::GroundTruth& end = loop.truth();
  const double base_drift = horizontal_distance(end.base.translation, start.base.translation);
  const double creep = horizontal_distance(end.base.translation, settled.base.translation);
  const double slip = std::max(horizontal_distance(end.left_sole.translation, start.left_sole.translation),
                               horizontal_distance(end.right_sole.translation, start.right_sole.translation));
  std::printf("%s: base drift %.4f m (after 2 s: %.4f m), foot slip %.4f m, max tilt %.3f deg, "
              "base z %.4f (settled %.4f, start %.4f)\n",
              GetParam(), base_drift, creep, slip, max_tilt * 180.0 / M_PI, min_base_z,
              settled.base.translation[2], start.base.translation[2]);
  EXPECT_EQ(failures, 0);
  EXPECT_FALSE(loop.left_standing_walking());
  EXPECT_LT(base_drift, 0.04);  // includes the first second's shift of the CoM over the feet
  EXPECT_LT(creep, 0.01);       // then it stays put
  EXPECT_LT(slip, 0.005);
  EXPECT_LT(max_tilt, 2.0 * M_PI / 180.0);
  // After the first 2 s (the CoM moves over the feet and down to the controller's z0) the base
  // holds its height.
  EXPECT_GT(min_base_z, settled.base.translation[2] - 0.005);
  EXPECT_TRUE(end.left_foot.in_contact);
  EXPECT_TRUE(end.right_foot.in_contact);
}

INSTANTIATE_TEST_SUITE_P(TenDegrees, BalanceOnSlope,
                         ::testing::Values("stand_slope_10deg_up.yaml",
                                           "stand_slope_10deg_down.yaml",
                                           "stand_slope_10deg_side.yaml"),
                         [](const ::testing::TestParamInfo<const char*>& p) {
                           std::string n = p.param;
                           n = n.substr(0, n.find('.'));
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace
}  // namespace comand
