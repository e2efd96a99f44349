#pragma once
// Runs a DriveNetwork on its own thread in real time: poll(CLOCK_MONOTONIC now, 1 ms wait) in a
// loop. The same DriveNetwork code as lockstep; only the pacing differs (the master's SYNCs decide
// when physics advances). This is the core of `coman-sim`.

#include <atomic>
#include <cstdint>
#include <thread>

#include "sim/drives/drive_network.hpp"

namespace comand::sim {

class DriveNetworkRunner {
 public:
  explicit DriveNetworkRunner(DriveNetwork& net) : net_(net) {}
  ~DriveNetworkRunner() { stop(); }
  DriveNetworkRunner(const DriveNetworkRunner&) = delete;
  DriveNetworkRunner& operator=(const DriveNetworkRunner&) = delete;

  // Powers on every node (power_on false: the nodes keep the state the caller brought them to,
  // e.g. booted in lockstep) and starts the thread.
  void start(bool power_on = true);
  // Stops and joins the thread (idempotent).
  void stop();
  [[nodiscard]] std::uint64_t frames() const noexcept { return frames_.load(std::memory_order_relaxed); }
  // DriveNetwork::steps() as of the thread's last poll (physics periods advanced: every node of
  // those cycles has answered their SYNC), readable from any thread.
  [[nodiscard]] std::uint64_t steps() const noexcept { return steps_.load(std::memory_order_acquire); }

  // Monotonic time in ns (the clock the runner hands to the nodes).
  [[nodiscard]] static std::int64_t now_ns() noexcept;

 private:
  DriveNetwork& net_;
  std::atomic<bool> run_{false};
  std::atomic<std::uint64_t> frames_{0};
  std::atomic<std::uint64_t> steps_{0};
  std::thread thread_;
};

}  // namespace comand::sim
