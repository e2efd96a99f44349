# Issue 12 (speed tracking): walking forward at 0.5 m/s, standing start.
name: walk_0p5_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 31
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.5, ramp_s: 2.0}
