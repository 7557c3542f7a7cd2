# Align alone with its own residual model (`align`), for training it per skill.
include: [align.yaml]
root: {skill: Align}
