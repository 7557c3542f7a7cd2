"""Action leaves (atomic skills with fixed behaviour). Each tick runs one policy period
(12 or 13 control ticks at 500 Hz) of the hybrid controller, plus the residual policy when the
leaf's ``residual`` parameter names one that the context provides.

Lifecycle (py_trees): nothing is touched in ``__init__``; ``setup(context=...)`` stores the
context; ``initialise()`` latches the leaf's goal from the current observation;
``update()`` runs one period and returns RUNNING/SUCCESS/FAILURE; ``terminate(INVALID)`` (the
leaf was halted) freezes the servo reference at the measured joints, so the robot holds.

Residual policy. With ``residual: shared`` (one model for Align and Insert, as in the paper) or
``residual: skill`` (the model named by ``policy_key``, default the leaf's phase ``align`` or
``insert``: one model per skill), the context's policy for that key is called as
``policy(observation, nominal_gains)`` and returns ``(u_rl, gains)`` -- the executed twist is
``u_nom + u_rl`` computed with the policy's gains and selection (``A_t``; see
:mod:`bt_assembly.learn.residual`) -- or ``None`` for a non-finite action, which falls back to
the nominal command and is counted in ``context.nan_actions`` with a warning. Without a policy
for the key (``--policy none``) the leaf runs the nominal controller; a policy set that covers
some keys but not this leaf's is rejected when the episode starts (:func:`check_policy_keys`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections import deque
from collections.abc import Iterable
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains, rotation_error
from bt_assembly.control.trajectory import FreeSpaceLimits, LinearMove
from bt_assembly.errors import PolicyError
from bt_assembly.sim.rotations import rot_y, tilt_from_rotation
from bt_assembly.skills.base import ActionBehaviour
from bt_assembly.skills.registry import register

Status = py_trees.common.Status

COMMON = (
    Param("gains", "str", "", "gain set in the controller YAML (empty: the leaf's default)"),
    Param("timeout_s", "float", 5.0, "time allowed for this leaf [s]", lo=0.01, hi=600.0),
    Param("residual", "str", "none", "residual policy: none, shared or skill",
          choices=("none", "shared", "skill")),
    Param("policy_key", "str", "", "policy name for residual: skill (default: the leaf's "
          "skill phase)"),
    Param("max_pose_lead_m", "float", 0.0, "reference lead limit for this leaf [m] (bounds "
          "the servo force on a blocked motion axis; 0: the controller's limits)", lo=0.0,
          hi=0.02),
    Param("max_rot_lead_rad", "float", 0.0, "orientation lead limit for this leaf [rad] (0: "
          "the controller's limits)", lo=0.0, hi=0.2),
)
SETPOINT_FRACTION = 0.35
"""A contact force set-point never exceeds this fraction of the scenario's
``force_limit_n``; detection thresholds and the insertion's jam force scale with it."""


def setpoint_for_limit(nominal_n: float, force_limit_n: float) -> float:
    """The contact force set-point [N] a leaf uses: its gain set's ``nominal_n`` (the norm of
    ``f_des``'s force part), capped at ``SETPOINT_FRACTION * force_limit_n``. At the default
    40 N limit the cap is 14 N and no shipped set-point changes; at 10 N it is 3.5 N."""
    return min(float(nominal_n), SETPOINT_FRACTION * float(force_limit_n))


def threshold_for_limit(nominal_n: float, force_limit_n: float, share: float) -> float:
    """A force threshold [N] (contact detection, jam) capped at ``share`` of the capped
    set-point scale ``SETPOINT_FRACTION * force_limit_n``, so it stays below the set-point."""
    return min(float(nominal_n), share * SETPOINT_FRACTION * float(force_limit_n))


CONTACT_FULL_SPEED_N = 20.0
"""Below this force limit [N] the guarded touch and the spiral search slow in proportion (the
touch transient is about 2.5 N per mm/s on this cell, 15-20 N at the shipped 6.5 mm/s)."""
PUSH_FULL_SPEED_N = 16.0
"""Likewise for the insertion's blend."""


def speed_for_limit(speed: float, force_limit_n: float, full_speed_n: float) -> float:
    """``speed`` [m/s] scaled by ``force_limit_n / full_speed_n`` below ``full_speed_n``: a
    fragile part is touched, searched and pushed more gently."""
    return float(speed) * min(1.0, float(force_limit_n) / full_speed_n)


BLOCKED_M = 0.006
BLOCKED_TICKS = 2
BLOCKED_MIN_N = 10.0  # above the F/T's reading of the tool's inertia at 2 m/s^2 (~5 N)
BLOCKED_FORCE_TICKS = 2  # a force above the limit on 2 ticks: one F/T spike is not a collision
BLOCKED_CLEAR_M = 0.002


