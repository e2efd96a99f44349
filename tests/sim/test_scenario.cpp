// Scenario files: every sample parses and builds a world; strict validation names the file, key,
// value and expectation; the command profile ramps as documented.

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>

#include "sim/scenario.hpp"
#include "sim/world.hpp"
#include "tests/support/paths.hpp"

namespace {

using namespace comand::sim;

std::filesystem::path scenarios_dir() { return comand::test::source_dir() / "config/scenarios"; }

const RobotDescription& coman() {
  static const RobotDescription d =
      load_robot_description(comand::test::source_dir() / "config/robots/coman/robot.yaml");
  return d;
}

std::string error_of(const std::string& yaml) {
  try {
    (void)parse_scenario(yaml, "test.yaml", scenarios_dir());
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(Scenario, EverySampleParsesAndBuildsAWorldThatSteps) {
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(scenarios_dir())) {
    if (entry.path().extension() != ".yaml") continue;
    ++count;
    SCOPED_TRACE(entry.path().string());
    const Scenario s = load_scenario(entry.path());
    EXPECT_EQ(s.name, entry.path().stem().string());
    EXPECT_TRUE(std::filesystem::exists(s.robot_yaml)) << s.robot_yaml;
    EXPECT_GT(s.duration_s, 0.0);
    World w(s, coman());
    const std::vector<double> zero(w.joint_count(), 0.0);
    ASSERT_EQ(w.set_joint_torques(zero), SimStatus::ok);
    for (int k = 0; k < 10; ++k) ASSERT_EQ(w.step(), SimStatus::ok);
  }
  EXPECT_GE(count, 8);
}

TEST(Scenario, SampleValuesAreReadAsWritten) {
  const Scenario push = load_scenario(scenarios_dir() / "push_recovery.yaml");
  ASSERT_EQ(push.pushes.size(), 4U);
  EXPECT_DOUBLE_EQ(push.pushes[0].force_n, 10.0);
  EXPECT_DOUBLE_EQ(push.pushes[0].duration_s, 0.3);
  EXPECT_EQ(push.pushes[0].link, "DWYTorso");
  EXPECT_DOUBLE_EQ(push.pushes[3].offset_m[2], 0.1);
  const Scenario rough = load_scenario(scenarios_dir() / "rough_terrain.yaml");
  EXPECT_EQ(rough.terrain.kind, TerrainSettings::Kind::rough);
  EXPECT_DOUBLE_EQ(rough.terrain.rough_amplitude_m, 0.02);
  EXPECT_DOUBLE_EQ(rough.terrain.rough_correlation_length_m, 0.25);
  const Scenario noise = load_scenario(scenarios_dir() / "sensor_noise.yaml");
  EXPECT_DOUBLE_EQ(noise.sensors.imu_orientation_noise_std_rad, 0.05236);
  EXPECT_DOUBLE_EQ(noise.sensors.encoder_noise_std_rad, 0.01745);
  const Scenario delay = load_scenario(scenarios_dir() / "delay_10ms.yaml");
  EXPECT_EQ(delay.sensors.imu_delay_periods, 10);
  const Scenario slope = load_scenario(scenarios_dir() / "slope_15deg.yaml");
  EXPECT_TRUE(slope.terrain.slope_has_start);
  EXPECT_DOUBLE_EQ(slope.terrain.slope_angle_deg, 15.0);
}

TEST(Scenario, ErrorsNameTheFileKeyValueAndExpectation) {
  const std::string head = "robot: ../robots/coman/robot.yaml\n";
  auto expect_error = [&](const std::string& body, std::initializer_list<const char*> parts) {
    const std::string e = error_of(head + body);
    ASSERT_FALSE(e.empty()) << "no error for:\n" << body;
    EXPECT_NE(e.find("test.yaml"), std::string::npos) << e;
    for (const char* p : parts) EXPECT_NE(e.find(p), std::string::npos) << "'" << p << "' not in: " << e;
  };
  expect_error("durtion_s: 3\n", {"durtion_s", "unknown key", "duration_s"});
  expect_error("duration_s: -1\n", {"duration_s", "-1", "out of range"});
  expect_error("duration_s: abc\n", {"duration_s", "abc", "expected a number"});
  expect_error("terrain: {type: hilly}\n", {"terrain.type", "hilly", "flat, slope, rough"});
  expect_error("terrain: {type: flat, friction: -0.2}\n", {"terrain.friction", "-0.2"});
  expect_error("terrain: {type: flat, slope: {angle_deg: 5}}\n", {"terrain.slope", "not 'slope'"});
  expect_error("terrain: {type: rough, rough: {amplitude: 0.1}}\n", {"terrain.rough.amplitude", "unknown key"});
  expect_error("physics: {substeps: 2.5}\n", {"physics.substeps", "integer"});
  expect_error("physics: {fixed_base: maybe}\n", {"physics.fixed_base", "true or false"});
  expect_error("pushes: [{time_s: 1, duration_s: 0.1, link: X, force_n: 5}]\n", {"pushes[0].direction", "missing"});
  expect_error("pushes: [{time_s: 1, duration_s: 0.1, link: X, force_n: 5, direction: [0, 0]}]\n",
               {"pushes[0].direction", "list of 3 numbers"});
  expect_error("pushes: [{time_s: 1, duration_s: 0.1, link: X, force_n: 5, direction: [0, 0, 0]}]\n",
               {"pushes[0].direction", "zero vector"});
  expect_error("extra_masses: [{link: DWYTorso, mass_kg: 0}]\n", {"extra_masses[0].mass_kg", "out of range"});
  expect_error("sensors: {imu: {delay_periods: -1}}\n", {"sensors.imu.delay_periods", "-1"});
  expect_error("sensors: {encoder: {noise: 0.1}}\n", {"sensors.encoder.noise", "unknown key"});
  expect_error("command: [{time_s: 2}, {time_s: 1}]\n", {"command[1].time_s", "earlier"});
  expect_error("actuators: {torque_delay_periods: 1.5}\n", {"actuators.torque_delay_periods", "integer"});
  expect_error("initial: {posture: crouch}\n", {"initial.posture", "crouch", "nominal, zero"});
  EXPECT_NE(error_of("duration_s: 1\n").find("robot"), std::string::npos);
  EXPECT_NE(error_of("duration_s: [1\n").find("YAML syntax"), std::string::npos);
}

TEST(Scenario, UnknownNamesAreRejectedWhenTheWorldIsBuilt) {
  Scenario s;
  s.pushes.push_back({1.0, 0.1, "NoSuchLink", 5.0, {1, 0, 0}, {0, 0, 0}});
  try {
    World w(s, coman());
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("NoSuchLink"), std::string::npos) << e.what();
  }
  Scenario m;
  m.initial.joint_positions_rad["LKnee"] = 0.3;
  EXPECT_THROW(World(m, coman()), std::runtime_error);
  Scenario x;
  x.extra_masses.push_back({"Backpack", 1.0, {0, 0, 0}});
  EXPECT_THROW(World(x, coman()), std::runtime_error);
}

TEST(Scenario, CommandProfileRampsLinearlyBetweenSetPoints) {
  const Scenario s = parse_scenario(
      "robot: r.yaml\n"
      "command:\n"
      "  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 2.0}\n"
      "  - {time_s: 5.0, vx_m_s: 0.2, wz_rad_s: 0.4, ramp_s: 1.0}\n"
      "  - {time_s: 8.0, vx_m_s: 0.0, vy_m_s: 0.1}\n",
      "cmd.yaml", ".");
  const auto& c = s.command;
  ASSERT_EQ(c.size(), 3U);
  EXPECT_DOUBLE_EQ(command_at(c, 0.5).vx_m_s, 0.0);
  EXPECT_DOUBLE_EQ(command_at(c, 2.0).vx_m_s, 0.1);   // half way up the ramp
  EXPECT_DOUBLE_EQ(command_at(c, 3.0).vx_m_s, 0.2);
  EXPECT_DOUBLE_EQ(command_at(c, 4.9).vx_m_s, 0.2);
  EXPECT_DOUBLE_EQ(command_at(c, 5.5).wz_rad_s, 0.2);
  EXPECT_DOUBLE_EQ(command_at(c, 7.0).wz_rad_s, 0.4);
  const VelocityCommand end = command_at(c, 8.0);  // step (no ramp)
  EXPECT_DOUBLE_EQ(end.vx_m_s, 0.0);
  EXPECT_DOUBLE_EQ(end.vy_m_s, 0.1);
  EXPECT_DOUBLE_EQ(end.wz_rad_s, 0.0);
}

}  // namespace

