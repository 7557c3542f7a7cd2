# The paper's residual-SAC preset ("Learning-based Strategy for Composite Robot Assembly Skill
# Adaptation"; /work/shared/paper.md): SAC (sbx), actor and critics [400, 400, 200],
# learning rate 1e-4, batch 400, replay buffer 1e6, 2.5e5 simulation steps, best model kept.
# Values the paper does not fix are the sbx/SB3 SAC defaults (gamma, tau, one update per env
# step, automatic entropy tuning) or this project's choices (history length, evaluation and
# checkpoint cadence, learning_starts).
algo: sac
env_id: bt_assembly/Assembly-v0
env_kwargs: {}
total_steps: 250000
learning_rate: 1.0e-4
batch_size: 400
buffer_size: 1000000
net_arch: [400, 400, 200]
gamma: 0.99
tau: 0.005
train_freq: 1
gradient_steps: 1
policy_delay: 1
learning_starts: 1000
ent_coef: auto
seed: 0
eval_every: 10000
eval_episodes: 20
eval_seeds_base: 1000000
checkpoint_every: 10000
history_len: 4
log_dir: tb
save_replay_buffer: true
