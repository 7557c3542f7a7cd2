"""Observation scaling of ``S_t = [X_e, Xdot, F_e]`` (18,) for the residual policy, and the
run's history of samples (:class:`ObservationHistory`).

Each block is divided by a typical magnitude so the network sees values of order 1 and then
clipped to [-5, 5]: pose error by 5 mm / 0.05 rad, twist by 20 mm/s / 0.2 rad/s, wrench error
by 20 N / 1 N m.
"""

from __future__ import annotations

from collections import deque

import numpy as np

CLIP = 5.0
"""Scaled observations are clipped to ``[-CLIP, CLIP]`` (the policy's observation space)."""

SCALE = np.array([0.005] * 3 + [0.05] * 3 + [0.02] * 3 + [0.2] * 3 + [20.0] * 3 + [1.0] * 3)


def scale_sample(sample: np.ndarray) -> np.ndarray:
    """One sample ``S_t`` (18,) divided by :data:`SCALE` and clipped to ``[-CLIP, CLIP]``."""
    return np.clip(sample / SCALE, -CLIP, CLIP)


class ObservationHistory:
    """The last ``length`` unscaled samples ``S_t`` (18,) of a run, oldest first; starts (and
    :meth:`reset` restarts) as ``length`` zero samples. One sample is pushed per action
    leaf's policy period; :meth:`stacked` is the residual policy's observation."""

    def __init__(self, length: int) -> None:
        self.length = length
        self.samples: deque[np.ndarray] = deque(maxlen=length)
        self.reset()

    def __len__(self) -> int:
        return len(self.samples)

    def reset(self) -> None:
        """Fills the history with ``length`` zero samples."""
        self.samples.clear()
        for _ in range(self.length):
            self.samples.append(np.zeros(18))

    def push(self, x_err: np.ndarray, twist: np.ndarray, f_err: np.ndarray) -> None:
        """Appends one sample ``S_t = [X_e, Xdot_e, F_e]`` (18,): pose error ``x_err`` (6,)
        [m, rad], twist error ``-twist`` (the goal twist is zero) [m/s, rad/s] and wrench
        error ``f_err`` (6,) [N, N m], task frame."""
        self.samples.append(np.concatenate([x_err, -twist, f_err]))

    def last(self) -> np.ndarray:
        """The newest sample (18,), unscaled (the array itself)."""
        return self.samples[-1]

    def stacked(self) -> np.ndarray:
        """The samples, oldest first, each scaled (:func:`scale_sample`), flattened to
        ``(18 * length,)`` float32."""
        return np.concatenate([scale_sample(s) for s in self.samples]).astype(np.float32)
