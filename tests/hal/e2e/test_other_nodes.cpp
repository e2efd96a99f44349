// Nodes of role "other" (bus plan key nodes, issue 16): a CiA 401 I/O module described by an EDS
// the HAL did not write (tests/data/eds/io_module_401.eds) is booted like a drive (identity,
// device type by its profile, TPDO mapping by SDO and read back, heartbeat), monitored (heartbeat,
// TPDO deadlines, EMCY -> fault condition) and its mapped TPDO data is published in
// HardwareState::nodes. Master and emulation on in-process buses, lockstep.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/eds.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/drive_rig.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

using Eds = std::shared_ptr<const hal::eds::DeviceDescription>;

std::string plan_source() { return (comand::test::source_dir() / "tests/data/eds/other_nodes_plan.yaml").string(); }

// One classic bus with a drive (node 1) and the I/O module (node 5); `node` replaces the module's entry.
std::string plan_yaml(const std::string& node = "") {
  return std::string(R"(
cycle_rate_hz: 1000
heartbeat_producer_ms: 100
heartbeat_timeout_ms: 250
rpdo_timeout_ms: 20
buses:
  - {name: io, interface: vcan0, bitrate: 1000000}
joints:
  - {name: J1, bus: io, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, rated_torque_nm: 10}
nodes:
)") + (node.empty() ? R"(  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,
     tpdos: [["0x6000:01", "0x6000:02", "0x6401:01", "0x6401:02"], ["0x2000:00"]]}
)"
                      : node);
}

hal::BusPlan plan(const std::string& node = "") { return hal::parse_bus_plan(plan_yaml(node), plan_source()); }

