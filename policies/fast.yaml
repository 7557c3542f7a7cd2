# A faster, more sample-efficient preset: CrossQ (Bhatt et al., ICLR 2024; sbx.CrossQ).
#
# Why CrossQ: it drops the target networks and puts batch (re)normalisation in the critic and
# actor, which lets it learn at one update per env step (the paper's SAC compute per step)
# with the sample efficiency of high update-to-data methods (REDQ/DroQ need ~20 updates per
# step for the same). On the MuJoCo benchmarks it reaches SAC's returns in several times
# fewer env steps, which matters here because simulation (~13 Hz effective in the paper) is
# the bottleneck, not the updates. Hence half the paper's env steps.
#
# Why these values: lr 1e-3 and policy_delay 3 are CrossQ's published settings (sbx's
# defaults; Adam beta1 = 0.5 is set by sbx's CrossQ policy). Nets [256, 256] for actor and
# critics (net_arch is shared) and batch 256 (CrossQ's) make each update about 5x cheaper
# than the paper preset's (bench/train_speed.py on a 2-core CPU: ~26 vs ~5 updates/s), and
# CrossQ still learns well at that width. A 3e5 buffer holds the whole run. tau is unused
# (no target networks).
algo: crossq
env_id: bt_assembly/Assembly-v0
env_kwargs: {}
total_steps: 125000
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
eval_every: 2500
eval_episodes: 20
eval_seeds_base: 1000000
checkpoint_every: 12500
history_len: 4
log_dir: tb
save_replay_buffer: true
