# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# Sanity: the easy case every controller must master. Expectations were set from measured
# runs (this commit's tree and gains; residual = policies/shipped/policy.npz, sha256
# 7c3f3ded..., on trees/probe/assembly.yaml): see the comment above each expectation.
suite: sanity
description: >-
  No tilt, no start offset, no detector error (friction and sensor noise as in the paper):
  both controllers insert in every episode.
episodes: 10
seeds: {base: 100}
conditions:
  tilt_alpha_rad: 0.0
  tilt_beta_rad: 0.0
  start_offset_m: 0.0
  detector_pos_err_m: 0.0
  detector_yaw_err_rad: 0.0
scenarios:
  straight:
    description: the paper's friction and noise, everything else straight
    episodes_ci: 2
    expect:
      # measured: nominal (adaptive skill, direct engage) 10/10, p95 peak force 13.2 N (at
      # most 13.9 N; 17.8 N with the direct engage at 7.5 mm/s until it touched), median
      # time 2.08 s; residual (probing tree) 10/10, p95 27.4 N, median 13.71 s
      nominal: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 20.0, max_median_time_s: 3.0,
                stops_safely: true}
      residual: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 30.0, max_median_time_s: 16.0,
                 stops_safely: true}
  straight_quiet:
    description: also without sensor noise
    episodes: 6
    expect:
      # measured: nominal 6/6, p95 peak force 11.2 N (at most 11.5 N), median time 2.11 s;
      # residual (probing tree) 6/6, p95 27.8 N, median 13.71 s
      nominal: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 20.0, max_median_time_s: 3.0,
                stops_safely: true}
      residual: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 30.0, max_median_time_s: 16.0,
                 stops_safely: true}
  straight_panda:
    description: >-
      the straight case on the Franka Panda with its hand (the same tree; the shipped gains
      for robot panda, controllers/panda.yaml)
    episodes_ci: 1
    conditions: {robot: panda}
    expect:
      # measured (controllers/panda.yaml, compiled loop, the reset IK holding the home
      # posture): nominal 10/10, p95 peak force 15.8 N (at most 17.1 N; 46.6 N, at most
      # 52.4 N, with the direct engage at 7.5 mm/s until it touched: the engage's landing),
      # median time 1.71 s; residual (the UR5e's shipped policy unchanged, on the probing
      # tree: zero-shot) 10/10, p95 45.3 N, median 9.19 s
      nominal: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 25.0, max_median_time_s: 3.0,
                stops_safely: true}
      # on the per-tick rule the probing tree's force-law touch (12 mm/s with the UR5e's contact
      # set) struck the fixture above 40 N on one tick in 6 of 10 episodes; the Panda's contact
      # set descends at 6 mm/s (controllers/panda.yaml): 10/10, 0 ticks over, p95 25.7 N
      residual: {min_success_rate: 1.0, max_p95_peak_wrist_force_n: 50.0, max_median_time_s: 12.0,
                 stops_safely: true}