namespace {

// Rotation of a quaternion (x, y, z, w) applied to v.
Vec3 rotate(const Quat& q, const Vec3& v) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  const Vec3 t{2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])};
  return {v[0] + w * t[0] + (y * t[2] - z * t[1]), v[1] + w * t[1] + (z * t[0] - x * t[2]),
          v[2] + w * t[2] + (x * t[1] - y * t[0])};
}

TEST(Scenario, RandomCommandDrawsSeededSetPointsInsideTheirRanges) {
  const std::string text =
      "robot: r.yaml\n"
      "duration_s: 600\n"
      "seed: 3\n"
      "random_command: {start_s: 2.0, period_s: 5.0, ramp_s: 1.0, vx_m_s: [-0.2, 0.4],\n"
      "                 vy_m_s: [-0.1, 0.1], wz_rad_s: [-0.5, 0.5]}\n";
  Scenario s = parse_scenario(text, "rc.yaml", ".");
  ASSERT_EQ(s.command.size(), 120U);  // 2, 7, ..., 597 s
  double lo = 1e9, hi = -1e9, mean = 0.0;
  for (std::size_t i = 0; i < s.command.size(); ++i) {
    const CommandPoint& p = s.command[i];
    EXPECT_DOUBLE_EQ(p.time_s, 2.0 + 5.0 * static_cast<double>(i));
    EXPECT_DOUBLE_EQ(p.ramp_s, 1.0);
    EXPECT_GE(p.vx_m_s, -0.2);
    EXPECT_LE(p.vx_m_s, 0.4);
    EXPECT_GE(p.vy_m_s, -0.1);
    EXPECT_LE(p.vy_m_s, 0.1);
    EXPECT_GE(p.wz_rad_s, -0.5);
    EXPECT_LE(p.wz_rad_s, 0.5);
    lo = std::min(lo, p.vx_m_s), hi = std::max(hi, p.vx_m_s), mean += p.vx_m_s / 120.0;
  }
  // Spread over the range, not constant: 120 uniform draws cover most of [-0.2, 0.4].
  EXPECT_LT(lo, -0.15);
  EXPECT_GT(hi, 0.35);
  EXPECT_NEAR(mean, 0.1, 0.05);
  // Same seed: same profile; another seed: another one.
  const Scenario again = parse_scenario(text, "rc.yaml", ".");
  EXPECT_EQ(again.command[17].vx_m_s, s.command[17].vx_m_s);
  const double before = s.command[17].wz_rad_s;
  s.seed = 4;
  expand_random_command(s);
  ASSERT_EQ(s.command.size(), 120U);
  EXPECT_NE(s.command[17].wz_rad_s, before);
  // Errors name the key.
  const auto error_of = [](const std::string& t) {
    try {
      (void)parse_scenario(t, "bad.yaml", ".");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error_of("robot: r.yaml\nrandom_command: {vx_m_s: [0.4, -0.2]}\n").find("random_command.vx_m_s"),
            std::string::npos);
  EXPECT_NE(error_of("robot: r.yaml\nrandom_command: {period_s: 1, ramp_s: 2}\n").find("random_command.ramp_s"),
            std::string::npos);
  EXPECT_NE(error_of("robot: r.yaml\ncommand: []\nrandom_command: {}\n").find("given together"),
            std::string::npos);
}

TEST(Scenario, FeetOnTerrainPlacesBothSolesFlatOnASlopeWithTheBaseUpright) {
  // Sole-rectangle centres of the nominal posture on flat ground.
  std::array<double, 2> flat_left_centre{}, flat_right_centre{};
  {
    World flat(parse_scenario("robot: ../robots/coman/robot.yaml\n", "flat.yaml", scenarios_dir()),
               coman());
    GroundTruth t;
    flat.ground_truth(t);
    const double cx = 0.5 * (coman().soles[0].x_min_m + coman().soles[0].x_max_m);
    for (std::size_t k = 0; k < 2; ++k) {
      flat_left_centre[k] = t.left_sole.translation[k] + rotate(t.left_sole.rotation, {cx, 0, 0})[k];
      flat_right_centre[k] =
          t.right_sole.translation[k] + rotate(t.right_sole.rotation, {cx, 0, 0})[k];
    }
  }
  for (double direction : {0.0, 180.0, 90.0, 45.0}) {
    SCOPED_TRACE("slope direction " + std::to_string(direction));
    Scenario s = parse_scenario(
        "robot: ../robots/coman/robot.yaml\n"
        "terrain: {type: slope, slope: {angle_deg: 10.0, direction_deg: " +
            std::to_string(direction) + "}}\ninitial: {feet_on_terrain: true}\n",
        "test.yaml", scenarios_dir());
    EXPECT_TRUE(s.initial.feet_on_terrain);
    World w(s, coman());
    GroundTruth t;
    w.ground_truth(t);
    const auto n = w.terrain().plane_normal();
    // Base upright: its z axis is the world's.
    EXPECT_NEAR(rotate(t.base.rotation, {0, 0, 1})[2], 1.0, 1e-9);
    for (const Pose* sole : {&t.left_sole, &t.right_sole}) {
      const Vec3 z = rotate(sole->rotation, {0, 0, 1});
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(z[k], n[k], 1e-6) << "sole normal axis " << k;
      // Every corner of the sole rectangle on the plane.
      for (double x : {coman().soles[0].x_min_m, coman().soles[0].x_max_m})
        for (double y : {coman().soles[0].y_min_m, coman().soles[0].y_max_m}) {
          const Vec3 c = rotate(sole->rotation, {x, y, 0});
          const double px = sole->translation[0] + c[0], py = sole->translation[1] + c[1];
          EXPECT_NEAR(sole->translation[2] + c[2], w.terrain().height_m(px, py), 1e-6);
        }
    }
    // The sole centres keep their nominal horizontal positions (the flat world's).
    for (int k = 0; k < 2; ++k) {
      const Quat& rl = t.left_sole.rotation;
      const Quat& rr = t.right_sole.rotation;
      const double cx = 0.5 * (coman().soles[0].x_min_m + coman().soles[0].x_max_m);
      const double cl = t.left_sole.translation[static_cast<std::size_t>(k)] +
                        rotate(rl, {cx, 0, 0})[static_cast<std::size_t>(k)];
      const double cr = t.right_sole.translation[static_cast<std::size_t>(k)] +
                        rotate(rr, {cx, 0, 0})[static_cast<std::size_t>(k)];
      EXPECT_NEAR(cl, flat_left_centre[static_cast<std::size_t>(k)], 1e-6);
      EXPECT_NEAR(cr, flat_right_centre[static_cast<std::size_t>(k)], 1e-6);
    }
    // Nothing but the feet touches the ground, and it stays so for a few steps.
    const std::vector<double> zero(w.joint_count(), 0.0);
    ASSERT_EQ(w.set_joint_torques(zero), SimStatus::ok);
    ASSERT_EQ(w.step(), SimStatus::ok);
    w.ground_truth(t);
    EXPECT_EQ(t.other_contact_points, 0U) << "link " << t.other_contact_link;
    EXPECT_TRUE(t.left_foot.in_contact);
    EXPECT_TRUE(t.right_foot.in_contact);
  }
}

TEST(Scenario, FeetOnTerrainOnFlatGroundKeepsTheNominalPosture) {
  Scenario flat = parse_scenario("robot: ../robots/coman/robot.yaml\n", "a.yaml", scenarios_dir());
  Scenario placed = flat;
  placed.initial.feet_on_terrain = true;
  World a(flat, coman());
  World b(placed, coman());
  GroundTruth ta, tb;
  a.ground_truth(ta);
  b.ground_truth(tb);
  for (std::size_t j = 0; j < a.joint_count(); ++j)
    EXPECT_NEAR(ta.joint_position_rad[j], tb.joint_position_rad[j], 1e-6) << a.joint_names()[j];
  EXPECT_NEAR(ta.base.translation[2], tb.base.translation[2], 1e-6);
}

}  // namespace

