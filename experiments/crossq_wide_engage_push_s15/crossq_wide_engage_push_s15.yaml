# The residual in engaging, the spiral search and pushing only, retrained on the skill of
# 7404204 (4.5 mm/s touches over the declared tilts' band, the gentler direct engage):
# experiments/crossq_wide_engage_push_s15/README.md.
# experiments/crossq_wide_engage_push/crossq_wide_engage_push.yaml with one difference: total_steps 60000.
#   env_kwargs.tree runs/trees_engage_push/assembly.yaml: trees/ with "residual: shared"
#     removed from the four CenterOverHole leaves and the three guarded touches (the README
#     gives the command); run with --n-envs 2.
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide, tree: runs/trees_engage_push/assembly.yaml}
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
