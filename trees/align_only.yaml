# Align alone (the Align-v0 environment and per-skill tests).
include: [align.yaml]
root: {skill: Align}
