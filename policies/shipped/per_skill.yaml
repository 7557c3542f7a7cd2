# One residual model per skill (use with trees/per_skill/assembly.yaml). Only Insert has a
# trained model so far; Align's leaves (`residual: skill`, key `align`) find none here and run
# the nominal controller.
insert: insert.npz
