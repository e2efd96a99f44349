// Fault handling of the daemon runtime end to end (daemon/runtime_cycle.cpp, docs/safety.md
// "Fault handling"), in lockstep on the in-process simulator: every fault the supervisor claims,
// injected through the emulated drives, the IMU, the CAN buses, the physics (a push that topples
// the robot), the runtime's fault-injection requests (daemon/fault_injector.*, `comanctl fault`)
// or its test hooks; level-triggered HAL faults that refuse a re-arm while their cause is present;
// zero torque for lost joints; non-finite torques; held torques; the windowed deadline rule and
// the stall detector; estop during boot; arming with a timeout and a reason; the live estimate
// while damping; the SIGTERM sequence.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <ostream>

#include "daemon/control_handler.hpp"
#include "daemon/runtime.hpp"
#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/inproc_bus.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"
#include "sim/scenario.hpp"
#include "sim/world.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"
#include "tests/support/runtime_fixture.hpp"

namespace comand::daemon {
namespace {

using namespace comand::daemon::test;  // NOLINT: the shared runtime fixture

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
  expect_damping_torques_applied(rt, {});  // its TPDOs still arrive: it is damped too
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
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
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
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
  EXPECT_EQ(rt.status().invalid_torques, 1u);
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
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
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
  expect_damping_torques_applied(rt, {});
  expect_reset_recovers_to_standing(rt);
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


// ---------------------------------------------------------------- faults injected on request
// Runtime::request_fault() (`comanctl fault`, testing.fault_injection) end to end: each fault
// damps with its cause within its bound, the torques written (and applied by the drives) are
// damping torques with 0 on the faulted joint, a reset is refused while the cause is present,
// and once it is gone a reset re-arms to standing. The gantry holds the robot once it damps, so
// that the re-arm starts from a standing pose.

namespace injected {

struct Case {
  const char* kind;
  const char* target;        // "" for none; "@imu" for the IMU's name in the plan
  FaultCause cause;
  int max_cycles;            // damping within this many cycles of the request
  std::array<int, 3> zero;  // plan joints that must get 0 torque (-1: none)
  bool cleared_by_reset;     // the reset itself ends it (drive fault: the fault-reset edge)
  // HAL condition left once the injection is cleared (bus off: its drives faulted meanwhile on
  // their RPDO deadline; the reset clears that).
  FaultCause after_clear = FaultCause::kNone;
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.kind << " " << c.target; }

std::string target_of(const Runtime& rt, const Case& c) {
  if (std::string(c.target) == "@imu") return rt.bus_plan().imu.name;
  return c.target;
}

class InjectedFaults : public ::testing::TestWithParam<Case> {};

TEST_P(InjectedFaults, DampWriteDampingTorquesAndRecoverByReset) {
  const Case& c = GetParam();
  Runtime rt(sim_config(true, true), lockstep());
  arm(rt);
  run(rt, 100);
  ASSERT_EQ(rt.status().injected_faults, 0);
  ASSERT_FALSE(rt.request_fault(c.kind, target_of(rt, c))) << c.kind;
  {
    comand::test::AllocationCounter counter;  // the injection layer is real-time code too
    rt.cycle();
    EXPECT_EQ(counter.count(), 0u);
  }
  const int n = 1 + expect_damping(rt, c.cause, c.max_cycles - 1);
  rt.simulator()->hold();
  std::printf("injected %s: damping (%s) after %d cycles\n", c.kind, to_string(c.cause), n);
  EXPECT_LE(n, c.max_cycles);
  EXPECT_EQ(rt.status().injected_faults, 1);
  // The HAL writes 0 for the faulted joints from the damping cycle on.
  for (const int j : c.zero) {
    if (j >= 0) {
      EXPECT_EQ(rt.commanded_torque()[static_cast<std::size_t>(j)], 0.0) << j;
    }
  }
  // What the drives apply: 0 at once where the RPDO reaches them; behind a bus off the last
  // torque until their own RPDO deadline faults them (rpdo_timeout_ms, 20 cycles).
  auto zero_applied = [&] {
    for (const int j : c.zero) {
      if (j >= 0 && rt.drives()->drive(static_cast<std::size_t>(j)).applied_torque_nm() != 0.0) return false;
    }
    return true;
  };
  const int bound = std::string(c.kind) == "bus_off" ? rt.bus_plan().rpdo_timeout_ms + 2 : 1;
  const int m = run_until(rt, zero_applied, bound);
  EXPECT_TRUE(zero_applied()) << "after " << m << " cycles";
  std::printf("  faulted joints apply 0 N m %d cycles after the damping cycle\n", m);
  expect_damping_torques_applied(rt, {});
  run(rt, 50);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);  // latched
  if (!c.cleared_by_reset) {
    expect_reset_refused(rt, ArmBlocker::kHalFault);
    ASSERT_FALSE(rt.request_fault("clear", ""));
    run(rt, 150);  // a heartbeat period: every condition is gone
    EXPECT_EQ(rt.status().injected_faults, 0);
    EXPECT_EQ(rt.status().hal_fault, c.after_clear) << describe(rt);
  }
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
  EXPECT_EQ(rt.status().injected_faults, 0);
  for (std::size_t j = 0; j < rt.drives()->drive_count(); ++j) {
    EXPECT_EQ(rt.drives()->drive(j).state(), hal::cia402::State::kOperationEnabled) << j;
  }
}

// Plan joints (config/hal/coman_classic.yaml, sim.yaml's plan): 0 LHipSag (bus leg_01), 9
// RKneeSag (leg_10), 12-14 WaistLat, WaistSag, WaistYaw (upper_1, 250 Hz: three drives on one bus).
INSTANTIATE_TEST_SUITE_P(
    Runtime, InjectedFaults,
    ::testing::Values(Case{"drive_fault", "RKneeSag", FaultCause::kDriveFault, 2, {9, -1, -1}, true},
                      Case{"silence", "LHipSag", FaultCause::kNodeLost, 6, {0, -1, -1}, false},
                      Case{"bus_off", "upper_1", FaultCause::kBusOff, 2, {12, 13, 14}, false, FaultCause::kDriveFault},
                      Case{"imu_fault", "", FaultCause::kImuFault, 2, {-1, -1, -1}, false},
                      Case{"silence", "@imu", FaultCause::kNodeLost, 6, {-1, -1, -1}, false}),
    [](const ::testing::TestParamInfo<Case>& i) {
      std::string n = std::string(i.param.kind) + "_" + (i.param.target[0] == '@' ? "imu" : i.param.target);
      for (char& ch : n) {
        if (ch == '-') ch = '_';
      }
      return n;
    });

}  // namespace injected

TEST(FaultInjection, RefusedUnlessTheConfigurationEnablesTesting) {
  Runtime rt(sim_config(true, false), lockstep());
  arm(rt);
  const auto r = rt.request_fault("drive_fault", "RKneeSag");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "wrong_state");
  EXPECT_NE(r->message.find("testing: {fault_injection: true}"), std::string::npos) << r->message;
  EXPECT_NE(r->message.find("sim.yaml"), std::string::npos) << r->message;
  run(rt, 20);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);  // nothing was injected
  // Through the control protocol: the same refusal; status has no testing section.
  const RequestHandler h = make_runtime_handler(rt);
  const nlohmann::json resp = respond(R"({"cmd":"fault","args":{"kind":"bus_off","target":"leg_01"}})", {}, h);
  EXPECT_EQ(resp["ok"], false);
  EXPECT_EQ(resp["error"]["code"], "wrong_state");
  EXPECT_FALSE(status_json(rt).contains("testing"));
  EXPECT_FALSE(DaemonConfig{}.testing.fault_injection);  // off by default
}

