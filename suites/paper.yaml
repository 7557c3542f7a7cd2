# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# The paper's training conditions. Expectations from measured runs (seeds 1000-1039;
# residual = policies/shipped/policy.npz, sha256 7c3f3ded..., on trees/probe/assembly.yaml),
# set a little below them.
suite: paper
description: >-
  The paper's training conditions: every scenario field at its default (alpha, beta in
  +-[0.1, 0.15] rad, friction 0-0.2, start offset up to 4 mm, detector error up to 0.8 mm /
  0.01 rad, noise on joints and wrench).
episodes: 40
seeds: {base: 1000}
scenarios:
  paper:
    description: the scenario defaults
    expect:
      # measured: nominal (the adaptive skill) 40/40 (Wilson 0.91-1.00), p95 peak force
      # 19.1 N, median time 3.85 s; residual (the shipped policy on the probing tree it was
      # trained on): 40/40, p95 19.9 N, median 16.18 s
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 22.0, max_median_time_s: 4.5,
                stops_safely: true}
      residual: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 24.0, max_median_time_s: 20.0,
                 stops_safely: true}