std::string plan_error(const std::string& node) {
  try {
    (void)plan(node);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

Eds module_eds_with(const std::string& from, const std::string& to) {
  const std::filesystem::path f = comand::test::source_dir() / "tests/data/eds/io_module_401.eds";
  std::ifstream in(f);
  std::stringstream ss;
  ss << in.rdbuf();
  std::string t = ss.str();
  const std::size_t p = t.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) t.replace(p, from.size(), to);
  return std::make_shared<const hal::eds::DeviceDescription>(hal::eds::parse(t, "emulated_io.eds"));
}

// Master and emulation on in-process buses, lockstep clock (tests/support/drive_rig.hpp).
struct Rig : test::DriveRig {
  // emulated: the module's EDS as it really is (default: the plan's).
  explicit Rig(hal::BusPlan p, Eds emulated = nullptr)
      : DriveRig(std::move(p), options(std::move(emulated))) {}
  static Options options(Eds emulated) {
    Options o;
    o.edit_sim = [emulated](hal::BusPlan& sim_plan) {
      if (emulated) sim_plan.nodes[0].eds = emulated;
    };
    return o;
  }
  // A listener on bus 0 that sees only the master's RPDO to the module (COB-ID 0x200 + 5), then
  // the master configured and activated.
  std::unique_ptr<hal::InprocEndpoint> listen_rpdo_and_activate() {
    std::unique_ptr<hal::InprocEndpoint> wire = buses[0]->open({.fd = false, .rx_capacity = 4096});
    const hal::CanFilter rpdo_only[] = {{0x205, 0x7FF, false}};
    EXPECT_EQ(wire->set_filters(rpdo_only), hal::CanStatus::kOk);
    hw->configure();
    hw->activate();
    return wire;
  }
};

std::uint32_t float_bits(float f) {
  std::uint32_t u = 0;
  std::memcpy(&u, &f, sizeof(u));
  return u;
}

TEST(OtherNode, PlanReadsRoleEdsAndTpdosWithSizesAndNamesFromTheEds) {
  const hal::BusPlan p = plan();
  ASSERT_EQ(p.nodes.size(), 1U);
  const hal::OtherNodeConfig& n = p.nodes[0];
  EXPECT_EQ(n.name, "hand_io");
  EXPECT_EQ(n.node, 5);
  ASSERT_EQ(n.tpdos.size(), 2U);
  EXPECT_EQ(n.tpdos[0].byte_size(), 6);  // 8 + 8 + 16 + 16 bits
  EXPECT_EQ(n.tpdos[1].byte_size(), 4);  // REAL32
  ASSERT_EQ(n.values.size(), 5U);
  EXPECT_EQ(n.values[2].name, "Analogue input 1");
  EXPECT_EQ(n.values[2].object, "0x6401:01");
  EXPECT_EQ(n.values[4].data_type, hal::eds::type::kReal32);
  // The module's TPDOs count in the bus load: SYNC 65 + drive 325 + module (115 + 95) + sporadic 135 bits.
  const std::vector<hal::BusLoad> loads = hal::compute_bus_loads(p);
  ASSERT_EQ(loads.size(), 1U);
  EXPECT_EQ(loads[0].nodes, 2);
  EXPECT_NEAR(loads[0].peak, (65 + 325 + 115 + 95 + 135) / 1000.0, 1e-9);
}

TEST(OtherNode, BadPlanEntriesAreRefusedNamingKeyAndReason) {
  const std::string src = plan_source();
  EXPECT_EQ(plan_error("  - {name: hand_io, role: drive, bus: io, node: 5, eds: io_module_401.eds}\n"),
            src + ": key 'nodes[0].role' = 'drive': expected 'other' (drives are listed under 'joints', the IMU under 'imu')");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5}\n"),
            src + ": key 'nodes[0].eds' is missing: expected the node's EDS or DCF file (a node of role other has no built-in description)");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 1, eds: io_module_401.eds}\n"),
            src + ": key 'nodes[0].node' = '1': expected a node id not used by another node on bus io");
  EXPECT_EQ(plan_error("  - {name: J1, role: other, bus: io, node: 5, eds: io_module_401.eds}\n"),
            src + ": key 'nodes[0].name' = 'J1': expected a name not used by a joint, the IMU or another node");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, tpdos: [[\"0x6402:01\"]]}\n"),
            src + ": key 'nodes[0].tpdos[0][0]' = '0x6402:01': expected an object of " + (comand::test::source_dir() / "tests/data/eds/io_module_401.eds").string() +
                " (it has no 0x6402:01)");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, tpdos: [[\"6401:01\"]]}\n"),
            src + ": key 'nodes[0].tpdos[0][0]' = '6401:01': expected an object \"0xIIII:SS\" (hex index and sub-index, e.g. \"0x6401:01\")");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,\n"
                       "     tpdos: [[\"0x6401:01\", \"0x6401:02\", \"0x6401:03\", \"0x6401:04\", \"0x6000:01\"]]}\n"),
            src + ": key 'nodes[0].tpdos[0]' = '[0x6401:01, 0x6401:02, 0x6401:03, 0x6401:04, 0x6000:01]': expected at most 8 bytes in one "
                  "TPDO on a classic bus (these are 9)");
  // The EDS decides what can be mapped: 0x1001 is mappable, the identity is not.
  const std::string not_mappable = plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, tpdos: [[\"0x1018:01\"]]}\n");
  EXPECT_NE(not_mappable.find("nodes[0] hand_io (other, bus 'io' node 5)"), std::string::npos) << not_mappable;
  EXPECT_NE(not_mappable.find("object 0x1018:01 'Vendor-ID' is not PDO-mappable (PDOMapping=0 at "), std::string::npos) << not_mappable;
  // Three TPDOs asked of a module that offers two.
  const std::string three = plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,\n"
                                       "     tpdos: [[\"0x6000:01\"], [\"0x6000:02\"], [\"0x6401:01\"]]}\n");
  EXPECT_NE(three.find("offers 2 TPDOs, the plan needs 3"), std::string::npos) << three;
  // A divided node needs the SYNC counter, which this module does not have.
  const std::string divided = plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rate_divider: 4,\n"
                                         "     tpdos: [[\"0x6000:01\"]]}\n");
  EXPECT_NE(divided.find("object 0x1019:00 is missing (SYNC counter overflow, written at boot)"), std::string::npos) << divided;
  // role, where given for a joint or the IMU, must say what the list says.
  std::string y = plan_yaml();
  y.replace(y.find("direction: 1,"), 13, "direction: 1, role: imu,");
  try {
    (void)hal::parse_bus_plan(y, src);
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), src + ": key 'joints[0].role' = 'imu': expected 'drive' for a node listed under 'joints' (other "
                                           "nodes go under 'nodes' with role: other)");
  }
}

