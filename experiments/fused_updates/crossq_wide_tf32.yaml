# The fused-updates experiment (experiments/fused_updates/README.md): the wide
# residual's CrossQ (policies/fast_wide.yaml) cut to 30k env steps. Differences from
# fast_wide.yaml:
#   total_steps 30000, eval_every 2500, checkpoint_every 10000, save_replay_buffer false.
#   train_freq 32, gradient_steps 32 (1, 1): fused updates.
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide}
total_steps: 30000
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
eval_every: 2500
eval_episodes: 10
eval_seeds_base: 1000000
checkpoint_every: 10000
history_len: 4
log_dir: tb
save_replay_buffer: false
