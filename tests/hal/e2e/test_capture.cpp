// The classic-CAN plan (config/hal/coman_classic.yaml) seen by an independent decoder: the master
// boots every emulated drive and the IMU from their EDS over in-process classic buses, runs 1 s of
// 1 kHz cycles in lockstep, and every frame is written in candump -L format (hal/can_log.*).
// Debian's tshark decodes the capture with its CANopen dissector: no malformed frame, SYNC at
// 1 kHz with its counter, TPDOs at the planned rates, SDO/NMT/heartbeat present. The measured
// load (exact stuff bits of the real frames) is below the planned worst case. A block upload
// (SDO block transfer with CRC) is in the capture and tshark names its command frames.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/can_log.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "sim/drives/drive_network.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

std::string run(const std::string& cmd) {
  std::string out;
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return out;
  char buf[4096];
  std::size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  ::pclose(p);
  return out;
}

TEST(Capture, ClassicPlanTrafficDecodesAsCanopenInTshark) {
  if (std::system("command -v tshark >/dev/null 2>&1") != 0) GTEST_SKIP() << "tshark not installed (scripts/install-deps.sh)";
  const hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_classic.yaml");
  for (const hal::BusConfig& b : plan.buses) ASSERT_FALSE(b.fd()) << b.name;
  const std::filesystem::path file = std::filesystem::temp_directory_path() / ("comand_capture_" + std::to_string(::getpid()) + ".log");
  std::int64_t t_ns = 1'000'000'000;
  auto log = std::make_unique<hal::CanLog>(file, [&t_ns] { return t_ns; }, /*lossless=*/true);

  std::vector<std::unique_ptr<hal::InprocBus>> buses;
  std::vector<std::unique_ptr<hal::CanTransport>> raw, sim_ends;
  std::vector<std::unique_ptr<hal::LoggingTransport>> logged;
  std::vector<hal::CanTransport*> m, s;
  for (const hal::BusConfig& b : plan.buses) {
    buses.push_back(std::make_unique<hal::InprocBus>(b.name));
    raw.push_back(buses.back()->open({.fd = false, .rx_capacity = 512}));
    sim_ends.push_back(buses.back()->open({.fd = false, .rx_capacity = 512}));
    logged.push_back(std::make_unique<hal::LoggingTransport>(*raw.back(), log.get(), b.interface));
    m.push_back(logged.back().get());
    s.push_back(sim_ends.back().get());
  }
  sim::IntegratorPhysics physics(plan.joints.size(), 0.05, 0.5, 0.0);
  sim::DriveNetwork net(plan, s, physics);
  hal::RobotHardwareOptions o;
  o.clock = [&t_ns] { return t_ns; };
  o.wait_hook = [&] {
    t_ns += 1'000'000;
    (void)net.poll(t_ns);
  };
  hal::RobotHardware hw(plan, m, o);
  net.power_on(t_ns);
  hw.configure();
  // A block upload (CiA 301 block transfer with CRC) of the first drive's device name, logged.
  const hal::JointConfig& j0 = plan.joints[0];
  {
    hal::canopen::SdoClient c(*m[static_cast<std::size_t>(j0.bus)], j0.node, 50'000'000);
    ASSERT_EQ(c.start_block_upload(0x1008, 0, t_ns), hal::canopen::SdoClient::Status::kBusy);
    for (int i = 0; i < 100 && c.status() == hal::canopen::SdoClient::Status::kBusy; ++i) {
      o.wait_hook();
      hal::CanFrame f;
      while (m[static_cast<std::size_t>(j0.bus)]->receive(f, std::chrono::nanoseconds(0)) == hal::CanStatus::kOk) (void)c.on_frame(f);
      (void)c.poll(t_ns);
    }
    ASSERT_EQ(c.status(), hal::canopen::SdoClient::Status::kDone);
    EXPECT_TRUE(c.crc_used());
    EXPECT_EQ(std::string(reinterpret_cast<const char*>(c.data().data()), c.data().size()), "comand generic CiA 402 servo drive");
    o.wait_hook();  // the end response reaches the drive
  }
  hw.activate();

  // 1 s of cycles; the traffic of exactly these cycles is measured.
  std::vector<hal::BusTraffic> before;
  for (auto& l : logged) before.push_back(l->traffic());
  const std::int64_t t0 = t_ns;
  hal::HardwareState st = hw.make_state();
  std::vector<double> tq(plan.joints.size(), 0.0);
  constexpr int kCycles = 1000;
  for (int c = 0; c < kCycles; ++c) {
    (void)hw.sync();
    o.wait_hook();
    ASSERT_EQ(hw.read(st), hal::CycleStatus::kOk) << "cycle " << c;
    for (std::size_t j = 0; j < tq.size(); ++j) tq[j] = -5.0 * st.position_rad[j] - 0.5 * st.velocity_rad_s[j];
    (void)hw.write(tq);
  }
  const double seconds = static_cast<double>(t_ns - t0) * 1e-9;
  const std::vector<hal::BusLoad> planned = hal::compute_bus_loads(plan);
  for (std::size_t b = 0; b < logged.size(); ++b) {
    const hal::BusTraffic tr = logged[b]->traffic();
    const double load = static_cast<double>(tr.nominal_bits - before[b].nominal_bits) / (plan.buses[b].bitrate * seconds);
    std::printf("bus %s: measured %.1f %% (planned worst case %.1f %%, average %.1f %%), %llu frames/s\n",
                plan.buses[b].name.c_str(), 100 * load, 100 * planned[b].peak, 100 * planned[b].average,
                static_cast<unsigned long long>(static_cast<double>(tr.frames - before[b].frames) / seconds));
    EXPECT_LT(load, planned[b].average) << plan.buses[b].name;  // real stuffing is below the worst case
    EXPECT_GT(load, 0.5 * planned[b].average) << plan.buses[b].name;
  }
  hw.deactivate();
  log->flush();
  EXPECT_EQ(log->dropped(), 0U);
  const std::uint64_t recorded = log->recorded();
  log.reset();

  // The independent decoder.
  const std::string out = run("tshark -r " + file.string() +
                              " -d can.subdissector,canopen -T fields -E separator=' ' -e frame.time_epoch "
                              "-e canopen.cob_id -e _ws.malformed 2>/dev/null");
  std::istringstream in(out);
  std::string line;
  std::uint64_t frames = 0, malformed = 0;
  std::map<std::uint32_t, std::uint64_t> in_window;  // COB-ID -> frames in [t0, t0 + 1 s)
  std::map<std::uint32_t, std::uint64_t> total;
  const double w0 = static_cast<double>(t0) * 1e-9;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    double time = 0;
    std::string cob, mal;
    ls >> time >> cob >> mal;
    ++frames;
    if (!mal.empty() || cob.empty()) {
      ++malformed;
      continue;
    }
    const auto id = static_cast<std::uint32_t>(std::stoul(cob, nullptr, 16));
    ++total[id];
    if (time >= w0 - 1e-7 && time < w0 + seconds - 1e-7) ++in_window[id];
  }
  EXPECT_EQ(frames, recorded);
  EXPECT_EQ(malformed, 0U);
  // SYNC on every bus each cycle (one COB-ID 0x080 per bus and cycle).
  EXPECT_EQ(in_window[0x080], plan.buses.size() * kCycles);
  for (const hal::JointConfig& j : plan.joints) {
    const std::uint64_t expected = static_cast<std::uint64_t>(kCycles / j.rate_divider);
    EXPECT_EQ(in_window[0x180U + j.node], expected) << j.name << " TPDO1";
    EXPECT_EQ(in_window[0x280U + j.node], expected) << j.name << " TPDO2";
    EXPECT_EQ(in_window[0x200U + j.node], expected) << j.name << " RPDO1";
    EXPECT_GT(total[0x600U + j.node], 10U) << j.name << " SDO requests at boot";
    // Every SDO request answered; the block upload adds 4 frames to the drive (initiate, start,
    // ack, end response) and 7 from it (response, 5 segments, end).
    EXPECT_EQ(total[0x600U + j.node] + (j.node == j0.node ? 3U : 0U), total[0x580U + j.node]) << j.name << " every SDO request answered";
    EXPECT_GE(total[0x700U + j.node], 1U) << j.name << " boot-up/heartbeat";
  }
  for (std::uint32_t t : {0x180U, 0x280U, 0x380U}) EXPECT_EQ(in_window[t + plan.imu.node], static_cast<std::uint64_t>(kCycles));
  EXPECT_EQ(in_window[0x77F], plan.buses.size() * 100U);  // master heartbeat every 10 ms
  EXPECT_GE(total[0x000], plan.buses.size() * 3U);        // NMT reset, start, pre-operational
  // tshark names the six command frames of the block upload (initiate, response, start, ack,
  // end, end response). Its dissector is stateless, so the 5 sub-block segments (no command byte)
  // are shown as whatever their first byte would mean outside a block: not malformed (above).
  char filter[96];
  std::snprintf(filter, sizeof(filter), "canopen.cob_id == 0x%X || canopen.cob_id == 0x%X", 0x580U + j0.node, 0x600U + j0.node);
  const std::string sdo = run("tshark -r " + file.string() + " -d can.subdissector,canopen -Y '" + filter +
                              "' -T fields -e _ws.col.Info 2>/dev/null");
  std::size_t block_frames = 0;
  for (std::size_t p = sdo.find("Block upload"); p != std::string::npos; p = sdo.find("Block upload", p + 1)) ++block_frames;
  EXPECT_EQ(block_frames, 6U) << sdo;
  std::filesystem::remove(file);
}

