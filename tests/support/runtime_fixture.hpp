#pragma once
// Shared helpers of the daemon runtime tests (tests/daemon/test_runtime*.cpp): the shipped
// simulation configuration in lockstep, running cycles until a condition, arming, and the fault
// assertions every end-to-end fault test makes. Header-only: the daemon tests link comand::daemon,
// the support library does not.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "daemon/control_handler.hpp"
#include "daemon/runtime.hpp"
#include "sim/drives/drive_network.hpp"
#include "sim/drives/emulated_node.hpp"
#include "sim/world.hpp"
#include "tests/support/paths.hpp"

namespace comand::daemon::test {

using S = SupervisorState;

// config/comand/sim.yaml without telemetry; testing: fault injection on request.
inline DaemonConfig sim_config(bool auto_arm = true, bool fault_injection = false) {
  DaemonConfig c = load_daemon_config(comand::test::source_dir() / "config/comand/sim.yaml");
  c.telemetry.enabled = false;
  c.auto_arm = auto_arm;
  c.testing.fault_injection = fault_injection;
  return c;
}

inline RuntimeOptions lockstep() {
  RuntimeOptions o;
  o.lockstep = true;
  o.telemetry = false;
  return o;
}

// Runs cycles until `pred` or `max` cycles; returns the cycles run.
template <class Pred>
int run_until(Runtime& rt, Pred pred, int max) {
  int n = 0;
  while (n < max && !pred()) {
    rt.cycle();
    ++n;
  }
  return n;
}

inline void run(Runtime& rt, int n) {
  for (int i = 0; i < n; ++i) rt.cycle();
}

inline std::string describe(Runtime& rt) {
  const RuntimeStatus s = rt.status();
  (void)rt.service();
  return std::string("state ") + to_string(s.state) + ", fault " + to_string(rt.supervisor().last_fault()) +
         ", hal_fault " + to_string(s.hal_fault) + " (joint " + std::to_string(s.hal_fault_joint) +
         "), arm blocker " + to_string(s.arm_blocker) + " (joint " + std::to_string(s.arm_blocker_joint) +
         "), refused " + std::to_string(s.arm_refused);
}

// Boots and arms; the robot stands afterwards.
inline void arm(Runtime& rt) {
  rt.boot();
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  ASSERT_EQ(rt.supervisor().state(), S::kStanding) << to_string(rt.supervisor().last_fault());
}

inline sim::GroundTruth truth(Runtime& rt) {
  sim::GroundTruth t;
  rt.world()->ground_truth(t);
  return t;
}

inline int arm_timeout_cycles(const Runtime& rt) {
  return static_cast<int>(std::lround(rt.config().supervisor.arm_timeout_s / rt.config().period_s));
}

// Damps on `cause` within `max` cycles of the injection; returns the cycles it took.
inline int expect_damping(Runtime& rt, FaultCause cause, int max) {
  const int n = run_until(rt, [&] { return rt.supervisor().state() == S::kDamping; }, max);
  EXPECT_EQ(rt.supervisor().state(), S::kDamping);
  EXPECT_EQ(rt.supervisor().last_fault(), cause)
      << to_string(rt.supervisor().last_fault()) << " instead of " << to_string(cause);
  return n;
}

// A reset while the cause is still there is refused after arm_timeout_s, with the reason.
inline void expect_reset_refused(Runtime& rt, ArmBlocker blocker) {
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

// Call in damping: runs one RPDO period of the slowest drive (the largest rate_divider: 4 cycles
// for the 250 Hz upper body), then what the drives apply is what damping allows: |τ| <=
// damping.max_torque_nm on every drive, exactly 0 on the plan joints in `zero` (lost, faulted:
// their velocity is not current).
inline void expect_damping_torques_applied(Runtime& rt, std::initializer_list<std::size_t> zero) {
  int divider = 1;
  for (const hal::JointConfig& j : rt.bus_plan().joints) divider = std::max(divider, j.rate_divider);
  run(rt, divider);
  const double lim = rt.config().damping.max_torque_nm;
  const auto tau = rt.commanded_torque();
  for (std::size_t j = 0; j < tau.size(); ++j) {
    EXPECT_LE(std::abs(tau[j]), lim + 1e-12) << "commanded, joint " << j;
    EXPECT_LE(std::abs(rt.drives()->drive(j).applied_torque_nm()), lim + 0.05) << "applied, joint " << j;
  }
  for (const std::size_t j : zero) {
    EXPECT_EQ(tau[j], 0.0) << "joint " << j;
    EXPECT_EQ(rt.drives()->drive(j).applied_torque_nm(), 0.0) << "joint " << j;
  }
}

// A reset arms again: arming starts (and the controller takes over) within arm_timeout_s.
inline void expect_reset_rearms(Runtime& rt) {
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return controller_active(rt.supervisor().state()); }, arm_timeout_cycles(rt));
  EXPECT_TRUE(controller_active(rt.supervisor().state())) << describe(rt);
  EXPECT_FALSE(rt.status().arm_refused);
}

// In damping, with the cause gone: the gantry catches the robot where it is (so that it does not
// collapse meanwhile), and a reset re-arms it to standing.
inline void expect_reset_recovers_to_standing(Runtime& rt) {
  rt.simulator()->hold();
  ASSERT_FALSE(rt.request_reset());
  run_until(rt, [&] { return rt.supervisor().state() == S::kStanding; }, 3000);
  EXPECT_EQ(rt.supervisor().state(), S::kStanding) << describe(rt);
}

}  // namespace comand::daemon::test
