// End to end: RobotHardware (hal/robot_hardware.*) boots every emulated COMAN drive and the IMU
// (sim/drives/) over the buses of config/hal/coman_sim.yaml, runs 10 s of 1 kHz cycles in lockstep
// and reacts to an injected drive fault and to a silenced node. Runs over the in-process bus and,
// where the kernel has vcan (natively or inside the VM of tests/hal/extra.cmake), over SocketCAN.
#include <gtest/gtest.h>
#include <net/if.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <vector>

#include "hal/bus_plan.hpp"
#include "hal/inproc_bus.hpp"
#include "hal/robot_hardware.hpp"
#include "hal/socketcan.hpp"
#include "sim/drives/drive_network.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/drive_rig.hpp"
#include "tests/support/paths.hpp"

namespace comand {
namespace {

using hal::HalEventKind;
constexpr std::int64_t kPeriodNs = 1'000'000;

enum class Wire { kInproc, kVcan };

// Both sides of every bus, the emulated robot and the master, with a manual lockstep clock
// (tests/support/drive_rig.hpp), over the in-process bus or kernel vcan.
struct Rig : test::DriveRig {
  explicit Rig(Wire w) : DriveRig(hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_sim.yaml"), options(w)) {}

  static Options options(Wire w) {
    Options o;
    o.power_on = false;  // boot() powers the drives on (or the test, after its changes)
    o.edit_physics = [](sim::IntegratorPhysics& p) {
      p.imu.angular_velocity_rad_s = {0.1, -0.2, 0.3};
      p.imu.acceleration_m_s2 = {0.5, -0.25, 9.81};
    };
    if (w == Wire::kInproc) return o;
    o.open_bus = [](DriveRig&, const hal::BusConfig& b) {
      return Ends{std::make_unique<hal::SocketCanTransport>(
                      hal::SocketCanOptions{.interface = b.interface, .fd = b.fd(), .receive_buffer_bytes = 1 << 20}),
                  std::make_unique<hal::SocketCanTransport>(
                      hal::SocketCanOptions{.interface = b.interface, .fd = b.fd(), .send_buffer_bytes = 1 << 16,
                                            .receive_buffer_bytes = 1 << 20})};
    };
    // vcan: frames cross the kernel asynchronously. After a SYNC, wait (bounded) until every bus's
    // SYNC has been handled; otherwise (boot, SDO) until the emulation has answered something.
    o.poll = [last_cycle = std::uint64_t{0}](DriveRig& r) mutable {
      if (r.hw->cycle() != last_cycle) {
        last_cycle = r.hw->cycle();
        const std::uint64_t before = r.net->steps();
        for (int i = 0; i < 500 && r.net->steps() == before; ++i) (void)r.net->poll(r.t_ns, std::chrono::milliseconds(1));
      } else {
        for (int i = 0; i < 5 && r.net->poll(r.t_ns, std::chrono::milliseconds(1)) == 0; ++i) {
        }
      }
      (void)r.net->poll(r.t_ns);
    };
    // Over a real socket frames take a moment to cross the kernel: bounded wait for the TPDOs.
    o.read_timeout_ns = 50'000'000;
    return o;
  }

  void boot() {
    net->power_on(t_ns);
    hw->configure();
    hw->activate();
  }
};

bool vcan_available(const hal::BusPlan& plan, std::string& why) {
  if (!hal::SocketCanTransport::kernel_supports_can()) {
    why = "this kernel has no AF_CAN support (the qemu VM test ctest 'hal_vcan_vm' runs this over vcan)";
    return false;
  }
  for (const hal::BusConfig& b : plan.buses) {
    if (if_nametoindex(b.interface.c_str()) == 0) {
      why = "interface " + b.interface + " does not exist (ip link add dev " + b.interface + " type vcan)";
      return false;
    }
  }
  return true;
}

class EndToEnd : public ::testing::TestWithParam<Wire> {
 protected:
  void SetUp() override {
    if (GetParam() == Wire::kVcan) {
      const hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_sim.yaml");
      std::string why;
      if (!vcan_available(plan, why)) GTEST_SKIP() << why;
    }
    rig = std::make_unique<Rig>(GetParam());
    rig->boot();
    state = rig->hw->make_state();
    torque.assign(rig->plan.joints.size(), 0.0);
    for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) counts0[k] = rig->hw->event_count(static_cast<HalEventKind>(k));
    hal::HalEvent e;
    while (rig->hw->poll_event(e)) {
    }
  }
  std::uint64_t new_events(HalEventKind k) const {
    return rig->hw->event_count(k) - counts0[static_cast<std::size_t>(k)];
  }
  std::uint64_t all_new_events() const {
    std::uint64_t n = 0;
    for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) n += new_events(static_cast<HalEventKind>(k));
    return n;
  }
  // Reference of joint j at time s: a slow sine, amplitude 0.2 rad.
  static double ref(std::size_t j, double s) { return 0.2 * std::sin(2 * std::numbers::pi * 0.5 * s + 0.3 * static_cast<double>(j)); }

