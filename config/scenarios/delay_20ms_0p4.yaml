# Issue 12: every sensor reading 20 control periods (20 ms) old, walking at 0.4 m/s. The controller
# is told the delay (controller.delay_compensation_s: sensor age + the drives' one-period actuation).
name: delay_20ms_0p4
robot: ../robots/coman/robot.yaml
duration_s: 20.0
seed: 6
terrain: {type: flat, friction: 0.8}
sensors:
  encoder: {delay_periods: 20}
  joint_velocity: {delay_periods: 20}
  joint_torque: {delay_periods: 20}
  imu: {delay_periods: 20}
parameters: {controller.delay_compensation_s: 0.021}
command:
  - {time_s: 1.0, vx_m_s: 0.4, ramp_s: 2.0}
