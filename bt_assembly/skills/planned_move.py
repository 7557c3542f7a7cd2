"""Planned moves of the action leaves, and the guard that stops a blocked one.

:class:`PlannedMove` is a mixin of :class:`~bt_assembly.skills.actions.ControlAction`:
:meth:`PlannedMove.plan_move` plans a straight move
(:class:`~bt_assembly.control.trajectory.LinearMove`) under the controller's free-space limits,
or, for a move where contact is possible, at a given speed under the leaf's contact lead limit;
:meth:`PlannedMove.period_plan` gives each policy period the plan's sampler, the guard checked
after every control tick and the lead limits it runs under. A free-space move that leaves its
plan or presses on something stops at once (:meth:`PlannedMove._blocked`, the ``BLOCKED_*``
thresholds).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.control.trajectory import FreeSpaceLimits, LinearMove

if TYPE_CHECKING:  # the context needs MuJoCo; loading a tree does not
    from bt_assembly.skills.context import SkillContext

BLOCKED_M = 0.006
BLOCKED_TICKS = 2
BLOCKED_MIN_N = 10.0  # well above the F/T's reading of the tool's own inertia in free space
BLOCKED_FORCE_TICKS = 2  # a force above the limit on 2 ticks: one F/T spike is not a collision
BLOCKED_FORCE_WINDOW = (3, 8)  # ... or on 3 of the last 8 ticks (16 ms): a contact that
# chatters (a scrape, above the limit every second or third tick) is a collision too, while
# isolated sensor spikes only rarely fall 3 in 8
BLOCKED_CLEAR_M = 0.002
BLOCKED_NOISE_SIGMAS = 5.0  # the force test's threshold is at least this many standard
# deviations of the scenario's declared force noise (the upper end of noise_force_n): noise
# alone exceeds it on one tick with probability 1.6e-5 (chi, 3 axes), so on 2 consecutive
# ticks with 2.4e-10 and on 3 of 8 with 2e-13 (blocked_false_trip_rate), so a free-space
# move is not stopped on the declared noise alone.


def blocked_force_threshold(force_limit_n: float, noise_n: float) -> float:
    """The blocked-move guard's force threshold [N]: half the part's limit, at least
    :data:`BLOCKED_MIN_N` and at least :data:`BLOCKED_NOISE_SIGMAS` times the declared force
    noise ``noise_n`` per axis."""
    return max(BLOCKED_MIN_N, 0.5 * float(force_limit_n), BLOCKED_NOISE_SIGMAS * float(noise_n))


def blocked_false_trip_rate(threshold_n: float, noise_n: float) -> float:
    """Declared per-tick probability that force noise alone (``noise_n`` per axis, white,
    Gaussian, no force) makes the blocked-move force test fire at ``threshold_n``: on
    :data:`BLOCKED_FORCE_TICKS` consecutive ticks or on ``k`` of the last ``n``
    (:data:`BLOCKED_FORCE_WINDOW`, union bound)."""
    from math import comb

    from bt_assembly.control.force_limit import norm_exceed_probability

    p = norm_exceed_probability(threshold_n, noise_n)
    k, n = BLOCKED_FORCE_WINDOW
    return min(1.0, p ** BLOCKED_FORCE_TICKS + comb(n, k) * p ** k)

Plan = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""``plan(t)`` (``t``: simulated time [s]): the goal position, rotation and feed-forward twist
of one control tick (see :meth:`bt_assembly.skills.context.SkillContext.run_period`)."""


