#pragma once
// The comand CAN profile: which objects every node maps into which PDO, IMU objects and scaling,
// and the timing parameters shared by the master (hal/robot_hardware.hpp) and the emulated nodes
// (sim/drives/). docs/can-protocol.md is the human-readable form of this file.

#include <array>
#include <cstdint>

#include "hal/canopen.hpp"
#include "hal/cia402.hpp"

namespace comand::hal::protocol {

// SYNC counter overflow (object 0x1019): every rate divider must divide it.
inline constexpr std::uint8_t kSyncCounterOverflow = 240;

// Up to two TPDOs per drive, one RPDO.
struct PdoSet {
  std::array<canopen::PdoMapping, 3> tpdo{};
  std::uint8_t tpdo_count = 0;
  canopen::PdoMapping rpdo{};
  std::uint8_t rpdo_count = 0;
};

// CiA 402 drive. On a CAN FD bus: TPDO1 = statusword, position, velocity, torque (12 bytes).
// On a classic bus: TPDO1 = statusword, position (6 bytes); TPDO2 = velocity, torque (6 bytes).
// RPDO1 = controlword and the target of the joint's mode of operation: target torque 0x6071
// (CST, 4 bytes), target velocity 0x60FF (CSV, 6 bytes) or target position 0x607A (CSP, 6 bytes);
// with torque_offset (CSP/CSV only) also the torque offset 0x60B2 (CiA 402 torque feed-forward,
// int16 per mille): 8 bytes.
[[nodiscard]] PdoSet drive_pdos(bool fd, std::int8_t mode = cia402::kModeCyclicSyncTorque,
                                bool torque_offset = false) noexcept;

// IMU node (vendor objects 0x2100..0x2102): orientation quaternion w,x,y,z (int16, 2^-14),
// angular velocity x,y,z (int16, 1e-3 rad/s), linear acceleration x,y,z (int16, 2e-3 m/s^2), all
// in the IMU frame. Classic bus: TPDO1 orientation (8 bytes), TPDO2 angular velocity (6), TPDO3
// acceleration (6). CAN FD bus: one 20-byte TPDO1 with the three in that order. No RPDO.
[[nodiscard]] PdoSet imu_pdos(bool fd) noexcept;

inline constexpr std::uint16_t kImuOrientation = 0x2100;
inline constexpr std::uint16_t kImuAngularVelocity = 0x2101;
inline constexpr std::uint16_t kImuAcceleration = 0x2102;
inline constexpr double kImuQuaternionScale = 1.0 / 16384.0;
inline constexpr double kImuGyroScale_rad_s = 1e-3;
inline constexpr double kImuAccelScale_m_s2 = 2e-3;
inline constexpr std::uint32_t kDeviceTypeImu = 0x00000000;  // no standard profile (vendor device)

// Communication objects (CiA 301).
inline constexpr std::uint16_t kDeviceType = 0x1000;
inline constexpr std::uint16_t kErrorRegister = 0x1001;
inline constexpr std::uint16_t kProducerHeartbeat = 0x1017;  // uint16, ms
inline constexpr std::uint16_t kConsumerHeartbeat = 0x1016;  // sub 1: uint32 node << 16 | ms
// Drive reaction to a lost master heartbeat (CiA 402 abort connection option code, int16):
// 0 none, 1 fault, 2 disable voltage, 3 quick stop.
inline constexpr std::uint16_t kAbortConnectionOption = 0x6007;
inline constexpr std::uint8_t kMasterNodeId = 0x7F;  // the master's heartbeat: COB-ID 0x77F
inline constexpr std::uint16_t kSyncOverflow = 0x1019;       // uint8
inline constexpr std::uint16_t kRpdoComm = 0x1400;           // +n-1
inline constexpr std::uint16_t kRpdoMap = 0x1600;
inline constexpr std::uint16_t kTpdoComm = 0x1800;
inline constexpr std::uint16_t kTpdoMap = 0x1A00;
inline constexpr std::uint8_t kCommCobId = 1;
inline constexpr std::uint8_t kCommTransmissionType = 2;
inline constexpr std::uint8_t kCommEventTimer = 5;  // RPDO: deadline monitoring (ms)
inline constexpr std::uint8_t kCommSyncStart = 6;

// EMCY codes the emulated drives raise (and the master decodes like any other).
inline constexpr std::uint16_t kEmcyRpdoTimeout = 0x8250;
inline constexpr std::uint16_t kEmcyHeartbeat = 0x8130;  // life guard / heartbeat error
inline constexpr std::uint16_t kEmcyOverCurrent = 0x2310;
inline constexpr std::uint16_t kEmcyDriveTemperature = 0x4310;
inline constexpr std::uint16_t kEmcyEncoder = 0x7305;


}  // namespace comand::hal::protocol
