"""The resources every node gets in ``setup(context=...)``: episode, control loop, gains and
policies, and the run's policy periods.

What the leaves share beyond that is grouped: the observation history
(:class:`~bt_assembly.skills.obs.ObservationHistory`), the estimates of tilts, tip model and
entrance (:class:`~bt_assembly.skills.estimates.Estimates`), the last period's statistics
(:class:`PeriodStats`) and the bookkeeping the record and the checks read back
(:class:`~bt_assembly.skills.run_log.RunLog`).

Timing. The residual policy runs at 40 Hz over the 500 Hz controller. 500 / 40 = 12.5 control
ticks per policy period is not an integer, so periods alternate 12 and 13 control ticks
(``ticks_for_period``): every two tree ticks are exactly 25 control ticks = 50 ms, so the
average policy rate is exactly 40 Hz and no period drifts by more than 1 ms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import InitVar, dataclass, field
from typing import Any

import numpy as np

from bt_assembly.config import as_range
from bt_assembly.control.force_limit import ForceLimitGuard
from bt_assembly.control.gains import GainTable
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.control.loop import ControlLoop
from bt_assembly.control.reference import Observation
from bt_assembly.errors import SimulationError
from bt_assembly.sim.episode import Episode
from bt_assembly.skills.estimates import Estimates
from bt_assembly.skills.obs import ObservationHistory
from bt_assembly.skills.part import Part
from bt_assembly.skills.run_log import RunLog, Violation

CONTROL_HZ = 500
POLICY_HZ = 40

BACKOFF_M = 0.001
"""After a force-limit trip the tip backs off this far along the contact normal (the
direction opposite the estimated force the tool applies) [m]."""
BACKOFF_TICKS = 40
"""... over this many control ticks (80 ms), under motion control on every axis
(:data:`BACKOFF_GAINS`) and the controller's contact lead limits."""
BACKOFF_GAINS = HybridGains(kp_x=40.0, kp_f=0.0, sigma=0.0)
"""The back-off's gains: stiff motion control, no force control."""
HOLD_MARGIN_N = 2.0
"""A safe hold adds no force: from its start its estimated contact force may rise by at most
this much [N] before the hold gives way along the contact normal
(:meth:`SkillContext.safe_hold`)."""
STOP_CONTACT_N = 2.0
"""Above this estimated contact force [N] a stop is one in contact (:meth:`SkillContext.stop`):
smooth, so that it does not press; below it the arm stops at once."""
STOP_FAST_M_S = 0.02
"""... and the tip slower than this [m/s]: the contact moves run at 10 mm/s at most, the
free-space ones at up to 0.25 m/s, where the wrist reads about 5 N of the tool's inertia."""
HOLD_GIVE_M = 0.00005
"""How far the hold's reference gives way per tick while the force is above its start value
plus :data:`HOLD_MARGIN_N` [m] (25 mm/s)."""


def ticks_for_period(k: int) -> int:
    """Control ticks in policy period ``k`` (0-based): 12, 13, 12, 13, ... (sum exact)."""
    per = CONTROL_HZ / POLICY_HZ
    return int(round((k + 1) * per + 1e-9) - round(k * per + 1e-9))


@dataclass
class PeriodStats:
    """The policy periods driven so far: ``index`` counts them (it is the next period's
    0-based index, which sets its length, :func:`ticks_for_period`), and the last one's
    measured contact force norm over its control ticks, median and maximum [N], and its mean
    measured wrench (6,) [N, N m], task frame."""

    index: int = 0
    force_median: float = 0.0
    force_max: float = 0.0
    wrench_mean: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass
class SkillContext:
    """What the leaves of one run share: the episode (true-state readings, the scenario and
    its sampled values), the control loop, the gain table and the residual policies; the
    observation history, the estimates, the period statistics and the run's log.

    ``policies`` maps a residual key (``"shared"``, ``"align"``, ``"insert"``) to
    ``policy(observation (18*l,), nominal HybridGains) -> (u_rl, gains) or None`` (see
    :mod:`bt_assembly.skills.actions`), or to ``None``: that key's leaves run the nominal
    controller on purpose. ``history_len`` is the history's length ``l``."""

    episode: Episode
    loop: ControlLoop
    gains: GainTable
    history_len: InitVar[int] = 4
    policies: dict[str, Callable[..., Any] | None] = field(default_factory=dict)
    phase: str = ""
    """The running action leaf's phase (``align`` or ``insert``), for tick logs."""
    sim_error: str | None = None
    """The physics failure that stopped the run, if any (the robot is no longer driven)."""
    history: ObservationHistory = field(init=False)
    """The samples ``S_t`` of the action leaves' periods (the policy's observation)."""
    estimates: Estimates = field(init=False)
    """Tilts, tip model, align goal and in-hand slip (:mod:`bt_assembly.skills.estimates`)."""
    part: Part = field(init=False)
    """The declared part and its sensing (:mod:`bt_assembly.skills.part`): what the leaves and
    conditions read of the part, instead of the episode."""
    period: PeriodStats = field(default_factory=PeriodStats)
    log: RunLog = field(default_factory=RunLog)

    force_trip: str | None = None
    """The last force-limit trip's one-line reason, until the running leaf takes it
    (:meth:`take_force_trip`)."""

    def __post_init__(self, history_len: int) -> None:
        self.history = ObservationHistory(history_len)
        self.estimates = Estimates(self.episode, self.loop)
        self.part = Part(self.episode)
        if self.loop.force_guard is None:
            self.loop.force_guard = ForceLimitGuard(self.force_limit, self.declared_noise_n())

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

    def declared_noise_n(self) -> float:
        """The force noise the scenario declares per axis [N]: the upper end of its
        ``noise_force_n`` range (the sensor's precision the user states, as for the tilts:
        never the episode's sampled value)."""
        return float(as_range(self.episode.scenario["noise_force_n"])[1])

    def declared_tilts(self) -> tuple[float, float]:
        """The largest tilts the scenario declares [rad]: the upper ends of its
        ``tilt_alpha_rad`` (in the grasp) and ``tilt_beta_rad`` (the fixture) ranges. Bounds the
        user states for the cell, like the part's geometry and force limit; never the episode's
        sampled tilts, which the skill cannot see."""
        sc = self.episode.scenario
        return (float(as_range(sc["tilt_alpha_rad"])[1]),
                float(as_range(sc["tilt_beta_rad"])[1]))

    # -- acting -----------------------------------------------------------------------------
    def run_period(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
                   residual: np.ndarray | None = None,
                   stop: Callable[[Observation], bool] | None = None,
                   leaf: str = "?",
                   plan: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] | None
                   = None) -> Observation | None:
        """Runs one policy period of control ticks for ``leaf`` (booked in the log's
        ``leaves``); returns the last observation, or None when the physics failed
        (``sim_error`` is then set and the robot is not driven).

        ``stop(obs)`` true ends the period after that control tick (a guarded move reacts at
        500 Hz, not 40 Hz). ``plan(t)`` (``t`` = simulated time [s]) gives, per control tick,
        the goal pose and a feed-forward twist added to the command (a planned move,
        :class:`~bt_assembly.control.trajectory.LinearMove`); without it the goal is fixed
        for the period."""
        if self.sim_error is not None:
            return None
        t0, peak0 = self.sim_time, self.episode.plant.peak_contact_force
        try:
            return self._drive(goal_pos, goal_rot, gains, residual, stop, plan)
        finally:
            self._book(leaf, t0, peak0)

    def _book(self, name: str, t0: float, peak0: float) -> None:
        plant = self.episode.plant
        self.log.book(name, t0, self.sim_time,
                      plant.peak_contact_t if plant.peak_contact_force > peak0 else None)

    def _drive(self, goal_pos: np.ndarray, goal_rot: np.ndarray, gains: HybridGains,
               residual: np.ndarray | None,
               stop: Callable[[Observation], bool] | None,
               plan: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
               ) -> Observation | None:
        n = ticks_for_period(self.period.index)
        self.period.index += 1
        obs = None
        forces: list[float] = []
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
                wrench_sum += obs.wrench
                guard = self.loop.force_guard
                if guard is not None and guard.tripped:
                    obs = self._back_off(obs, guard)
                    break
                if self._slipping():
                    break
                if stop is not None and stop(obs):
                    break
        except SimulationError as exc:
            self.sim_error = str(exc)
            return None
        k = max(len(forces), 1)
        self.period.force_median = float(np.median(forces)) if forces else 0.0
        self.period.force_max = max(forces, default=0.0)
        self.period.wrench_mean = wrench_sum / k
        self._end_period()
        return obs

    def _slipping(self) -> bool:
        """The per-tick slip watch (:meth:`SlipEstimate.check_fast
        <bt_assembly.skills.estimates.SlipEstimate.check_fast>`); off until a ``GripHolds``
        sets its threshold."""
        slip = self.estimates.slip
        if not slip.fast_m:
            return False
        return slip.check_fast(self.sim_time, self.estimates.in_hand_slip())

    def _back_off(self, obs: Observation, guard: ForceLimitGuard) -> Observation:
        """After a force-limit trip (the loop froze the reference on that tick): back off
        :data:`BACKOFF_M` along the contact normal for :data:`BACKOFF_TICKS` ticks, the
        guard disarmed, under the controller's contact limits; the reason waits for the
        running leaf (:meth:`take_force_trip`)."""
        loop = self.loop
        f = guard.trip_force
        n = float(np.linalg.norm(f))
        away = -f / n if n > 0 else np.array([0.0, 0.0, 1.0])
        goal, rot = obs.pos + BACKOFF_M * away, obs.rot.copy()
        guard.armed = False
        limits = loop.limits
        loop.limits = self.gains.limits
        try:
            for _ in range(BACKOFF_TICKS):
                obs = loop.tick(goal, rot, BACKOFF_GAINS)
        finally:
            loop.limits = limits
            self.force_trip = guard.reason()
            guard.acknowledge()
        return obs

    def take_force_trip(self) -> str | None:
        """The pending force-limit trip's reason (None: none), cleared: the running leaf
        fails with it."""
        reason, self.force_trip = self.force_trip, None
        return reason

    def _end_period(self) -> None:
        """Bookkeeping after every driven period: the true-force trace (the period's largest
        true peg-fixture contact force), the scenario's grasp
        fault, and robot-environment collisions (counted at the end of the period; an onset
        is a period in contact after one without)."""
        ep = self.episode
        t, force = self.sim_time, ep.plant.take_window_peak()
        ep.end_period()
        slip = self.estimates.in_hand_slip()
        self.estimates.slip.update(t, slip)
        self.log.end_period(t, force, ep.robot_env_contact(), slip)

    def safe_hold(self) -> None:
        """Safe stop for one policy period (booked as ``safe hold``) that adds no force: a
        smooth stop of the loop (:meth:`~bt_assembly.control.loop.ControlLoop.begin_stop`,
        begun here unless a halted leaf began it): the motion decelerates to rest over
        ``STOP_S`` while the reference's lead that holds a contact force shrinks to zero over
        the same time; never re-servoed to each noisy reading nor jumped to the measured
        joints (both pressed: the first with the joint noise, the second by braking the arm
        within a tick). While
        the estimated contact force (the loop's force guard's filter,
        :mod:`bt_assembly.control.force_limit`) stands more than :data:`HOLD_MARGIN_N` above
        its value at the start, the reference gives way along the contact normal by
        :data:`HOLD_GIVE_M` per tick."""
        if self.sim_error is not None:
            return
        t0, peak0 = self.sim_time, self.episode.plant.peak_contact_force
        loop = self.loop
        guard = loop.force_guard
        give = np.zeros(loop.plant.n_joints)
        try:
            if not loop.stopping:
                self.stop()
            start = guard.estimate.norm if guard is not None else 0.0
            if guard is not None:
                guard.armed = False
            for _ in range(ticks_for_period(self.period.index)):
                o = loop.hold_at(loop.stop_target() + give)
                if guard is None:
                    continue
                if guard.estimate.update(o.wrench) > start + HOLD_MARGIN_N:
                    f = guard.estimate.force
                    away = -f / max(float(np.linalg.norm(f)), 1e-9)
                    give = give + np.linalg.lstsq(o.jac[:3], HOLD_GIVE_M * away,
                                                  rcond=None)[0]
        except SimulationError as exc:
            self.sim_error = str(exc)
        finally:
            if guard is not None:
                guard.armed = True
        self.period.index += 1
        self._book("safe hold", t0, peak0)
        if self.sim_error is None:
            self._end_period()

    def stop(self) -> None:
        """Begins the loop's stop (:meth:`~bt_assembly.control.loop.ControlLoop.begin_stop`):
        smooth in contact (the guard's estimate above :data:`STOP_CONTACT_N` with the tip
        slower than :data:`STOP_FAST_M_S`), at once in free space."""
        guard = self.loop.force_guard
        obs = self.loop.last_obs
        slow = obs is None or float(np.linalg.norm(obs.twist[:3])) < STOP_FAST_M_S
        contact = slow and (guard is None or guard.estimate.norm > STOP_CONTACT_N)
        self.loop.begin_stop(self.gains.free_space.servo_lag_s, in_contact=contact)

    def record_violation(self, kind: str, message: str) -> None:
        """Logs a :class:`~bt_assembly.skills.run_log.Violation` of ``kind`` with ``message``
        at the current time."""
        self.log.violations.append(Violation(kind, message, self.sim_time))