TEST(OtherNode, BootsFromItsEdsAndPublishesItsMappedInputsEveryCycle) {
  Rig rig(plan());
  rig.hw->configure();
  EXPECT_EQ(rig.hw->device_name(hal::other_node_ref(0)), "EIO-401 mixed I/O");  // 17 bytes: segmented upload
  rig.hw->activate();
  sim::EmulatedGenericNode& io = rig.net->other(0);
  EXPECT_EQ(io.nmt_state(), hal::canopen::NmtState::kOperational);
  hal::HardwareState s = rig.hw->make_state();
  ASSERT_EQ(s.nodes.size(), 1U);
  EXPECT_EQ(s.nodes[0].count, 5);
  ASSERT_TRUE(io.set_value(0x6000, 1, 0xA5));
  ASSERT_TRUE(io.set_value(0x6000, 2, 0x03));
  ASSERT_TRUE(io.set_value(0x6401, 1, static_cast<std::uint16_t>(-1234)));  // INTEGER16
  ASSERT_TRUE(io.set_value(0x6401, 2, 20000));
  ASSERT_TRUE(io.set_value(0x2000, 0, float_bits(36.5F)));  // REAL32
  EXPECT_FALSE(io.set_value(0x6401, 7, 1));                 // not in its EDS
  for (int c = 0; c < 10; ++c) EXPECT_EQ(rig.cycle(s), hal::CycleStatus::kOk) << c;
  EXPECT_TRUE(s.nodes[0].fresh);
  EXPECT_TRUE(s.nodes[0].valid);
  EXPECT_FALSE(s.nodes[0].error);
  EXPECT_EQ(s.nodes[0].value[0], 165.0);
  EXPECT_EQ(s.nodes[0].value[1], 3.0);
  EXPECT_EQ(s.nodes[0].value[2], -1234.0);
  EXPECT_EQ(s.nodes[0].value[3], 20000.0);
  EXPECT_EQ(s.nodes[0].value[4], 36.5);
  // A changed input is seen in the next cycle.
  ASSERT_TRUE(io.set_value(0x6401, 2, static_cast<std::uint16_t>(-7)));
  EXPECT_EQ(rig.cycle(s), hal::CycleStatus::kOk);
  EXPECT_EQ(s.nodes[0].value[3], -7.0);
  // The mapping the master wrote (and read back) is what the module sends: 2 TPDOs per SYNC.
  EXPECT_GE(io.counters().tpdos_sent, 22U);
  EXPECT_EQ(rig.hw->tpdo_misses(hal::other_node_ref(0)), 0U);
  EXPECT_FALSE(rig.hw->fault_status().any());
  // The cycle with an other node (master and emulation) allocates nothing.
  const std::vector<double> tau(rig.plan.joints.size(), 0.0);
  int ok = 0;
  {
    comand::test::AllocationCounter alloc;
    for (int c = 0; c < 1000; ++c) {
      (void)rig.hw->sync();
      rig.t_ns += 1'000'000;
      (void)rig.net->poll(rig.t_ns);
      if (rig.hw->read(s) == hal::CycleStatus::kOk && s.nodes[0].fresh) ++ok;
      (void)rig.hw->write(tau);
    }
    EXPECT_EQ(alloc.count(), 0U);
  }
  EXPECT_EQ(ok, 1000);
}

TEST(OtherNode, DeviceTypeIsCheckedByProfileAndIdentityNamingTheNode) {
  {  // Another profile (0x0195 = 405) in the low word: refused.
    Rig rig(plan(), module_eds_with("DefaultValue=0x000F0191", "DefaultValue=0x000F0195"));
    const std::string src = plan_source();
    EXPECT_EQ(rig.configure_error(),
              "bus 'io' (vcan0) node 5 (node hand_io): device type 0x1000:00 (profile 401 in the low word from " +
                  (comand::test::source_dir() / "tests/data/eds/io_module_401.eds").string() +
                  "): expected 0x000F0191, seen 0x000F0195 (bits 0x0000FFFF compared)");
  }
  {  // Only the additional information (high word: which I/O functions) differs: boots.
    Rig rig(plan(), module_eds_with("DefaultValue=0x000F0191", "DefaultValue=0x00030191"));
    EXPECT_EQ(rig.configure_error(), "(no error)");
  }
  {  // Another product.
    Rig rig(plan(), module_eds_with("DefaultValue=0x00004010", "DefaultValue=0x00004020"));
    const std::string e = rig.configure_error();
    EXPECT_NE(e.find("bus 'io' (vcan0) node 5 (node hand_io): identity 0x1018:02 (product code) from "), std::string::npos) << e;
    EXPECT_NE(e.find("expected 0x00004010, seen 0x00004020"), std::string::npos) << e;
  }
  {  // Its TPDO mapping cannot take the object the plan maps (the real module is a variant without it).
    Rig rig(plan(), module_eds_with("ParameterName=Analogue input 2\nObjectType=0x7\nDataType=0x0003\nAccessType=ro\nDefaultValue=0\nPDOMapping=1",
                                    "ParameterName=Analogue input 2\nObjectType=0x7\nDataType=0x0003\nAccessType=ro\nDefaultValue=0\nPDOMapping=0"));
    const std::string e = rig.configure_error();
    EXPECT_NE(e.find("bus 'io' (vcan0) node 5 (node hand_io): SDO write 0x1A00:04 = 0x64010210 aborted: 0x06040041 object cannot be mapped to the PDO"), std::string::npos) << e;
  }
}

