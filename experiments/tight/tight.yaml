# The shared residual (CrossQ, as policies/fast.yaml) trained where the nominal controller
# fails: the paper's conditions with 0.1 mm radial clearance per side instead of 0.25 mm
# (the `hard/clearance_tight` suite scenario; nominal measured 15/20 there, failing in
# EngageEntrance, where the residual acts). Same network, rates and seeds as the shipped
# shared model (policies/shipped/shared.config.yaml) so that only the training conditions
# differ.
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs:
  overrides: {hole_clearance_m: 0.0001}
total_steps: 60000
learning_rate: 1.0e-3
batch_size: 256
buffer_size: 300000
net_arch: [256, 256]
gamma: 0.99
tau: 0.005
train_freq: 2
gradient_steps: 1
policy_delay: 3
learning_starts: 1000
ent_coef: auto_0.05
seed: 0
eval_every: 5000
eval_episodes: 8
eval_seeds_base: 1000000
checkpoint_every: 5000
history_len: 4
log_dir: tb
save_replay_buffer: true
