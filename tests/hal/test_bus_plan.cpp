// Tests hal/bus_plan.*: the default COMAN plan, validation errors, phase planning and bus loads.
#include "hal/bus_plan.hpp"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <set>
#include <sstream>
#include <unistd.h>

#include "hal/can_frame.hpp"
#include "hal/protocol.hpp"
#include "tests/support/paths.hpp"

namespace comand::hal {
namespace {

const std::filesystem::path kPlan = comand::test::source_dir() / "config/hal/coman_sim.yaml";

TEST(BusPlan, DefaultComanPlanCoversEveryJointOfTheRobotOnce) {
  const BusPlan plan = load_bus_plan(kPlan);
  const YAML::Node robot = YAML::LoadFile((comand::test::source_dir() / "config/robots/coman/robot.yaml").string());
  std::set<std::string> expected;
  for (const char* side : {"left", "right"}) {
    for (const auto& j : robot["legs"][side]) expected.insert(j.as<std::string>());
  }
  for (const auto& j : robot["upper_body"]) expected.insert(j.as<std::string>());
  ASSERT_EQ(expected.size(), 23U);
  std::set<std::string> planned;
  for (const JointConfig& j : plan.joints) planned.insert(j.name);
  EXPECT_EQ(planned, expected);
  EXPECT_TRUE(plan.imu.present);
  EXPECT_EQ(plan.buses.size(), 5U);
  for (const BusConfig& b : plan.buses) EXPECT_TRUE(b.fd()) << b.name;
}

TEST(BusPlan, DefaultPlanStaysBelowSeventyPercentAndLegsRunAtOneKilohertz) {
  const BusPlan plan = load_bus_plan(kPlan);
  const std::vector<BusLoad> loads = compute_bus_loads(plan);
  ASSERT_EQ(loads.size(), plan.buses.size());
  for (const BusLoad& l : loads) {
    EXPECT_LT(l.peak, kBusLoadWarn) << l.bus;
    EXPECT_GT(l.peak, 0.2) << l.bus;  // not trivially empty
    EXPECT_LE(l.average, l.peak + 1e-12) << l.bus;
  }
  EXPECT_TRUE(check_bus_loads(loads, plan).empty());
  const YAML::Node robot = YAML::LoadFile((comand::test::source_dir() / "config/robots/coman/robot.yaml").string());
  std::set<std::string> legs;
  for (const char* side : {"left", "right"}) {
    for (const auto& j : robot["legs"][side]) legs.insert(j.as<std::string>());
  }
  for (const JointConfig& j : plan.joints) {
    if (legs.count(j.name) != 0) {
      EXPECT_EQ(j.rate_divider, 1) << j.name;
    }
  }
  std::printf("%s", format_bus_loads(loads, plan).c_str());
}

// The robot's default (config/comand/robot.yaml names it): classic CAN, every bus below the 70 %
// warning with the legs and the IMU at 1 kHz and the upper body at 250 Hz; the hand computation of
// docs/hal.md "Classic-CAN budget": a 1 kHz drive alone 65 + 325 + 135 = 525 bit times, four
// 250 Hz drives in four slots the same, the IMU alone 65 + 365 + 135 = 565.
TEST(BusPlan, ClassicDefaultPlanFitsBelowSeventyPercentAtTheFdPlansRates) {
  const std::filesystem::path classic = comand::test::source_dir() / "config/hal/coman_classic.yaml";
  {
    std::ifstream robot_cfg(comand::test::source_dir() / "config/comand/robot.yaml");
    const std::string text{std::istreambuf_iterator<char>(robot_cfg), std::istreambuf_iterator<char>()};
    EXPECT_NE(text.find("\nbus_plan: ../hal/coman_classic.yaml\n"), std::string::npos) << "robot.yaml's default plan";
  }
  const BusPlan plan = load_bus_plan(classic);
  const BusPlan fd = load_bus_plan(kPlan);
  ASSERT_EQ(plan.joints.size(), fd.joints.size());
  for (const BusConfig& b : plan.buses) {
    EXPECT_FALSE(b.fd()) << b.name;
    EXPECT_EQ(b.bitrate, 1000000) << b.name;
  }
  // The same rate and SYNC slot per joint as on the FD plan: the controller sees the same timing
  // (measurement age, torque update cycle) on either plan (sync_phase in coman_classic.yaml).
  for (std::size_t j = 0; j < plan.joints.size(); ++j) {
    EXPECT_EQ(plan.joints[j].name, fd.joints[j].name);
    EXPECT_EQ(plan.joints[j].rate_divider, fd.joints[j].rate_divider) << plan.joints[j].name;
    EXPECT_EQ(plan.joints[j].phase, fd.joints[j].phase) << plan.joints[j].name;
  }
  EXPECT_EQ(plan.imu.rate_divider, 1);
  const std::vector<BusLoad> loads = compute_bus_loads(plan);
  EXPECT_TRUE(check_bus_loads(loads, plan).empty());
  double worst = 0;
  for (const BusLoad& l : loads) {
    const bool imu_bus = plan.imu.present && plan.buses[static_cast<std::size_t>(plan.imu.bus)].name == l.bus;
    EXPECT_NEAR(l.peak, imu_bus ? 0.565 : 0.525, 1e-9) << l.bus;
    worst = std::max(worst, l.peak);
  }
  EXPECT_LT(worst, kBusLoadWarn);
  EXPECT_EQ(plan.buses.size(), 16U);
  // Two 1 kHz drives on one classic bus are 85 %: above the warning, hence one per bus.
  BusPlan two = plan;
  two.joints[1].bus = two.joints[0].bus;
  plan_phases(two);
  const std::vector<BusLoad> l2 = compute_bus_loads(two);
  EXPECT_NEAR(l2[static_cast<std::size_t>(two.joints[0].bus)].peak, 0.850, 1e-9);
  EXPECT_EQ(check_bus_loads(l2, two).size(), 1U);
  std::printf("%s", format_bus_loads(loads, plan).c_str());
}

// One leg bus, computed by hand: SYNC (classic, 1 byte) 65 bits; per drive an FD+BRS TPDO of 12
// bytes (34 nominal + 154 data bits) and RPDO of 4 bytes (34 + 74); one 8-byte classic frame
// reserve (135 bits).
TEST(BusPlan, LegBusLoadMatchesTheHandComputation) {
  const BusPlan plan = load_bus_plan(kPlan);
  const std::vector<BusLoad> loads = compute_bus_loads(plan);
  const double per_drive_us = (34 + 154 / 5.0) + (34 + 74 / 5.0);
  const double expected_us = 65 + 3 * per_drive_us + 135;
  EXPECT_NEAR(loads[0].peak, expected_us / 1000.0, 1e-9);
  EXPECT_NEAR(expected_us, 540.8, 1e-9);
}

std::string plan_yaml(const std::string& buses, const std::string& joints, const std::string& extra = "") {
  return "cycle_rate_hz: 1000\n" + extra + "buses:\n" + buses + "joints:\n" + joints;
}
std::string joint(const std::string& name, int node, const std::string& bus = "b0", int div = 1) {
  return "  - {name: " + name + ", bus: " + bus + ", node: " + std::to_string(node) +
         ", gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 40, rate_divider: " +
         std::to_string(div) + "}\n";
}
const std::string kClassic = "  - {name: b0, interface: vcan0, bitrate: 1000000}\n";

TEST(BusPlan, ClassicBusWarnsAboveSeventyAndRefusesAboveHundredPercent) {
  // Classic: per drive 2 TPDOs of 6 bytes (115 bits each) and an RPDO of 4 (95): 325 us.
  std::string two, three;
  for (int i = 1; i <= 2; ++i) two += joint("j" + std::to_string(i), i);
  for (int i = 1; i <= 3; ++i) three += joint("j" + std::to_string(i), i);
  const BusPlan p2 = parse_bus_plan(plan_yaml(kClassic, two), "two.yaml");
  const auto l2 = compute_bus_loads(p2);
  EXPECT_NEAR(l2[0].peak, (65 + 2 * 325 + 135) / 1000.0, 1e-9);  // 85 %
  const auto w = check_bus_loads(l2, p2);
  ASSERT_EQ(w.size(), 1U);
  EXPECT_NE(w[0].find("b0"), std::string::npos);
  const BusPlan p3 = parse_bus_plan(plan_yaml(kClassic, three), "three.yaml");
  try {
    (void)check_bus_loads(compute_bus_loads(p3), p3);
    FAIL() << "a plan above 100 % must be refused";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("three.yaml"), std::string::npos) << msg;
    EXPECT_NE(msg.find("'b0'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("117.5 %"), std::string::npos) << msg;
  }
}

// sync_phase fixes a node's slot; the HAL places the other divided nodes around the fixed ones.
TEST(BusPlan, SyncPhaseFixesTheSlotAndTheOthersAreSpreadAroundIt) {
  auto with_phase = [](const std::string& j, int phase) {
    return j.substr(0, j.size() - 2) + ", sync_phase: " + std::to_string(phase) + "}\n";
  };
  std::string js = with_phase(joint("j1", 1, "b0", 4), 2) + with_phase(joint("j2", 2, "b0", 4), 0);
  for (int i = 3; i <= 4; ++i) js += joint(std::string("j").append(std::to_string(i)), i, "b0", 4);
  const BusPlan p = parse_bus_plan(plan_yaml(kClassic, js), "x.yaml");
  EXPECT_EQ(p.joints[0].phase, 2);
  EXPECT_EQ(p.joints[1].phase, 0);
  EXPECT_EQ(p.joints[2].phase, 1);  // the free slots 1 and 3
  EXPECT_EQ(p.joints[3].phase, 3);
  EXPECT_NEAR(compute_bus_loads(p)[0].peak, (65 + 325 + 135) / 1000.0, 1e-9);
  // Two fixed in one slot: that slot carries both (85 %), the warning names the bus.
  const std::string stacked = with_phase(joint("j1", 1, "b0", 4), 1) + with_phase(joint("j2", 2, "b0", 4), 1);
  const BusPlan s = parse_bus_plan(plan_yaml(kClassic, stacked), "x.yaml");
  const auto ls = compute_bus_loads(s);
  EXPECT_NEAR(ls[0].peak, (65 + 2 * 325 + 135) / 1000.0, 1e-9);
  EXPECT_EQ(ls[0].worst_cycle, 1);
  EXPECT_EQ(check_bus_loads(ls, s).size(), 1U);
  // A slot the rate divider does not have, or a full-rate node's phase other than 0.
  auto error = [](const std::string& joints) {
    try {
      (void)parse_bus_plan(plan_yaml(kClassic, joints), "bad.yaml");
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string msg = error(with_phase(joint("j1", 1, "b0", 4), 4));
  EXPECT_NE(msg.find("bad.yaml: key 'joints[0].sync_phase' = '4': expected a SYNC slot 0..3 (the node's rate_divider is 4)"),
            std::string::npos) << msg;
  msg = error(with_phase(joint("j1", 1, "b0", 1), 1));
  EXPECT_NE(msg.find("key 'joints[0].sync_phase' = '1': expected a SYNC slot 0..0"), std::string::npos) << msg;
  msg = error(with_phase(joint("j1", 1, "b0", 4), -1));
  EXPECT_NE(msg.find("key 'joints[0].sync_phase' = '-1'"), std::string::npos) << msg;
}

TEST(BusPlan, PhasesSpreadDividedNodesOverSyncSlots) {
  std::string js;
  for (int i = 1; i <= 4; ++i) js += joint(std::string("j").append(std::to_string(i)), i, "b0", 4);  // not "j" + ...: GCC 12 -Wrestrict false positive
  const BusPlan p = parse_bus_plan(plan_yaml(kClassic, js), "x.yaml");
  std::set<int> phases;
  for (const JointConfig& j : p.joints) phases.insert(j.phase);
  EXPECT_EQ(phases, (std::set<int>{0, 1, 2, 3}));
  const auto l = compute_bus_loads(p);
  EXPECT_NEAR(l[0].peak, (65 + 325 + 135) / 1000.0, 1e-9);  // one drive per slot
  EXPECT_NEAR(l[0].average, (65 + 325 + 4 * 65 / 100.0) / 1000.0, 1e-9);
}

void expect_error(const std::string& yaml, const std::string& key, const std::string& what) {
  try {
    (void)parse_bus_plan(yaml, "bad.yaml");
    FAIL() << "expected an error for " << key;
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("bad.yaml"), std::string::npos) << msg;
    EXPECT_NE(msg.find(key), std::string::npos) << msg;
    EXPECT_NE(msg.find(what), std::string::npos) << msg;
  }
}

TEST(BusPlan, ErrorsNameFileKeyValueAndExpectation) {
  expect_error(plan_yaml(kClassic, joint("a", 1), "master_heartbeat_ms: 10\nmaster_heartbeat_timeout_ms: 10\n"),
               "master_heartbeat_timeout_ms", "more than master_heartbeat_ms");
  expect_error(plan_yaml(kClassic, joint("a", 1) + joint("b", 1)), "joints[1].node", "not used by another node");
  expect_error(plan_yaml(kClassic, joint("a", 1, "nope")), "joints[0].bus", "'nope'");
  expect_error(plan_yaml(kClassic, joint("a", 128)), "joints[0].node", "[1, 127]");
  expect_error(plan_yaml(kClassic, joint("a", 1, "b0", 7)), "joints[0].rate_divider", "divisor of the SYNC counter");
  expect_error(plan_yaml(kClassic, joint("a", 1) + joint("a", 2)), "joints[1].name", "unique");
  expect_error(plan_yaml("  - {name: b0, interface: vcan0, bitrate: 2000000}\n", joint("a", 1)), "buses[0].bitrate", "'2000000'");
  expect_error(plan_yaml("  - {name: b0, interface: vcan0, bitrate: 1000000, data_bitrate: 500000}\n", joint("a", 1)),
               "buses[0].data_bitrate", "classic");
  expect_error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, direction: 1, rated_torque_nm: 4}\n"),
               "joints[0].encoder_counts_per_rev", "missing");
  expect_error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: x, encoder_counts_per_rev: 1, direction: 1, rated_torque_nm: 4}\n"),
               "joints[0].gear_ratio", "'x'");
  expect_error(plan_yaml(kClassic, joint("a", 1), "heartbeat_producer_ms: 300\n"), "heartbeat_timeout_ms", "more than");
  expect_error("buses: [", "YAML", "syntax");
  EXPECT_THROW((void)load_bus_plan("/nonexistent/plan.yaml"), std::runtime_error);
}

}  // namespace
}  // namespace comand::hal

