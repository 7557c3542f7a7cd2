# The same skills, reused differently: on a jam during Insert (no depth progress), back off
# and re-align at most `max_attempts` times.
include: [align.yaml, insert.yaml]
skills:
  InsertOrRecover:
    pre: [{ref: aligned}]
    post: [{ref: inserted}]
    invariants: [{ref: healthy}, {ref: grasped}, {ref: grip_holds}, {ref: force_ok}, {ref: on_time}]
    action:
      type: RecoverAndRetry
      name: PushWithRecovery
      params: {max_attempts: 3}
      children:
        - type: Sequence
          name: GuardedPush
          params: {memory: false}
          children:
            - {ref: progressing}
            - {type: Push, name: PushAlongBore, params: {blend_rate: 0.6, timeout_s: 12.0}}
        - type: Sequence
          name: BackOffAndReengage
          params: {memory: true}
          children:
            - {type: Retract, name: BackOff, params: {lift_m: 0.004}}
            - {type: Engage, name: Reengage, params: {engage_depth_m: 0.004}}
root:
  type: Sequence
  name: AssemblyWithRecovery
  params: {memory: true}
  children:
    - {skill: Align}
    - {skill: InsertOrRecover}
