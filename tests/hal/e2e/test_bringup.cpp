// Bring-up of drives from their EDS/DCF (issue 16): the master boots emulated drives whose object
// dictionary comes from an EDS; a drive whose identity, device type or PDO capabilities differ
// from what the plan's EDS says is refused with the node, the object, the expected and the seen
// value; segmented SDO (0x1008 read at boot, client against the emulated server); SDO retries.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <limits>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <unistd.h>
#include <sstream>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/calibration.hpp"
#include "hal/eds.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "tests/support/drive_rig.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

namespace co = hal::canopen;
using Eds = std::shared_ptr<const hal::eds::DeviceDescription>;

// The generic drive EDS with one text replacement (must occur).
std::string generic_with(const std::string& from, const std::string& to) {
  std::string t = hal::eds::generic_drive_text();
  const std::size_t p = t.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) t.replace(p, from.size(), to);
  return t;
}
Eds parsed(const std::string& text, const std::string& name) {
  return std::make_shared<const hal::eds::DeviceDescription>(hal::eds::parse(text, name));
}

// Master and emulation on in-process buses, lockstep clock (tests/support/drive_rig.hpp); the
// emulated drives' EDS and start position per joint overridable.
struct Rig : test::DriveRig {
  // edit_sim: changes to the plan the emulated drives are built from (how they really are).
  explicit Rig(hal::BusPlan p, const std::vector<std::pair<std::size_t, Eds>>& emulated = {},
               const std::vector<std::pair<std::size_t, double>>& start_q = {},
               const std::function<void(hal::BusPlan&)>& edit_sim = {})
      : DriveRig(std::move(p), options(emulated, start_q, edit_sim)) {}

  static Options options(const std::vector<std::pair<std::size_t, Eds>>& emulated,
                         const std::vector<std::pair<std::size_t, double>>& start_q,
                         const std::function<void(hal::BusPlan&)>& edit_sim) {
    Options o;
    o.edit_sim = [emulated, edit_sim](hal::BusPlan& sim_plan) {
      for (const auto& [j, eds] : emulated) sim_plan.joints[j].eds = eds;
      if (edit_sim) edit_sim(sim_plan);
    };
    o.edit_physics = [start_q](sim::IntegratorPhysics& ph) {
      for (const auto& [j, q] : start_q) ph.positions()[j] = q;
    };
    return o;
  }
};

hal::BusPlan default_plan() {
  return hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_sim.yaml");
}

TEST(BringUp, BootsTheEmulatedDrivesFromTheirEdsAndReadsTheDeviceNameBySegmentedSdo) {
  Rig rig(default_plan());
  rig.hw->configure();
  rig.hw->activate();
  EXPECT_EQ(rig.hw->device_name(0), "comand generic CiA 402 servo drive");  // 34 bytes: 5 segments
  EXPECT_EQ(rig.hw->device_name(hal::kImuJoint), "comand pelvis IMU");
  EXPECT_EQ(&rig.net->drive(0).object_dictionary(), hal::eds::generic_drive().get());
}

TEST(BringUp, WrongProductCodeIsRefusedNamingNodeObjectExpectedAndSeen) {
  const Eds other = parsed(generic_with("[1018sub2]\nParameterName=Product code\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000402",
                                        "[1018sub2]\nParameterName=Product code\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000999"),
                           "other_product.eds");
  Rig rig(default_plan(), {{3, other}});
  EXPECT_EQ(rig.configure_error(),
            "bus 'legs_b' (vcan1) node 4 (joint LKneeSag): identity 0x1018:02 (product code) from "
            "config/hal/eds/comand_cia402_drive.eds: expected 0x00000402, seen 0x00000999");
}

TEST(BringUp, WrongVendorAndMajorRevisionAreRefusedMinorRevisionIsAccepted) {
  const std::string vendor_key = "[1018sub1]\nParameterName=Vendor-ID\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=";
  Rig vendor(default_plan(), {{0, parsed(generic_with(vendor_key + "0x00C0FFEE", vendor_key + "0x000004A3"), "acme.eds")}});
  EXPECT_NE(vendor.configure_error().find("node 1 (joint LHipSag): identity 0x1018:01 (vendor-ID) from "
                                          "config/hal/eds/comand_cia402_drive.eds: expected 0x00C0FFEE, seen 0x000004A3"),
            std::string::npos);
  const std::string rev_key = "[1018sub3]\nParameterName=Revision number\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=";
  Rig major(default_plan(), {{1, parsed(generic_with(rev_key + "0x00010000", rev_key + "0x00020000"), "v2.eds")}});
  EXPECT_NE(major.configure_error().find("node 2 (joint LHipLat): identity 0x1018:03 (revision number, major) from "
                                         "config/hal/eds/comand_cia402_drive.eds: expected 0x00010000, seen 0x00020000 "
                                         "(bits 0xFFFF0000 compared)"),
            std::string::npos);
  Rig minor(default_plan(), {{1, parsed(generic_with(rev_key + "0x00010000", rev_key + "0x00010007"), "v1.7.eds")}});
  EXPECT_EQ(minor.configure_error(), "(no error)");
}

TEST(BringUp, DeviceTypeIsCheckedByProfile) {
  // A CiA 401 I/O module where a drive is planned.
  const std::string key = "[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=";
  Rig io(default_plan(), {{6, parsed(generic_with(key + "0x00020192", key + "0x000F0191"), "io.eds")}});
  EXPECT_EQ(io.configure_error(),
            "bus 'legs_c' (vcan2) node 7 (joint RHipSag): device type 0x1000:00 (profile 402 in the low word, CiA 402 "
            "drive): expected 0x00020192, seen 0x000F0191 (bits 0x0000FFFF compared)");
  // A CiA 402 stepper (high word 0x0001) is a drive too: accepted.
  Rig stepper(default_plan(), {{6, parsed(generic_with(key + "0x00020192", key + "0x00010192"), "stepper.eds")}});
  EXPECT_EQ(stepper.configure_error(), "(no error)");
}

TEST(BringUp, ADriveThatCannotMapTheVelocityIsRefusedWithTheAbortInPlainWords) {
  const std::string key = "[606C]\nParameterName=Velocity actual value\nObjectType=0x7\nDataType=0x0004\nAccessType=ro\nDefaultValue=0\nPDOMapping=";
  Rig rig(default_plan(), {{9, parsed(generic_with(key + "1", key + "0"), "no_velocity_pdo.eds")}});
  // On CAN FD the velocity is the third entry of TPDO1.
  EXPECT_EQ(rig.configure_error(),
            "bus 'legs_d' (vcan3) node 10 (joint RKneeSag): SDO write 0x1A00:03 = 0x606C0020 aborted: 0x06040041 "
            "object cannot be mapped to the PDO");
}

TEST(BringUp, MissingObjectInTheDriveIsNamed) {
  // A drive without the abort connection option object 0x6007 (the plan's master heartbeat needs
  // it): here it has a vendor object 0x6008 instead.
  std::string t = hal::eds::generic_drive_text();
  ASSERT_NE(t.find("[6007]"), std::string::npos);
  t.replace(t.find("[6007]"), 6, "[6008]");
  t.replace(t.find("=0x6007\n"), 8, "=0x6008\n");
  Rig rig(default_plan(), {{4, parsed(t, "no_6007.eds")}});
  EXPECT_EQ(rig.configure_error(),
            "bus 'legs_b' (vcan1) node 5 (joint LAnkLat): SDO write 0x6007:00 = 0x1 aborted: 0x06020000 object does "
            "not exist in the object dictionary");
}

