# The envelope the skill is declared to hold (issue: parts, clearances, depths and force limits
# a user declares), one axis at a time and all at once, on top of the paper's tilts, friction,
# noise and detector error, two rows of short-sided pegs whose pivot tilt atan(side / 2L)
# lies within the tilts, small fragile parts, and everything at once with the hard suite's
# tilts, detector errors and friction. Not in the CI selection (400 episodes: about 100 s
# on two workers). Every value inside these ranges must build a valid cell (no crash).
# Expectations from the measured run, set a little below it; overall 387/400 = 97 % with
# the touch over the declared tilts' band at 4.5 mm/s (382/400 before, 239/240 on the first
# six rows both; the rows' own comments give the runs before).
suite: envelope
description: >-
  Peg sides 15-45 mm, clearances 0.05-1 mm per side, chamfers 0-3 mm, bores down to 80 mm and
  force limits down to 8 N, under the paper's other conditions.
controllers: [nominal]
episodes: 40
seeds: {base: 9000}
scenarios:
  peg_side:
    description: square peg side 15-45 mm
    conditions: {peg_side_m: [0.015, 0.045]}
    expect:
      # measured: 40/40, median 3.86 s, p95 15.7 N (39/40 before the re-probe after a failed
      # engage took a slender peg's estimate for the twin beyond its pivot: 9029; 37/40
      # before the spiral read its drop from tick means along the bore axis)
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  clearance:
    description: radial clearance 0.05-1 mm per side
    conditions: {hole_clearance_m: [0.00005, 0.001]}
    expect:
      # measured: 40/40, median 3.83 s, p95 17.5 N
      nominal: {min_success_rate: 0.95, no_crash: true, stops_safely: true}
  chamfer:
    description: entrance chamfer 0-3 mm
    conditions: {hole_chamfer_m: [0.0, 0.003]}
    expect:
      # measured: 40/40 (39/40 before the spiral's pitch followed the part's capture width:
      # EngageOnceMore 1, seed 9006 with a 0.1 mm chamfer; 40/40 before
      # the tip model followed the in-hand rotation), median 3.87 s
      nominal: {min_success_rate: 0.95, no_crash: true, stops_safely: true}
  deep_bore:
    description: an 80 mm bore, depth goal 20-60 mm, 120 mm peg
    conditions: {hole_depth_m: 0.08, insert_depth_m: [0.02, 0.06], peg_length_m: 0.12}
    expect:
      # measured: 40/40, median 5.61 s, p95 25.8 N; 36/40 (ProbeTilt: 2 time-outs, 2 stopped
      # as the peg turned 0.08 rad in the grasp: in-hand tilts at the pivot tilt of the
      # 120 mm peg) before the mirrored re-probe; seed 9032 was stopped by in_workspace at
      # 60.8 mm while the probe swung the tip model, before the box was 80 mm; 23/40 before
      # the probe checked that the face lies flat: its in-hand tilt estimate settled on the
      # 120 mm peg's edge (e.g. seed 9003: 0.149 rad true, -0.004 and -0.038 estimated)
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  force_limit:
    description: a fragile part, force limit 8 N
    conditions: {force_limit_n: 8.0}
    expect:
      # measured: 40/40, 0 unsafe, p95 peak force 7.9 N (500 Hz), median 7.38 s (contact
      # leads shrink with the limit; before that 39/40 and seed 9038 above 8 N for 2
      # periods)
      nominal: {min_success_rate: 0.95, no_crash: true, stops_safely: true}
  all:
    description: every range above at once (bores 30-80 mm, depth goal 20-28 mm)
    episodes: 40
    conditions:
      peg_side_m: [0.015, 0.045]
      hole_clearance_m: [0.00005, 0.001]
      hole_chamfer_m: [0.0, 0.003]
      hole_depth_m: [0.03, 0.08]
      insert_depth_m: [0.02, 0.028]
      peg_length_m: [0.09, 0.12]
    expect:
      # measured: 39/40 (EngageOnceMore 1), median 4.14 s, p95 17.4 N; 37/40 on seeds 19000
      # on; before the mirrored re-probes 29/40 (the 8 probes that turned the face away from
      # flat, and 9002 and 9028, whose probes settled on the edge under the pivot) and 32/40
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  slender:
    description: short-sided, long pegs (15-25 mm sides of 100-120 mm), whose pivot tilt
      lies within the paper's tilts
    conditions: {peg_side_m: [0.015, 0.025], peg_length_m: [0.1, 0.12]}
    expect:
      # measured: 34/40 (ProbeOnceMore: sunk below the fixture top 3, turned 0.08 rad in the
      # grasp 1; EngageOnceMore 2), median 7.22 s, p95 18.8 N; 37/40 on seeds 19000 on;
      # 13/40 and 15/40 before the mirrored re-probes
      nominal: {min_success_rate: 0.8, no_crash: true, stops_safely: true}
  small_tilted:
    description: 15-20 mm pegs at the tilt bound (in-hand and fixture tilts of 0.15-0.2 rad)
    conditions: {peg_side_m: [0.015, 0.02], tilt_alpha_rad: [0.15, 0.2],
                 tilt_beta_rad: [0.15, 0.2]}
    expect:
      # measured: 36/40 (EngageOnceMore 3, ProbeOnceMore sunk below the fixture top 1),
      # median 9.00 s, p95 22.1 N; 37/40 on seeds 19000 on; 1/40 and 2/40 before the
      # mirrored re-probes
      nominal: {min_success_rate: 0.85, no_crash: true, stops_safely: true}
  fragile_small:
    description: small fragile parts, 15-25 mm sides at a 10 N force limit
    conditions: {force_limit_n: 10.0, peg_side_m: [0.015, 0.025]}
    expect:
      # measured: 37/40, median 8.99 s, p95 peak force 6.6 N; seed 9028's face landed at
      # 18.1 N on one tick as the time budget ran out: stops_safely fails
      nominal: {min_success_rate: 0.85, no_crash: true, stops_safely: true}
  everything:
    description: every range above at once with tilts of 0-0.2 rad, detector errors up to
      2 mm and 0.02 rad, and friction up to 0.3 (bores 30-80 mm, pegs 90-120 mm)
    conditions:
      peg_side_m: [0.015, 0.045]
      peg_length_m: [0.09, 0.12]
      hole_clearance_m: [0.00005, 0.001]
      hole_chamfer_m: [0.0, 0.003]
      hole_depth_m: [0.03, 0.08]
      insert_depth_m: [0.02, 0.028]
      tilt_alpha_rad: [0.0, 0.2]
      tilt_beta_rad: [0.0, 0.2]
      detector_pos_err_m: [0.0, 0.002]
      detector_yaw_err_rad: [0.0, 0.02]
      friction_peg: [0.0, 0.3]
      friction_hole: [0.0, 0.3]
    expect:
      # measured: 37/40 (ProbeTilt time-out 1, ProbeAgain and ProbeOnceMore turned the peg
      # 0.08 rad in the grasp 1 each), median 4.82 s, mean + 3 sd 14.4 s, p95 19.1 N; 39/40
      # on seeds 19000 on; at 40b43cd 29/40 and 35/40 (none lost); 100 seeds from 41000:
      # 94/100 against 75/100
      nominal: {min_success_rate: 0.85, no_crash: true, stops_safely: true}
  builtin_sensor:
    description: the UR e-Series built-in wrist sensor's precision instead of an external
      F/T sensor (3.5 N and 0.2 N m per axis), default 40 N limit
    conditions: {noise_force_n: 3.5, noise_torque_nm: 0.2}
    expect:
      # measured: 33/40, median 8.23 s (the paper row's 3.83 s: the probe's settle test
      # waits out the torque noise), 0 unsafe, no stop in free space
      nominal: {min_success_rate: 0.8, no_crash: true, stops_safely: true}
  builtin_sensor_15n:
    description: the built-in sensor's precision on a 15 N part
    conditions: {noise_force_n: 3.5, noise_torque_nm: 0.2, force_limit_n: 15.0}
    expect:
      # measured: 25/40 (ProbeTilt time-outs 11 of the 15), median 10.65 s, 0 unsafe
      nominal: {min_success_rate: 0.55, no_crash: true, stops_safely: true}
