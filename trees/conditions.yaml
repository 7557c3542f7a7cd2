# Named condition definitions shared by the skill subtrees. A `ref:` to one of these is the
# same definition used again: C_post(Align) and C_pre(Insert) are both `aligned`.
conditions:
  grasped: {type: PegGrasped, params: {max_slip_m: 0.004, max_rot_rad: 0.12}}
  # a loosening grip: the in-hand slip that lasts 0.1 s, 1.5 mm beyond the settled grasp; one
  # that gives way: 1.8 mm on any control tick (the Panda hand gives up to 1.5 mm under the
  # first move's inertia and keeps up to 1.4 mm under the probe's push)
  grip_holds: {type: GripHolds, params: {max_slip_m: 0.0015, max_fast_slip_m: 0.0018}}
  above_hole: {type: AboveHole, params: {radius_m: 0.008, min_height_m: 0.002}}
  aligned:
    type: Aligned
    params: {engage_depth_m: 0.003, max_lateral_force_n: 12.0, max_torque_nm: 1.0}
  inserted: {type: Inserted, params: {tol_m: 0.001}}
  force_ok: {type: ForceBelowLimit}
  # the box bounds the tip model, which the probe swings sideways by L sin(a) as it turns the
  # tool while the true tip stays at the probing site, 41 mm off the axis: the box holds the
  # site plus the longest declared peg's swing at the largest declared tilt
  in_workspace: {type: InWorkspace, params: {lateral_m: 0.08}}
  on_time: {type: WithinTimeBudget}
  healthy: {type: SimHealthy}
  progressing: {type: NotJammed, params: {window_s: 1.5, min_progress_m: 0.0005}}
  # the last probe turned the peg face away from flat (ProbeTilt.pivot_margin_rad)
  turned_away: {type: ProbeTurnedAway}
  # margin: how much further out of the hand the settled grasp leaves the peg than the
  # nominal tip model does, which the contact height adds to the tilts' (s/2)(sin a + sin b);
  # max_admitted_rad: the largest in-hand tilt a face's height limit may admit before its tilt
  # is probed instead (the smallest square peg the skill is validated on, 15 mm, admits
  # asin(0.9 / 7.5) = 0.120 rad; a smaller face admits more)
  flat_contact:
    type: FlatContact
    params: {max_tilt_rad: 0.02, margin_m: 0.0006, max_admitted_rad: 0.125}
  clear_to_align: {type: ClearToAlign, params: {radius_m: 0.008, min_height_m: 0.002}}
