"""The resources every node gets in ``setup(context=...)``: episode, control loop, gains,
policies, and the bookkeeping the tree and the CLI read back.

Timing. The residual policy runs at 40 Hz over the 500 Hz controller. 500 / 40 = 12.5 control
ticks per policy period is not an integer, so periods alternate 12 and 13 control ticks
(``ticks_for_period``): every two tree ticks are exactly 25 control ticks = 50 ms, so the
average policy rate is exactly 40 Hz and no period drifts by more than 1 ms.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_assembly.control.gains import GainTable
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.control.loop import ControlLoop
from bt_assembly.control.reference import Observation
from bt_assembly.errors import SimulationError
from bt_assembly.sim.episode import Episode
from bt_assembly.sim.rotations import rot_x

CONTROL_HZ = 500
POLICY_HZ = 40


def ticks_for_period(k: int) -> int:
    """Control ticks in policy period ``k`` (0-based): 12, 13, 12, 13, ... (sum exact)."""
    per = CONTROL_HZ / POLICY_HZ
    return int(round((k + 1) * per + 1e-9) - round(k * per + 1e-9))


@dataclass
class Violation:
    """An invariant violation (``kind``, ``message``) at simulated time ``sim_time`` [s]."""
    kind: str
    message: str
    sim_time: float


@dataclass
class SkillContext:
    """Shared state of one run. ``policies`` maps a residual key (``"shared"``, ``"align"``,
    ``"insert"``) to ``policy(observation (18*l,), nominal HybridGains) -> (u_rl, gains) or
    None`` (see :mod:`bt_assembly.skills.actions`), or to ``None``: that key's leaves run the
    nominal controller on purpose."""

    episode: Episode
    loop: ControlLoop
    gains: GainTable
    history_len: int = 4
    policies: dict[str, Callable[..., Any] | None] = field(default_factory=dict)
    action_ranges: Any = None
    residual_hook: Callable[[str, np.ndarray, np.ndarray], None] | None = None
    period_index: int = 0
    sim_error: str | None = None
    violations: list[Violation] = field(default_factory=list)
    align_goal: tuple[np.ndarray, np.ndarray] | None = None
    tilt_estimate: tuple[float, float] | None = None
    phase: str = ""
    collisions: int = 0
    collision_periods: int = 0
    in_collision: bool = False
    force_trace: list[tuple[float, float]] = field(default_factory=list)
    period_force_median: float = 0.0
    period_force_max: float = 0.0
    period_twist_mean: np.ndarray = field(default_factory=lambda: np.zeros(6))
    period_wrench_mean: np.ndarray = field(default_factory=lambda: np.zeros(6))
    nan_actions: int = 0
    policy_calls: int = 0
    history: deque = field(default_factory=deque)  # type: ignore[type-arg]
    depth_trace: list[tuple[float, float]] = field(default_factory=list)
    leaves: list[dict[str, Any]] = field(default_factory=list)
    """Which leaf drove each policy period, consecutive periods merged: ``name``,
    ``t_start_s``, ``t_end_s`` (simulated) and ``periods``; a safe stop's hold period is
    booked as ``safe hold``."""
    failed_leaves: list[str] = field(default_factory=list)
    """Action leaves that returned FAILURE, in order: each one made the tree fall back, retry
    or recover (an episode that succeeds with none is first-time-through)."""
    peak_force_leaf: str | None = None
    """The leaf (or ``safe hold``) whose period held the episode's peak true force."""
    peak_force_at_s: float | None = None
    """Simulated time of that peak [s] (the 500 Hz tick, ``SimPlant.peak_force_t``)."""

    def __post_init__(self) -> None:
        self.history = deque(maxlen=self.history_len)
        self.reset_history()
        p = self.episode.grasp_dims
        self.pivot_in_tcp = np.array([0.0, 0.0, p["tcp"] - p["pad_mid"]])
        self.grasp_ref = self.episode.peg_in_mount()
        tip = self.episode.peg_tip_in_mount() - self.grasp_ref[0]
        self.grasp_tip_dir = tip / np.linalg.norm(tip)  # peg centre -> tip, mount frame

    # -- time -------------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated time [s]."""
        return self.episode.time

    @property
    def time_budget(self) -> float:
        """The scenario's ``time_budget_s`` [s]."""
        return float(self.episode.scenario["time_budget_s"])

    @property
    def force_limit(self) -> float:
        """The scenario's ``force_limit_n`` [N]."""
        return float(self.episode.scenario["force_limit_n"])

    # -- observation history ----------------------------------------------------------------
    def reset_history(self) -> None:
        """Fills the observation history with ``history_len`` zero samples."""
        self.history.clear()
        for _ in range(self.history_len):
            self.history.append(np.zeros(18))

    def push_sample(self, x_err: np.ndarray, twist: np.ndarray, f_err: np.ndarray) -> None:
        """Appends one sample ``S_t = [X_e, Xdot_e, F_e]`` (18,) to the history: pose error
        ``x_err`` (6,) [m, rad], twist error ``-twist`` (the goal twist is zero) [m/s, rad/s] and
        wrench error ``f_err`` (6,) [N, N m], task frame, unscaled."""
        self.history.append(np.concatenate([x_err, -twist, f_err]))

    def stacked_observation(self) -> np.ndarray:
        """``S_t`` history, oldest first, flattened to (18*l,) and scaled (see learn)."""
        from bt_assembly.skills.obs import scale_sample

        return np.concatenate([scale_sample(s) for s in self.history]).astype(np.float32)

    # -- acting -----------------------------------------------------------------------------
    def run_period(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
                   residual: np.ndarray | None = None,
                   stop: Callable[[Observation], bool] | None = None,
                   leaf: str = "?",
                   plan: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] | None
                   = None) -> Observation | None:
        """Runs one policy period of control ticks for ``leaf`` (booked in :attr:`leaves`);
        returns the last observation, or None when the physics failed (``sim_error`` is then
        set and the robot is not driven).

        ``stop(obs)`` true ends the period after that control tick (a guarded move reacts at
        500 Hz, not 40 Hz). ``plan(t)`` (``t`` = simulated time [s]) gives, per control tick,
        the goal pose and a feed-forward twist added to the command (a planned move,
        :class:`~bt_assembly.control.trajectory.LinearMove`); without it the goal is fixed
        for the period."""
        if self.sim_error is not None:
            return None
        t0, peak0 = self.sim_time, self.episode.plant.peak_force
        try:
            return self._drive(goal_pos, goal_rot, gains, residual, stop, plan)
        finally:
            self._book(leaf, t0, peak0)

    def _book(self, name: str, t0: float, peak0: float) -> None:
        t1 = self.sim_time
        if t1 <= t0:
            return
        last = self.leaves[-1] if self.leaves else None
        if last is not None and last["name"] == name and abs(last["t_end_s"] - t0) < 1e-9:
            last["t_end_s"] = t1
            last["periods"] += 1
        else:
            self.leaves.append({"name": name, "t_start_s": t0, "t_end_s": t1, "periods": 1})
        plant = self.episode.plant
        if plant.peak_force > peak0:
            self.peak_force_leaf, self.peak_force_at_s = name, plant.peak_force_t

    def leaf_times(self) -> dict[str, float]:
        """Simulated seconds per leaf name (summed over its stretches), in first-run order."""
        out: dict[str, float] = {}
        for seg in self.leaves:
            out[seg["name"]] = out.get(seg["name"], 0.0) + seg["t_end_s"] - seg["t_start_s"]
        return out

    def _drive(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
               residual: np.ndarray | None,
               stop: Callable[[Observation], bool] | None,
               plan: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
               ) -> Observation | None:
        n = ticks_for_period(self.period_index)
        self.period_index += 1
        obs = None
        forces: list[float] = []
        twist_sum = np.zeros(6)
        wrench_sum = np.zeros(6)
        try:
            for _ in range(n):
                if plan is None:
                    obs = self.loop.tick(goal_pos, goal_rot, gains, residual)
                else:
                    g_pos, g_rot, ff = plan(self.sim_time)
                    obs = self.loop.tick(g_pos, g_rot, gains,
                                         ff if residual is None else ff + residual)
                forces.append(math.sqrt(obs.wrench[0] ** 2 + obs.wrench[1] ** 2
                                        + obs.wrench[2] ** 2))
                twist_sum += obs.twist
                wrench_sum += obs.wrench
                if stop is not None and stop(obs):
                    break
        except SimulationError as exc:
            self.sim_error = str(exc)
            return None
        k = max(len(forces), 1)
        self.period_force_median = float(np.median(forces)) if forces else 0.0
        self.period_force_max = max(forces, default=0.0)
        self.period_twist_mean = twist_sum / k
        self.period_wrench_mean = wrench_sum / k
        self._end_period()
        return obs

    def _end_period(self) -> None:
        """Bookkeeping after every driven period: the true-force trace, the scenario's grasp
        fault, and robot-environment collisions (counted at the end of the period; an onset
        is a period in contact after one without)."""
        ep = self.episode
        self.force_trace.append((self.sim_time, ep.true_force()))
        ep.end_period()
        hit = ep.robot_env_contact()
        if hit:
            self.collision_periods += 1
            if not self.in_collision:
                self.collisions += 1
        self.in_collision = hit

    def safe_hold(self) -> None:
        """Safe stop: servo to the measured joints for one policy period (booked as
        ``safe hold``)."""
        if self.sim_error is not None:
            return
        t0, peak0 = self.sim_time, self.episode.plant.peak_force
        try:
            for _ in range(ticks_for_period(self.period_index)):
                self.loop.hold()
        except SimulationError as exc:
            self.sim_error = str(exc)
        self.period_index += 1
        self._book("safe hold", t0, peak0)
        if self.sim_error is None:
            self._end_period()

    def record_violation(self, kind: str, message: str) -> None:
        """Records a :class:`Violation` of ``kind`` with ``message`` at the current time."""
        self.violations.append(Violation(kind, message, self.sim_time))

    # -- the controller's tip model -----------------------------------------------------------
    def axial_slip(self) -> float:
        """How far [m] the peg has slid back into the hand along its own axis since the grasp
        (positive: the tip is that much closer to the gripper than the tip model says), as
        the in-hand slip sensor reads it (the one :class:`~.conditions.PegGrasped` uses)."""
        pos, _ = self.episode.peg_in_mount()
        return float(-(pos - self.grasp_ref[0]) @ self.grasp_tip_dir)

    def tip_depth(self, obs: Observation) -> float:
        """Depth [m] of the tip below the detected entrance: the kinematic tip's, less the
        axial in-hand slip (:meth:`axial_slip`)."""
        return -float(obs.pos[2]) - self.axial_slip()

    def apply_tilt_estimate(self, alpha: float, beta: float) -> None:
        """Corrects the tip model for an estimated in-hand tilt ``alpha`` about the pad
        normal (tcp x), pivoting about the pads' middle; ``beta`` (the hole's tilt) is kept
        for the insertion axis."""
        r = rot_x(alpha)
        offset = self.pivot_in_tcp - r @ self.pivot_in_tcp
        self.loop.set_tool_correction(offset, r)
        self.tilt_estimate = (float(alpha), float(beta))
