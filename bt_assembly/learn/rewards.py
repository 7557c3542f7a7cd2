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

Not the paper's, and off unless a training config asks for it: :func:`peak_force_penalty`, a
price on the episode's peak contact force, the quantity the suites compare (``p95 peak
force``). The paper's dense term charges ``0.005`` per N per step, so a residual that trades a
10 N impact for 0.15 s is paid for it (the checkout's
``experiments/crossq_wide_nocenter/README.md``).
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


def check_price(name: str, value: object) -> float:
    """``value`` as a float if it is a finite number >= 0 (a bool is not), else a one-line
    ``ValueError`` naming ``name``: the check of :func:`peak_force_penalty`'s ``weight`` and
    ``free_n`` wherever they are configured (the env, a training config)."""
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or value < 0):
        raise ValueError(f"{name} {value!r} is not a finite number >= 0")
    return float(value)


def peak_force_penalty(peak_before: float, peak_after: float, free_n: float,
                       weight: float) -> float:
    """``-weight * (max(peak_after, free_n) - max(peak_before, free_n))``: the charge for
    raising the episode's peak contact force [N] from ``peak_before`` to ``peak_after`` in one
    step, nothing below ``free_n`` [N]. Summed over an episode it telescopes to
    ``-weight * (max(P, free_n) - max(P_0, free_n))`` with ``P`` the episode's peak and ``P_0``
    the peak when the first decision was asked for: the episode pays once for its peak,
    ``weight`` per N above ``free_n``, however many steps the force stays high.

    Args:
        peak_before: the episode's peak force before the step [N], >= 0.
        peak_after: the episode's peak force after it [N], >= ``peak_before``.
        free_n: the force that costs nothing [N], >= 0.
        weight: reward per N above ``free_n``, >= 0 (0: the paper's reward).

    A non-finite peak (a failed simulation) is charged nothing here: the collision penalty
    already covers a non-finite force reading, and the reward stays finite.
    """
    weight, free_n = check_price("weight", weight), check_price("free_n", free_n)
    if weight == 0.0 or not (math.isfinite(peak_before) and math.isfinite(peak_after)):
        return 0.0
    return -weight * (max(float(peak_after), free_n) - max(float(peak_before), free_n))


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
