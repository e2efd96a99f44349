#pragma once
// Helpers shared by the runtime's implementation files (daemon/runtime*.cpp); not an API.
// Every function here is real-time safe (noexcept, no allocation).

#include <time.h>

#include <cstdint>

#include "hal/robot_hardware.hpp"

namespace comand::daemon::detail {

inline std::int64_t monotonic_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

// A HAL event that latches a fault (estop: a drive disabling itself was asked for).
inline bool is_fault_event(hal::HalEventKind k, bool estop) noexcept {
  switch (k) {
    case hal::HalEventKind::kDriveFault:
    case hal::HalEventKind::kNodeLost:
    case hal::HalEventKind::kHeartbeatTimeout:
    case hal::HalEventKind::kNmtStateChanged:
    case hal::HalEventKind::kNodeRebooted:
    case hal::HalEventKind::kBusOff:
      return true;
    case hal::HalEventKind::kDriveDisabled:
      return !estop;  // a quick stop we asked for is not a fault
    default:
      return false;
  }
}

}  // namespace comand::daemon::detail
