// Fault handling of the daemon runtime end to end (daemon/runtime_cycle.cpp, docs/safety-faults.md),
// in lockstep on the in-process simulator: every fault the supervisor claims, injected through the
// emulated drives, the IMU, the CAN buses or the runtime's test hooks; level-triggered HAL faults
// that refuse a re-arm while their cause is present; zero torque for lost joints; non-finite
// torques; held torques; the windowed deadline rule and the stall detector; estop during boot;
// arming with a timeout and a reason; the live estimate while damping; the SIGTERM sequence.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>

#include "daemon/control_handler.hpp"
#include "daemon/runtime.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/inproc_bus.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"
#include "sim/world.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon {
namespace {

using S = SupervisorState;

DaemonConfig sim_config(bool auto_arm = true) {
  DaemonConfig c = load_daemon_config(test::source_dir() / "config/comand/sim.yaml");
  c.telemetry.enabled = false;
  c.auto_arm = auto_arm;
  return c;
}

RuntimeOptions lockstep() {
  RuntimeOptions o;
  o.lockstep = true;
  o.telemetry = false;
  return o;
}

template <class Pred>
int run_until(Runtime& rt, Pred pred, int max) {
  int n = 0;
  while (n < max && !pred()) {
    rt.cycle();
    ++n;
  }
  return n;
}

void run(Runtime& rt, int n) {
  for (int i = 0; i < n; ++i) rt.cycle();
}

std::string describe(Runtime& rt) {
  const RuntimeStatus s = rt.status();
  (void)rt.service();
  return std::string("state ") + to_string(s.state) + ", fault " + to_string(rt.supervisor().last_fault()) +
         ", hal_fault " + to_string(s.hal_fault) + " (joint " + std::to_string(s.hal_fault_joint) +
         "), arm blocker " + to_string(s.arm_blocker) + " (joint " + std::to_string(s.arm_blocker_joint) +
         "), refused " + std::to_string(s.arm_refused);
}

void arm(Runtime& rt) {
  rt.boot();
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  ASSERT_EQ(rt.supervisor().state(), S::kStanding) << to_string(rt.supervisor().last_fault());
}

int arm_timeout_cycles(const Runtime& rt) {
  return static_cast<int>(std::lround(rt.config().supervisor.arm_timeout_s / rt.config().period_s));
}

// Damps on `cause` within `max` cycles of the injection; returns the cycles it took.
int expect_damping(Runtime& rt, FaultCause cause, int max) {
  const int n = run_until(rt, [&] { return rt.supervisor().state() == S::kDamping; }, max);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), cause)
      << to_string(rt.supervisor().last_fault()) << " instead of " << to_string(cause);
  return n;
}

// A reset while the cause is still there is refused after arm_timeout_s, with the reason.
void expect_reset_refused(Runtime& rt, ArmBlocker blocker) {
  ASSERT_FALSE(rt.request_reset());
  rt.cycle();
  EXPECT_TRUE(rt.status().arm_pending);
  run(rt, arm_timeout_cycles(rt) + 2);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  const RuntimeStatus s = rt.status();
  EXPECT_FALSE(s.arm_pending);
  EXPECT_TRUE(s.arm_refused);
  EXPECT_EQ(s.arm_blocker, blocker) << to_string(s.arm_blocker);
}

TEST(RuntimeFaults, MissingHeartbeatDampsAndRefusesReArmUntilItIsBack) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.drives()->drive(4).faults.heartbeat_stopped = true;
  // 250 ms heartbeat timeout (coman_sim.yaml), producer every 100 ms.
  const int n = expect_damping(rt, FaultCause::kHeartbeatTimeout, 500);
  std::printf("heartbeat stopped: damping after %d cycles\n", n);
  EXPECT_LE(n, 260);  // 250 ms timeout after the last heartbeat, which came at most 100 ms before
  EXPECT_EQ(rt.status().hal_fault, FaultCause::kHeartbeatTimeout);
  EXPECT_EQ(rt.status().hal_fault_joint, 4);
  // The timeout event fired once; the condition persists: no re-arm while it lasts.
  expect_reset_refused(rt, ArmBlocker::kHalFault);
  EXPECT_EQ(rt.status().arm_blocker_joint, 4);
  // `comanctl status` says why.
  const nlohmann::json j = status_json(rt);
  EXPECT_EQ(j["arm"]["refused"], true);
  EXPECT_EQ(j["arm"]["blocker"], "hal_fault");
  EXPECT_EQ(j["arm"]["joint"], 4);
  EXPECT_EQ(j["hal_fault"]["cause"], "heartbeat_timeout");
  EXPECT_EQ(j["estimate"]["valid"], true);
  rt.drives()->drive(4).faults.heartbeat_stopped = false;
  run(rt, 150);  // the next heartbeat clears the condition
  EXPECT_EQ(rt.status().hal_fault, FaultCause::kNone);
  // Now the reset arms (the damped robot has collapsed meanwhile: arming is where it ends).
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kArming; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kArming) << describe(rt);
  EXPECT_FALSE(rt.status().arm_refused);
}

