# The union one generalist adapted skill is tuned on (issue #33, item 3): the six frontier
# rows (suites/frontier.yaml, the nominal below 90 % there) and the paper's conditions, each
# with its own tuning and held-out seeds, apart from the frontier suite's. `bt-assembly adapt
# --suite generalist --scenario paper,detector_far,...` tunes on all of them at once.
# No expectations; not in the CI selection.
suite: generalist
description: >-
  The frontier rows and the paper row, for one adapted skill tuned on their union.
controllers: [nominal]
episodes: 20
seeds: {base: 30000}
tuning_seeds: {base: 31000}
heldout_seeds: {base: 32000}
scenarios:
  paper:
    description: the paper's conditions (the scenario defaults)
  detector_far:
    description: detector position error 4.5 mm
    conditions: {detector_pos_err_m: 0.0045}
  detector_very_far:
    description: detector position error 6 mm
    conditions: {detector_pos_err_m: 0.006}
  detector_yaw:
    description: detector yaw error 0.1 rad
    conditions: {detector_yaw_err_rad: 0.1}
  detector_yaw_max:
    description: detector yaw error 0.2 rad
    conditions: {detector_yaw_err_rad: 0.2}
  noisy_force:
    description: force noise 6 N std per axis
    conditions: {noise_force_n: 6.0}
  high_friction:
    description: peg friction 1.0
    conditions: {friction_peg: 1.0}
