# The assembly: Align then Insert. Interrupted during Insert, a re-tick finds Align's
# post-condition (aligned) true and goes straight on with Insert.
include: [align.yaml, insert.yaml]
root:
  type: Sequence
  name: Assembly
  params: {memory: true}
  children:
    - {skill: Align}
    - {skill: Insert}