TEST(RuntimeFaults, BusOffDampsInItsCycleAndRefusesReArmUntilRestarted) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.simulator()->endpoint(0, 0).inject_bus_state(hal::BusState::kBusOff);
  EXPECT_EQ(expect_damping(rt, FaultCause::kBusOff, 5), 1);
  EXPECT_EQ(rt.status().hal_fault, FaultCause::kBusOff);
  expect_reset_refused(rt, ArmBlocker::kHalFault);
  rt.simulator()->endpoint(0, 0).inject_bus_state(hal::BusState::kErrorActive);
  run(rt, 5);
  // The bus is back; its drives faulted meanwhile (no RPDO for 20 ms): the reset clears that.
  EXPECT_NE(rt.status().hal_fault, FaultCause::kBusOff);
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kArming; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kArming) << describe(rt);
}

TEST(RuntimeFaults, ImuEmcyDampsAndTheImuIsNotUsedWhileItReportsAnError) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.drives()->imu()->inject_fault(0x5000);  // device hardware
  EXPECT_LE(expect_damping(rt, FaultCause::kImuFault, 5), 2);
  run(rt, 20);
  const RuntimeStatus s = rt.status();
  EXPECT_EQ(s.hal_fault, FaultCause::kImuFault);
  EXPECT_EQ(s.hal_fault_joint, hal::kImuJoint);
  expect_reset_refused(rt, ArmBlocker::kHalFault);
}

TEST(RuntimeFaults, DriveFaultAndLostNodeNameTheirCause) {
  {
    Runtime rt(sim_config(), lockstep());
    arm(rt);
    rt.drives()->drive(3).inject_fault(0x2310);
    EXPECT_LE(expect_damping(rt, FaultCause::kDriveFault, 5), 2);
    EXPECT_EQ(rt.status().hal_fault_joint, 3);
  }
  {
    Runtime rt(sim_config(), lockstep());
    arm(rt);
    rt.drives()->drive(7).faults.silent = true;
    // Declared lost after tpdo_miss_limit (5) missed TPDOs.
    EXPECT_LE(expect_damping(rt, FaultCause::kNodeLost, 20), 6);
  }
}

TEST(RuntimeFaults, LostHalEventsAreAFault) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  // 300 EMCY frames in one cycle from drive 0's node: more than the HAL's event queue holds.
  const std::uint8_t node = rt.bus_plan().joints[0].node;
  const auto bus = static_cast<std::size_t>(rt.bus_plan().joints[0].bus);
  hal::canopen::Emcy e;
  e.error_code = 0xff00;  // manufacturer specific: reported, not a fault by itself
  for (int i = 0; i < 300; ++i) {
    ASSERT_EQ(rt.simulator()->endpoint(1, bus).send(hal::canopen::make_emcy(node, e)), hal::CanStatus::kOk);
  }
  rt.cycle();
  EXPECT_GT(rt.hardware().events_dropped(), 0u);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kHalEventsLost);
}

TEST(RuntimeFaults, LostJointGetsZeroTorqueWhileTheOthersAreDamped) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  run(rt, 1500);  // walking: every joint moves
  const std::size_t lost = 7;
  rt.drives()->drive(lost).faults.silent = true;
  expect_damping(rt, FaultCause::kNodeLost, 20);
  const auto tau = rt.commanded_torque();
  // Its velocity is a held, stale value: no −kd·q̇ from it.
  EXPECT_EQ(tau[lost], 0.0);
  int damped = 0;
  for (std::size_t j = 0; j < tau.size(); ++j) {
    EXPECT_LE(std::abs(tau[j]), rt.config().damping.max_torque_nm);
    if (j != lost && tau[j] != 0.0) ++damped;
  }
  EXPECT_GT(damped, 10);
}

