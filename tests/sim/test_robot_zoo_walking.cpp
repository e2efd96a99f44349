// The robot zoo (tests/data/robots/, docs/new-robot.md) stands, walks and turns through the
// default daemon path: `coman-scenario` (daemon runtime, emulated CiA 402 drives on in-process
// CAN, supervisor, controller) with the controller defaults derived from each robot (gains scaled
// to its size and mass, controller.gains_from_model; no robot has a gains file) and each robot's
// own daemon configuration and bus plan. A walk must not fall, keep the supervisor in
// standing/walking and reach the command within 10 % (mean over the second half, heading frame)
// for 60 s. coman_big runs without a daemon configuration or bus plan of its own (generated from
// its robot description); strider has mimic joints (elbows driven by the shoulders, a mirrored
// gripper finger) that no drive of its bus plan names. Each run is its own ctest test (gtest
// case), so `ctest -j2` runs two at a time.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

namespace {

namespace fs = std::filesystem;

nlohmann::json run(const std::string& scenario, const std::string& extra = "") {
  const fs::path program = comand::test::binary_dir() / "bin/coman-scenario";
  EXPECT_TRUE(fs::exists(program)) << "not built: " << program;
  const fs::path file = comand::test::source_dir() / "tests/data/robots" / scenario;
  EXPECT_TRUE(fs::exists(file)) << "missing: " << file;
  const fs::path report = fs::temp_directory_path() / ("comand_zoo_" + std::to_string(::getpid()) + "_" + file.stem().string() +
                                                      (extra.empty() ? "" : "_extra") + ".json");
  const auto r = comand::test::run_command(program.string() + " " + file.string() + " --no-timings --report " + report.string() + extra);
  EXPECT_EQ(r.status, 0) << r.out;
  std::ifstream in(report);
  nlohmann::json j;
  if (in) j = nlohmann::json::parse(in, nullptr, false);
  fs::remove(report);
  EXPECT_TRUE(j.is_object()) << "no report: " << r.out;
  return j;
}

void expect_walked(const nlohmann::json& j, double vx) {
  ASSERT_TRUE(j.is_object());
  EXPECT_FALSE(j["fell"].get<bool>()) << j.dump();
  EXPECT_FALSE(j["supervisor"]["left_standing_walking"].get<bool>()) << j.dump();
  EXPECT_EQ(j["qp_failures"].get<int>(), 0) << j.dump();
  const double v = j["mean_velocity"]["x"].get<double>();
  std::cout << j["scenario"] << ": mean vx " << v << " m/s (command " << vx << "), steps " << j["steps"]
            << ", max tilt " << j["max_tilt_deg"] << " deg\n";
  EXPECT_NEAR(v, vx, 0.1 * vx) << j.dump();
  EXPECT_NEAR(j["mean_velocity"]["y"].get<double>(), 0.0, 0.05) << j.dump();
}

void expect_turned(const nlohmann::json& j) {
  ASSERT_TRUE(j.is_object());
  EXPECT_FALSE(j["fell"].get<bool>()) << j.dump();
  EXPECT_FALSE(j["supervisor"]["left_standing_walking"].get<bool>()) << j.dump();
  EXPECT_EQ(j["qp_failures"].get<int>(), 0) << j.dump();
  const double wz = j["mean_velocity"]["yaw"].get<double>();
  std::cout << j["scenario"] << ": mean yaw rate " << wz << " rad/s (command 0.3), vx " << j["mean_velocity"]["x"]
            << " m/s (command 0.15), steps " << j["steps"] << ", max tilt " << j["max_tilt_deg"] << " deg\n";
  EXPECT_NEAR(wz, 0.3, 0.03) << j.dump();
  EXPECT_NEAR(j["mean_velocity"]["x"].get<double>(), 0.15, 0.015) << j.dump();
}

TEST(RobotZooWalking, StriderWithFiveJointLegsAndMimicJointsWalks0p3For60s) {
  const nlohmann::json j = run("strider/scenarios/walk_0p3_60s.yaml");
  // Its own bus plan, which names no mimic joint (the runtime refuses a drive on one).
  EXPECT_NE(j["bus_plan"].get<std::string>().find("strider/hal/bus.yaml"), std::string::npos) << j.dump();
  expect_walked(j, 0.3);
}

TEST(RobotZooWalking, ABusPlanDrivingAMimicJointIsRefusedNamingIt) {
  // A copy of strider whose bus plan gives the linkage-driven elbow a drive of its own.
  const fs::path src = comand::test::source_dir() / "tests/data/robots/strider";
  const fs::path dir = fs::temp_directory_path() / ("comand_zoo_mimic_plan_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::copy(src, dir, fs::copy_options::recursive);
  {
    std::ifstream in(dir / "hal/bus.yaml");
    std::string plan{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    const auto at = plan.find("\nimu:");
    ASSERT_NE(at, std::string::npos);
    plan.insert(at, "\n  - {name: l_elbow, bus: upper, node: 15, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, "
                    "offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}");
    std::ofstream(dir / "hal/bus.yaml") << plan;
  }
  const fs::path program = comand::test::binary_dir() / "bin/coman-scenario";
  const auto r = comand::test::run_command(program.string() + " " + (dir / "scenarios/stand.yaml").string() + " --no-timings");
  EXPECT_NE(r.status, 0) << r.out;
  EXPECT_NE(r.out.find("joint 'l_elbow' mimics 'l_shoulder' (URDF <mimic>): it has no drive of its own"), std::string::npos)
      << r.out;
  fs::remove_all(dir);
}

// Split knees (coman_knee: two parallel knee joints 3 cm apart with a 0.1 kg mid link, the lower
// a <mimic> of the upper, no drive): the QP keeps the lower joint dependent and folds its torque
// onto the driven one; the simulator holds the linkage with one coupling row per mimic joint.
void expect_linkage_held(const nlohmann::json& j) {
  ASSERT_TRUE(j.is_object());
  std::cout << j["scenario"] << ": mimic error max " << j["mimic_error"]["max"] << " rad, rms " << j["mimic_error"]["rms"]
            << " rad\n";
  // Measured (docs/new-robot.md): walking max 4.2e-3 rad (at a touchdown), RMS 8e-4 rad; turning
  // max 1.0e-3, RMS 1.1e-4. Bullet's own gear constraint: 44 rad and a fall at 0.11 s.
  EXPECT_LT(j["mimic_error"]["max"].get<double>(), 1e-2) << j.dump();
  EXPECT_LT(j["mimic_error"]["rms"].get<double>(), 2e-3) << j.dump();
  EXPECT_GT(j["mimic_error"]["max"].get<double>(), 0.0) << j.dump();  // measured, not absent
  EXPECT_NE(j["bus_plan"].get<std::string>().find("generated from"), std::string::npos) << j.dump();
}

TEST(RobotZooWalking, ComanKneeWithSplitKneesWalks0p3) {
  // 20 s (the CI budget; walk_0p3_60s.yaml measured in docs/new-robot.md).
  const nlohmann::json j = run("coman_knee/scenarios/walk_0p3_20s.yaml");
  expect_walked(j, 0.3);
  expect_linkage_held(j);
}

TEST(RobotZooWalking, ComanKneeWithSplitKneesTurnsAt0p3RadPerSecond) {
  const nlohmann::json j = run("coman_knee/scenarios/turn_0p3_20s.yaml");
  expect_turned(j);
  expect_linkage_held(j);
}

// coman_zoo with its ankle roll joints fixed: 5-joint legs that cannot roll the sole (as Unitree
// H1's). The controller derives the axis from the model and leaves that rotation out of the
// stance foot's no-slip equality (control::WbcStructure::free_roll_axis); without it the robot
// fell at 2.7 s (walk) and 2.4 s (turn) on its first steps (docs/new-robot.md).
TEST(RobotZooWalking, ComanWithoutAnkleRollWalks0p3) {
  const nlohmann::json j = run("coman_noroll/scenarios/walk_0p3_20s.yaml");
  expect_walked(j, 0.3);
  EXPECT_NE(j["bus_plan"].get<std::string>().find("generated from"), std::string::npos) << j.dump();
}

TEST(RobotZooWalking, ComanWithoutAnkleRollTurnsAt0p3RadPerSecond) {
  expect_turned(run("coman_noroll/scenarios/turn_0p3_20s.yaml"));
}

TEST(RobotZooWalking, ComanZooFromAPublishedStyleUrdfWalks0p3For60s) {
  expect_walked(run("coman_zoo/scenarios/walk_0p3_60s.yaml"), 0.3);
}

TEST(RobotZooWalking, PublishedComanUrdfUneditedWalks0p3For60s) {
  // tests/data/reference/coman/coman.urdf as published (29 joints, meshes absent, 3 N m s/rad damping).
  expect_walked(run("coman_published/scenarios/walk_0p3_60s.yaml"), 0.3);
}

TEST(RobotZooWalking, ComanZooTurnsAt0p3RadPerSecond) { expect_turned(run("coman_zoo/scenarios/turn_0p3_20s.yaml")); }

TEST(RobotZooWalking, PublishedComanTurnsAt0p3RadPerSecond) {
  expect_turned(run("coman_published/scenarios/turn_0p3_20s.yaml"));
}

// Issue 14: the published COMAN has 3 N m s/rad of damping on every leg joint, which the simulator
// applies. The controller compensates it when asked (wbc.joint_damping_fraction /
// joint_friction_fraction 1; the default is 0, docs/walking.md "Session 10": on the project's
// COMAN it raised the max tilt on rough ground); the same 30 s walk without the compensation
// walks, but tracks the command worse and tilts more (measured: velocity RMSE 0.023 vs
// 0.005 m/s, max tilt 3.5 vs 0.9 deg).
TEST(RobotZooWalking, CompensatingTheUrdfJointDampingWalksTheRobotCloserToTheCommand) {
  auto with = [](const std::string& name, const std::string& text) {
    const fs::path p = fs::temp_directory_path() / ("comand_zoo_" + std::to_string(::getpid()) + "_" + name + ".yaml");
    std::ofstream(p) << text;
    return p;
  };
  const fs::path off_file = with("friction_off", "wbc: {joint_damping_fraction: 0, joint_friction_fraction: 0}\n");
  const fs::path on_file = with("friction_on", "wbc: {joint_damping_fraction: 1, joint_friction_fraction: 1}\n");
  const nlohmann::json off = run("coman_published/scenarios/walk_0p3_30s.yaml", " --params " + off_file.string());
  const nlohmann::json on = run("coman_published/scenarios/walk_0p3_30s.yaml", " --params " + on_file.string() + " ");
  fs::remove(off_file);
  fs::remove(on_file);
  expect_walked(on, 0.3);
  expect_walked(off, 0.3);
  const double rmse_on = on["velocity_tracking_rmse"].get<double>(), rmse_off = off["velocity_tracking_rmse"].get<double>();
  const double tilt_on = on["max_tilt_deg"].get<double>(), tilt_off = off["max_tilt_deg"].get<double>();
  std::cout << "velocity RMSE " << rmse_on << " (compensated) vs " << rmse_off << " m/s; max tilt " << tilt_on << " vs " << tilt_off
            << " deg\n";
  EXPECT_LT(rmse_on, 0.5 * rmse_off);
  EXPECT_LT(tilt_on, 0.5 * tilt_off);
}

// COMAN scaled to 1.6 m / 90 kg with yaw-roll-pitch hips, with no daemon configuration and no
// bus plan of its own: the daemon defaults and a bus plan generated from its robot description
// (torque limits from the URDF, up to 261 N m), controller defaults derived from the robot.
void expect_generated_setup(const nlohmann::json& j) {
  ASSERT_TRUE(j.is_object());
  EXPECT_NE(j["bus_plan"].get<std::string>().find("bus plan generated from"), std::string::npos) << j.dump();
  EXPECT_NE(j["daemon_config"].get<std::string>().find("built-in daemon defaults"), std::string::npos) << j.dump();
}

TEST(RobotZooWalking, ScaledComanWithYawRollPitchHipsWalks0p3For60s) {
  const nlohmann::json j = run("coman_big/scenarios/walk_0p3_60s.yaml");
  expect_generated_setup(j);
  expect_walked(j, 0.3);
}

TEST(RobotZooWalking, ScaledComanTurnsAt0p3RadPerSecond) {
  const nlohmann::json j = run("coman_big/scenarios/turn_0p3_20s.yaml");
  expect_generated_setup(j);
  expect_turned(j);
}

}  // namespace
