// Issue 12 (robust walking): scenario files of config/scenarios/ run through daemon::run_scenario
// (the daemon runtime with the emulated CiA 402 drives), with the one default controller
// configuration. Conditions beyond the paper's: 8 N s torso pushes (26.7 N x 0.3 s) while walking
// at 0.2 m/s, from 8 directions, each file six pushes at phases spread over one stride.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "daemon/scenario_runner.hpp"
#include "sim/scenario.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

sim::Scenario load(const std::string& file) {
  return sim::load_scenario(test::source_dir() / "config/scenarios" / file);
}

class StrongPush : public ::testing::TestWithParam<const char*> {};

TEST_P(StrongPush, EverySixPushesAreSurvivedWithoutDampingOrQpFailure) {
  const sim::Scenario s = load(std::string("push_8ns_") + GetParam() + ".yaml");
  // The file is what the test says: six pushes of 8 N s, at least 3 s apart.
  ASSERT_EQ(s.pushes.size(), 6U);
  for (std::size_t i = 0; i < s.pushes.size(); ++i) {
    EXPECT_NEAR(s.pushes[i].force_n * s.pushes[i].duration_s, 8.0, 1e-3);
    if (i > 0) {
      EXPECT_GE(s.pushes[i].start_s - s.pushes[i - 1].start_s, 3.0);
    }
  }
  const daemon::ScenarioReport r = daemon::run_scenario(s, control::ControllerConfig{});
  std::printf("%s: fell %d (%s at %.2f s), mean vx %.3f vy %.3f, steps %d, max tilt %.1f deg, "
              "supervisor %s %s\n",
              s.name.c_str(), r.fell ? 1 : 0, r.fall_reason.c_str(), r.fall_time_s, r.mean_vx_mps,
              r.mean_vy_mps, r.steps, r.max_tilt_deg, r.supervisor_state.c_str(),
              r.supervisor_fault.c_str());
  ASSERT_FALSE(r.fell) << r.fall_reason << " at " << r.fall_time_s << " s";
  EXPECT_DOUBLE_EQ(r.sim_time_s, s.duration_s);
  EXPECT_EQ(r.qp_failures, 0U);
  EXPECT_EQ(r.estimator_failures, 0U);
  EXPECT_EQ(r.supervisor_fault, "");
  EXPECT_EQ(r.supervisor_state, "walking");
  EXPECT_LT(r.max_tilt_deg, 15.0);
  // Still walking forward at about the command between and after the pushes.
  EXPECT_NEAR(r.mean_vx_mps, 0.2, 0.25 * 0.2);
  EXPECT_GT(r.steps, static_cast<int>(1.5 * (s.duration_s - 2.0)));
}

// The simulator's feet on a heightfield: a perfectly flat heightfield must walk like the plane.
// (Bullet's box-triangle contacts came with normals along the ground and 1 cm depths when a
// tilted swing foot's edge grazed a triangle, 2-10 kN for a step: COMAN fell at 2.9 s.)
TEST(HeightfieldFeet, AFlatHeightfieldWalksLikeThePlane) {
  sim::Scenario s = load("rough_5cm.yaml");
  ASSERT_EQ(s.terrain.kind, sim::TerrainSettings::Kind::rough);
  s.terrain.rough_amplitude_m = 0.0;
  s.duration_s = 8.0;
  const daemon::ScenarioReport r = daemon::run_scenario(s, control::ControllerConfig{});
  ASSERT_FALSE(r.fell) << r.fall_reason << " at " << r.fall_time_s << " s";
  EXPECT_EQ(r.qp_failures, 0U);
  EXPECT_EQ(r.supervisor_state, "walking");
  EXPECT_LT(r.max_tilt_deg, 5.0);
  EXPECT_GT(r.steps, 14);
}

INSTANTIATE_TEST_SUITE_P(EightDirections, StrongPush,
                         ::testing::Values("fwd", "fwd_left", "left", "back_left", "back",
                                           "back_right", "right", "fwd_right"));

}  // namespace
}  // namespace comand
