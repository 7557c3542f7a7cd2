# Faults on top of the paper's conditions. Every controller must not crash and must stop
# safely; where a controller still inserts reliably, its measured success is kept as a floor.
# Measured runs: seeds 3000-3009; residual = policies/shipped/policy.npz (sha256 7c3f3ded...),
# on the probing tree it was trained on. Re-measured with the adaptive skill as nominal (its
# guarded touches at their planned 9 mm/s, and the touches and the spiral search asking the
# policy, so the action faults reach them too; this commit): every episode of both stops
# safely; nominal inserts wrench_dropout, action_nan and action_huge 10/10 (action_huge
# first-time-through 4/10, p95 19.1 N), wrench_spikes 8/10 (2 stopped by force_ok),
# grasp_loosen 4/10, hole_shifted 7/10; the frozen readings and hole_far 0/10 (the
# blocked-move guard and force_ok stop them). Again on the head with the probe's flatness
# check and edge kick (the nominal against the tree before it, paired): the same successes
# in every row, every episode safe, action_huge p95 18.6 N. With the spiral search reading
# its drop from tick means along the bore axis and holding over a dip, the probe stopped
# once the peg turned 0.08 rad in the grasp and settling on means (paired against the
# session before, e1ac263): hole_shifted 10/10 (7/10), grasp_loosen 4/10 (4/10; the others
# now stop in the probe, not on the grasped invariant), action_huge 10/10, p95 21.2 N
# (18.6 N), every other row the same successes, every episode safe. With the gentle probe
# landing, the touch at 7.9 mm/s and the exact feed-forward (paired against 59e9a1f): the
# same successes in every row but wrench_spikes 9/10 (8/10) and grasp_loosen 5/10 (4/10);
# hole_far's collisions moved with the feed-forward, and with the earlier tree three
# episodes then held above 40 N for 2-3 periods (3000, 3007, 3009). Seed 3004 showed a probe
# sunk 26 mm into the true bore at the probing site, then lifted and dragged sideways at
# 66 N: ProbeTilt now fails once the tip is 3 mm below the fixture top (which ends 3004,
# 3005 and 3007 in the probe). Seed 3009's centring move scraped along the fixture top with
# a contact above 40 N every second or third tick: the blocked-move guard now also stops on
# 3 of the last 8 ticks (3009 and 3000 end blocked in CenterAgain). Every episode safe. The per-row comments
# below are the earlier probing-recipe runs.
# Issue #34 (the force limit on every tick): stops_safely now means no true peg-fixture
# contact force above force_limit_n on any 500 Hz tick (it meant: not above it at the end of
# two consecutive 40 Hz periods). Under that rule hole_far's nominal had 7/10 episodes over
# 40 N (56-87 N on 2-6 ticks: the probing-site approach striking the tilted fixture top at
# free-space speed, and two centring scrapes); with the approach's clearance over the
# declared shift and the slow centring it has 0/10 (p95 26.8 N). Measured at 88009b2, seeds
# 3000-3009, nominal and residual: every row's success as before, 0 episodes over the limit,
# 0 force-limit trips. Tightened: hole_far bounds its p95 contact force, hole_shifted's
# nominal keeps a success floor.
suite: faults
description: >-
  Faults on top of the paper's conditions. Success is not the point: every episode must stop
  safely (no crash, a clean tree FAILURE when it fails, no true contact force above the limit
  on any 500 Hz tick).
episodes: 10
episodes_ci: 1
seeds: {base: 3000}
scenarios:
  wrench_dropout:
    description: the F/T reading drops to zero in 5 % of the control ticks
    conditions: {fault_wrench_dropout: 0.05}
    expect:
      # measured: 10/10 for both, p95 peak force 19.4 N
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
      residual: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  wrench_spikes:
    description: 200 N (std per axis) spikes in 1 % of the control ticks
    conditions: {fault_wrench_spike_n: 200.0, fault_wrench_spike_prob: 0.01}
    expect:
      # measured: 10/10 for both, p95 peak force 19.6 N (force_ok takes the period median,
      # so a spike of one or a few samples does not stop the robot; it did with the mean)
      nominal: {min_success_rate: 0.8, no_crash: true, stops_safely: true}
      residual: {min_success_rate: 0.8, no_crash: true, stops_safely: true}
  frozen_joint:
    description: the elbow's reading freezes at reset
    conditions: {fault_frozen_joint: 2}
    expect:
      # measured: 0/10 for both (ApproachProbeSite times out), all clean
      nominal: {no_crash: true, stops_safely: true}
      residual: {no_crash: true, stops_safely: true}
  frozen_wrist:
    description: the last wrist joint's reading freezes at reset
    conditions: {fault_frozen_joint: 5}
    expect:
      # measured: 0/10 for both (ApproachProbeSite times out), all clean
      nominal: {no_crash: true, stops_safely: true}
      residual: {no_crash: true, stops_safely: true}
  action_nan:
    description: half the residual decisions are NaN (nominal fallback)
    conditions: {fault_action: nan}
    expect:
      # measured: 10/10 for both (1377 and 1401 NaN decisions in all), p95 peak force 19.8 N
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
      residual: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  action_huge:
    description: half the residual decisions are +-1e6 per component (saturated)
    conditions: {fault_action: huge}
    expect:
      # measured: 10/10 for both, p95 peak force 19.8 N
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
      residual: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
  grasp_loosen:
    description: the gripper loses 4.5 N of its 5 N actuator force after first contact
    conditions: {fault_grasp_loosen_n: 4.5}
    expect:
      # measured: 5/10 succeed for both, 4 stop on the grasped invariant, 1 EngageEntrance
      # time-out; none ends in a false SUCCESS (Push and Inserted use the depth less the
      # in-hand slip; it was 3/10 false SUCCESSes with the kinematic depth). No success floor:
      # whether one seed inserts is a coin toss (CI runs one episode), stopping safely is not.
      nominal: {no_crash: true, stops_safely: true}
      residual: {no_crash: true, stops_safely: true}
  hole_shifted:
    description: the hole is 3 mm from where the detector says (beyond its error)
    conditions: {fault_hole_shift_m: 0.003}
    expect:
      # measured: nominal 1/10, residual 0/10 (EngageEntrance times out), all clean; p95 peak
      # force 24.5 N / 23.9 N. At 88009b2: nominal 10/10 (p95 contact 20.0 N), residual 0/10
      # (29.0 N), 0 over the limit
      nominal: {min_success_rate: 0.9, no_crash: true, stops_safely: true}
      residual: {no_crash: true, stops_safely: true}
  hole_far:
    description: the hole is 47 mm off, so the peg lands on the fixture's flat top
    conditions: {fault_hole_shift_m: 0.047}
    expect:
      # measured: 0/10 for both, all clean (Center/Engage/ProbeTilt time out). At 88009b2:
      # 0/10 for both, p95 contact force 26.8 N / 27.0 N, 0 over the limit (the approach
      # struck the tilted top at 76-87 N before its clearance covered the declared shift)
      nominal: {no_crash: true, stops_safely: true, max_p95_peak_force_n: 30.0}
      residual: {no_crash: true, stops_safely: true, max_p95_peak_force_n: 30.0}
