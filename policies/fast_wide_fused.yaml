# policies/fast_wide.yaml with fused updates, for issue #11 item 4. Differences from
# fast_wide.yaml, nothing else:
#   train_freq 32, gradient_steps 32 (1, 1): still one update per env step, but 32 in one
#     jitted call after every 32 env steps. Measured (experiments/fused_updates/README.md, "Fused
#     updates"): the same learning curve shape over 30k env steps on one seed, 1.12x less
#     wall time; paper-size SAC updates at 0.94 of the matmul FLOP rate fused against 0.67
#     one at a time (bench/train_speed.py --quick).
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide}
total_steps: 150000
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
eval_every: 5000
eval_episodes: 10
eval_seeds_base: 1000000
checkpoint_every: 10000
history_len: 4
log_dir: tb
save_replay_buffer: true
