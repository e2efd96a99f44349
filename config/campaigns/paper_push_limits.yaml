# The largest survivable 0.3 s torso push per direction and step phase while walking at 0.2 m/s,
# by bisection on the force between 0 and 150 N to 2.5 N: 8 directions x 4 phases = 32 groups of
# at most 8 runs (8 s simulated each). coman-campaign summary / coman-plot polar give the limits.
name: paper_push_limits
scenario: ../scenarios/walk_0p2_30s.yaml
duration_s: 8.0
push: {time_s: 4.0, duration_s: 0.3, link: DWYTorso, force_n: 10, direction_deg: 0}
mode: bisect
axes:
  push.direction_deg: {range: [0, 315, 45]}
  push.phase: {linspace: [0, 0.75, 4]}
bisect: {axis: push.force_n, low: 0, high: 150, tolerance: 2.5}
