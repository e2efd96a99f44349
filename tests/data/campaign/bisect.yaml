name: bisect
scenario: ../../../config/scenarios/walk_0p2_30s.yaml
duration_s: 1.5
push: {time_s: 0.5, duration_s: 0.3}
mode: bisect
axes:
  push.direction_deg: [0, 180]
bisect: {axis: push.force_n, low: 0, high: 160, tolerance: 5}
