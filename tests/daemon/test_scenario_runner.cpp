// The headless scenario runner: reports, determinism, errors.
#include "daemon/scenario_runner.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "sim/terrain.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon {
namespace {

sim::Scenario short_walk() {
  sim::Scenario s = sim::load_scenario(test::source_dir() / "config/scenarios/walk_flat.yaml");
  s.duration_s = 6.0;
  return s;
}

TEST(ScenarioRunner, ReportsAWalkAndIsDeterministic) {
  const sim::Scenario s = short_walk();
  const ScenarioReport a = run_scenario(s, control::ControllerConfig{});
  const ScenarioReport b = run_scenario(s, control::ControllerConfig{});
  EXPECT_FALSE(a.fell);
  EXPECT_DOUBLE_EQ(a.sim_time_s, 6.0);
  EXPECT_GT(a.steps, 8);
  EXPECT_GT(a.distance_m, 0.4);  // ramped to 0.2 m/s over 1-3 s
  EXPECT_NEAR(a.mean_vx_mps, 0.2, 0.05);
  EXPECT_EQ(a.qp_failures, 0U);
  EXPECT_GT(a.cycle_us.p50, 0.0);
  // Same scenario and seed: the same report, timings aside.
  EXPECT_EQ(to_json(a, false), to_json(b, false));
  const auto j = nlohmann::json::parse(to_json(a));
  for (const char* key :
       {"fell", "fall_time_s", "sim_time_s", "wall_time_s", "distance_m", "mean_velocity",
        "velocity_tracking_rmse", "steps", "max_tilt_deg", "timing_us", "qp_failures"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_TRUE(j["timing_us"].contains("mpc"));
  EXPECT_TRUE(j["mean_velocity"].contains("yaw"));
  // The supervisor never left standing/walking: no damping episode.
  EXPECT_FALSE(a.left_standing_walking);
  EXPECT_TRUE(a.damping_episodes.empty());
  EXPECT_EQ(j["supervisor"]["left_standing_walking"], false);
  EXPECT_TRUE(j["supervisor"]["damping_episodes"].is_array());
  EXPECT_TRUE(j["supervisor"]["damping_episodes"].empty());
}

TEST(ScenarioRunner, WalksAtThirtyCentimetresPerSecondWithARampedCommand) {
  const sim::Scenario s = sim::load_scenario(test::source_dir() / "config/scenarios/walk_0p3.yaml");
  const ScenarioReport r = run_scenario(s, control::ControllerConfig{});
  EXPECT_FALSE(r.fell) << r.fall_reason << " at " << r.fall_time_s;
  EXPECT_NEAR(r.mean_vx_mps, 0.3, 0.06);
  EXPECT_NEAR(r.mean_vy_mps, 0.0, 0.03);
  EXPECT_EQ(r.qp_failures, 0U);
}

TEST(ScenarioRunner, DetectsAFall) {
  sim::Scenario s = short_walk();
  sim::Push shove;  // far beyond what one step can catch
  shove.start_s = 2.0;
  shove.duration_s = 0.5;
  shove.link = "torso";
  shove.force_n = 400.0;
  shove.direction = {0.0, 1.0, 0.0};
  s.pushes.push_back(shove);
  const ScenarioReport r = run_scenario(s, control::ControllerConfig{});
  EXPECT_TRUE(r.fell);
  EXPECT_GT(r.fall_time_s, 2.0);
  EXPECT_LT(r.sim_time_s, 6.0);
  EXPECT_FALSE(r.fall_reason.empty());
  // The supervisor damped on the way down: the episode, its cause and time are reported.
  ASSERT_FALSE(r.damping_episodes.empty());
  const DampingEpisode& e = r.damping_episodes.front();
  EXPECT_EQ(e.state, "damping");
  EXPECT_EQ(e.cause, r.supervisor_fault);
  EXPECT_FALSE(e.cause.empty());
  EXPECT_GT(e.start_s, 2.0);
  EXPECT_LE(e.start_s, r.fall_time_s + 1e-9);
  EXPECT_DOUBLE_EQ(e.start_s, r.supervisor_fault_time_s);
  EXPECT_LT(e.end_s, 0.0);  // still damping at the end
  EXPECT_TRUE(r.left_standing_walking);
  const auto j = nlohmann::json::parse(to_json(r));
  ASSERT_EQ(j["supervisor"]["damping_episodes"].size(), r.damping_episodes.size());
  EXPECT_EQ(j["supervisor"]["damping_episodes"][0]["cause"], e.cause);
  EXPECT_TRUE(j["supervisor"]["damping_episodes"][0]["end_s"].is_null());
}

// Falls are judged against the terrain under the robot: a base 0.5 m above a slope that has
// descended 0.8 m is upright, not "base_low" (the world height would say it fell).
TEST(ScenarioRunner, FallRuleUsesTheTerrainUnderTheBase) {
  sim::TerrainSettings t;
  t.kind = sim::TerrainSettings::Kind::slope;
  t.slope_angle_deg = 15.0;
  t.slope_direction_deg = 0.0;  // rising along +x: descending towards -x
  const sim::Terrain terrain(t, 1);
  sim::GroundTruth g{};
  g.base.rotation = {0.0, 0.0, 0.0, 1.0};
  const double x = -3.0;
  const double ground = terrain.height_m(x, 0.0);
  ASSERT_LT(ground, -0.7);
  g.base.translation = {x, 0.0, ground + 0.5};
  const double start_height = 0.55;  // the base's height above the terrain at the start
  EXPECT_EQ(fall_reason(g, terrain, start_height), nullptr);
  EXPECT_NEAR(base_height_above_terrain_m(g, terrain), 0.5, 1e-9);
  // Sunk to 0.2 m above the local ground: a fall.
  g.base.translation[2] = ground + 0.2;
  ASSERT_NE(fall_reason(g, terrain, start_height), nullptr);
  EXPECT_STREQ(fall_reason(g, terrain, start_height), "base_low");
  // Tilted over 45° and a knee on the ground are falls anywhere.
  g.base.translation[2] = ground + 0.5;
  g.base.rotation = {std::sin(0.5), 0.0, 0.0, std::cos(0.5)};  // 57° about x
  EXPECT_STREQ(fall_reason(g, terrain, start_height), "tilt");
  g.base.rotation = {0.0, 0.0, 0.0, 1.0};
  g.other_contact_points = 1;
  EXPECT_STREQ(fall_reason(g, terrain, start_height), "non_foot_contact");
}


TEST(ScenarioRunner, RejectsAPeriodMismatch) {
  sim::Scenario s = short_walk();
  control::ControllerConfig c;
  c.period_s = 0.002;
  EXPECT_THROW((void)run_scenario(s, c), std::runtime_error);
}

// Issue 14: strider has no hip yaw (control::turn_authority): the daemon refuses a walk command
// with a yaw rate and says why, naming the robot and its legs' joints; straight walking is taken.
TEST(ScenarioRunner, ARobotThatCannotTurnRefusesAYawRateNamingWhy) {
  const sim::Scenario s = sim::load_scenario(test::source_dir() / "tests/data/robots/strider/scenarios/stand.yaml");
  ScenarioSession session(s, control::ControllerConfig{});
  const RequestOutcome refused = session.runtime().request_walk({0.1, 0.0, 0.3});
  ASSERT_TRUE(refused.has_value());
  EXPECT_EQ(refused->code, "invalid_argument");
  EXPECT_NE(refused->message.find("walk: wz = 0.300000 rad/s: robot 'strider' cannot turn on its feet"), std::string::npos)
      << refused->message;
  EXPECT_NE(refused->message.find("r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll"), std::string::npos)
      << refused->message;
  EXPECT_FALSE(session.runtime().request_walk({0.1, 0.0, 0.0}).has_value());
}

}  // namespace
}  // namespace comand::daemon
