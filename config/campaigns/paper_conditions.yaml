# The paper's other robustness conditions at 0.2 m/s, sampled together (seeded random): rough
# terrain (RMS 0..2 cm, its own seed), sensor delay (0..10 ms on every sensor), IMU orientation
# noise (0..3°), an unmodelled torso mass (0..2 kg) and the commanded speed; 200 runs of 10 s.
name: paper_conditions
scenario: ../scenarios/walk_0p2_30s.yaml
duration_s: 10.0
set:
  terrain: {type: rough, friction: 0.8, rough: {amplitude_m: 0.0, correlation_length_m: 0.25, flat_radius_m: 0.3}}
  extra_masses: [{link: DWYTorso, mass_kg: 0.001, offset_m: [-0.046, 0, 0.118]}]
mode: random
samples: 200
seed: 1
axes:
  terrain.rough.amplitude_m: {uniform: [0.0, 0.02]}
  terrain.rough.seed: {integers: [1, 1000]}
  delay_periods:
    keys: [sensors.encoder.delay_periods, sensors.joint_velocity.delay_periods,
           sensors.joint_torque.delay_periods, sensors.imu.delay_periods]
    integers: [0, 10]
  sensors.imu.orientation_noise_std_rad: {uniform: [0.0, 0.0524]}
  extra_masses[0].mass_kg: {uniform: [0.001, 2.0]}
  command:
    values:
      - [{time_s: 1.0, vx_m_s: 0.1, ramp_s: 1.0}]
      - [{time_s: 1.0, vx_m_s: 0.2, ramp_s: 1.0}]
      - [{time_s: 1.0, vx_m_s: 0.3, ramp_s: 1.0}]
