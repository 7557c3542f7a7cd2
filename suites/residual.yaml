# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# The residual policies against the nominal controller, paired per seed, on 200 episodes of
# the paper's conditions (seeds 5000-5199). `bt-assembly eval --suite residual` reproduces the
# README's results table and its paired comparison; not in the CI selection (600 episodes:
# about 21 min on one worker, 11 min on two). Expectations from the measured run (this
# commit's code; residual = policies/shipped/policy.npz, per_skill =
# policies/shipped/per_skill.yaml on trees/per_skill/assembly.yaml); the paired force
# expectations state the claim that each residual lowers the peak force measurably.
suite: residual
# The shipped residuals were trained on the probing strategy, so this suite runs there: the
# nominal row is that tree's nominal (the adaptive skill against it: suite `skill`).
tree: trees/probe/assembly.yaml
description: >-
  The paper's training conditions (every scenario field at its default), 200 seeds, the
  nominal controller and both shipped residual modes (shared model, one model per skill).
controllers: [nominal, residual, per_skill]
episodes: 200
seeds: {base: 5000}
scenarios:
  paper:
    description: the scenario defaults
    expect:
      # measured: 200/200 (Wilson 0.98-1.00), median 16.33 s, peak force median 18.2 N,
      # p95 21.8 N
      nominal: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 24.0, max_median_time_s: 18.0,
                stops_safely: true}
      # measured: 200/200, 16.50 s, p95 20.6 N; paired: force -0.34 N (95 % -0.56 to -0.08),
      # time +0.174 s (+0.159 to +0.189)
      residual: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 24.0, max_median_time_s: 18.0,
                 stops_safely: true, max_paired_force_delta_n: 0.0,
                 max_paired_time_delta_s: 0.25}
      # measured: 200/200, 16.36 s, p95 20.5 N; paired: force -0.50 N (-0.74 to -0.30),
      # time +0.031 s (+0.017 to +0.045)
      per_skill: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 24.0, max_median_time_s: 18.0,
                  stops_safely: true, max_paired_force_delta_n: 0.0,
                  max_paired_time_delta_s: 0.1}