TEST(OtherNode, HeartbeatLossTpdoSilenceAndEmcyAreFaultConditionsOfThatNode) {
  Rig rig(plan());
  rig.hw->configure();
  rig.hw->activate();
  sim::EmulatedGenericNode& io = rig.net->other(0);
  hal::HardwareState s = rig.hw->make_state();
  for (int c = 0; c < 5; ++c) (void)rig.cycle(s);
  ASSERT_FALSE(rig.hw->fault_status().any());

  // EMCY with an error: a fault condition of the node until it reports "no error".
  io.inject_fault(0xFF10);
  (void)rig.cycle(s);
  hal::HalFaultStatus f = rig.hw->fault_status();
  EXPECT_TRUE(f.node_fault);
  EXPECT_FALSE(f.imu_fault);
  EXPECT_EQ(f.joint, hal::other_node_ref(0));
  EXPECT_TRUE(s.nodes[0].error);
  EXPECT_EQ(rig.hw->last_emcy(hal::other_node_ref(0)).error_code, 0xFF10);
  bool emcy_event = false;
  hal::HalEvent e;
  while (rig.hw->poll_event(e)) {
    if (e.kind == hal::HalEventKind::kEmcy) {
      emcy_event = true;
      EXPECT_EQ(e.joint, hal::other_node_ref(0));
      EXPECT_EQ(e.node, 5);
      EXPECT_EQ(e.code, 0xFF10U | (0x81U << 16));
    }
  }
  EXPECT_TRUE(emcy_event);
  io.clear_fault();
  (void)rig.cycle(s);
  EXPECT_FALSE(rig.hw->fault_status().any());
  EXPECT_FALSE(s.nodes[0].error);

  // Heartbeat stopped (TPDOs still coming): heartbeat timeout after 250 ms, data no longer valid.
  io.faults.heartbeat_stopped = true;
  for (int c = 0; c < 400; ++c) (void)rig.cycle(s);
  f = rig.hw->fault_status();
  EXPECT_TRUE(f.heartbeat_timeout);
  EXPECT_FALSE(f.node_lost);
  EXPECT_EQ(f.joint, hal::other_node_ref(0));
  EXPECT_FALSE(s.nodes[0].valid);
  EXPECT_EQ(rig.hw->event_count(hal::HalEventKind::kHeartbeatTimeout), 1U);
  io.faults.heartbeat_stopped = false;
  for (int c = 0; c < 200; ++c) (void)rig.cycle(s);
  EXPECT_FALSE(rig.hw->fault_status().any());
  EXPECT_TRUE(s.nodes[0].valid);

  // Cut off the bus: TPDOs missed, lost after tpdo_miss_limit (5) cycles, held values not fresh.
  io.faults.silent = true;
  for (int c = 0; c < 5; ++c) EXPECT_NE(rig.cycle(s), hal::CycleStatus::kOk);
  f = rig.hw->fault_status();
  EXPECT_TRUE(f.node_lost);
  EXPECT_EQ(f.joint, hal::other_node_ref(0));
  EXPECT_FALSE(s.nodes[0].fresh);
  EXPECT_FALSE(s.nodes[0].valid);
  EXPECT_EQ(rig.hw->tpdo_misses(hal::other_node_ref(0)), 5U);
  EXPECT_EQ(rig.hw->tpdo_misses(0), 0U);  // the drive on the same bus is fine
}

TEST(OtherNode, ActivationWaitsForTheNodesDataAndNamesASilentOne) {
  Rig rig(plan());
  rig.hw->configure();
  rig.net->other(0).faults.drop_tpdos = 1'000'000;
  try {
    rig.hw->activate();
    ADD_FAILURE() << "activated without the module's data";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), plan_source() + ": nodes without data after 500 cycles: bus 'io' (vcan0) node 5 (node hand_io) sent no TPDO");
  }
}

// ---- outputs (RPDO) ------------------------------------------------------------------------

// The module with inputs as above and three outputs in its RPDO1: the digital output block (u8),
// an analogue output with LowLimit/HighLimit -1000..1000 (INTEGER16) and the REAL32 gripper setpoint.
const char* kWithOutputs = R"(  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,
     tpdos: [["0x6000:01", "0x6000:02", "0x6401:01", "0x6401:02"], ["0x2000:00"]],
     rpdo: ["0x6200:01", "0x6411:01", "0x6411:03"]}
)";

