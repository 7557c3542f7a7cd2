"""From a policy action to what the controller runs: ``A_t = [X_a, Kp^X, Kp^F, Sigma]``.

Three action modes (chosen in the env / policy config, recorded in the artefact's
``meta.action_mode``, so a policy always runs with the authority it was trained with):

* ``relative`` (default): the action adjusts the skill's nominal gains, so the zero action is
  the nominal controller -- what makes a *residual* policy start from the nominal behaviour
  instead of from random gains. ``X_a = a[0:6] * (TWIST_LIN, TWIST_ROT)`` (1 mm/s,
  0.01 rad/s); ``Kp^X = Kp^X_nom * 2**(GAIN_OCTAVES a[6:12])`` and likewise ``Kp^F`` (x0.71 to
  x1.41), then clipped to [0, 500] and [0, 1]; ``Sigma = clip(Sigma_nom + SIGMA_SPAN a[18:24],
  0, 1)`` (+-0.3). The authority is deliberately small: SAC explores with near-uniform actions
  at first, and a residual that can double gains and add 1 cm/s wrecks the episodes it should
  learn from. The ``Kp^F`` clip predates the gain sets with torque gains above 1 (``probe``
  8.0, ``engage`` and ``search`` 2.0 on rz), so in this mode the zero action caps those at 1;
  kept as it is, since the shipped artefacts were trained with it.
* ``relative_wide``: the same law with an authority that can change the outcome
  (:data:`AUTHORITIES`): ``X_a`` up to 10 mm/s and 0.05 rad/s, gains x2^(+-2) (x0.25 to x4),
  ``Sigma_nom + a`` (any selection in [0, 1] from any nominal), the gains clipped only to
  the bounds every gain set obeys (:data:`~bt_assembly.control.hybrid.GAIN_PARAMS`: ``Kp^X``
  500, ``Kp^F`` 10), so the zero action is the nominal command bit for bit in every set.
  The ranges follow the fast skill's own tip speeds in contact (the tip twist at the end of
  each policy period whose mean push exceeds 1 N; median / p90 / p99 over 10 nominal episodes
  of the paper's conditions, seeds 0-9, and, for the spiral, 10 with the detector error of
  ``hard/detector_error_large``): guarded touch 6.1 / 7.6 / 8.5 mm/s and 0.019 / 0.025 /
  0.025 rad/s; engaging 5.1 / 6.8 / 7.5 mm/s and 0.021 / 0.042 / 0.052 rad/s; spiral search
  5.5 / 7.5 / 9.8 mm/s and 0.013 / 0.036 / 0.055 rad/s; pushing 61 / 64 / 64 mm/s (the
  planned blend) and 0.007 / 0.014 / 0.017 rad/s; the tilt probe, which runs nominal, turns
  at 0.15 / 0.26 / 0.28 rad/s. 10 mm/s is above the p99 of touch, engagement and search (it
  can stop, reverse or double them) and a sixth of the push; 0.05 rad/s is about their p99
  rotation, twice the touch's and three times the push's p90. Safety stays where it is for
  every mode: the tree's invariants, the force limit and the controller's twist and lead
  limits, never the policy.
* ``absolute``: the paper's literal reading; the action *sets* gains and selection inside the
  fixed ranges of :class:`bt_assembly.learn.action_map.ActionRanges` (a = 0 is mid-range).

Either way a non-finite action gives ``None`` (the leaf falls back to the nominal command).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bt_assembly.control.hybrid import GAIN_PARAMS, HybridGains
from bt_assembly.learn.action_map import ActionRanges, map_action


@dataclass(frozen=True)
class Authority:
    """How far a relative action moves the nominal command (see the module docstring)."""

    twist_lin: float
    """``X_a`` linear at ``|a| = 1`` [m/s]."""
    twist_rot: float
    """``X_a`` angular at ``|a| = 1`` [rad/s]."""
    gain_octaves: float
    """``Kp^X`` and ``Kp^F`` scale by ``2**(gain_octaves a)``."""
    sigma_span: float
    """``Sigma`` moves by ``sigma_span a`` (then clipped to [0, 1])."""
    kp_f_max: float
    """``Kp^F`` is clipped to [0, kp_f_max] (``Kp^X`` to [0, 500]): 1 in ``relative`` (its
    law, kept for its artefacts), the gain bound 10 in ``relative_wide``."""


_KP_X_MAX = float(next(p.hi for p in GAIN_PARAMS if p.name == "kp_x"))  # type: ignore[arg-type]
_KP_F_MAX = float(next(p.hi for p in GAIN_PARAMS if p.name == "kp_f"))  # type: ignore[arg-type]
TWIST_LIN = 0.001  # m/s
TWIST_ROT = 0.01  # rad/s
GAIN_OCTAVES = 0.5
SIGMA_SPAN = 0.3
AUTHORITIES = {
    "relative": Authority(TWIST_LIN, TWIST_ROT, GAIN_OCTAVES, SIGMA_SPAN, kp_f_max=1.0),
    "relative_wide": Authority(0.01, 0.05, 2.0, 1.0, kp_f_max=_KP_F_MAX),
}
"""The relative modes' authorities."""
ACTION_MODES = ("relative", "relative_wide", "absolute")
Policy = Callable[[np.ndarray, HybridGains], "tuple[np.ndarray, HybridGains] | None"]


