#include "hal/cia402.hpp"

#include <cmath>
#include <limits>
#include <numbers>

namespace comand::hal::cia402 {

const char* mode_name(std::int8_t mode) noexcept {
  switch (mode) {
    case kModeCyclicSyncPosition: return "CSP";
    case kModeCyclicSyncVelocity: return "CSV";
    case kModeCyclicSyncTorque: return "CST";
    case kModeHoming: return "homing";
    default: return "unknown mode";
  }
}

const char* to_string(State s) noexcept {
  switch (s) {
    case State::kNotReadyToSwitchOn: return "not ready to switch on";
    case State::kSwitchOnDisabled: return "switch on disabled";
    case State::kReadyToSwitchOn: return "ready to switch on";
    case State::kSwitchedOn: return "switched on";
    case State::kOperationEnabled: return "operation enabled";
    case State::kQuickStopActive: return "quick stop active";
    case State::kFaultReactionActive: return "fault reaction active";
    case State::kFault: return "fault";
    case State::kUnknown: return "unknown";
  }
  return "?";
}

State decode_statusword(std::uint16_t sw) noexcept {
  if ((sw & 0x4F) == 0x00) return State::kNotReadyToSwitchOn;
  if ((sw & 0x4F) == 0x40) return State::kSwitchOnDisabled;
  if ((sw & 0x6F) == 0x21) return State::kReadyToSwitchOn;
  if ((sw & 0x6F) == 0x23) return State::kSwitchedOn;
  if ((sw & 0x6F) == 0x27) return State::kOperationEnabled;
  if ((sw & 0x6F) == 0x07) return State::kQuickStopActive;
  if ((sw & 0x4F) == 0x0F) return State::kFaultReactionActive;
  if ((sw & 0x4F) == 0x08) return State::kFault;
  return State::kUnknown;
}

std::uint16_t encode_statusword(State s) noexcept {
  switch (s) {
    case State::kNotReadyToSwitchOn: return 0x0000;
    case State::kSwitchOnDisabled: return 0x0040 | kSwRemote;
    case State::kReadyToSwitchOn: return 0x0031 | kSwRemote;
    case State::kSwitchedOn: return 0x0033 | kSwRemote;
    case State::kOperationEnabled: return 0x0037 | kSwRemote;
    case State::kQuickStopActive: return 0x0017 | kSwRemote;
    case State::kFaultReactionActive: return 0x001F | kSwRemote;
    case State::kFault: return 0x0018 | kSwRemote;
    case State::kUnknown: return 0x0000;
  }
  return 0;
}

std::uint16_t DriveSequencer::next(State current) noexcept {
  std::uint16_t cw = kCwDisableVoltage;
  if (current == State::kFault || current == State::kFaultReactionActive) {
    if (reset_requested_ && current == State::kFault) {
      // Rising edges of bit 7 (low one cycle, high the next) for a bounded number of attempts.
      if ((last_ & kCwFaultReset) != 0) {
        cw = kCwDisableVoltage;
      } else if (reset_attempts_ < kMaxResetAttempts) {
        cw = kCwFaultReset;
        ++reset_attempts_;
      } else {
        reset_requested_ = false;  // the fault persists: stay latched
        reset_failed_ = true;
      }
    }
    last_ = cw;
    return cw;
  }
  reset_requested_ = false;
  reset_attempts_ = 0;
  switch (goal_) {
    case Goal::kDisabled:
      cw = kCwDisableVoltage;
      break;
    case Goal::kQuickStop:
      cw = (current == State::kSwitchOnDisabled || current == State::kNotReadyToSwitchOn)
               ? kCwDisableVoltage
               : kCwQuickStop;
      break;
    case Goal::kOperationEnabled:
      switch (current) {
        case State::kSwitchOnDisabled: cw = kCwShutdown; break;
        case State::kReadyToSwitchOn: cw = kCwSwitchOn; break;
        case State::kSwitchedOn:
        case State::kOperationEnabled: cw = kCwEnableOperation; break;
        case State::kQuickStopActive: cw = kCwDisableVoltage; break;  // leave via Switch On Disabled
        default: cw = kCwDisableVoltage; break;
      }
      break;
  }
  last_ = cw;
  return cw;
}

namespace {
enum class Command : std::uint8_t { kNone, kShutdown, kSwitchOn, kEnableOperation, kDisableVoltage, kQuickStop };
Command decode_command(std::uint16_t cw) noexcept {
  if ((cw & 0x0002) == 0) return Command::kDisableVoltage;
  if ((cw & 0x0006) == 0x0002) return Command::kQuickStop;
  if ((cw & 0x0007) == 0x0006) return Command::kShutdown;
  if ((cw & 0x000F) == 0x0007) return Command::kSwitchOn;
  if ((cw & 0x000F) == 0x000F) return Command::kEnableOperation;
  return Command::kNone;
}
}  // namespace

bool DeviceStateMachine::on_controlword(std::uint16_t cw) noexcept {
  const State before = state_;
  const bool reset_edge = (cw & kCwFaultReset) != 0 && (last_cw_ & kCwFaultReset) == 0;
  last_cw_ = cw;
  if (state_ == State::kFault) {
    if (reset_edge) state_ = State::kSwitchOnDisabled;  // T15
    return state_ != before;
  }
  if ((cw & kCwFaultReset) != 0) return false;  // bit 7 set: other commands ignored
  const Command c = decode_command(cw);
  switch (state_) {
    case State::kSwitchOnDisabled:
      if (c == Command::kShutdown) state_ = State::kReadyToSwitchOn;  // T2
      break;
    case State::kReadyToSwitchOn:
      if (c == Command::kSwitchOn) state_ = State::kSwitchedOn;  // T3
      else if (c == Command::kEnableOperation) state_ = State::kOperationEnabled;  // T3 + T4
      else if (c == Command::kDisableVoltage || c == Command::kQuickStop) state_ = State::kSwitchOnDisabled;  // T7
      break;
    case State::kSwitchedOn:
      if (c == Command::kEnableOperation) state_ = State::kOperationEnabled;  // T4
      else if (c == Command::kShutdown) state_ = State::kReadyToSwitchOn;     // T6
      else if (c == Command::kDisableVoltage || c == Command::kQuickStop) state_ = State::kSwitchOnDisabled;  // T10
      break;
    case State::kOperationEnabled:
      if (c == Command::kSwitchOn) state_ = State::kSwitchedOn;                 // T5
      else if (c == Command::kShutdown) state_ = State::kReadyToSwitchOn;       // T8
      else if (c == Command::kDisableVoltage) state_ = State::kSwitchOnDisabled;  // T9
      else if (c == Command::kQuickStop) state_ = State::kQuickStopActive;       // T11
      break;
    case State::kQuickStopActive:
      if (c == Command::kDisableVoltage) state_ = State::kSwitchOnDisabled;  // T12
      else if (c == Command::kEnableOperation) state_ = State::kOperationEnabled;  // T16
      break;
    default:
      break;
  }
  return state_ != before;
}

void DeviceStateMachine::raise_fault() noexcept {
  if (state_ != State::kFault) state_ = State::kFaultReactionActive;  // T13
}

void DeviceStateMachine::step() noexcept {
  if (state_ == State::kNotReadyToSwitchOn) state_ = State::kSwitchOnDisabled;  // T1
  else if (state_ == State::kFaultReactionActive) state_ = State::kFault;       // T14
}

// ---- units
namespace {
template <typename T>
T saturate_round(double v) noexcept {
  if (!std::isfinite(v)) return v < 0 ? std::numeric_limits<T>::min() : (std::isnan(v) ? T{0} : std::numeric_limits<T>::max());
  const double r = std::nearbyint(v);
  if (r >= static_cast<double>(std::numeric_limits<T>::max())) return std::numeric_limits<T>::max();
  if (r <= static_cast<double>(std::numeric_limits<T>::min())) return std::numeric_limits<T>::min();
  return static_cast<T>(r);
}
}  // namespace

double JointScaling::rad_per_count() const noexcept {
  return 2.0 * std::numbers::pi / (counts_per_rev * gear_ratio);
}
double JointScaling::position_rad(std::int32_t counts) const noexcept {
  return direction * static_cast<double>(counts) * rad_per_count() + offset_rad;
}
double JointScaling::velocity_rad_s(std::int32_t counts_per_s) const noexcept {
  return direction * static_cast<double>(counts_per_s) * rad_per_count();
}
double JointScaling::torque_nm(std::int16_t permille) const noexcept {
  return direction * static_cast<double>(permille) * rated_torque_nm / 1000.0;
}
std::int32_t JointScaling::position_counts(double rad) const noexcept {
  return saturate_round<std::int32_t>((rad - offset_rad) / rad_per_count() * direction);
}
std::int32_t JointScaling::velocity_counts_per_s(double rad_s) const noexcept {
  return saturate_round<std::int32_t>(rad_s / rad_per_count() * direction);
}
std::int16_t JointScaling::torque_permille(double nm) const noexcept {
  return saturate_round<std::int16_t>(nm * 1000.0 / rated_torque_nm * direction);
}

}  // namespace comand::hal::cia402
