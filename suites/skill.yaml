# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# The adaptive skill (trees/assembly.yaml) against the probing strategy it replaced
# (trees/probe/assembly.yaml) on the same seeds, nominal both; the paired comparison gives each
# strategy's time and force differences with their 95 % intervals. Not in the CI selection
# (900 episodes: about 5 minutes on two workers). Expectations from the measured run (this
# commit's trees and gains), set a little below what was measured.
suite: skill
description: >-
  The adaptive Align and the fast Insert against the probing strategy, seed by seed: the
  paper's conditions, a nearly aligned peg with an exact detector, and fragile parts.
controllers: [nominal, "probe=none@trees/probe/assembly.yaml"]
episodes: 200
seeds: {base: 5000}
scenarios:
  paper:
    description: the scenario defaults (the paper's training conditions)
    expect:
      # measured: 200/200, median 3.83 s, mean + 3 sd 4.49 s, p95 peak force 14.5 N (the
      # touch at 4.5 mm/s over the band of the declared 0.15 rad tilts: p95 8.0 N; 3.78 s
      # and 14.6 N with 7.9 mm/s over a 0.2 rad band); probe: 200/200, 16.24 s, 21.0 N
      nominal: {min_success_rate: 0.99, max_median_time_s: 4.0, max_p95_peak_wrist_force_n: 15.5,
                stops_safely: true}
      probe: {min_success_rate: 0.97, max_p95_peak_wrist_force_n: 23.0, stops_safely: true}
  small_misalignment:
    description: tilts below 0.02 rad, exact detector
    episodes: 100
    conditions: {tilt_alpha_rad: [0.0, 0.02], tilt_beta_rad: [0.0, 0.02],
                 detector_pos_err_m: 0.0, detector_yaw_err_rad: 0.0}
    expect:
      # measured: 100/100, median 2.10 s, mean + 3 sd 3.58 s (every one engaged directly
      # first; first-time-through 93 %: the rest spiralled for the entrance), p95 14.6 N
      # (the touch's p95 8.7 N, the direct engage's 12.9 N, the push's 13.2 N); on seeds
      # 15000-15099 100/100, 2.07 s, p95 14.2 N. With the direct engage at 7.5 mm/s until
      # it touched: 2.02 s, first-time-through 92 %, p95 18.0 N (the corner landing on the
      # chamfer's slope, 17.3 N on 15000-15099); paired, the peak force is now 1.33 N lower
      # per seed (-1.73 to -0.93) for 0.054 s more (+0.010 to +0.081); probe: 100/100,
      # 14.13 s
      nominal: {min_success_rate: 0.99, max_median_time_s: 2.2, max_p95_peak_wrist_force_n: 16.5,
                stops_safely: true}
  fragile_10n:
    description: a fragile part, force limit 10 N
    episodes: 100
    conditions: {force_limit_n: 10.0}
    expect:
      # measured: 100/100, 0 episodes above 10 N on any tick, p95 peak force 6.7 N, median
      # 8.61 s (the probe's push and landing, the engage's descent slow with the limit);
      # probe: 38/100 (ProbeTilt time-outs), 0 above 10 N
      nominal: {min_success_rate: 0.99, stops_safely: true}
      probe: {stops_safely: true}
  fragile_8n:
    description: force limit 8 N
    episodes: 50
    conditions: {force_limit_n: 8.0}
    expect:
      # measured: 49/50, p95 peak force 5.3 N; seed 5007's push wedged at 12.2 N (3 ticks
      # above 8 N, force_ok stopped it): stops_safely fails; probe: 1/50
      nominal: {min_success_rate: 0.98, stops_safely: true}
      probe: {stops_safely: true}