TEST(BringUp, SdoTimeoutIsRetriedPerNode) {
  // Node 3 is deaf for 60 ms right after its boot-up: with 50 ms timeouts its first two requests
  // are lost; the default two retries get it configured, none does not.
  for (int retries : {2, 0}) {
    hal::BusPlan plan = default_plan();
    plan.joints[2].sdo_retries = retries;
    Rig rig(plan);
    std::int64_t deaf_from = 0;
    rig.on_step = [&rig, &deaf_from] {
      sim::EmulatedDrive& d = rig.net->drive(2);
      if (deaf_from == 0 && d.counters().boots >= 2) {
        deaf_from = rig.t_ns;
        d.faults.silent = true;
      }
      if (deaf_from != 0 && rig.t_ns - deaf_from >= 60'000'000) d.faults.silent = false;
    };
    const std::string err = rig.configure_error();
    if (retries == 2) {
      EXPECT_EQ(err, "(no error)");
    } else {
      EXPECT_NE(err.find("node 3 (joint LHipYaw): device type 0x1000:00 (profile 402 in the low word, CiA 402 drive): "
                         "SDO read 0x1000:00 timed out: 0x05040000 SDO protocol timed out"),
                std::string::npos)
          << err;
    }
  }
}

TEST(BringUp, DcfPinsTheSerialNumber) {
  // A DCF for node 8 with the serial number of the unit that should be there.
  const std::string key = "[1018sub4]\nParameterName=Serial number\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=0x00000000\n";
  std::string dcf = generic_with(key, key + "ParameterValue=0x00C0A001\n");
  dcf.replace(dcf.find("[DummyUsage]"), 12, "[DeviceComissioning]\nNodeID=8\nNodeName=RHipLat\nBaudrate=1000\n\n[DummyUsage]");
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("comand_bringup_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "rhiplat.dcf") << dcf;
  std::string yaml;
  {
    std::ifstream in(comand::test::source_dir() / "config/hal/coman_sim.yaml");
    std::stringstream ss;
    ss << in.rdbuf();
    yaml = ss.str();
  }
  const std::string line = "{name: RHipLat,  bus: legs_c, node:  8,";
  ASSERT_NE(yaml.find(line), std::string::npos);
  yaml.replace(yaml.find(line), line.size(), "{name: RHipLat,  bus: legs_c, node:  8, eds: rhiplat.dcf,");
  const hal::BusPlan plan = hal::parse_bus_plan(yaml, (dir / "plan.yaml").string());
  EXPECT_TRUE(plan.joints[7].eds->dcf);
  // The unit on the bus has serial 0 (the generic EDS).
  Rig rig(plan, {{7, hal::eds::generic_drive()}});
  EXPECT_EQ(rig.configure_error(), "bus 'legs_c' (vcan2) node 8 (joint RHipLat): identity 0x1018:04 (serial number) from " +
                                       (dir / "rhiplat.dcf").string() + ": expected 0x00C0A001, seen 0x00000000");
  // The right unit (the emulation of the DCF itself) boots.
  Rig right(plan);
  EXPECT_EQ(right.configure_error(), "(no error)");
  // The DCF of node 8 cannot be used for node 9.
  std::string wrong = yaml;
  wrong.replace(wrong.find("{name: RHipYaw,  bus: legs_c, node:  9,"), 39, "{name: RHipYaw,  bus: legs_c, node:  9, eds: rhiplat.dcf,");
  try {
    (void)hal::parse_bus_plan(wrong, (dir / "plan.yaml").string());
    ADD_FAILURE() << "must refuse";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("joints[8] RHipYaw (drive, bus 'legs_c' node 9): " + (dir / "rhiplat.dcf").string() +
                                         ": the DCF is for node 8 ([DeviceComissioning] NodeID), the plan puts it at node 9"),
              std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(BringUp, HomingOnTheCurrentPositionSetsTheIncrementalEncodersZero) {
  // LKneeSag (joint 3) has an incremental encoder: it powers up at 0.3 rad but counts from 0.
  // Homing method 37 at boot makes its position the home offset (1024 counts).
  hal::BusPlan plan = default_plan();
  plan.joints[3].homing_method = 37;
  plan.joints[3].home_offset_counts = 1024;
  Rig rig(plan, {}, {{3, 0.3}, {4, 0.2}});
  rig.hw->configure();
  EXPECT_TRUE(rig.net->drive(3).homed());
  EXPECT_FALSE(rig.net->drive(4).homed());
  EXPECT_EQ(rig.net->drive(3).mode(), hal::cia402::kModeCyclicSyncTorque);  // back in mode 10
  rig.hw->activate();
  hal::HardwareState st = rig.hw->make_state();
  (void)rig.hw->sync();
  rig.step();
  ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk);
  const hal::cia402::JointScaling& k = plan.joints[3].scaling;
  EXPECT_NEAR(st.position_rad[3], k.position_rad(1024), 1e-12);  // not 0.3: the home offset
  EXPECT_NEAR(st.position_rad[4], 0.2, plan.joints[4].scaling.rad_per_count());  // not homed: as is
  // The physics moves on: the homed joint follows from its new zero.
  rig.physics->positions()[3] += 0.1;
  (void)rig.hw->write(std::vector<double>(plan.joints.size(), 0.0));
  (void)rig.hw->sync();
  rig.step();
  ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk);
  EXPECT_NEAR(st.position_rad[3], k.position_rad(1024) + 0.1, 2 * k.rad_per_count());
}

TEST(BringUp, HomingMethodTheDriveCannotRunFailsTheBoot) {
  hal::BusPlan plan = default_plan();
  plan.joints[3].homing_method = -3;  // a vendor's method: the emulated drive has none, and
  Rig rig(plan);                       // refuses it when written, as a real drive does
  EXPECT_EQ(rig.configure_error(),
            "bus 'legs_b' (vcan1) node 4 (joint LKneeSag): homing (method -3): SDO write 0x6098:00 = 0xFD aborted: 0x06090030 "
            "invalid value for parameter");
  // A drive without homing mode refuses mode 6 (0x6502 of its EDS).
  const std::string key = "[6502]\nParameterName=Supported drive modes\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=";
  plan.joints[3].homing_method = 37;
  Rig no_homing(plan, {{3, parsed(generic_with(key + "0x000003A0", key + "0x00000200"), "cst_only.eds")}});
  EXPECT_EQ(no_homing.configure_error(),
            "bus 'legs_b' (vcan1) node 4 (joint LKneeSag): homing (method 37): SDO write 0x6060:00 = 0x6 aborted: 0x06090030 "
            "invalid value for parameter");
}

// ---- homing methods that move the joint (limit switch, home switch, index pulse)
struct HomingRun {
  double q_min = 1e9, q_max = -1e9, v_max = 0.0;
  // Statusword bits 13/12/10 in mode 6 as they changed, e.g. "001 000 010 011".
  std::string bits;
};

// LKneeSag (joint 3, 4096 counts x gear 100, offset 0) homes with `method` from `q0`; the speeds
// are 1 rad/s (switch), 0.1 rad/s (zero), 10 rad/s^2. `fixture` is the machine around the drive.
struct HomingRig {
  hal::BusPlan plan;
  std::unique_ptr<Rig> rig;
  HomingRun run;
  HomingRig(int method, double q0, const sim::HomingFixture& fixture, std::int32_t offset_counts, int timeout_ms = 5000) {
    plan = default_plan();
    hal::JointConfig& j = plan.joints[3];
    j.homing_method = method;
    j.home_offset_counts = offset_counts;
    j.homing_timeout_ms = timeout_ms;
    j.homing_speed_switch_rad_s = 1.0;
    j.homing_speed_zero_rad_s = 0.1;
    j.homing_acceleration_rad_s2 = 10.0;
    rig = std::make_unique<Rig>(plan, std::vector<std::pair<std::size_t, Eds>>{}, std::vector<std::pair<std::size_t, double>>{{3, q0}, {4, 0.2}});
    rig->net->drive(3).homing_fixture = fixture;
    rig->on_step = [this] {
      const double q = rig->physics->positions()[3];
      run.q_min = std::min(run.q_min, q);
      run.q_max = std::max(run.q_max, q);
      run.v_max = std::max(run.v_max, std::abs(rig->physics->velocities()[3]));
      sim::EmulatedDrive& d = rig->net->drive(3);
      if (d.mode() == hal::cia402::kModeHoming && d.state() == hal::cia402::State::kOperationEnabled) {
        const std::uint16_t sw = d.current_statusword();
        const std::string b = std::string((sw & 0x2000) != 0 ? "1" : "0") + ((sw & 0x1000) != 0 ? "1" : "0") + ((sw & 0x0400) != 0 ? "1" : "0");
        if (run.bits.size() < 3 || run.bits.substr(run.bits.size() - 3) != b) run.bits += (run.bits.empty() ? "" : " ") + b;
      }
    };
  }
  // The joint angle the master reads after activation.
  double read_position() {
    rig->hw->activate();
    hal::HardwareState st = rig->hw->make_state();
    (void)rig->hw->sync();
    rig->step();
    EXPECT_EQ(rig->hw->read(st), hal::CycleStatus::kOk);
    return st.position_rad[3];
  }
};

// The first index pulse after raw count `edge` in direction `dir` (4096 counts per revolution, phase `phase`).
std::int64_t index_after(std::int64_t edge, int dir, std::int64_t phase = 0) {
  std::int64_t p = edge + dir;
  while (((p - phase) % 4096 + 4096) % 4096 != 0) p += dir;
  return p;
}

TEST(Homing, OnTheNegativeLimitSwitchAndIndexPulseTheDriveMovesTheJointAndSetsTheHomeOffsetThere) {
  // Method 1: toward the negative limit switch (at -0.5 rad) at 1 rad/s, back off it at 0.1 rad/s
  // to the first index pulse to its right: that is the home, which reads 0x607C = 1000 counts.
  sim::HomingFixture fx;
  fx.negative_limit_rad = -0.5;
  fx.index_phase_counts = 1234;
  HomingRig h(1, 0.3, fx, 1000);
  const hal::cia402::JointScaling& k = h.plan.joints[3].scaling;
  h.rig->hw->configure();
  sim::EmulatedDrive& d = h.rig->net->drive(3);
  EXPECT_TRUE(d.homed());
  EXPECT_FALSE(h.rig->net->drive(4).homed());
  EXPECT_EQ(d.mode(), hal::cia402::kModeCyclicSyncTorque);  // back in the joint's mode
  const std::int64_t edge = k.position_counts(-0.5);
  const std::int64_t home = index_after(edge, +1, 1234);
  const double q_home = k.position_rad(static_cast<std::int32_t>(home));
  std::printf("homing method 1: from 0.3 rad to %.4f rad (switch at -0.5), home (index) at %.5f rad, ended at %.5f rad, max speed %.3f rad/s\n",
              h.run.q_min, q_home, h.rig->physics->positions()[3], h.run.v_max);
  // CiA 402 bits 13/12/10: not started, searching, home found while stopping, done.
  EXPECT_EQ(h.run.bits, "001 000 010 011");
  EXPECT_LT(h.run.q_min, -0.5);                 // it went onto the switch
  EXPECT_GT(q_home, -0.5);                      // the home is right of the switch's edge,
  EXPECT_LT(q_home, -0.5 + k.rad_per_count() * 4096);  // within one motor revolution
  EXPECT_LT(h.run.v_max, 1.0 * 1.05);           // at the switch search speed
  EXPECT_GT(h.run.v_max, 0.9);
  const double q_end = h.rig->physics->positions()[3];
  EXPECT_NEAR(q_end, q_home, 0.002);            // stopped just past the home (0.1 rad/s at 10 rad/s^2: 0.5 mrad)
  // What `comanctl calibrate` reads by SDO after the boot (0x6064, drives disabled): the home
  // offset plus the counts the joint stopped past the home.
  const std::vector<std::int32_t> counts = h.rig->hw->read_position_counts();
  EXPECT_NEAR(counts[3], 1000 + (k.position_counts(q_end) - home), 1);
  // The master reads the home offset at the home and follows the joint from there.
  const double read = h.read_position();
  EXPECT_NEAR(read, k.position_rad(1000) + (h.rig->physics->positions()[3] - q_home), 2 * k.rad_per_count());
  EXPECT_NEAR(h.rig->physics->positions()[4], 0.2, 1e-9);  // the neighbour did not move
}

TEST(Homing, OnAPositiveHomeSwitchFromItsActiveSideTheDriveLeavesAndReapproachesIt) {
  // Method 3: home = the first index pulse left of the home switch's edge (0.1 rad), always
  // approached from the active (positive) side moving negative. Starting on the switch (0.3) the
  // drive first leaves it (negative), comes back onto it, then makes the slow approach.
  sim::HomingFixture fx;
  fx.home_switch_rad = 0.1;
  HomingRig h(3, 0.3, fx, 0);
  const hal::cia402::JointScaling& k = h.plan.joints[3].scaling;
  h.rig->hw->configure();
  const std::int64_t home = index_after(k.position_counts(0.1), -1);
  const double q_home = k.position_rad(static_cast<std::int32_t>(home));
  std::printf("homing method 3: range %.4f..%.4f rad, home %.5f rad, ended at %.5f rad\n", h.run.q_min, h.run.q_max, q_home,
              h.rig->physics->positions()[3]);
  EXPECT_TRUE(h.rig->net->drive(3).homed());
  EXPECT_LT(h.run.q_min, q_home);  // went past the edge and the index while leaving the switch
  EXPECT_LT(q_home, 0.1);
  EXPECT_NEAR(h.rig->physics->positions()[3], q_home, 0.002);
  EXPECT_NEAR(h.read_position(), h.rig->physics->positions()[3] - q_home, 2 * k.rad_per_count());  // home offset 0
}

TEST(Homing, IndexPulseOnlyAndSwitchWithoutIndex) {
  // Method 34: the first index pulse in the positive direction.
  HomingRig idx(34, 0.3, sim::HomingFixture{}, 0);
  const hal::cia402::JointScaling& k = idx.plan.joints[3].scaling;
  idx.rig->hw->configure();
  const double q_idx = k.position_rad(static_cast<std::int32_t>(index_after(k.position_counts(0.3), +1)));
  EXPECT_NEAR(idx.rig->physics->positions()[3], q_idx, 0.002);
  EXPECT_GE(idx.run.q_min, 0.3 - 1e-9);  // only forward
  // Method 18: the edge of the positive limit switch (0.4 rad), left as the home at the slow speed.
  sim::HomingFixture fx;
  fx.positive_limit_rad = 0.4;
  HomingRig lim(18, 0.3, fx, -500);
  lim.rig->hw->configure();
  EXPECT_GT(lim.run.q_max, 0.4);
  EXPECT_NEAR(lim.rig->physics->positions()[3], k.position_rad(k.position_counts(0.4)), 0.002);
  EXPECT_NEAR(lim.read_position(), k.position_rad(-500) + (lim.rig->physics->positions()[3] - k.position_rad(k.position_counts(0.4))),
              2 * k.rad_per_count());
}

TEST(Homing, ALimitSwitchWhereTheMethodDoesNotExpectOneIsAHomingErrorNamingNodeAndMethod) {
  // Method 3 with no home switch fitted: the drive searches positive and runs onto the positive
  // limit switch (0.6 rad): homing error (statusword bit 13), the boot fails.
  sim::HomingFixture fx;
  fx.positive_limit_rad = 0.6;
  HomingRig h(3, 0.3, fx, 0);
  const std::string err = h.rig->configure_error();
  EXPECT_EQ(err.rfind("bus 'legs_b' (vcan1) node 4 (joint LKneeSag): homing (method 3) failed: statusword 0x", 0), 0U) << err;
  EXPECT_NE(err.find("(bit 13 homing error)"), std::string::npos) << err;
  EXPECT_GT(h.run.q_max, 0.6);
  EXPECT_LT(h.run.q_max, 0.7);  // it stopped there
  EXPECT_EQ(h.run.bits.substr(0, 11), "001 000 100");  // not started, searching, error while moving
}

// The machine for methods 7-14 and 23-30: limit switches at -0.5 and +0.5 rad, a home switch
// cam active from 0.0 to 0.2 rad, the index pulse at phase 1000 counts.
sim::HomingFixture cam_fixture() {
  sim::HomingFixture fx;
  fx.index_phase_counts = 1000;
  fx.negative_limit_rad = -0.5;
  fx.positive_limit_rad = 0.5;
  fx.home_switch_rad = 0.0;
  fx.home_switch_upper_rad = 0.2;
  return fx;
}

TEST(Homing, Method7FromBeyondTheHomeSwitchReversesAtThePositiveLimitSwitch) {
  // Method 7 (CiA 402): search positive; the joint starts at 0.3 rad, above the cam, so the drive
  // runs onto the positive limit switch (0.5), reverses, crosses the cam and homes on the first
  // index pulse below its lower edge (0.0), approached moving negative.
  HomingRig h(7, 0.3, cam_fixture(), 0);
  const hal::cia402::JointScaling& k = h.plan.joints[3].scaling;
  h.rig->hw->configure();
  const std::int64_t home = index_after(k.position_counts(0.0), -1, 1000);
  const double q_home = k.position_rad(static_cast<std::int32_t>(home));
  std::printf("homing method 7: from 0.3 rad, range %.4f..%.4f rad, home (index) %.5f rad, ended at %.5f rad, max speed %.3f rad/s\n",
              h.run.q_min, h.run.q_max, q_home, h.rig->physics->positions()[3], h.run.v_max);
  EXPECT_TRUE(h.rig->net->drive(3).homed());
  EXPECT_EQ(h.run.bits, "001 000 010 011");
  EXPECT_GT(h.run.q_max, 0.5);   // onto the positive limit switch
  EXPECT_LT(h.run.q_max, 0.6);   // and reversed there, no error
  EXPECT_LT(h.run.q_min, 0.0);   // through the cam and out of its lower edge
  EXPECT_LT(q_home, 0.0);
  EXPECT_GT(q_home, -k.rad_per_count() * 4096);
  EXPECT_NEAR(h.rig->physics->positions()[3], q_home, 0.002);
  EXPECT_NEAR(h.read_position(), h.rig->physics->positions()[3] - q_home, 2 * k.rad_per_count());
  // The same start with method 10 (upper edge, last approach positive): no index below the cam.
  HomingRig up(10, 0.3, cam_fixture(), 0);
  up.rig->hw->configure();
  const double q_up = k.position_rad(static_cast<std::int32_t>(index_after(k.position_counts(0.2), +1, 1000)));
  EXPECT_GT(up.run.q_max, 0.5);
  EXPECT_GT(up.run.q_min, 0.0);  // never left the cam's lower edge
  EXPECT_NEAR(up.rig->physics->positions()[3], q_up, 0.002);
}

TEST(Homing, Method12FromAboveEntersTheCamAndFromBelowReversesAtTheNegativeLimitSwitch) {
  // Method 12: search negative, home = the first index pulse below the cam's upper edge (0.2),
  // approached moving negative into the cam.
  const hal::cia402::JointScaling k = default_plan().joints[3].scaling;
  const double q_home = k.position_rad(static_cast<std::int32_t>(index_after(k.position_counts(0.2), -1, 1000)));
  HomingRig above(12, 0.3, cam_fixture(), 0);
  above.rig->hw->configure();
  EXPECT_TRUE(above.rig->net->drive(3).homed());
  EXPECT_EQ(above.run.bits, "001 000 010 011");
  EXPECT_GT(above.run.q_min, 0.0);    // found the cam at its upper edge: no limit switch
  EXPECT_LT(above.run.q_max, 0.3 + 0.06);  // left it above (stopping 0.05 rad) and re-entered
  EXPECT_NEAR(above.rig->physics->positions()[3], q_home, 0.002);
  // From -0.3 rad (below the cam): negative onto the limit switch (-0.5), reverse, through the cam.
  HomingRig below(12, -0.3, cam_fixture(), 0);
  below.rig->hw->configure();
  std::printf("homing method 12 from -0.3 rad: range %.4f..%.4f rad, home (index) %.5f rad, ended at %.5f rad\n", below.run.q_min,
              below.run.q_max, q_home, below.rig->physics->positions()[3]);
  EXPECT_TRUE(below.rig->net->drive(3).homed());
  EXPECT_LT(below.run.q_min, -0.5);
  EXPECT_GT(below.run.q_min, -0.6);
  EXPECT_GT(below.run.q_max, 0.2);
  EXPECT_NEAR(below.rig->physics->positions()[3], q_home, 0.002);
}

TEST(Homing, Methods26And29HomeOnTheCamsEdgeWithoutIndexPulse) {
  const hal::cia402::JointScaling k = default_plan().joints[3].scaling;
  // Method 26 (CiA 402-2): the upper edge left moving positive. Starting on the cam (0.1 rad) the
  // drive goes toward that edge at once (not toward the positive limit switch first).
  HomingRig on(26, 0.1, cam_fixture(), 300);
  on.rig->hw->configure();
  const double q_up = k.position_rad(k.position_counts(0.2));
  EXPECT_TRUE(on.rig->net->drive(3).homed());
  EXPECT_EQ(on.run.bits, "001 000 010 011");
  EXPECT_GE(on.run.q_min, 0.1 - 1e-9);
  EXPECT_LT(on.run.q_max, 0.5);  // never at the limit switch
  EXPECT_NEAR(on.rig->physics->positions()[3], q_up, 0.002);
  EXPECT_NEAR(on.read_position(), k.position_rad(300) + (on.rig->physics->positions()[3] - q_up), 2 * k.rad_per_count());
  // Method 29: search negative, the lower edge entered moving positive. From 0.3 rad the drive
  // crosses the whole cam, leaves it below, and comes back onto it.
  HomingRig low(29, 0.3, cam_fixture(), 0);
  low.rig->hw->configure();
  const double q_low = k.position_rad(k.position_counts(0.0));
  EXPECT_TRUE(low.rig->net->drive(3).homed());
  EXPECT_LT(low.run.q_min, 0.0);
  EXPECT_GT(low.run.q_min, -0.5);
  EXPECT_NEAR(low.rig->physics->positions()[3], q_low, 0.002);
  // Method 30 without a home switch: reversed at the negative limit switch, the positive one is
  // a homing error.
  sim::HomingFixture none = cam_fixture();
  none.home_switch_upper_rad = std::numeric_limits<double>::quiet_NaN();
  HomingRig fail(30, 0.3, none, 0);
  const std::string err = fail.rig->configure_error();
  EXPECT_EQ(err.rfind("bus 'legs_b' (vcan1) node 4 (joint LKneeSag): homing (method 30) failed: statusword 0x", 0), 0U) << err;
  EXPECT_LT(fail.run.q_min, -0.5);
  EXPECT_GT(fail.run.q_max, 0.5);
  EXPECT_EQ(fail.run.bits.substr(0, 11), "001 000 100");
}

TEST(Homing, ASwitchThatNeverComesIsATimeoutNamingNodeAndMethod) {
  // Method 17 without a negative limit switch: the drive searches on until the master's 300 ms.
  HomingRig h(17, 0.3, sim::HomingFixture{}, 0, 300);
  const std::string err = h.rig->configure_error();
  EXPECT_EQ(err.rfind("bus 'legs_b' (vcan1) node 4 (joint LKneeSag): homing (method 17) not attained within 300 ms "
                      "(homing.timeout_ms): statusword 0x", 0), 0U) << err;
  EXPECT_NE(err.find("(the drive is still searching)"), std::string::npos) << err;
  EXPECT_LT(h.run.q_min, 0.3 - 0.1);  // it was moving (negative)
}

// ---- SDO client against the emulated server, segmented transfers
class SegmentedSdo : public ::testing::Test {
 protected:
  hal::InprocBus bus{"sdo"};
  std::unique_ptr<hal::InprocEndpoint> master = bus.open();
  std::unique_ptr<hal::InprocEndpoint> wire = bus.open();
  Eds od = parsed(generic_with("[1008]\nParameterName=Manufacturer device name\nObjectType=0x7\nDataType=0x0009\nAccessType=const\n",
                               "[1008]\nParameterName=Manufacturer device name\nObjectType=0x7\nDataType=0x0009\nAccessType=rw\n"),
                  "rw_name.eds");
  sim::EmulatedDrive drive{*wire, 9, hal::cia402::JointScaling{}, od};
  co::SdoClient client{*master, 9, 10'000'000};
  std::int64_t t = 0;

  // Frames in transit; a filter returns false to lose the frame (it may also change it).
  std::function<bool(hal::CanFrame&)> to_server = [](hal::CanFrame&) { return true; };
  std::function<bool(hal::CanFrame&)> to_client = [](hal::CanFrame&) { return true; };
  int frames_to_server = 0, frames_to_client = 0;

  co::SdoClient::Status run() {
    for (int i = 0; i < 100; ++i) {
      hal::CanFrame f;
      while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
        ++frames_to_server;
        if (to_server(f)) drive.on_frame(f, t);
      }
      while (master->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
        ++frames_to_client;
        if (to_client(f)) (void)client.on_frame(f);
      }
      t += 1'000'000;
      if (client.poll(t) != co::SdoClient::Status::kBusy) break;
    }
    return client.status();
  }
  void SetUp() override {
    drive.power_on(t);
    hal::CanFrame f;
    while (master->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
    }
  }
};

