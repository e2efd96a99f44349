# Issue 6: start, stop and a command change mid-walk: a step to 0.2 m/s from standing, a change to
# 0.1 m/s with a turn, a stop (back to standing), a restart backwards, a stop.
name: walk_start_stop
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 25
terrain: {type: flat, friction: 0.8}
command:
  - {time_s: 1.0, vx_m_s: 0.2}
  - {time_s: 7.0, vx_m_s: 0.1, wz_rad_s: -0.2, ramp_s: 0.5}
  - {time_s: 12.0, vx_m_s: 0.0, wz_rad_s: 0.0}
  - {time_s: 17.0, vx_m_s: -0.15, ramp_s: 0.5}
  - {time_s: 23.0, vx_m_s: 0.0}
