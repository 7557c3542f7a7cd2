"""Differential inverse kinematics (damped least squares), pure numpy.

``dq = J^T (J J^T + lambda^2 I)^-1 dx`` maps a small 6-D pose change ``dx`` (task frame,
[m, rad]) to joint changes [rad] with the Jacobian ``J`` (6 x n) of the same point and frame.
The damping ``lambda`` keeps ``dq`` bounded near singularities.
"""

from __future__ import annotations

import numpy as np


def dls_matrix(jac: np.ndarray, damping: float = 1e-3) -> np.ndarray:
    """The (n x 6) map ``J^T (J J^T + damping^2 I)^-1``."""
    if damping < 0:
        raise ValueError(f"damping must be >= 0, got {damping}")
    jjt = jac @ jac.T
    jjt[np.diag_indices_from(jjt)] += damping * damping
    return np.linalg.solve(jjt, jac).T


def dls_step(jac: np.ndarray, dx: np.ndarray, damping: float = 1e-3) -> np.ndarray:
    """Joint change [rad] (n,) for the task-space change ``dx`` (6,)."""
    return dls_matrix(jac, damping) @ dx