TEST_F(SegmentedSdo, UploadAndDownloadOfAString) {
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  const std::string name(reinterpret_cast<const char*>(client.data().data()), client.data().size());
  EXPECT_EQ(name, "comand generic CiA 402 servo drive");
  EXPECT_EQ(client.segments(), 5U);  // 34 bytes = 4 x 7 + 6

  const std::string longer = "LKneeSag drive, installed 2026-12-17, 48 V";  // 42 bytes: 6 segments
  const std::span<const std::uint8_t> bytes(reinterpret_cast<const std::uint8_t*>(longer.data()), longer.size());
  ASSERT_EQ(client.start_download_data(0x1008, 0, bytes, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.segments(), 6U);
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(client.data().data()), client.data().size()), longer);
  // Short strings and numbers stay expedited.
  ASSERT_EQ(client.start_upload(0x100A, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.segments(), 0U);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(client.data().data()), client.data().size()), "1.0");
  // Identity from the EDS.
  ASSERT_EQ(client.start_upload(0x1018, 1, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.value(), 0x00C0FFEEU);
}

TEST_F(SegmentedSdo, ServerAbortsSegmentedWritesOfReadOnlyOrNumericObjects) {
  const std::uint8_t bytes[6] = {1, 2, 3, 4, 5, 6};
  ASSERT_EQ(client.start_download_data(0x100A, 0, bytes, t), co::SdoClient::Status::kBusy);  // const string
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kReadOnly);
  ASSERT_EQ(client.start_download_data(0x1017, 0, bytes, t), co::SdoClient::Status::kBusy);  // UNSIGNED16
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kLengthMismatch);
  ASSERT_EQ(client.start_upload(0x1003, 0, t), co::SdoClient::Status::kBusy);  // not in this EDS
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_STREQ(co::sdo_abort_text(client.abort_code()), "object does not exist in the object dictionary");
}

