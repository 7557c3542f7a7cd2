# The paper preset (policies/paper.yaml) unchanged in everything that trains: SAC, [400, 400, 200],
# lr 1e-4, batch 400, buffer 1e6, one update per env step, 2.5e5 steps. Two evaluation and
# bookkeeping values differ so the run compares with the CrossQ runs and survives a session's end:
# eval_episodes 8 (the same 8 fixed seeds, 1000000-1000007, as policies/shipped/shared.config.yaml
# and shared_v2) and checkpoint_every 10000 (resume loses at most 10k steps).
#
#     bt-assembly train --config experiments/paper_sac/paper_sac.yaml --out runs/train/paper_sac [--resume]
#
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
eval_every: 5000
eval_episodes: 8
eval_seeds_base: 1000000
checkpoint_every: 10000
history_len: 4
log_dir: tb
save_replay_buffer: true
