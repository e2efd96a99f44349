# comand bus plan for COMAN (simulation defaults; docs/can-protocol.md explains every key).
# Five CAN FD buses at 1 Mbit/s arbitration / 5 Mbit/s data phase. Each leg spans two buses (hip
# chain, knee-ankle chain) so the 12 leg drives run at the full 1 kHz SYNC rate with three drives
# per bus; the legs' buses carry nothing else. The 11 upper-body drives share the fifth bus at
# 250 Hz (rate_divider 4, CANopen transmission type 4) in SYNC slots the HAL chooses to flatten
# the worst cycle; the IMU (node 40) is on that bus at 1 kHz.
# Gear ratios, encoder resolutions and rated torques are the simulator's values: replace them
# with the drive data sheets before using this plan on the robot.
cycle_rate_hz: 1000
heartbeat_producer_ms: 100
heartbeat_timeout_ms: 250
rpdo_timeout_ms: 20
master_heartbeat_ms: 10           # the master's heartbeat (node 127, COB-ID 0x77F) on every bus
master_heartbeat_timeout_ms: 50   # drives: 0x1016 consumer time; 0x6007 = 1: Fault without it
tpdo_miss_limit: 5
sdo_timeout_ms: 50
boot_timeout_ms: 2000

buses:
  - {name: legs_a, interface: vcan0, bitrate: 1000000, data_bitrate: 5000000}
  - {name: legs_b, interface: vcan1, bitrate: 1000000, data_bitrate: 5000000}
  - {name: legs_c, interface: vcan2, bitrate: 1000000, data_bitrate: 5000000}
  - {name: legs_d, interface: vcan3, bitrate: 1000000, data_bitrate: 5000000}
  - {name: upper,  interface: vcan4, bitrate: 1000000, data_bitrate: 5000000}

# direction: +1 if positive encoder counts are a positive joint angle (URDF axis); offset_rad:
# joint angle at encoder count 0. rated_torque_nm: joint-side torque at 1000 per mille.
joints:
  - {name: LHipSag,  bus: legs_a, node:  1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipLat,  bus: legs_a, node:  2, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipYaw,  bus: legs_a, node:  3, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: LKneeSag, bus: legs_b, node:  4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LAnkLat,  bus: legs_b, node:  5, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: LAnkSag,  bus: legs_b, node:  6, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RHipSag,  bus: legs_c, node:  7, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipLat,  bus: legs_c, node:  8, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipYaw,  bus: legs_c, node:  9, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: RKneeSag, bus: legs_d, node: 10, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RAnkLat,  bus: legs_d, node: 11, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RAnkSag,  bus: legs_d, node: 12, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: WaistLat, bus: upper , node: 13, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4}
  - {name: WaistSag, bus: upper , node: 14, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4}
  - {name: WaistYaw, bus: upper , node: 15, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 4}
  - {name: LShSag,   bus: upper , node: 16, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: LShLat,   bus: upper , node: 17, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: LShYaw,   bus: upper , node: 18, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4}
  - {name: LElbj,    bus: upper , node: 19, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}
  - {name: RShSag,   bus: upper , node: 20, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: RShLat,   bus: upper , node: 21, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: RShYaw,   bus: upper , node: 22, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4}
  - {name: RElbj,    bus: upper , node: 23, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}

imu: {name: pelvis_imu, bus: upper, node: 40, rate_divider: 1}
