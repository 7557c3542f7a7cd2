"""The residual policy's action: 24 numbers in [-1, 1] mapped to the paper's ``A_t``.

    A_t = [X_a, Kp^X, Kp^F, Sigma]      (6 + 6 + 6 + 6 = 24)

* ``X_a`` (``a[0:6]``): the residual twist ``u_rl`` [m/s, rad/s] added to the hybrid command,
  ``u = u_nom + u_rl``; symmetric ranges ``+-twist_lin`` (first three axes) and
  ``+-twist_rot`` (last three).
* ``Kp^X`` (``a[6:12]``): motion stiffness per task axis [1/s] in ``[kp_x_lo, kp_x_hi]``.
* ``Kp^F`` (``a[12:18]``): force gain per axis, ``[kp_f_lin_lo, kp_f_lin_hi]`` m/(N s) for the
  forces and ``[kp_f_rot_lo, kp_f_rot_hi]`` rad/(N m s) for the torques.
* ``Sigma`` (``a[18:24]``): selection per axis in ``[sigma_lo, sigma_hi]`` (1 = force control).

Every map is affine: ``value = lo + (a + 1) / 2 * (hi - lo)`` (the twist: ``a * limit``), so
``a = 0`` is the middle of each range. :func:`unmap` is the exact inverse on the ranges.

Non-finite actions. :func:`map_action` returns ``None`` for an action holding NaN or Inf (a
diverged policy); the caller must then run the nominal controller alone for that decision
(:func:`blend_with_nominal` accepts ``None`` and does exactly that). Finite actions are clipped
to [-1, 1] before mapping, so a slightly out-of-range action saturates at the range ends.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np

from bt_assembly.config import Param, check_params
from bt_assembly.errors import ConfigError, PolicyError

ACTION_DIM = 24
"""Length of the policy action ``A_t``."""

# Limits the hybrid controller accepts (bt_assembly.control.hybrid.HybridGains).
_KP_X_MAX = 500.0
_KP_F_MAX = 1.0

ACTION_RANGE_PARAMS: tuple[Param, ...] = (
    Param("twist_lin", "float", 0.01, "residual translational speed limit [m/s]", lo=1e-9,
          hi=1.0),
    Param("twist_rot", "float", 0.05, "residual rotational speed limit [rad/s]", lo=1e-9,
          hi=5.0),
    Param("kp_x", "range", (5.0, 60.0), "Kp^X range [1/s]", lo=0.0, hi=_KP_X_MAX),
    Param("kp_f_lin", "range", (0.0005, 0.004), "Kp^F range, force axes [m/(N s)]", lo=0.0,
          hi=_KP_F_MAX),
    Param("kp_f_rot", "range", (0.005, 0.05), "Kp^F range, torque axes [rad/(N m s)]", lo=0.0,
          hi=_KP_F_MAX),
    Param("sigma", "range", (0.0, 1.0), "selection range", lo=0.0, hi=1.0),
)
"""The YAML form of :class:`ActionRanges` (``kp_x: [5, 60]`` etc.), for env configs, and the
one declaration of its defaults and bounds."""
_DECL = {p.name: p for p in ACTION_RANGE_PARAMS}
_PAIRS = ("kp_x", "kp_f_lin", "kp_f_rot", "sigma")


@dataclass(frozen=True)
class ActionRanges:
    """Physical ranges of the 24 action components (see the module docstring).

    Args:
        twist_lin: residual translational speed limit [m/s] (``X_a`` axes x, y, z).
        twist_rot: residual rotational speed limit [rad/s] (``X_a`` axes rx, ry, rz).
        kp_x_lo, kp_x_hi: ``Kp^X`` range [1/s].
        kp_f_lin_lo, kp_f_lin_hi: ``Kp^F`` range of the force axes [m/(N s)].
        kp_f_rot_lo, kp_f_rot_hi: ``Kp^F`` range of the torque axes [rad/(N m s)].
        sigma_lo, sigma_hi: selection range.

    Each ``lo`` must be <= its ``hi``; ``lo == hi`` fixes that component (the policy's value
    for it is ignored). Defaults and bounds are those of :data:`ACTION_RANGE_PARAMS`.
    """

    twist_lin: float = _DECL["twist_lin"].default
    twist_rot: float = _DECL["twist_rot"].default
    kp_x_lo: float = _DECL["kp_x"].default[0]
    kp_x_hi: float = _DECL["kp_x"].default[1]
    kp_f_lin_lo: float = _DECL["kp_f_lin"].default[0]
    kp_f_lin_hi: float = _DECL["kp_f_lin"].default[1]
    kp_f_rot_lo: float = _DECL["kp_f_rot"].default[0]
    kp_f_rot_hi: float = _DECL["kp_f_rot"].default[1]
    sigma_lo: float = _DECL["sigma"].default[0]
    sigma_hi: float = _DECL["sigma"].default[1]

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{v!r} is not a finite number", field=f.name)
            object.__setattr__(self, f.name, float(v))
        for name in ("twist_lin", "twist_rot"):
            p, v = _DECL[name], getattr(self, name)
            if not p.lo <= v <= p.hi:  # type: ignore[operator]  # both bounds declared
                raise ConfigError(f"{v!r} is out of range {p.range_text()}", field=name)
        for stem in _PAIRS:
            p = _DECL[stem]
            lo, hi = getattr(self, f"{stem}_lo"), getattr(self, f"{stem}_hi")
            if lo < p.lo or hi > p.hi:  # type: ignore[operator]  # both bounds declared
                raise ConfigError(f"range [{lo:g}, {hi:g}] is outside {p.range_text()}",
                                  field=stem)
            if lo > hi:
                raise ConfigError(f"range [{lo:g}, {hi:g}] has lo > hi", field=stem)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, each (24,): the physical value at ``a = -1`` and at ``a = +1``."""
        tw = np.array([self.twist_lin] * 3 + [self.twist_rot] * 3)
        lo = np.concatenate([-tw, np.full(6, self.kp_x_lo),
                             [self.kp_f_lin_lo] * 3, [self.kp_f_rot_lo] * 3,
                             np.full(6, self.sigma_lo)])
        hi = np.concatenate([tw, np.full(6, self.kp_x_hi),
                             [self.kp_f_lin_hi] * 3, [self.kp_f_rot_hi] * 3,
                             np.full(6, self.sigma_hi)])
        return lo, hi


