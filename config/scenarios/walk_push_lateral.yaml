# Issue 6: 10 N x 0.3 s lateral pushes on the torso (left, then right) while walking at 0.2 m/s.
name: walk_push_lateral
robot: ../robots/coman/robot.yaml
duration_s: 20.0
seed: 26
terrain: {type: flat, friction: 0.8}
pushes:
  - {time_s: 6.0, duration_s: 0.3, link: DWYTorso, force_n: 10.0, direction: [0, 1, 0]}
  - {time_s: 12.0, duration_s: 0.3, link: DWYTorso, force_n: 10.0, direction: [0, -1, 0]}
command:
  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 1.0}
