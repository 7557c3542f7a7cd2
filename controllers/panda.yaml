# Nominal gain sets of the hybrid force-motion controller on the Franka Panda (Menagerie
# franka_emika_panda with its hand): the UR5e's sets (controllers/nominal.yaml) with the
# Panda's servo time constant (kv/kp = 0.1 s on all seven actuators), its null space and a
# slower probe (gains.probe).
# Axes are the task frame (detected hole frame, z out of the bore): [x, y, z, rx, ry, rz].
# kp_x [1/s]; kp_f [m/(N s)] for forces, [rad/(N m s)] for torques; sigma 1 = force control;
# f_des = wrench the tool applies [N, N m] (pressing down is negative z).
# Kd^X = 2 sqrt(Kp^X) and Ki^F = 0.01 Kp^F are derived by the controller.
robot: panda
# Seven joints: the posture the arm started in is held in the Jacobian's null space, and the
# joint reference stays joint_margin inside the joint limits (bt_assembly/control/loop.py).
redundancy: {null_space_gain: 5.0, joint_margin: 0.05}
limits: {v_max: 0.05, w_max: 0.5, int_limit: 20.0, max_pose_lead: 0.002, max_rot_lead: 0.02}
# Planned moves where no contact is expected (bt_assembly/control/trajectory.py).
free_space: {v_max: 0.25, w_max: 1.5, a_max: 2.0, dw_max: 10.0, max_pose_lead: 0.08,
             max_rot_lead: 0.4, servo_lag_s: 0.1}
gains:
  approach: {kp_x: 100, kp_f: 0, sigma: 0, f_des: 0}
  contact:
    kp_x: 25
    # the force law's free descent (kp_f * f_des: 6 mm/s) meets the fixture at half the
    # UR5e's speed: the Panda's stiffer arm turns the same speed into a harder first tick
    kp_f: [0, 0, 0.001, 0, 0, 0]
    sigma: [0, 0, 1, 0, 0, 0]
    f_des: [0, 0, -6, 0, 0, 0]
  probe:
    kp_x: 25
    # torque nulling 8x slower than the UR5e's (8.0): on the Panda's stiffer servos the
    # UR5e's rate rocked the peg in the hand (48 seeds of the paper's conditions: 39/48
    # inserted with 8.0, 47/48 with 2.0, 48/48 with 1.0)
    kp_f: [0.002, 0.002, 0.002, 1.0, 1.0, 0]
    sigma: [1, 1, 1, 1, 1, 0]
    f_des: [0, 0, -10, 0, 0, 0]
  center: {kp_x: 100, kp_f: 0, sigma: 0, f_des: 0}
  engage:
    kp_x: 25
    kp_f: [0.002, 0.002, 0.002, 0, 0, 2.0]
    sigma: [1, 1, 1, 0, 0, 1]
    f_des: [0, 0, -8, 0, 0, 0]
  insert:
    kp_x: 25
    kp_f: [0.002, 0.002, 0, 0.2, 0.2, 0]
    sigma: [1, 1, 0, 1, 1, 0]
    f_des: [0, 0, 0, 0, 0, 0]
  search:
    kp_x: 100
    kp_f: [0, 0, 0.002, 0, 0, 2.0]
    sigma: [0, 0, 1, 0, 0, 1]
    f_des: [0, 0, -4, 0, 0, 0]
  # the probing strategy's sets (trees/probe/, trees/per_skill/): slower torque nulling,
  # no yaw compliance while engaging
  probe_slow:
    kp_x: 25
    kp_f: [0.002, 0.002, 0.002, 1.0, 1.0, 0]
    sigma: [1, 1, 1, 1, 1, 0]
    f_des: [0, 0, -8, 0, 0, 0]
  engage_lateral:
    kp_x: 25
    kp_f: [0.002, 0.002, 0.002, 0, 0, 0]
    sigma: [1, 1, 1, 0, 0, 0]
    f_des: [0, 0, -8, 0, 0, 0]