def ranges_from_mapping(values: Mapping[str, Any] | None, *, where: str = "action_ranges",
                        file: str | None = None) -> ActionRanges:
    """:class:`ActionRanges` from a YAML mapping validated by :data:`ACTION_RANGE_PARAMS`."""
    v = check_params(values, ACTION_RANGE_PARAMS, where=where, file=file)
    pairs = {f"{stem}_{end}": v[stem][i] for stem in _PAIRS for i, end in enumerate(("lo", "hi"))}
    return ActionRanges(twist_lin=v["twist_lin"], twist_rot=v["twist_rot"], **pairs)


@dataclass(frozen=True)
class ResidualCommand:
    """One decision of the residual policy in physical units, each a read-only (6,) array.

    ``residual_twist`` [m/s, rad/s] is ``u_rl``; ``kp_x`` [1/s], ``kp_f`` and ``sigma`` are the
    gains and selection the controller runs with until the next decision.
    """

    residual_twist: np.ndarray
    kp_x: np.ndarray
    kp_f: np.ndarray
    sigma: np.ndarray


def _as_action(a: np.ndarray) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape != (ACTION_DIM,):
        raise PolicyError(f"action must have shape ({ACTION_DIM},), got {arr.shape}")
    return arr


def map_action(a: np.ndarray, ranges: ActionRanges | None = None) -> ResidualCommand | None:
    """Maps a (24,) action in [-1, 1] to a :class:`ResidualCommand`.

    Returns ``None`` if any component is NaN or Inf: the caller then falls back to the
    nominal controller for this decision. Finite values are clipped to [-1, 1]. Raises
    :class:`PolicyError` if ``a`` does not have shape (24,).
    """
    arr = _as_action(a)
    if not np.all(np.isfinite(arr)):
        return None
    r = ranges if ranges is not None else ActionRanges()
    lo, hi = r.bounds()
    phys = lo + (np.clip(arr, -1.0, 1.0) + 1.0) * 0.5 * (hi - lo)
    parts = [phys[i:i + 6].copy() for i in range(0, ACTION_DIM, 6)]
    for p in parts:
        p.setflags(write=False)
    return ResidualCommand(residual_twist=parts[0], kp_x=parts[1], kp_f=parts[2],
                           sigma=parts[3])