TEST(RuntimeFaults, NonFiniteTorqueIsNeverWrittenAndDampsInItsCycle) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.inject_invalid_torque();
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kInvalidTorque);
  for (const double t : rt.commanded_torque()) EXPECT_TRUE(std::isfinite(t));
  EXPECT_EQ(rt.status().invalid_torques, 1u);
  EXPECT_EQ(rt.hardware().event_count(hal::HalEventKind::kInvalidTorque), 0u);
}

TEST(RuntimeFaults, HalNeverSendsANonFiniteTorque) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  std::vector<double> tau(rt.commanded_torque().begin(), rt.commanded_torque().end());
  tau[2] = std::numeric_limits<double>::quiet_NaN();
  tau[5] = std::numeric_limits<double>::infinity();
  (void)rt.hardware().sync();
  (void)rt.hardware().write(tau);
  EXPECT_EQ(rt.hardware().event_count(hal::HalEventKind::kInvalidTorque), 2u);
}

TEST(RuntimeFaults, AFailedCycleHoldsTheTorqueOnceThenDamps) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  run(rt, 1000);
  const std::vector<double> before(rt.commanded_torque().begin(), rt.commanded_torque().end());
  rt.inject_qp_failures(2);
  rt.cycle();  // first failure: held
  const std::vector<double> held(rt.commanded_torque().begin(), rt.commanded_torque().end());
  EXPECT_EQ(held, before);
  rt.cycle();  // second failure: not held any more
  EXPECT_EQ(rt.supervisor().state(), S::kWalking);  // below the streak limit
  const auto tau = rt.commanded_torque();
  double diff = 0.0;
  for (std::size_t j = 0; j < tau.size(); ++j) {
    EXPECT_LE(std::abs(tau[j]), rt.config().damping.max_torque_nm) << j;
    diff = std::max(diff, std::abs(tau[j] - before[j]));
  }
  EXPECT_GT(diff, 1.0);  // the leg torques of the walk (tens of N m) are gone
  EXPECT_EQ(rt.status().held_cycles, 1u);
  run(rt, 5);
  EXPECT_EQ(rt.supervisor().state(), S::kWalking);  // and the controller takes over again
}

TEST(RuntimeFaults, ScatteredDeadlineMissesTripTheWindowRule) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const SupervisorLimits& l = rt.config().supervisor;
  ASSERT_LT(l.deadline_window_misses * 2, l.deadline_window_cycles);
  // Every other cycle late: never two in a row.
  int cycles = 0;
  while (cycles < l.deadline_window_cycles && rt.supervisor().state() == S::kStanding) {
    rt.cycle(0, cycles % 2 == 0);
    ++cycles;
  }
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kDeadlineWindow);
  EXPECT_EQ(cycles, 2 * l.deadline_window_misses - 1);
}

TEST(RuntimeFaults, AStalledProcessDampsAtItsNextCycle) {
  std::int64_t now = 1'000'000'000;
  RuntimeOptions o = lockstep();
  o.stall_clock = [&now] { return now; };
  Runtime rt(sim_config(), o);
  rt.boot();
  auto tick = [&] {
    now += 1'000'000;
    rt.cycle();
  };
  for (int i = 0; i < 3000 && rt.supervisor().state() != S::kStanding; ++i) tick();
  ASSERT_EQ(rt.supervisor().state(), S::kStanding);
  for (int i = 0; i < 100; ++i) tick();
  ASSERT_EQ(rt.supervisor().state(), S::kStanding);
  // SIGSTOP for 3 s inside a cycle: the RT loop wakes with a small latency and one overrun.
  now += 3'000'000'000;
  rt.cycle(20'000, true);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kStall);
  EXPECT_NEAR(rt.status().max_stall_s, 3.0, 1e-3);
}

TEST(RuntimeFaults, ALateWakeUpIsAStall) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  rt.cycle(static_cast<std::int64_t>(rt.config().supervisor.stall_timeout_s * 0.5e9), false);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);
  rt.cycle(3'000'000'000, false);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kStall);
}

TEST(RuntimeFaults, EstopBeforeOrDuringBootAbortsItWithTheDrivesDisabled) {
  Runtime rt(sim_config(), lockstep());
  ASSERT_FALSE(rt.request_estop());
  EXPECT_THROW(rt.boot(), std::runtime_error);
  EXPECT_EQ(rt.supervisor().state(), S::kEstop);
  EXPECT_EQ(rt.status().state, S::kInit);  // no cycle ran
  for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
    EXPECT_NE(rt.drives()->drive(j).state(), hal::cia402::State::kOperationEnabled) << j;
  }
}