  // One controller cycle: PD toward the reference through the CAN loop.
  hal::CycleStatus cycle(double s) {
    (void)rig->hw->sync();
    rig->step();
    const hal::CycleStatus st = rig->hw->read(state);
    for (std::size_t j = 0; j < torque.size(); ++j) {
      torque[j] = 60.0 * (ref(j, s) - state.position_rad[j]) - 2.0 * state.velocity_rad_s[j];
    }
    (void)rig->hw->write(torque);
    return st;
  }

  std::unique_ptr<Rig> rig;
  hal::HardwareState state;
  std::vector<double> torque;
  std::array<std::uint64_t, hal::kHalEventKinds> counts0{};
};

TEST_P(EndToEnd, BootsAllDrivesAndRunsTenSecondsWithoutAMissedFrame) {
  for (std::size_t j = 0; j < rig->plan.joints.size(); ++j) {
    EXPECT_EQ(state.drive_state[j], hal::cia402::State::kUnknown);  // fresh state object
    EXPECT_EQ(rig->net->drive(j).state(), hal::cia402::State::kOperationEnabled) << rig->plan.joints[j].name;
    EXPECT_EQ(rig->net->drive(j).mode(), hal::cia402::kModeCyclicSyncTorque);
  }
  const std::uint64_t steps0 = rig->net->steps();
  const std::uint64_t cycles = 10'000;
  // Reference without CAN: the same PD on the same integrator, with the protocol's timing (torque
  // computed from the state sampled at SYNC k is applied from SYNC k+1) and quantisation
  // (encoder counts, per mille of rated torque, max torque clamp).
  sim::IntegratorPhysics ref_physics(torque.size(), 0.05, 0.5, 0.0);
  std::vector<double> ref_torque(torque.size(), 0.0), ref_applied(torque.size(), 0.0);
  std::vector<sim::JointSample> ref_sample(torque.size());
  sim::ImuSample ref_imu;
  std::uint64_t ok = 0;
  double max_err_late = 0.0;
  std::uint64_t fresh_upper = 0;
  {
    comand::test::AllocationCounter alloc;
    for (std::uint64_t c = 0; c < cycles; ++c) {
      const double s = static_cast<double>(c) * 1e-3;
      if (cycle(s) == hal::CycleStatus::kOk) ++ok;
      ref_physics.sample(ref_sample, ref_imu);
      ref_physics.apply(ref_applied);
      ref_physics.advance(1e-3);
      for (std::size_t j = 0; j < torque.size(); ++j) {
        const auto& sc = rig->plan.joints[j].scaling;
        const double q = sc.position_rad(sc.position_counts(ref_sample[j].position_rad));
        const double v = sc.velocity_rad_s(sc.velocity_counts_per_s(ref_sample[j].velocity_rad_s));
        const double tau = 60.0 * (ref(j, s) - q) - 2.0 * v;
        const int lim = static_cast<int>(rig->plan.joints[j].max_torque_nm / sc.rated_torque_nm * 1000.0);
        ref_applied[j] = sc.torque_nm(static_cast<std::int16_t>(std::clamp<int>(sc.torque_permille(tau), -lim, lim)));
      }
      if (c > 3000) {
        for (std::size_t j = 0; j < torque.size(); ++j) {
          if (rig->plan.joints[j].rate_divider == 1) max_err_late = std::max(max_err_late, std::abs(ref(j, s) - state.position_rad[j]));
        }
      }
      fresh_upper += state.fresh[12];  // an upper-body joint at 250 Hz
    }
    if (GetParam() == Wire::kInproc) {
      EXPECT_EQ(alloc.count(), 0U) << "the cycle (master and emulation) must not allocate";
    }
  }
  EXPECT_EQ(ok, cycles);
  EXPECT_EQ(new_events(HalEventKind::kTpdoMissed), 0U);
  EXPECT_EQ(all_new_events(), 0U);
  EXPECT_EQ(rig->net->steps() - steps0, cycles);  // physics advanced exactly once per SYNC
  // Nothing lost or refused anywhere on the wire, in either direction.
  for (const auto* ends : {&rig->master_ends, &rig->sim_ends}) {
    for (const auto& e : *ends) {
      EXPECT_EQ(e->counters().rx_dropped, 0U);
      EXPECT_EQ(e->counters().tx_dropped, 0U);
      EXPECT_EQ(e->counters().tx_errors, 0U);
      EXPECT_GT(e->counters().rx_frames, cycles);
    }
  }
  EXPECT_EQ(fresh_upper, cycles / 4);             // transmission type 4
  // The torque loop closes through CAN exactly like the reference (1 kHz joints; the 250 Hz ones
  // hold their command for 4 periods and are checked against the emulated joint below).
  for (std::size_t j = 0; j < torque.size(); ++j) {
    if (rig->plan.joints[j].rate_divider == 1) {
      EXPECT_NEAR(rig->physics->positions()[j], ref_physics.positions()[j], 1e-9) << rig->plan.joints[j].name;
    }
  }
  EXPECT_LT(max_err_late, 0.1);  // and it tracks the 0.2 rad sine (a sign error would diverge)
  // IMU data arrives decoded with its scaling.
  EXPECT_TRUE(state.imu_valid);
  EXPECT_NEAR(state.imu_orientation_wxyz[0], 1.0, 1.0 / 16384);
  EXPECT_NEAR(state.imu_angular_velocity_rad_s[2], 0.3, 1e-3);
  EXPECT_NEAR(state.imu_acceleration_m_s2[2], 9.81, 2e-3);
  for (std::size_t j = 0; j < torque.size(); ++j) {
    // The master's view is the joint at the last SYNC (one period before the physics' present,
    // semi-implicit Euler: q_k = q_k+1 - v_k+1 dt), within half an encoder count.
    if (rig->plan.joints[j].rate_divider != 1) continue;
    const double at_sync = rig->physics->positions()[j] - rig->physics->velocities()[j] * 1e-3;
    EXPECT_NEAR(state.position_rad[j], at_sync, rig->plan.joints[j].scaling.rad_per_count() / 2 + 1e-12);
  }
}

TEST_P(EndToEnd, InjectedDriveFaultRaisesEmcyAndFaultAndIsResetOnRequest) {
  for (int c = 0; c < 500; ++c) ASSERT_EQ(cycle(c * 1e-3), hal::CycleStatus::kOk);
  const std::size_t j = 3;  // LKneeSag
  rig->net->drive(j).inject_fault(0x2310);
  hal::CycleStatus st = cycle(0.5);
  st = cycle(0.501);
  EXPECT_EQ(st, hal::CycleStatus::kFault);
  EXPECT_EQ(new_events(HalEventKind::kEmcy), 1U);
  EXPECT_EQ(new_events(HalEventKind::kDriveFault), 1U);
  EXPECT_EQ(new_events(HalEventKind::kTpdoMissed), 0U);
  hal::HalEvent e;
  ASSERT_TRUE(rig->hw->poll_event(e));
  EXPECT_EQ(e.kind, HalEventKind::kEmcy);
  EXPECT_EQ(e.joint, static_cast<int>(j));
  EXPECT_EQ(e.code & 0xFFFF, 0x2310U);
  EXPECT_STREQ(hal::canopen::emcy_code_text(rig->hw->last_emcy(static_cast<int>(j)).error_code), "continuous over-current");
  ASSERT_TRUE(rig->hw->poll_event(e));
  EXPECT_EQ(e.kind, HalEventKind::kDriveFault);
  EXPECT_EQ(e.joint, static_cast<int>(j));
  EXPECT_EQ(state.drive_state[j], hal::cia402::State::kFault);
  EXPECT_EQ(rig->net->drive(j).applied_torque_nm(), 0.0);
  for (std::size_t k = 0; k < torque.size(); ++k) {
    if (k != j) {
      EXPECT_EQ(state.drive_state[k], hal::cia402::State::kOperationEnabled) << k;
    }
  }
  // Latched: no recovery without a request.
  for (int c = 0; c < 100; ++c) (void)cycle(0.502 + c * 1e-3);
  EXPECT_EQ(state.drive_state[j], hal::cia402::State::kFault);
  rig->hw->request_fault_reset();
  int cycles_to_enable = -1;
  for (int c = 0; c < 20 && cycles_to_enable < 0; ++c) {
    (void)cycle(0.7 + c * 1e-3);
    if (state.drive_state[j] == hal::cia402::State::kOperationEnabled) cycles_to_enable = c + 1;
  }
  EXPECT_GT(cycles_to_enable, 0);
  EXPECT_LE(cycles_to_enable, 8);
  for (int c = 0; c < 100; ++c) EXPECT_EQ(cycle(0.8 + c * 1e-3), hal::CycleStatus::kOk);
  EXPECT_EQ(new_events(HalEventKind::kEmcy), 1U);  // the error-reset EMCY (0x0000) is no fault
  EXPECT_EQ(new_events(HalEventKind::kTpdoMissed), 0U);
}

TEST_P(EndToEnd, SilencedNodeIsMissedThenLostThenHeartbeatTimesOutAndFaultsOnReturn) {
  for (int c = 0; c < 200; ++c) ASSERT_EQ(cycle(c * 1e-3), hal::CycleStatus::kOk);
  const std::size_t j = 7;  // RHipLat
  const double held = state.position_rad[j];
  rig->net->drive(j).faults.silent = true;
  const int limit = rig->plan.tpdo_miss_limit;
  for (int c = 0; c < limit; ++c) {
    EXPECT_NE(cycle(0.2 + c * 1e-3), hal::CycleStatus::kOk);
    EXPECT_EQ(state.fresh[j], 0);
  }
  EXPECT_EQ(new_events(HalEventKind::kTpdoMissed), static_cast<std::uint64_t>(limit));
  EXPECT_EQ(new_events(HalEventKind::kNodeLost), 1U);
  EXPECT_EQ(state.valid[j], 0);
  EXPECT_EQ(state.position_rad[j], held);  // last value held
  for (std::size_t k = 0; k < torque.size(); ++k) {
    if (k != j) {
      EXPECT_EQ(state.valid[k], 1) << k;
      EXPECT_EQ(state.drive_state[k], hal::cia402::State::kOperationEnabled) << k;
    }
  }
  // Heartbeat consumer: 250 ms without a heartbeat.
  int c = limit;
  while (new_events(HalEventKind::kHeartbeatTimeout) == 0 && c < 400) (void)cycle(0.2 + 1e-3 * c++);
  EXPECT_EQ(new_events(HalEventKind::kHeartbeatTimeout), 1U);
  EXPECT_GE(c, rig->plan.heartbeat_timeout_ms - rig->plan.heartbeat_producer_ms);
  EXPECT_LE(c, rig->plan.heartbeat_timeout_ms + 2);
  // The node comes back. Cut off, it missed its RPDOs: its deadline monitoring (20 ms) faulted it
  // (its EMCY 0x8250 went nowhere), so the master sees the fault in the statusword.
  EXPECT_NE(rig->net->drive(j).error_register() & 0x10, 0);  // communication error
  rig->net->drive(j).faults.silent = false;
  for (int k = 0; k < 5; ++k) (void)cycle(0.6 + k * 1e-3);
  EXPECT_EQ(new_events(HalEventKind::kNodeRecovered), 1U);
  EXPECT_EQ(new_events(HalEventKind::kDriveFault), 1U);
  EXPECT_EQ(state.drive_state[j], hal::cia402::State::kFault);
  rig->hw->request_fault_reset();
  for (int k = 0; k < 10; ++k) (void)cycle(0.61 + k * 1e-3);
  EXPECT_EQ(state.drive_state[j], hal::cia402::State::kOperationEnabled);
}

TEST_P(EndToEnd, QuickStopThenDeactivate) {
  for (int c = 0; c < 50; ++c) ASSERT_EQ(cycle(c * 1e-3), hal::CycleStatus::kOk);
  rig->hw->quick_stop();
  for (int c = 0; c < 3; ++c) (void)cycle(0.05 + c * 1e-3);
  for (int c = 0; c < 5; ++c) (void)cycle(0.06 + c * 1e-3);  // upper body answers every 4th SYNC
  for (std::size_t j = 0; j < torque.size(); ++j) {
    EXPECT_EQ(state.drive_state[j], hal::cia402::State::kQuickStopActive) << rig->plan.joints[j].name;
    EXPECT_EQ(rig->net->drive(j).applied_torque_nm(), 0.0);
  }
  EXPECT_EQ(new_events(HalEventKind::kDriveFault), 0U);
  rig->hw->deactivate();
  EXPECT_FALSE(rig->hw->active());
  for (std::size_t j = 0; j < torque.size(); ++j) {
    EXPECT_EQ(rig->net->drive(j).state(), hal::cia402::State::kSwitchOnDisabled) << rig->plan.joints[j].name;
  }
  EXPECT_EQ(rig->hw->sync(), hal::CycleStatus::kNotActive);
}

std::string wire_name(const ::testing::TestParamInfo<Wire>& p) {
  return p.param == Wire::kInproc ? "Inproc" : "Vcan";
}
INSTANTIATE_TEST_SUITE_P(Wires, EndToEnd, ::testing::Values(Wire::kInproc, Wire::kVcan), wire_name);

}  // namespace
}  // namespace comand

