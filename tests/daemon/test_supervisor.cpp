// The supervisor state machine (daemon/supervisor.*): arming, walking, every fault cause latching
// damping in the cycle it is seen, estop, re-arm only on request, the torque ramp.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "daemon/supervisor.hpp"
#include "tests/support/alloc_counter.hpp"

namespace comand::daemon {
namespace {

using S = SupervisorState;

struct Fixture {
  SupervisorLimits limits;
  Supervisor sup{limits};
  std::uint64_t cycle = 0;

  explicit Fixture(SupervisorLimits l = {}) : limits(l), sup(l) {}
  S step(SupervisorInput in = {}) { return sup.step(in, ++cycle); }
  void arm() {
    sup.boot_done(true, cycle);
    SupervisorInput in;
    in.reset_request = true;
    step(in);
    const int n = static_cast<int>(std::ceil(limits.arm_ramp_s / in.dt_s)) + 2;
    for (int i = 0; i < n && sup.state() == S::kArming; ++i) step();
  }
};

TEST(Supervisor, BootsToReadyAndArmsOnlyOnRequest) {
  Fixture f;
  EXPECT_EQ(f.sup.state(), S::kInit);
  EXPECT_EQ(f.step(), S::kInit);  // nothing happens before the boot finished
  f.sup.boot_done(true, 0);
  EXPECT_EQ(f.sup.state(), S::kReady);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(f.step(), S::kReady);
  SupervisorInput in;
  in.reset_request = true;
  EXPECT_EQ(f.step(in), S::kArming);
  EXPECT_TRUE(f.sup.arm_started());
  EXPECT_EQ(f.step(), S::kArming);
  EXPECT_FALSE(f.sup.arm_started());
}

TEST(Supervisor, FailedBootLatchesDamping) {
  Fixture f;
  f.sup.boot_done(false, 0);
  EXPECT_EQ(f.sup.state(), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kBootFailure);
}

TEST(Supervisor, ArmingRampsTorqueThenStands) {
  SupervisorLimits l;
  l.arm_ramp_s = 0.1;
  Fixture f(l);
  f.sup.boot_done(true, 0);
  SupervisorInput in;
  in.reset_request = true;
  f.step(in);
  EXPECT_DOUBLE_EQ(f.sup.torque_scale(), 0.0);
  double last = 0.0;
  int cycles = 0;
  while (f.sup.state() == S::kArming) {
    f.step();
    ++cycles;
    EXPECT_GE(f.sup.torque_scale(), last);
    last = f.sup.torque_scale();
  }
  EXPECT_EQ(f.sup.state(), S::kStanding);
  EXPECT_NEAR(cycles, 100, 1);
  EXPECT_DOUBLE_EQ(f.sup.torque_scale(), 1.0);
}

TEST(Supervisor, WalkAndStop) {
  Fixture f;
  f.arm();
  ASSERT_EQ(f.sup.state(), S::kStanding);
  SupervisorInput walk;
  walk.walk_request = true;
  EXPECT_EQ(f.step(walk), S::kWalking);
  EXPECT_TRUE(f.sup.walking_requested());
  SupervisorInput stop;
  stop.stop_request = true;
  stop.gait_standing = false;  // still stepping
  EXPECT_EQ(f.step(stop), S::kWalking);
  EXPECT_FALSE(f.sup.walking_requested());
  SupervisorInput stepping;
  stepping.gait_standing = false;
  EXPECT_EQ(f.step(stepping), S::kWalking);
  EXPECT_EQ(f.step(), S::kStanding);  // the gait is back in its standing phase
}

struct FaultCase {
  const char* name;
  SupervisorInput input;
  int cycles_to_fault;  // consecutive cycles of `input` until damping
  FaultCause cause;
};

class SupervisorFaults : public ::testing::TestWithParam<FaultCase> {};

TEST_P(SupervisorFaults, LatchDampingInTheCycleTheFaultIsSeen) {
  const FaultCase& c = GetParam();
  for (const S from : {S::kStanding, S::kWalking}) {
    Fixture f;
    f.arm();
    if (from == S::kWalking) {
      SupervisorInput w;
      w.walk_request = true;
      f.step(w);
    }
    ASSERT_EQ(f.sup.state(), from);
    for (int i = 1; i < c.cycles_to_fault; ++i) {
      EXPECT_EQ(f.step(c.input), from) << c.name << " cycle " << i;
    }
    EXPECT_EQ(f.step(c.input), S::kDamping) << c.name;
    EXPECT_EQ(f.sup.last_fault(), c.cause) << c.name;
    EXPECT_FALSE(f.sup.walking_requested());
    // Latched: a clean input does not clear it, walking requests are ignored.
    SupervisorInput w;
    w.walk_request = true;
    for (int i = 0; i < 50; ++i) EXPECT_EQ(f.step(w), S::kDamping);
    // Only a reset re-arms.
    SupervisorInput r;
    r.reset_request = true;
    EXPECT_EQ(f.step(r), S::kArming);
    EXPECT_TRUE(f.sup.arm_started());
  }
}

SupervisorInput with(auto set) {
  SupervisorInput in;
  set(in);
  return in;
}

const SupervisorLimits kDefaults{};
INSTANTIATE_TEST_SUITE_P(
    Causes, SupervisorFaults,
    ::testing::Values(
        FaultCase{"hal", with([](SupervisorInput& i) { i.hal_fault = true; }), 1, FaultCause::kHalFault},
        FaultCase{"qp", with([](SupervisorInput& i) { i.qp_failed = true; }), kDefaults.qp_failure_streak,
                  FaultCause::kQpFailureStreak},
        FaultCase{"estimator", with([](SupervisorInput& i) { i.estimator_failed = true; }),
                  kDefaults.estimator_failure_streak, FaultCause::kEstimatorFailure},
        FaultCase{"tilt", with([](SupervisorInput& i) { i.tilt_deg = kDefaults.max_tilt_deg + 0.1; }), 1,
                  FaultCause::kTilt},
        FaultCase{"tilt_nan", with([](SupervisorInput& i) { i.tilt_deg = std::nan(""); }), 1, FaultCause::kTilt},
        FaultCase{"deadlines", with([](SupervisorInput& i) { i.overrun = true; }),
                  kDefaults.deadline_miss_streak, FaultCause::kDeadlineMisses}),
    [](const ::testing::TestParamInfo<FaultCase>& p) { return std::string(p.param.name); });

TEST(Supervisor, StreaksMustBeConsecutive) {
  Fixture f;
  f.arm();
  SupervisorInput bad;
  bad.qp_failed = true;
  for (int round = 0; round < 20; ++round) {
    for (int i = 0; i < f.limits.qp_failure_streak - 1; ++i) EXPECT_EQ(f.step(bad), S::kStanding);
    EXPECT_EQ(f.step(), S::kStanding);  // one good cycle resets the streak
  }
}

TEST(Supervisor, HalFaultWhileReadyDamps) {
  Fixture f;
  f.sup.boot_done(true, 0);
  SupervisorInput in;
  in.hal_fault = true;
  EXPECT_EQ(f.step(in), S::kDamping);
}

TEST(Supervisor, EstopFromAnyStateThenReset) {
  for (int start = 0; start < 4; ++start) {
    Fixture f;
    f.sup.boot_done(true, 0);
    if (start >= 1) f.arm();
    if (start >= 2) {
      SupervisorInput w;
      w.walk_request = true;
      f.step(w);
    }
    if (start == 3) {
      SupervisorInput h;
      h.hal_fault = true;
      f.step(h);
      ASSERT_EQ(f.sup.state(), S::kDamping);
    }
    SupervisorInput e;
    e.estop_request = true;
    EXPECT_EQ(f.step(e), S::kEstop);
    EXPECT_EQ(f.sup.last_fault(), FaultCause::kEstopRequest);
    EXPECT_EQ(f.step(), S::kEstop);
    SupervisorInput r;
    r.reset_request = true;
    EXPECT_EQ(f.step(r), S::kArming);
  }
}

TEST(Supervisor, ArmFailureDamps) {
  Fixture f;
  f.sup.boot_done(true, 0);
  SupervisorInput r;
  r.reset_request = true;
  f.step(r);
  f.sup.arm_failed(f.cycle);
  EXPECT_EQ(f.sup.state(), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kControllerReset);
}

TEST(Supervisor, TransitionsAreRecordedWithCauses) {
  Fixture f;
  f.arm();
  SupervisorInput h;
  h.hal_fault = true;
  f.step(h);
  std::vector<SupervisorTransition> log;
  SupervisorTransition t;
  while (f.sup.poll_transition(t)) log.push_back(t);
  ASSERT_EQ(log.size(), 4u);
  EXPECT_EQ(log[0].to, S::kReady);
  EXPECT_EQ(log[1].to, S::kArming);
  EXPECT_EQ(log[2].to, S::kStanding);
  EXPECT_EQ(log[3].from, S::kStanding);
  EXPECT_EQ(log[3].to, S::kDamping);
  EXPECT_EQ(log[3].cause, FaultCause::kHalFault);
  EXPECT_EQ(log[3].cycle, f.cycle);
}

TEST(Supervisor, StepAllocatesNothing) {
  Fixture f;
  f.arm();
  SupervisorInput in;
  test::AllocationCounter counter;
  for (int i = 0; i < 1000; ++i) {
    in.walk_request = i % 100 == 0;
    in.stop_request = i % 100 == 50;
    (void)f.step(in);
  }
  EXPECT_EQ(counter.count(), 0u);
}

TEST(Supervisor, EstopIsHonouredDuringInit) {
  Fixture f;
  SupervisorInput e;
  e.estop_request = true;
  EXPECT_EQ(f.step(e), S::kEstop);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kEstopRequest);
  f.sup.boot_done(true, 0);  // a boot finishing later does not leave estop
  EXPECT_EQ(f.sup.state(), S::kEstop);
}

TEST(Supervisor, HalFaultConditionNamesItsCauseAndBlocksReArm) {
  Fixture f;
  f.arm();
  SupervisorInput h;
  h.hal_cause = FaultCause::kHeartbeatTimeout;
  EXPECT_EQ(f.step(h), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kHeartbeatTimeout);
  h.reset_request = true;  // the condition is still present
  EXPECT_EQ(f.step(h), S::kDamping);
  SupervisorInput r;
  r.reset_request = true;  // gone
  EXPECT_EQ(f.step(r), S::kArming);
}

TEST(Supervisor, WindowedDeadlineRuleCountsScatteredMisses) {
  SupervisorLimits l;
  l.deadline_window_cycles = 100;
  l.deadline_window_misses = 10;
  Fixture f(l);
  f.arm();
  // One miss every 12 cycles: at most 9 in any 100, never trips.
  for (int i = 0; i < 1000; ++i) {
    SupervisorInput in;
    in.overrun = i % 12 == 0;
    ASSERT_EQ(f.step(in), S::kStanding) << i;
  }
  // Every other cycle: the 10th miss within the window trips it, long before any streak would.
  int n = 0;
  while (f.sup.state() == S::kStanding && n < 100) {
    SupervisorInput in;
    in.overrun = n % 2 == 0;
    f.step(in);
    ++n;
  }
  EXPECT_EQ(f.sup.state(), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kDeadlineWindow);
  EXPECT_LE(n, 19);
}

TEST(Supervisor, StallBeyondTheTimeoutDamps) {
  Fixture f;
  f.arm();
  SupervisorInput in;
  in.stall_s = 0.9 * f.limits.stall_timeout_s;
  EXPECT_EQ(f.step(in), S::kStanding);
  in.stall_s = 3.0;
  EXPECT_EQ(f.step(in), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kStall);
}

TEST(Supervisor, RuntimeFaultLatchesDamping) {
  Fixture f;
  f.arm();
  f.sup.fault(FaultCause::kInvalidTorque, f.cycle);
  EXPECT_EQ(f.sup.state(), S::kDamping);
  EXPECT_EQ(f.sup.last_fault(), FaultCause::kInvalidTorque);
}

TEST(Supervisor, LimitsAreValidated) {
  SupervisorLimits l;
  l.max_tilt_deg = 0.0;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
  l = {};
  l.qp_failure_streak = 0;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
  l = {};
  l.arm_ramp_s = -1.0;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
  l = {};
  l.deadline_window_misses = l.deadline_window_cycles + 1;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
  l = {};
  l.stall_timeout_s = 0.0;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
  l = {};
  l.arm_timeout_s = 0.0;
  EXPECT_THROW(Supervisor{l}, std::invalid_argument);
}

}  // namespace
}  // namespace comand::daemon