namespace comand::hal {
namespace {

// A plan naming EDS files next to it (written into a temporary folder).
struct EdsPlanDir {
  std::filesystem::path dir = std::filesystem::temp_directory_path() / ("comand_plan_eds_" + std::to_string(::getpid()));
  EdsPlanDir() { std::filesystem::create_directories(dir); }
  ~EdsPlanDir() { std::filesystem::remove_all(dir); }
  void write(const std::string& name, const std::string& text) const { std::ofstream(dir / name) << text; }
  std::string error(const std::string& yaml) const {
    try {
      (void)parse_bus_plan(yaml, (dir / "plan.yaml").string());
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "(no error)";
  }
};

std::string eds_joint(const std::string& name, int node, const std::string& eds) {
  return "  - {name: " + name + ", bus: b0, node: " + std::to_string(node) +
         ", gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 40, eds: " + eds + "}\n";
}

TEST(BusPlanEds, EveryNodeHasADescriptionDefaultTheGenericOnes) {
  const BusPlan plan = load_bus_plan(kPlan);
  for (const JointConfig& j : plan.joints) EXPECT_EQ(j.eds, eds::generic_drive()) << j.name;
  EXPECT_EQ(plan.imu.eds, eds::generic_imu());
  EXPECT_EQ(plan.joints[0].sdo_retries, 2);
  EXPECT_EQ(plan.joints[0].sdo_timeout_ms, plan.sdo_timeout_ms);
}

TEST(BusPlanEds, AnEdsThatFitsIsLoadedOnceAndSharedAndPerNodeSdoSettingsApply) {
  const EdsPlanDir d;
  std::ifstream in(comand::test::source_dir() / "tests/data/eds/acme_sv2.eds");
  std::stringstream ss;
  ss << in.rdbuf();
  d.write("acme.eds", ss.str());
  const std::string yaml = plan_yaml(kClassic, eds_joint("a", 1, "acme.eds") + eds_joint("b", 2, "acme.eds") +
                                                   "  - {name: c, bus: b0, node: 3, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                   "direction: 1, rated_torque_nm: 40, sdo_timeout_ms: 200, sdo_retries: 5}\n",
                                     "sdo_retries: 1\n");
  const BusPlan p = parse_bus_plan(yaml, (d.dir / "plan.yaml").string());
  EXPECT_EQ(p.joints[0].eds, p.joints[1].eds);
  EXPECT_EQ(p.joints[0].eds->vendor_id(), 0x4A3U);
  EXPECT_EQ(p.joints[0].sdo_retries, 1);
  EXPECT_EQ(p.joints[2].sdo_timeout_ms, 200);
  EXPECT_EQ(p.joints[2].sdo_retries, 5);
  // Scaling from the EDS where the config leaves it out: 0x6091 gear 1:1, 0x608F 65536 counts per
  // motor revolution, 0x6076 318 mN m.
  const std::string from_eds = plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, direction: -1, eds: acme.eds}\n");
  const BusPlan q = parse_bus_plan(from_eds, (d.dir / "plan.yaml").string());
  EXPECT_DOUBLE_EQ(q.joints[0].scaling.gear_ratio, 1.0);
  EXPECT_DOUBLE_EQ(q.joints[0].scaling.counts_per_rev, 65536.0);
  EXPECT_DOUBLE_EQ(q.joints[0].scaling.rated_torque_nm, 0.318);
  EXPECT_EQ(q.joints[0].scaling.direction, -1);
  // The generic EDS gives none of them: still required.
  expect_error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, direction: 1, rated_torque_nm: 4}\n"),
               "joints[0].encoder_counts_per_rev", "missing");
  expect_error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4, direction: 1}\n"),
               "joints[0].rated_torque_nm", "missing");
}