TEST_F(SegmentedSdo, ClientAbortsOnAToggleError) {
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  hal::CanFrame f;
  // Let the server answer the initiate, then forge a segment with the wrong toggle (1 first).
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) drive.on_frame(f, t);
  while (master->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) (void)client.on_frame(f);
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
  }  // the client's first segment request: not delivered
  co::SdoMessage seg;
  seg.kind = co::SdoMessage::Kind::kUploadSegment;
  seg.toggle = true;
  seg.segment_len = 7;
  ASSERT_TRUE(client.on_frame(co::make_sdo(9, seg)));
  EXPECT_EQ(client.status(), co::SdoClient::Status::kProtocolError);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kToggleBit);
  // The abort went to the server with the object's multiplexer.
  ASSERT_EQ(wire->receive(f, std::chrono::nanoseconds(0)), hal::CanStatus::kOk);
  co::SdoMessage m;
  ASSERT_EQ(co::parse_sdo(f, 9, true, m), co::Parse::kOk);
  EXPECT_EQ(m.kind, co::SdoMessage::Kind::kAbort);
  EXPECT_EQ(m.index, 0x1008);
  EXPECT_EQ(m.value, co::sdo_abort::kToggleBit);
}

TEST_F(SegmentedSdo, EachSegmentHasItsOwnTimeout) {
  // 34 bytes in 5 segments, each answered 8 ms later: 40 ms in all, above the 10 ms timeout of
  // one request, completes because every reply re-arms it.
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  for (int i = 0; i < 200 && client.status() == co::SdoClient::Status::kBusy; ++i) {
    t += 1'000'000;
    hal::CanFrame f;
    if (i % 8 == 7) {
      while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) drive.on_frame(f, t);
    }
    while (master->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) (void)client.on_frame(f);
    (void)client.poll(t);
  }
  EXPECT_EQ(client.status(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.data().size(), 34U);
}

