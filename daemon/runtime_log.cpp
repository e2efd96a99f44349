// Log formatting: the RT side's events (supervisor transitions, HAL events, gains applied) turned
// into log lines.
//
// Thread contract: service() is called from one normal thread at a time (comand's main loop;
// coman-scenario and tests after cycling). It is the only consumer of the events_ ring.
#include <spdlog/spdlog.h>

#include <string>

#include "daemon/runtime.hpp"
#include "daemon/runtime_internal.hpp"

namespace comand::daemon {

const char* to_string(ArmBlocker b) noexcept {
  switch (b) {
    case ArmBlocker::kNone: return "none";
    case ArmBlocker::kDriveNotEnabled: return "drive_not_enabled";
    case ArmBlocker::kNoData: return "no_data";
    case ArmBlocker::kHalFault: return "hal_fault";
    case ArmBlocker::kImuInvalid: return "imu_invalid";
    case ArmBlocker::kControllerBusy: return "controller_busy";
  }
  return "?";
}

const char* to_string(ShutdownPhase p) noexcept {
  switch (p) {
    case ShutdownPhase::kNone: return "none";
    case ShutdownPhase::kStopping: return "stopping";
    case ShutdownPhase::kRampDown: return "ramp_down";
    case ShutdownPhase::kDone: return "done";
  }
  return "?";
}

namespace {

std::string joint_name(const hal::BusPlan& plan, int joint) {
  if (joint >= 0 && static_cast<std::size_t>(joint) < plan.joints.size()) {
    return plan.joints[static_cast<std::size_t>(joint)].name;
  }
  return joint == hal::kImuJoint ? "imu" : "-";
}

}  // namespace

std::size_t Runtime::service() {
  std::size_t n = 0;
  RuntimeEvent e;
  while (events_.try_pop(e)) {
    ++n;
    switch (e.kind) {
      case RuntimeEvent::Kind::kTransition: {
        const auto& t = e.transition;
        const bool fault = t.to == SupervisorState::kDamping || t.to == SupervisorState::kEstop;
        if (fault) {
          spdlog::error("supervisor: {} -> {} at cycle {} (cause: {})", to_string(t.from),
                        to_string(t.to), t.cycle, to_string(t.cause));
        } else {
          spdlog::info("supervisor: {} -> {} at cycle {}", to_string(t.from), to_string(t.to), t.cycle);
        }
        break;
      }
      case RuntimeEvent::Kind::kHal: {
        const hal::HalEvent& h = e.hal;
        const std::string joint = joint_name(plan_, h.joint);
        const std::string bus = h.bus >= 0 && static_cast<std::size_t>(h.bus) < plan_.buses.size()
                                    ? plan_.buses[static_cast<std::size_t>(h.bus)].name
                                    : "-";
        const bool fault = detail::is_fault_event(h.kind, true);  // a disabled drive is reported by the supervisor
        auto level = fault ? spdlog::level::err : spdlog::level::warn;
        if (h.kind == hal::HalEventKind::kTpdoMissed) level = spdlog::level::debug;
        spdlog::log(level, "hal: {} (bus {}, node {}, joint {}, code 0x{:x}) at cycle {}",
                    hal::to_string(h.kind), bus, h.node, joint, h.code, h.cycle);
        break;
      }
      case RuntimeEvent::Kind::kParamsApplied:
        spdlog::info("gains applied at cycle {}", e.cycle);
        break;
      case RuntimeEvent::Kind::kRequestDeferred:
        break;
      case RuntimeEvent::Kind::kArmRefused:
        spdlog::error("supervisor: reset refused at cycle {}: not ready within arm_timeout_s "
                      "(blocker: {}, joint {})",
                      e.cycle, to_string(static_cast<ArmBlocker>(e.code)), joint_name(plan_, e.hal.joint));
        break;
      case RuntimeEvent::Kind::kHalEventsLost:
        spdlog::error("hal: {} events lost (HAL event queue full) at cycle {}: treated as a fault",
                      e.hal.code, e.cycle);
        break;
      case RuntimeEvent::Kind::kShutdown:
        spdlog::info("shutdown: {} at cycle {}", to_string(static_cast<ShutdownPhase>(e.code)), e.cycle);
        break;
    }
  }
  const std::uint64_t dropped = events_dropped_.exchange(0);
  if (dropped > 0) spdlog::warn("runtime: {} log events dropped (ring full)", dropped);
  return n;
}

}  // namespace comand::daemon
