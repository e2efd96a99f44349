# Issue 6: 30 s walking backwards at 0.2 m/s on flat ground: standing start, the command ramped
# over 1 s from t = 1 s.
name: walk_back_0p2_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 23
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: -0.2, ramp_s: 1.0}
