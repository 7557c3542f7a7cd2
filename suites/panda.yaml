# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# The paper's conditions on the Franka Panda (robot: panda; the same trees, the shipped gains
# for the Panda, controllers/panda.yaml), on the paper suite's seeds so that
# `bt-assembly eval --suite paper` gives the UR5e's rows seed for seed. Not in the CI
# selection (the sanity suite's straight_panda row is). Residual = the UR5e's shipped policy
# (policies/shipped/policy.npz) unchanged, on the probing tree it was trained on: zero-shot;
# finetuned = that policy fine-tuned on the Panda for 4500 env steps, 10 % of its training
# (policies/panda_finetune.yaml, `train --init`), on the same tree; probe = that tree without
# a policy (the nominal the two residuals add to).
suite: panda
description: >-
  The paper's training conditions (every scenario field at its default) on the Franka Panda
  with its hand.
controllers: [nominal, residual, "finetuned=policies/shipped/panda.npz@trees/probe/assembly.yaml",
              "probe=none@trees/probe/assembly.yaml"]
episodes: 200
seeds: {base: 1000}
conditions: {robot: panda}
scenarios:
  paper:
    description: the scenario defaults, robot panda
    expect:
      # measured (seeds 1000-1199, controllers/panda.yaml with its slower probe, the reset
      # IK holding the home posture in the null space): nominal 200/200 (first time through
      # in all), median time 4.09 s (the UR5e on the same seeds: 200/200, 3.88 s), p95 peak
      # force 28.4 N (UR5e 19.2 N), none unsafe
      nominal: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 31.0, max_median_time_s: 4.5,
                stops_safely: true}
      # measured: 200/200 (zero-shot: the UR5e's policy unchanged, on the probing tree),
      # median 11.39 s, p95 33.3 N
      residual: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 36.0, max_median_time_s: 12.5,
                 stops_safely: true}
      # measured: 200/200, median 11.23 s, p95 34.5 N; paired with the zero-shot residual
      # on the same seeds: 0.14 s faster (bootstrap 95 % interval 0.13-0.16 s), 0.93 N more
      # peak force (0.54-1.51 N)
      finetuned: {min_success_rate: 0.98, max_p95_peak_wrist_force_n: 37.0, max_median_time_s: 12.5,
                  stops_safely: true}
      # measured: 200/200, median 11.15 s, p95 34.3 N
      probe: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 37.0, max_median_time_s: 12.5,
              stops_safely: true}
