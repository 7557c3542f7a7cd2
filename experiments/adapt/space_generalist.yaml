# The search space of the generalist adapt run (docs/adapting.md): the union of the per-row
# spaces (space_entrance, space_yaw, space_contact, space_push) with the same ranges.
only: [param_sets.spiral.*, param_sets.engage.*, param_sets.center.tol_m,
       param_sets.touch.detect_n, param_sets.touch.speed_m_s, param_sets.touch.timeout_s,
       param_sets.probe.timeout_s, param_sets.probe.max_flat_height_m,
       conditions.aligned.max_lateral_force_n, conditions.aligned.max_torque_nm,
       gains.contact.f_des.2, gains.probe.f_des.2, gains.engage.f_des.2,
       gains.engage.kp_f.5, gains.engage.kp_x,
       nodes.PushAlongBore.*, gains.insert.*]
ranges:
  param_sets.spiral.pitch_m: [0.0003, 0.003]
  param_sets.spiral.max_radius_m: [0.002, 0.012]
  param_sets.spiral.drop_m: [0.0001, 0.002]
  param_sets.spiral.timeout_s: [2.0, 20.0]
  param_sets.engage.grace_s: [0.0, 2.0]
  param_sets.engage.engage_depth_m: [0.001, 0.01]
  param_sets.engage.max_pose_lead_m: [0.0003, 0.003]
  param_sets.engage.touch_n: [1.0, 15.0]
  param_sets.center.tol_m: [0.0002, 0.003]
  param_sets.touch.detect_n: [1.0, 20.0]
  param_sets.touch.speed_m_s: [0.002, 0.01]
  param_sets.touch.timeout_s: [2.0, 15.0]
  param_sets.probe.timeout_s: [3.0, 20.0]
  param_sets.probe.max_flat_height_m: [0.0002, 0.003]
  conditions.aligned.max_lateral_force_n: [6.0, 40.0]
  conditions.aligned.max_torque_nm: [0.3, 5.0]
  gains.contact.f_des.2: [-20.0, -2.0]
  gains.probe.f_des.2: [-25.0, -4.0]
  gains.engage.f_des.2: [-20.0, -3.0]
  gains.engage.kp_f.5: [0.2, 10.0]
  gains.engage.kp_x: [5.0, 100.0]
  nodes.PushAlongBore.blend_rate: [0.3, 30.0]
  nodes.PushAlongBore.jam_force_n: [3.0, 40.0]
  nodes.PushAlongBore.timeout_s: [6.0, 25.0]
  nodes.PushAlongBore.max_pose_lead_m: [0.001, 0.016]
  gains.insert.kp_x: [5.0, 100.0]
  gains.insert.kp_f.0: [0.0002, 0.02]
  gains.insert.kp_f.1: [0.0002, 0.02]
  gains.insert.kp_f.3: [0.02, 2.0]
  gains.insert.kp_f.4: [0.02, 2.0]