std::string output_error(const hal::BusPlan& p, const std::string& node, const std::string& object, double v) {
  try {
    (void)hal::resolve_output(p, node, object, v);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(OtherNodeOutputs, PlanMapsTheRpdoWithRangesFromTheEdsAndCountsItInTheBusLoad) {
  const hal::BusPlan p = plan(kWithOutputs);
  const hal::OtherNodeConfig& n = p.nodes[0];
  ASSERT_EQ(n.outputs.size(), 3U);
  EXPECT_EQ(n.rpdo.count, 3);
  EXPECT_EQ(n.rpdo.byte_size(), 7);  // 8 + 16 + 32 bits
  EXPECT_EQ(n.outputs[0].name, "Write output 1h to 8h");
  EXPECT_EQ(n.outputs[0].min, 0.0);
  EXPECT_EQ(n.outputs[0].max, 255.0);
  EXPECT_EQ(n.outputs[1].object, "0x6411:01");
  EXPECT_EQ(n.outputs[1].min, -1000.0);  // LowLimit / HighLimit of the EDS
  EXPECT_EQ(n.outputs[1].max, 1000.0);
  EXPECT_EQ(n.outputs[2].data_type, hal::eds::type::kReal32);
  const hal::protocol::PdoSet pdos = hal::other_node_pdos(n);
  EXPECT_EQ(pdos.rpdo_count, 1);
  // SYNC 65 + drive 325 + module TPDOs (115 + 95) + its 7-byte RPDO (47 + 56 + 22 = 125) + sporadic 135 bits.
  const std::vector<hal::BusLoad> loads = hal::compute_bus_loads(p);
  EXPECT_NEAR(loads[0].peak, (65 + 325 + 115 + 95 + 125 + 135) / 1000.0, 1e-9);
}

TEST(OtherNodeOutputs, BadRpdoEntriesAreRefusedNamingKeyAndReason) {
  const std::string src = plan_source();
  const std::string eds = (comand::test::source_dir() / "tests/data/eds/io_module_401.eds").string();
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo: [\"0x6412:01\"]}\n"),
            src + ": key 'nodes[0].rpdo[0]' = '0x6412:01': expected an object of " + eds + " (it has no 0x6412:01)");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo: [\"6200:01\"]}\n"),
            src + ": key 'nodes[0].rpdo[0]' = '6200:01': expected an object \"0xIIII:SS\" (hex index and sub-index, e.g. \"0x6200:01\")");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo: []}\n"),
            src + ": key 'nodes[0].rpdo' = '[]': expected a list of 1..8 output objects \"0xIIII:SS\" (the node's RPDO1)");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo: [\"0x6200:01\", \"0x6200:01\"]}\n"),
            src + ": key 'nodes[0].rpdo[1]' = '0x6200:01': expected an object not mapped twice in the rpdo");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,\n"
                       "     rpdo: [\"0x6411:01\", \"0x6411:02\", \"0x6411:03\", \"0x6200:01\"]}\n"),
            src + ": key 'nodes[0].rpdo' = '[0x6411:01, 0x6411:02, 0x6411:03, 0x6200:01]': expected at most 8 bytes in one RPDO on a "
                  "classic bus (these are 9)");
  // An input cannot be an output: the EDS says it is read-only.
  const std::string ro = plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo: [\"0x6000:01\"]}\n");
  EXPECT_NE(ro.find("nodes[0] hand_io (other, bus 'io' node 5)"), std::string::npos) << ro;
  EXPECT_NE(ro.find("object 0x6000:01 'Read input 1h to 8h' is ro at " + eds + ":"), std::string::npos) << ro;
  EXPECT_NE(ro.find("RPDO1 needs it writable"), std::string::npos) << ro;
}

TEST(OtherNodeOutputs, SetRequestsAreCheckedForNodeObjectAccessMappingAndRange) {
  const hal::BusPlan p = plan(kWithOutputs);
  const std::string src = plan_source();
  const std::string eds = (comand::test::source_dir() / "tests/data/eds/io_module_401.eds").string();
  EXPECT_EQ(output_error(p, "gripper", "0x6200:01", 1),
            "no node 'gripper' of role other in " + src + " (nodes with outputs: hand_io)");
  EXPECT_EQ(output_error(p, "J1", "0x6200:01", 1),
            "'J1' is a drive (role drive), not a node of role other with outputs (nodes with outputs: hand_io)");
  EXPECT_EQ(output_error(p, "hand_io", "0x6300:01", 1),
            "node hand_io: " + eds + " has no object 0x6300:01 (its outputs: 0x6200:01, 0x6411:01, 0x6411:03)");
  EXPECT_EQ(output_error(p, "hand_io", "6200", 1),
            "node hand_io: '6200' is not an object \"0xIIII:SS\" (its outputs: 0x6200:01, 0x6411:01, 0x6411:03)");
  const std::string ro = output_error(p, "hand_io", "0x6000:01", 1);
  EXPECT_EQ(ro.rfind("node hand_io: object 0x6000:01 'Read input 1h to 8h' is read-only (ro at " + eds + ":", 0), 0U) << ro;
  EXPECT_NE(ro.find("), an output must be writable"), std::string::npos) << ro;
  EXPECT_EQ(output_error(p, "hand_io", "0x6411:02", 1),
            "node hand_io: object 0x6411:02 'Analogue output 2' is not mapped in the node's rpdo in " + src +
                " (its outputs: 0x6200:01, 0x6411:01, 0x6411:03)");
  EXPECT_EQ(output_error(p, "hand_io", "0x6411:01", 1001),
            "node hand_io: output 0x6411:01 'Analogue output 1' (INTEGER16): value 1001 is out of range [-1000, 1000]");
  EXPECT_EQ(output_error(p, "hand_io", "0x6200:01", 256),
            "node hand_io: output 0x6200:01 'Write output 1h to 8h' (UNSIGNED8): value 256 is out of range [0, 255]");
  EXPECT_EQ(output_error(p, "hand_io", "0x6200:01", -1),
            "node hand_io: output 0x6200:01 'Write output 1h to 8h' (UNSIGNED8): value -1 is out of range [0, 255]");
  EXPECT_EQ(output_error(p, "hand_io", "0x6200:01", 1.5),
            "node hand_io: output 0x6200:01 'Write output 1h to 8h' (UNSIGNED8): value 1.5 is not an integer");
  EXPECT_EQ(output_error(p, "hand_io", "0x6411:03", std::nan("")),
            "node hand_io: output 0x6411:03 'Gripper setpoint (REAL32, mm)' (REAL32): value nan is not a finite number");
  const hal::OutputTarget a = hal::resolve_output(p, "hand_io", "0x6411:01", -1000);
  EXPECT_EQ(a.node, 0);
  EXPECT_EQ(a.output, 1);
  EXPECT_EQ(a.raw, static_cast<std::uint32_t>(-1000));
  const hal::OutputTarget g = hal::resolve_output(p, "hand_io", "0x6411:03", 12.25);
  EXPECT_EQ(g.output, 2);
  EXPECT_EQ(g.raw, float_bits(12.25F));
}