def unmap(cmd: ResidualCommand, ranges: ActionRanges | None = None) -> np.ndarray:
    """The (24,) action in [-1, 1] that :func:`map_action` maps to ``cmd``.

    Values outside the ranges are clipped to [-1, 1]; a component whose range has
    ``lo == hi`` maps to 0.
    """
    r = ranges if ranges is not None else ActionRanges()
    lo, hi = r.bounds()
    phys = np.concatenate([np.asarray(cmd.residual_twist, float), np.asarray(cmd.kp_x, float),
                           np.asarray(cmd.kp_f, float), np.asarray(cmd.sigma, float)])
    if phys.shape != (ACTION_DIM,):
        raise PolicyError(f"command must hold 4 vectors of 6 values, got {phys.shape[0]} values")
    width = hi - lo
    a = np.zeros(ACTION_DIM)
    ok = width > 0.0
    a[ok] = 2.0 * (phys[ok] - lo[ok]) / width[ok] - 1.0
    return np.clip(a, -1.0, 1.0)


class StepGains(NamedTuple):
    """What the controller runs with for one policy period: gains, selection, residual."""

    kp_x: np.ndarray
    kp_f: np.ndarray
    sigma: np.ndarray
    residual_twist: np.ndarray


BLEND_MODES = ("replace", "twist_only")


def blend_with_nominal(nominal_kp_x: np.ndarray, nominal_kp_f: np.ndarray,
                       nominal_sigma: np.ndarray, cmd: ResidualCommand | None,
                       mode: str = "replace") -> StepGains:
    """Combines the skill's nominal gains with the policy's decision.

    Modes:

    * ``"replace"`` (the paper): ``A_t`` *sets* the gains and the selection, so the policy's
      ``kp_x``, ``kp_f`` and ``sigma`` replace the nominal ones; its twist is the residual.
    * ``"twist_only"``: the nominal gains are kept and only the residual twist is used (an
      ablation: a residual on the motion alone).

    ``cmd = None`` (a non-finite action, see :func:`map_action`) gives the nominal gains and a
    zero residual in either mode. Returns copies (6,) each.
    """
    if mode not in BLEND_MODES:
        raise ConfigError(f"{mode!r} is not one of {', '.join(repr(m) for m in BLEND_MODES)}",
                          field="blend mode")
    nominal = []
    for name, value in (("nominal_kp_x", nominal_kp_x), ("nominal_kp_f", nominal_kp_f),
                        ("nominal_sigma", nominal_sigma)):
        v = np.array(value, dtype=float).reshape(-1)
        if v.shape == (1,):
            v = np.full(6, v[0])
        if v.shape != (6,):
            raise ConfigError(f"expected 6 values (or one), got {v.shape[0]}", field=name)
        nominal.append(v)
    if cmd is None:
        return StepGains(nominal[0], nominal[1], nominal[2], np.zeros(6))
    twist = np.array(cmd.residual_twist, dtype=float)
    if mode == "twist_only":
        return StepGains(nominal[0], nominal[1], nominal[2], twist)
    return StepGains(np.array(cmd.kp_x, dtype=float), np.array(cmd.kp_f, dtype=float),
                     np.array(cmd.sigma, dtype=float), twist)
