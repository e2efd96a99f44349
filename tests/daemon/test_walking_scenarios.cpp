// Issue 6 (and the robustness scenarios of paper section V): closed-loop scenario files of
// config/scenarios/ run through daemon::run_scenario, as coman-scenario runs them, with the one
// default controller configuration. Each asserts no fall, no failed controller cycle and the mean
// velocity over the steady part (the report's second half) within 5 % of the command (issue 12),
// with less than 0.02 m/s of drift along the axis not commanded.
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

struct WalkCase {
  const char* file;
  double vx;  // command over the steady part (second half of the run), m/s
  double wz;  // rad/s
  double vy = 0.0;  // m/s
};

void PrintTo(const WalkCase& c, std::ostream* os) { *os << c.file; }

class WalkingScenario : public ::testing::TestWithParam<WalkCase> {};

TEST_P(WalkingScenario, DoesNotFallAndTracksTheCommandedSpeed) {
  const WalkCase& c = GetParam();
  const sim::Scenario s = load(c.file);
  // The command over the steady part is what the case says (a check of the case itself).
  for (double t = 0.5 * s.duration_s; t < s.duration_s; t += 0.5) {
    const sim::VelocityCommand cmd = sim::command_at(s.command, t);
    ASSERT_DOUBLE_EQ(cmd.vx_m_s, c.vx) << "t " << t;
    ASSERT_DOUBLE_EQ(cmd.vy_m_s, c.vy) << "t " << t;
    ASSERT_DOUBLE_EQ(cmd.wz_rad_s, c.wz) << "t " << t;
  }
  const daemon::ScenarioReport r = daemon::run_scenario(s, control::ControllerConfig{});
  std::printf("%s: fell %d (%s at %.2f s), mean vx %.3f vy %.3f wz %.3f, rmse %.3f, steps %d, "
              "max tilt %.1f deg\n",
              c.file, r.fell ? 1 : 0, r.fall_reason.c_str(), r.fall_time_s, r.mean_vx_mps,
              r.mean_vy_mps, r.mean_wz_radps, r.velocity_tracking_rmse, r.steps, r.max_tilt_deg);
  ASSERT_FALSE(r.fell) << r.fall_reason << " at " << r.fall_time_s << " s";
  EXPECT_DOUBLE_EQ(r.sim_time_s, s.duration_s);
  EXPECT_EQ(r.qp_failures, 0U);
  EXPECT_EQ(r.estimator_failures, 0U);
  // The supervisor stayed in standing/walking: no damping episode.
  EXPECT_FALSE(r.left_standing_walking) << r.supervisor_state;
  EXPECT_TRUE(r.damping_episodes.empty()) << r.damping_episodes.front().cause;
  EXPECT_LT(r.max_tilt_deg, 10.0);
  // Within 5 % of the command; when turning, vx is the heading-frame speed along the arc.
  const double speed = std::hypot(c.vx, c.vy);
  EXPECT_NEAR(r.mean_vx_mps, c.vx, c.vx != 0.0 ? 0.05 * speed : 0.02);
  EXPECT_NEAR(r.mean_vy_mps, c.vy, c.vy != 0.0 ? 0.05 * speed : 0.02);
  if (c.wz != 0.0) {
    EXPECT_NEAR(r.mean_wz_radps, c.wz, 0.05 * std::abs(c.wz));
  } else {
    EXPECT_NEAR(r.mean_wz_radps, 0.0, 0.03);
  }
  EXPECT_GT(r.steps, static_cast<int>(1.5 * s.duration_s));  // it walked the whole time
}

INSTANTIATE_TEST_SUITE_P(
    Flat, WalkingScenario,
    ::testing::Values(WalkCase{"walk_0p2_30s.yaml", 0.2, 0.0}, WalkCase{"walk_0p4_30s.yaml", 0.4, 0.0},
                      WalkCase{"walk_back_0p2_30s.yaml", -0.2, 0.0},
                      WalkCase{"walk_turn_0p2_30s.yaml", 0.2, 0.3},
                      WalkCase{"walk_push_lateral.yaml", 0.2, 0.0}),
    [](const ::testing::TestParamInfo<WalkCase>& p) {
      std::string n = p.param.file;
      return n.substr(0, n.find('.'));
    });

// Issue 12: the speed range, sideways and fast turning.
INSTANTIATE_TEST_SUITE_P(
    SpeedRange, WalkingScenario,
    ::testing::Values(WalkCase{"walk_0p5_30s.yaml", 0.5, 0.0}, WalkCase{"walk_0p6_30s.yaml", 0.6, 0.0},
                      WalkCase{"walk_back_0p3_30s.yaml", -0.3, 0.0},
                      WalkCase{"walk_left_0p15_30s.yaml", 0.0, 0.0, 0.15},
                      WalkCase{"walk_right_0p15_30s.yaml", 0.0, 0.0, -0.15},
                      WalkCase{"walk_turn_0p3_0p5_30s.yaml", 0.3, 0.5}),
    [](const ::testing::TestParamInfo<WalkCase>& p) {
      std::string n = p.param.file;
      return n.substr(0, n.find('.'));
    });

