#pragma once
// CiA 402 drive profile: objects, statusword decoding, controlword sequencing on the master side,
// the device-side state machine (used by the drive emulation and tests), and the unit conversion
// between drive units (encoder counts, counts/s, per mille of rated torque) and joint SI units.

#include <cstdint>

namespace comand::hal::cia402 {

// Objects used (CiA 402 part 2).
inline constexpr std::uint16_t kControlword = 0x6040;
inline constexpr std::uint16_t kStatusword = 0x6041;
inline constexpr std::uint16_t kModesOfOperation = 0x6060;
inline constexpr std::uint16_t kModesOfOperationDisplay = 0x6061;
inline constexpr std::uint16_t kPositionActual = 0x6064;   // int32, encoder counts (motor side)
inline constexpr std::uint16_t kVelocityActual = 0x606C;   // int32, counts/s
inline constexpr std::uint16_t kTargetTorque = 0x6071;     // int16, per mille of rated torque
inline constexpr std::uint16_t kMaxTorque = 0x6072;        // uint16, per mille of rated torque
inline constexpr std::uint16_t kMotorRatedTorque = 0x6076; // uint32, mN·m
inline constexpr std::uint16_t kTorqueActual = 0x6077;     // int16, per mille of rated torque
inline constexpr std::uint16_t kTargetPosition = 0x607A;   // int32, encoder counts (CSP)
inline constexpr std::uint16_t kHomeOffset = 0x607C;       // int32, position counts after homing
inline constexpr std::uint16_t kHomingMethod = 0x6098;     // int8 (CiA 402-2 §10.4; 35/37 = current position)
inline constexpr std::uint16_t kHomingSpeeds = 0x6099;     // :01 search for switch, :02 search for zero, uint32 counts/s
inline constexpr std::uint16_t kHomingAcceleration = 0x609A;  // uint32, counts/s²
inline constexpr std::uint16_t kTargetVelocity = 0x60FF;   // int32, counts/s (CSV)
inline constexpr std::uint16_t kTorqueOffset = 0x60B2;     // int16, per mille: CSP/CSV torque feed-forward
// uint32: bit 5 homing, bit 7 CSP, bit 8 CSV, bit 9 CST
inline constexpr std::uint16_t kSupportedModes = 0x6502;
inline constexpr std::int8_t kModeHoming = 6;
inline constexpr std::int8_t kModeCyclicSyncPosition = 8;
inline constexpr std::int8_t kModeCyclicSyncVelocity = 9;
inline constexpr std::int8_t kModeCyclicSyncTorque = 10;
// The 0x6502 bit of a mode of operation (1..10), 0 for others.
[[nodiscard]] constexpr std::uint32_t supported_mode_bit(std::int8_t mode) noexcept {
  return mode >= 1 && mode <= 10 ? (1U << (mode - 1)) : 0U;
}
// "CSP", "CSV", "CST", "homing" or "mode N".
[[nodiscard]] const char* mode_name(std::int8_t mode) noexcept;
[[nodiscard]] inline bool is_cyclic_mode(std::int8_t mode) noexcept {
  return mode == kModeCyclicSyncPosition || mode == kModeCyclicSyncVelocity || mode == kModeCyclicSyncTorque;
}
inline constexpr std::uint16_t kCwHomingStart = 0x0010;      // controlword bit 4 in homing mode
inline constexpr std::uint16_t kSwHomingAttained = 0x1000;   // statusword bit 12 in homing mode
inline constexpr std::uint16_t kSwHomingError = 0x2000;      // statusword bit 13 in homing mode
inline constexpr std::uint16_t kSwTargetReached = 0x0400;    // statusword bit 10
inline constexpr std::uint32_t kDeviceTypeServo = 0x00020192;  // 0x1000: profile 402, servo drive

// Controlword commands (CiA 402 table 31).
inline constexpr std::uint16_t kCwDisableVoltage = 0x0000;
inline constexpr std::uint16_t kCwQuickStop = 0x0002;
inline constexpr std::uint16_t kCwShutdown = 0x0006;
inline constexpr std::uint16_t kCwSwitchOn = 0x0007;  // also "disable operation"
inline constexpr std::uint16_t kCwEnableOperation = 0x000F;
inline constexpr std::uint16_t kCwFaultReset = 0x0080;  // acts on the rising edge of bit 7

enum class State : std::uint8_t {
  kNotReadyToSwitchOn,
  kSwitchOnDisabled,
  kReadyToSwitchOn,
  kSwitchedOn,
  kOperationEnabled,
  kQuickStopActive,
  kFaultReactionActive,
  kFault,
  kUnknown,  // statusword pattern matching no state
};
[[nodiscard]] const char* to_string(State s) noexcept;

// State from statusword bits 0-3, 5, 6 (CiA 402 table 30).
[[nodiscard]] State decode_statusword(std::uint16_t sw) noexcept;
// Statusword a device reports in a state (voltage-enabled and remote bits included).
[[nodiscard]] std::uint16_t encode_statusword(State s) noexcept;
inline constexpr std::uint16_t kSwWarning = 0x0080;
inline constexpr std::uint16_t kSwRemote = 0x0200;

// Master side: the controlword that moves a drive one step toward the goal. A fault is latched:
// it is left only after request_fault_reset(), which produces a rising edge of bit 7.
class DriveSequencer {
 public:
  enum class Goal : std::uint8_t { kDisabled, kOperationEnabled, kQuickStop };

