algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs:
  tree: trees/probe/assembly.yaml
  overrides:
    robot: panda
total_steps: 4500
learning_rate: 0.001
batch_size: 256
buffer_size: 300000
net_arch:
- 256
- 256
gamma: 0.99
tau: 0.005
train_freq: 2
gradient_steps: 1
policy_delay: 3
learning_starts: 500
ent_coef: auto_0.05
seed: 0
n_envs: 1
eval_every: 1500
eval_episodes: 8
eval_async: false
eval_seeds_base: 1000000
checkpoint_every: 1500
history_len: 4
log_dir: tb
save_replay_buffer: true
