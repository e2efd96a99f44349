// Nodes of role other (issue 16) seen from the operator: their mapped TPDO values in `comanctl
// status` (the "nodes" table) and in `comanctl bus` (per node: role, TPDO misses, values), through
// the control protocol's handler of a running in-process runtime (the simulated robot standing,
// a CiA 401 I/O module next to the IMU on the upper bus, emulated from its EDS).
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "daemon/control_handler.hpp"
#include "daemon/runtime.hpp"
#include "sim/drives/drive_network.hpp"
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

std::uint32_t float_bits(float f) {
  std::uint32_t u = 0;
  std::memcpy(&u, &f, sizeof(u));
  return u;
}

class OtherNodesStatus : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("comand_other_nodes_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    const fs::path src = comand::test::source_dir();
    fs::copy_file(src / "tests/data/eds/io_module_401.eds", dir_ / "io_module_401.eds",
                  fs::copy_options::overwrite_existing);
    std::ofstream(dir_ / "plan.yaml")
        << read(src / "config/hal/coman_sim.yaml")
        << "nodes:\n"
           "  - {name: hand_io, role: other, bus: upper, node: 30, eds: io_module_401.eds,\n"
           "     tpdos: [[\"0x6000:01\", \"0x6000:02\", \"0x6401:01\", \"0x6401:02\"], [\"0x2000:00\"]]}\n";
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(OtherNodesStatus, StatusAndBusShowTheModulesValuesEachCycle) {
  DaemonConfig c = sim_config();
  c.bus_plan = dir_ / "plan.yaml";
  Runtime rt(c, lockstep());
  ASSERT_EQ(rt.bus_plan().nodes.size(), 1U);
  arm(rt);
  sim::EmulatedGenericNode& io = rt.drives()->other(0);
  ASSERT_TRUE(io.set_value(0x6000, 1, 0xA5));
  ASSERT_TRUE(io.set_value(0x6000, 2, 0x03));
  ASSERT_TRUE(io.set_value(0x6401, 1, static_cast<std::uint16_t>(-1234)));  // INTEGER16
  ASSERT_TRUE(io.set_value(0x6401, 2, 20000));
  ASSERT_TRUE(io.set_value(0x2000, 0, float_bits(36.5F)));  // REAL32
  run(rt, 5);

  nlohmann::json s = status_json(rt);
  ASSERT_TRUE(s.contains("nodes")) << s.dump();
  ASSERT_EQ(s["nodes"].size(), 1U) << s.dump();
  const nlohmann::json& n = s["nodes"][0];
  EXPECT_EQ(n["name"], "hand_io");
  EXPECT_EQ(n["bus"], "upper");
  EXPECT_EQ(n["node"], 30);
  EXPECT_EQ(n["valid"], true);
  EXPECT_EQ(n["fresh"], true);
  EXPECT_EQ(n["error"], false);
  EXPECT_EQ(n["values"], (nlohmann::json{{"0x6000:01", 165.0}, {"0x6000:02", 3.0}, {"0x6401:01", -1234.0},
                                         {"0x6401:02", 20000.0}, {"0x2000:00", 36.5}}))
      << n.dump();

  // A changed input is in the status of the next cycle.
  ASSERT_TRUE(io.set_value(0x6401, 2, static_cast<std::uint16_t>(-7)));
  run(rt, 1);
  EXPECT_EQ(status_json(rt)["nodes"][0]["values"]["0x6401:02"], -7.0);
  // Publishing the values costs the RT cycle no allocation.
  {
    comand::test::AllocationCounter alloc;
    run(rt, 200);
    EXPECT_EQ(alloc.count(), 0U);
  }

  // An error reported by EMCY shows as error (and the runtime damps on the node's fault).
  io.inject_fault(0x5000);
  run(rt, 3);
  EXPECT_EQ(status_json(rt)["nodes"][0]["error"], true);

  // bus: measures over 250 ms of control time, so the runtime must cycle meanwhile (the RT thread
  // in the daemon; here this thread, until the request is answered).
  const RequestHandler h = make_runtime_handler(rt);
  std::atomic<bool> done{false};
  nlohmann::json bus;
  std::thread t([&] {
    bus = respond(R"({"cmd":"bus"})", {}, h);
    done.store(true);
  });
  for (int k = 0; k < 100000 && !done.load(); ++k) rt.cycle();
  t.join();
  ASSERT_EQ(bus["ok"], true) << bus.dump();
  const nlohmann::json& nodes = bus["result"]["nodes"];
  const std::size_t joints = rt.bus_plan().joints.size();
  ASSERT_EQ(nodes.size(), joints + 2) << nodes.dump();  // the drives, the IMU, the module
  EXPECT_EQ(nodes[0]["role"], "drive");
  EXPECT_EQ(nodes[joints]["role"], "imu");
  const nlohmann::json& row = nodes[joints + 1];
  EXPECT_EQ(row["name"], "hand_io");
  EXPECT_EQ(row["role"], "other");
  EXPECT_EQ(row["bus"], "upper");
  EXPECT_EQ(row["node"], 30);
  EXPECT_EQ(row["tpdo_misses"], 0U);
  EXPECT_EQ(row["error"], true);
  EXPECT_EQ(row["values"]["0x6401:02"], -7.0) << row.dump();
  EXPECT_EQ(row["values"]["0x2000:00"], 36.5) << row.dump();
}

// The module's outputs (plan key rpdo) set through the control protocol's `output` request
// (`comanctl output`): validated, handed to the RT cycle, sent in the module's RPDO every cycle and
// applied by the emulated module at the next SYNC; the values sent are in status.
class OtherNodesOutputs : public OtherNodesStatus {
 protected:
  void SetUp() override {
    OtherNodesStatus::SetUp();
    const fs::path src = comand::test::source_dir();
    std::ofstream(dir_ / "plan.yaml")
        << read(src / "config/hal/coman_sim.yaml")
        << "nodes:\n"
           "  - {name: hand_io, role: other, bus: upper, node: 30, eds: io_module_401.eds,\n"
           "     tpdos: [[\"0x6000:01\"]], rpdo: [\"0x6200:01\", \"0x6411:01\", \"0x6411:03\"]}\n";
  }
};

nlohmann::json output_request(const RequestHandler& h, const std::string& node, const std::string& object, double v) {
  const nlohmann::json req{{"cmd", "output"}, {"args", {{"node", node}, {"object", object}, {"value", v}}}};
  return respond(req.dump(), {}, h);
}

TEST_F(OtherNodesOutputs, OutputRequestsAreCheckedAndTheValuesReachTheModuleInItsRpdo) {
  DaemonConfig c = sim_config();
  c.bus_plan = dir_ / "plan.yaml";
  Runtime rt(c, lockstep());
  arm(rt);
  sim::EmulatedGenericNode& io = rt.drives()->other(0);
  const RequestHandler h = make_runtime_handler(rt);
  run(rt, 2);
  EXPECT_EQ(status_json(rt)["nodes"][0]["outputs"],
            (nlohmann::json{{"0x6200:01", 0.0}, {"0x6411:01", 0.0}, {"0x6411:03", 0.0}}));

  nlohmann::json r = output_request(h, "hand_io", "0x6200:01", 0xA5);
  ASSERT_EQ(r["ok"], true) << r.dump();
  EXPECT_EQ(r["result"]["name"], "Write output 1h to 8h");
  EXPECT_EQ(r["result"]["value"], 165.0);
  ASSERT_EQ(output_request(h, "hand_io", "0x6411:03", 12.25)["ok"], true);
  EXPECT_EQ(io.value(0x6200, 1), 0U);  // not before the RT cycle took it
  run(rt, 1);                          // sent in this cycle's RPDO ...
  EXPECT_EQ(io.value(0x6200, 1), 0U);
  run(rt, 1);                          // ... applied by the module at the next SYNC
  EXPECT_EQ(io.value(0x6200, 1), 0xA5U);
  EXPECT_EQ(io.value(0x6411, 3), float_bits(12.25F));
  EXPECT_EQ(status_json(rt)["nodes"][0]["outputs"],
            (nlohmann::json{{"0x6200:01", 165.0}, {"0x6411:01", 0.0}, {"0x6411:03", 12.25}}));

  // Refused with invalid_argument and the reason; nothing reaches the module.
  const std::string eds = (dir_ / "io_module_401.eds").string();
  const std::pair<nlohmann::json, std::string> bad[] = {
      {output_request(h, "gripper", "0x6200:01", 1),
       "output: no node 'gripper' of role other in " + (dir_ / "plan.yaml").string() + " (nodes with outputs: hand_io)"},
      {output_request(h, "hand_io", "0x6300:01", 1),
       "output: node hand_io: " + eds + " has no object 0x6300:01 (its outputs: 0x6200:01, 0x6411:01, 0x6411:03)"},
      {output_request(h, "hand_io", "0x6411:01", -1001),
       "output: node hand_io: output 0x6411:01 'Analogue output 1' (INTEGER16): value -1001 is out of range [-1000, 1000]"},
  };
  for (const auto& [resp, message] : bad) {
    EXPECT_EQ(resp["ok"], false) << resp.dump();
    EXPECT_EQ(resp["error"]["code"], "invalid_argument") << resp.dump();
    EXPECT_EQ(resp["error"]["message"], message) << resp.dump();
  }
  const nlohmann::json ro = output_request(h, "hand_io", "0x6000:01", 1);
  EXPECT_EQ(ro["ok"], false);
  EXPECT_NE(ro["error"]["message"].get<std::string>().find("'Read input 1h to 8h' is read-only (ro at "), std::string::npos) << ro.dump();
  // Missing arguments are refused by the protocol.
  const nlohmann::json missing = respond(R"({"cmd":"output","args":{"node":"hand_io","value":1}})", {}, h);
  EXPECT_EQ(missing["ok"], false);
  EXPECT_EQ(missing["error"]["code"], "bad_request") << missing.dump();
  run(rt, 3);
  EXPECT_EQ(io.value(0x6411, 1), 0U);

  // Taking and sending outputs costs the RT cycle no allocation (the requests are made before).
  ASSERT_FALSE(rt.request_output("hand_io", "0x6411:01", -1000));
  ASSERT_FALSE(rt.request_output("hand_io", "0x6200:01", 7));
  {
    comand::test::AllocationCounter alloc;
    run(rt, 200);
    EXPECT_EQ(alloc.count(), 0U);
  }
  EXPECT_EQ(io.value(0x6411, 1), static_cast<std::uint16_t>(-1000));
  EXPECT_EQ(io.value(0x6200, 1), 7U);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
}

TEST(OtherNodesStatusAbsent, StatusHasNoNodesTableWithoutOtherNodes) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  EXPECT_FALSE(status_json(rt).contains("nodes"));
}

}  // namespace
}  // namespace comand::daemon
