# Issue 12 (speed tracking): walking sideways (right) at 0.15 m/s, standing start.
name: walk_right_0p15_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 34
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vy_m_s: -0.15, ramp_s: 2.0}
