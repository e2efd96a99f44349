# Paper robustness (Faraji et al., Fig. 5A generalised): torso pushes of 0.3 s while walking at
# 0.2 m/s, in 8 horizontal directions (0° = +x, the walking direction; 90° = +y, left) x 4 phases
# of the step (push start = 4 s + phase x gait.mpc.step_duration_s) x 16 magnitudes (5..80 N,
# impulses 1.5..24 N s): 512 runs of 8 s simulated time (4 s after the push starts).
# Regenerate the results table in docs/walking.md: scripts/campaign-paper-robustness.sh
name: paper_robustness
scenario: ../scenarios/walk_0p2_30s.yaml
duration_s: 8.0
push: {time_s: 4.0, duration_s: 0.3, link: DWYTorso, force_n: 10, direction_deg: 0}
axes:
  push.direction_deg: {range: [0, 315, 45]}
  push.phase: {linspace: [0, 0.75, 4]}
  push.force_n: {range: [5, 80, 5]}
