#include "sim/drives/realtime_runner.hpp"

#include <chrono>

namespace comand::sim {

std::int64_t DriveNetworkRunner::now_ns() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void DriveNetworkRunner::start(bool power_on) {
  if (run_.exchange(true)) return;
  if (power_on) net_.power_on(now_ns());
  steps_.store(net_.steps(), std::memory_order_release);
  thread_ = std::thread([this] {
    while (run_.load(std::memory_order_relaxed)) {
      frames_.fetch_add(net_.poll(now_ns(), std::chrono::milliseconds(1)), std::memory_order_relaxed);
      steps_.store(net_.steps(), std::memory_order_release);
    }
  });
}

void DriveNetworkRunner::stop() {
  run_.store(false);
  if (thread_.joinable()) thread_.join();
}

}  // namespace comand::sim
