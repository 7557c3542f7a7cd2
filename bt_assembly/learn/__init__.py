"""Learning: the residual policy's action map, the paper's reward, training, compact policies.

Modules (import them directly; this package imports nothing heavy on its own):

``action_map``    24 numbers in [-1, 1] -> ``A_t = [X_a, Kp^X, Kp^F, Sigma]`` and back.
``rewards``       the paper's sparse + dense reward and the collision definition.
``artefact``      the compact actor-only ``.npz`` and its numpy forward pass.
``train``         ``train()``: one training run into an output folder, from its parts:
``train_config``  :class:`~bt_assembly.learn.train_config.TrainConfig`, the hyperparameters.
``train_envs``    the training env (checked spaces) and ``n_envs`` worker processes.
``evaluation``    deterministic seeded evaluations, in process or asynchronous.
``callbacks``     the evaluation, checkpoint and stop callbacks (on SB3's), and the signal stop.
``checkpoints``   the checkpoint store and resuming from it.
``warm_start``    starting the actor from a compact policy (``--init``).
``curves``        the evaluation log and the learning curves.
``presets``       the named YAML presets in ``policies/`` (``paper``, ``fast``).
"""