TEST(OtherNodeOutputs, OutputsGoOutInTheRpdoEveryCycleAndTheModuleAppliesThemAtTheNextSync) {
  Rig rig(plan(kWithOutputs));
  // A listener on the bus sees what the master sends to the module.
  std::unique_ptr<hal::InprocEndpoint> wire = rig.listen_rpdo_and_activate();
  sim::EmulatedGenericNode& io = rig.net->other(0);
  hal::HardwareState s = rig.hw->make_state();
  ASSERT_EQ(s.nodes[0].output_count, 3);
  ASSERT_TRUE(io.set_value(0x6200, 1, 0x5A));  // whatever the module held before: the master's value wins
  for (int c = 0; c < 3; ++c) ASSERT_EQ(rig.cycle(s), hal::CycleStatus::kOk);
  EXPECT_EQ(io.value(0x6200, 1), 0U);  // the initial value (the EDS's DefaultValue) is sent from activation on
  hal::CanFrame f;
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
  }
  const hal::OutputTarget d = hal::resolve_output(rig.plan, "hand_io", "0x6200:01", 0xA5);
  const hal::OutputTarget a = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", -321);
  const hal::OutputTarget g = hal::resolve_output(rig.plan, "hand_io", "0x6411:03", 12.25);
  for (const hal::OutputTarget& o : {d, a, g}) ASSERT_TRUE(rig.hw->set_output(o.node, o.output, o.raw, o.value));
  EXPECT_FALSE(rig.hw->set_output(0, 3, 0, 0.0));  // no fourth output
  EXPECT_FALSE(rig.hw->set_output(1, 0, 0, 0.0));  // no second node
  ASSERT_EQ(rig.cycle(s), hal::CycleStatus::kOk);
  // The frame on the wire: 7 bytes, u8, INTEGER16 and REAL32 little endian.
  ASSERT_EQ(wire->receive(f, std::chrono::nanoseconds(0)), hal::CanStatus::kOk);
  EXPECT_EQ(f.id, 0x205U);
  EXPECT_FALSE(f.is_fd());
  ASSERT_EQ(f.len, 7);
  EXPECT_EQ(f.data[0], 0xA5);
  EXPECT_EQ(static_cast<std::int16_t>(f.data[1] | (f.data[2] << 8)), -321);
  float grip = 0.0F;
  std::memcpy(&grip, &f.data[3], sizeof(grip));
  EXPECT_EQ(grip, 12.25F);
  EXPECT_EQ(wire->receive(f, std::chrono::nanoseconds(0)), hal::CanStatus::kWouldBlock);  // one RPDO per cycle
  // Synchronous RPDO: the module applies it at the next SYNC.
  EXPECT_EQ(io.value(0x6200, 1), 0U);
  ASSERT_EQ(rig.cycle(s), hal::CycleStatus::kOk);
  EXPECT_EQ(io.value(0x6200, 1), 0xA5U);
  EXPECT_EQ(io.value(0x6411, 1), static_cast<std::uint16_t>(-321));
  EXPECT_EQ(io.value(0x6411, 3), float_bits(12.25F));
  EXPECT_EQ(s.nodes[0].output[0], 165.0);
  EXPECT_EQ(s.nodes[0].output[1], -321.0);
  EXPECT_EQ(s.nodes[0].output[2], 12.25);
  // Sent every cycle, also unchanged; setting outputs in the cycle allocates nothing.
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
  }
  const std::vector<double> tau(rig.plan.joints.size(), 0.0);
  int frames = 0;
  {
    comand::test::AllocationCounter alloc;
    for (int c = 0; c < 1000; ++c) {
      (void)rig.hw->sync();
      rig.t_ns += 1'000'000;
      (void)rig.net->poll(rig.t_ns);
      (void)rig.hw->read(s);
      (void)rig.hw->set_output(d.node, d.output, static_cast<std::uint32_t>(c % 256), c % 256);
      (void)rig.hw->write(tau);
      while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) ++frames;
    }
    EXPECT_EQ(alloc.count(), 0U);
  }
  EXPECT_EQ(frames, 1000);
  EXPECT_EQ(f.data[0], 999 % 256);
  EXPECT_FALSE(rig.hw->fault_status().any());
}