// ---- SDO block transfer (CiA 301 §7.2.4.3.9-16), client against the emulated server
using BlockSdo = SegmentedSdo;

std::string text_of(std::span<const std::uint8_t> d) { return {reinterpret_cast<const char*>(d.data()), d.size()}; }
std::span<const std::uint8_t> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

TEST_F(BlockSdo, UploadAndDownloadInSubBlocksWithCrc) {
  // 34 bytes = 5 segments in one sub-block of 127.
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), "comand generic CiA 402 servo drive");
  EXPECT_EQ(client.segments(), 5U);
  EXPECT_EQ(client.sub_blocks(), 1U);
  EXPECT_TRUE(client.crc_used());
  // Initiate, response, start, 5 segments, ack, end (the end response is still on its way).
  EXPECT_EQ(frames_to_server + frames_to_client, 10);

  // The same with 2 segments per sub-block: 3 sub-blocks.
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t, 2), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), "comand generic CiA 402 servo drive");
  EXPECT_EQ(client.sub_blocks(), 3U);

  // Download of 50 bytes (8 segments) into a server that takes 3 per sub-block: 3 sub-blocks.
  drive.sdo_block_size = 3;
  const std::string text = "RKneeSag drive, serial 4711, block-written by SDO.";
  ASSERT_EQ(text.size(), 50U);
  ASSERT_EQ(client.start_block_download(0x1008, 0, bytes_of(text), t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.segments(), 8U);
  EXPECT_EQ(client.sub_blocks(), 3U);
  EXPECT_EQ(client.repeated_segments(), 0U);
  // Read back both ways: segmented and block.
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), text);
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), text);
  // A number by block upload: its bytes.
  ASSERT_EQ(client.start_block_upload(0x1018, 1, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.data().size(), 4U);
  EXPECT_EQ(client.value(), 0x00C0FFEEU);
}

