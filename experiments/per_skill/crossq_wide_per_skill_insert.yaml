# The per-skill counterpart of crossq_wide_engage_push_force.yaml for Insert's push (the
# Align leaves run nominal): experiments/per_skill/README.md. Differences: env_id
# bt_assembly/Insert-v0; env_kwargs.tree
# runs/trees_ps_fast/assembly.yaml; total_steps 15000 with evaluations and checkpoints every
# 3000 (an Insert episode has about 14 decisions against the assembly's 70). Run with
# --n-envs 2.
algo: crossq
env_id: bt_assembly/Insert-v0
env_kwargs: {action_mode: relative_wide, tree: runs/trees_ps_fast/assembly.yaml,
             peak_force_weight: 10.0, peak_force_free_n: 6.0}
total_steps: 15000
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
eval_every: 3000
eval_episodes: 10
eval_seeds_base: 1000000
checkpoint_every: 3000
history_len: 4
log_dir: tb
save_replay_buffer: false
