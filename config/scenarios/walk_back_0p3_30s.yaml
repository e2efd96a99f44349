# Issue 12 (speed tracking): walking backward at 0.3 m/s, standing start.
name: walk_back_0p3_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 32
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: -0.3, ramp_s: 2.0}
