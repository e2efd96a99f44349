# Expansion test: 2 directions x 3 phases x 2 forces = 12 runs, plus a parameter and a scenario key.
name: expand_grid
scenario: ../../../config/scenarios/walk_0p2_30s.yaml
duration_s: 2
set: {seed: 7}
params: {gait.com_kp.x: 50}
push: {time_s: 1.0, duration_s: 0.2, force_n: 10}
axes:
  push.direction_deg: [0, 90]
  push.phase: {linspace: [0, 0.5, 3]}
  push.force_n: {range: [10, 20, 10]}
