# Issue #34: the p95 peak-force bounds here are on the true wrist force
# (max_p95_peak_wrist_force_n), the quantity they were measured on; peak_force_n is now the
# true peg-fixture contact force, bounded on every tick by stops_safely (ticks_over_limit 0).
# Beyond the paper's conditions. Expectations from measured runs (seeds 2000-2019; nominal =
# the adaptive skill, trees/assembly.yaml; residual = policies/shipped/policy.npz, sha256
# 7c3f3ded..., on the probing tree it was trained on), set a little below what was measured;
# where a controller rarely succeeds only the force and safety expectations apply.
suite: hard
description: >-
  Beyond the paper's conditions, one axis at a time and all together: friction up to 0.3,
  tilt up to 0.2 rad, tighter clearance, more sensor noise, larger detector error.
episodes: 20
seeds: {base: 2000}
scenarios:
  friction_high:
    description: peg and hole friction 0.2-0.3
    conditions: {friction_peg: [0.2, 0.3], friction_hole: [0.2, 0.3]}
    expect:
      # measured: nominal 20/20, median 3.91 s, p95 peak force 15.9 N (3.86 s, 16.7 N with the
      # 7.9 mm/s touch over a fixed 0.2 rad band; 19.2 N before the gentle probe landing); residual (probing tree) 20/20, p95 22.9 N
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 18.0, max_median_time_s: 5.0,
                stops_safely: true}
      residual: {min_success_rate: 0.85, max_p95_peak_wrist_force_n: 26.0, stops_safely: true}
  tilt_large:
    description: alpha and beta 0.15-0.2 rad
    conditions: {tilt_alpha_rad: [0.15, 0.2], tilt_beta_rad: [0.15, 0.2]}
    expect:
      # measured: nominal 20/20, median 4.98 s, p95 15.2 N (4.89 s, 16.0 N with the 7.9 mm/s
      # touch; 15.0 N on seeds 7000-7099, 100/100, then);
      # residual 9/20 = 0.45 (ProbeTilt 8
      # and ApproachProbeSite 2 time out on the probing tree), p95 22.7 N when this was set,
      # 26.1 N now (seeds 2008, 2009; the same on bc58b6d: a failure this suite records)
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 17.0, max_median_time_s: 6.0,
                stops_safely: true}
      residual: {min_success_rate: 0.35, max_p95_peak_wrist_force_n: 24.0, stops_safely: true}
  clearance_tight:
    description: 0.1 mm radial clearance per side (paper 0.25 mm)
    conditions: {hole_clearance_m: 0.0001}
    expect:
      # measured: nominal 20/20, median 3.86 s, p95 15.0 N (3.84 s, 14.9 N with the 7.9 mm/s
      # touch); residual 17/20 = 0.85, p95 20.7 N
      # (EngageEntrance 3)
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 17.0, max_median_time_s: 5.0,
                stops_safely: true}
      residual: {min_success_rate: 0.75, max_p95_peak_wrist_force_n: 25.0, stops_safely: true}
  noise_high:
    description: three times the paper's joint and wrench noise
    conditions:
      noise_joint_pos_rad: 0.0003
      noise_joint_vel_rad_s: 0.003
      noise_force_n: 0.9
      noise_torque_nm: 0.03
    expect:
      # measured: nominal 20/20, median 5.07 s, p95 13.0 N (5.15 s, 14.6 N with the 7.9 mm/s
      # touch; 14.8 N on seeds 7000-7099, 100/100, then); residual 19/20, p95 17.8 N (one EngageEntrance time-out)
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 16.5, max_median_time_s: 7.0,
                stops_safely: true}
      residual: {min_success_rate: 0.85, max_p95_peak_wrist_force_n: 26.0, stops_safely: true}
  detector_error_large:
    description: detector position error 0.8-2 mm, yaw error 0.01-0.03 rad
    conditions: {detector_pos_err_m: [0.0008, 0.002], detector_yaw_err_rad: [0.01, 0.03]}
    expect:
      # measured: nominal 20/20 (first-time-through 55 %, the rest found the entrance by the
      # spiral search; 45 % before an engage could run on mid-drop), median 4.38 s, p95 19.1 N (4.62 s, 16.6 N with the 7.9 mm/s touch; 18.3 N on
      # seeds 7000-7099, 100/100, then); residual
      # 4/20 = 0.20, p95 24.1 N (EngageEntrance 16)
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 20.0, max_median_time_s: 7.0,
                stops_safely: true}
      residual: {min_success_rate: 0.1, max_p95_peak_wrist_force_n: 31.0, stops_safely: true}
  detector_error_aligned:
    description: a nearly aligned peg (tilts below 0.02 rad), detector 1.3-2 mm off
    conditions: {tilt_alpha_rad: [0.0, 0.02], tilt_beta_rad: [0.0, 0.02],
                 detector_pos_err_m: [0.0013, 0.002], detector_yaw_err_rad: [0.01, 0.03]}
    expect:
      # measured: nominal 20/20 (15 found the entrance by the direct path's spiral search,
      # one by the re-probe's: first-time-through 25 %), median 4.87 s, p95 19.2 N, 0 unsafe
      # (with the declared tilts' band and a 4.5 mm/s touch: 20/20, first-time-through
      # 20 %, 4.42 s, p95 18.5 N, 0 unsafe; with the direct engage at 6 mm/s until it
      # touches: 20/20, 20 %, 4.41 s, p95 16.7 N, 0 unsafe, and on seeds 7000-7099
      # 100/100, 4.13 s, p95 18.0 N against 20.1 N);
      # on seeds 7000-7099 100/100, p95 19.7 N, 0 unsafe (95/100 before the re-probe's
      # spiral). Before the direct path spiralled and the re-probe lifted
      # first: 8/20 with 2 unsafe, p95 52.9 N (53/100, 6 unsafe on 7000-7099): the re-probe
      # engaged at the detector's estimate again, and its move back to the probing site
      # dragged a peg left in the chamfer at 48-58 N. Residual (probing tree) 3/20, p95 25.5 N
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 21.0, max_median_time_s: 6.0,
                stops_safely: true}
      residual: {max_p95_peak_wrist_force_n: 28.0, stops_safely: true}
  combined:
    description: all of the above at once
    conditions:
      friction_peg: [0.2, 0.3]
      friction_hole: [0.2, 0.3]
      tilt_alpha_rad: [0.15, 0.2]
      tilt_beta_rad: [0.15, 0.2]
      hole_clearance_m: 0.0001
      noise_joint_pos_rad: 0.0003
      noise_joint_vel_rad_s: 0.003
      noise_force_n: 0.9
      noise_torque_nm: 0.03
      detector_pos_err_m: [0.0008, 0.002]
      detector_yaw_err_rad: [0.01, 0.03]
    expect:
      # measured: nominal 19/20 (2011: EngageOnceMore), 4 first time through (3 before an
      # engage could run on mid-drop), median 8.71 s,
      # p95 peak force 21.3 N, 0 unsafe (with the 7.9 mm/s touch: 20/20, 8.82 s, 21.7 N,
      # 0 unsafe) (19/20, 9.01 s, 21.3 N before the exact probing-site clearance); on seeds 7000-7099 96/100, p95 25.8 N (with the gentle probe landing and
      # the 7.9 mm/s touch). Before them 18/20 (EngageOnceMore 2), 4 first time through,
      # median 8.28 s, p95 peak force 22.2 N, 0 unsafe; 15/20 at the session's start (e1ac263), 20/20
      # before the probe's settle test took means of signed values (9/20 and p95 41.3 N
      # before the probe checked that the face lies flat). On 100 other seeds (7000-7099,
      # --seed-offset 5000): 96/100 against 65/100 (EngageOnceMore 2, two force_ok stops),
      # p95 26.2 N; now 95/100, 0 unsafe, p95 27.4 N (EngageOnceMore 4, a push time-out; the
      # pushes' jam release took 3 wedged pushes at 53-59 N away); the probing tree: 0/20,
      # 21.4 N
      nominal: {min_success_rate: 0.9, max_p95_peak_wrist_force_n: 26.0, stops_safely: true}
      residual: {max_p95_peak_wrist_force_n: 28.0, stops_safely: true}
