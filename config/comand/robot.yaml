# comand on the real COMAN (docs/deployment.md): five CAN buses can0..can4 at 1 Mbit/s (CAN FD
# data phase 5 Mbit/s), configured by systemd-networkd (systemd/network/). Installed as
# /etc/comand/comand.yaml by the package; the service runs `comand --config /etc/comand/comand.yaml`.
# NOTE: the drive scaling in the bus plan (gear ratios, encoder resolutions, rated torques) is a
# simulator placeholder until checked against the COMAN drives (docs/status.md).
robot: ../robots/coman/robot.yaml
bus_plan: ../hal/coman_sim.yaml
controller_params: ../controller/coman.yaml
backend: socketcan
interfaces: {legs_a: can0, legs_b: can1, legs_c: can2, legs_d: can3, upper: can4}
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