TEST(BusPlanEds, AnEdsThatDoesNotFitIsRefusedOffline) {
  const EdsPlanDir d;
  std::string t = eds::generic_drive_text();
  // Velocity not PDO-mappable, and a device type of profile 401.
  const std::string vel = "[606C]\nParameterName=Velocity actual value\nObjectType=0x7\nDataType=0x0004\nAccessType=ro\nDefaultValue=0\nPDOMapping=1";
  t.replace(t.find(vel), vel.size(), vel.substr(0, vel.size() - 1) + "0");
  t.replace(t.find("DefaultValue=0x00020192"), 23, "DefaultValue=0x00000191");
  d.write("bad.eds", t);
  const std::string err = d.error(plan_yaml(kClassic, eds_joint("knee", 4, "bad.eds")));
  const std::string file = (d.dir / "bad.eds").string();
  EXPECT_NE(err.find((d.dir / "plan.yaml").string() + ": joints[0] knee (drive, bus 'b0' node 4): " + file + " does not fit the plan: "),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("device type 0x1000 = 0x00000191 at " + file + ":"), std::string::npos) << err;
  EXPECT_NE(err.find("is profile 401, a drive needs profile 402 (CiA 402)"), std::string::npos) << err;
  EXPECT_NE(err.find("object 0x606C:00 'Velocity actual value' is not PDO-mappable (PDOMapping=0 at " + file + ":"), std::string::npos) << err;
  EXPECT_NE(err.find("[606C]), needed in TPDO2"), std::string::npos) << err;

  // An IMU EDS where a drive is planned: no CiA 402 objects, no RPDO.
  d.write("imu.eds", eds::generic_imu_text());
  const std::string imu = d.error(plan_yaml(kClassic, eds_joint("knee", 4, "imu.eds")));
  EXPECT_NE(imu.find("offers 0 RPDOs, the plan needs 1"), std::string::npos) << imu;
  EXPECT_NE(imu.find("object 0x6041:00 is missing (mapped into TPDO1)"), std::string::npos) << imu;
  EXPECT_NE(imu.find("object 0x6060:00 is missing (mode of operation, written at boot)"), std::string::npos) << imu;

  // Missing file and a syntax error name the plan key and the EDS line.
  EXPECT_EQ(d.error(plan_yaml(kClassic, eds_joint("knee", 4, "nope.eds"))),
            (d.dir / "plan.yaml").string() + ": key 'joints[0].eds' = 'nope.eds': " + (d.dir / "nope.eds").string() +
                ": cannot open EDS/DCF file");
  d.write("syntax.eds", "[DeviceInfo]\nVendorName=x\n[1000\n");
  EXPECT_EQ(d.error(plan_yaml(kClassic, eds_joint("knee", 4, "syntax.eds"))),
            (d.dir / "plan.yaml").string() + ": key 'joints[0].eds' = 'syntax.eds': " + (d.dir / "syntax.eds").string() +
                ":3: malformed section header '[1000': expected [name]");
}

}  // namespace
}  // namespace comand::hal

