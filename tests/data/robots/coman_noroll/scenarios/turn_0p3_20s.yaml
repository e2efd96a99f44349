# Turning at 0.3 rad/s while walking at 0.15 m/s, 20 s on flat ground, derived controller defaults.
name: coman_noroll_turn_0p3_20s
robot: ../robot.yaml
duration_s: 20.0
seed: 6
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.15, wz_rad_s: 0.3, ramp_s: 1.0}