TEST(CanLog, CandumpLinesAndExactBits) {
  hal::CanFrame f;
  f.id = 0x181;
  f.len = 3;
  f.data[0] = 0x01;
  f.data[1] = 0xAB;
  f.data[2] = 0xFF;
  char buf[128];
  std::size_t n = hal::format_candump(f, 12'000'345'678, "vcan3", buf);
  EXPECT_EQ(std::string(buf, n), "(12.000345) vcan3 181#01ABFF");
  hal::CanFrame fd = f;
  fd.flags = hal::CanFrame::kFd | hal::CanFrame::kBrs;
  fd.len = 12;
  n = hal::format_candump(fd, 0, "can0", buf);
  EXPECT_EQ(std::string(buf, n), "(0.000000) can0 181##101ABFF000000000000000000");
  hal::CanFrame ext;
  ext.id = 0x18DAF110;
  ext.flags = hal::CanFrame::kExtended | hal::CanFrame::kRemote;
  n = hal::format_candump(ext, 0, "can1", buf);
  EXPECT_EQ(std::string(buf, n), "(0.000000) can1 18DAF110#R");

  // Exact bits: between the unstuffed length and the worst case, for every classic length.
  for (std::uint8_t len = 0; len <= 8; ++len) {
    hal::CanFrame c;
    c.id = 0x2A5;
    c.len = len;
    for (std::uint8_t i = 0; i < len; ++i) c.data[i] = static_cast<std::uint8_t>(0x5A ^ (i * 37));
    const unsigned bits = hal::classic_frame_bits_exact(c);
    EXPECT_GE(bits, 47U + 8U * len) << int(len);
    EXPECT_LE(bits, hal::worst_case_frame_bits(false, false, false, len).nominal_bits) << int(len);
  }
  // All-zero payload: long runs, stuff bits every 4 bits after the first 5.
  hal::CanFrame z;
  z.id = 0;
  z.len = 8;
  const unsigned zeros = hal::classic_frame_bits_exact(z);
  hal::CanFrame alt;
  alt.id = 0x555;
  alt.len = 8;
  alt.data.fill(0x55);
  const unsigned alternating = hal::classic_frame_bits_exact(alt);
  EXPECT_GT(zeros, alternating + 10);
  EXPECT_GE(alternating, 47U + 64U);
}

// The bit-by-bit definition (ISO 11898-1: CRC-15 over SOF..data, a stuff bit after 5 equal bits
// from SOF to the end of the CRC), against which the table-driven classic_frame_bits_exact() is
// checked on seeded random frames: standard, extended and remote, every length.
unsigned reference_classic_bits(const hal::CanFrame& f) {
  std::vector<int> stream;
  auto field = [&](std::uint32_t v, int n) {
    for (int i = n - 1; i >= 0; --i) stream.push_back(static_cast<int>((v >> i) & 1U));
  };
  const bool rtr = (f.flags & hal::CanFrame::kRemote) != 0;
  field(0, 1);
  if (f.is_extended()) {
    field(f.id >> 18, 11);
    field(3, 2);  // SRR, IDE
    field(f.id & 0x3FFFF, 18);
    field(rtr ? 1 : 0, 1);
    field(0, 2);
  } else {
    field(f.id, 11);
    field(rtr ? 1 : 0, 1);
    field(0, 2);
  }
  const unsigned len = f.len > 8 ? 8 : f.len;
  field(len, 4);
  if (!rtr) {
    for (unsigned i = 0; i < len; ++i) field(f.data[i], 8);
  }
  unsigned crc = 0;
  for (const int b : stream) {
    const unsigned top = (crc >> 14) & 1U;
    crc = (crc << 1) & 0x7FFFU;
    if ((top ^ static_cast<unsigned>(b)) != 0) crc ^= 0x4599U;
  }
  field(crc, 15);
  unsigned stuffed = 0;
  int last = -1, run = 0;
  for (const int b : stream) {
    if (b == last && ++run == 5) {
      ++stuffed;
      last = 1 - b;
      run = 1;
    } else if (b != last) {
      last = b;
      run = 1;
    }
  }
  return static_cast<unsigned>(stream.size()) + stuffed + 13;  // delimiters, ACK, EOF, intermission
}

TEST(CanLog, ExactBitsMatchTheBitByBitDefinition) {
  std::mt19937 rng(16);
  for (int k = 0; k < 20000; ++k) {
    hal::CanFrame f;
    const int kind = k % 4;  // standard, extended, remote, sparse payload (long runs)
    if (kind == 1) f.flags = hal::CanFrame::kExtended;
    if (kind == 2) f.flags = hal::CanFrame::kRemote;
    f.id = static_cast<std::uint32_t>(rng()) & (kind == 1 ? 0x1FFFFFFFU : 0x7FFU);
    f.len = static_cast<std::uint8_t>(rng() % 9);
    for (std::uint8_t i = 0; i < f.len; ++i) {
      f.data[i] = kind == 3 ? static_cast<std::uint8_t>((rng() % 4 == 0) ? rng() : 0) : static_cast<std::uint8_t>(rng());
    }
    ASSERT_EQ(hal::classic_frame_bits_exact(f), reference_classic_bits(f))
        << "frame " << k << " id 0x" << std::hex << f.id << " len " << std::dec << int(f.len);
  }
}

}  // namespace
}  // namespace comand