namespace comand::hal {
namespace {

TEST(BusPlanEds, HomingNeedsADriveThatCanHome) {
  const std::string ok = plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                             "direction: 1, rated_torque_nm: 40, homing: {method: 37, offset_counts: -50}}\n");
  const BusPlan p = parse_bus_plan(ok, "homing.yaml");
  EXPECT_EQ(p.joints[0].homing_method, 37);
  EXPECT_EQ(p.joints[0].home_offset_counts, -50);
  EXPECT_EQ(p.joints[0].homing_timeout_ms, 5000);
  expect_error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                   "direction: 1, rated_torque_nm: 40, homing: {method: 0}}\n"),
               "joints[0].homing.method", "a CiA 402 homing method");
  // The values CiA 402-2 reserves are refused, saying so; vendor (negative) methods pass.
  for (const int reserved : {15, 16, 31, 32, 36, 38, 127}) {
    std::string msg;
    try {
      (void)parse_bus_plan(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                               "direction: 1, rated_torque_nm: 40, homing: {method: " + std::to_string(reserved) + "}}\n"),
                           "homing.yaml");
    } catch (const std::runtime_error& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find("homing.yaml: key 'joints[0].homing.method' = '" + std::to_string(reserved) +
                       "': expected a CiA 402 homing method: " + std::to_string(reserved) +
                       " is reserved by CiA 402-2 (defined: 1..14, 17..30, 33..35, 37; negative: the vendor's)"),
              std::string::npos) << msg;
  }
  for (const int defined : {1, 14, 17, 30, 33, 35, 37, -3}) {
    EXPECT_EQ(parse_bus_plan(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                 "direction: 1, rated_torque_nm: 40, homing: {method: " + std::to_string(defined) + "}}\n"),
                             "homing.yaml").joints[0].homing_method, defined);
  }
  const EdsPlanDir d;
  std::string t = eds::generic_drive_text();
  t.replace(t.find("DefaultValue=0x000003A0"), 23, "DefaultValue=0x00000200");
  d.write("cst_only.eds", t);
  const std::string err = d.error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                      "direction: 1, rated_torque_nm: 40, eds: cst_only.eds, homing: {method: 37}}\n"));
  EXPECT_NE(err.find("key 'joints[0].homing.method' = '37': expected a drive with homing mode (0x6502 bit 5;"), std::string::npos) << err;
  // Speeds and acceleration of a homing that moves (0x6099:01/:02, 0x609A); 0 = the drive's own.
  const BusPlan m = parse_bus_plan(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                       "direction: 1, rated_torque_nm: 40, homing: {method: 1, speed_switch_rad_s: 0.5, "
                                                       "speed_zero_rad_s: 0.05, acceleration_rad_s2: 2}}\n"),
                                   "homing.yaml");
  EXPECT_EQ(m.joints[0].homing_speed_switch_rad_s, 0.5);
  EXPECT_EQ(m.joints[0].homing_speed_zero_rad_s, 0.05);
  EXPECT_EQ(m.joints[0].homing_acceleration_rad_s2, 2.0);
  EXPECT_EQ(p.joints[0].homing_speed_switch_rad_s, 0.0);
  std::string u = eds::generic_drive_text();
  u.replace(u.find("[609A]"), 6, "[609B]");
  u.replace(u.find("=0x609A\n"), 8, "=0x609B\n");
  d.write("no_609a.eds", u);
  EXPECT_EQ(d.error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, "
                                        "rated_torque_nm: 40, eds: no_609a.eds, homing: {method: 1, acceleration_rad_s2: 2}}\n")),
            (d.dir / "plan.yaml").string() + ": key 'joints[0].homing.acceleration_rad_s2' = '2': expected a drive whose EDS has a "
            "writable 0x609A:00 (" + (d.dir / "no_609a.eds").string() + " has none), or no acceleration_rad_s2 (the drive's own value)");
  EXPECT_EQ(d.error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, "
                                        "rated_torque_nm: 40, eds: no_609a.eds, homing: {method: 1}}\n")),
            "(no error)");
}

