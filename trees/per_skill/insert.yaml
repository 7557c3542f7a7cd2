# Insert with one residual model per skill (`insert`). Generated from ../insert.yaml with
# residual: skill; keep the two in step.
# Insert: motion along the bore axis under the hybrid controller, with lateral and tilt
# compliance; the align->insert goal blend pauses while the axial force is high.
include: [../conditions.yaml]
skills:
  Insert:
    pre: [{ref: aligned}]
    post: [{ref: inserted}]
    invariants: [{ref: healthy}, {ref: grasped}, {ref: grip_holds}, {ref: force_ok},
                 {ref: in_workspace}, {ref: on_time}]
    action:
      {type: Push, name: PushAlongBore,
       params: {blend_rate: 0.6, jam_force_n: 15.0, timeout_s: 12.0, residual: skill, planned: false}}
