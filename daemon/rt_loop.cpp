#include "daemon/rt_loop.hpp"

#include <linux/capability.h>
#include <malloc.h>
#include <pthread.h>
#include <sched.h>
#include <spdlog/spdlog.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace comand::daemon {

namespace {

constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::size_t kStackChunk = std::size_t{16} * 1024;
constexpr std::size_t kPageBytes = 4096;
constexpr std::size_t kMaxPrefaultStackBytes = std::size_t{4} << 20;

std::string errno_name(int err) {
  const char* name = ::strerrorname_np(err);
  return name != nullptr ? std::string(name) : "errno " + std::to_string(err);
}

// Whether this thread's effective capability set holds `cap` (capget(2), no libcap needed).
bool has_effective_capability(int cap) noexcept {
  __user_cap_header_struct header{};
  header.version = _LINUX_CAPABILITY_VERSION_3;
  header.pid = 0;
  std::array<__user_cap_data_struct, _LINUX_CAPABILITY_U32S_3> data{};
  if (::syscall(SYS_capget, &header, data.data()) != 0) return false;
  const auto index = static_cast<std::size_t>(cap / 32);
  return index < data.size() && (data[index].effective & (1U << (cap % 32))) != 0;
}

timespec to_timespec(std::int64_t ns) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(ns / kNsPerS);
  ts.tv_nsec = static_cast<long>(ns % kNsPerS);
  return ts;
}

// Touches `bytes` of stack below the caller in 16 kB frames so the pages are mapped (and locked
// under mlockall) before the loop starts. The touch after the recursive call prevents tail calls.
[[gnu::noinline]] void prefault_stack(std::size_t bytes) noexcept {
  volatile char chunk[kStackChunk];
  for (std::size_t i = 0; i < kStackChunk; i += kPageBytes) chunk[i] = 0;
  if (bytes > kStackChunk) prefault_stack(bytes - kStackChunk);
  chunk[0] = static_cast<char>(chunk[kPageBytes] + 1);
}

void atomic_max(std::atomic<std::int64_t>& a, std::int64_t v) noexcept {
  // Single writer (the RT thread): a plain load/store is enough.
  if (v > a.load(std::memory_order_relaxed)) a.store(v, std::memory_order_relaxed);
}

std::string format_us(double ns) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f", ns / 1000.0);
  return buf;
}

}  // namespace

std::int64_t monotonic_now_ns() noexcept {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * kNsPerS + ts.tv_nsec;
}

// --- RtHistogram ---------------------------------------------------------------------------------

std::uint64_t RtHistogram::total() const noexcept {
  std::uint64_t n = 0;
  for (auto c : counts) n += c;
  return n;
}

double RtHistogram::mean_ns() const noexcept {
  const std::uint64_t n = total();
  return n == 0 ? 0.0 : static_cast<double>(sum_ns) / static_cast<double>(n);
}

std::int64_t RtHistogram::percentile_ns(double p) const noexcept {
  const std::uint64_t n = total();
  if (n == 0) return 0;
  p = std::clamp(p, 0.0, 1.0);
  const auto rank =
      std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(p * static_cast<double>(n))));
  std::uint64_t cumulative = 0;
  for (std::size_t i = 0; i < kRtHistogramBins; ++i) {
    cumulative += counts[i];
    if (cumulative >= rank) return std::min(static_cast<std::int64_t>(i + 1) * bin_ns, max_ns);
  }
  return max_ns;
}

// --- shared state --------------------------------------------------------------------------------

namespace {

struct AtomicHistogram {
  std::array<std::atomic<std::uint64_t>, kRtHistogramBins + 1> counts{};
  std::atomic<std::int64_t> max_ns{0};
  std::atomic<std::int64_t> sum_ns{0};

  void add(std::int64_t ns) noexcept {
    ns = std::max<std::int64_t>(ns, 0);
    const auto bin =
        std::min<std::size_t>(static_cast<std::size_t>(ns / kRtHistogramBinNs), kRtHistogramBins);
    counts[bin].store(counts[bin].load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
    sum_ns.store(sum_ns.load(std::memory_order_relaxed) + ns, std::memory_order_relaxed);
    atomic_max(max_ns, ns);
  }
  [[nodiscard]] RtHistogram snapshot() const noexcept {
    RtHistogram h;
    for (std::size_t i = 0; i < counts.size(); ++i)
      h.counts[i] = counts[i].load(std::memory_order_relaxed);
    h.max_ns = max_ns.load(std::memory_order_relaxed);
    h.sum_ns = sum_ns.load(std::memory_order_relaxed);
    return h;
  }
};

}  // namespace

struct RtLoop::Shared {
  std::atomic<std::uint64_t> cycles{0};
  std::atomic<std::uint64_t> overruns{0};
  std::atomic<std::uint64_t> skipped{0};
  std::atomic<std::uint32_t> consecutive_overruns{0};
  std::atomic<std::uint32_t> max_consecutive_overruns{0};
  std::atomic<std::int64_t> max_latency_ns{0};
  std::atomic<std::int64_t> max_cycle_ns{0};
  AtomicHistogram cycle_hist;
  AtomicHistogram latency_hist;

