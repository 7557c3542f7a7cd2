"""The resources every node gets in ``setup(context=...)``: episode, control loop, gains,
policies, and the bookkeeping the tree and the CLI read back.

Timing. The residual policy runs at 40 Hz over the 500 Hz controller. 500 / 40 = 12.5 control
ticks per policy period is not an integer, so periods alternate 12 and 13 control ticks
(``ticks_for_period``): every two tree ticks are exactly 25 control ticks = 50 ms, so the
average policy rate is exactly 40 Hz and no period drifts by more than 1 ms.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_assembly.control.gains import GainTable
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.control.loop import ControlLoop, Observation
from bt_assembly.errors import SimulationError
from bt_assembly.sim.episode import Episode

CONTROL_HZ = 500
POLICY_HZ = 40


def ticks_for_period(k: int) -> int:
    """Control ticks in policy period ``k`` (0-based): 12, 13, 12, 13, ... (sum exact)."""
    per = CONTROL_HZ / POLICY_HZ
    return int(round((k + 1) * per + 1e-9) - round(k * per + 1e-9))


@dataclass
class Violation:
    kind: str
    message: str
    sim_time: float


@dataclass
class SkillContext:
    """Shared state of one run. ``policies`` maps a residual key (``"shared"``, ``"align"``,
    ``"insert"``) to ``policy(observation (18*l,), nominal HybridGains) -> (u_rl, gains) or
    None`` (see :mod:`bt_assembly.skills.actions`)."""

    episode: Episode
    loop: ControlLoop
    gains: GainTable
    history_len: int = 4
    policies: dict[str, Callable[..., Any]] = field(default_factory=dict)
    action_ranges: Any = None
    residual_hook: Callable[[str, np.ndarray, np.ndarray], None] | None = None
    period_index: int = 0
    sim_error: str | None = None
    violations: list[Violation] = field(default_factory=list)
    align_goal: tuple[np.ndarray, np.ndarray] | None = None
    tilt_estimate: tuple[float, float] | None = None
    phase: str = ""
    collisions: int = 0
    force_trace: list[tuple[float, float]] = field(default_factory=list)
    period_force_mean: float = 0.0
    period_force_max: float = 0.0
    nan_actions: int = 0
    policy_calls: int = 0
    history: deque = field(default_factory=deque)  # type: ignore[type-arg]
    depth_trace: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.history = deque(maxlen=self.history_len)
        self.reset_history()
        p = self.episode.cell.grasp_dims
        self.pivot_in_tcp = np.array([0.0, 0.0, p["tcp"] - p["pad_mid"]])
        self.grasp_ref = self.episode.cell.peg_in_mount()

    # -- time -------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return float(self.episode.cell.data.time)

    @property
    def time_budget(self) -> float:
        return float(self.episode.scenario["time_budget_s"])

    @property
    def force_limit(self) -> float:
        return float(self.episode.scenario["force_limit_n"])

    # -- observation history ----------------------------------------------------------------
    def reset_history(self) -> None:
        self.history.clear()
        for _ in range(self.history_len):
            self.history.append(np.zeros(18))

    def push_sample(self, x_err: np.ndarray, twist: np.ndarray, f_err: np.ndarray) -> None:
        self.history.append(np.concatenate([x_err, -twist, f_err]))

    def stacked_observation(self) -> np.ndarray:
        """``S_t`` history, oldest first, flattened to (18*l,) and scaled (see learn)."""
        from bt_assembly.skills.obs import scale_sample

        return np.concatenate([scale_sample(s) for s in self.history]).astype(np.float32)

    # -- acting -----------------------------------------------------------------------------
    def run_period(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
                   residual: np.ndarray | None = None,
                   stop: Callable[[Observation], bool] | None = None) -> Observation | None:
        """Runs one policy period of control ticks; returns the last observation, or None
        when the physics failed (``sim_error`` is then set and the robot is not driven)."""
        if self.sim_error is not None:
            return None
        n = ticks_for_period(self.period_index)
        self.period_index += 1
        obs = None
        fsum, fmax = 0.0, 0.0
        try:
            for _ in range(n):
                obs = self.loop.tick(goal_pos, goal_rot, gains, residual)
                f = float(np.linalg.norm(obs.wrench[:3]))
                fsum += f
                fmax = max(fmax, f)
                if stop is not None and stop(obs):
                    break
        except SimulationError as exc:
            self.sim_error = str(exc)
            return None
        self.period_force_mean = fsum / max(n, 1)
        self.period_force_max = fmax
        ft = float(np.linalg.norm(self.episode.sensors.last_true[:3]))
        self.force_trace.append((self.sim_time, ft))
        return obs

    def safe_hold(self) -> None:
        """Safe stop: servo to the measured joints for one policy period."""
        if self.sim_error is not None:
            return
        try:
            for _ in range(ticks_for_period(self.period_index)):
                self.loop.hold()
        except SimulationError as exc:
            self.sim_error = str(exc)
        self.period_index += 1

    def record_violation(self, kind: str, message: str) -> None:
        self.violations.append(Violation(kind, message, self.sim_time))

    # -- the controller's tip model -----------------------------------------------------------
    def apply_tilt_estimate(self, alpha: float, beta: float) -> None:
        """Corrects the tip model for an estimated in-hand tilt ``alpha`` about the pad
        normal (tcp x), pivoting about the pads' middle; ``beta`` (the hole's tilt) is kept
        for the insertion axis."""
        c, s = np.cos(alpha), np.sin(alpha)
        r = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        offset = self.pivot_in_tcp - r @ self.pivot_in_tcp
        self.loop.set_tool_correction(offset, r)
        self.tilt_estimate = (float(alpha), float(beta))
