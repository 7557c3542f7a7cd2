# policies/fast.yaml (CrossQ) with the wide residual authority, for issue #11 (a residual that
# can change the outcome). Differences from fast.yaml, nothing else:
#   env_kwargs: {action_mode: relative_wide}: X_a up to 10 mm/s and 0.05 rad/s (fast.yaml:
#     1 mm/s, 0.01 rad/s), gains x2^(+-2) (x2^(+-0.5)), Sigma_nom + a over all of [0, 1]
#     (+-0.3); the ranges and the measurements behind them: bt_assembly/learn/residual.py.
#   total_steps 150000 (a run stopped earlier still exports its best model).
#   eval_every 5000, eval_episodes 10 (2500 / 20): on one core an evaluation of 20 fast-skill
#     episodes costs about as much wall time as 2500 training steps.
#   checkpoint_every 10000 (12500): a checkpoint at the evaluations' multiples.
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
train_freq: 1
gradient_steps: 1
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