// ---- Fault injection over the in-process bus: every fault the HAL claims, and the event it raises.
namespace comand {
namespace {

class FaultInjection : public ::testing::Test {
 protected:
  void SetUp() override {
    rig = std::make_unique<Rig>(Wire::kInproc);
    rig->boot();
    state = rig->hw->make_state();
    torque.assign(rig->plan.joints.size(), 0.0);
    for (int c = 0; c < 20; ++c) ASSERT_EQ(cycle(), hal::CycleStatus::kOk);
    for (std::size_t k = 0; k < hal::kHalEventKinds; ++k) counts0[k] = rig->hw->event_count(static_cast<HalEventKind>(k));
    hal::HalEvent e;
    while (rig->hw->poll_event(e)) {
    }
  }
  hal::CycleStatus cycle() {
    (void)rig->hw->sync();
    rig->step();
    const hal::CycleStatus st = rig->hw->read(state);
    (void)rig->hw->write(torque);
    return st;
  }
  std::uint64_t n(HalEventKind k) const { return rig->hw->event_count(k) - counts0[static_cast<std::size_t>(k)]; }
  hal::InprocEndpoint& master_end(std::size_t bus) { return static_cast<hal::InprocEndpoint&>(*rig->master_ends[bus]); }
  hal::InprocEndpoint& sim_end(std::size_t bus) { return static_cast<hal::InprocEndpoint&>(*rig->sim_ends[bus]); }
  bool find(HalEventKind k, hal::HalEvent& out) {
    hal::HalEvent e;
    while (rig->hw->poll_event(e)) {
      if (e.kind == k) {
        out = e;
        return true;
      }
    }
    return false;
  }

