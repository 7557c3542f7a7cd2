"""The paper's reward, as pure functions.

    r_sparse = 500 * 1(insert) + 50 * 1(align) - 80 * 1(collision)
    r_dense  = w^T [ ||X_e||_2, ||Xdot||_2, ||F_e||_2 ],   w = [-5, -0.001, -0.005]
    r        = r_sparse + r_dense

``X_e`` (6,) is the pose error [m, rad], ``Xdot`` (6,) the twist [m/s, rad/s] and ``F_e`` (6,)
the wrench error [N, N m], all in the task frame (see :mod:`bt_assembly.control.hybrid`). The
norms are the plain L2 norms of the 6-vectors, mixing units exactly as the paper writes them.

Collision, as the environments define it (:func:`is_collision`): in one policy period either

* a contact between any robot or gripper geom (the finger pads included) and the hole
  fixture or the table (:meth:`bt_assembly.sim.cell.Cell.robot_env_contact`; the peg touching
  the fixture is the task, not a collision), or
* a measured contact wrench whose force norm exceeds the force limit (a parameter of the
  scenario, ``force_limit_n``); a non-finite force reading counts as a collision.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

INSERT_BONUS = 500.0
ALIGN_BONUS = 50.0
COLLISION_PENALTY = 80.0
DENSE_WEIGHTS = (-5.0, -0.001, -0.005)
"""``w`` for ``[||X_e||, ||Xdot||, ||F_e||]``."""


def sparse_reward(inserted: bool, aligned: bool, collision: bool) -> float:
    """``500 * 1(inserted) + 50 * 1(aligned) - 80 * 1(collision)``."""
    return (INSERT_BONUS * bool(inserted) + ALIGN_BONUS * bool(aligned)
            - COLLISION_PENALTY * bool(collision))


def _norm6(name: str, v: Sequence[float] | np.ndarray) -> float:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (6,):
        raise ValueError(f"{name} must have shape (6,), got {arr.shape}")
    return float(np.sqrt(arr @ arr))


def dense_reward(x_err: np.ndarray, xdot: np.ndarray, f_err: np.ndarray,
                 w: Sequence[float] = DENSE_WEIGHTS) -> float:
    """``w[0] ||x_err|| + w[1] ||xdot|| + w[2] ||f_err||`` (L2 norms of the 6-vectors)."""
    if len(w) != 3:
        raise ValueError(f"w must hold 3 weights, got {len(w)}")
    return (float(w[0]) * _norm6("x_err", x_err) + float(w[1]) * _norm6("xdot", xdot)
            + float(w[2]) * _norm6("f_err", f_err))


def reward(inserted: bool, aligned: bool, collision: bool, x_err: np.ndarray,
           xdot: np.ndarray, f_err: np.ndarray, w: Sequence[float] = DENSE_WEIGHTS) -> float:
    """``sparse_reward(...) + dense_reward(...)``: the paper's per-step reward."""
    return sparse_reward(inserted, aligned, collision) + dense_reward(x_err, xdot, f_err, w)


def is_collision(robot_fixture_contact: bool, force_norm: float, force_limit: float) -> bool:
    """The environments' collision flag (module docstring).

    Args:
        robot_fixture_contact: a robot or gripper geom touched the fixture or the table.
        force_norm: norm of the measured contact force [N].
        force_limit: the force limit [N], > 0.
    """
    if not force_limit > 0.0:
        raise ValueError(f"force_limit must be > 0, got {force_limit!r}")
    f = float(force_norm)
    return bool(robot_fixture_contact) or not math.isfinite(f) or f > force_limit
