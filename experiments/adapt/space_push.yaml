# The search space of the high-friction adapt run (docs/adapting.md): the push along the bore
# (where the peak force of the nominal arises at friction 1.0: 18 of 20 episodes) and the
# insert gain set it runs with, ranges narrowed from the declared bounds to an order of
# magnitude around the shipped values. Everything else stays nominal.
only: [nodes.PushAlongBore.*, gains.insert.*]
ranges:
  nodes.PushAlongBore.blend_rate: [0.3, 30.0]
  nodes.PushAlongBore.jam_force_n: [3.0, 40.0]
  nodes.PushAlongBore.timeout_s: [6.0, 25.0]
  nodes.PushAlongBore.max_pose_lead_m: [0.001, 0.016]
  gains.insert.kp_x: [5.0, 100.0]
  gains.insert.kp_f.0: [0.0002, 0.02]
  gains.insert.kp_f.1: [0.0002, 0.02]
  gains.insert.kp_f.3: [0.02, 2.0]
  gains.insert.kp_f.4: [0.02, 2.0]
