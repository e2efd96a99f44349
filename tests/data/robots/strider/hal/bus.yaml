# Bus plan of the test biped strider (simulation): each leg on its own CAN FD bus at 1 kHz, torso
# and arms on a third at 250 Hz with the IMU. Rated/max torques match the URDF effort limits. The
# mimic joints (elbows, r_grip_mirror) have no drive: their leaders move them.
cycle_rate_hz: 1000
heartbeat_producer_ms: 100
heartbeat_timeout_ms: 250
rpdo_timeout_ms: 20
master_heartbeat_ms: 10
master_heartbeat_timeout_ms: 50
tpdo_miss_limit: 5
sdo_timeout_ms: 50
boot_timeout_ms: 2000

buses:
  - {name: left_leg,  interface: vcan0, bitrate: 1000000, data_bitrate: 5000000}
  - {name: right_leg, interface: vcan1, bitrate: 1000000, data_bitrate: 5000000}
  - {name: upper,     interface: vcan2, bitrate: 1000000, data_bitrate: 5000000}

joints:
  - {name: l_hip_roll,    bus: left_leg,  node:  1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 90, rate_divider: 1}
  - {name: l_hip_pitch,   bus: left_leg,  node:  2, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 70, max_torque_nm: 100, rate_divider: 1}
  - {name: l_knee,        bus: left_leg,  node:  3, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 80, max_torque_nm: 110, rate_divider: 1}
  - {name: l_ankle_pitch, bus: left_leg,  node:  4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 80, rate_divider: 1}
  - {name: l_ankle_roll,  bus: left_leg,  node:  5, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 80, rate_divider: 1}
  - {name: r_hip_roll,    bus: right_leg, node:  6, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 90, rate_divider: 1}
  - {name: r_hip_pitch,   bus: right_leg, node:  7, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 70, max_torque_nm: 100, rate_divider: 1}
  - {name: r_knee,        bus: right_leg, node:  8, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 80, max_torque_nm: 110, rate_divider: 1}
  - {name: r_ankle_pitch, bus: right_leg, node:  9, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 80, rate_divider: 1}
  - {name: r_ankle_roll,  bus: right_leg, node: 10, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 60, max_torque_nm: 80, rate_divider: 1}
  - {name: torso_yaw,     bus: upper,     node: 11, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4}
  - {name: l_shoulder,    bus: upper,     node: 12, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: r_shoulder,    bus: upper,     node: 13, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: r_grip,        bus: upper,     node: 14, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: 1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}

imu: {name: pelvis_imu, bus: upper, node: 40, rate_divider: 1}