PLANNED = Param("planned", "bool", True, "plan a fast move under the controller's free-space "
                "limits (only where no contact is possible); false: crawl under the contact "
                "lead limit")


class ControlAction(ActionBehaviour):
    """Shared machinery: goal, gains, residual, timeout. Subclasses set ``DEFAULT_GAINS``,
    ``PHASE`` and implement :meth:`start` (latch goals) and :meth:`progress` (status)."""

    DEFAULT_GAINS = "approach"
    PHASE = "align"
    FRAGILE_LEAD = True
    """Whether a fragile part scales this leaf's position lead down (:meth:`fragile_factor`):
    true for the contact leaves; the motion leaves, which pass surfaces but are not meant to
    touch them, keep theirs."""

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.goal_pos = np.zeros(3)
        self.goal_rot = np.eye(3)
        self.t0 = 0.0
        self.move: LinearMove | None = None  # a planned free-space move (plan_move)
        self.move_free = False  # the planned move is a free-space one (no contact expected)
        self.blocked: float | None = None  # how far off its plan a blocked move stopped [m]
        self.off_path = 0
        self.pressed = 0
        self.move_t0 = 0.0

    def plan_move(self, start_pos: np.ndarray, start_rot: np.ndarray, pos: np.ndarray,
                  rot: np.ndarray, speed: float | None = None) -> None:
        """Plans a fast move from ``(start_pos, start_rot)`` (the measured pose, or where a
        blend starts) to ``(pos, rot)`` (task frame) under the
        controller's free-space limits; :meth:`step` then drives the plan with servo-lag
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
        self.pressed = 0

    def _blocked(self, obs: Any, planned: np.ndarray, path: bool = True) -> bool:
        """Guard of a free-space move: with servo-lag feed-forward the tip tracks its plan
        within about 3 mm at 0.25 m/s (measured), so once the plan is
        :data:`BLOCKED_CLEAR_M` from its start, a tip more than :data:`BLOCKED_M` off the plan
        on :data:`BLOCKED_TICKS` consecutive ticks, or a contact force above half the part's
        force limit (at least :data:`BLOCKED_MIN_N`) on :data:`BLOCKED_FORCE_TICKS`, means it
        hit something the task model did not expect. The move stops at once with the joint
        reference snapped to the measured joints: the free-space lead limit must never press
        on an obstacle. ``path=False`` tests the force alone (the crawl after the plan)."""
        err = float(np.linalg.norm(planned - obs.pos))
        push = math.sqrt(float(obs.wrench[0] ** 2 + obs.wrench[1] ** 2 + obs.wrench[2] ** 2))
        limit = max(BLOCKED_MIN_N, 0.5 * self.context.force_limit)
        # the tests start once the plan is clear of where the move began: a lift off the
        # fixture starts in contact, and a move begun right after another carries that one's
        # motion and transient for a few ticks
        clear = self.move is not None and float(
            np.linalg.norm(planned - self.move.p0)) > BLOCKED_CLEAR_M
        self.off_path = self.off_path + 1 if path and clear and err > BLOCKED_M else 0
        self.pressed = self.pressed + 1 if clear and push > limit else 0
        if self.off_path < BLOCKED_TICKS and self.pressed < BLOCKED_FORCE_TICKS:
            return False
        self.context.loop.freeze_reference(obs.q)
        self.blocked = err
        return True

    def gains(self) -> HybridGains:
        """The leaf's gain set, its contact force set-point capped by the part's force limit
        (:func:`setpoint_for_limit`): a fragile part gets a gentler skill."""
        g = self.context.gains.get(self.params.get("gains") or self.DEFAULT_GAINS,
                                   where=f"{self.name}.gains")
        limit = self.context.force_limit
        key = (id(g), limit)
        if getattr(self, "_gains_key", None) != key:
            self._gains_key = key
            f = float(np.linalg.norm(g.f_des[:3]))
            cap = setpoint_for_limit(f, limit)
            self._gains = g if cap >= f else HybridGains(
                g.kp_x, g.kp_f, g.sigma,
                np.concatenate([g.f_des[:3] * (cap / f), g.f_des[3:]]))
        return self._gains

    def initialise(self) -> None:
        ctx = self.context
        ctx.phase = self.PHASE
        self.t0 = ctx.sim_time
        self.move = None
        obs = ctx.loop.observe()
        self.start(obs)

    def start(self, obs: Any) -> None:
        self.goal_pos = obs.pos.copy()
        self.goal_rot = obs.rot.copy()

    def progress(self, obs: Any) -> Status:
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        # Halted while moving (py_trees also calls terminate(INVALID) on finished leaves).
        if (new_status == Status.INVALID and self.status == Status.RUNNING
                and self.context is not None):
            obs = self.context.loop.last_obs
            if obs is not None:
                self.context.loop.freeze_reference(obs.q)

    def contact_limits(self, base: CommandLimits) -> CommandLimits:
        """``base`` with this leaf's lead limits where it sets them, the position lead scaled
        by :meth:`fragile_factor` (the lead bounds the servo force on a blocked axis) and the
        rotation speed limit of :meth:`rate_limit`; one object per leaf and base, so the
        compiled loop keeps its parameters between periods."""
        p = self.params
        lead = (p["max_pose_lead_m"] or base.max_pose_lead) * self.fragile_factor()
        rot = p["max_rot_lead_rad"]
        w_max = self.rate_limit(base)
        if lead == base.max_pose_lead and not rot and w_max == base.w_max:
            return base
        key = (id(base), lead, rot, w_max)
        if getattr(self, "_limits_key", None) != key:
            self._limits_key = key
            self._limits = dataclasses.replace(base, max_pose_lead=lead,
                                               max_rot_lead=rot or base.max_rot_lead,
                                               w_max=w_max)
        return self._limits

    def fragile_factor(self) -> float:
        """How much a fragile part slows this leaf's contact motion: ``force_limit_n /
        CONTACT_FULL_SPEED_N`` below that limit, else 1 (always 1 without
        :attr:`FRAGILE_LEAD`)."""
        if not self.FRAGILE_LEAD or self.context is None:
            return 1.0
        return speed_for_limit(1.0, self.context.force_limit, CONTACT_FULL_SPEED_N)

    def rate_limit(self, base: CommandLimits) -> float:
        """The rotation speed limit [rad/s] in contact: the controller's ``base.w_max``."""
        return base.w_max

    def time_allowed(self) -> float:
        """The leaf's time-out [s]: ``timeout_s``."""
        return float(self.params["timeout_s"])

    def guard(self, obs: Any) -> bool:
        """Checked after every control tick; true ends the period at once (a guarded move
        reacts at 500 Hz). The base leaf never stops early."""
        return False

    def policy_key(self) -> str | None:
        """The key of the residual policy this leaf asks the context for (``shared``, its
        ``policy_key`` or its phase), or ``None`` with ``residual: none``."""
        mode = self.params.get("residual", "none")
        if mode == "none":
            return None
        return "shared" if mode == "shared" else (self.params.get("policy_key") or self.PHASE)

    def _residual(self, gains: HybridGains) -> tuple[HybridGains, np.ndarray | None]:
        key = self.policy_key()
        if key is None:
            return gains, None
        ctx = self.context
        policy = ctx.policies.get(key)
        if policy is None:
            return gains, None
        cmd = policy(ctx.stacked_observation(), gains)
        if cmd is None:
            ctx.nan_actions += 1
            warnings.warn(f"{self.name}: non-finite policy action; using the nominal command",
                          RuntimeWarning, stacklevel=2)
            return gains, None
        twist, new_gains = cmd
        ctx.policy_calls += 1
        return new_gains, np.asarray(twist, float)

    def step(self) -> Status:
        ctx = self.context
        if ctx.sim_error is not None:
            self.feedback_message = f"simulation failed: {ctx.sim_error}"
            return Status.FAILURE
        base = self.gains()
        gains, residual = self._residual(base)
        move = self.move
        loop = ctx.loop
        contact_limits = loop.limits
        limits = self.contact_limits(contact_limits)
        guard = self.guard
        plan = None
        planning = move is not None and ctx.sim_time - self.move_t0 < move.duration
        if planning:
            assert move is not None
            kd = gains.kd_x * (1.0 - gains.sigma)
            t0 = self.move_t0
            planned = [np.zeros(3)]

            def plan(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
                pos, rot, _, _ = move.sample(t - t0)
                planned[0] = pos
                return pos, rot, move.feedforward(t - t0, kd)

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
        loop.limits = limits
        try:
            obs = ctx.run_period(self.goal_pos, self.goal_rot, gains, residual, leaf=self.name,
                                 plan=plan, stop=guard)
        finally:
            loop.limits = contact_limits
        if self.blocked is not None and obs is not None:
            self.move = None
            self.goal_pos, self.goal_rot = obs.pos.copy(), obs.rot.copy()
            self.feedback_message = (
                f"blocked during a free-space move: tip {self.blocked * 1e3:.1f} mm off its "
                f"planned path (max {BLOCKED_M * 1e3:.1f}) or in contact; stopped")
            ctx.failed_leaves.append(self.name)
            return Status.FAILURE
        if obs is None:
            self.feedback_message = f"simulation failed: {ctx.sim_error}"
            return Status.FAILURE
        x_err = np.concatenate([self.goal_pos - obs.pos, rotation_error(self.goal_rot, obs.rot)])
        ctx.push_sample(x_err, obs.twist, base.f_des - obs.wrench)
        ctx.depth_trace.append((ctx.sim_time, -float(obs.pos[2])))
        status = self.progress(obs)
        elapsed = ctx.sim_time - self.t0
        allowed = self.time_allowed()
        if status == Status.RUNNING and elapsed > allowed:
            self.feedback_message = (f"timed out after {elapsed:.2f} s (limit "
                                     f"{allowed:.2f} s): {self.feedback_message}")
            status = Status.FAILURE
        if status == Status.FAILURE:
            ctx.failed_leaves.append(self.name)
        return status


def _reached(obs: Any, pos: np.ndarray, rot: np.ndarray, tol: float, rtol: float) -> tuple[
        bool, float, float]:
    e = float(np.linalg.norm(pos - obs.pos))
    r = float(np.linalg.norm(rotation_error(rot, obs.rot)))
    return e <= tol and r <= rtol, e, r


def _bore_rot(ctx: Any) -> np.ndarray:
    return rot_y(ctx.tilt_estimate[1]) if ctx.tilt_estimate is not None else np.eye(3)


class ReachPose(ControlAction):
    """A motion leaf that succeeds once the latched goal pose is reached (``tol_m``,
    ``rot_tol_rad``)."""

    FRAGILE_LEAD = False

    def progress(self, obs: Any) -> Status:
        ok, e, r = _reached(obs, self.goal_pos, self.goal_rot, self.params["tol_m"],
                            self.params["rot_tol_rad"])
        self.feedback_message = (f"position error {e * 1e3:.2f} mm (tol "
                                 f"{self.params['tol_m'] * 1e3:.2f}), rotation {r:.4f} rad")
        return Status.SUCCESS if ok else Status.RUNNING


@register("Approach")
class Approach(ReachPose):
    """Free-space motion to ``height_m`` above the detected entrance, tool aligned with the
    detected hole frame (motion control on all axes)."""

    PARAMS = COMMON + (
        Param("height_m", "float", 0.008, "tip height above the entrance [m]", lo=0.0, hi=0.2),
        Param("offset_m", "vec", (0.0, 0.0), "lateral offset from the detected axis (task x, "
              "y) [m], e.g. a probing site on the fixture top", lo=-0.1, hi=0.1, size=2),
        Param("tol_m", "float", 0.0005, "position tolerance [m]", lo=1e-5, hi=0.01),
        Param("rot_tol_rad", "float", 0.005, "orientation tolerance [rad]", lo=1e-5, hi=0.1),
        PLANNED,
        Param("reset_tip_model", "bool", False, "forget the tip model's tilt correction first, "
              "so what follows starts as an uninterrupted run does (a retreat)"),
        Param("tilt_clearance_rad", "float", 0.0, "raise the goal by the peg side x sin(this): "
              "how far below the nominal tip a face corner may reach when the peg tilts in "
              "the grasp, or the surface under it tilts, by up to this angle (so height_m is "
              "the clearance above the highest possible contact; 0: height_m as given)",
              lo=0.0, hi=0.5),
    )

    def initialise(self) -> None:
        if self.params["reset_tip_model"] and self.context is not None:
            self.context.loop.set_tool_correction(np.zeros(3), np.eye(3))
            self.context.tilt_estimate = None
        super().initialise()

    def start(self, obs: Any) -> None:
        off = self.params["offset_m"]
        height = self.params["height_m"]
        if self.params["tilt_clearance_rad"]:
            height += (float(self.context.episode.params.peg_side)
                       * math.sin(self.params["tilt_clearance_rad"]))
        self.goal_pos = np.array([off[0], off[1], height])
        self.goal_rot = np.eye(3)
        if self.params["planned"]:
            self.plan_move(obs.pos, obs.rot, self.goal_pos, self.goal_rot)


@register("Retract")
class Retract(ControlAction):
    """Lift by ``lift_m`` along the task z axis, keeping the orientation."""

    FRAGILE_LEAD = False

    PARAMS = COMMON + (
        Param("lift_m", "float", 0.003, "lift [m]", lo=0.0, hi=0.1),
        Param("tol_m", "float", 0.0005, "position tolerance [m]", lo=1e-5, hi=0.01),
        PLANNED,
    )

    def start(self, obs: Any) -> None:
        self.goal_pos = obs.pos + np.array([0.0, 0.0, self.params["lift_m"]])
        self.goal_rot = obs.rot.copy()
        if self.params["planned"] and self.params["lift_m"] > 0:
            self.plan_move(obs.pos, obs.rot, self.goal_pos, self.goal_rot)

    def progress(self, obs: Any) -> Status:
        e = float(np.linalg.norm(self.goal_pos - obs.pos))
        tol = self.params["tol_m"]
        self.feedback_message = f"lift error {e * 1e3:.2f} mm (tol {tol * 1e3:.2f})"
        return Status.SUCCESS if e <= self.params["tol_m"] else Status.RUNNING


@register("MakeContact")
class MakeContact(ControlAction):
    """Guarded descent: move down along task z at ``speed_m_s`` (a planned move with servo-lag
    feed-forward, under the contact lead limit plus the lag the speed needs) on top of the
    gain set's force law, until the measured push reaches ``detect_n`` on ``confirm_ticks``
    consecutive control ticks or the tip drops ``drop_depth_m`` into the bore. The test runs
    at 500 Hz; on contact the joint reference is snapped to the measured joints, so the
    servo lead that drove the descent does not turn into a force transient. With
    ``speed_m_s: 0`` the descent is the force law's alone (``f_des * kp_f``)."""

    DEFAULT_GAINS = "contact"
    PARAMS = COMMON + (
        Param("detect_n", "float", 3.0, "contact detection threshold [N]", lo=0.1, hi=50.0),
        Param("drop_depth_m", "float", 0.003, "depth that counts as dropped in [m]", lo=0.0,
              hi=0.05),
        Param("speed_m_s", "float", 0.0, "guarded descent speed [m/s] (scaled by force_limit_n / "
          "20 N below 20 N); 0: the force law's",
              lo=0.0, hi=0.2),
        Param("travel_m", "float", 0.03, "how far the guarded descent goes at most [m]",
              lo=0.0, hi=0.1),
        Param("confirm_ticks", "int", 2, "consecutive control ticks above detect_n that "
              "count as contact", lo=1, hi=50),
    )

    def start(self, obs: Any) -> None:
        super().start(obs)
        self.above = 0
        self.touched = False
        v = speed_for_limit(self.params["speed_m_s"], self.context.force_limit,
                            CONTACT_FULL_SPEED_N)
        if v > 0:
            target = obs.pos - np.array([0.0, 0.0, self.params["travel_m"]])
            self.plan_move(obs.pos, obs.rot, target, obs.rot, speed=v)

    def detect_n(self) -> float:
        """The detection threshold [N]: ``detect_n``, at most 0.6 of the set-point scale."""
        return threshold_for_limit(self.params["detect_n"], self.context.force_limit, 0.6)

    def _contact(self, obs: Any) -> bool:
        return (-float(obs.wrench[2]) >= self.detect_n()
                or -float(obs.pos[2]) >= self.params["drop_depth_m"])

    def guard(self, obs: Any) -> bool:
        if not self.params["speed_m_s"]:
            return False  # the force law's descent: contact is tested once per period
        self.above = self.above + 1 if self._contact(obs) else 0
        if self.above >= self.params["confirm_ticks"] and not self.touched:
            self.touched = True
            self.context.loop.freeze_reference(obs.q)  # no lead left to push: no transient
            self.move = None
            self.goal_pos = obs.pos.copy()
        return self.touched

    def progress(self, obs: Any) -> Status:
        push = -float(obs.wrench[2])
        depth = -float(obs.pos[2])
        self.feedback_message = (f"push {push:.1f} N (contact at {self.detect_n():.1f}), "
                                 f"depth {depth * 1e3:.2f} mm")
        if self.touched or self._contact(obs):
            return Status.SUCCESS
        return Status.RUNNING


@register("ProbeTilt")
class ProbeTilt(ControlAction):
    """Compliant probing of the angular misalignment: press the peg on the fixture with
    force control on z and torque nulling on the tilt axes (and lateral compliance), until
    the peg face lies flat (tilting torque and rate settle). The rotation this took, read
    from forward kinematics, is split into the in-hand tilt (about the pad normal) and the
    fixture tilt; the first corrects the controller's tip model."""

    DEFAULT_GAINS = "probe"
    PARAMS = COMMON + (
        Param("max_torque_nm", "float", 0.15, "settled tilting torque [N m]", lo=0.0, hi=5.0),
        Param("max_torque_frac", "float", 0.5, "settled tilting torque as a fraction of the "
              "torque of an edge contact (push x peg side / 2): a face on an edge carries "
              "that torque, a flat face almost none", lo=0.0, hi=1.0),
        Param("max_rate_rad_s", "float", 0.01, "settled tilting rate [rad/s]", lo=0.0, hi=1.0),
        Param("settle_periods", "int", 6, "policy periods of the settle window", lo=1, hi=1000),
        Param("min_push_n", "float", 2.0, "minimum push that counts as contact [N]", lo=0.0,
              hi=50.0),
        Param("landing_speed_m_s", "float", 0.0, "speed [m/s] at which the far edge of the "
              "peg's face may come down when the face lands flat: the tilting rate is capped "
              "at this over the peg side, since a faster landing slaps the surface (0: the "
              "controller's rate limit)", lo=0.0, hi=0.1),
    )

    def rate_limit(self, base: CommandLimits) -> float:
        """``base.w_max``, capped at ``landing_speed_m_s`` over the peg side when set."""
        land = self.params["landing_speed_m_s"]
        if not land or self.context is None:
            return base.w_max
        return min(base.w_max, land / float(self.context.episode.params.peg_side))

    def initialise(self) -> None:
        self.context.loop.set_tool_correction(np.zeros(3), np.eye(3))
        self.context.tilt_estimate = None
        self.window: deque[tuple[np.ndarray, float, float]] = deque(
            maxlen=self.params["settle_periods"] + 1)
        super().initialise()

    def progress(self, obs: Any) -> Status:
        # Settled = over the last ``settle_periods`` policy periods the mean tilting torque
        # and the mean tilting rate (the rotation between the window's ends over its
        # duration) are small. Means over a window, not one period: with 3x the paper's
        # noise the torque noise through the nulling gain makes the tool jitter at a few
        # hundredths of a rad/s within a period, which averages out over the window.
        w = self.context.period_wrench_mean
        tau_xy = float(np.hypot(w[3], w[4]))
        push = -float(w[2])
        self.window.append((obs.rot.copy(), self.context.sim_time, tau_xy))
        p = self.params
        min_push = threshold_for_limit(p["min_push_n"], self.context.force_limit, 0.4)
        full = len(self.window) == self.window.maxlen
        r0, t0, _ = self.window[0]
        dt = max(self.context.sim_time - t0, 1e-9)
        turn = rotation_error(obs.rot, r0)
        rate = float(np.hypot(turn[0], turn[1])) / dt if len(self.window) > 1 else float("inf")
        tau = float(np.mean([x[2] for x in list(self.window)[1:]])) if full else tau_xy
        edge = max(push, 0.0) * float(self.context.episode.params.peg_side) / 2
        tau_max = min(p["max_torque_nm"], p["max_torque_frac"] * edge)
        ok = full and tau <= tau_max and rate <= p["max_rate_rad_s"] and push >= min_push
        self.feedback_message = (f"tilting torque {tau:.3f} N m (max {tau_max:.3f}), "
                                 f"rate {rate:.4f} rad/s (max {p['max_rate_rad_s']:.4f}), push "
                                 f"{push:.1f} N (min {min_push:.1f}), window "
                                 f"{len(self.window) - 1}/{p['settle_periods']} periods")
        if ok:
            alpha, beta = tilt_from_rotation(obs.rot)
            self.context.apply_tilt_estimate(alpha, beta)
            self.feedback_message += f"; tilt estimate alpha {alpha:.3f}, beta {beta:.3f} rad"
            return Status.SUCCESS
        return Status.RUNNING


@register("CenterOverHole")
class CenterOverHole(ReachPose):
    """Move the (corrected) tip to ``height_m`` above the detected entrance along the
    estimated bore axis, with the peg aligned to it."""

    DEFAULT_GAINS = "center"
    PARAMS = COMMON + (
        Param("height_m", "float", 0.0015, "height above the entrance [m]", lo=0.0, hi=0.05),
        Param("tol_m", "float", 0.0003, "position tolerance [m]", lo=1e-5, hi=0.01),
        Param("rot_tol_rad", "float", 0.006, "orientation tolerance [rad]", lo=1e-5, hi=0.2),
        PLANNED,
        Param("clearance_m", "float", 0.003, "a planned move ends this far above the goal; "
              "the rest is driven under the contact lead limit [m]", lo=0.0, hi=0.05),
    )

    def start(self, obs: Any) -> None:
        r = _bore_rot(self.context)
        goal = r @ np.array([0.0, 0.0, self.params["height_m"]])
        if self.params["planned"]:
            above = r @ np.array([0.0, 0.0, self.params["height_m"] + self.params["clearance_m"]])
            self.plan_move(obs.pos, obs.rot, above, r)  # sets the goal to the plan's end
        self.goal_pos, self.goal_rot = goal, r


@register("Engage")
class Engage(ControlAction):
    """Push into the entrance under force control on z with lateral compliance, so the
    chamfer and the bore walls centre the peg; done when the tip is ``engage_depth_m`` deep.
    Latches the align goal ``x_g^align`` (the localised bore entrance)."""

    DEFAULT_GAINS = "engage"
    touched = False  # the chamfer was touched (start() resets it)
    PARAMS = COMMON + (
        Param("engage_depth_m", "float", 0.004, "depth that counts as engaged [m]", lo=0.0,
              hi=0.05),
        Param("touch_n", "float", 0.0, "push that counts as touching the chamfer [N]: until "
              "then the leaf's own lead limit holds (a slow, gentle first contact), after "
              "it the controller's (0: the leaf's limit throughout)", lo=0.0, hi=50.0),
    )

    def start(self, obs: Any) -> None:
        self.goal_rot = _bore_rot(self.context)
        self.goal_pos = obs.pos.copy()
        self.touched = False

    def contact_limits(self, base: CommandLimits) -> CommandLimits:
        if self.touched:
            return base
        return super().contact_limits(base)

    def time_allowed(self) -> float:
        """``timeout_s``, stretched for a fragile part as much as its lead limit is scaled
        down (:meth:`ControlAction.fragile_factor`): the descent is that much slower."""
        return float(self.params["timeout_s"]) / self.fragile_factor()

    def progress(self, obs: Any) -> Status:
        if self.params["touch_n"] and -float(obs.wrench[2]) >= threshold_for_limit(
                self.params["touch_n"], self.context.force_limit, 0.6):
            self.touched = True
        depth = -float(obs.pos[2])
        self.feedback_message = (f"depth {depth * 1e3:.2f} mm (engaged at "
                                 f"{self.params['engage_depth_m'] * 1e3:.2f})")
        if depth >= self.params["engage_depth_m"]:
            self.context.align_goal = (obs.pos.copy(), obs.rot.copy())
            return Status.SUCCESS
        return Status.RUNNING


@register("SpiralSearch")
class SpiralSearch(ControlAction):
    """Search for the entrance over the detector's error region: the tip follows an
    Archimedean spiral ``r = pitch * theta / (2 pi)`` about the detected bore axis at
    ``speed_m_s`` along the path, under motion control on x, y and force control on z (the
    gain set's ``f_des`` presses the peg on the fixture top), until the tip drops
    ``drop_m`` below the entrance (it found the chamfer: SUCCESS) or the spiral passes
    ``max_radius_m`` (FAILURE). The pitch must stay below the capture width (chamfer plus
    clearance), or the spiral can step over the entrance."""

    DEFAULT_GAINS = "search"
    PARAMS = COMMON + (
        Param("pitch_m", "float", 0.0008, "distance between spiral turns [m]", lo=1e-4,
              hi=0.01),
        Param("max_radius_m", "float", 0.003, "search radius [m]", lo=1e-4, hi=0.02),
        Param("speed_m_s", "float", 0.012, "speed along the spiral [m/s] (scaled by "
              "force_limit_n / 20 N below 20 N)", lo=1e-4, hi=0.1),
        Param("drop_m", "float", 0.0006, "depth below the entrance that counts as found [m]",
              lo=0.0, hi=0.01),
    )

    def start(self, obs: Any) -> None:
        self.goal_rot = _bore_rot(self.context)
        self.theta = 2 * math.pi  # one turn out: r = pitch
        self.goal_pos = self._point(obs.pos[2])

    def _point(self, z: float) -> np.ndarray:
        r = self.params["pitch_m"] * self.theta / (2 * math.pi)
        return self.goal_rot @ np.array([r * math.cos(self.theta), r * math.sin(self.theta),
                                         0.0]) + np.array([0.0, 0.0, z])

    def guard(self, obs: Any) -> bool:
        return -float(obs.pos[2]) >= self.params["drop_m"]

    def progress(self, obs: Any) -> Status:
        from bt_assembly.skills.context import POLICY_HZ  # lazily: loading trees skips MuJoCo

        p = self.params
        r = p["pitch_m"] * self.theta / (2 * math.pi)
        depth = -float(obs.pos[2])
        self.feedback_message = (f"spiral radius {r * 1e3:.2f} mm (max "
                                 f"{p['max_radius_m'] * 1e3:.2f}), depth {depth * 1e3:.2f} mm "
                                 f"(found at {p['drop_m'] * 1e3:.2f})")
        if depth >= p["drop_m"]:
            return Status.SUCCESS
        if r > p["max_radius_m"]:
            self.feedback_message = "no entrance found: " + self.feedback_message
            return Status.FAILURE
        # the peg meets the chamfer's edge sideways when it drops
        speed = speed_for_limit(p["speed_m_s"], self.context.force_limit, CONTACT_FULL_SPEED_N)
        self.theta += speed / POLICY_HZ / max(r, 1e-4)
        self.goal_pos = self._point(float(obs.pos[2]))
        return Status.RUNNING


@register("Push")
class Push(ControlAction):
    """Insert: motion along the bore axis with lateral and tilt compliance. The goal blends
    ``x_g(t) = (1 - a) x_g^align + a x_g^insert`` with ``a`` going from 0 to 1 at
    ``blend_rate`` per second (a planned move with acceleration limits and servo-lag
    feed-forward, under the leaf's contact lead limit); ``a`` pauses while the measured axial
    force exceeds ``jam_force_n`` (force-modulated insertion, against jamming).
    ``x_g^insert`` is the detected entrance minus the depth goal along the detected axis."""

    DEFAULT_GAINS = "insert"
    PHASE = "insert"
    PARAMS = COMMON + (
        Param("blend_rate", "float", 0.6, "rate of the align-to-insert blend [1/s]", lo=0.01,
              hi=100.0),
        Param("jam_force_n", "float", 15.0, "axial force that pauses the blend [N]", lo=0.5,
              hi=200.0),
        Param("depth_m", "float", 0.0, "depth goal [m]; 0 takes the scenario's "
              "insert_depth_m", lo=0.0, hi=0.1),
        Param("overshoot_m", "float", 0.002, "goal beyond the depth goal, so the motion "
              "servo still pushes at the goal [m]", lo=0.0, hi=0.02),
        Param("tol_m", "float", 0.001, "depth tolerance [m]", lo=0.0, hi=0.01),
        Param("planned", "bool", True, "drive the blend as a planned move with servo-lag "
              "feed-forward; false: step the goal each period and let the feedback follow"),
    )

    def depth_goal(self) -> float:
        d = self.params["depth_m"]
        return float(d) if d > 0 else float(self.context.episode.params.insert_depth)

    def start(self, obs: Any) -> None:
        ctx = self.context
        if ctx.align_goal is not None:
            self.x_align, self.goal_rot = ctx.align_goal[0].copy(), ctx.align_goal[1].copy()
        else:
            self.x_align, self.goal_rot = obs.pos.copy(), obs.rot.copy()
        self.x_insert = np.array([0.0, 0.0, -(self.depth_goal() + self.params["overshoot_m"])])
        dist = float(np.linalg.norm(self.x_insert - self.x_align))
        rot = self.goal_rot
        self.stepped = 0.0  # the blend when not planned
        if self.params["planned"]:
            speed = speed_for_limit(self.params["blend_rate"] * dist, ctx.force_limit,
                                    PUSH_FULL_SPEED_N)
            self.plan_move(self.x_align, rot, self.x_insert, rot, speed=max(1e-3, speed))
            self.goal_pos = self.x_insert.copy()
        else:
            self.goal_pos = self.x_align.copy()

    @property
    def blend(self) -> float:
        """The blend ``a`` in [0, 1] reached by the plan."""
        move = self.move
        if not self.params["planned"]:
            return self.stepped
        if move is None or move.dist == 0.0:
            return 1.0
        pos, _, _, _ = move.sample(self.context.sim_time - self.move_t0)
        return float(np.linalg.norm(pos - move.p0) / move.dist)

    def progress(self, obs: Any) -> Status:
        from bt_assembly.skills.context import POLICY_HZ  # lazily: loading trees skips MuJoCo

        axial = -float(obs.wrench[2])
        jam = threshold_for_limit(self.params["jam_force_n"], self.context.force_limit, 1.5)
        if axial >= jam and self.move is not None:
            self.move_t0 += 1.0 / POLICY_HZ  # hold the blend for the next period
        if not self.params["planned"]:
            if axial < jam:
                self.stepped = min(1.0, self.stepped + self.params["blend_rate"] / POLICY_HZ)
            self.goal_pos = (1.0 - self.stepped) * self.x_align + self.stepped * self.x_insert
        depth = self.context.tip_depth(obs)  # kinematic depth less the in-hand slip
        need = self.depth_goal() - self.params["tol_m"]
        self.feedback_message = (f"depth {depth * 1e3:.2f} mm (goal >= {need * 1e3:.2f}), blend "
                                 f"{self.blend:.2f}, axial force {axial:.1f} N")
        return Status.SUCCESS if depth >= need else Status.RUNNING


def residual_leaves(root: py_trees.behaviour.Behaviour) -> dict[str, list[str]]:
    """``{policy key: [leaf names]}`` of the leaves under ``root`` that consult a residual
    policy (``residual: shared`` or ``skill``)."""
    out: dict[str, list[str]] = {}
    for node in root.iterate():
        key = node.policy_key() if isinstance(node, ControlAction) else None
        if key is not None:
            out.setdefault(key, []).append(node.name)
    return out


def check_policy_keys(root: py_trees.behaviour.Behaviour, provided: Iterable[str],
                      source: str = "the policy") -> None:
    """Raises :class:`~bt_assembly.errors.PolicyError` when a residual leaf under ``root``
    asks for a policy key that ``provided`` lacks (that leaf would silently run the nominal
    command), e.g. a per-skill manifest on a tree whose leaves say ``residual: shared``."""
    have = set(provided)
    missing = {k: v for k, v in residual_leaves(root).items() if k not in have}
    if missing:
        asks = "; ".join(f"{', '.join(v)} ask for {k!r}" for k, v in sorted(missing.items()))
        raise PolicyError(f"{source} provides {', '.join(sorted(have)) or 'no model'}, but "
                          f"the tree's leaves {asks} (use a tree whose leaves match, e.g. "
                          "trees/per_skill/assembly.yaml for a per-skill manifest, or name "
                          "the key as 'none' in the manifest to run those leaves nominal)")
