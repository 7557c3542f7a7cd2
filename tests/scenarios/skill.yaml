# The adaptive skill (trees/assembly.yaml) against the probing strategy it replaced
# (trees/probe/assembly.yaml) on the same seeds, nominal both; the paired comparison gives each
# strategy's time and force differences with their 95 % intervals. Not in the CI selection
# (1,000 episodes: about 9 minutes on two workers).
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
  small_misalignment:
    description: tilts below 0.02 rad, exact detector
    episodes: 100
    conditions: {tilt_alpha_rad: [0.0, 0.02], tilt_beta_rad: [0.0, 0.02],
                 detector_pos_err_m: 0.0, detector_yaw_err_rad: 0.0}
  fragile_10n:
    description: a fragile part, force limit 10 N
    episodes: 100
    conditions: {force_limit_n: 10.0}
  fragile_8n:
    description: force limit 8 N
    episodes: 50
    conditions: {force_limit_n: 8.0}
