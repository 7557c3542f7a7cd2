# One residual model per skill (use with trees/per_skill/assembly.yaml): Align's leaves
# (`residual: skill`, key `align`) use align.npz (Align-v0, CrossQ 40k env steps, best at
# 35k), Insert's use insert.npz (Insert-v0, CrossQ 12k env steps, best at 6k).
align: align.npz
insert: insert.npz
