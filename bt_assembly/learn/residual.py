"""From a policy action to what the controller runs: ``A_t = [X_a, Kp^X, Kp^F, Sigma]``.

Two action modes (chosen in the env / policy config):

* ``relative`` (default): the action adjusts the skill's nominal gains, so the zero action is
  exactly the nominal controller -- what makes a *residual* policy start from the nominal
  behaviour instead of from random gains. ``X_a = a[0:6] * (TWIST_LIN, TWIST_ROT)`` (1 mm/s,
  0.01 rad/s); ``Kp^X = Kp^X_nom * 2**(GAIN_OCTAVES a[6:12])`` and likewise ``Kp^F`` (x0.71 to
  x1.41); ``Sigma = clip(Sigma_nom + SIGMA_SPAN a[18:24], 0, 1)`` (+-0.3). The authority is
  deliberately small: SAC explores with near-uniform actions at first, and a residual that
  can double gains and add 1 cm/s wrecks the episodes it should learn from.
* ``absolute``: the paper's literal reading; the action *sets* gains and selection inside the
  fixed ranges of :class:`bt_assembly.learn.action_map.ActionRanges` (a = 0 is mid-range).

Either way a non-finite action gives ``None`` (the leaf falls back to the nominal command).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bt_assembly.control.hybrid import HybridGains
from bt_assembly.learn.action_map import ActionRanges, map_action

ACTION_MODES = ("relative", "absolute")
TWIST_LIN = 0.001  # m/s
TWIST_ROT = 0.01  # rad/s
GAIN_OCTAVES = 0.5
SIGMA_SPAN = 0.3
Policy = Callable[[np.ndarray, HybridGains], "tuple[np.ndarray, HybridGains] | None"]


def apply_action(a: np.ndarray, nominal: HybridGains, mode: str = "relative",
                 ranges: ActionRanges | None = None) -> tuple[np.ndarray, HybridGains] | None:
    """``(u_rl (6,), gains)`` for action ``a`` (24,), or None when ``a`` is not finite."""
    a = np.asarray(a, dtype=float).reshape(-1)
    if a.shape != (24,):
        raise ValueError(f"action must have 24 values, got {a.shape[0]}")
    if not np.all(np.isfinite(a)):
        return None
    r = ranges or ActionRanges()
    if mode == "absolute":
        cmd = map_action(a, r)
        if cmd is None:
            return None
        return (np.asarray(cmd.residual_twist, float),
                HybridGains(cmd.kp_x, cmd.kp_f, cmd.sigma, nominal.f_des))
    if mode != "relative":
        raise ValueError(f"action mode must be one of {ACTION_MODES}, got {mode!r}")
    a = np.clip(a, -1.0, 1.0)
    twist = np.concatenate([a[0:3] * TWIST_LIN, a[3:6] * TWIST_ROT])
    kp_x = np.clip(nominal.kp_x * np.exp2(GAIN_OCTAVES * a[6:12]), 0.0, 500.0)
    kp_f = np.clip(nominal.kp_f * np.exp2(GAIN_OCTAVES * a[12:18]), 0.0, 1.0)
    sigma = np.clip(nominal.sigma + SIGMA_SPAN * a[18:24], 0.0, 1.0)
    return twist, HybridGains(kp_x, kp_f, sigma, nominal.f_des)


def make_policy(act: Callable[[np.ndarray], np.ndarray], mode: str = "relative",
                ranges: ActionRanges | None = None) -> Policy:
    """Wraps ``act(observation) -> action`` into the skill leaves' policy protocol."""

    def policy(obs: np.ndarray, nominal: HybridGains) -> tuple[np.ndarray, HybridGains] | None:
        return apply_action(act(obs), nominal, mode, ranges)

    return policy
