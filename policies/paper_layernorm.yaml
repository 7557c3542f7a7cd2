# The paper's residual-SAC preset (policies/paper.yaml) with one difference: layer
# normalisation after each hidden layer of the two critics (critic_layer_norm: true).
#
# Why: at the paper's settings the critics over-estimate from the first updates on and the
# error compounds through bootstrapping: on the fast skill the median Q(s, a) was 2.2x the
# observed discounted return at 10k env steps, 22x at 20k and 83x at 30k, while the policy's
# entropy bonus was negative (so the true soft Q lies below the return), and the evaluations
# fell from 20/20 to 0/20 (bt-assembly audit; experiments/sac_stability/README.md). Normalised
# critic features bound how far Q can extrapolate to the actions the actor picks; with them
# the same run stays 20/20 at every evaluation to 1e5 env steps, its Q at most 1.8x the return.
# The actor, the reward and every other value are the paper's.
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
eval_episodes: 20
eval_seeds_base: 1000000
checkpoint_every: 25000
history_len: 4
log_dir: tb
save_replay_buffer: true
critic_layer_norm: true
