"""Observation scaling of ``S_t = [X_e, Xdot, F_e]`` (18,) for the residual policy.

Each block is divided by a typical magnitude so the network sees values of order 1 and then
clipped to [-5, 5]: pose error by 5 mm / 0.05 rad, twist by 20 mm/s / 0.2 rad/s, wrench error
by 20 N / 1 N m.
"""

from __future__ import annotations

import numpy as np

CLIP = 5.0
"""Scaled observations are clipped to ``[-CLIP, CLIP]`` (the policy's observation space)."""

SCALE = np.array([0.005] * 3 + [0.05] * 3 + [0.02] * 3 + [0.2] * 3 + [20.0] * 3 + [1.0] * 3)


def scale_sample(sample: np.ndarray) -> np.ndarray:
    """One sample ``S_t`` (18,) divided by :data:`SCALE` and clipped to ``[-CLIP, CLIP]``."""
    return np.clip(sample / SCALE, -CLIP, CLIP)