TEST_F(BlockSdo, LostSegmentsAreRepeatedFromTheAcknowledgedOne) {
  // Upload: the 3rd segment the server sends is lost once; the client acks 2 of 5, the server
  // repeats from the 3rd in a new sub-block.
  int upload_segments = 0;
  bool in_sub_block = false;
  to_client = [&](hal::CanFrame& f) {
    if ((f.data[0] & 0xE0) == 0xC0) in_sub_block = false;  // response or end
    if (in_sub_block && ++upload_segments == 3) return false;
    return true;
  };
  to_server = [&](hal::CanFrame& f) {
    if (f.data[0] == 0xA3) in_sub_block = true;  // start upload
    return true;
  };
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), "comand generic CiA 402 servo drive");
  EXPECT_EQ(client.sub_blocks(), 2U);
  EXPECT_EQ(client.repeated_segments(), 2U);  // segments 4 and 5 of the first sub-block discarded

  // Download: the 2nd segment the client sends is lost once.
  to_client = [](hal::CanFrame&) { return true; };
  int download_segments = 0;
  bool downloading = false;
  to_server = [&](hal::CanFrame& f) {
    if ((f.data[0] & 0xE1) == 0xC0) {  // block download initiate
      downloading = true;
      return true;
    }
    if ((f.data[0] & 0xE1) == 0xC1) downloading = false;  // end
    if (downloading && ++download_segments == 2) return false;
    return true;
  };
  const std::string text = "LAnkLat drive, 48 V, block download with a loss";
  ASSERT_EQ(client.start_block_download(0x1008, 0, bytes_of(text), t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(client.sub_blocks(), 2U);
  EXPECT_EQ(client.repeated_segments(), 6U);  // 7 segments, only the 1st acknowledged
  to_server = [](hal::CanFrame&) { return true; };
  ASSERT_EQ(client.start_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), text);
}

TEST_F(BlockSdo, CorruptedDataFailsTheCrcOnBothSides) {
  // Upload: one data byte changed on the wire -> the client's CRC check aborts.
  bool flipped = false;
  bool in_sub_block = false;
  to_server = [&](hal::CanFrame& f) {
    if (f.data[0] == 0xA3) in_sub_block = true;
    return true;
  };
  to_client = [&](hal::CanFrame& f) {
    if (in_sub_block && !flipped) {
      f.data[3] ^= 0x20;
      flipped = true;
    }
    return true;
  };
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  EXPECT_EQ(run(), co::SdoClient::Status::kProtocolError);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kCrcError);
  EXPECT_STREQ(co::sdo_abort_text(client.abort_code()), "CRC error (block mode only)");

  // Download: the server's CRC check aborts and the object keeps its old value.
  to_client = [](hal::CanFrame&) { return true; };
  flipped = false;
  bool downloading = false;
  to_server = [&](hal::CanFrame& f) {
    if ((f.data[0] & 0xE1) == 0xC0) {
      downloading = true;
    } else if (downloading && !flipped) {
      f.data[5] ^= 0x01;
      flipped = true;
    }
    return true;
  };
  ASSERT_EQ(client.start_block_download(0x1008, 0, bytes_of("this text will not arrive intact"), t), co::SdoClient::Status::kBusy);
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kCrcError);
  to_server = [](hal::CanFrame&) { return true; };
  ASSERT_EQ(client.start_block_upload(0x1008, 0, t), co::SdoClient::Status::kBusy);
  ASSERT_EQ(run(), co::SdoClient::Status::kDone);
  EXPECT_EQ(text_of(client.data()), "comand generic CiA 402 servo drive");
}

TEST_F(BlockSdo, ServerRefusesWhatItCannotTake) {
  ASSERT_EQ(client.start_block_download(0x100A, 0, bytes_of("2.0-beta"), t), co::SdoClient::Status::kBusy);  // const
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kReadOnly);
  ASSERT_EQ(client.start_block_download(0x1008, 0, bytes_of(std::string(65, 'x')), t), co::SdoClient::Status::kBusy);
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), 0x06070012U);  // length too high
  ASSERT_EQ(client.start_block_upload(0x1003, 0, t), co::SdoClient::Status::kBusy);  // not in this EDS
  EXPECT_EQ(run(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(client.abort_code(), co::sdo_abort::kNoObject);
  // A lone block segment outside a transfer is not a valid command.
  co::SdoMessage ack{co::SdoMessage::Kind::kBlockUploadAck, 0, 0, 0, 0};
  ack.seqno = 1;
  ack.blksize = 1;
  ASSERT_EQ(master->send(co::make_sdo(9, ack)), hal::CanStatus::kOk);
  hal::CanFrame f;
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) drive.on_frame(f, t);
  ASSERT_EQ(master->receive(f, std::chrono::nanoseconds(0)), hal::CanStatus::kOk);
  co::SdoMessage m;
  ASSERT_EQ(co::parse_sdo(f, 9, false, m), co::Parse::kOk);
  EXPECT_EQ(m.kind, co::SdoMessage::Kind::kAbort);
  EXPECT_EQ(m.value, co::sdo_abort::kBadCommand);
}

// ---- CiA 402 cyclic synchronous position / velocity modes (the drive's own loop)
namespace cia = hal::cia402;

struct ModeRun {
  double worst_position_error = 0, worst_velocity_error = 0;
};

// Cycles in lockstep: joint `csp` follows q(t) = q0 + 0.2 sin(pi t), joint `csv` the velocity
// 0.5 cos(pi t) rad/s, the others get zero torque. Errors are measured after `settle` s.
ModeRun run_modes(Rig& rig, int cycles, std::size_t csp, std::size_t csv, double q0, double settle = 0.5) {
  hal::HardwareState st = rig.hw->make_state();
  const std::size_t n = rig.plan.joints.size();
  std::vector<double> tq(n, 0.0), pos(n, 0.0), vel(n, 0.0);
  ModeRun r;
  for (int c = 0; c < cycles; ++c) {
    const double t = c * 1e-3;
    (void)rig.hw->sync();
    rig.step();
    EXPECT_EQ(rig.hw->read(st), hal::CycleStatus::kOk) << "cycle " << c;
    // The targets of the previous cycle act from this SYNC on (one period of transport delay).
    const double t_prev = t - 1e-3;
    if (t > settle) {
      r.worst_position_error = std::max(r.worst_position_error, std::abs(st.position_rad[csp] - (q0 + 0.2 * std::sin(std::numbers::pi * t_prev))));
      r.worst_velocity_error = std::max(r.worst_velocity_error, std::abs(st.velocity_rad_s[csv] - 0.5 * std::cos(std::numbers::pi * t_prev)));
    }
    pos[csp] = q0 + 0.2 * std::sin(std::numbers::pi * t);
    vel[csv] = 0.5 * std::cos(std::numbers::pi * t);
    EXPECT_EQ(rig.hw->write(tq, pos, vel), hal::CycleStatus::kOk);
  }
  return r;
}

TEST(Modes, CspAndCsvJointsFollowTheirTargetsWithTheDrivesOwnLoop) {
  hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_classic.yaml");
  plan.joints[0].mode = cia::kModeCyclicSyncPosition;  // LHipSag, rated 40 N m
  plan.joints[3].mode = cia::kModeCyclicSyncVelocity;  // LKneeSag
  Rig rig(plan, {}, {{0, 0.3}});
  rig.hw->configure();
  EXPECT_EQ(rig.net->drive(0).mode(), cia::kModeCyclicSyncPosition);
  EXPECT_EQ(rig.net->drive(3).mode(), cia::kModeCyclicSyncVelocity);
  EXPECT_EQ(rig.net->drive(1).mode(), cia::kModeCyclicSyncTorque);
  rig.hw->activate();
  // Enabled without a jump: the CSP target was the actual position until Operation Enabled.
  EXPECT_NEAR(rig.physics->positions()[0], 0.3, 1e-3);
  const ModeRun r = run_modes(rig, 2000, 0, 3, 0.3);
  // Analytic lag of the loop: kd/kp * max|q'| = 1000/100000 * 0.2 pi = 6.3 mrad (+ 0.6 mrad
  // of the one-period delay); CSV: (physics damping 0.5 + inertia 0.05 * 0.5 pi) / kv (40 N m s)
  // = 8 mrad/s.
  std::printf("CSP worst position error %.2f mrad, CSV worst velocity error %.2f mrad/s\n",
              1e3 * r.worst_position_error, 1e3 * r.worst_velocity_error);
  EXPECT_LT(r.worst_position_error, 0.010);
  EXPECT_LT(r.worst_velocity_error, 0.012);
  EXPECT_GT(r.worst_position_error, 0.003);  // a real loop with a lag, not a teleport
  // The ground truth agrees with what the master read; the CST joints got no torque and rest.
  EXPECT_NEAR(rig.physics->positions()[0], 0.3 + 0.2 * std::sin(std::numbers::pi * 1.999), 0.010);
  EXPECT_NEAR(rig.physics->positions()[1], 0.0, 1e-12);
  EXPECT_EQ(rig.hw->event_count(hal::HalEventKind::kTpdoMissed), 0U);
}

