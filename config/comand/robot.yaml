# comand on the real COMAN (docs/deployment.md): sixteen classic CAN buses can0..can15 at 1 Mbit/s
# (config/hal/coman_classic.yaml: one leg drive per bus at 1 kHz, upper body at 250 Hz, the IMU on
# its own bus; docs/hal.md "Classic-CAN budget"), configured by systemd-networkd (systemd/network/).
# For CAN FD hardware: bus_plan ../hal/coman_sim.yaml (five FD buses) and its interfaces
# {legs_a: can0, legs_b: can1, legs_c: can2, legs_d: can3, upper: can4}. Installed as
# /etc/comand/comand.yaml by the package; the service runs `comand --config /etc/comand/comand.yaml`.
# NOTE: the drive scaling in the bus plan (gear ratios, encoder resolutions, rated torques) is a
# simulator placeholder until checked against the COMAN drives (docs/status.md).
robot: ../robots/coman/robot.yaml
bus_plan: ../hal/coman_classic.yaml
controller_params: ../controller/coman.yaml
backend: socketcan
interfaces: {leg_01: can0, leg_02: can1, leg_03: can2, leg_04: can3, leg_05: can4, leg_06: can5, leg_07: can6, leg_08: can7, leg_09: can8, leg_10: can9, leg_11: can10, leg_12: can11, upper_1: can12, upper_2: can13, upper_3: can14, imu: can15}
period_s: 0.001
read_timeout_us: 400
realtime: {priority: 80, cpu: 1, lock_memory: true}
supervisor: {max_tilt_deg: 30, qp_failure_streak: 3, estimator_failure_streak: 3, deadline_miss_streak: 10, arm_ramp_s: 2.0, auto_arm: false,
             deadline_window_cycles: 1000, deadline_window_misses: 20, stall_timeout_s: 0.02,
             arm_timeout_s: 3.0, shutdown_stand_timeout_s: 5.0, shutdown_ramp_s: 2.0}
damping: {kd_nm_s_rad: 2.0, max_torque_nm: 10.0}
control_socket: {path: /run/comand/comand.sock, mode: 0660, group: comand}
# `comanctl gains save/load` may touch only regular .yaml files in these directories (docs/safety.md).
gains_files: {directories: [../controller], max_bytes: 262144}
telemetry: {enabled: true, directory: /var/log/comand, max_file_mb: 64, max_files: 10, decimation: 1}
log_level: info
