# Issue 6: walking at 0.2 m/s while turning at 0.3 rad/s (a circle of 0.67 m radius), standing start.
name: walk_turn_0p2_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 24
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.2, wz_rad_s: 0.3, ramp_s: 1.0}
