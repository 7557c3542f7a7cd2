# The wide residual retrained on this session's fast skill without a residual in centring
# (experiments/crossq_wide_nocenter/README.md): policies/fast_wide_fused.yaml
# with these differences:
#   env_kwargs.tree runs/trees_nocenter/assembly.yaml: trees/ with "residual: shared"
#     removed from the four CenterOverHole leaves (the README gives the command);
#   total_steps 120000, eval_every 10000, save_replay_buffer false; run with --n-envs 2
#     (train_freq counts vec steps: 32 updates per 64 env steps).
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide, tree: runs/trees_nocenter/assembly.yaml}
total_steps: 120000
learning_rate: 1.0e-3
batch_size: 256
buffer_size: 300000
net_arch: [256, 256]
gamma: 0.99
tau: 0.005
train_freq: 32
gradient_steps: 32
policy_delay: 3
learning_starts: 1000
ent_coef: auto_0.05
seed: 0
eval_every: 10000
eval_episodes: 10
eval_seeds_base: 1000000
checkpoint_every: 10000
history_len: 4
log_dir: tb
save_replay_buffer: false
