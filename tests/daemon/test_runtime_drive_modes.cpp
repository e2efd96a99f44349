// CSP and CSV joints at run time (bus plan key mode, issue 16): the runtime hands the drive of such
// a joint the controller's desired motion (its joint accelerations integrated from the measured
// state at arming) as target position 0x607A / target velocity 0x60FF, and the emulated drive's own
// loop follows it. The arms start 0.3 rad (CSP elbows) and 0.2 rad (CSV left shoulder) away from
// the posture the controller holds; they must reach it while the robot stands.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "daemon/runtime.hpp"
#include "hal/cia402.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/world.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/runtime_fixture.hpp"

namespace comand::daemon {
namespace {

namespace fs = std::filesystem;
using namespace comand::daemon::test;  // NOLINT: the shared runtime fixture

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The generic drive EDS with other loop gains (0x2300:01..04, as a commissioned drive's DCF gives).
std::string drive_eds_with_gains(int kp, int kd, int kv, int velocity_ff = 0) {
  std::string t = read(comand::test::source_dir() / "config/hal/eds/comand_cia402_drive.eds");
  const int v[] = {kp, kd, kv, velocity_ff};
  for (int sub = 1; sub <= 4; ++sub) {
    const std::size_t at = t.find("[2300sub" + std::to_string(sub) + "]");
    EXPECT_NE(at, std::string::npos);
    const std::size_t dv = t.find("DefaultValue=", at);
    t.replace(dv, t.find('\n', dv) - dv, "DefaultValue=" + std::to_string(v[sub - 1]));
  }
  return t;
}

// The shipped simulation plan with `mode: M` added to the listed joints (their drives described by
// `eds`, a file written next to the plan).
std::string plan_with_modes(const std::vector<std::pair<std::string, std::string>>& modes,
                            const std::string& eds = "arm_drive.eds", bool feedforward = false) {
  std::string t = read(comand::test::source_dir() / "config/hal/coman_sim.yaml");
  for (const auto& [joint, mode] : modes) {
    const std::size_t at = t.find("{name: " + joint + ",");
    EXPECT_NE(at, std::string::npos) << joint;
    const std::size_t end = t.find('}', at);
    t.insert(end, ", mode: " + mode + (mode == "cst" ? std::string() : ", eds: " + eds) +
                      (feedforward ? ", torque_feedforward: true" : ""));
  }
  return t;
}

class DriveModes : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("comand_drive_modes_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path write(const std::string& name, const std::string& text) {
    const fs::path p = dir_ / name;
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

TEST_F(DriveModes, CspAndCsvArmJointsFollowTheControllersPostureThroughTheDrivesOwnLoops) {
  const fs::path src = comand::test::source_dir();
  DaemonConfig c = sim_config();
  // Loop gains for the light arm links: the generic EDS's 100 rated torques per rad (1500 N m/rad
  // on the elbow) with 1 ms SYNC steps chatter on them (the sampled velocity then reads
  // ~1.4 rad/s at rest). 5 rated/rad, 0.2 rated/(rad/s); velocity loop 0.2 rated/(rad/s).
  write("arm_drive.eds", drive_eds_with_gains(5000, 200, 200));
  c.bus_plan = write("plan.yaml", plan_with_modes({{"LElbj", "csp"}, {"RElbj", "csp"}, {"LShSag", "csv"}}));
  c.scenario = write("scenario.yaml", "name: arms_off_posture\nrobot: " + (src / "config/robots/coman/robot.yaml").string() +
                                          "\nduration_s: 5.0\nseed: 1\nterrain: {type: flat, friction: 0.8}\n" +
                                          "initial:\n  posture: nominal\n  joint_positions_rad: {LElbj: -0.10, RElbj: -0.70, LShSag: 0.20}\n");
  Runtime rt(c, lockstep());
  const hal::BusPlan& plan = rt.hardware().plan();
  auto plan_index = [&](const std::string& name) {
    for (std::size_t j = 0; j < plan.joints.size(); ++j) {
      if (plan.joints[j].name == name) return static_cast<int>(j);
    }
    ADD_FAILURE() << name;
    return 0;
  };
  const int lelb = plan_index("LElbj"), relb = plan_index("RElbj"), lsh = plan_index("LShSag"), knee = plan_index("LKneeSag");
  arm(rt);
  EXPECT_EQ(rt.hardware().joint_mode(lelb), hal::cia402::kModeCyclicSyncPosition);
  EXPECT_EQ(rt.hardware().joint_mode(lsh), hal::cia402::kModeCyclicSyncVelocity);
  EXPECT_EQ(rt.drives()->drive(static_cast<std::size_t>(lelb)).mode(), hal::cia402::kModeCyclicSyncPosition);
  EXPECT_EQ(rt.drives()->drive(static_cast<std::size_t>(relb)).mode(), hal::cia402::kModeCyclicSyncPosition);
  EXPECT_EQ(rt.drives()->drive(static_cast<std::size_t>(lsh)).mode(), hal::cia402::kModeCyclicSyncVelocity);
  EXPECT_EQ(rt.drives()->drive(static_cast<std::size_t>(knee)).mode(), hal::cia402::kModeCyclicSyncTorque);
  run(rt, 2000);
  {
    // The CSP/CSV target path of the RT cycle allocates nothing either.
    comand::test::AllocationCounter alloc;
    run(rt, 1000);
    EXPECT_EQ(alloc.count(), 0U);
  }
  ASSERT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
  const sim::GroundTruth t = truth(rt);
  const sim::World& w = *rt.world();
  auto q = [&](const char* name) { return t.joint_position_rad[static_cast<std::size_t>(w.joint_index(name))]; };
  // The controller's upper-body posture PD (100 /s², 20 /s: critically damped, ~0.6 s to 2 %)
  // drives the targets; the drives' loops follow them (measured: within 1 mrad after 1 s).
  EXPECT_NEAR(q("LElbj"), -0.40, 0.005);
  EXPECT_NEAR(q("RElbj"), -0.40, 0.005);
  EXPECT_NEAR(q("LShSag"), 0.0, 0.005);
  EXPECT_EQ(rt.drives()->drive(static_cast<std::size_t>(lelb)).state(), hal::cia402::State::kOperationEnabled);
  EXPECT_EQ(t.other_contact_points, 0U);  // standing on its feet
  EXPECT_GT(t.com_m[2], 0.4);
}

// ---- Leg joints in CSP/CSV while walking (torque feed-forward) ----------------------------------
// The controller's torque goes to the drive as the torque offset 0x60B2 (plan key
// torque_feedforward) and its desired motion (the QP's accelerations integrated) as the target;
// the drive's loop (CSP: stiffness and damping with velocity feed-forward 0x2300:04; CSV: velocity
// gain) only corrects the deviation from the desired motion.

const std::vector<std::string> kLegJoints = {"LHipSag", "LHipLat", "LHipYaw", "LKneeSag", "LAnkLat", "LAnkSag",
                                             "RHipSag", "RHipLat", "RHipYaw", "RKneeSag", "RAnkLat", "RAnkSag"};

std::vector<std::pair<std::string, std::string>> legs_in(const std::string& mode) {
  std::vector<std::pair<std::string, std::string>> m;
  for (const std::string& j : kLegJoints) m.emplace_back(j, mode);
  return m;
}

struct WalkResult {
  double dx = 0.0;
  int steps = 0;
  S state = S::kInit;
  std::size_t other_contacts = 0;
  double com_z = 0.0;
  int leg_drives_in_mode = 0;      // leg drives in the plan's mode and Operation Enabled at the end
  int knee_offset_permille = 0;    // the left knee's torque offset latched at the end
  std::uint64_t allocations = 0;   // in the last 500 cycles
  std::string why;
};

// Arms the simulated robot (in-process buses, lockstep, seeded scenario) and walks at 0.2 m/s for
// `cycles` control cycles.
WalkResult walk_with(const fs::path& plan, std::int8_t leg_mode, int cycles) {
  DaemonConfig c = sim_config();
  c.bus_plan = plan;
  Runtime rt(c, lockstep());
  arm(rt);
  WalkResult r;
  const sim::GroundTruth t0 = truth(rt);
  EXPECT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  int k = 0;
  for (; k < cycles - 500 && (k == 0 || rt.supervisor().state() == S::kWalking); ++k) rt.cycle();
  {
    comand::test::AllocationCounter alloc;
    for (; k < cycles && rt.supervisor().state() == S::kWalking; ++k) rt.cycle();
    r.allocations = alloc.count();
  }
  const sim::GroundTruth t1 = truth(rt);
  r.dx = t1.com_m[0] - t0.com_m[0];
  r.steps = rt.status().steps;
  r.state = rt.supervisor().state();
  r.other_contacts = t1.other_contact_points;
  r.com_z = t1.com_m[2];
  const hal::BusPlan& p = rt.hardware().plan();
  for (std::size_t j = 0; j < p.joints.size(); ++j) {
    const sim::EmulatedDrive& d = rt.drives()->drive(j);
    const bool leg = std::find(kLegJoints.begin(), kLegJoints.end(), p.joints[j].name) != kLegJoints.end();
    if (leg && d.mode() == leg_mode && d.state() == hal::cia402::State::kOperationEnabled) ++r.leg_drives_in_mode;
    if (p.joints[j].name == "LKneeSag") r.knee_offset_permille = d.torque_offset_permille();
  }
  r.why = describe(rt);
  std::printf("walk: state %s, %d steps, dx %.3f m, CoM height %.3f m, other contacts %zu, knee offset %d permille\n",
              to_string(r.state), r.steps, r.dx, r.com_z, r.other_contacts, r.knee_offset_permille);
  return r;
}

TEST_F(DriveModes, AllLegJointsInCspWithTorqueFeedForwardWalk) {
  // Stiffness 2 rated torques per rad (80 N m/rad on a 40 N m joint), damping 0.07 rated per rad/s,
  // full velocity feed-forward. Stiffer loops fell in the simulation, and with the CoM 6.5 cm
  // below the nominal posture (session 13) damping 0.1 only just walks (measured, docs/hal.md).
  write("leg_drive.eds", drive_eds_with_gains(2000, 70, 100, 1000));
  const WalkResult r = walk_with(write("plan.yaml", plan_with_modes(legs_in("csp"), "leg_drive.eds", true)),
                                 hal::cia402::kModeCyclicSyncPosition, 3000);
  EXPECT_EQ(r.state, S::kWalking) << r.why;
  EXPECT_EQ(r.leg_drives_in_mode, 12);
  EXPECT_GE(r.steps, 6);     // CST over the same 3 s: 7 steps, 0.46 m
  EXPECT_GT(r.dx, 0.35);
  EXPECT_GT(r.com_z, 0.45);  // upright, on its feet
  EXPECT_EQ(r.other_contacts, 0U);
  EXPECT_NE(r.knee_offset_permille, 0);  // the controller's torque reached the drive as feed-forward
  EXPECT_EQ(r.allocations, 0U);
}

TEST_F(DriveModes, AllLegJointsInCsvWithTorqueFeedForwardWalk) {
  // Velocity gain 0.07 rated per rad/s (0.1 falls with the CoM 6.5 cm below the nominal posture).
  write("leg_drive.eds", drive_eds_with_gains(2000, 100, 70, 1000));
  const WalkResult r = walk_with(write("plan.yaml", plan_with_modes(legs_in("csv"), "leg_drive.eds", true)),
                                 hal::cia402::kModeCyclicSyncVelocity, 3000);
  EXPECT_EQ(r.state, S::kWalking) << r.why;
  EXPECT_EQ(r.leg_drives_in_mode, 12);
  EXPECT_GE(r.steps, 6);
  EXPECT_GT(r.dx, 0.35);
  EXPECT_GT(r.com_z, 0.45);
  EXPECT_EQ(r.other_contacts, 0U);
  EXPECT_NE(r.knee_offset_permille, 0);
  EXPECT_EQ(r.allocations, 0U);
}

TEST_F(DriveModes, AModeTheDrivesEdsDoesNotOfferStopsTheDaemonNamingJointAndObject) {
  const fs::path src = comand::test::source_dir();
  // A drive EDS without CSV (0x6502 bits: homing 5, CSP 7, CST 9 = 0x2A0).
  std::string eds = read(src / "config/hal/eds/comand_cia402_drive.eds");
  const std::size_t at = eds.find("[6502]");
  ASSERT_NE(at, std::string::npos);
  const std::size_t dv = eds.find("DefaultValue=", at);
  const std::size_t eol = eds.find('\n', dv);
  eds.replace(dv, eol - dv, "DefaultValue=0x000002A0");
  write("no_csv.eds", eds);
  std::string plan = plan_with_modes({{"LShSag", "csv"}});
  plan.replace(plan.find("arm_drive.eds"), 13, "no_csv.eds");
  DaemonConfig c = sim_config();
  c.bus_plan = write("plan.yaml", plan);
  try {
    Runtime rt(c, lockstep());
    ADD_FAILURE() << "a CSV joint on a drive without CSV was accepted";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("joints[15] LShSag (drive, bus 'upper' node 16)"), std::string::npos) << m;
    EXPECT_NE(m.find("supported drive modes 0x6502 = 0x000002A0"), std::string::npos) << m;
    EXPECT_NE(m.find("has no CSV (bit 8), the plan's mode for this drive"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace comand::daemon
