# The residual in engaging, the spiral search and pushing (touches, centring and the tilt
# probe nominal), with a price on the episode's peak contact force:
# experiments/peak_force/README.md.
# experiments/crossq_wide_engage_push_s15/crossq_wide_engage_push_s15.yaml with one difference (and
# crossq_wide_engage_push_force.yaml with the weight 30 instead of 10):
#   env_kwargs.peak_force_weight 30, peak_force_free_n 6: each episode pays 30 per N by which
#     its true peak contact force rises above 6 N and above the peak reached before its first
#     residual decision (bt_assembly.learn.rewards.peak_force_penalty); the paper's reward
#     otherwise. The tree: runs/trees_engage_push/assembly.yaml (the README gives the
#     commands); run with --n-envs 2.
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide, tree: runs/trees_engage_push/assembly.yaml,
             peak_force_weight: 30.0, peak_force_free_n: 6.0}
total_steps: 60000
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
