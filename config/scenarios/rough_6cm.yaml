# Issue 12: blind walking at 0.2 m/s for 30 s over rough ground of about +-6 cm (RMS 2.4 cm, correlation
# length 0.25 m; paper Fig. 5D is the +-5 cm case). Tests run it on many terrain seeds
# (terrain.rough.seed overridden); the file's own seed is one of them.
name: rough_6cm
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 11
terrain:
  type: rough
  friction: 0.8
  rough:
    amplitude_m: 0.024
    correlation_length_m: 0.25
    resolution_m: 0.02
    size_m: 14.0
    flat_radius_m: 0.4        # start on flat ground
command:
  - {time_s: 1.0, vx_m_s: 0.2, ramp_s: 2.0}
