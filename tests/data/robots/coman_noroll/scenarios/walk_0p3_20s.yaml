# 20 s at 0.3 m/s on flat ground with the derived controller defaults: standing start, 1 s ramp.
name: coman_noroll_walk_0p3_20s
robot: ../robot.yaml
duration_s: 20.0
seed: 5
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.3, ramp_s: 1.0}
