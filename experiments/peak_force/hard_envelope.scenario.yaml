# A training scenario over the hard suite's envelope (suites/hard.yaml): each range
# spans the paper's conditions and the hard suite's rows, sampled per episode
# (experiments/peak_force/README.md).
# Units: metres, radians, newtons, seconds. A number or a [lo, hi] range (sampled per episode).
name: hard_envelope  # scenario name
peg_side_m: 0.0295  # square peg side
peg_length_m: 0.08  # peg length
peg_mass_kg: 0.12  # peg mass
hole_clearance_m: [0.0001, 0.00025]  # radial clearance per side
hole_depth_m: 0.03  # bore depth
hole_chamfer_m: 0.001  # 45-degree chamfer width at the entrance
hole_x_m: -0.13  # hole centre x in the world (UR5e base) frame
hole_y_m: 0.49  # hole centre y in the world frame
hole_yaw_rad: 0.0  # hole yaw about world z
friction_peg: [0.0, 0.3]  # sliding friction of the peg (peg-hole contacts use the larger of peg and hole)
friction_hole: [0.0, 0.3]  # sliding friction of the hole fixture
tilt_alpha_rad: [0.0, 0.2]  # peg tilt in the grasp about the pad normal (magnitude; random sign)
tilt_beta_rad: [0.0, 0.2]  # hole tilt about the other horizontal axis, unseen by the detector (magnitude; random sign)
start_offset_m: [0.0, 0.004]  # radial offset of the start above the detected hole (random direction)
start_height_m: 0.015  # start height of the nominal peg tip above the detected entrance
noise_joint_pos_rad: [0.0001, 0.0003]  # std of joint position noise
noise_joint_vel_rad_s: [0.001, 0.003]  # std of joint velocity noise
noise_force_n: [0.3, 0.9]  # std of force noise per axis
noise_torque_nm: [0.01, 0.03]  # std of torque noise per axis
detector_pos_err_m: [0.0, 0.002]  # detector position error magnitude (random direction in the table plane)
detector_yaw_err_rad: [0.0, 0.03]  # detector yaw error magnitude (random sign)
grasp: friction  # how the peg is held: friction (default) or weld (ablation)
time_budget_s: 30.0  # episode time budget (simulated seconds)
force_limit_n: 40.0  # contact force limit (the grasp slips near 40 N)
insert_depth_m: 0.02  # depth goal of Insert below the entrance
fault_wrench_dropout: 0.0  # probability per control tick that the F/T reading drops to zero
fault_wrench_spike_n: 0.0  # magnitude of random F/T spikes
fault_wrench_spike_prob: 0.0  # probability per tick of a spike
fault_frozen_joint: -1  # index of a joint whose reading freezes at reset (-1: none)
fault_action: none  # corrupt residual actions: none, nan or huge
fault_grasp_loosen_n: 0.0  # grip force lost after contact (N of the actuator force); 0: none
fault_hole_shift_m: 0.0  # hole moved by this much from where the detector says, beyond detector error
seed: 0  # base seed of the episode's random generator
