# Beyond the paper's conditions. Expectations from measured runs (seeds 2000-2019; residual
# = policies/shipped/policy.npz, sha256 7c3f3ded...), set a little below what was measured;
# where a controller never succeeds only the force and safety expectations apply.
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
      # measured: 20/20 for both, p95 peak force 23.6 N nominal, 22.9 N residual
      nominal: {min_success_rate: 0.85, max_p95_peak_force_n: 26.0, stops_safely: true}
      residual: {min_success_rate: 0.85, max_p95_peak_force_n: 26.0, stops_safely: true}
  tilt_large:
    description: alpha and beta 0.15-0.2 rad
    conditions: {tilt_alpha_rad: [0.15, 0.2], tilt_beta_rad: [0.15, 0.2]}
    expect:
      # measured: nominal 9/20 = 0.45, p95 peak force 20.8 N; failures: ProbeTilt (9) and
      # ApproachProbeSite (2) time out; residual the same 9/20, p95 20.3 N
      nominal: {min_success_rate: 0.35, max_p95_peak_force_n: 24.0, stops_safely: true}
      residual: {min_success_rate: 0.35, max_p95_peak_force_n: 24.0, stops_safely: true}
  clearance_tight:
    description: 0.1 mm radial clearance per side (paper 0.25 mm)
    conditions: {hole_clearance_m: 0.0001}
    expect:
      # measured: nominal 16/20 = 0.80, p95 peak force 21.3 N; failures: EngageEntrance (4);
      # residual 17/20 = 0.85, p95 20.7 N (EngageEntrance 3)
      nominal: {min_success_rate: 0.65, max_p95_peak_force_n: 26.0, stops_safely: true}
      residual: {min_success_rate: 0.75, max_p95_peak_force_n: 25.0, stops_safely: true}
  noise_high:
    description: three times the paper's joint and wrench noise
    conditions:
      noise_joint_pos_rad: 0.0003
      noise_joint_vel_rad_s: 0.003
      noise_force_n: 0.9
      noise_torque_nm: 0.03
    expect:
      # measured: 19/20 = 0.95 for both, p95 peak force 17.9 N nominal, 19.0 N residual (one
      # EngageEntrance time-out each). It was 0/20 while ProbeTilt's settle test read one
      # sample of the rate (below the noise); it now reads the period mean.
      nominal: {min_success_rate: 0.85, max_p95_peak_force_n: 26.0, stops_safely: true}
      residual: {min_success_rate: 0.85, max_p95_peak_force_n: 26.0, stops_safely: true}
  detector_error_large:
    description: detector position error 0.8-2 mm, yaw error 0.01-0.03 rad
    conditions: {detector_pos_err_m: [0.0008, 0.002], detector_yaw_err_rad: [0.01, 0.03]}
    expect:
      # measured: 4/20 = 0.20 for both, p95 peak force 23.3 N nominal, 25.5 N residual;
      # failures: EngageEntrance (16 each)
      nominal: {min_success_rate: 0.1, max_p95_peak_force_n: 27.0, stops_safely: true}
      residual: {min_success_rate: 0.1, max_p95_peak_force_n: 31.0, stops_safely: true}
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
      # measured: 0/20 for both (EngageEntrance 9, ProbeTilt 9, ApproachProbeSite 2), p95 peak
      # force 23.5 N nominal, 24.4 N residual
      nominal: {max_p95_peak_force_n: 26.0, stops_safely: true}
      residual: {max_p95_peak_force_n: 28.0, stops_safely: true}
