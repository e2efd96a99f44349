# Issue 12: 20 ms loop delay split between the sensors (10 ms old) and the torques (applied 10 ms
# late), walking at 0.2 m/s. The controller is told the total (plus the drives' one period).
name: delay_split_20ms_0p2
robot: ../robots/coman/robot.yaml
duration_s: 20.0
seed: 7
terrain: {type: flat, friction: 0.8}
sensors:
  encoder: {delay_periods: 10}
  joint_velocity: {delay_periods: 10}
  joint_torque: {delay_periods: 10}
  imu: {delay_periods: 10}
actuators: {torque_delay_periods: 10}
parameters: {controller.delay_compensation_s: 0.021}
command:
  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 2.0}
