# Fine-tuning the UR5e's shipped residual (policies/shipped/policy.npz) on the Franka Panda:
#
#     bt-assembly train --config policies/panda_finetune.yaml \
#         --init policies/shipped/policy.npz --out runs/train/panda_finetune
#
# The shipped model's own hyperparameters (policies/shipped/shared.config.yaml: CrossQ,
# [256, 256], lr 1e-3, batch 256, train_freq 2, policy_delay 3) on the tree it was trained on
# (trees/probe/assembly.yaml) with robot: panda, for 4500 env steps: 10 % of the 45000 it was
# trained for. learning_starts is 500 (not 1000): the random-action warm-up is part of the
# budget, and the actor starts from the shipped policy, not from random weights. The run
# evaluates at step 0 (the shipped policy itself, zero-shot) and every 1500 steps on the same
# 8 seeds as the shipped run, and keeps the best (the step-0 policy included).
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs:
  tree: trees/probe/assembly.yaml
  overrides: {robot: panda}
total_steps: 4500
learning_rate: 1.0e-3
batch_size: 256
buffer_size: 300000
net_arch: [256, 256]
gamma: 0.99
tau: 0.005
train_freq: 2
gradient_steps: 1
policy_delay: 3
learning_starts: 500
ent_coef: auto_0.05
seed: 0
eval_every: 1500
eval_episodes: 8
eval_seeds_base: 1000000
checkpoint_every: 1500
history_len: 4
log_dir: tb
save_replay_buffer: true