TEST(OtherNodeOutputs, TheModulesRpdoDeadlineFaultsItWhenTheMasterStopsSending) {
  Rig rig(plan(kWithOutputs));
  rig.hw->configure();
  rig.hw->activate();
  hal::HardwareState s = rig.hw->make_state();
  for (int c = 0; c < 5; ++c) ASSERT_EQ(rig.cycle(s), hal::CycleStatus::kOk);
  // The master keeps SYNCing but its RPDOs stop (no write()): after rpdo_timeout_ms = 20 the module
  // reports EMCY 0x8250 (RPDO timeout), the node's fault condition.
  for (int c = 0; c < 30; ++c) {
    (void)rig.hw->sync();
    rig.t_ns += 1'000'000;
    (void)rig.net->poll(rig.t_ns);
    (void)rig.hw->read(s);
  }
  EXPECT_TRUE(rig.hw->fault_status().node_fault);
  EXPECT_EQ(rig.hw->last_emcy(hal::other_node_ref(0)).error_code, hal::protocol::kEmcyRpdoTimeout);
  EXPECT_TRUE(s.nodes[0].error);
}

// ---- send on change (rpdo_refresh_ms) ------------------------------------------------------

const char* kOnChange = R"(  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,
     tpdos: [["0x6000:01", "0x6000:02", "0x6401:01", "0x6401:02"], ["0x2000:00"]],
     rpdo: ["0x6200:01", "0x6411:01", "0x6411:03"], rpdo_refresh_ms: 10}
)";

TEST(OtherNodeOutputs, RefreshPeriodIsCheckedAgainstTheNodesPeriodAndRpdoDeadline) {
  const std::string src = plan_source();
  EXPECT_EQ(plan(kOnChange).nodes[0].rpdo_refresh_ms, 10);
  EXPECT_EQ(plan(kWithOutputs).nodes[0].rpdo_refresh_ms, 0);  // default: every cycle of its slot
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rpdo_refresh_ms: 10,\n"
                       "     tpdos: [[\"0x6000:01\"]]}\n"),
            src + ": key 'nodes[0].rpdo_refresh_ms' = '10': expected no rpdo_refresh_ms on a node without rpdo (it paces the "
                  "node's outputs)");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds, rate_divider: 4,\n"
                       "     rpdo: [\"0x6200:01\"], rpdo_refresh_ms: 3}\n"),
            src + ": key 'nodes[0].rpdo_refresh_ms' = '3': expected at least the node's RPDO period (4 ms at 1000 Hz, "
                  "rate_divider 4)");
  // The module's EDS has a writable event timer: rpdo_timeout_ms = 20 is its deadline.
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,\n"
                       "     rpdo: [\"0x6200:01\"], rpdo_refresh_ms: 18}\n"),
            src + ": key 'nodes[0].rpdo_refresh_ms' = '18': expected less than rpdo_timeout_ms = 20 minus two of the node's "
                  "RPDO periods (2 ms), or the node's RPDO deadline 0x1400:05 expires between refreshes");
  EXPECT_EQ(plan_error("  - {name: hand_io, role: other, bus: io, node: 5, eds: io_module_401.eds,\n"
                       "     rpdo: [\"0x6200:01\"], rpdo_refresh_ms: 17}\n"),
            "(no error)");
}