class PlannedMove:
    """The planned-move state and logic of a leaf (see the module docstring). The host class
    provides ``context``, the goal (``goal_pos``, ``goal_rot``), :meth:`guard` and
    :meth:`contact_limits` (:class:`~bt_assembly.skills.actions.ControlAction` does)."""

    context: SkillContext
    goal_pos: np.ndarray
    goal_rot: np.ndarray
    feedback_message: str
    guard: Callable[[Any], bool]
    contact_limits: Callable[[CommandLimits], CommandLimits]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.move: LinearMove | None = None  # a planned free-space move (plan_move)
        self.move_free = False  # the planned move is a free-space one (no contact expected)
        self.blocked: float | None = None  # how far off its plan a blocked move stopped [m]
        self.off_path = 0
        self.press_history = 0  # the last ticks' force tests (above the limit), newest in bit 0
        self.move_t0 = 0.0

    def plan_move(self, start_pos: np.ndarray, start_rot: np.ndarray, pos: np.ndarray,
                  rot: np.ndarray, speed: float | None = None) -> None:
        """Plans a fast move from ``(start_pos, start_rot)`` (the measured pose, or where a
        blend starts) to ``(pos, rot)`` (task frame) under the
        controller's free-space limits; the leaf's ``step`` then drives the plan with servo-lag
        feed-forward and the free-space lead limit until it ends, and the fixed goal
        ``(pos, rot)`` with the contact limits after. Only for moves where no contact is
        possible: the target must keep a clearance from every surface.

        With ``speed`` [m/s] the move is one where contact is possible (a guarded descent,
        the insertion): it runs at that speed under the leaf's contact lead limit plus the
        lead the servo lag needs at that speed, so a blocked axis still meets a bounded
        servo force."""
        table = self.context.gains
        free = table.free_space
        if speed is not None:
            lim = self.contact_limits(table.limits)
            free = FreeSpaceLimits(
                v_max=speed, w_max=free.w_max, a_max=free.a_max, dw_max=free.dw_max,
                max_pose_lead=min(0.1, lim.max_pose_lead + 1.5 * free.servo_lag_s * speed),
                max_rot_lead=lim.max_rot_lead, servo_lag_s=free.servo_lag_s)
        self.goal_pos, self.goal_rot = np.asarray(pos, float).copy(), np.asarray(rot, float)
        self.move = LinearMove(start_pos, start_rot, self.goal_pos, self.goal_rot, free)
        self.move_limits = table.planned_limits(free)
        self.move_t0 = self.context.sim_time
        self.move_free = speed is None  # a free-space move: a blocked tip is a collision
        self.blocked = None
        self.off_path = 0
        self.press_history = 0

    def _blocked(self, obs: Any, planned: np.ndarray, path: bool = True) -> bool:
        """Guard of a free-space move: with servo-lag feed-forward the tip tracks its plan
        well within :data:`BLOCKED_M`, so once the plan is
        :data:`BLOCKED_CLEAR_M` from its start, a tip more than :data:`BLOCKED_M` off the plan
        on :data:`BLOCKED_TICKS` consecutive ticks, or a contact force above
        :func:`blocked_force_threshold` (half the part's force limit, at least
        :data:`BLOCKED_MIN_N` and five standard deviations of the declared noise) on
        :data:`BLOCKED_FORCE_TICKS`
        consecutive ticks or on 3 of the last 8 (:data:`BLOCKED_FORCE_WINDOW`), means it
        hit something the task model did not expect. The move stops at once with the joint
        reference snapped to the measured joints: the free-space lead limit must never press
        on an obstacle. ``path=False`` tests the force alone (the crawl after the plan)."""
        err = float(np.linalg.norm(planned - obs.pos))
        push = math.sqrt(float(obs.wrench[0] ** 2 + obs.wrench[1] ** 2 + obs.wrench[2] ** 2))
        limit = blocked_force_threshold(self.context.force_limit, self.context.declared_noise_n())
        # the tests start once the plan is clear of where the move began: a lift off the
        # fixture starts in contact, and a move begun right after another carries that one's
        # motion and transient for a few ticks
        clear = self.move is not None and float(
            np.linalg.norm(planned - self.move.p0)) > BLOCKED_CLEAR_M
        self.off_path = self.off_path + 1 if path and clear and err > BLOCKED_M else 0
        k, n = BLOCKED_FORCE_WINDOW
        self.press_history = ((self.press_history << 1) | (clear and push > limit)) & (
            (1 << n) - 1)
        run = (1 << BLOCKED_FORCE_TICKS) - 1  # the last BLOCKED_FORCE_TICKS ticks all above
        if (self.off_path < BLOCKED_TICKS and self.press_history & run != run
                and self.press_history.bit_count() < k):
            return False
        self.context.loop.freeze_reference(obs.q)
        self.blocked = err
        return True

    def period_plan(self, gains: HybridGains, limits: CommandLimits) -> tuple[
            Plan | None, Callable[[Any], bool], CommandLimits]:
        """What the next policy period runs under, given the executed ``gains`` and the
        leaf's contact ``limits``: the plan's sampler (``None`` when no plan is running),
        the guard checked after every control tick (the leaf's :meth:`guard`, plus the
        blocked-move test of a free-space move) and the lead limits (the plan's while it
        runs)."""
        move = self.move
        guard = self.guard
        plan = None
        planning = move is not None and self.context.sim_time - self.move_t0 < move.duration
        if planning:
            assert move is not None
            kd = gains.kd_x * (1.0 - gains.sigma)
            t0 = self.move_t0
            dt = self.context.loop.dt
            planned = [np.zeros(3)]

            def plan(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
                pos, rot, _, _ = move.sample(t - t0)
                planned[0] = pos
                return pos, rot, move.feedforward(t - t0, kd, dt)

            if self.move_free:
                def guard(obs: Any) -> bool:
                    return self._blocked(obs, planned[0]) or self.guard(obs)

            limits = self.move_limits
        elif self.move_free and move is not None:
            # the last millimetres to the goal after a free-space plan, under the contact
            # lead: still no contact is expected, so a press stops the move as on the plan
            end = move.p1

            def guard(obs: Any) -> bool:
                return self._blocked(obs, end, path=False) or self.guard(obs)
        return plan, guard, limits

    def stop_blocked(self, obs: Any) -> None:
        """After a period the guard stopped on a blocked move: drop the plan, hold the
        measured pose ``obs`` and say why."""
        assert self.blocked is not None  # set by the guard that stopped the period
        self.move = None
        self.goal_pos, self.goal_rot = obs.pos.copy(), obs.rot.copy()
        self.feedback_message = (
            f"blocked during a free-space move: tip {self.blocked * 1e3:.1f} mm off its "
            f"planned path (max {BLOCKED_M * 1e3:.1f}) or in contact; stopped")
