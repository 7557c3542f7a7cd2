# The search space of the noisy-sensor adapt run (docs/adapting.md): how contact is detected
# and judged (the touch, the tilt probe's time-out and settling, the engage's touch force,
# the contact and probe sets' pressing forces, and the `aligned` check's force and torque
# thresholds, which read the noisy wrench), ranges narrowed from the declared bounds to an
# order of magnitude around the shipped values. Everything else stays nominal.
only: [param_sets.touch.detect_n, param_sets.touch.speed_m_s, param_sets.touch.timeout_s,
       param_sets.probe.timeout_s, param_sets.probe.settle_on_means,
       param_sets.probe.max_flat_height_m, param_sets.engage.touch_n,
       gains.contact.f_des.2, gains.probe.f_des.2, gains.engage.f_des.2,
       conditions.aligned.max_lateral_force_n, conditions.aligned.max_torque_nm]
ranges:
  param_sets.touch.detect_n: [1.0, 20.0]
  param_sets.touch.speed_m_s: [0.002, 0.01]
  param_sets.touch.timeout_s: [2.0, 15.0]
  param_sets.probe.timeout_s: [3.0, 20.0]
  param_sets.probe.max_flat_height_m: [0.0002, 0.003]
  param_sets.engage.touch_n: [1.0, 15.0]
  gains.contact.f_des.2: [-20.0, -2.0]
  gains.probe.f_des.2: [-25.0, -4.0]
  gains.engage.f_des.2: [-20.0, -3.0]
  conditions.aligned.max_lateral_force_n: [6.0, 40.0]
  conditions.aligned.max_torque_nm: [0.3, 5.0]