// With rpdo_refresh_ms: 10 the RPDO goes out in the cycle an output changed and otherwise every
// 10 cycles (1 kHz): 1000 cycles with set_output called every cycle and three changes give
// ~100 frames instead of 1000; a frame lost on the wire is repaired by the next refresh; no
// allocation; the module's 20 ms RPDO deadline never expires.
TEST(OtherNodeOutputs, OnChangeTheRpdoGoesOutWhenAnOutputChangesAndEveryRefreshPeriod) {
  Rig rig(plan(kOnChange));
  std::unique_ptr<hal::InprocEndpoint> wire = rig.listen_rpdo_and_activate();
  sim::EmulatedGenericNode& io = rig.net->other(0);
  hal::HardwareState s = rig.hw->make_state();
  hal::CanFrame f;
  int activation_frames = 0;
  while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) ++activation_frames;
  EXPECT_GE(activation_frames, 1);  // the initial outputs went out at activation
  // The analogue output's value in cycle c: 0, 100 from cycle 100, -200 from 101, 300 from 500,
  // 7 from 700 (that frame is lost on the wire). Resolved before the cycles (resolve_output allocates).
  const hal::OutputTarget v0 = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", 0);
  const hal::OutputTarget v100 = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", 100);
  const hal::OutputTarget v200 = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", -200);
  const hal::OutputTarget v300 = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", 300);
  const hal::OutputTarget v7 = hal::resolve_output(rig.plan, "hand_io", "0x6411:01", 7);
  auto target_at = [&](int c) -> const hal::OutputTarget& {
    return c >= 700 ? v7 : c >= 500 ? v300 : c >= 101 ? v200 : c >= 100 ? v100 : v0;
  };
  const std::vector<double> tau(rig.plan.joints.size(), 0.0);
  std::vector<int> frame_cycles;
  std::vector<std::int16_t> frame_values;
  frame_cycles.reserve(2000);
  frame_values.reserve(2000);
  std::uint32_t module_at_705 = 0, module_at_712 = 0;
  {
    comand::test::AllocationCounter alloc;
    for (int c = 0; c < 1000; ++c) {
      (void)rig.hw->sync();
      rig.t_ns += 1'000'000;
      (void)rig.net->poll(rig.t_ns);
      (void)rig.hw->read(s);
      if (c == 705) module_at_705 = io.value(0x6411, 1);
      if (c == 712) module_at_712 = io.value(0x6411, 1);
      if (c == 700) io.faults.drop_rpdos = 1;
      const hal::OutputTarget& o = target_at(c);
      (void)rig.hw->set_output(o.node, o.output, o.raw, o.value);  // every cycle, mostly unchanged
      (void)rig.hw->write(tau);
      while (wire->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) {
        frame_cycles.push_back(c);
        frame_values.push_back(static_cast<std::int16_t>(f.data[1] | (f.data[2] << 8)));
      }
    }
    EXPECT_EQ(alloc.count(), 0U);
  }
  // One frame per cycle at most; one in each cycle whose value changed (carrying it); every other
  // frame exactly 10 cycles after the one before; never more than 10 cycles without one.
  ASSERT_FALSE(frame_cycles.empty());
  EXPECT_LE(frame_cycles.front(), 9);
  for (std::size_t i = 0; i < frame_cycles.size(); ++i) {
    const int c = frame_cycles[i];
    EXPECT_EQ(frame_values[i], static_cast<std::int16_t>(target_at(c).value)) << "cycle " << c;
    if (i == 0) continue;
    const int gap = c - frame_cycles[i - 1];
    const bool changed = target_at(c).value != target_at(c - 1).value;
    EXPECT_GE(gap, 1) << "two frames in cycle " << c;
    if (!changed) {
      EXPECT_EQ(gap, 10) << "unchanged frame in cycle " << c;
    }
    EXPECT_LE(gap, 10) << "no frame for " << gap << " cycles before cycle " << c;
  }
  for (int c : {100, 101, 500, 700}) {
    EXPECT_NE(std::find(frame_cycles.begin(), frame_cycles.end(), c), frame_cycles.end()) << "no frame when the value changed in cycle " << c;
  }
  std::printf("send on change: %zu RPDOs in 1000 cycles (%d at activation), first at cycle %d\n", frame_cycles.size(),
              activation_frames, frame_cycles.front());
  EXPECT_GE(frame_cycles.size(), 100U);
  EXPECT_LE(frame_cycles.size(), 104U);  // 1000 cycles, three changes between refreshes: not 1000
  // The frame of cycle 700 was lost: the module still held 300 five cycles later; the refresh at
  // cycle 710 repaired it (applied at the next SYNC).
  EXPECT_EQ(module_at_705, static_cast<std::uint16_t>(300));
  EXPECT_EQ(module_at_712, 7U);
  EXPECT_EQ(io.value(0x6411, 1), 7U);
  EXPECT_EQ(io.counters().rpdos_received, static_cast<std::uint64_t>(activation_frames) + frame_cycles.size() - 1);
  EXPECT_FALSE(rig.hw->fault_status().any());  // the module's 20 ms deadline never expired
  EXPECT_EQ(rig.hw->event_count(hal::HalEventKind::kEmcy), 0U);
}

}  // namespace
}  // namespace comand
