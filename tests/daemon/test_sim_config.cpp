// coman-sim's configuration (daemon/sim_config.hpp, config/sim/*.yaml): strict checks naming file,
// key and value; the homing fixture (limit switches, home switch, index pulse) it fits on the
// emulated drives, and a plan with a homing method booting against drives fitted from the config,
// on in-process buses (the same DriveNetwork coman-sim runs on SocketCAN).
#include "daemon/sim_config.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/joint_physics_port.hpp"
#include "tests/support/drive_rig.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path write_config(const std::string& name, const std::string& body) {
  const fs::path dir = fs::temp_directory_path() / ("comand-sim-config-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path p = dir / name;
  const fs::path cfg = test::source_dir() / "config";
  std::ofstream(p) << "scenario: " << (cfg / "scenarios/stand_flat.yaml").string() << "\n"
                   << "bus_plan: " << (cfg / "hal/coman_classic.yaml").string() << "\n"
                   << body;
  return p;
}

std::string load_error(const std::string& body) {
  const fs::path p = write_config("bad.yaml", body);
  try {
    const daemon::SimConfig c = daemon::load_sim_config(p);
    daemon::check_homing_fixtures(c, hal::load_bus_plan(c.bus_plan));
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

std::size_t joint_index(const hal::BusPlan& plan, const std::string& name) {
  for (std::size_t j = 0; j < plan.joints.size(); ++j)
    if (plan.joints[j].name == name) return j;
  ADD_FAILURE() << name << " not in " << plan.source;
  return 0;
}

// The master (RobotHardware) and coman-sim's drive network on in-process buses, simulated time
// (tests/support/drive_rig.hpp), the drives fitted with the config's homing fixtures; `joint`
// starts at q0 and q_min is the lowest angle it reached.
struct InprocSim : test::DriveRig {
  std::size_t joint = 0;
  double q_min = 1e9;

  InprocSim(const daemon::SimConfig& cfg, hal::BusPlan p, std::size_t j, double q0)
      : DriveRig(std::move(p), options(cfg, j, q0)), joint(j) {
    on_step = [this] { q_min = std::min(q_min, physics->positions()[joint]); };
  }
  static Options options(const daemon::SimConfig& cfg, std::size_t j, double q0) {
    Options o;
    o.edit_physics = [j, q0](sim::IntegratorPhysics& ph) { ph.positions()[j] = q0; };
    o.edit_drives = [&cfg](DriveRig& r) { daemon::apply_homing_fixtures(cfg, r.plan, *r.net); };
    return o;
  }
};

// The classic plan with LKneeSag homing on its negative limit switch and the index pulse (method 1).
hal::BusPlan homing_plan(const daemon::SimConfig& cfg, std::size_t& joint) {
  hal::BusPlan plan = hal::load_bus_plan(cfg.bus_plan);
  joint = joint_index(plan, "LKneeSag");
  hal::JointConfig& j = plan.joints[joint];
  j.homing_method = 1;
  j.home_offset_counts = 1000;
  j.homing_timeout_ms = 2000;
  j.homing_speed_switch_rad_s = 1.0;
  j.homing_speed_zero_rad_s = 0.1;
  j.homing_acceleration_rad_s2 = 10.0;
  return plan;
}

TEST(SimConfig, APlanWithHomingBootsAgainstDrivesFittedWithTheConfigsHomingFixture) {
  const daemon::SimConfig cfg = daemon::load_sim_config(write_config(
      "fixture.yaml", "homing_fixtures:\n  LKneeSag: {negative_limit_rad: -0.5, index_phase_counts: 1234}\n"));
  ASSERT_EQ(cfg.homing_fixtures.count("LKneeSag"), 1U);
  std::size_t j = 0;
  hal::BusPlan plan = homing_plan(cfg, j);
  InprocSim s(cfg, std::move(plan), j, 0.3);
  EXPECT_DOUBLE_EQ(s.net->drive(j).homing_fixture.negative_limit_rad, -0.5);
  EXPECT_EQ(s.net->drive(j).homing_fixture.index_phase_counts, 1234);
  s.hw->configure();
  EXPECT_TRUE(s.net->drive(j).homed());
  // Method 1: onto the switch at -0.5 rad, back off it to the first index pulse (phase 1234) to
  // its right, which is the home.
  const hal::cia402::JointScaling& k = s.plan.joints[j].scaling;
  std::int64_t home = k.position_counts(-0.5) + 1;
  while (((home - 1234) % 4096 + 4096) % 4096 != 0) ++home;
  const double q_home = k.position_rad(static_cast<std::int32_t>(home));
  const double q_end = s.physics->positions()[j];
  std::printf("coman-sim fixture: LKneeSag from 0.3 rad down to %.4f rad, home %.5f rad, stopped at %.5f rad\n",
              s.q_min, q_home, q_end);
  EXPECT_LT(s.q_min, -0.5);
  EXPECT_NEAR(q_end, q_home, 0.002);
  const std::vector<std::int32_t> counts = s.hw->read_position_counts();
  EXPECT_NEAR(counts[j], 1000 + (k.position_counts(q_end) - home), 1);
}

TEST(SimConfig, WithoutTheFixtureTheSameHomingFindsNoLimitSwitchAndTheBootFails) {
  const daemon::SimConfig cfg = daemon::load_sim_config(write_config("none.yaml", ""));
  EXPECT_TRUE(cfg.homing_fixtures.empty());
  std::size_t j = 0;
  hal::BusPlan plan = homing_plan(cfg, j);
  InprocSim s(cfg, std::move(plan), j, 0.3);
  try {
    s.hw->configure();
    ADD_FAILURE() << "boot succeeded without a limit switch";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("(joint LKneeSag): homing (method 1) not attained within 2000 ms"));
  }
  EXPECT_FALSE(s.net->drive(j).homed());
}

TEST(SimConfig, BadHomingFixturesAreRefusedNamingFileKeyAndValue) {
  const std::string f = (fs::temp_directory_path() / ("comand-sim-config-" + std::to_string(::getpid())) / "bad.yaml").string();
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {negativ_limit_rad: -0.5}\n"),
            f + ": key 'homing_fixtures.LKneeSag.negativ_limit_rad': unknown key (expected one of: negative_limit_rad, "
                "positive_limit_rad, home_switch_rad, home_switch_upper_rad, index_pulse, index_phase_counts)");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {negative_limit_rad: low}\n"),
            f + ": key 'homing_fixtures.LKneeSag.negative_limit_rad': expected a joint angle in [-100, 100] rad, got 'low'");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {negative_limit_rad: .nan}\n"),
            f + ": key 'homing_fixtures.LKneeSag.negative_limit_rad': expected a joint angle in [-100, 100] rad, got '.nan'");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {negative_limit_rad: 0.5, positive_limit_rad: 0.4}\n"),
            f + ": key 'homing_fixtures.LKneeSag.positive_limit_rad': value 0.4 rad is not above negative_limit_rad 0.5 rad");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {home_switch_upper_rad: 0.2}\n"),
            f + ": key 'homing_fixtures.LKneeSag.home_switch_upper_rad': value 0.2 rad needs home_switch_rad (the cam's lower "
                "edge) as well");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {home_switch_rad: 0.2, home_switch_upper_rad: 0.1}\n"),
            f + ": key 'homing_fixtures.LKneeSag.home_switch_upper_rad': value 0.1 rad is not above home_switch_rad 0.2 rad "
                "(the cam's lower edge)");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {index_pulse: maybe}\n"),
            f + ": key 'homing_fixtures.LKneeSag.index_pulse': expected true or false, got 'maybe'");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: {index_phase_counts: 12.5}\n"),
            f + ": key 'homing_fixtures.LKneeSag.index_phase_counts': expected a whole number of encoder counts >= 0, got '12.5'");
  EXPECT_EQ(load_error("homing_fixtures:\n  LKneeSag: -0.5\n"),
            f + ": key 'homing_fixtures.LKneeSag': expected a map {negative_limit_rad, positive_limit_rad, home_switch_rad, "
                "home_switch_upper_rad, index_pulse, index_phase_counts}, got '-0.5'");
  EXPECT_EQ(load_error("homing_fixtures: [LKneeSag]\n"),
            f + ": key 'homing_fixtures': expected a map of joint name to fixture {negative_limit_rad, ...}, got a list");
  // Checked against the bus plan: the joint exists, the index phase is within a motor revolution.
  EXPECT_THAT(load_error("homing_fixtures:\n  LKnee: {negative_limit_rad: -0.5}\n"),
              HasSubstr(f + ": key 'homing_fixtures.LKnee': 'LKnee' is not a joint of "));
  EXPECT_THAT(load_error("homing_fixtures:\n  LKnee: {negative_limit_rad: -0.5}\n"), HasSubstr("(joints: "));
  EXPECT_THAT(load_error("homing_fixtures:\n  LKneeSag: {index_phase_counts: 4096}\n"),
              HasSubstr(f + ": key 'homing_fixtures.LKneeSag.index_phase_counts': value 4096 is not below the joint's counts "
                            "per motor revolution (4096, "));
  EXPECT_EQ(load_error("homing_fixture: {}\n"),
            f + ": key 'homing_fixture': unknown key (expected one of: scenario, bus_plan, interfaces, log_level, "
                "status_period_s, hold_until_enabled, hold_release_delay_s, free_run_after_s, homing_fixtures)");
}

TEST(SimConfig, TheShippedConfigLoadsAndItsFixturesFitItsPlan) {
  const daemon::SimConfig c = daemon::load_sim_config(test::source_dir() / "config/sim/coman_sim.yaml");
  EXPECT_TRUE(c.hold_until_enabled);
  EXPECT_NO_THROW(daemon::check_homing_fixtures(c, hal::load_bus_plan(c.bus_plan)));
}

}  // namespace
}  // namespace comand