  void set_goal(Goal g) noexcept { goal_ = g; }
  [[nodiscard]] Goal goal() const noexcept { return goal_; }
  void request_fault_reset() noexcept {
    reset_requested_ = true;
    reset_failed_ = false;
    reset_attempts_ = 0;
  }
  // True if the last reset request gave up (the drive stayed in Fault after every edge).
  [[nodiscard]] bool fault_reset_failed() const noexcept { return reset_failed_; }
  [[nodiscard]] bool fault_reset_pending() const noexcept { return reset_requested_; }
  // Next controlword for a drive whose statusword decodes to `current`. Real-time safe.
  [[nodiscard]] std::uint16_t next(State current) noexcept;

 private:
  Goal goal_ = Goal::kDisabled;
  static constexpr int kMaxResetAttempts = 4;
  bool reset_requested_ = false;
  bool reset_failed_ = false;
  int reset_attempts_ = 0;
  std::uint16_t last_ = kCwDisableVoltage;
};

// Device side: the power state machine of one drive (CiA 402 figure 4).
class DeviceStateMachine {
 public:
  // Apply a received controlword. Returns true if the state changed.
  bool on_controlword(std::uint16_t cw) noexcept;
  // Internal fault: Fault Reaction Active, then Fault on the next step().
  void raise_fault() noexcept;
  // Advance automatic transitions (boot to Switch On Disabled, fault reaction to Fault).
  void step() noexcept;
  void reset() noexcept { *this = DeviceStateMachine{}; }
  [[nodiscard]] State state() const noexcept { return state_; }
  [[nodiscard]] std::uint16_t statusword() const noexcept { return encode_statusword(state_); }
  // True when torque may be applied (Operation Enabled).
  [[nodiscard]] bool torque_enabled() const noexcept { return state_ == State::kOperationEnabled; }

 private:
  State state_ = State::kNotReadyToSwitchOn;
  std::uint16_t last_cw_ = 0;
};

// Conversion between drive units and joint units for one joint. Encoder counts are at the motor
// (before the gear); joint angle q = direction · counts · 2π / (counts_per_rev · gear) + offset.
// Torques are per mille of the joint-side rated torque. Real-time safe.
struct JointScaling {
  double counts_per_rev = 4096.0;  // motor encoder counts per motor revolution
  double gear_ratio = 100.0;       // motor revolutions per joint revolution
  int direction = 1;               // +1 or -1
  double offset_rad = 0.0;         // joint angle at zero counts
  double rated_torque_nm = 1.0;    // joint-side torque at 1000 per mille

  [[nodiscard]] double position_rad(std::int32_t counts) const noexcept;
  [[nodiscard]] double velocity_rad_s(std::int32_t counts_per_s) const noexcept;
  [[nodiscard]] double torque_nm(std::int16_t permille) const noexcept;
  // Inverse conversions, rounded to nearest and saturated to the integer range.
  [[nodiscard]] std::int32_t position_counts(double rad) const noexcept;
  [[nodiscard]] std::int32_t velocity_counts_per_s(double rad_s) const noexcept;
  [[nodiscard]] std::int16_t torque_permille(double nm) const noexcept;
  // Joint angle represented by one count (resolution), rad.
  [[nodiscard]] double rad_per_count() const noexcept;
};

}  // namespace comand::hal::cia402