TEST(RuntimeFaults, StatusShowsALiveEstimateWhileDamping) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  run(rt, 200);
  rt.drives()->drive(0).inject_fault(0x2310);
  expect_damping(rt, FaultCause::kDriveFault, 5);
  const RuntimeStatus at_fault = rt.status();
  ASSERT_TRUE(at_fault.estimate_valid);
  run(rt, 1500);  // the damped robot collapses
  const RuntimeStatus later = rt.status();
  EXPECT_TRUE(later.estimate_valid);
  const double moved = std::abs(later.com[2] - at_fault.com[2]) +
                       std::abs(later.tilt_deg - at_fault.tilt_deg) * 0.01;
  EXPECT_GT(moved, 0.02) << "com z " << at_fault.com[2] << " -> " << later.com[2] << ", tilt "
                         << at_fault.tilt_deg << " -> " << later.tilt_deg;
}

// The drives watch the master (0x1016 consumer, 0x6007 = fault): when its heartbeat stops while
// RPDOs still arrive, every drive faults within master_heartbeat_timeout_ms.
TEST(RuntimeFaults, DrivesFaultWhenTheMasterHeartbeatStops) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const hal::BusPlan& plan = rt.bus_plan();
  ASSERT_GT(plan.master_heartbeat_ms, 0);
  rt.hardware().set_master_heartbeat(false);
  const int bound = plan.master_heartbeat_timeout_ms + plan.master_heartbeat_ms + 2;
  int n = 0;
  auto all_faulted = [&] {
    for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
      if (rt.drives()->drive(j).state() != hal::cia402::State::kFault) return false;
    }
    return true;
  };
  while (n < bound && !all_faulted()) {
    rt.cycle();
    ++n;
  }
  std::printf("master heartbeat stopped: every drive in Fault after %d cycles\n", n);
  EXPECT_TRUE(all_faulted()) << n << " cycles";
  for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
    EXPECT_EQ(rt.drives()->drive(j).applied_torque_nm(), 0.0) << j;
    EXPECT_GE(rt.drives()->drive(j).counters().heartbeats_lost, 1u) << j;
  }
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kDriveFault);
}

TEST(RuntimeFaults, ShutdownStopsStandsThenRampsTheTorqueDown) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  ASSERT_FALSE(rt.request_walk({0.2, 0.0, 0.0}));
  run(rt, 3000);
  ASSERT_EQ(rt.supervisor().state(), S::kWalking);
  rt.request_shutdown();
  const SupervisorLimits& l = rt.config().supervisor;
  const int bound =
      static_cast<int>((l.shutdown_stand_timeout_s + l.shutdown_ramp_s) / rt.config().period_s) + 10;
  bool stood = false;
  int n = 0;
  for (; n < bound && !rt.shutdown_done(); ++n) {
    rt.cycle();
    const RuntimeStatus s = rt.status();
    if (s.shutdown == ShutdownPhase::kStopping) {
      // Stopping: still the controller, walking to a stand; no fault.
      ASSERT_TRUE(controller_active(s.state)) << to_string(s.state) << " " << to_string(s.fault);
    }
    if (s.shutdown == ShutdownPhase::kRampDown && !stood) {
      stood = true;
      EXPECT_EQ(s.state, S::kStanding);  // the ramp starts only once standing
      EXPECT_EQ(s.command[0], 0.0);
      double max_tau = 0.0;
      for (const double t : rt.commanded_torque()) max_tau = std::max(max_tau, std::abs(t));
      EXPECT_GT(max_tau, 5.0);  // still carrying the robot
    }
  }
  std::printf("shutdown from walking at 0.2 m/s: done after %d cycles (%.3f s)\n", n,
              n * rt.config().period_s);
  EXPECT_TRUE(rt.shutdown_done()) << n << " cycles";
  EXPECT_TRUE(stood);
  EXPECT_EQ(rt.status().shutdown, ShutdownPhase::kDone);
  // Done: zero torque (the controller's output scaled to 0), unless a fault took over meanwhile.
  if (controller_active(rt.supervisor().state())) {
    for (const double t : rt.commanded_torque()) EXPECT_EQ(t, 0.0);
  }
}

}  // namespace
}  // namespace comand::daemon
