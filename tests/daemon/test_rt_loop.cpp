// Tests of daemon/rt_loop.*: absolute-deadline arithmetic, overrun handling without bursts,
// statistics and histograms, stop(), refused RT settings, zero allocations in the loop.
// Timing on a shared machine is not asserted: the tests check the loop's own bookkeeping.
#include <gtest/gtest.h>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "daemon/rt_loop.hpp"
#include "tests/support/alloc_counter.hpp"

namespace comand::daemon {
namespace {

constexpr std::int64_t kPeriodNs = 1'000'000;

RtOptions test_options() {
  RtOptions o;
  o.period_ns = kPeriodNs;
  o.priority = 0;  // the test machine is shared; scheduling is tested separately
  o.lock_memory = false;
  o.prefault_stack_bytes = 64 * 1024;
  return o;
}

// Records the ticks of the first N cycles into preallocated storage, then requests the stop.
template <std::size_t N>
struct TickLog {
  std::array<RtTick, N> ticks{};
  std::array<std::int64_t, N> end_ns{};  // when the callback returned (approximately)
  std::atomic<std::size_t> count{0};
};

void wait_until_stopped(RtLoop& loop) {
  // The loop ends itself (request_stop from the callback); wait without asserting on time.
  while (loop.running()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  loop.stop();
}

TEST(RtLoop, DeadlinesAdvanceByExactlyOnePeriodOrSkipWholePeriods) {
  constexpr std::size_t kCycles = 500;
  TickLog<kCycles> log;
  RtLoop* self = nullptr;
  // Deadlines skipped before the last cycle (the last cycle may itself overrun and skip more,
  // which no later tick can show).
  std::uint64_t skipped_before_last = 0;
  RtLoop loop(test_options(), [&](const RtTick& t) {
    const std::size_t i = log.count.load(std::memory_order_relaxed);
    log.ticks[i] = t;
    log.count.store(i + 1, std::memory_order_release);
    if (i + 1 == kCycles) {
      skipped_before_last = self->stats().skipped_deadlines;
      self->request_stop();
    }
  });
  self = &loop;
  loop.start();
  wait_until_stopped(loop);
  ASSERT_EQ(log.count.load(), kCycles);
  const RtStats s = loop.stats();
  EXPECT_EQ(s.cycles, kCycles);
  EXPECT_EQ(loop.progress(), kCycles);

  std::uint64_t skipped = 0;
  for (std::size_t i = 0; i < kCycles; ++i) {
    const RtTick& t = log.ticks[i];
    EXPECT_EQ(t.cycle, i);
    EXPECT_EQ(t.period_ns, kPeriodNs);
    EXPECT_EQ(t.latency_ns, t.wake_ns - t.deadline_ns);
    EXPECT_GE(t.latency_ns, 0) << "woke before the deadline at cycle " << i;
    if (i == 0) continue;
    const std::int64_t step = t.deadline_ns - log.ticks[i - 1].deadline_ns;
    ASSERT_GT(step, 0);
    ASSERT_EQ(step % kPeriodNs, 0) << "deadline off the period grid at cycle " << i;
    skipped += static_cast<std::uint64_t>(step / kPeriodNs - 1);
    // An overrun is exactly a cycle whose predecessor skipped deadlines.
    EXPECT_EQ(t.overruns > log.ticks[i - 1].overruns, step > kPeriodNs) << "cycle " << i;
  }
  EXPECT_EQ(skipped, skipped_before_last);
  EXPECT_GE(s.skipped_deadlines, skipped_before_last);
  if (s.overruns == 0) {
    // The common case: the deadlines span exactly (N-1) periods, so the mean period is exact.
    EXPECT_EQ(log.ticks[kCycles - 1].deadline_ns - log.ticks[0].deadline_ns,
              static_cast<std::int64_t>(kCycles - 1) * kPeriodNs);
  }
  EXPECT_EQ(s.cycle.total(), kCycles);
  EXPECT_EQ(s.latency.total(), kCycles);
  EXPECT_GE(s.max_latency_ns, s.latency.percentile_ns(0.5));
  EXPECT_EQ(s.max_cycle_ns, s.cycle.max_ns);
}

TEST(RtLoop, LongCycleCountsOverrunAndRealignsWithoutBurst) {
  constexpr std::size_t kCycles = 60;
  constexpr std::size_t kSlow = 20;
  TickLog<kCycles> log;
  RtLoop* self = nullptr;
  RtLoop loop(test_options(), [&](const RtTick& t) {
    const std::size_t i = log.count.load(std::memory_order_relaxed);
    log.ticks[i] = t;
    if (i == kSlow) std::this_thread::sleep_for(std::chrono::nanoseconds(3 * kPeriodNs));
    log.end_ns[i] = monotonic_now_ns();
    log.count.store(i + 1, std::memory_order_release);
    if (i + 1 == kCycles) self->request_stop();
  });
  self = &loop;
  loop.start();
  wait_until_stopped(loop);
  ASSERT_EQ(log.count.load(), kCycles);
  const RtStats s = loop.stats();
  EXPECT_GE(s.overruns, 1U);
  EXPECT_GE(s.skipped_deadlines, 3U);
  EXPECT_GE(s.max_cycle_ns, 3 * kPeriodNs);
  EXPECT_GE(s.max_consecutive_overruns, 1U);

  const RtTick& slow = log.ticks[kSlow];
  const RtTick& after = log.ticks[kSlow + 1];
  // The slow cycle ran >= 3 periods from its deadline: the deadlines inside it are skipped and
  // the next one is the first grid point after its end (>= 4 periods later), so no catch-up burst.
  const std::int64_t gap = after.deadline_ns - slow.deadline_ns;
  EXPECT_EQ(gap % kPeriodNs, 0);
  EXPECT_GE(gap, 4 * kPeriodNs);
  EXPECT_GT(after.deadline_ns, log.end_ns[kSlow]);
  EXPECT_EQ(after.overruns, slow.overruns + 1);
  EXPECT_GE(after.consecutive_overruns, 1U);
  EXPECT_GE(after.previous_cycle_ns, 3 * kPeriodNs);
  // Every later cycle starts no earlier than its own deadline, which is after the previous end.
  for (std::size_t i = kSlow + 1; i < kCycles; ++i) {
    EXPECT_GE(log.ticks[i].deadline_ns, log.end_ns[i - 1]) << "back-to-back cycle at " << i;
    EXPECT_EQ((log.ticks[i].deadline_ns - log.ticks[0].deadline_ns) % kPeriodNs, 0);
  }
}

TEST(RtLoop, StopReturnsAndTheLoopNoLongerAdvances) {
  std::atomic<std::uint64_t> calls{0};
  std::atomic<pid_t> rt_tid{0};
  RtLoop loop(test_options(), [&](const RtTick&) {
    rt_tid.store(::gettid());
    calls.fetch_add(1);
  });
  EXPECT_FALSE(loop.running());
  loop.start();
  EXPECT_TRUE(loop.running());
  while (loop.progress() < 20) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const pid_t tid = rt_tid.load();
  ASSERT_GT(tid, 0);
  ASSERT_NE(tid, ::gettid()) << "the cycles ran on the caller's thread";
  const std::filesystem::path task = "/proc/self/task/" + std::to_string(tid);
  ASSERT_TRUE(std::filesystem::exists(task)) << task;
  loop.stop();
  EXPECT_FALSE(loop.running());
  const std::uint64_t after_stop = loop.progress();
  EXPECT_GE(after_stop, 20U);
  EXPECT_EQ(calls.load(), after_stop);
  // No thread is left that could advance the loop: the RT thread is gone. stop() joined it; the
  // kernel removes its task entry a moment after the join returns, so this polls for that state
  // (the iteration bound is only a hang guard). Then neither counter can move any more.
  bool gone = false;
  for (int i = 0; i < 1000000 && !(gone = !std::filesystem::exists(task)); ++i) std::this_thread::yield();
  EXPECT_TRUE(gone) << task << " still exists after stop()";
  EXPECT_EQ(loop.progress(), after_stop);
  EXPECT_EQ(calls.load(), after_stop);
  loop.stop();  // idempotent
  EXPECT_THROW(loop.start(), std::logic_error);
}

TEST(RtLoop, NoHeapAllocationInsideTheLoop) {
  constexpr std::uint64_t kFrom = 5;
  constexpr std::uint64_t kTo = 505;
  std::optional<test::AllocationCounter> counter;
  std::atomic<std::size_t> allocations{999};
  std::atomic<bool> measured{false};
  RtLoop* self = nullptr;
  RtLoop loop(test_options(), [&](const RtTick& t) {
    if (t.cycle == kFrom) counter.emplace();  // counts this (RT) thread from here on
    if (t.cycle == kTo) {
      allocations.store(counter->count());
      counter.reset();
      measured.store(true);
      self->request_stop();
    }
  });
  self = &loop;
  loop.start();
  while (loop.running()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  loop.stop();
  ASSERT_TRUE(measured.load());
  EXPECT_EQ(allocations.load(), 0U) << "over " << kTo - kFrom << " cycles";
}

TEST(RtLoop, RefusedSettingsWarnAndRunAnyway) {
  RtOptions o = test_options();
  o.priority = 200;  // beyond SCHED_FIFO's range: refused (EINVAL) like EPERM would be
  o.cpu = 4000;      // no such CPU
  RtLoop loop(o, [](const RtTick&) {});
  loop.start();
  const RtApplied a = loop.applied();
  EXPECT_FALSE(a.fifo);
  EXPECT_FALSE(a.affinity);
  EXPECT_TRUE(a.stack_prefaulted);
  EXPECT_NE(a.warnings.find("SCHED_FIFO priority 200 refused (EINVAL): running without real-time "
                            "scheduling"),
            std::string::npos)
      << a.warnings;
  EXPECT_NE(a.warnings.find("CPU affinity to CPU 4000 refused"), std::string::npos) << a.warnings;
  while (loop.progress() < 10) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  loop.stop();
  EXPECT_GE(loop.stats().cycles, 10U);
}

TEST(RtLoop, AppliedReportsMemoryLockAndAffinityOutcome) {
  RtOptions o = test_options();
  o.lock_memory = true;
  o.cpu = 0;
  RtLoop loop(o, [](const RtTick&) {});
  loop.start();
  const RtApplied a = loop.applied();
  loop.stop();
  ::munlockall();
  // Either it took effect or a warning says why; never silently neither.
  EXPECT_TRUE(a.memory_locked || a.warnings.find("mlockall") != std::string::npos) << a.warnings;
  EXPECT_TRUE((a.affinity && a.cpu == 0) ||
              a.warnings.find("CPU affinity to CPU 0 refused") != std::string::npos)
      << a.warnings;
}

// What applied() reports is what the RT thread really runs with (checked from inside the cycle).
// Where SCHED_FIFO is refused (no CAP_SYS_NICE, RLIMIT_RTPRIO 0) the warning path is checked.
TEST(RtLoop, FifoPriorityAndAffinityAreThoseOfTheRtThread) {
  RtOptions o = test_options();
  o.priority = 10;  // low: the cycle is empty and the machine is shared
  o.cpu = 0;
  std::atomic<int> policy{-1};
  std::atomic<int> priority{-1};
  std::atomic<int> cpu{-1};
  RtLoop* self = nullptr;
  RtLoop loop(o, [&](const RtTick& t) {
    if (t.cycle == 5) {
      sched_param sp{};
      int pol = 0;
      ::pthread_getschedparam(::pthread_self(), &pol, &sp);
      policy.store(pol);
      priority.store(sp.sched_priority);
      cpu.store(::sched_getcpu());
      self->request_stop();
    }
  });
  self = &loop;
  loop.start();
  while (loop.running()) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  loop.stop();
  const RtApplied a = loop.applied();
  if (a.fifo) {
    EXPECT_EQ(policy.load(), SCHED_FIFO);
    EXPECT_EQ(priority.load(), 10);
    EXPECT_EQ(a.priority, 10);
  } else {
    EXPECT_EQ(policy.load(), SCHED_OTHER);
    EXPECT_NE(a.warnings.find("SCHED_FIFO priority 10 refused"), std::string::npos) << a.warnings;
  }
  if (a.affinity) {
    EXPECT_EQ(cpu.load(), 0);
  } else {
    EXPECT_NE(a.warnings.find("CPU affinity to CPU 0 refused"), std::string::npos) << a.warnings;
  }
}

// Without privileges (no capabilities, RLIMIT_RTPRIO 0, a finite RLIMIT_MEMLOCK) the loop warns
// with the documented messages and runs. A forked child drops root to get there.
TEST(RtLoop, WithoutPrivilegesWarnsAndRunsAnyway) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to drop privileges in a child process";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const rlimit no_rt{0, 0};
    const rlimit small_lock{64 * 1024, 64 * 1024};
    if (::setrlimit(RLIMIT_RTPRIO, &no_rt) != 0 || ::setrlimit(RLIMIT_MEMLOCK, &small_lock) != 0)
      ::_exit(10);
    if (::setresgid(65534, 65534, 65534) != 0 || ::setresuid(65534, 65534, 65534) != 0)
      ::_exit(11);  // leaving uid 0 clears every capability
    RtOptions o = test_options();
    o.priority = 80;
    o.lock_memory = true;
    RtLoop loop(o, [](const RtTick&) {});
    loop.start();
    while (loop.progress() < 10) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    loop.stop();
    const RtApplied a = loop.applied();
    if (a.fifo || a.memory_locked) ::_exit(12);
    if (a.warnings.find("SCHED_FIFO priority 80 refused (EPERM): running without real-time "
                        "scheduling") == std::string::npos)
      ::_exit(13);
    if (a.warnings.find("mlockall skipped: RLIMIT_MEMLOCK is 64 KiB") == std::string::npos)
      ::_exit(14);
    ::_exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "10 rlimit, 11 setresuid, 12 applied, 13 FIFO warning, "
                                       "14 mlockall warning";
}

TEST(RtLoop, CallbackExceptionEndsTheLoopWithAMessage) {
  RtLoop loop(test_options(), [](const RtTick& t) {
    if (t.cycle == 3) throw std::runtime_error("boom");
  });
  loop.start();
  while (loop.running()) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  loop.stop();
  ASSERT_TRUE(loop.error().has_value());
  EXPECT_EQ(*loop.error(), "cycle 3 threw: boom");
  EXPECT_EQ(loop.progress(), 3U);
}

TEST(RtLoop, InvalidOptionsAreRejected) {
  RtOptions o = test_options();
  o.period_ns = 0;
  EXPECT_THROW(RtLoop(o, [](const RtTick&) {}), std::invalid_argument);
  EXPECT_THROW(RtLoop(test_options(), RtLoop::Cycle{}), std::invalid_argument);
  o = test_options();
  o.priority = -1;
  EXPECT_THROW(RtLoop(o, [](const RtTick&) {}), std::invalid_argument);
  o = test_options();
  o.prefault_stack_bytes = std::size_t{64} << 20;
  try {
    RtLoop loop(o, [](const RtTick&) {});
    ADD_FAILURE() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("prefault_stack_bytes = 67108864"), std::string::npos)
        << e.what();
  }
}

TEST(RtHistogram, PercentilesFromBins) {
  RtHistogram h;
  // 90 samples in [2, 3) us, 9 in [10, 11) us, 1 overflow of 5 ms.
  h.counts[2] = 90;
  h.counts[10] = 9;
  h.counts[kRtHistogramBins] = 1;
  h.max_ns = 5'000'000;
  h.sum_ns = 90 * 2500 + 9 * 10500 + 5'000'000;
  EXPECT_EQ(h.total(), 100U);
  EXPECT_EQ(h.percentile_ns(0.5), 3000);
  EXPECT_EQ(h.percentile_ns(0.9), 3000);
  EXPECT_EQ(h.percentile_ns(0.91), 11000);
  EXPECT_EQ(h.percentile_ns(0.99), 11000);
  EXPECT_EQ(h.percentile_ns(0.999), 5'000'000);
  EXPECT_EQ(h.percentile_ns(1.0), 5'000'000);
  EXPECT_DOUBLE_EQ(h.mean_ns(), static_cast<double>(h.sum_ns) / 100.0);
  const std::string text = format_histogram(h, "latency", 30);
  EXPECT_NE(text.find("latency: n=100"), std::string::npos) << text;
  EXPECT_NE(text.find("p50 3.0"), std::string::npos) << text;
  EXPECT_NE(text.find("p99 11.0"), std::string::npos) << text;
  EXPECT_NE(text.find("max 5000.0"), std::string::npos) << text;
  EXPECT_NE(text.find("[ 2000.0,     inf)          1 #"), std::string::npos) << text;
  EXPECT_EQ(RtHistogram{}.percentile_ns(0.5), 0);
}

TEST(RtHistogram, WideRangesAreMergedIntoAtMostMaxRows) {
  RtHistogram h;
  for (std::size_t i = 0; i < 1000; ++i) h.counts[i] = 1;
  h.max_ns = 1'000'000;
  const std::string text = format_histogram(h, "cycle", 10);
  std::size_t rows = 0;
  for (std::size_t pos = text.find("\n  ["); pos != std::string::npos;
       pos = text.find("\n  [", pos + 1))
    ++rows;
  EXPECT_LE(rows, 10U) << text;
  EXPECT_GE(rows, 5U) << text;
}

}  // namespace
}  // namespace comand::daemon
