# Insert: motion along the bore axis under the hybrid controller, with lateral and tilt
# compliance; the align->insert goal blend pauses while the axial force is high.
include: [conditions.yaml]
skills:
  Insert:
    pre: [{ref: aligned}]
    post: [{ref: inserted}]
    invariants: [{ref: healthy}, {ref: grasped}, {ref: grip_holds}, {ref: force_ok},
                 {ref: in_workspace}, {ref: on_time}]
    action:
      {type: Push, name: PushAlongBore,
       params: {blend_rate: 3.0, jam_force_n: 15.0, timeout_s: 12.0, max_pose_lead_m: 0.008,
               max_speed_m_s: 0.1, residual: shared}}
