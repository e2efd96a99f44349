# Test campaign: three 1.2 s runs from the 0.2 m/s walk (only the start: standing, command ramp),
# a torso push at 0.5 s; 400 N x 0.3 s knocks the robot over, 0 and 5 N do not.
name: tiny_grid
scenario: ../../../config/scenarios/walk_0p2_30s.yaml
duration_s: 1.2
push: {time_s: 0.5, duration_s: 0.3, link: DWYTorso, force_n: 0, direction_deg: 0}
axes:
  push.force_n: [0, 5, 400]
