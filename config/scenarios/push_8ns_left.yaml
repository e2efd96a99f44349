# Issue 12: 8 N s torso pushes (26.7 N x 0.3 s) towards left while walking at 0.2 m/s, at six
# phases spread over one stride (0.8 s), 3 s apart.
name: push_8ns_left
robot: ../robots/coman/robot.yaml
duration_s: 24.0
seed: 2
terrain: {type: flat, friction: 0.8}
pushes:
  - {time_s: 4.0000, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
  - {time_s: 7.1333, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
  - {time_s: 10.2667, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
  - {time_s: 13.4000, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
  - {time_s: 16.5333, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
  - {time_s: 19.6667, duration_s: 0.3, link: DWYTorso, force_n: 26.667, direction: [0.0, 1.0, 0]}
command:
  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 2.0}
