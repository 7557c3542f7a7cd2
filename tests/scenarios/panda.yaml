# The paper's conditions on the Franka Panda (robot: panda; the same trees, the shipped gains
# for the Panda, controllers/panda.yaml), on the paper suite's seeds so that
# `bt-assembly eval --suite paper` gives the UR5e's rows seed for seed. Not in the CI
# selection (the sanity suite's straight_panda row is). Residual = the UR5e's shipped policy
# (policies/shipped/policy.npz) unchanged, on the probing tree it was trained on: zero-shot.
suite: panda
description: >-
  The paper's training conditions (every scenario field at its default) on the Franka Panda
  with its hand.
controllers: [nominal, residual]
episodes: 200
seeds: {base: 1000}
conditions: {robot: panda}
scenarios:
  paper:
    description: the scenario defaults, robot panda
    expect:
      # measured (seeds 1000-1199, controllers/panda.yaml with its slower probe): nominal
      # 200/200 (first time through in all), median time 4.10 s (the UR5e on the same
      # seeds: 200/200, 3.88 s), p95 peak force 28.4 N (UR5e 19.2 N), none unsafe
      nominal: {min_success_rate: 0.97, max_p95_peak_force_n: 31.0, max_median_time_s: 4.5,
                stops_safely: true}
      # measured: 200/200 (zero-shot: the UR5e's policy unchanged, on the probing tree),
      # median 11.36 s, p95 33.1 N
      residual: {min_success_rate: 0.97, max_p95_peak_force_n: 36.0, max_median_time_s: 12.5,
                 stops_safely: true}