// Paper section V (Fig. 5): disturbances and model errors while walking at 0.2 m/s, and twice the
// paper's 10 ms delay (issue 12; the controller is told the delay, docs/walking.md).
INSTANTIATE_TEST_SUITE_P(
    Robustness, WalkingScenario,
    ::testing::Values(WalkCase{"delay_10ms.yaml", 0.2, 0.0}, WalkCase{"delay_20ms_0p2.yaml", 0.2, 0.0},
                      WalkCase{"delay_split_20ms_0p4.yaml", 0.4, 0.0}, WalkCase{"sensor_noise.yaml", 0.2, 0.0},
                      WalkCase{"backpack_1kg.yaml", 0.2, 0.0},
                      WalkCase{"friction_change.yaml", 0.2, 0.0},
                      WalkCase{"push_recovery.yaml", 0.2, 0.0},
                      WalkCase{"slope_15deg.yaml", 0.2, 0.0}),
    [](const ::testing::TestParamInfo<WalkCase>& p) {
      std::string n = p.param.file;
      return n.substr(0, n.find('.'));
    });

// Issue 12: blind walking over terrain the controller does not know (no terrain input): the
// paper's rough ground (Fig. 5D, +-5 cm, and +-6 cm, each on the file's own seed; other seeds:
// docs/walking.md) and flat -> slope transitions up and down 15 and 18 degrees.
INSTANTIATE_TEST_SUITE_P(
    BlindTerrain, WalkingScenario,
    ::testing::Values(WalkCase{"rough_5cm.yaml", 0.2, 0.0}, WalkCase{"rough_6cm.yaml", 0.2, 0.0},
                      WalkCase{"rough_terrain.yaml", 0.2, 0.0},
                      WalkCase{"slope_down_15deg.yaml", 0.2, 0.0},
                      WalkCase{"slope_down_18deg.yaml", 0.2, 0.0},
                      WalkCase{"slope_up_18deg.yaml", 0.2, 0.0}),
    [](const ::testing::TestParamInfo<WalkCase>& p) {
      std::string n = p.param.file;
      return n.substr(0, n.find('.'));
    });

// Start from standing with a command step, change the command mid-walk, stop back to standing,
// restart backwards and stop again.
TEST(WalkingScenarios, StartsStopsAndChangesCommandMidWalk) {
  const sim::Scenario s = load("walk_start_stop.yaml");
  daemon::ScenarioSession loop(s, control::ControllerConfig{});
  const double dt = s.physics.control_period_s;
  const auto ticks = static_cast<int>(std::lround(s.duration_s / dt));
  struct Mark {
    double t;
    double com_x, com_y, yaw;
    control::GaitPhase phase;
  };
  std::vector<Mark> marks;
  int failures = 0;
  auto yaw_of = [](const sim::Quat& q) {
    const Eigen::Quaterniond b(q[3], q[0], q[1], q[2]);
    const Eigen::Vector3d x = b * Eigen::Vector3d::UnitX();
    return std::atan2(x.y(), x.x());
  };
  for (int k = 0; k < ticks; ++k) {
    const double t = k * dt;
    const sim::VelocityCommand c = sim::command_at(s.command, t);
    const bool walk = std::abs(c.vx_m_s) + std::abs(c.vy_m_s) + std::abs(c.wz_rad_s) > 1e-3;
    if (loop.step({c.vx_m_s, c.vy_m_s, c.wz_rad_s}, walk) != control::ControllerStatus::kOk)
      ++failures;
    ASSERT_FALSE(loop.left_standing_walking())
        << "supervisor " << daemon::to_string(loop.state()) << " at " << t;
    const sim::GroundTruth& tr = loop.truth();
    ASSERT_EQ(tr.other_contact_points, 0U) << "fell at " << t;
    ASSERT_GT(tr.base.translation[2], 0.4) << "fell at " << t;
    if (k % 500 == 0)
      marks.push_back({t, tr.com_m[0], tr.com_m[1], yaw_of(tr.base.rotation),
                       loop.controller().gait().phase});
  }
  EXPECT_EQ(failures, 0);
  auto at = [&](double t) { return marks[static_cast<std::size_t>(std::lround(t / 0.5))]; };
  using control::GaitPhase;
  EXPECT_EQ(at(0.5).phase, GaitPhase::kStanding);
  EXPECT_EQ(at(6.5).phase, GaitPhase::kSingleSupport);
  // 1-7 s at 0.2 m/s (a step from standing): about 1 m forward.
  EXPECT_NEAR(at(7.0).com_x - at(1.0).com_x, 6.0 * 0.2, 0.3);
  // 7-12 s: 0.1 m/s turning right at 0.2 rad/s.
  EXPECT_NEAR(std::remainder(at(12.0).yaw - at(7.5).yaw, 2 * M_PI), -0.2 * 4.5, 0.25);
  // Stopped back to standing within 4 s of the stop command, and stays there.
  EXPECT_EQ(at(16.0).phase, GaitPhase::kStanding);
  EXPECT_LT(std::hypot(at(17.0).com_x - at(16.0).com_x, at(17.0).com_y - at(16.0).com_y), 0.01);
  // 17-23 s backwards at 0.15 m/s along the heading, then standing again.
  const double h = at(17.0).yaw;
  const double back = (at(23.0).com_x - at(17.5).com_x) * std::cos(h) +
                      (at(23.0).com_y - at(17.5).com_y) * std::sin(h);
  EXPECT_NEAR(back, -0.15 * 5.5, 0.2 * 0.15 * 5.5 + 0.1);
  EXPECT_EQ(at(29.5).phase, GaitPhase::kStanding);
  EXPECT_LT(std::hypot(at(29.5).com_x - at(28.0).com_x, at(29.5).com_y - at(28.0).com_y), 0.01);
}

}  // namespace
}  // namespace comand
