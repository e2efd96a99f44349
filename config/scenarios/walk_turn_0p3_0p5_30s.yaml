# Issue 12 (speed tracking): walking at 0.3 m/s while turning at 0.5 rad/s (a circle of 0.6 m radius), standing start.
name: walk_turn_0p3_0p5_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 35
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.3, wz_rad_s: 0.5, ramp_s: 2.0}