TEST(FaultInjection, BadRequestsNameWhatIsExpected) {
  Runtime rt(sim_config(true, true), lockstep());
  arm(rt);
  auto r = rt.request_fault("drive_fault", "Knee");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->code, "invalid_argument");
  EXPECT_NE(r->message.find("'Knee' is not a joint"), std::string::npos) << r->message;
  EXPECT_NE(r->message.find("RKneeSag"), std::string::npos) << r->message;
  r = rt.request_fault("bus_off", "legs_z");
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("not a bus"), std::string::npos) << r->message;
  EXPECT_NE(r->message.find("leg_01"), std::string::npos) << r->message;
  r = rt.request_fault("melt", "");
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("unknown kind 'melt'"), std::string::npos) << r->message;
  r = rt.request_fault("clear", "LHipSag");
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("takes no target"), std::string::npos) << r->message;
  r = rt.request_fault("silence", "LHipSag", 0x5000);
  ASSERT_TRUE(r);
  EXPECT_NE(r->message.find("code is only for imu_fault"), std::string::npos) << r->message;
  const RequestHandler h = make_runtime_handler(rt);
  const nlohmann::json bad_code = respond(R"({"cmd":"fault","args":{"kind":"imu_fault","code":1.5}})", {}, h);
  EXPECT_EQ(bad_code["error"]["code"], "invalid_argument");
  const nlohmann::json bad_type = respond(R"({"cmd":"fault","args":{"kind":3}})", {}, h);
  EXPECT_EQ(bad_type["ok"], false);
  run(rt, 20);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding);  // none of these injected anything
  // A good one through the protocol is accepted and acted on in the next cycle.
  const nlohmann::json ok = respond(R"({"cmd":"fault","args":{"kind":"imu_fault","code":20480}})", {}, h);
  ASSERT_EQ(ok["ok"], true) << ok.dump();
  rt.cycle();
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kImuFault);
  EXPECT_EQ(status_json(rt)["testing"]["injected_faults"], 1);
  EXPECT_EQ(rt.hardware().last_emcy(hal::kImuJoint).error_code, 0x5000);
}