// CSP with the torque offset 0x60B2 in RPDO1 (plan key torque_feedforward) and the drive's
// velocity feed-forward (0x2300:04): the master's torque (here the exact inverse dynamics of the
// independent test joint, I q'' + b q') is the feed-forward and the drive's loop only corrects.
TEST(Modes, CspWithTorqueAndVelocityFeedForwardFollowsWithoutTheLoopsLag) {
  hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_classic.yaml");
  plan.joints[0].mode = cia::kModeCyclicSyncPosition;  // LHipSag, rated 40 N m, alone on leg_01
  plan.joints[0].torque_feedforward = true;
  const Eds ff = parsed(generic_with("[2300sub4]\nParameterName=Position loop velocity feed-forward (per mille of the target's rate)\n"
                                     "ObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0",
                                     "[2300sub4]\nParameterName=Position loop velocity feed-forward (per mille of the target's rate)\n"
                                     "ObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=1000"),
                      "ff_drive.eds");
  plan.joints[0].eds = ff;
  // The 8-byte RPDO (controlword, target position, torque offset) counts in the bus load.
  const hal::protocol::PdoSet pdos = hal::protocol::drive_pdos(false, cia::kModeCyclicSyncPosition, true);
  ASSERT_EQ(pdos.rpdo.count, 3);
  EXPECT_EQ(pdos.rpdo.entries[2].encode(), 0x60B20010U);
  EXPECT_NEAR(hal::compute_bus_loads(plan)[0].peak, (65 + 115 + 115 + 135 + 135) / 1000.0, 1e-9);  // 56.5 %
  Rig rig(plan, {}, {{0, 0.3}});
  std::unique_ptr<hal::InprocEndpoint> wire = rig.buses[0]->open({.fd = false, .rx_capacity = 8192});
  const hal::CanFilter rpdo_only[] = {{0x201, 0x7FF, false}};
  ASSERT_EQ(wire->set_filters(rpdo_only), hal::CanStatus::kOk);
  rig.hw->configure();
  rig.hw->activate();
  hal::HardwareState st = rig.hw->make_state();
  const std::size_t n = rig.plan.joints.size();
  std::vector<double> tq(n, 0.0), pos(n, 0.0), vel(n, 0.0);
  const double pi = std::numbers::pi, inertia = 0.05, damping = 0.5;  // IntegratorPhysics of the Rig
  double worst = 0.0;
  for (int c = 0; c < 2000; ++c) {
    const double t = c * 1e-3;
    (void)rig.hw->sync();
    rig.step();
    ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk) << "cycle " << c;
    if (t > 0.5) worst = std::max(worst, std::abs(st.position_rad[0] - (0.3 + 0.2 * std::sin(pi * (t - 1e-3)))));
    pos[0] = 0.3 + 0.2 * std::sin(pi * t);
    tq[0] = inertia * -0.2 * pi * pi * std::sin(pi * t) + damping * 0.2 * pi * std::cos(pi * t);
    ASSERT_EQ(rig.hw->write(tq, pos, vel), hal::CycleStatus::kOk);
  }
  // Without the feed-forwards the loop lags kd/kp * max|q'| = 6.3 mrad (the test above).
  std::printf("CSP with torque and velocity feed-forward: worst position error %.3f mrad\n", 1e3 * worst);
  EXPECT_LT(worst, 0.0015);
  // On the wire: 8 bytes, the torque offset in per mille of the 40 N m rated torque.
  hal::CanFrame f, last;
  int frames = 0;
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
    last = f;
    ++frames;
  }
  EXPECT_GE(frames, 2000);
  ASSERT_EQ(last.len, 8);
  EXPECT_EQ(static_cast<std::int16_t>(last.data[6] | (last.data[7] << 8)), rig.hw->plan().joints[0].scaling.torque_permille(tq[0]));
}

// torque_feedforward: true where the plan's EDS has 0x60B2 but the drive on the bus cannot map
// it (another unit than the EDS describes): the boot stops at the RPDO mapping, naming the node,
// the object and what to do. (A plan whose EDS lacks 0x60B2 is refused at load:
// BusPlanModes.TorqueFeedForwardOnADriveWithoutTheTorqueOffsetIsRefusedSayingWhatToDo.)
TEST(Modes, TorqueFeedForwardOnADriveWithoutTheTorqueOffsetFailsTheBootSayingWhatToDo) {
  hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_classic.yaml");
  plan.joints[3].mode = cia::kModeCyclicSyncPosition;  // LKneeSag
  plan.joints[3].torque_feedforward = true;
  std::string t = hal::eds::generic_drive_text();
  ASSERT_NE(t.find("[60B2]"), std::string::npos);
  t.replace(t.find("[60B2]"), 6, "[60B3]");
  t.replace(t.find("=0x60B2\n"), 8, "=0x60B3\n");
  Rig rig(plan, {{3, parsed(t, "no_60b2.eds")}});
  EXPECT_EQ(rig.configure_error(),
            "bus 'leg_04' (vcan3) node 4 (joint LKneeSag): torque feed-forward 0x60B2 in RPDO1 (torque_feedforward: true): "
            "SDO write 0x1600:03 = 0x60B20010 aborted: 0x06040041 object cannot be mapped to the PDO; this drive cannot take "
            "the torque offset in a PDO although config/hal/eds/comand_cia402_drive.eds says it can: set torque_feedforward: "
            "false for the joint, or give it the EDS/DCF of the drive really fitted");
  // Without the feed-forward the same drive boots in CSP.
  plan.joints[3].torque_feedforward = false;
  Rig plain(plan, {{3, parsed(t, "no_60b2.eds")}});
  EXPECT_EQ(plain.configure_error(), "(no error)");
  EXPECT_EQ(plain.net->drive(3).mode(), cia::kModeCyclicSyncPosition);
}

