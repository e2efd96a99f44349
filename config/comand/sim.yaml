# comand on the simulated COMAN inside the daemon (docs/daemon.md): the Bullet world runs in this
# process and every CiA 402 drive and the IMU are emulated on in-process CAN buses, so the whole
# daemon code path (HAL, supervisor, controller) runs on any Linux machine in real time.
# The buses are those of the robot's default plan: sixteen classic CAN 2.0 buses at 1 Mbit/s
# (config/hal/coman_classic.yaml, docs/hal.md "Classic-CAN budget"). The CAN FD option (five buses)
# is the bus plan ../hal/coman_sim.yaml.
# Paths are relative to this file. Every key is checked: an unknown key or a bad value stops comand
# with a message naming this file, the key and the value.
robot: ../robots/coman/robot.yaml
bus_plan: ../hal/coman_classic.yaml
controller_params: ../controller/coman.yaml  # gains; `comanctl gains save` writes here
backend: inproc_sim
simulation:
  scenario: ../scenarios/stand_flat.yaml     # terrain, initial posture, sensor noise
period_s: 0.001
realtime: {priority: 80, cpu: -1, lock_memory: true}
supervisor:
  max_tilt_deg: 40
  qp_failure_streak: 5
  estimator_failure_streak: 5
  deadline_miss_streak: 20
  arm_ramp_s: 0.5
  auto_arm: true
  deadline_window_cycles: 1000  # windowed rule: 100 misses among the last 1000 cycles damp
  deadline_window_misses: 100
  stall_timeout_s: 1.0          # a cycle starting this late damps (shared VMs under load stall for 0.1-0.5 s)
  arm_timeout_s: 2.0            # a reset whose drives are not ready by then is refused (reason in status)
  shutdown_stand_timeout_s: 5.0 # SIGTERM: stop walking and stand within this, then
  shutdown_ramp_s: 1.0          # ramp the torque to zero over this
damping: {kd_nm_s_rad: 2.0, max_torque_nm: 10.0}
control_socket: {path: /tmp/comand/comand.sock, mode: 0660, max_clients: 16,
                 read_timeout_ms: 5000, write_timeout_ms: 5000, idle_timeout_ms: 60000}
# `comanctl gains save/load` may touch only regular .yaml files in these directories (docs/safety.md).
gains_files: {directories: [../controller], max_bytes: 262144}
telemetry: {enabled: true, directory: /tmp/comand/telemetry, max_file_mb: 64, max_files: 5, decimation: 10}
# The live view in the browser (docs/viewer.md): http://127.0.0.1:8765/ while comand runs.
viewer: {enabled: true, address: 127.0.0.1, port: 8765, read_only: false, web_root: ../../web,
         rate_hz: 50, max_clients: 8}
log_level: info
