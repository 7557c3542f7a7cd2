# The assembly with one residual model per skill (the paper's future work): the same skills as
# trees/assembly.yaml, whose leaves say `residual: skill` (model `align` for Align's leaves,
# `insert` for Insert's) instead of `residual: shared`.
include: [align.yaml, insert.yaml]
root:
  type: Sequence
  name: Assembly
  params: {memory: true}
  children:
    - {skill: Align}
    - {skill: Insert}
