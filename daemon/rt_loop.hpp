#pragma once
// The periodic real-time thread: SCHED_FIFO priority and CPU affinity, mlockall, a prefaulted
// stack, absolute deadlines on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME). A cycle that runs
// past the next deadline counts an overrun and the missed deadlines are skipped, so the loop never
// bursts. Statistics (counters, two fixed-bin histograms) are kept in atomics without allocation
// and can be read from any thread.

#include <array>
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

namespace comand::daemon {

struct RtOptions {
  std::int64_t period_ns = 1'000'000;
  int priority = 80;        // SCHED_FIFO priority 1..99; 0 = SCHED_OTHER (no RT scheduling)
  int cpu = -1;             // pin the RT thread to this CPU; -1 = no affinity
  bool lock_memory = true;  // mlockall(MCL_CURRENT | MCL_FUTURE)
  std::size_t prefault_stack_bytes = std::size_t{512} << 10;
  // When > 0: malloc keeps freed memory (no trim, no mmap for large blocks) and this many bytes
  // of heap are touched once at start, so later allocations outside the loop do not page-fault.
  std::size_t prefault_heap_bytes = 0;
};

// One wake-up of the loop, passed to the cycle callback.
struct RtTick {
  std::uint64_t cycle = 0;       // 0, 1, 2, ...
  std::int64_t deadline_ns = 0;  // absolute CLOCK_MONOTONIC time of this wake-up
  std::int64_t wake_ns = 0;      // actual wake-up time
  std::int64_t latency_ns = 0;   // wake_ns - deadline_ns
  std::int64_t period_ns = 0;
  std::uint64_t overruns = 0;              // cumulative, before this cycle
  std::uint32_t consecutive_overruns = 0;  // streak ending with the previous cycle
  std::int64_t previous_cycle_ns = 0;      // execution time of the previous cycle (0 at first)
};

inline constexpr std::size_t kRtHistogramBins = 2000;  // 1 µs bins up to 2 ms, then overflow
inline constexpr std::int64_t kRtHistogramBinNs = 1000;

// A plain snapshot of a fixed-bin histogram: counts[i] holds samples in [i, i+1) * bin_ns,
// counts[kRtHistogramBins] everything beyond (overflow).
struct RtHistogram {
  std::int64_t bin_ns = kRtHistogramBinNs;
  std::array<std::uint64_t, kRtHistogramBins + 1> counts{};
  std::int64_t max_ns = 0;
  std::int64_t sum_ns = 0;

  [[nodiscard]] std::uint64_t total() const noexcept;
  [[nodiscard]] double mean_ns() const noexcept;
  // Upper edge of the bin holding the p-quantile (p in [0, 1]), capped at max_ns; for the
  // overflow bin, max_ns. 0 when empty.
  [[nodiscard]] std::int64_t percentile_ns(double p) const noexcept;
};

struct RtStats {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;
  std::uint32_t consecutive_overruns = 0;  // current streak
  std::uint32_t max_consecutive_overruns = 0;
  std::uint64_t skipped_deadlines = 0;  // deadlines skipped after overruns
  std::int64_t max_latency_ns = 0;
  std::int64_t max_cycle_ns = 0;
  RtHistogram cycle;    // execution time of the callback (ns)
  RtHistogram latency;  // wake-up lateness (ns)
};

// What start() actually achieved.
struct RtApplied {
  bool fifo = false;  // SCHED_FIFO at the requested priority
  int priority = 0;
  bool affinity = false;
  int cpu = -1;
  bool memory_locked = false;
  bool stack_prefaulted = false;
  bool heap_prefaulted = false;
  std::string warnings;  // one line per refused setting ("" when everything took effect)
};

class RtLoop {
 public:
  using Cycle = std::function<void(const RtTick&)>;

  // Throws std::invalid_argument for a non-positive period, a negative priority, a stack prefault
  // beyond 4 MiB or an empty callback.
  RtLoop(RtOptions options, Cycle cycle);
  ~RtLoop();  // stop()
  RtLoop(const RtLoop&) = delete;
  RtLoop& operator=(const RtLoop&) = delete;

  // Locks memory, creates the thread, applies scheduling and affinity in it, prefaults the stack
  // and returns once the first deadline is armed. A refused setting (EPERM, bad CPU) is logged once
  // as a warning and the loop runs anyway (see applied()). Throws std::logic_error when already
  // started, std::runtime_error when the thread cannot be created.
  void start();
  // Requests the stop and joins (returns within about one period plus the running cycle). From
  // inside the callback it only requests the stop. Idempotent.
  void stop();
  // Asks the loop to end after the current cycle; real-time safe, callable from the callback.
  void request_stop() noexcept { stop_requested_.store(true, std::memory_order_release); }
  [[nodiscard]] bool running() const noexcept { return running_.load(std::memory_order_acquire); }

  // Completed cycles; for the watchdog. Real-time safe, any thread.
  [[nodiscard]] std::uint64_t progress() const noexcept;
  // Current overrun streak (e.g. for a supervisor's deadline-miss fault). Any thread.
  [[nodiscard]] std::uint32_t consecutive_overruns() const noexcept;
  [[nodiscard]] RtStats stats() const;      // any thread; copies ~32 kB
  [[nodiscard]] RtApplied applied() const;  // valid after start()
  // A message when the callback threw (the loop then ended), else empty.
  [[nodiscard]] std::optional<std::string> error() const;
  [[nodiscard]] const RtOptions& options() const noexcept { return options_; }

 private:
  struct Shared;
  void run();

  RtOptions options_;
  Cycle cycle_;
  std::unique_ptr<Shared> shared_;
  std::thread thread_;
  std::atomic<bool> stop_requested_{false};
  std::atomic<bool> running_{false};
  bool started_ = false;
};

// Text table of a histogram: count, mean, p50/p90/p99/p99.9/max, then the non-empty range in at
// most `max_rows` rows (bins merged when needed) with a bar each. Not real-time safe.
[[nodiscard]] std::string format_histogram(const RtHistogram& histogram, std::string_view title,
                                           std::size_t max_rows = 30);
// Counters and both histograms of a run, as printed by rt-jitter and the daemon's jitter report.
[[nodiscard]] std::string format_rt_report(const RtStats& stats, const RtApplied& applied,
                                           std::int64_t period_ns, std::size_t max_rows = 30);

// CLOCK_MONOTONIC now, in ns.
[[nodiscard]] std::int64_t monotonic_now_ns() noexcept;

}  // namespace comand::daemon
