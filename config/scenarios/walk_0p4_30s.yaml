# Issue 6: 30 s on flat ground at 0.4 m/s (twice the paper's nominal speed): standing start, the
# command ramped up over 1 s from t = 1 s.
name: walk_0p4_30s
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 22
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.4, ramp_s: 1.0}
