#pragma once
// Feeds the service manager's watchdog only while the RT loop advances: every interval/2 a thread
// compares the loop's progress counter with the previous check and sends WATCHDOG=1 only if it
// moved. A stalled loop therefore stops the pings and systemd restarts the service after
// WatchdogSec. Not real-time; the RT side only increments its counter.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>

#include "daemon/notifier.hpp"

namespace comand::daemon {

class WatchdogFeeder {
 public:
  // `interval` is the watchdog timeout (e.g. Notifier::watchdog_interval()); checks run every
  // interval/2. Throws std::invalid_argument for a non-positive interval or an empty progress.
  WatchdogFeeder(Notifier& notifier, std::function<std::uint64_t()> progress,
                 std::chrono::microseconds interval);
  ~WatchdogFeeder();  // stop()
  WatchdogFeeder(const WatchdogFeeder&) = delete;
  WatchdogFeeder& operator=(const WatchdogFeeder&) = delete;

  // Takes the current progress as the baseline and starts the checking thread. Throws
  // std::logic_error when already started.
  void start();
  void stop();  // joins; idempotent

  // One check (what the thread does every interval/2): pings and returns true when progress
  // advanced since the previous check. Logs once when the loop stalls and once when it resumes.
  bool check_once();

  [[nodiscard]] std::chrono::microseconds check_period() const noexcept { return interval_ / 2; }
  [[nodiscard]] std::uint64_t checks() const noexcept { return checks_.load(); }  // completed
  [[nodiscard]] std::uint64_t pings() const noexcept { return pings_.load(); }
  [[nodiscard]] bool stalled() const noexcept { return stalled_.load(); }
  // Whether the checking thread exists (between start() and stop()); call from the owner only.
  [[nodiscard]] bool running() const noexcept { return thread_.joinable(); }

 private:
  void run();

  Notifier& notifier_;
  std::function<std::uint64_t()> progress_;
  std::chrono::microseconds interval_;
  std::uint64_t last_progress_ = 0;  // check_once() only
  std::atomic<std::uint64_t> checks_{0};
  std::atomic<std::uint64_t> pings_{0};
  std::atomic<bool> stalled_{false};
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  bool started_ = false;
  std::thread thread_;
};

}  // namespace comand::daemon
