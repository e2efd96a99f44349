# comand against coman-sim over virtual CAN (hardware-in-the-loop, docs/daemon.md): coman-sim
# (config/sim/coman_sim.yaml) emulates the drives and the IMU on vcan0..vcan15 in its own process,
# on the robot's default plan: sixteen classic CAN 2.0 buses at 1 Mbit/s (config/hal/coman_classic.yaml).
# The CAN FD option: bus_plan ../hal/coman_sim.yaml with interfaces {legs_a: vcan0, legs_b: vcan1,
# legs_c: vcan2, legs_d: vcan3, upper: vcan4}, in both this file and coman-sim's.
# coman-sim holds the robot on its gantry until the drives are enabled and torque arrives, then
# for hold_release_delay_s (0.5 s): keep that equal to supervisor.arm_ramp_s here. HIL test and
# the test's relaxed copies for a VM: docs/hal.md "HIL".
robot: ../robots/coman/robot.yaml
bus_plan: ../hal/coman_classic.yaml
controller_params: ../controller/coman.yaml
backend: socketcan
interfaces: {leg_01: vcan0, leg_02: vcan1, leg_03: vcan2, leg_04: vcan3, leg_05: vcan4, leg_06: vcan5, leg_07: vcan6, leg_08: vcan7, leg_09: vcan8, leg_10: vcan9, leg_11: vcan10, leg_12: vcan11, upper_1: vcan12, upper_2: vcan13, upper_3: vcan14, imu: vcan15}
period_s: 0.001
read_timeout_us: 600
realtime: {priority: 80, cpu: -1, lock_memory: true}
supervisor: {max_tilt_deg: 40, qp_failure_streak: 5, estimator_failure_streak: 5, deadline_miss_streak: 50, arm_ramp_s: 0.5, auto_arm: true, deadline_window_cycles: 1000, deadline_window_misses: 100, stall_timeout_s: 0.25, shutdown_stand_timeout_s: 5.0, shutdown_ramp_s: 1.0}
damping: {kd_nm_s_rad: 2.0, max_torque_nm: 10.0}
control_socket: {path: /run/comand/comand.sock, mode: 0660}
# `comanctl gains save/load` may touch only regular .yaml files in these directories (docs/safety.md).
gains_files: {directories: [../controller], max_bytes: 262144}
telemetry: {enabled: true, directory: /var/log/comand, decimation: 10}
log_level: info
