#include "daemon/watchdog.hpp"

#include <spdlog/spdlog.h>

#include <stdexcept>
#include <string>

namespace comand::daemon {

WatchdogFeeder::WatchdogFeeder(Notifier& notifier, std::function<std::uint64_t()> progress,
                               std::chrono::microseconds interval)
    : notifier_(notifier), progress_(std::move(progress)), interval_(interval) {
  if (!progress_) throw std::invalid_argument("WatchdogFeeder: the progress function is empty");
  if (interval_.count() < 2) {
    throw std::invalid_argument("WatchdogFeeder: interval = " + std::to_string(interval_.count()) +
                                " us: expected at least 2 us (the watchdog timeout)");
}
}

WatchdogFeeder::~WatchdogFeeder() {
  stop();
}

void WatchdogFeeder::start() {
  if (started_) throw std::logic_error("WatchdogFeeder::start() called twice");
  started_ = true;
  last_progress_ = progress_();
  thread_ = std::thread([this] { run(); });
}

void WatchdogFeeder::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool WatchdogFeeder::check_once() {
  const std::uint64_t now = progress_();
  const bool advanced = now != last_progress_;
  last_progress_ = now;
  if (advanced) {
    notifier_.watchdog();
    pings_.fetch_add(1);
    if (stalled_.exchange(false))
      spdlog::info("RT loop advancing again at cycle {}: watchdog fed", now);
  } else if (!stalled_.exchange(true)) {
    spdlog::error("RT loop stalled at cycle {}: watchdog not fed", now);
  }
  checks_.fetch_add(1);  // last: an observer seeing checks() == n sees every effect of check n
  return advanced;
}

void WatchdogFeeder::run() {
  std::unique_lock lock(mutex_);
  auto next = std::chrono::steady_clock::now() + check_period();
  while (!stop_) {
    if (cv_.wait_until(lock, next, [this] { return stop_; })) break;
    lock.unlock();
    check_once();
    lock.lock();
    next += check_period();
    const auto now = std::chrono::steady_clock::now();
    if (next < now) next = now + check_period();  // late (suspended): no burst of checks
  }
}

}  // namespace comand::daemon
