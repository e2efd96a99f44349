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
# homing_fixtures       optional {joint: fixture}: what the joint's emulated drive finds when it homes
#                       (CiA 402 mode 6): negative_limit_rad, positive_limit_rad, home_switch_rad,
#                       home_switch_upper_rad (joint angles; not fitted unless given), index_pulse
#                       (default true), index_phase_counts (default 0), e.g.
#                         homing_fixtures: {LKneeSag: {negative_limit_rad: -0.5, index_phase_counts: 1234}}
#                       None here: COMAN's joints have absolute encoders. A plan homing with a method
#                       that moves the joint needs hold_until_enabled: false (the hold freezes the
#                       world while the master boots).
scenario: ../scenarios/stand_flat.yaml
# The robot's default plan: sixteen classic CAN 2.0 buses at 1 Mbit/s (docs/hal.md "Classic-CAN
# budget"), the one config/comand/hil_vcan.yaml names. The CAN FD option: ../hal/coman_sim.yaml with
# interfaces {legs_a: vcan0, legs_b: vcan1, legs_c: vcan2, legs_d: vcan3, upper: vcan4}.
bus_plan: ../hal/coman_classic.yaml
# Default: the plan's own interfaces, vcan0 (leg_01) .. vcan15 (imu); written out so the
# mapping is visible here.
interfaces: {leg_01: vcan0, leg_02: vcan1, leg_03: vcan2, leg_04: vcan3, leg_05: vcan4, leg_06: vcan5, leg_07: vcan6, leg_08: vcan7, leg_09: vcan8, leg_10: vcan9, leg_11: vcan10, leg_12: vcan11, upper_1: vcan12, upper_2: vcan13, upper_3: vcan14, imu: vcan15}
log_level: info
status_period_s: 10
hold_until_enabled: true
hold_release_delay_s: 0.5
free_run_after_s: 0   # off here: under a TCG VM comand's SYNC gaps reach 150 ms