  // Start handshake and the end-of-loop error; never touched inside the loop.
  mutable std::mutex mutex;
  std::condition_variable cv;
  bool armed = false;
  RtApplied applied;
  std::optional<std::string> error;
};

// --- RtLoop --------------------------------------------------------------------------------------

RtLoop::RtLoop(RtOptions options, Cycle cycle)
    : options_(options), cycle_(std::move(cycle)), shared_(std::make_unique<Shared>()) {
  if (options_.period_ns <= 0) {
    throw std::invalid_argument("RtLoop: period_ns = " + std::to_string(options_.period_ns) +
                                ": expected a positive period");
  }
  if (!cycle_) throw std::invalid_argument("RtLoop: the cycle callback is empty");
  if (options_.prefault_stack_bytes > kMaxPrefaultStackBytes) {
    throw std::invalid_argument(
        "RtLoop: prefault_stack_bytes = " + std::to_string(options_.prefault_stack_bytes) +
        ": expected at most " + std::to_string(kMaxPrefaultStackBytes) +
        " (the thread's stack is the default 8 MiB)");
  }
  if (options_.priority < 0) {
    throw std::invalid_argument("RtLoop: priority = " + std::to_string(options_.priority) +
                                ": expected 0 (SCHED_OTHER) or a SCHED_FIFO priority 1..99");
  }
}

RtLoop::~RtLoop() {
  stop();
}

void RtLoop::start() {
  if (started_) throw std::logic_error("RtLoop::start() called twice");
  started_ = true;
  RtApplied pre;
  if (options_.prefault_heap_bytes > 0) {
    // Keep freed memory in the heap (no trim, no mmap'd chunks) and fault it in once.
    ::mallopt(M_TRIM_THRESHOLD, -1);
    ::mallopt(M_MMAP_MAX, 0);
    void* p = std::malloc(options_.prefault_heap_bytes);
    if (p != nullptr) {
      std::memset(p, 0, options_.prefault_heap_bytes);
      std::free(p);
      pre.heap_prefaulted = true;
    } else {
      pre.warnings += "heap prefault of " + std::to_string(options_.prefault_heap_bytes) +
                      " bytes failed: running without it\n";
    }
  }
  if (options_.lock_memory) {
    rlimit limit{};
    ::getrlimit(RLIMIT_MEMLOCK, &limit);
    if (limit.rlim_cur != RLIM_INFINITY && !has_effective_capability(CAP_IPC_LOCK)) {
      // MCL_FUTURE under a finite limit makes later thread stacks and large allocations fail
      // (EAGAIN) once the limit is reached: do not lock at all.
      pre.warnings += "mlockall skipped: RLIMIT_MEMLOCK is " +
                      std::to_string(limit.rlim_cur / 1024) +
                      " KiB without CAP_IPC_LOCK (future pages could not be locked): running with "
                      "pageable memory (set LimitMEMLOCK=infinity or grant CAP_IPC_LOCK)\n";
    } else if (::mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
      pre.memory_locked = true;
    } else {
      const int err = errno;
      pre.warnings += "mlockall refused (" + errno_name(err) +
                      "): running with pageable memory (set LimitMEMLOCK=infinity or grant "
                      "CAP_IPC_LOCK)\n";
    }
  }
  {
    std::lock_guard lock(shared_->mutex);
    shared_->applied = pre;
  }
  running_.store(true, std::memory_order_release);
  try {
    thread_ = std::thread([this] { run(); });
  } catch (const std::system_error& e) {
    running_.store(false, std::memory_order_release);
    throw std::runtime_error(std::string("RtLoop: cannot create the real-time thread: ") +
                             e.what());
  }
  RtApplied applied;
  {
    std::unique_lock lock(shared_->mutex);
    shared_->cv.wait(lock, [this] { return shared_->armed; });
    applied = shared_->applied;
  }
  std::istringstream lines(applied.warnings);
  for (std::string line; std::getline(lines, line);)
    if (!line.empty()) spdlog::warn("{}", line);
}

void RtLoop::stop() {
  request_stop();
  if (!thread_.joinable()) return;
  if (thread_.get_id() == std::this_thread::get_id()) return;  // from the callback: request only
  thread_.join();
}

void RtLoop::run() {
  RtApplied applied;
  {
    std::lock_guard lock(shared_->mutex);
    applied = shared_->applied;
  }
  if (options_.priority > 0) {
    sched_param sp{};
    sp.sched_priority = options_.priority;
    const int rc = ::pthread_setschedparam(::pthread_self(), SCHED_FIFO, &sp);
    if (rc == 0) {
      applied.fifo = true;
      applied.priority = options_.priority;
    } else {
      applied.warnings += "SCHED_FIFO priority " + std::to_string(options_.priority) +
                          " refused (" + errno_name(rc) +
                          "): running without real-time scheduling\n";
    }
  }
  if (options_.cpu >= 0) {
    int rc = EINVAL;
    if (options_.cpu < CPU_SETSIZE) {
      cpu_set_t set;
      CPU_ZERO(&set);
      CPU_SET(options_.cpu, &set);
      rc = ::pthread_setaffinity_np(::pthread_self(), sizeof set, &set);
    }
    if (rc == 0) {
      applied.affinity = true;
      applied.cpu = options_.cpu;
    } else {
      applied.warnings += "CPU affinity to CPU " + std::to_string(options_.cpu) + " refused (" +
                          errno_name(rc) + "): running on any CPU\n";
    }
  }
  // 1 ns timer slack: SCHED_OTHER threads otherwise wake up to 50 us late (RT threads ignore it).
  ::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
  if (options_.prefault_stack_bytes > 0) {
    prefault_stack(options_.prefault_stack_bytes);
    applied.stack_prefaulted = true;
  }

  const std::int64_t period = options_.period_ns;
  std::int64_t next = monotonic_now_ns() + period;
  {
    std::lock_guard lock(shared_->mutex);
    shared_->applied = applied;
    shared_->armed = true;
  }
  shared_->cv.notify_all();

  Shared& s = *shared_;
  std::uint64_t cycle = 0;
  std::uint64_t overruns = 0;
  std::uint32_t consecutive = 0;
  std::int64_t previous_cycle_ns = 0;
  while (!stop_requested_.load(std::memory_order_acquire)) {
    const timespec ts = to_timespec(next);
    while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    const std::int64_t wake = monotonic_now_ns();
    RtTick tick;
    tick.cycle = cycle;
    tick.deadline_ns = next;
    tick.wake_ns = wake;
    tick.latency_ns = wake - next;
    tick.period_ns = period;
    tick.overruns = overruns;
    tick.consecutive_overruns = consecutive;
    tick.previous_cycle_ns = previous_cycle_ns;
    try {
      cycle_(tick);
    } catch (const std::exception& e) {
      std::lock_guard lock(s.mutex);
      s.error = std::string("cycle ") + std::to_string(cycle) + " threw: " + e.what();
      break;
    } catch (...) {
      std::lock_guard lock(s.mutex);
      s.error = "cycle " + std::to_string(cycle) + " threw a non-standard exception";
      break;
    }
    const std::int64_t end = monotonic_now_ns();
    const std::int64_t exec = end - wake;
    previous_cycle_ns = exec;
    s.cycle_hist.add(exec);
    s.latency_hist.add(tick.latency_ns);
    atomic_max(s.max_cycle_ns, exec);
    atomic_max(s.max_latency_ns, tick.latency_ns);

    next += period;
    if (end > next) {
      // Overran into the next period: skip every deadline already passed, never burst.
      const std::int64_t missed = (end - next) / period + 1;
      next += missed * period;
      ++overruns;
      ++consecutive;
      s.overruns.store(overruns, std::memory_order_relaxed);
      s.skipped.store(
          s.skipped.load(std::memory_order_relaxed) + static_cast<std::uint64_t>(missed),
          std::memory_order_relaxed);
      if (consecutive > s.max_consecutive_overruns.load(std::memory_order_relaxed))
        s.max_consecutive_overruns.store(consecutive, std::memory_order_relaxed);
    } else {
      consecutive = 0;
    }
    s.consecutive_overruns.store(consecutive, std::memory_order_relaxed);
    ++cycle;
    s.cycles.store(cycle, std::memory_order_release);
  }
  running_.store(false, std::memory_order_release);
}

std::uint64_t RtLoop::progress() const noexcept {
  return shared_->cycles.load(std::memory_order_acquire);
}

std::uint32_t RtLoop::consecutive_overruns() const noexcept {
  return shared_->consecutive_overruns.load(std::memory_order_relaxed);
}

RtStats RtLoop::stats() const {
  const Shared& s = *shared_;
  RtStats r;
  r.cycles = s.cycles.load(std::memory_order_acquire);
  r.overruns = s.overruns.load(std::memory_order_relaxed);
  r.consecutive_overruns = s.consecutive_overruns.load(std::memory_order_relaxed);
  r.max_consecutive_overruns = s.max_consecutive_overruns.load(std::memory_order_relaxed);
  r.skipped_deadlines = s.skipped.load(std::memory_order_relaxed);
  r.max_latency_ns = s.max_latency_ns.load(std::memory_order_relaxed);
  r.max_cycle_ns = s.max_cycle_ns.load(std::memory_order_relaxed);
  r.cycle = s.cycle_hist.snapshot();
  r.latency = s.latency_hist.snapshot();
  return r;
}

RtApplied RtLoop::applied() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->applied;
}

