"""Differential inverse kinematics (damped least squares), pure numpy.

``dq = J^T (J J^T + lambda^2 I)^-1 dx`` maps a small 6-D pose change ``dx`` (task frame,
[m, rad]) to joint changes [rad] with the Jacobian ``J`` (6 x n) of the same point and frame.
The damping ``lambda`` keeps ``dq`` bounded near singularities. For a redundant arm
(n > 6), :func:`posture_step` adds a joint motion inside the Jacobian's null space.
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


def posture_step(jac: np.ndarray, dx: np.ndarray, dq_posture: np.ndarray,
                 damping: float = 1e-3) -> np.ndarray:
    """Joint change [rad] (n,) for the task-space change ``dx`` (6,) plus the joint change
    ``dq_posture`` (n,) projected into the null space of ``jac`` (6 x n):
    ``J^+ dx + (I - J^+ J) dq_posture`` with the damped ``J^+`` of :func:`dls_matrix`, so the
    posture moves the joints without moving the tool (to first order)."""
    pinv = dls_matrix(jac, damping)
    return pinv @ dx + dq_posture - pinv @ (jac @ dq_posture)
