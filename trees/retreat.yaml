# Retreat: after an interrupt left the tip where Align may not start (on the probing site,
# in the chamfer), lift clear of the fixture and return above the detected entrance, so that
# Align's pre-condition holds again and Align runs from its start. Its post-condition
# (clear_to_align: above the entrance, or already in the bore) holds at the start of every
# uninterrupted episode, so it costs nothing there.
include: [conditions.yaml]
skills:
  Retreat:
    pre: [{ref: grasped}]
    post: [{ref: clear_to_align}]
    invariants: [{ref: healthy}, {ref: grasped}, {ref: grip_holds}, {ref: force_ok},
                 {ref: in_workspace}, {ref: on_time}]
    action:
      type: Sequence
      name: RetreatSteps
      params: {memory: true}
      children:
        - {type: Retract, name: LiftClear, params: {lift_m: 0.012, timeout_s: 3.0}}
        - {type: Approach, name: ReturnAboveHole,
           params: {height_m: 0.015, offset_m: [0.0, 0.0], timeout_s: 4.0,
                    reset_tip_model: true}}
