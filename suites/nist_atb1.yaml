# NIST Assembly Task Board 1 (ATB1): its eight insertion pins at their published dimensions and
# clearances (../shared/nist_atb1.md: NIST's STL/CAD copy and IndustReal's asset table), in
# straight unchamfered through-holes of the 8.99 mm plate, 20 mm over its support; 50 mm pins
# with a 45-degree chamfer of 0.1 x their largest side; steel masses (7850 kg/m^3). The board's
# pose is randomised as the protocol randomises where the board stands: its position in the
# workspace and its yaw (a full turn; the tool turns to the nearest yaw the part fits). The
# paper's in-hand grasp tilt and detector error; the board lies flat (no fixture tilt). The
# gripper holds each pin's top 15 mm, so that 18 mm of pin stays free below the fingertips
# beyond the 15 mm depth goal (the pin through the plate and 6 mm beyond it: seated). Two
# tighter variants of each round pin at 0.5x and 0.2x the clearance.
# Expectations: only the safety one (measured, seeds 3600-3603: 0 unsafe in 64 episodes; success
# 0-100 % per row, no row at 95 %: the table in docs/parts.md).
suite: nist_atb1
description: >-
  The NIST Assembly Task Board 1 pins (round 4-16 mm, rectangular keys 4x4 to 16x10 mm) at
  their published clearances in an 8.99 mm plate, the board's position and yaw randomised.
episodes: 10
seeds: {base: 3600}
controllers: [nominal]
conditions:
  peg_length_m: 0.05
  grasp_depth_m: 0.015
  hole_type: through
  hole_depth_m: 0.00899
  support_gap_m: 0.02
  hole_chamfer_m: 0.0
  insert_depth_m: 0.015
  tilt_beta_rad: 0.0
  hole_x_m: [-0.18, -0.08]
  hole_y_m: [0.44, 0.54]
  hole_yaw_rad: [-3.1416, 3.1416]
scenarios:
  round_4:
    description: round Ø4 mm (RGOCG4-50), 0.05 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.004
      hole_clearance_m: 0.00005
      peg_chamfer_m: 0.0004
      peg_mass_kg: 0.0049
    expect:
      nominal: {stops_safely: true}
  round_4_half:
    description: round Ø4 mm (RGOCG4-50), 0.5x the clearance, 0.025 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.004
      hole_clearance_m: 0.000025
      peg_chamfer_m: 0.0004
      peg_mass_kg: 0.0049
    expect:
      nominal: {stops_safely: true}
  round_4_fifth:
    description: round Ø4 mm (RGOCG4-50), 0.2x the clearance, 0.01 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.004
      hole_clearance_m: 0.00001
      peg_chamfer_m: 0.0004
      peg_mass_kg: 0.0049
    expect:
      nominal: {stops_safely: true}
  round_8:
    description: round Ø8 mm (RGOCG8-50), 0.05 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.008
      hole_clearance_m: 0.00005
      peg_chamfer_m: 0.0008
      peg_mass_kg: 0.0197
    expect:
      nominal: {stops_safely: true}
  round_8_half:
    description: round Ø8 mm (RGOCG8-50), 0.5x the clearance, 0.025 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.008
      hole_clearance_m: 0.000025
      peg_chamfer_m: 0.0008
      peg_mass_kg: 0.0197
    expect:
      nominal: {stops_safely: true}
  round_8_fifth:
    description: round Ø8 mm (RGOCG8-50), 0.2x the clearance, 0.01 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.008
      hole_clearance_m: 0.00001
      peg_chamfer_m: 0.0008
      peg_mass_kg: 0.0197
    expect:
      nominal: {stops_safely: true}
  round_12:
    description: round Ø12 mm (RGOCG12-50), 0.10 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.012
      hole_clearance_m: 0.0001
      peg_chamfer_m: 0.0012
      peg_mass_kg: 0.0444
    expect:
      nominal: {stops_safely: true}
  round_12_half:
    description: round Ø12 mm (RGOCG12-50), 0.5x the clearance, 0.05 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.012
      hole_clearance_m: 0.00005
      peg_chamfer_m: 0.0012
      peg_mass_kg: 0.0444
    expect:
      nominal: {stops_safely: true}
  round_12_fifth:
    description: round Ø12 mm (RGOCG12-50), 0.2x the clearance, 0.02 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.012
      hole_clearance_m: 0.00002
      peg_chamfer_m: 0.0012
      peg_mass_kg: 0.0444
    expect:
      nominal: {stops_safely: true}
  round_16:
    description: round Ø16 mm (RGOCG16-50), 0.25 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.016
      hole_clearance_m: 0.00025
      peg_chamfer_m: 0.0016
      peg_mass_kg: 0.0789
    expect:
      nominal: {stops_safely: true}
  round_16_half:
    description: round Ø16 mm (RGOCG16-50), 0.5x the clearance, 0.125 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.016
      hole_clearance_m: 0.000125
      peg_chamfer_m: 0.0016
      peg_mass_kg: 0.0789
    expect:
      nominal: {stops_safely: true}
  round_16_fifth:
    description: round Ø16 mm (RGOCG16-50), 0.2x the clearance, 0.05 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: round
      peg_side_m: 0.016
      hole_clearance_m: 0.00005
      peg_chamfer_m: 0.0016
      peg_mass_kg: 0.0789
    expect:
      nominal: {stops_safely: true}
  key_4x4:
    description: rectangular 4 x 4 mm (KET4), 0.055 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: rectangular
      peg_width_m: 0.004
      peg_depth_m: 0.004
      hole_clearance_m: 0.000055
      peg_chamfer_m: 0.0004
      peg_mass_kg: 0.0063
    expect:
      nominal: {stops_safely: true}
  key_8x7:
    description: rectangular 8 x 7 mm (KET8), 0.08 / 0.074 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: rectangular
      peg_width_m: 0.008
      peg_depth_m: 0.007
      hole_clearance_width_m: 0.00008
      hole_clearance_m: 0.000074
      peg_chamfer_m: 0.0008
      peg_mass_kg: 0.022
    expect:
      nominal: {stops_safely: true}
  key_12x8:
    description: rectangular 12 x 8 mm (KET12), 0.09 / 0.07 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: rectangular
      peg_width_m: 0.012
      peg_depth_m: 0.008
      hole_clearance_width_m: 0.00009
      hole_clearance_m: 0.00007
      peg_chamfer_m: 0.0012
      peg_mass_kg: 0.0377
    expect:
      nominal: {stops_safely: true}
  key_16x10:
    description: rectangular 16 x 10 mm (KET16), 0.12 / 0.11 mm per side
    episodes_ci: 1
    conditions:
      peg_shape: rectangular
      peg_width_m: 0.016
      peg_depth_m: 0.01
      hole_clearance_width_m: 0.00012
      hole_clearance_m: 0.00011
      peg_chamfer_m: 0.0016
      peg_mass_kg: 0.0628
    expect:
      nominal: {stops_safely: true}
