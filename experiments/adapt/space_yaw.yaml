# The search space of the detector-yaw adapt run (docs/adapting.md): the centring, the spiral
# and the engage with its yaw compliance (the engage gain set's rz force gain), ranges
# narrowed from the declared bounds to an order of magnitude around the shipped values.
# Everything else stays nominal.
only: [param_sets.spiral.*, param_sets.engage.*, param_sets.center.tol_m,
       gains.engage.kp_f.5, gains.engage.kp_x]
ranges:
  param_sets.spiral.pitch_m: [0.0003, 0.003]
  param_sets.spiral.max_radius_m: [0.002, 0.012]
  param_sets.spiral.drop_m: [0.0001, 0.002]
  param_sets.spiral.timeout_s: [2.0, 20.0]
  param_sets.engage.grace_s: [0.0, 2.0]
  param_sets.engage.engage_depth_m: [0.001, 0.01]
  param_sets.engage.max_pose_lead_m: [0.0003, 0.003]
  param_sets.engage.touch_n: [1.0, 8.0]
  param_sets.center.tol_m: [0.0002, 0.003]
  gains.engage.kp_f.5: [0.2, 10.0]
  gains.engage.kp_x: [5.0, 100.0]