TEST(BusPlanModes, ModePerJointSetsTheRpdoAndTheLoad) {
  auto with_mode = [](const std::string& name, int node, const std::string& mode) {
    return "  - {name: " + name + ", bus: b0, node: " + std::to_string(node) +
           ", gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 40, mode: " + mode + "}\n";
  };
  const BusPlan p = parse_bus_plan(plan_yaml(kClassic, with_mode("a", 1, "csp") + with_mode("b", 2, "csv")), "modes.yaml");
  EXPECT_EQ(p.joints[0].mode, cia402::kModeCyclicSyncPosition);
  EXPECT_EQ(p.joints[1].mode, cia402::kModeCyclicSyncVelocity);
  EXPECT_EQ(parse_bus_plan(plan_yaml(kClassic, joint("c", 3)), "cst.yaml").joints[0].mode, cia402::kModeCyclicSyncTorque);
  // RPDO1 = controlword + 32-bit target (6 bytes, 115 bits) instead of + 16-bit torque (95 bits).
  const protocol::PdoSet csp = protocol::drive_pdos(false, cia402::kModeCyclicSyncPosition);
  EXPECT_EQ(csp.rpdo.byte_size(), 6);
  EXPECT_EQ(csp.rpdo.entries[1].encode(), 0x607A0020U);
  EXPECT_EQ(protocol::drive_pdos(true, cia402::kModeCyclicSyncVelocity).rpdo.entries[1].encode(), 0x60FF0020U);
  EXPECT_EQ(protocol::drive_pdos(false).rpdo.entries[1].encode(), 0x60710010U);
  const auto loads = compute_bus_loads(p);
  EXPECT_NEAR(loads[0].peak, (65 + 2 * (115 + 115 + 115) + 135) / 1000.0, 1e-9);  // 89 %, was 85 % in CST
  expect_error(plan_yaml(kClassic, with_mode("a", 1, "pp")), "joints[0].mode", "cst (cyclic synchronous torque), csv (velocity) or csp (position)");
  // torque_feedforward: the torque offset 0x60B2 in RPDO1 (8 bytes, 135 bits) of a CSP/CSV joint.
  auto with_ff = [](const std::string& mode, const std::string& ff) {
    return "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 40, mode: " +
           mode + ", torque_feedforward: " + ff + "}\n";
  };
  const BusPlan f = parse_bus_plan(plan_yaml(kClassic, with_ff("csv", "true")), "ff.yaml");
  EXPECT_TRUE(f.joints[0].torque_feedforward);
  EXPECT_NEAR(compute_bus_loads(f)[0].peak, (65 + 115 + 115 + 135 + 135) / 1000.0, 1e-9);
  EXPECT_FALSE(parse_bus_plan(plan_yaml(kClassic, with_ff("csp", "false")), "ff.yaml").joints[0].torque_feedforward);
  expect_error(plan_yaml(kClassic, with_ff("cst", "true")), "joints[0].torque_feedforward",
               "false for a CST joint (the torque is its target already; it is for mode csp or csv)");
  expect_error(plan_yaml(kClassic, with_ff("csp", "maybe")), "joints[0].torque_feedforward", "true or false");
}

