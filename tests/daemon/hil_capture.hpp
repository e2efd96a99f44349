#pragma once
// The HIL capture check (test_hil_vcan.cpp): comand's --can-log of a walk over the default
// classic-CAN plan, decoded by Debian's tshark (its CANopen dissector, an independent decoder).
// Natively the walk test calls it; after the qemu VM the host runs it on the exported capture
// (tests/daemon/hil_vcan_vm.sh, test HilCapture).
//
// Rates are per SYNC, not per second: comand's SocketCAN log is stamped with the wall clock, and
// under TCG a control cycle takes ~20 ms of wall time; coman-sim steps once per SYNC, so the
// SYNC count is the simulated time.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "tests/support/paths.hpp"

namespace comand::test {

// The bus plan the shipped robot configuration (config/comand/robot.yaml) names.
inline std::filesystem::path default_bus_plan() {
  const std::filesystem::path cfg = source_dir() / "config/comand/robot.yaml";
  std::ifstream in(cfg);
  std::string line;
  const std::regex re("^bus_plan: *([^ #]+)");
  std::smatch m;
  while (std::getline(in, line)) {
    if (std::regex_search(line, m, re)) return cfg.parent_path() / m[1].str();
  }
  throw std::runtime_error(cfg.string() + ": no bus_plan line");
}

inline bool have_tshark() { return std::system("command -v tshark >/dev/null 2>&1") == 0; }

inline std::string run_capture_command(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return out;
  char buf[65536];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  ::pclose(p);
  return out;
}

// Asserts: tshark decodes every frame of the log as CANopen with zero malformed; per bus one SYNC
// per cycle (the same count on every bus); per drive TPDO1, TPDO2 and RPDO1 once per SYNC at
// rate_divider 1 and once per 4 SYNCs at 4; the IMU's three TPDOs once per SYNC; the master's
// heartbeat on every bus; NMT on every bus; every SDO request answered. The master sends SYNC
// only while active (the nodes operational), so each PDO count is its SYNC slots' within one.
// walk_s: the simulated seconds walked; the capture must hold at least that many cycles' SYNCs.
inline void check_hil_capture(const std::filesystem::path& log, const std::filesystem::path& plan_file,
                              double walk_s) {
  const hal::BusPlan plan = hal::load_bus_plan(plan_file);
  for (const hal::BusConfig& b : plan.buses) ASSERT_FALSE(b.fd()) << b.name << ": the default plan is classic CAN";
  // The interface of each line, in file order (tshark's candump reader does not report it).
  std::vector<std::string> iface;
  {
    std::ifstream in(log);
    std::string line;
    while (std::getline(in, line)) {
      const std::size_t a = line.find(") ");
      const std::size_t e = a == std::string::npos ? a : line.find(' ', a + 2);
      iface.push_back(e == std::string::npos ? std::string() : line.substr(a + 2, e - a - 2));
    }
  }
  const std::string out = run_capture_command("tshark -r '" + log.string() +
                                              "' -d can.subdissector,canopen -T fields -E separator=, "
                                              "-e canopen.cob_id -e _ws.malformed -e frame.protocols 2>/dev/null");
  std::istringstream in(out);
  std::string line;
  std::size_t frames = 0, malformed = 0, not_canopen = 0;
  std::map<std::string, std::map<std::uint32_t, std::uint64_t>> count;  // interface -> COB-ID -> frames
  while (std::getline(in, line)) {
    const std::size_t s1 = line.find(',');
    const std::size_t s2 = s1 == std::string::npos ? s1 : line.find(',', s1 + 1);
    const std::string cob = line.substr(0, s1);
    const std::string mal = s1 == std::string::npos ? "" : line.substr(s1 + 1, s2 - s1 - 1);
    const std::string protocols = s2 == std::string::npos ? "" : line.substr(s2 + 1);
    const std::string bus = frames < iface.size() ? iface[frames] : "";
    ++frames;
    if (!mal.empty()) ++malformed;
    if (cob.empty() || protocols.find("canopen") == std::string::npos) {
      ++not_canopen;
      continue;
    }
    ++count[bus][static_cast<std::uint32_t>(std::stoul(cob, nullptr, 16))];
  }
  ASSERT_GT(frames, 0U) << "tshark read nothing from " << log;
  EXPECT_EQ(frames, iface.size()) << "tshark frames vs lines of " << log;
  EXPECT_EQ(malformed, 0U);
  EXPECT_EQ(not_canopen, 0U);

  std::map<std::string, std::uint64_t> sync;
  for (const hal::BusConfig& b : plan.buses) sync[b.interface] = count[b.interface][0x080];
  const std::uint64_t s0 = sync[plan.buses[0].interface];
  ASSERT_GT(static_cast<double>(s0), walk_s * plan.cycle_rate_hz) << "fewer SYNCs than " << walk_s << " s of walking";
  std::printf("HIL capture: %zu frames (tshark, CANopen, %zu malformed), %llu SYNCs per bus on %zu buses\n",
              frames, malformed, static_cast<unsigned long long>(s0), plan.buses.size());
  for (const hal::BusConfig& b : plan.buses) {
    // One SYNC per cycle on every bus (a dropped SYNC send would show here).
    EXPECT_EQ(sync[b.interface], s0) << b.name;
    EXPECT_GE(count[b.interface][0x77F], 1U) << b.name << " master heartbeat";
    EXPECT_GE(count[b.interface][0x000], 3U) << b.name << " NMT reset, start, pre-operational";
  }
  auto expect_rate = [&](const std::string& bus, std::uint32_t cob, int divider, const std::string& what) {
    const std::uint64_t n = count[bus][cob];
    const double per_sync = static_cast<double>(n) * divider / static_cast<double>(sync[bus]);
    std::printf("  %-22s 0x%03X on %-7s %7llu frames = 1/%d per SYNC x %.4f\n", what.c_str(), cob, bus.c_str(),
                static_cast<unsigned long long>(n), divider, per_sync);
    // SYNC runs only while the nodes are operational (after activation, before deactivation), and
    // the node answers every SYNC of its slot: the count is that of its slots, within one.
    const auto expected = static_cast<double>(sync[bus]) / divider;
    EXPECT_NEAR(static_cast<double>(n), expected, 1.0) << what << ": 1/" << divider << " per SYNC";
  };
  for (const hal::JointConfig& j : plan.joints) {
    const std::string& bus = plan.buses[static_cast<std::size_t>(j.bus)].interface;
    expect_rate(bus, 0x180U + j.node, j.rate_divider, j.name + " TPDO1");
    expect_rate(bus, 0x280U + j.node, j.rate_divider, j.name + " TPDO2");
    expect_rate(bus, 0x200U + j.node, j.rate_divider, j.name + " RPDO1");
    EXPECT_GT(count[bus][0x600U + j.node], 10U) << j.name << " SDO requests at boot";
    EXPECT_EQ(count[bus][0x600U + j.node], count[bus][0x580U + j.node]) << j.name << " every SDO request answered";
    EXPECT_GE(count[bus][0x700U + j.node], 1U) << j.name << " boot-up/heartbeat";
  }
  if (plan.imu.present) {
    const std::string& bus = plan.buses[static_cast<std::size_t>(plan.imu.bus)].interface;
    for (std::uint32_t t : {0x180U, 0x280U, 0x380U})
      expect_rate(bus, t + plan.imu.node, plan.imu.rate_divider, plan.imu.name + " TPDO");
  }
}

}  // namespace comand::test