  std::unique_ptr<Rig> rig;
  hal::HardwareState state;
  std::vector<double> torque;
  std::array<std::uint64_t, hal::kHalEventKinds> counts0{};
};

// TPDOs carry no SYNC counter. Frames of cycle k that arrive after cycle k's read must not be
// taken as cycle k+1's samples (they are consumed before the next SYNC goes out).
TEST_F(FaultInjection, ALateTpdoIsNotTakenAsTheNextCyclesSample) {
  (void)rig->hw->sync();
  EXPECT_EQ(rig->hw->read(state), hal::CycleStatus::kIncomplete);  // the drives have not answered
  rig->step();                                                   // ... now they do, late
  (void)rig->hw->sync();                                             // cycle k+1
  EXPECT_EQ(rig->hw->read(state), hal::CycleStatus::kIncomplete);  // before its answers arrive
  for (std::size_t j = 0; j < state.fresh.size(); ++j) {
    EXPECT_EQ(state.fresh[j], 0) << "joint " << j << " took the late TPDO of the previous cycle";
  }
  EXPECT_FALSE(state.imu_fresh);
  rig->step();
  (void)rig->hw->write(torque);
  for (int c = 0; c < 5; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);  // back in step
  int every_cycle = 0;  // joints sampled at every SYNC (rate_divider 1) are fresh in each cycle
  for (std::size_t j = 0; j < state.fresh.size(); ++j) {
    if (rig->plan.joints[j].rate_divider != 1) continue;
    ++every_cycle;
    EXPECT_EQ(state.fresh[j], 1) << "joint " << j;
  }
  EXPECT_GT(every_cycle, 0);
}

// A joint with rate_divider n gets its command in one cycle of n and its drive keeps that torque
// in between: joint_commanded_in_cycle() says which cycles (the runtime's delay compensation
// replays the held torques, docs/walking.md).
TEST_F(FaultInjection, JointCommandedInCycleTellsWhichWriteReachesTheDrive) {
  const std::size_t nj = torque.size();
  std::vector<double> held(nj, 0.0);
  std::vector<int> commanded(nj, 0);
  constexpr int kCycles = 12;
  for (int c = 0; c < kCycles; ++c) {
    (void)rig->hw->sync();
    rig->step();  // the drives act on what the previous cycle's write sent
    if (c > 0) {
      for (std::size_t j = 0; j < nj; ++j) {
        EXPECT_NEAR(std::abs(rig->net->drive(j).applied_torque_nm()), std::abs(held[j]), 0.03)
            << rig->plan.joints[j].name << " cycle " << c;
      }
    }
    (void)rig->hw->read(state);
    for (std::size_t j = 0; j < nj; ++j) {
      torque[j] = 0.2 * (c + 1) * (j % 2 == 0 ? 1.0 : -1.0);
      if (rig->hw->joint_commanded_in_cycle(static_cast<int>(j))) {
        held[j] = torque[j];
        ++commanded[j];
      }
    }
    (void)rig->hw->write(torque);
  }
  int divided = 0;
  for (std::size_t j = 0; j < nj; ++j) {
    const int d = rig->plan.joints[j].rate_divider;
    EXPECT_EQ(commanded[j], kCycles / d) << rig->plan.joints[j].name;
    divided += d > 1 ? 1 : 0;
  }
  EXPECT_GT(divided, 0);  // the plan has joints at a divided rate
  EXPECT_FALSE(rig->hw->joint_commanded_in_cycle(-1));
  EXPECT_FALSE(rig->hw->joint_commanded_in_cycle(static_cast<int>(nj)));
}

// The IMU PDO carries int16 at 2e-3 m/s² (±65.5 m/s²): a harder impact is clipped by the sensor,
// and the HAL says which axes sit at the end of the range, so the estimator does not take the
// clipped value for the acceleration (docs/estimator.md).
TEST_F(FaultInjection, AClippedAccelerometerAxisIsFlagged) {
  for (int c = 0; c < 3; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  EXPECT_EQ(state.imu_acceleration_saturated, (std::array<bool, 3>{false, false, false}));
  rig->physics->imu.acceleration_m_s2 = {80.0, 65.0, -120.0};
  for (int c = 0; c < 3; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  ASSERT_TRUE(state.imu_fresh);
  EXPECT_NEAR(state.imu_acceleration_m_s2[0], 32767 * 2e-3, 1e-9);
  EXPECT_NEAR(state.imu_acceleration_m_s2[1], 65.0, 1e-3);  // inside the range: as measured
  EXPECT_NEAR(state.imu_acceleration_m_s2[2], -32768 * 2e-3, 1e-9);
  EXPECT_EQ(state.imu_acceleration_saturated, (std::array<bool, 3>{true, false, true}));
  rig->physics->imu.acceleration_m_s2 = {0.5, -0.25, 9.81};
  for (int c = 0; c < 3; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  EXPECT_EQ(state.imu_acceleration_saturated, (std::array<bool, 3>{false, false, false}));
}

// A dead master (no SYNC, no RPDO, no heartbeat): with free run on, the emulated robot keeps real
// time, every drive faults (RPDO deadline and master heartbeat) and applies zero torque.
TEST_F(FaultInjection, DeadMasterLetsTheDrivesFaultAndThePhysicsRunOn) {
  for (int c = 0; c < 20; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  rig->net->set_free_run_after(5 * kPeriodNs);
  const std::uint64_t steps0 = rig->net->steps();
  for (int k = 0; k < 200; ++k) {  // the master is gone: only time passes
    rig->t_ns += kPeriodNs;
    (void)rig->net->poll(rig->t_ns);
  }
  EXPECT_GE(rig->net->steps() - steps0, 190u);  // 200 ms, minus the 5 ms before free run
  EXPECT_GE(rig->net->free_run_steps(), 190u);
  for (std::size_t j = 0; j < rig->net->drive_count(); ++j) {
    // Fault Reaction Active (it completes to Fault at the drive's next SYNC): torque off.
    const hal::cia402::State st = rig->net->drive(j).state();
    EXPECT_TRUE(st == hal::cia402::State::kFaultReactionActive || st == hal::cia402::State::kFault)
        << j << ": " << hal::cia402::to_string(st);
    EXPECT_EQ(rig->net->drive(j).applied_torque_nm(), 0.0) << j;
  }
}

// A master that died (no SYNC, RPDO or heartbeat) left every drive in Fault; a new master (the
// daemon restarted by systemd's watchdog) boots the same drives: its activation resets the faults
// the drives latched before it and brings every drive to Operation Enabled.
TEST_F(FaultInjection, ANewMasterBootsDrivesTheDeadOneLeftInFault) {
  for (int k = 0; k < 200; ++k) {  // the master is gone: only time passes
    rig->t_ns += kPeriodNs;
    (void)rig->net->poll(rig->t_ns);
  }
  for (std::size_t j = 0; j < rig->net->drive_count(); ++j) {
    const hal::cia402::State st = rig->net->drive(j).state();
    ASSERT_TRUE(st == hal::cia402::State::kFaultReactionActive || st == hal::cia402::State::kFault)
        << j << ": " << hal::cia402::to_string(st);
  }
  // The new master on the same buses; the dead one is never called again (kept, not destroyed,
  // so that nothing of it reaches the buses).
  std::unique_ptr<hal::RobotHardware> dead = std::move(rig->hw);
  std::vector<hal::CanTransport*> m;
  for (auto& e : rig->master_ends) m.push_back(e.get());
  hal::RobotHardwareOptions o;
  o.clock = [this] { return rig->t_ns; };
  o.wait_hook = [this] { rig->step(); };
  rig->hw = std::make_unique<hal::RobotHardware>(rig->plan, m, o);
  rig->hw->configure();
  ASSERT_NO_THROW(rig->hw->activate());
  state = rig->hw->make_state();
  for (int c = 0; c < 5; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  for (std::size_t j = 0; j < rig->net->drive_count(); ++j) {
    EXPECT_EQ(state.drive_state[j], hal::cia402::State::kOperationEnabled) << j;
    EXPECT_EQ(rig->net->drive(j).state(), hal::cia402::State::kOperationEnabled) << j;
  }
}

// The master stops its heartbeat but keeps cycling: the drives' consumer (0x1016, 0x6007 = 1)
// faults every drive after master_heartbeat_timeout_ms although RPDOs keep coming.
TEST_F(FaultInjection, DrivesFaultWhenOnlyTheMasterHeartbeatStops) {
  ASSERT_GT(rig->plan.master_heartbeat_ms, 0);
  for (int c = 0; c < 20; ++c) EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  rig->hw->set_master_heartbeat(false);
  int cycles = 0;
  const int bound = rig->plan.master_heartbeat_timeout_ms + rig->plan.master_heartbeat_ms + 2;
  while (cycles < bound && n(HalEventKind::kDriveFault) < rig->plan.joints.size()) {
    (void)cycle();
    ++cycles;
  }
  EXPECT_EQ(n(HalEventKind::kDriveFault), rig->plan.joints.size()) << cycles << " cycles";
  for (std::size_t j = 0; j < rig->net->drive_count(); ++j) {
    EXPECT_GE(rig->net->drive(j).counters().heartbeats_lost, 1u) << j;
  }
}

TEST_F(FaultInjection, BusOffAndRestart) {
  master_end(1).inject_bus_state(hal::BusState::kBusOff);
  EXPECT_EQ(cycle(), hal::CycleStatus::kFault);
  EXPECT_EQ(n(HalEventKind::kBusOff), 1U);
  hal::HalEvent e;
  ASSERT_TRUE(find(HalEventKind::kBusOff, e));
  EXPECT_EQ(e.bus, 1);
  EXPECT_EQ(e.joint, -1);
  // Every drive on that bus goes missing; the other buses are unaffected.
  EXPECT_EQ(n(HalEventKind::kTpdoMissed), 3U);
  master_end(1).inject_bus_state(hal::BusState::kErrorActive);
  (void)cycle();
  EXPECT_EQ(n(HalEventKind::kBusRestarted), 1U);
}

TEST_F(FaultInjection, ErrorPassive) {
  master_end(2).inject_bus_state(hal::BusState::kErrorPassive);
  (void)cycle();
  EXPECT_EQ(n(HalEventKind::kErrorPassive), 1U);
}

TEST_F(FaultInjection, MalformedTpdoIsDroppedCountedAndRateLimited) {
  rig->net->drive(0).faults.malformed_tpdos = 3;
  for (int c = 0; c < 3; ++c) EXPECT_NE(cycle(), hal::CycleStatus::kOk);
  EXPECT_EQ(n(HalEventKind::kMalformedFrame), 3U);  // every frame counted
  EXPECT_EQ(n(HalEventKind::kTpdoMissed), 3U);      // its data never used
  hal::HalEvent e;
  ASSERT_TRUE(find(HalEventKind::kMalformedFrame, e));
  EXPECT_EQ(e.joint, 0);
  EXPECT_FALSE(find(HalEventKind::kMalformedFrame, e));  // one event, not three
  EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
}

TEST_F(FaultInjection, FrameFromAnUnknownNodeIsMalformed) {
  hal::CanFrame f;
  f.id = 0x180 + 99;
  f.len = 2;
  ASSERT_EQ(sim_end(0).send(f), hal::CanStatus::kOk);
  EXPECT_EQ(cycle(), hal::CycleStatus::kOk);
  EXPECT_EQ(n(HalEventKind::kMalformedFrame), 1U);
}

TEST_F(FaultInjection, HeartbeatTimeoutAlone) {
  rig->net->drive(4).faults.heartbeat_stopped = true;
  int c = 0;
  while (n(HalEventKind::kHeartbeatTimeout) == 0 && c < 400) {
    (void)cycle();
    ++c;
  }
  EXPECT_EQ(n(HalEventKind::kHeartbeatTimeout), 1U);
  EXPECT_EQ(n(HalEventKind::kTpdoMissed), 0U);
  hal::HalEvent e;
  ASSERT_TRUE(find(HalEventKind::kHeartbeatTimeout, e));
  EXPECT_EQ(e.joint, 4);
  EXPECT_EQ(cycle(), hal::CycleStatus::kFault);
}

TEST_F(FaultInjection, RpdoTimeoutFaultsTheDriveWithEmcy8250) {
  master_end(0).inject_tx_full(true);  // the master's commands to bus 0 are dropped, not queued
  for (int c = 0; c < 25; ++c) (void)cycle();
  EXPECT_GE(n(HalEventKind::kTxDropped), 3U);
  master_end(0).inject_tx_full(false);
  for (int c = 0; c < 3; ++c) (void)cycle();
  EXPECT_EQ(n(HalEventKind::kEmcy), 3U);  // the three drives on bus 0
  EXPECT_EQ(n(HalEventKind::kDriveFault), 3U);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(rig->hw->last_emcy(j).error_code, 0x8250);
}

TEST_F(FaultInjection, RxOverflow) {
  // Flood the master's queue on bus 3 from the emulation side (more than its 512 frames).
  hal::CanFrame f;
  f.id = 0x700 + 10;
  f.len = 1;
  f.data[0] = 0x05;
  for (int i = 0; i < 600; ++i) ASSERT_EQ(sim_end(3).send(f), hal::CanStatus::kOk);
  (void)cycle();
  EXPECT_EQ(n(HalEventKind::kRxOverflow), 1U);
  hal::HalEvent e;
  ASSERT_TRUE(find(HalEventKind::kRxOverflow, e));
  EXPECT_EQ(e.bus, 3);
  EXPECT_GT(e.code, 0U);
}

TEST_F(FaultInjection, UnexpectedRebootOfANode) {
  rig->net->drive(9).power_on(rig->t_ns);
  for (int c = 0; c < 6; ++c) (void)cycle();
  EXPECT_EQ(n(HalEventKind::kNodeRebooted), 1U);
  EXPECT_EQ(n(HalEventKind::kNodeLost), 1U);  // pre-operational after boot: no more TPDOs
}

TEST_F(FaultInjection, DriveFaultIsReportedOnTheIMUToo) {
  rig->net->imu()->inject_fault(0x5000);
  (void)cycle();
  hal::HalEvent e;
  ASSERT_TRUE(find(HalEventKind::kEmcy, e));
  EXPECT_EQ(e.joint, hal::kImuJoint);
  EXPECT_EQ(e.code & 0xFFFF, 0x5000U);
}

TEST(Configure, MissingNodeFailsBootWithItsName) {
  Rig rig(Wire::kInproc);
  rig.net->drive(5).faults.silent = true;
  rig.net->power_on(rig.t_ns);
  try {
    rig.hw->configure();
    FAIL() << "configure must fail";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("node 6 (joint LAnkSag)"), std::string::npos) << msg;
    EXPECT_NE(msg.find("boot"), std::string::npos) << msg;
  }
}

TEST(Configure, NodeAnsweringNoSdoTimesOut) {
  Rig rig(Wire::kInproc);
  rig.net->power_on(rig.t_ns);
  // A node that boots but then goes quiet: the first SDO of the configuration times out.
  rig.hw = nullptr;
  std::vector<hal::CanTransport*> m;
  for (auto& e : rig.master_ends) m.push_back(e.get());
  hal::RobotHardwareOptions o;
  bool silenced = false;
  o.clock = [&rig] { return rig.t_ns; };
  o.wait_hook = [&] {
    rig.step();
    if (!silenced && rig.net->drive(2).counters().boots >= 2) {
      rig.net->drive(2).faults.silent = true;  // booted after the NMT reset, then silent
      silenced = true;
    }
  };
  hal::RobotHardware hw(rig.plan, m, o);
  try {
    hw.configure();
    FAIL() << "configure must fail";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("node 3 (joint LHipYaw)"), std::string::npos) << msg;
    EXPECT_NE(msg.find("timed out"), std::string::npos) << msg;
    EXPECT_NE(msg.find("0x05040000"), std::string::npos) << msg;
  }
}

TEST(Configure, PlanAboveHundredPercentIsRefused) {
  hal::BusPlan plan = hal::load_bus_plan(comand::test::source_dir() / "config/hal/coman_sim.yaml");
  for (auto& b : plan.buses) b.data_bitrate = 0.0;  // classic CAN: far too slow for this plan
  std::vector<std::unique_ptr<hal::InprocBus>> buses;
  std::vector<std::unique_ptr<hal::InprocEndpoint>> ends;
  std::vector<hal::CanTransport*> m;
  for (const auto& b : plan.buses) {
    buses.push_back(std::make_unique<hal::InprocBus>(b.name));
    ends.push_back(buses.back()->open());
    m.push_back(ends.back().get());
  }
  try {
    hal::RobotHardware hw(plan, m);
    FAIL() << "must refuse";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("exceeds 100 %"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace comand
