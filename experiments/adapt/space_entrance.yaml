# The search space of the frontier's adapt runs (docs/adapting.md): the spiral search and
# the engage, the two sets that act once the peg has touched near the detected entrance;
# ranges narrowed from the declared bounds to an order of magnitude around the shipped
# values (the declared ones reach e.g. a 600 s time-out). Everything else stays nominal.
only: [param_sets.spiral.*, param_sets.engage.*]
ranges:
  param_sets.spiral.pitch_m: [0.0003, 0.003]
  param_sets.spiral.max_radius_m: [0.002, 0.012]
  param_sets.spiral.drop_m: [0.0001, 0.002]
  param_sets.spiral.timeout_s: [2.0, 20.0]
  param_sets.engage.grace_s: [0.0, 2.0]
  param_sets.engage.engage_depth_m: [0.001, 0.01]
  param_sets.engage.max_pose_lead_m: [0.0003, 0.003]
  param_sets.engage.touch_n: [1.0, 8.0]
