# Issue 5: COMAN stands 30 s on a 10 degree slope, across it (the ground rises to the robot's left, +y).
# The legs are adapted at t = 0 so both soles lie flat on the incline with the base upright.
name: stand_slope_10deg_side
robot: ../robots/coman/robot.yaml
duration_s: 30.0
seed: 11
terrain:
  type: slope
  friction: 0.8
  slope: {angle_deg: 10.0, direction_deg: 90.0}
initial:
  feet_on_terrain: true
