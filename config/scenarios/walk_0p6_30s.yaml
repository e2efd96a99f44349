# Issue 12 (speed tracking): walking forward at 0.6 m/s (stretch goal), standing start.
name: walk_0p6_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 36
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.6, ramp_s: 2.0}