// torque_feedforward on a drive whose EDS lacks the torque offset 0x60B2 (or cannot map it): the
// plan is refused at load (before boot) naming the joint, bus, node, EDS, the object and what to do.
TEST(BusPlanModes, TorqueFeedForwardOnADriveWithoutTheTorqueOffsetIsRefusedSayingWhatToDo) {
  const EdsPlanDir d;
  std::string t = eds::generic_drive_text();
  ASSERT_NE(t.find("[60B2]"), std::string::npos);
  t.replace(t.find("[60B2]"), 6, "[60B3]");  // a vendor object instead
  ASSERT_NE(t.find("=0x60B2\n"), std::string::npos);
  t.replace(t.find("=0x60B2\n"), 8, "=0x60B3\n");
  d.write("no_60b2.eds", t);
  std::string u = eds::generic_drive_text();
  const std::string key = "[60B2]\nParameterName=Torque offset\nObjectType=0x7\nDataType=0x0003\nAccessType=rw\nDefaultValue=0\nPDOMapping=1";
  ASSERT_NE(u.find(key), std::string::npos);
  u.replace(u.find(key), key.size(), key.substr(0, key.size() - 1) + "0");
  d.write("60b2_not_mappable.eds", u);
  auto joint_with = [](const std::string& eds, const std::string& mode) {
    return "  - {name: knee, bus: b0, node: 4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 40, "
           "eds: " + eds + ", mode: " + mode + ", torque_feedforward: true}\n";
  };
  const std::string src = (d.dir / "plan.yaml").string();
  const std::string eds1 = (d.dir / "no_60b2.eds").string();
  EXPECT_EQ(d.error(plan_yaml(kClassic, joint_with("no_60b2.eds", "csp"))),
            src + ": key 'joints[0].torque_feedforward' = 'true': expected false for joint knee (bus 'b0' node 4): its description " +
                eds1 + " has no torque offset 0x60B2:00, RPDO1 cannot carry the feed-forward; set torque_feedforward: false (the CSP "
                "loop of the drive then builds the whole torque) or give the joint the EDS/DCF of a drive with an RPDO-mappable, "
                "writable INTEGER16 0x60B2");
  const std::string e2 = d.error(plan_yaml(kClassic, joint_with("60b2_not_mappable.eds", "csv")));
  EXPECT_EQ(e2.rfind(src + ": key 'joints[0].torque_feedforward' = 'true': expected false for joint knee (bus 'b0' node 4): its "
                     "description " + (d.dir / "60b2_not_mappable.eds").string() +
                         " has the torque offset 0x60B2:00 not PDO-mappable (PDOMapping=0 at " +
                         (d.dir / "60b2_not_mappable.eds").string() + ":", 0), 0U) << e2;
  EXPECT_NE(e2.find("set torque_feedforward: false (the CSV loop of the drive then builds the whole torque)"), std::string::npos) << e2;
  // The same drives without the feed-forward are fine.
  EXPECT_EQ(d.error(plan_yaml(kClassic, "  - {name: knee, bus: b0, node: 4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, "
                                        "rated_torque_nm: 40, eds: no_60b2.eds, mode: csp}\n")),
            "(no error)");
}

