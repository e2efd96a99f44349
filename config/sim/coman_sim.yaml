# coman-sim: the Bullet simulator of COMAN as its own process on SocketCAN (docs/hal.md, "coman-sim").
# Paths are relative to this file. Every key is checked: an unknown key or a wrong value stops
# coman-sim with a message naming this file, the key and the value.
#
# scenario         the world: robot, terrain, initial posture, disturbances, sensor noise
#                  (config/scenarios/*.yaml; its duration_s and command profile are not used here:
#                  coman-sim runs until SIGINT/SIGTERM and the master decides the motion)
# bus_plan         the buses, nodes and scaling; the same file the comand master loads
# interfaces       optional per-bus interface override, {bus name: interface}
# log_level        trace, debug, info, warn, error, critical, off
# status_period_s  a status line every this many seconds (0: none)
# hold_until_enabled    the HIL "virtual gantry": physics frozen until every drive is Operation
#                       Enabled and the master commands a non-zero torque (then the delay below),
#                       so the robot does not fall while comand boots and arms; SIGUSR1 releases it,
#                       SIGUSR2 holds it again where it is until the master's next arming
# hold_release_delay_s  SYNC time from the first torque to the release: the master's arm ramp
#                       (config/comand/hil_vcan.yaml supervisor.arm_ramp_s), so the robot is let go
#                       at full torque
# free_run_after_s      no SYNC for this long (s): the physics keeps real time by itself with the
#                       drives' torques (0 once they fault on the RPDO deadline / master
#                       heartbeat), so a dead comand lets the robot fall; 0 = physics only on SYNC
scenario: ../scenarios/stand_flat.yaml
bus_plan: ../hal/coman_sim.yaml
# Default: the plan's own interfaces, vcan0 (legs_a) .. vcan4 (upper); written out so the
# mapping is visible here.
interfaces:
  legs_a: vcan0
  legs_b: vcan1
  legs_c: vcan2
  legs_d: vcan3
  upper: vcan4
log_level: info
status_period_s: 10
hold_until_enabled: true
hold_release_delay_s: 0.5
free_run_after_s: 0   # off here: under a TCG VM comand's SYNC gaps reach 150 ms
