// coman-can (daemon/tools/coman_can.cpp): `eds info` on the project's and on a fictional vendor's
// EDS/DCF, `dump` of a candump -L log decoded as CANopen, and its errors. The online commands
// (scan, sdo, nmt) need a SocketCAN interface; they share the SDO client tested in tests/hal.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "tests/support/paths.hpp"
#include "tests/support/process.hpp"

namespace comand {
namespace {

std::string tool() { return (test::binary_dir() / "bin" / "coman-can").string(); }
std::string src(const char* rel) { return (test::source_dir() / rel).string(); }

TEST(ComanCan, EdsInfoPrintsIdentityProfileAndCia402Objects) {
  const auto r = test::run_command(tool() + " eds info " + src("tests/data/eds/acme_sv2_node5.dcf") + " 2>&1");
  ASSERT_EQ(r.status, 0) << r.out;
  for (const char* want : {": DCF (EDSVersion 4.0)", "vendor:   ACME Motion GmbH (fictional), vendor-ID 0x000004A3",
                           "product:  SV2-48/20, product code 0x00532048, revision 0x00030001",
                           "device name (0x1008): ACME SV2-48/20 servo amplifier, CANopen CiA 402",
                           "device type (0x1000): 0x00020192 = profile 402 (CiA 402 drives and motion control)",
                           "PDOs: 4 RPDO, 4 TPDO; LSS yes", "commissioning: node 5 (RKneeSag), 1000 kbit/s",
                           "0x6041:00 Statusword", "0x6098:00 Homing method", "supported drive modes (0x6502 = 0x000003A5): pp pv hm csp csv cst",
                           "as a comand drive at full rate on classic CAN: fits"}) {
    EXPECT_NE(r.out.find(want), std::string::npos) << want << "\n" << r.out;
  }
  const auto imu = test::run_command(tool() + " eds info " + src("config/hal/eds/comand_imu.eds") + " 2>&1");
  ASSERT_EQ(imu.status, 0) << imu.out;
  EXPECT_NE(imu.out.find("profile 0 (no standard profile)"), std::string::npos) << imu.out;
  EXPECT_NE(imu.out.find("CiA 402 objects: none"), std::string::npos) << imu.out;
}

TEST(ComanCan, EdsErrorsNameFileAndLine) {
  const std::filesystem::path f = std::filesystem::temp_directory_path() / ("coman_can_" + std::to_string(::getpid()) + ".eds");
  std::ofstream(f) << "[DeviceInfo]\nVendorName=x\n[1000]\nParameterName=Device type\nDataType=0x0007\nAccessType=readonly\n";
  const auto r = test::run_command(tool() + " eds info " + f.string() + " 2>&1");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.out.find("coman-can: " + f.string() + ":6: [1000] key 'AccessType' = 'readonly'"), std::string::npos) << r.out;
  std::filesystem::remove(f);
  EXPECT_EQ(test::run_command(tool() + " eds 2>&1").status, 2);
}

TEST(ComanCan, DumpDecodesACandumpLogAsCanopen) {
  const std::filesystem::path f = std::filesystem::temp_directory_path() / ("coman_can_" + std::to_string(::getpid()) + ".log");
  std::ofstream(f) << "(1.000000) vcan0 000#8200\n"
                      "(1.000100) vcan0 701#00\n"
                      "(1.000200) vcan0 601#4008100000000000\n"
                      "(1.000300) vcan0 581#4108100022000000\n"
                      "(1.000400) vcan0 601#6000000000000000\n"
                      "(1.000500) vcan0 581#00636F6D616E6420\n"
                      "(1.001000) vcan0 080#01\n"
                      "(1.001100) vcan0 181#3702000100000000\n"
                      "(1.001200) vcan0 081#5082110000000000\n"
                      "(1.001300) vcan0 601#80006000000002060\n"
                      "(1.001400) vcan0 77F#05\n";
  const auto r = test::run_command(tool() + " dump " + f.string() + " 2>&1");
  EXPECT_EQ(r.status, 1) << r.out;  // line 10 has an odd number of hex digits
  EXPECT_NE(r.out.find(f.string() + ":10: not a candump -L line"), std::string::npos) << r.out;
  std::ofstream(f, std::ios::app);
  {
    std::string text;
    std::ifstream in(f);
    std::getline(in, text, '\0');
    text.replace(text.find("601#80006000000002060"), 21, "601#8000600000000206");
    std::ofstream(f) << text;
  }
  const auto ok = test::run_command(tool() + " dump " + f.string() + " 2>&1");
  ASSERT_EQ(ok.status, 0) << ok.out;
  for (const char* want : {"NMT reset communication node all", "boot-up node 1", "SDO request to node 1: read 0x1008:00",
                           "SDO reply from node 1: segmented read 0x1008:00, 34 bytes", "SDO request to node 1: segment request t=0",
                           "SDO reply from node 1: segment t=0 \"comand \"", "SYNC counter 1", "TPDO1 node 1: 37 02 00 01 00 00 00 00",
                           "EMCY node 1: 0x8250", "SDO request to node 1: abort 0x6000:00 0x06020000 object does not exist",
                           "heartbeat node 127 operational", "# 11 frames:"}) {
    EXPECT_NE(ok.out.find(want), std::string::npos) << want << "\n" << ok.out;
  }
  std::filesystem::remove(f);
}

}  // namespace
}  // namespace comand
