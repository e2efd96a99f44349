# Issue 12 (speed tracking): walking sideways (left) at 0.15 m/s, standing start.
name: walk_left_0p15_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 33
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vy_m_s: 0.15, ramp_s: 2.0}
