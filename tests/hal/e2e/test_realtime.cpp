// Real-time pacing: the emulation runs on its own thread (sim/drives/realtime_runner.*, the core of
// coman-sim) and the master paces its cycles with absolute deadlines on CLOCK_MONOTONIC. Same
// DriveNetwork and RobotHardware code as the lockstep tests. Over the in-process bus (two threads)
// and over vcan where the kernel has it (natively or in the VM test). No timing is asserted: the
// master synchronises on the emulation's state (the SYNCs it has answered), not on a wall-clock
// bound, and the test checks that every frame arrives in its cycle and that physics follows the
// SYNCs. (The 200 ms read bound once failed here: this shared host left the emulation thread off
// the CPU for 204 ms, 15 TPDOs missed in one cycle; its usual stalls are 10-20 ms.)
#include <gtest/gtest.h>
#include <net/if.h>
#include <time.h>

#include <thread>

#include "hal/bus_plan.hpp"
#include "hal/bus_transports.hpp"
#include "hal/robot_hardware.hpp"
#include "hal/socketcan.hpp"
#include "sim/drives/realtime_runner.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

enum class Wire { kInproc, kVcan };

class RealTime : public ::testing::TestWithParam<Wire> {};

TEST_P(RealTime, TwoThousandPacedCyclesWithTheEmulationOnItsOwnThread) {
  hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_sim.yaml");
  // A test machine is no real-time system (shared CPUs: stalls of 10-20 ms were observed here), so
  // the robot's 20 ms RPDO deadline and 250 ms heartbeat timeout would fire spuriously. Deadline
  // behaviour is tested deterministically in lockstep (test_e2e); this test is about the paced path.
  plan.rpdo_timeout_ms = 2000;
  plan.heartbeat_producer_ms = 500;
  plan.heartbeat_timeout_ms = 5000;
  plan.master_heartbeat_timeout_ms = 5000;  // the drives' watch on the master (50 ms): same reason
  hal::InprocBuses inproc;
  std::vector<std::unique_ptr<hal::CanTransport>> master_sock, sim_sock;
  std::vector<hal::CanTransport*> master, sim_side;
  if (GetParam() == Wire::kInproc) {
    inproc = hal::open_inproc_buses(plan);
    master = inproc.side(0);
    sim_side = inproc.side(1);
  } else {
    if (!hal::SocketCanTransport::kernel_supports_can()) GTEST_SKIP() << "no AF_CAN in this kernel (see ctest hal_vcan_vm)";
    for (const auto& b : plan.buses) {
      if (if_nametoindex(b.interface.c_str()) == 0) GTEST_SKIP() << "no interface " << b.interface;
    }
    master_sock = hal::open_socketcan_buses(plan);
    sim_sock = hal::open_socketcan_buses(plan);
    master = hal::raw(master_sock);
    sim_side = hal::raw(sim_sock);
  }
  sim::IntegratorPhysics physics(plan.joints.size());
  sim::DriveNetwork net(plan, sim_side, physics);
  sim::DriveNetworkRunner runner(net);
  // Boot and shutdown in lockstep on this thread (the SDO, boot-up and activation waits then never
  // depend on when the scheduler runs another thread); the paced cycles with the runner's thread.
  bool runner_on = false;
  hal::RobotHardwareOptions o;
  o.clock = &sim::DriveNetworkRunner::now_ns;  // both sides on CLOCK_MONOTONIC
  o.read_timeout_ns = 200'000'000;             // bound of the wait for a cycle's TPDOs
  o.wait_hook = [&] {
    if (runner_on) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    } else {
      (void)net.poll(sim::DriveNetworkRunner::now_ns(), std::chrono::microseconds(200));
    }
  };
  hal::RobotHardware hw(plan, master, o);
  net.power_on(sim::DriveNetworkRunner::now_ns());
  hw.configure();
  hw.activate();
  const std::uint64_t missed0 = hw.event_count(hal::HalEventKind::kTpdoMissed);
  const std::uint64_t steps0 = net.steps(), cycle0 = hw.cycle();
  runner_on = true;
  runner.start(false);
  hal::HardwareState s = hw.make_state();
  std::vector<double> tau(plan.joints.size(), 0.0);
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  const int cycles = 2000;
  int ok = 0;
  bool hung = false;
  std::int64_t last_write = 0, max_gap_ns = 0;
  for (int c = 0; c < cycles && !hung; ++c) {
    next.tv_nsec += 1'000'000;
    if (next.tv_nsec >= 1'000'000'000) {
      next.tv_nsec -= 1'000'000'000;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
    (void)hw.sync();
    // The emulation thread has answered this cycle's SYNC on every bus once the physics stepped.
    const std::uint64_t due = steps0 + (hw.cycle() - cycle0);
    const auto guard = std::chrono::steady_clock::now() + std::chrono::seconds(60);  // a hang, not a timing bound
    while (runner.steps() < due) {
      if (std::chrono::steady_clock::now() > guard) {
        hung = true;
        ADD_FAILURE() << "the emulation did not answer the SYNC of cycle " << hw.cycle() << " within 60 s";
        break;
      }
      std::this_thread::yield();
    }
    if (hw.read(s) == hal::CycleStatus::kOk) ++ok;
    for (std::size_t j = 0; j < tau.size(); ++j) tau[j] = -20.0 * s.position_rad[j] - 1.0 * s.velocity_rad_s[j];
    (void)hw.write(tau);
    const std::int64_t w = sim::DriveNetworkRunner::now_ns();
    if (last_write != 0) max_gap_ns = std::max(max_gap_ns, w - last_write);
    last_write = w;
  }
  std::printf("longest gap between two writes: %.2f ms\n", static_cast<double>(max_gap_ns) * 1e-6);
  if (std::getenv("COMAND_DEBUG_EVENTS") != nullptr) {
    hal::HalEvent e;
    for (int i = 0; i < 40 && hw.poll_event(e); ++i) {
      std::printf("event %s bus %d joint %d code 0x%X cycle %llu\n", hal::to_string(e.kind), e.bus, e.joint, e.code,
                  static_cast<unsigned long long>(e.cycle));
    }
  }
  runner.stop();
  runner_on = false;
  hw.deactivate();
  for (int i = 0; i < 10; ++i) (void)net.poll(sim::DriveNetworkRunner::now_ns());  // what is still queued
  const std::uint64_t syncs = hw.cycle();
  EXPECT_EQ(ok, cycles);
  EXPECT_EQ(hw.event_count(hal::HalEventKind::kTpdoMissed) - missed0, 0U);
  EXPECT_EQ(hw.event_count(hal::HalEventKind::kHeartbeatTimeout), 0U);
  EXPECT_EQ(hw.event_count(hal::HalEventKind::kDriveFault), 0U);
  // Physics advanced once per SYNC (activation and deactivation cycles included).
  EXPECT_EQ(net.steps(), syncs);
  // Per paced cycle at least 5 SYNCs + 12 leg RPDOs + 11/4 upper-body RPDOs reached the emulation thread.
  EXPECT_GE(static_cast<double>(runner.frames()), cycles * (5 + 12 + 11 / 4.0));
}

std::string wire_name(const ::testing::TestParamInfo<Wire>& p) { return p.param == Wire::kInproc ? "Inproc" : "Vcan"; }
INSTANTIATE_TEST_SUITE_P(Wires, RealTime, ::testing::Values(Wire::kInproc, Wire::kVcan), wire_name);

}  // namespace
}  // namespace comand
