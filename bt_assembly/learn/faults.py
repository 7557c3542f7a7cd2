"""Faults of the residual policy itself: ``fault_action`` (scenario) corrupts decisions.

``fault_action`` (``nan`` / ``huge``): the residual policies are wrapped (:class:`FaultyPolicy`).
Each residual decision is corrupted with probability :data:`FAULT_ACTION_PROB` (a generator
seeded from the episode seed): the action becomes all-NaN, or ``+-HUGE_ACTION`` per
component, and goes through the same map as a real one
(:func:`bt_assembly.learn.residual.apply_action`: NaN -> ``None``, the nominal fallback the
leaves count in ``nan_actions``; huge -> clipped to the action bounds). A controller without
a policy (nominal) gets the zero residual in ``relative`` mode, which is exactly the nominal
command, so its decisions can be corrupted the same way (:func:`policies_for_scenario`).
``bt-assembly run`` and ``bt-assembly eval`` both apply it through
:func:`policies_for_scenario`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from bt_assembly.learn.action_map import ACTION_DIM
from bt_assembly.learn.residual import apply_action, make_policy
from bt_assembly.learn.runtime import KEYS

FAULT_ACTION_PROB = 0.5
"""Probability that one residual decision is corrupted under ``fault_action``."""
HUGE_ACTION = 1.0e6
"""Magnitude of each component of a ``huge`` action (the policy's range is [-1, 1])."""
FAULT_MODES = ("none", "nan", "huge")
_FAULT_STREAM = 0xFA17


class FaultyPolicy:
    """Wraps one residual policy (the leaves' protocol ``(obs, nominal_gains) -> (twist,
    gains) | None``) and corrupts its decisions (see the module docstring); ``calls`` and
    ``corrupted`` count them. A corrupted action goes through
    :func:`bt_assembly.learn.residual.apply_action` in the wrapped policy's ``action_mode``
    (a :class:`~bt_assembly.learn.residual.ResidualPolicy` declares it), else in
    ``action_mode``."""

    def __init__(self, inner: Callable[..., Any], mode: str, rng: np.random.Generator,
                 action_mode: str = "relative", ranges: Any = None,
                 prob: float = FAULT_ACTION_PROB) -> None:
        if mode not in ("nan", "huge"):
            raise ValueError(f"fault_action mode {mode!r} is not 'nan' or 'huge'")
        self.inner, self.mode, self.rng = inner, mode, rng
        self.action_mode, self.ranges, self.prob = action_mode, ranges, prob
        self.calls = 0
        self.corrupted = 0

    def __call__(self, obs: np.ndarray, nominal: Any) -> Any:
        cmd = self.inner(obs, nominal)
        self.calls += 1
        if self.rng.random() >= self.prob:
            return cmd
        self.corrupted += 1
        if self.mode == "nan":
            action = np.full(ACTION_DIM, np.nan)
        else:
            action = HUGE_ACTION * np.where(self.rng.random(ACTION_DIM) < 0.5, -1.0, 1.0)
        # the authority of the wrapped policy where it declares one (a manifest's models may
        # differ), else the wrapper's
        mode = getattr(self.inner, "action_mode", self.action_mode)
        return apply_action(action, nominal, mode, self.ranges)


def zero_residual_policies() -> dict[str, Any]:
    """The zero action in ``relative`` mode for every residual key: exactly the nominal
    command, so corrupting it tests the leaves' handling of bad actions on the nominal
    controller."""
    def act(obs: np.ndarray) -> np.ndarray:
        return np.zeros(ACTION_DIM)

    pol = make_policy(act, "relative")
    return {k: pol for k in KEYS}


def faulty_policies(policies: dict[str, Any], mode: str, seed: int, action_mode: str =
                    "relative", ranges: Any = None) -> dict[str, Any]:
    """``policies`` with every entry wrapped in a :class:`FaultyPolicy` (one generator,
    seeded from ``seed``, shared by all; a ``None`` entry, a key run nominal on purpose,
    stays ``None``); unchanged for ``mode == "none"``."""
    if mode == "none":
        return dict(policies)
    rng = np.random.default_rng([int(seed), _FAULT_STREAM])
    return {k: None if p is None else FaultyPolicy(p, mode, rng, action_mode, ranges)
            for k, p in policies.items()}


@functools.lru_cache(maxsize=8)
def policy_action_mode(spec: str) -> str:
    """The action mode a policy file's artefact declares (``relative`` unless an ``.npz``
    says otherwise; a manifest's models are taken as ``relative`` here, but each loaded model
    declares its own, which :class:`FaultyPolicy` uses)."""
    if spec in ("none", "") or not spec.endswith(".npz"):
        return "relative"
    from bt_assembly.learn.artefact import CompactPolicy

    return str(CompactPolicy.load(spec).meta.get("action_mode", "relative"))


def policies_for_scenario(policies: Mapping[str, Any], mode: str, seed: int,
                          policy_file: str = "none") -> dict[str, Any]:
    """The policies an episode runs with under the scenario's ``fault_action`` ``mode``:
    unchanged for ``none``; otherwise wrapped (the zero residual standing in for a nominal
    controller), in the action mode ``policy_file`` declares."""
    if mode not in FAULT_MODES:
        raise ValueError(f"fault_action must be one of {', '.join(FAULT_MODES)}, got {mode!r}")
    if mode == "none":
        return dict(policies)
    base = dict(policies) if policies else zero_residual_policies()
    return faulty_policies(base, mode, seed, policy_action_mode(policy_file))