TEST(BusPlanModes, ADriveWithoutTheModeOrItsTargetObjectIsRefused) {
  const EdsPlanDir d;
  std::string t = eds::generic_drive_text();
  t.replace(t.find("DefaultValue=0x000003A0"), 23, "DefaultValue=0x00000220");  // CST and homing only
  d.write("cst_only.eds", t);
  const std::string err = d.error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                      "direction: 1, rated_torque_nm: 40, eds: cst_only.eds, mode: csp}\n"));
  EXPECT_NE(err.find("supported drive modes 0x6502 = 0x00000220 at " + (d.dir / "cst_only.eds").string() + ":"), std::string::npos) << err;
  EXPECT_NE(err.find("has no CSP (bit 7), the plan's mode for this drive"), std::string::npos) << err;
  std::string u = eds::generic_drive_text();
  const std::string tv = "[60FF]\nParameterName=Target velocity\nObjectType=0x7\nDataType=0x0004\nAccessType=rw\nDefaultValue=0\nPDOMapping=1";
  ASSERT_NE(u.find(tv), std::string::npos);
  u.replace(u.find(tv), tv.size(), tv.substr(0, tv.size() - 1) + "0");
  d.write("no_csv_pdo.eds", u);
  const std::string e2 = d.error(plan_yaml(kClassic, "  - {name: a, bus: b0, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, "
                                                     "direction: 1, rated_torque_nm: 40, eds: no_csv_pdo.eds, mode: csv}\n"));
  EXPECT_NE(e2.find("object 0x60FF:00 'Target velocity' is not PDO-mappable"), std::string::npos) << e2;
  EXPECT_NE(e2.find("needed in RPDO1"), std::string::npos) << e2;
}

}  // namespace
}  // namespace comand::hal