TEST(Modes, SwitchingOnlyInADefinedStateAndCheckedAgainstTheEds) {
  hal::BusPlan plan = default_plan();
  plan.joints[0].mode = cia::kModeCyclicSyncPosition;
  const Eds cst_only = parsed(generic_with("DefaultValue=0x000003A0", "DefaultValue=0x00000200"), "cst_only.eds");
  plan.joints[7].eds = cst_only;  // the plan knows this drive has CST only
  Rig rig(plan, {{5, cst_only}});  // this one the plan believes generic
  rig.hw->configure();
  rig.hw->activate();
  try {
    rig.hw->set_joint_mode(0, cia::kModeCyclicSyncTorque);
    ADD_FAILURE() << "switched while active";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "bus 'legs_a' (vcan0) node 1 (joint LHipSag): mode CSP -> CST: only while the drives are not active (deactivate() first)");
  }
  // The drive refuses it too while Operation Enabled (0x08000022).
  co::SdoClient c(*rig.master_ends[0], 1, 50'000'000);
  ASSERT_EQ(c.start_download(cia::kModesOfOperation, 0, 10, 1, rig.t_ns), co::SdoClient::Status::kBusy);
  for (int i = 0; i < 20 && c.status() == co::SdoClient::Status::kBusy; ++i) {
    (void)rig.hw->sync();
    rig.step();
    hal::CanFrame f;
    while (rig.master_ends[0]->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) (void)c.on_frame(f);
    (void)c.poll(rig.t_ns);
  }
  EXPECT_EQ(c.status(), co::SdoClient::Status::kAborted);
  EXPECT_EQ(c.abort_code(), co::sdo_abort::kDeviceState);
  rig.hw->deactivate();

  // Defined state: CSP -> CST, RPDO1 remapped (4 bytes), the joint now obeys torque.
  rig.hw->set_joint_mode(0, cia::kModeCyclicSyncTorque);
  EXPECT_EQ(rig.hw->joint_mode(0), cia::kModeCyclicSyncTorque);
  EXPECT_EQ(rig.net->drive(0).mode(), cia::kModeCyclicSyncTorque);
  EXPECT_EQ(rig.hw->plan().joints[0].mode, cia::kModeCyclicSyncTorque);
  rig.hw->activate();
  hal::HardwareState st = rig.hw->make_state();
  std::vector<double> tq(plan.joints.size(), 0.0);
  tq[0] = 4.0;
  for (int c2 = 0; c2 < 100; ++c2) {
    (void)rig.hw->sync();
    rig.step();
    ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk);
    ASSERT_EQ(rig.hw->write(tq), hal::CycleStatus::kOk);
  }
  EXPECT_NEAR(rig.physics->applied()[0], 4.0, 0.04);  // 1 per mille of 40 N m
  EXPECT_GT(st.velocity_rad_s[0], 1.0);
  rig.hw->deactivate();

  // Refused before any SDO: the plan's EDS has no CSV; a non-cyclic mode; an unknown joint.
  try {
    rig.hw->set_joint_mode(7, cia::kModeCyclicSyncVelocity);
    ADD_FAILURE() << "CSV on a CST-only drive";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("node 8 (joint RHipLat): mode CST -> CSV: cst_only.eds does not allow it: supported drive modes "
                                         "0x6502 = 0x00000200 at cst_only.eds:"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("has no CSV (bit 8)"), std::string::npos) << e.what();
  }
  EXPECT_EQ(rig.hw->joint_mode(7), cia::kModeCyclicSyncTorque);
  EXPECT_THROW(rig.hw->set_joint_mode(1, cia::kModeHoming), std::runtime_error);
  EXPECT_THROW(rig.hw->set_joint_mode(99, cia::kModeCyclicSyncTorque), std::runtime_error);
  // Refused by the drive itself (its real EDS has no CSV): the mode stays, configure() again.
  try {
    rig.hw->set_joint_mode(5, cia::kModeCyclicSyncVelocity);
    ADD_FAILURE() << "the drive took CSV";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "bus 'legs_b' (vcan1) node 6 (joint LAnkSag): mode CST -> CSV failed, configure() again: bus 'legs_b' "
                           "(vcan1) node 6 (joint LAnkSag): SDO write 0x6060:00 = 0x9 aborted: 0x06090030 invalid value for parameter");
  }
  EXPECT_EQ(rig.hw->joint_mode(5), cia::kModeCyclicSyncTorque);
  EXPECT_THROW(rig.hw->activate(), std::runtime_error);  // not configured any more
  rig.hw->configure();
  // Back to CSP: holds where it stands when enabled without targets.
  rig.hw->set_joint_mode(0, cia::kModeCyclicSyncPosition);
  rig.hw->activate();
  const double q_enabled = rig.physics->positions()[0];
  for (int c3 = 0; c3 < 500; ++c3) {
    (void)rig.hw->sync();
    rig.step();
    ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk);
    ASSERT_EQ(rig.hw->write(std::vector<double>(plan.joints.size(), 0.0)), hal::CycleStatus::kOk);
  }
  EXPECT_NEAR(rig.physics->positions()[0], q_enabled, 0.01);
  EXPECT_NEAR(rig.physics->velocities()[0], 0.0, 0.01);
}

// ---- Offset calibration: positions read by SDO at a known pose, offsets file, plan key
TEST(Calibration, OffsetsFromAPoseMakeTheMasterReadThePose) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / ("comand_calib_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::filesystem::path src = comand::test::source_dir() / "config/hal/coman_sim.yaml";
  std::ifstream in(src);
  std::stringstream text;
  text << in.rdbuf();
  const hal::BusPlan plan = hal::parse_bus_plan(text.str(), (dir / "plan.yaml").string());
  // The drives as mounted: encoder zero at offset 0.05 * (j + 1) - 0.6 rad (the plan says 0); the
  // robot held in the calibration pose q_j = 0.02 * j.
  std::string pose_yaml = "joints:\n";
  std::vector<std::pair<std::size_t, double>> start_q;
  for (std::size_t j = 0; j < plan.joints.size(); ++j) {
    pose_yaml += "  " + plan.joints[j].name + ": " + std::to_string(0.02 * static_cast<double>(j)) + "\n";
    start_q.emplace_back(j, 0.02 * static_cast<double>(j));
  }
  auto mounted = [](hal::BusPlan& p) {
    for (std::size_t j = 0; j < p.joints.size(); ++j) p.joints[j].scaling.offset_rad = 0.05 * static_cast<double>(j + 1) - 0.6;
  };
  std::ofstream(dir / "pose.yaml") << pose_yaml;
  const std::map<std::string, double> pose = hal::load_pose(dir / "pose.yaml", plan);
  std::vector<hal::JointOffset> offsets;
  {
    Rig rig(plan, {}, start_q, mounted);
    rig.hw->configure();
    const std::vector<std::int32_t> counts = rig.hw->read_position_counts();
    ASSERT_EQ(counts.size(), plan.joints.size());
    offsets = hal::compute_offsets(plan, counts, pose);
    const double count_rad = plan.joints[0].scaling.rad_per_count();
    for (std::size_t j = 0; j < offsets.size(); ++j) {
      EXPECT_NEAR(offsets[j].offset_rad, 0.05 * static_cast<double>(j + 1) - 0.6, count_rad) << offsets[j].joint;
      EXPECT_EQ(offsets[j].previous_rad, 0.0);
    }
    rig.hw->activate();
    EXPECT_THROW((void)rig.hw->read_position_counts(), std::runtime_error);  // not while active
  }
  std::ofstream(dir / "offsets.yaml") << hal::format_offsets(offsets, "test pose");
  const hal::BusPlan calibrated = hal::parse_bus_plan(text.str() + "offsets_file: offsets.yaml\n", (dir / "plan.yaml").string());
  EXPECT_EQ(calibrated.offsets_file, dir / "offsets.yaml");
  Rig rig(calibrated, {}, start_q, mounted);
  rig.hw->configure();
  rig.hw->activate();
  hal::HardwareState st = rig.hw->make_state();
  for (int c = 0; c < 8; ++c) {  // every 250 Hz joint has reported
    (void)rig.hw->sync();
    rig.step();
    ASSERT_EQ(rig.hw->read(st), hal::CycleStatus::kOk);
    ASSERT_EQ(rig.hw->write(std::vector<double>(plan.joints.size(), 0.0)), hal::CycleStatus::kOk);
  }
  for (std::size_t j = 0; j < plan.joints.size(); ++j) {
    EXPECT_NEAR(st.position_rad[j], 0.02 * static_cast<double>(j), 2 * plan.joints[j].scaling.rad_per_count()) << plan.joints[j].name;
  }

  // Errors name the file and the key.
  std::ofstream(dir / "bad_pose.yaml") << "joints: {LHipSag: 0.1}\n";
  try {
    (void)hal::load_pose(dir / "bad_pose.yaml", plan);
    ADD_FAILURE() << "incomplete pose accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("bad_pose.yaml: key 'joints': the pose must give every joint; missing: LHipLat, LHipYaw"),
              std::string::npos)
        << e.what();
  }
  std::ofstream(dir / "bad_offsets.yaml") << "offsets: {LHipSag: 0.1, Tail: 0.2}\n";
  try {
    (void)hal::parse_bus_plan(text.str() + "offsets_file: bad_offsets.yaml\n", (dir / "plan.yaml").string());
    ADD_FAILURE() << "unknown joint accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("plan.yaml: key 'offsets_file' = 'bad_offsets.yaml': "), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad_offsets.yaml: key 'offsets.Tail': not a joint of the bus plan"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)hal::parse_bus_plan(text.str() + "offsets_file: none.yaml\n", (dir / "plan.yaml").string()), std::runtime_error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace comand