// An IMU sending a zero quaternion without any EMCY: the HAL cannot tell, the controller's
// estimator refuses the input; estimator_failure_streak failed cycles damp.
TEST(FaultInjection, GarbageImuDataIsAnEstimatorFailureStreak) {
  Runtime rt(sim_config(true, true), lockstep());
  arm(rt);
  const int limit = rt.config().supervisor.estimator_failure_streak;
  ASSERT_FALSE(rt.request_fault("imu_bad_data", ""));
  for (int i = 1; i < limit; ++i) {
    rt.cycle();
    ASSERT_EQ(rt.supervisor().state(), S::kStanding) << "cycle " << i;
  }
  rt.cycle();
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kEstimatorFailure);
  EXPECT_EQ(rt.status().estimator_failures, static_cast<std::uint64_t>(limit));
  rt.simulator()->hold();
  expect_damping_torques_applied(rt, {});
  // The monitoring estimator refuses it too: no estimate shown as valid.
  EXPECT_FALSE(rt.status().estimate_valid);
  // A reset while the IMU sends garbage: the controller cannot start from it.
  ASSERT_FALSE(rt.request_reset());
  run(rt, 5);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kControllerReset) << describe(rt);
  ASSERT_FALSE(rt.request_fault("clear", ""));
  run(rt, 5);
  EXPECT_TRUE(rt.status().estimate_valid);
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
}

// ---------------------------------------------------------------- faults of the robot itself

