# comand bus plan for COMAN on classic CAN 2.0 at 1 Mbit/s (CANopen CiA 301/402 as any commercial
# drive speaks it): the DEFAULT plan of config/comand/robot.yaml, sim.yaml (the in-process simulator,
# coman-scenario) and hil_vcan.yaml, of config/sim/coman_sim.yaml and of the packaged configuration.
# The CAN FD option (five buses, one 12-byte TPDO per drive, docs/can-protocol.md) is
# config/hal/coman_sim.yaml.
#
# Budget (hal/bus_plan.cpp, docs/hal.md "Classic-CAN budget"): the worst SYNC slot, every frame with
# maximal bit stuffing, plus one sporadic 8-byte frame (SDO, EMCY or heartbeat), must stay below the
# 70 % the HAL warns at. Worst-case classic frame = 47 + 8n + floor((34 + 8n - 1) / 4) bits for n
# data bytes: SYNC with counter (1 byte) 65, RPDO1 controlword + torque (4) 95, TPDO1 statusword +
# position (6) 115, TPDO2 velocity + torque (6) 115, sporadic (8) 135. A drive costs
# 115 + 115 + 95 = 325 bit times per exchange, so at 1 kHz (1000 bit times per cycle):
#   one drive per bus        65 + 325 + 135 = 525  -> 52.5 %
#   two drives per bus       65 + 650 + 135 = 850  -> 85.0 % (over 70 %: refused as a default)
# The IMU (three TPDOs of 8, 6 and 6 bytes: 135 + 115 + 115 = 365) at 1 kHz: 65 + 365 + 135 = 565
# -> 56.5 %, and it cannot share a bus with anything that is sent in every cycle or in its slots.
# So: the 12 leg drives at the full 1 kHz, one per bus (leg_01..leg_12, 52.5 %); the 11
# upper-body drives at 250 Hz (rate_divider 4, CANopen transmission type 4), at most four per bus
# in four different SYNC slots (the HAL staggers them: one drive per slot, 52.5 %) on upper_1
# (waist), upper_2 (left arm), upper_3 (right arm); the IMU alone on `imu` at 1 kHz (56.5 %).
# sync_phase: each upper-body joint in the SYNC slot the HAL gives it on the CAN FD plan
# (coman_sim.yaml), so that either plan gives the controller the same timing (each joint's
# measurement age and torque update cycle): coman-scenario's results are the same on both
# (docs/hal.md "Classic-CAN budget"; tests/hal/test_bus_plan.cpp checks the slots agree).
# Sixteen buses (e.g. four 4-channel PCIe/M.2 CAN cards); the control rate of every joint is that
# of the CAN FD plan. `comanctl bus` shows the load measured from the traffic: 35.6-36.5 % on the
# leg buses, 28.6-36.1 % on the upper-body buses, 39.8 % on the IMU bus (tests/hal/e2e/test_capture.cpp).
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
  - {name: leg_01,  interface: vcan0,  bitrate: 1000000}
  - {name: leg_02,  interface: vcan1,  bitrate: 1000000}
  - {name: leg_03,  interface: vcan2,  bitrate: 1000000}
  - {name: leg_04,  interface: vcan3,  bitrate: 1000000}
  - {name: leg_05,  interface: vcan4,  bitrate: 1000000}
  - {name: leg_06,  interface: vcan5,  bitrate: 1000000}
  - {name: leg_07,  interface: vcan6,  bitrate: 1000000}
  - {name: leg_08,  interface: vcan7,  bitrate: 1000000}
  - {name: leg_09,  interface: vcan8,  bitrate: 1000000}
  - {name: leg_10,  interface: vcan9,  bitrate: 1000000}
  - {name: leg_11,  interface: vcan10, bitrate: 1000000}
  - {name: leg_12,  interface: vcan11, bitrate: 1000000}
  - {name: upper_1, interface: vcan12, bitrate: 1000000}
  - {name: upper_2, interface: vcan13, bitrate: 1000000}
  - {name: upper_3, interface: vcan14, bitrate: 1000000}
  - {name: imu,     interface: vcan15, bitrate: 1000000}

# direction: +1 if positive encoder counts are a positive joint angle (URDF axis); offset_rad:
# joint angle at encoder count 0. rated_torque_nm: joint-side torque at 1000 per mille.
joints:
  - {name: LHipSag,  bus: leg_01,  node:  1, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipLat,  bus: leg_02,  node:  2, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LHipYaw,  bus: leg_03,  node:  3, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: LKneeSag, bus: leg_04,  node:  4, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: LAnkLat,  bus: leg_05,  node:  5, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: LAnkSag,  bus: leg_06,  node:  6, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RHipSag,  bus: leg_07,  node:  7, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipLat,  bus: leg_08,  node:  8, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RHipYaw,  bus: leg_09,  node:  9, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 1}
  - {name: RKneeSag, bus: leg_10,  node: 10, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 1}
  - {name: RAnkLat,  bus: leg_11,  node: 11, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: RAnkSag,  bus: leg_12,  node: 12, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 30, max_torque_nm: 45, rate_divider: 1}
  - {name: WaistLat, bus: upper_1, node: 13, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4, sync_phase: 0}
  - {name: WaistSag, bus: upper_1, node: 14, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 40, max_torque_nm: 60, rate_divider: 4, sync_phase: 1}
  - {name: WaistYaw, bus: upper_1, node: 15, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 25, max_torque_nm: 40, rate_divider: 4, sync_phase: 2}
  - {name: LShSag,   bus: upper_2, node: 16, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4, sync_phase: 3}
  - {name: LShLat,   bus: upper_2, node: 17, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4, sync_phase: 0}
  - {name: LShYaw,   bus: upper_2, node: 18, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4, sync_phase: 1}
  - {name: LElbj,    bus: upper_2, node: 19, gear_ratio: 100, encoder_counts_per_rev: 4096, direction:  1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4, sync_phase: 2}
  - {name: RShSag,   bus: upper_3, node: 20, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4, sync_phase: 3}
  - {name: RShLat,   bus: upper_3, node: 21, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 20, max_torque_nm: 30, rate_divider: 4, sync_phase: 0}
  - {name: RShYaw,   bus: upper_3, node: 22, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 10, max_torque_nm: 15, rate_divider: 4, sync_phase: 1}
  - {name: RElbj,    bus: upper_3, node: 23, gear_ratio: 100, encoder_counts_per_rev: 4096, direction: -1, offset_rad: 0.0, rated_torque_nm: 15, max_torque_nm: 20, rate_divider: 4, sync_phase: 2}

imu: {name: pelvis_imu, bus: imu, node: 40, rate_divider: 1}