std::optional<std::string> RtLoop::error() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->error;
}

// --- reports -------------------------------------------------------------------------------------

std::string format_histogram(const RtHistogram& h, std::string_view title, std::size_t max_rows) {
  std::ostringstream out;
  const std::uint64_t n = h.total();
  out << title << ": n=" << n << "  mean " << format_us(h.mean_ns()) << " us\n";
  if (n == 0) return out.str();
  out << "  p50 " << format_us(static_cast<double>(h.percentile_ns(0.50))) << "  p90 "
      << format_us(static_cast<double>(h.percentile_ns(0.90))) << "  p99 "
      << format_us(static_cast<double>(h.percentile_ns(0.99))) << "  p99.9 "
      << format_us(static_cast<double>(h.percentile_ns(0.999))) << "  max "
      << format_us(static_cast<double>(h.max_ns)) << " us\n";
  std::size_t first = kRtHistogramBins;
  std::size_t last = 0;
  for (std::size_t i = 0; i < kRtHistogramBins; ++i) {
    if (h.counts[i] != 0) {
      first = std::min(first, i);
      last = i;
    }
  }
  const std::uint64_t overflow = h.counts[kRtHistogramBins];
  std::uint64_t peak = overflow;
  const std::size_t rows = std::max<std::size_t>(max_rows, 1);
  const std::size_t width = first > last ? 1 : (last - first + rows) / rows;
  std::vector<std::pair<std::size_t, std::uint64_t>> groups;  // (first bin, count)
  if (first <= last) {
    for (std::size_t b = first; b <= last; b += width) {
      std::uint64_t c = 0;
      for (std::size_t i = b; i < std::min(b + width, last + 1); ++i) c += h.counts[i];
      groups.emplace_back(b, c);
      peak = std::max(peak, c);
    }
  }
  const double bin_us = static_cast<double>(h.bin_ns) / 1000.0;
  char line[128];
  out << "      range (us)         count\n";
  const auto bar = [peak](std::uint64_t c) {
    const auto len = peak == 0 ? 0
                               : static_cast<std::size_t>(std::lround(
                                     40.0 * static_cast<double>(c) / static_cast<double>(peak)));
    return std::string(c > 0 ? std::max<std::size_t>(len, 1) : 0, '#');
  };
  for (const auto& [b, c] : groups) {
    std::snprintf(line, sizeof line, "  [%7.1f, %7.1f) %10llu ", static_cast<double>(b) * bin_us,
                  static_cast<double>(b + width) * bin_us, static_cast<unsigned long long>(c));
    out << line << bar(c) << '\n';
  }
  if (overflow != 0) {
    std::snprintf(line, sizeof line, "  [%7.1f,     inf) %10llu ",
                  static_cast<double>(kRtHistogramBins) * bin_us,
                  static_cast<unsigned long long>(overflow));
    out << line << bar(overflow) << '\n';
  }
  return out.str();
}

std::string format_rt_report(const RtStats& s, const RtApplied& a, std::int64_t period_ns,
                             std::size_t max_rows) {
  std::ostringstream out;
  out << "period " << format_us(static_cast<double>(period_ns)) << " us; SCHED_FIFO "
      << (a.fifo ? "priority " + std::to_string(a.priority) : std::string("no")) << "; CPU "
      << (a.affinity ? std::to_string(a.cpu) : std::string("any")) << "; memory "
      << (a.memory_locked ? "locked" : "not locked") << "; stack "
      << (a.stack_prefaulted ? "prefaulted" : "not prefaulted") << '\n';
  out << "cycles " << s.cycles << "  overruns " << s.overruns << "  max consecutive "
      << s.max_consecutive_overruns << "  skipped deadlines " << s.skipped_deadlines
      << "  max latency " << format_us(static_cast<double>(s.max_latency_ns)) << " us  max cycle "
      << format_us(static_cast<double>(s.max_cycle_ns)) << " us\n";
  out << format_histogram(s.latency, "wake-up latency", max_rows)
      << format_histogram(s.cycle, "cycle time", max_rows);
  return out.str();
}

}  // namespace comand::daemon