def check_action_mode(mode: object, where: str = "action_mode") -> str:
    """``mode`` if it is one of :data:`ACTION_MODES`, else a one-line ``ValueError`` naming
    ``where``."""
    if mode not in ACTION_MODES:
        raise ValueError(f"{where}: action mode must be one of {', '.join(ACTION_MODES)}, "
                         f"got {mode!r}")
    return str(mode)


def apply_action(a: np.ndarray, nominal: HybridGains, mode: str = "relative",
                 ranges: ActionRanges | None = None) -> tuple[np.ndarray, HybridGains] | None:
    """``(u_rl (6,), gains)`` for action ``a`` (24,), or None when ``a`` is not finite."""
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (24,):
        raise ValueError(f"action must have 24 values, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        return None
    if mode == "absolute":
        cmd = map_action(a, ranges or ActionRanges())
        if cmd is None:
            return None
        return (np.asarray(cmd.residual_twist, float),
                HybridGains(cmd.kp_x, cmd.kp_f, cmd.sigma, nominal.f_des))
    auth = AUTHORITIES.get(mode)
    if auth is None:
        raise ValueError(f"action mode must be one of {ACTION_MODES}, got {mode!r}")
    a = np.clip(a, -1.0, 1.0)
    twist = np.concatenate([a[0:3] * auth.twist_lin, a[3:6] * auth.twist_rot])
    kp_x = np.clip(nominal.kp_x * np.exp2(auth.gain_octaves * a[6:12]), 0.0, _KP_X_MAX)
    kp_f = np.clip(nominal.kp_f * np.exp2(auth.gain_octaves * a[12:18]), 0.0, auth.kp_f_max)
    sigma = np.clip(nominal.sigma + auth.sigma_span * a[18:24], 0.0, 1.0)
    return twist, HybridGains(kp_x, kp_f, sigma, nominal.f_des)


class ResidualPolicy:
    """``act(observation) -> action`` in the skill leaves' policy protocol ``(obs,
    nominal_gains) -> (u_rl, gains) | None``, mapped in :attr:`action_mode` (which the fault
    wrapper reads, so a corrupted decision gets the same authority as a real one)."""

    def __init__(self, act: Callable[[np.ndarray], np.ndarray], mode: str = "relative",
                 ranges: ActionRanges | None = None) -> None:
        self.act, self.action_mode, self.ranges = act, check_action_mode(mode), ranges

    def __call__(self, obs: np.ndarray,
                 nominal: HybridGains) -> tuple[np.ndarray, HybridGains] | None:
        return apply_action(self.act(obs), nominal, self.action_mode, self.ranges)


def make_policy(act: Callable[[np.ndarray], np.ndarray], mode: str = "relative",
                ranges: ActionRanges | None = None) -> Policy:
    """Wraps ``act(observation) -> action`` into the skill leaves' policy protocol (a
    :class:`ResidualPolicy`; an unknown ``mode`` is a one-line ``ValueError``)."""
    return ResidualPolicy(act, mode, ranges)
