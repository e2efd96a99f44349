# Issue 12: blind walking at 0.2 m/s from flat ground onto a 15 degree slope that falls along +x
# (the kink at x = 0.4 m), 20 s.
name: slope_down_15deg
robot: ../robots/coman/robot.yaml
duration_s: 20.0
seed: 3
terrain:
  type: slope
  friction: 0.8
  slope: {angle_deg: -15.0, direction_deg: 0.0, start_m: 0.4}
command:
  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 2.0}
