# comand on the published COMAN URDF (tests/data/robots/coman_published): config/comand/sim.yaml
# with this robot, its 29-joint bus plan and the built-in controller defaults (no gains file).
robot: ../robot.yaml
bus_plan: ../hal/bus.yaml
backend: inproc_sim
simulation:
  scenario: ../scenarios/stand.yaml     # terrain, initial posture, sensor noise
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
gains_files: {directories: [.], max_bytes: 262144}
telemetry: {enabled: true, directory: /tmp/comand/telemetry, max_file_mb: 64, max_files: 5, decimation: 10}
log_level: info
