# comand bus plan for COMAN on classic CAN 2.0 (CANopen CiA 301/402 as any commercial drive speaks it).
# Eight classic buses at 1 Mbit/s. Classic frames carry at most 8 bytes, so a drive needs three
# frames per cycle (TPDO1 statusword + position, TPDO2 velocity + torque, RPDO1 controlword +
# target torque: 325 bit times in the worst case of bit stuffing): at 1 kHz only two drives fit a
# bus. The 12 leg drives run at 1 kHz, two per bus (legs_1..legs_6, one bus per pair of adjacent
# joints); the 11 upper-body drives run at 250 Hz (rate_divider 4, CANopen transmission type 4) on
# upper_a (waist, left arm) and upper_b (right arm), where the IMU (node 40, three TPDOs) runs at
# 1 kHz. Worst-case loads 85-89 % (the HAL warns above 70 %): the worst case assumes maximal bit
# stuffing in every frame; `comanctl bus` shows the load measured from the traffic.
# The CAN FD plan (five buses, one 12-byte TPDO per drive) is config/hal/coman_fd.yaml.
# Gear ratios, encoder resolutions and rated torques are the simulator's values: replace them
# with the drive data sheets before using this plan on the robot. No 'eds' keys: every node is the
# built-in generic CiA 402 drive / IMU (config/hal/eds/), which is what the simulator emulates.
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
  - {name: legs_1, interface: vcan0, bitrate: 1000000}
  - {name: legs_2, interface: vcan1, bitrate: 1000000}
  - {name: legs_3, interface: vcan2, bitrate: 1000000}
  - {name: legs_4, interface: vcan3, bitrate: 1000000}
  - {name: legs_5, interface: vcan4, bitrate: 1000000}
  - {name: legs_6, interface: vcan5, bitrate: 1000000}
  - {name: upper_a, interface: vcan6, bitrate: 1000000}
  - {name: upper_b, interface: vcan7, bitrate: 1000000}

joints:
  - {name: LHipSag, bus: legs_1, node: 1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipLat, bus: legs_1, node: 2, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipYaw, bus: legs_2, node: 3, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: LKneeSag, bus: legs_2, node: 4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LAnkLat, bus: legs_3, node: 5, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: LAnkSag, bus: legs_3, node: 6, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RHipSag, bus: legs_4, node: 7, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipLat, bus: legs_4, node: 8, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipYaw, bus: legs_5, node: 9, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: RKneeSag, bus: legs_5, node: 10, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RAnkLat, bus: legs_6, node: 11, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RAnkSag, bus: legs_6, node: 12, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: WaistLat, bus: upper_a, node: 13, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4}
  - {name: WaistSag, bus: upper_a, node: 14, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4}
  - {name: WaistYaw, bus: upper_a, node: 15, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 4}
  - {name: LShSag, bus: upper_a, node: 16, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: LShLat, bus: upper_a, node: 17, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: LShYaw, bus: upper_a, node: 18, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4}
  - {name: LElbj, bus: upper_a, node: 19, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}
  - {name: RShSag, bus: upper_b, node: 20, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: RShLat, bus: upper_b, node: 21, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4}
  - {name: RShYaw, bus: upper_b, node: 22, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4}
  - {name: RElbj, bus: upper_b, node: 23, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4}

imu: {name: pelvis_imu, bus: upper_b, node: 40, rate_divider: 1}