// A shove the robot cannot stand through (300 N on the torso for 0.3 s): the estimated tilt
// passes max_tilt_deg and the supervisor damps in that very cycle, on tilt.
TEST(RuntimeFaults, FallingOverDampsOnTiltInTheCycleTheLimitIsPassed) {
  sim::Scenario sc = sim::load_scenario(comand::test::source_dir() / "config/scenarios/stand_flat.yaml");
  sim::Push p;
  p.start_s = 0.5;
  p.duration_s = 0.3;
  p.link = "DWYTorso";
  p.force_n = 300.0;
  p.direction = {0.0, 1.0, 0.0};
  sc.pushes.push_back(p);
  RuntimeOptions o = lockstep();
  o.scenario = &sc;
  Runtime rt(sim_config(), o);
  arm(rt);
  const double limit = rt.config().supervisor.max_tilt_deg;
  double tilt_before = 0.0;
  int n = 0;
  for (; n < 5000 && rt.supervisor().state() == S::kStanding; ++n) {
    tilt_before = rt.status().tilt_deg;
    rt.cycle();
  }
  ASSERT_EQ(rt.supervisor().state(), S::kDamping) << n << " cycles";
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kTilt) << to_string(rt.supervisor().last_fault());
  EXPECT_LE(tilt_before, limit);  // the cycle before was within the limit
  EXPECT_GT(rt.status().tilt_deg, limit);
  std::printf("300 N push: tilt %.1f -> %.1f deg, damping after %d cycles\n", tilt_before,
              rt.status().tilt_deg, n);
  expect_damping_torques_applied(rt, {});
  run(rt, 100);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);  // latched: nothing re-arms a fallen robot
  // A reset of the fallen robot starts arming, and the tilt damps it again at once.
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() != S::kDamping; }, arm_timeout_cycles(rt));
  run(rt, 2);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), FaultCause::kTilt);
}

// A node that reboots by itself (NMT reset from somewhere else on the bus): its boot-up message
// latches damping; it comes back unconfigured, so a reset is refused with the reason.
TEST(RuntimeFaults, UnexpectedRebootDampsAndTheNodeIsNotReArmed) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const hal::JointConfig& j = rt.bus_plan().joints[4];
  ASSERT_EQ(rt.simulator()->endpoint(0, static_cast<std::size_t>(j.bus))
                .send(hal::canopen::make_nmt(hal::canopen::NmtCommand::kResetNode, j.node)),
            hal::CanStatus::kOk);
  const int n = expect_damping(rt, FaultCause::kHalFault, 3);
  EXPECT_LE(n, 2);
  EXPECT_GE(rt.hardware().event_count(hal::HalEventKind::kNodeRebooted), 1u);
  rt.simulator()->hold();
  expect_damping_torques_applied(rt, {4});
  ASSERT_FALSE(rt.request_reset());
  run(rt, arm_timeout_cycles(rt) + 2);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_TRUE(rt.status().arm_refused) << describe(rt);
  EXPECT_NE(rt.status().arm_blocker, ArmBlocker::kNone);
  EXPECT_EQ(rt.status().arm_blocker_joint, 4) << describe(rt);
}

// A drive that leaves Operation Enabled without a fault (here: an SDO write of "disable voltage"
// from another tool on the bus) is a fault; a reset enables it again and re-arms.
TEST(RuntimeFaults, DriveDisabledByItselfDampsAndResetReEnablesIt) {
  Runtime rt(sim_config(), lockstep());
  arm(rt);
  const hal::JointConfig& j = rt.bus_plan().joints[2];
  hal::canopen::SdoMessage m;
  m.kind = hal::canopen::SdoMessage::Kind::kDownloadRequest;
  m.index = hal::cia402::kControlword;
  m.size = 2;
  m.value = 0x0000;  // disable voltage
  ASSERT_EQ(rt.simulator()->endpoint(0, static_cast<std::size_t>(j.bus)).send(hal::canopen::make_sdo(j.node, m)),
            hal::CanStatus::kOk);
  const int n = expect_damping(rt, FaultCause::kHalFault, 3);
  EXPECT_LE(n, 2);
  EXPECT_EQ(rt.hardware().event_count(hal::HalEventKind::kDriveDisabled), 1u);
  EXPECT_EQ(rt.commanded_torque()[2], 0.0);  // not enabled: no damping torque for it
  rt.simulator()->hold();
  expect_damping_torques_applied(rt, {});
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
  EXPECT_EQ(rt.drives()->drive(2).state(), hal::cia402::State::kOperationEnabled);
}

}  // namespace
}  // namespace comand::daemon
