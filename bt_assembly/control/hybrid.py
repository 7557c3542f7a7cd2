"""The paper's hybrid force-motion law, as pure numpy functions (no MuJoCo).

    u_nom = (I - S)(Kp^X X_e + Kd^X Xdot_e) + S(Kp^F F_e + Ki^F int F_e)

with ``Kd^X = 2 sqrt(Kp^X)`` and ``Ki^F = 0.01 Kp^F`` derived, never set (:class:`HybridGains`).

Conventions (all 6-vectors ``[x, y, z, rx, ry, rz]`` in the **task frame**, the detected hole
frame: origin at the bore entrance, z out of the bore):

* ``X_e`` = goal minus current pose: position [m], then the rotation vector of
  ``R_goal R_current^T`` [rad].
* ``Xdot_e`` = goal minus current twist; the goal twist is zero, so ``Xdot_e = -twist`` [m/s,
  rad/s].
* ``F_e`` = desired minus measured wrench *applied by the tool on the environment* [N, N m],
  torques about the nominal peg tip. Pressing down with 10 N is ``F_z = -10``.
* ``u`` is a Cartesian **twist command** [m/s, rad/s]: the robot is position-controlled, so the
  loop integrates ``u`` over each 2 ms period into the pose reference that differential IK turns
  into joint targets. ``Kp^X`` is in 1/s; ``Kp^F`` in m/(N s) for forces, rad/(N m s) for
  torques. ``Kd^X`` is used numerically as the paper fixes it.

Limits. The integral is anti-windup clamped to ``|int F_e| <= int_limit`` per axis and only
integrates where ``S > 0`` (weighted by ``S``). The command is saturated by magnitude, keeping
its direction: the linear part is scaled down to a norm of at most ``v_max``, the angular part
to at most ``w_max`` (:func:`saturate`). Clipping each axis instead would bend a long motion
towards the diagonal: a move 40 mm across and 13 mm down finishes the descent first and then
slides across at the final height, which over a tilted fixture scrapes the peg along its top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bt_assembly.config import Param, declared
from bt_assembly.errors import ConfigError

GAIN_PARAMS: tuple[Param, ...] = (
    Param("kp_x", "vec", (20.0,) * 6, "motion stiffness [1/s]", lo=0.0, hi=500.0, size=6),
    Param("kp_f", "vec", (0.0,) * 6, "force gain [m/(N s)], [rad/(N m s)]", lo=0.0, hi=10.0,
          size=6),
    Param("sigma", "vec", (0.0,) * 6, "selection: 1 force, 0 motion", lo=0.0, hi=1.0, size=6),
    Param("f_des", "vec", (0.0,) * 6, "desired wrench applied by the tool [N, N m]",
          lo=-100.0, hi=100.0, size=6),
)
"""The fields of :class:`HybridGains` with their bounds: one gain set of a controller YAML
(:mod:`bt_assembly.control.gains`), and the bounds the class itself enforces."""
_BOUNDS: dict[str, tuple[float, float]] = {p.name: (p.lo, p.hi)  # type: ignore[misc]
                                           for p in GAIN_PARAMS}


def _vec6(name: str, value: object, lo: float, hi: float) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ConfigError(f"expected 6 values, got shape {arr.shape}", field=name)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"non-finite value in {arr.tolist()}", field=name)
    bad = (arr < lo) | (arr > hi)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ConfigError(f"element {i} = {arr[i]:g} is out of range [{lo:g}, {hi:g}]",
                          field=name)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class HybridGains:
    """Gains and selection of one skill. ``kd_x`` and ``ki_f`` are derived properties.

    Args:
        kp_x: motion stiffness per task axis [1/s].
        kp_f: force gain per task axis [m/(N s)] or [rad/(N m s)].
        sigma: selection per axis: 1 = force control, 0 = motion control.
        f_des: desired wrench applied by the tool [N, N m].

    Each is 6 values or one for all axes, within the bounds of :data:`GAIN_PARAMS`.
    """

    kp_x: np.ndarray
    kp_f: np.ndarray
    sigma: np.ndarray
    f_des: np.ndarray

    def __init__(self, kp_x: object, kp_f: object, sigma: object, f_des: object = 0.0):
        for name, value in (("kp_x", kp_x), ("kp_f", kp_f), ("sigma", sigma), ("f_des", f_des)):
            object.__setattr__(self, name, _vec6(name, value, *_BOUNDS[name]))

    @property
    def kd_x(self) -> np.ndarray:
        """``Kd^X = 2 sqrt(Kp^X)`` (the paper's critical-damping rule)."""
        return 2.0 * np.sqrt(self.kp_x)

    @property
    def ki_f(self) -> np.ndarray:
        """``Ki^F = 0.01 Kp^F``."""
        return 0.01 * self.kp_f


@dataclass(frozen=True)
class CommandLimits:
    """Saturation of the twist command and of the force integral.

    Args:
        v_max: translational speed limit (norm of the linear twist) [m/s], in (0, 1].
        w_max: rotational speed limit (norm of the angular twist) [rad/s], in (0, 5].
        int_limit: clamp of each component of the force-error integral [N s], > 0.
        max_pose_lead: how far the pose reference may lead the measured pose [m]; this bounds
            the servo force in contact (force-limited motion), in (0, 0.1] (planned
            free-space moves need ``servo lag x speed``, e.g. 50 mm at 0.25 m/s).
        max_rot_lead: the same for orientation [rad], in (0, 0.5].
    """

    # Each field with its default and the bounds of the controller YAML's ``limits:``
    # (:data:`bt_assembly.control.gains.LIMIT_PARAMS`); __post_init__ holds the looser bounds
    # the loop runs with (planned moves lead by more than a file may set for contact).
    v_max: float = declared("float", 0.05, "translational speed limit [m/s]", lo=1e-6, hi=1.0)
    w_max: float = declared("float", 0.5, "rotational speed limit [rad/s]", lo=1e-6, hi=5.0)
    int_limit: float = declared("float", 20.0, "force integral clamp [N s]", lo=1e-6, hi=1e4)
    max_pose_lead: float = declared("float", 0.002, "pose reference lead limit [m]", lo=1e-6,
                                    hi=0.05)
    max_rot_lead: float = declared("float", 0.02, "orientation reference lead limit [rad]",
                                   lo=1e-6, hi=0.5)

    def __post_init__(self) -> None:
        for name, lo, hi in (("v_max", 0.0, 1.0), ("w_max", 0.0, 5.0),
                             ("int_limit", 0.0, 1e4), ("max_pose_lead", 0.0, 0.1),
                             ("max_rot_lead", 0.0, 0.5)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo < v <= hi):
                raise ConfigError(f"{v!r} is out of range ({lo:g}, {hi:g}]", field=name)


def hybrid_command(x_err: np.ndarray, xdot_err: np.ndarray, f_err: np.ndarray,
                   f_int: np.ndarray, kp_x: np.ndarray, kp_f: np.ndarray,
                   sigma: np.ndarray) -> np.ndarray:
    """``u_nom`` (6,) from the errors (6,) and per-axis gains (6,); see the module docstring.

    ``Kd^X`` and ``Ki^F`` are derived here from ``kp_x`` and ``kp_f``.
    """
    motion = kp_x * x_err + 2.0 * np.sqrt(kp_x) * xdot_err
    force = kp_f * f_err + 0.01 * kp_f * f_int
    return (1.0 - sigma) * motion + sigma * force


def integrate_force_error(f_int: np.ndarray, f_err: np.ndarray, sigma: np.ndarray, dt: float,
                          limit: float) -> np.ndarray:
    """Anti-windup integral: adds ``sigma * F_e * dt`` and clamps to ``[-limit, limit]``."""
    return np.clip(f_int + sigma * f_err * dt, -limit, limit)


def saturate(u: np.ndarray, v_max: float, w_max: float) -> np.ndarray:
    """The twist ``u`` (6,) with its linear part scaled down to a norm of at most ``v_max``
    [m/s] and its angular part to at most ``w_max`` [rad/s], directions kept; a new array.
    Non-finite input gives non-finite output (the loop replaces it by a hold first)."""
    out = np.array(u, dtype=float)
    for k, lim in ((0, v_max), (3, w_max)):
        n = math.sqrt(out[k] * out[k] + out[k + 1] * out[k + 1] + out[k + 2] * out[k + 2])
        if n > lim:
            scale = lim / n
            out[k] *= scale
            out[k + 1] *= scale
            out[k + 2] *= scale
    return out


def rotation_error(r_goal: np.ndarray, r_cur: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of ``r_goal @ r_cur.T`` (3x3 matrices, same frame)."""
    r = r_goal @ r_cur.T
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-7:
        return 0.5 * axis
    s = np.sin(angle)
    if s < 1e-6:  # angle near pi: take the axis from the symmetric part
        w, v = np.linalg.eigh((r + r.T) / 2.0)
        return v[:, int(np.argmax(w))] * angle
    return axis * (angle / (2.0 * s))
