"""Learning: the residual policy's action map, the paper's reward, training, compact policies.

Modules (import them directly; this package imports nothing heavy on its own):

``action_map``  24 numbers in [-1, 1] -> ``A_t = [X_a, Kp^X, Kp^F, Sigma]`` and back.
``rewards``     the paper's sparse + dense reward and the collision definition.
``artefact``    the compact actor-only ``.npz`` and its numpy forward pass.
``train``       :class:`~bt_assembly.learn.train.TrainConfig`, ``train()``, the curve plot.
``presets``     the named YAML presets in ``policies/`` (``paper``, ``fast``).
"""
