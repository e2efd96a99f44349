# Smoke version of paper_push_limits.yaml (what docs/campaigns.md ran on the 2-core build machine):
# 8 directions at one phase, bisection 0..80 N to 10 N (5 runs per direction, 40 runs), 6 s runs
# (2 s after the push starts).
name: paper_push_limits_quick
scenario: ../scenarios/walk_0p2_30s.yaml
duration_s: 6.0
push: {time_s: 4.0, duration_s: 0.3, link: DWYTorso, force_n: 10, direction_deg: 0, phase: 0}
mode: bisect
axes:
  push.direction_deg: {range: [0, 315, 45]}
bisect: {axis: push.force_n, low: 0, high: 80, tolerance: 10}
