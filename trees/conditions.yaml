# Named condition definitions shared by the skill subtrees. A `ref:` to one of these is the
# same definition used again: C_post(Align) and C_pre(Insert) are both `aligned`.
conditions:
  grasped: {type: PegGrasped, params: {max_slip_m: 0.004, max_rot_rad: 0.12}}
  above_hole: {type: AboveHole, params: {radius_m: 0.008, min_height_m: 0.002}}
  aligned:
    type: Aligned
    params: {engage_depth_m: 0.003, max_lateral_force_n: 12.0, max_torque_nm: 1.0}
  inserted: {type: Inserted, params: {tol_m: 0.001}}
  force_ok: {type: ForceBelowLimit}
  # the box bounds the tip model, which the probe swings sideways by L sin(a) as it turns the
  # tool (20 mm for a 120 mm peg at 0.2 rad) while the true tip stays at the probing site,
  # 41 mm off the axis: 60 mm stopped such probes mid-landing (envelope seed 9032, at 60.8 mm)
  in_workspace: {type: InWorkspace, params: {lateral_m: 0.08}}
  on_time: {type: WithinTimeBudget}
  healthy: {type: SimHealthy}
  progressing: {type: NotJammed, params: {window_s: 1.5, min_progress_m: 0.0005}}
  # margin: the settled grasp leaves the peg 0.48-0.66 mm further out of the hand than the
  # nominal tip model (measured at the first touch, 4 seeds each of three peg sizes), which
  # the contact height adds to the tilts' (s/2)(sin a + sin b)
  # the last probe turned the peg face away from flat (ProbeTilt.pivot_margin_rad)
  turned_away: {type: ProbeTurnedAway}
  # max_admitted_rad: the smallest square peg the skill was measured on (15 mm) admits tilts up
  # to asin(0.9 / 7.5) = 0.120 rad within its 0.9 mm limit; a smaller face, whose limit admits
  # more, has its tilt probed instead (a 4 mm pin's 0.68 mm limit admits 0.35 rad)
  flat_contact:
    type: FlatContact
    params: {max_tilt_rad: 0.02, margin_m: 0.0006, max_admitted_rad: 0.125}
  clear_to_align: {type: ClearToAlign, params: {radius_m: 0.008, min_height_m: 0.002}}