// Issue 12: a scenario names the controller parameters of its robot setup (e.g. the known loop
// delay) by registry name; nested maps join with dots; the daemon checks names and bounds.
TEST(Scenario, ParametersAreReadInOrderWithDottedNames) {
  const Scenario s = parse_scenario(
      "robot: ../robots/coman/robot.yaml\n"
      "parameters:\n"
      "  controller.delay_compensation_s: 0.021\n"
      "  gait: {step_timing_adaptation: false, mpc: {horizon: 4}}\n",
      "p.yaml", scenarios_dir());
  ASSERT_EQ(s.controller_params.size(), 3U);
  std::map<std::string, double> m(s.controller_params.begin(), s.controller_params.end());
  EXPECT_DOUBLE_EQ(m.at("controller.delay_compensation_s"), 0.021);
  EXPECT_DOUBLE_EQ(m.at("gait.step_timing_adaptation"), 0.0);
  EXPECT_DOUBLE_EQ(m.at("gait.mpc.horizon"), 4.0);
  const std::string head = "robot: ../robots/coman/robot.yaml\n";
  EXPECT_NE(error_of(head + "parameters: 3\n").find("parameters"), std::string::npos);
  EXPECT_NE(error_of(head + "parameters: {a.b: [1, 2]}\n").find("parameters.a.b"), std::string::npos);
  EXPECT_NE(error_of(head + "parameters: {a.b: fast}\n").find("parameters.a.b"), std::string::npos);
  EXPECT_NE(error_of(head + "parameters: {a.b: 1, a: {b: 2}}\n").find("given twice"), std::string::npos);
}

// Issue 13: a key given twice in one map, at any depth, is refused with its line (yaml-cpp kept
// the first silently: a second `terrain:` or a repeated push field was ignored).
TEST(Scenario, DuplicateKeysAreRefusedAtAnyDepth) {
  const std::string head = "robot: ../robots/coman/robot.yaml\n";
  std::string e = error_of(head + "duration_s: 5\nduration_s: 6\n");
  EXPECT_NE(e.find("test.yaml:3:1: key 'duration_s' is given twice"), std::string::npos) << e;
  e = error_of(head + "terrain: {type: flat}\nterrain: {type: slope}\n");
  EXPECT_NE(e.find("key 'terrain' is given twice"), std::string::npos) << e;
  e = error_of(head + "physics: {substeps: 2, substeps: 3}\n");
  EXPECT_NE(e.find("key 'physics.substeps' is given twice"), std::string::npos) << e;
  e = error_of(head + "pushes:\n  - {time_s: 1, duration_s: 0.1, link: DWYTorso, force_n: 5, force_n: 50}\n");
  EXPECT_NE(e.find("key 'pushes[0].force_n' is given twice"), std::string::npos) << e;
}
