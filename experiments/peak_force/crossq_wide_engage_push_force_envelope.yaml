# crossq_wide_engage_push_force.yaml trained over the hard suite's envelope instead of the
# paper's conditions: experiments/peak_force/README.md. One
# difference: env_kwargs.scenario experiments/peak_force/hard_envelope.scenario.yaml (friction
# 0-0.3, tilts 0-0.2 rad, clearance 0.1-0.25 mm, 1-3x the paper's noise, detector error
# 0-2 mm and 0-0.03 rad, each sampled per episode). Run from the project root, with
# --n-envs 2, on runs/trees_engage_push/assembly.yaml (the README gives the commands).
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {action_mode: relative_wide, tree: runs/trees_engage_push/assembly.yaml,
             peak_force_weight: 10.0, peak_force_free_n: 6.0,
             scenario: experiments/peak_force/hard_envelope.scenario.yaml}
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
