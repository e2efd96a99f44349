# Issue 12, "Done when": 1 h of random steering (a set-point every 5 s, vx U[-0.2, 0.4] m/s,
# vy U[-0.1, 0.1] m/s, wz U[-0.5, 0.5] rad/s, 1 s ramps) with the paper's disturbances together:
# IMU orientation noise 3 deg, joint encoder noise 1 deg, every sensor 10 ms late, +1 kg on the torso.
# The controller is told the delay (controller.delay_compensation_s: sensor age + the drives'
# one-period actuation), as in the delay_20ms files. The set-points are drawn from the seed
# (`coman-scenario --seed N` gives another profile).
# 3600 s of simulated time, about 8 min on one core: run by hand or in a campaign, not in ctest.
name: long_disturbed_1h
robot: ../robots/coman/robot.yaml
duration_s: 3600.0
seed: 1
terrain: {type: flat, friction: 0.8}
sensors:
  encoder: {noise_std_rad: 0.01745, resolution_rad: 0.0015, delay_periods: 10}
  joint_velocity: {noise_std_rad_s: 0.05, delay_periods: 10}
  joint_torque: {noise_std_nm: 0.2, delay_periods: 10}
  imu:
    orientation_noise_std_rad: 0.05236
    angular_velocity_noise_std_rad_s: 0.01
    linear_acceleration_noise_std_m_s2: 0.05
    delay_periods: 10
extra_masses:
  - {link: DWYTorso, mass_kg: 1.0, offset_m: [-0.046, 0.0, 0.118]}
parameters: {controller.delay_compensation_s: 0.011}
random_command:
  start_s: 1.0
  period_s: 5.0
  ramp_s: 1.0
  vx_m_s: [-0.2, 0.4]
  vy_m_s: [-0.1, 0.1]
  wz_rad_s: [-0.5, 0.5]
