# The assembly: Align then Insert. Interrupted during Insert, a re-tick finds Align's
# post-condition (aligned) true and goes straight on with Insert. Interrupted during Align,
# Retreat brings the tip back above the entrance (Align's pre-condition) and Align runs again;
# uninterrupted, Retreat's post-condition holds and it never moves.
include: [retreat.yaml, align.yaml, insert.yaml]
root:
  type: Sequence
  name: Assembly
  params: {memory: true}
  children:
    - {skill: Retreat}
    - {skill: Align}
    - {skill: Insert}
