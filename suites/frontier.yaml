# The frontier: conditions inside the declared scenario ranges (bt_assembly/sim/scenario.py)
# where the shipped nominal skill succeeds in fewer than 90 % of episodes (issue #33). Found
# with one-factor-at-a-time sweeps of the paper row (docs/envelope.md: `bt-assembly sweep
# --suite paper --controllers nominal --episodes 10 --grid KEY=LO:HI:N`, seeds 1000-1009);
# every other field at the paper's defaults. The rows' comments give those sweeps' counts.
# `bt-assembly adapt` tunes on tuning_seeds and reports on heldout_seeds (disjoint); `eval`
# runs `seeds`. Not in the CI selection. No expectations: these rows mark where the nominal
# falls short, for the adapted skills (adapted/<row>/) to be measured against.
suite: frontier
description: >-
  Rows inside the declared envelope where the nominal succeeds in fewer than 90 % of
  episodes: large detector position and yaw errors, high sensor noise, high friction.
controllers: [nominal]
episodes: 20
seeds: {base: 20000}
tuning_seeds: {base: 21000}
heldout_seeds: {base: 22000}
scenarios:
  detector_far:
    description: detector position error 4.5 mm (declared up to 20 mm), beyond the spiral's
      4 mm radius
    # sweep: 0/10 (10/10 at 3 mm); eval on seeds 20000-20019: 1/20 (EngageOnceMore timed out
    # 19: the peg sits on the fixture top after the spiral)
    conditions: {detector_pos_err_m: 0.0045}
  detector_very_far:
    description: detector position error 6 mm
    # sweep: 0/10; eval: 0/20 (EngageOnceMore timed out 20)
    conditions: {detector_pos_err_m: 0.006}
  detector_yaw:
    description: detector yaw error 0.1 rad (declared up to 0.2 rad)
    # sweep: 6/10 (10/10 at 0.05 rad); eval: 10/20 (EngageOnceMore timed out 10)
    conditions: {detector_yaw_err_rad: 0.1}
  detector_yaw_max:
    description: detector yaw error 0.2 rad, the declared bound
    # sweep: 0/10; eval: 0/20 (EngageOnceMore 15, ApproachProbeSite blocked 3, ProbeTilt 2)
    conditions: {detector_yaw_err_rad: 0.2}
  noisy_force:
    description: force noise 6 N std per axis (declared up to 10 N)
    # sweep: 5/10 (10/10 at 2 and 4 N); eval: 11/20 (the aligned check read the noisy
    # wrench as lateral force 5, EngageOnceMore 2, CenterOverEntrance blocked 1, ProbeTilt 1)
    conditions: {noise_force_n: 6.0}
  high_friction:
    description: peg friction 1.0, the declared bound
    # sweep: 7/10, p95 peak force 60.9 N against the 40 N limit (10/10 at 0.5 and 0.8);
    # eval: 17/20, p95 60.9 N (EngageOnceMore 2, PushAlongBore 1)
    conditions: {friction_peg: 1.0}
