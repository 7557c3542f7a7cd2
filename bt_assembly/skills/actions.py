"""The base of the action leaves (atomic skills with fixed behaviour), :class:`ControlAction`.
Each tick runs one policy period (12 or 13 control ticks at 500 Hz) of the hybrid controller,
plus the residual policy when the leaf's ``residual`` parameter names one that the context
provides. The leaves themselves: :mod:`bt_assembly.skills.motion_leaves` (free-space moves)
and the contact leaves: :mod:`bt_assembly.skills.touch` (contact),
:mod:`bt_assembly.skills.tilt_probe` (probing), :mod:`bt_assembly.skills.entrance` (engaging,
search) and :mod:`bt_assembly.skills.push` (insertion); their planned moves:
:mod:`bt_assembly.skills.planned_move`.

Lifecycle (py_trees): nothing is touched in ``__init__``; ``setup(context=...)`` stores the
context; ``initialise()`` latches the leaf's goal from the current observation;
``update()`` runs one period and returns RUNNING/SUCCESS/FAILURE; ``terminate(INVALID)`` (the
leaf was halted) freezes the servo reference at the measured joints, so the robot holds.

Residual policy. With ``residual: shared`` (one model for Align and Insert, as in the paper) or
``residual: skill`` (the model named by ``policy_key``, default the leaf's phase ``align`` or
``insert``: one model per skill), the context's policy for that key is called as
``policy(observation, nominal_gains)`` and returns ``(u_rl, gains)`` -- the executed twist is
``u_nom + u_rl`` computed with the policy's gains and selection (``A_t``; see
:mod:`bt_assembly.learn.residual`; with ``residual_selection: false`` the leaf keeps its
nominal selection) -- or ``None`` for a non-finite action, which falls back to
the nominal command and is counted in ``context.log.nan_actions`` with a warning. Without a policy
for the key (``--policy none``) the leaf runs the nominal controller; a policy set that covers
some keys but not this leaf's is rejected when the episode starts (:func:`check_policy_keys`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains, rotation_error
from bt_assembly.errors import PolicyError
from bt_assembly.skills.base import ActionBehaviour
from bt_assembly.skills.force_scaling import (
    CONTACT_FULL_SPEED_N,
    PRESS_FULL_SPEED_N,
    setpoint_for_limit,
    speed_for_limit,
)
from bt_assembly.skills.planned_move import PlannedMove

T = TypeVar("T")

Status = py_trees.common.Status

COMMON = (
    Param("gains", "str", "", "gain set in the controller YAML (empty: the leaf's default)"),
    Param("timeout_s", "float", 5.0, "time allowed for this leaf [s]", lo=0.01, hi=600.0),
    Param("residual", "str", "none", "residual policy: none, shared or skill",
          choices=("none", "shared", "skill")),
    Param("policy_key", "str", "", "policy name for residual: skill (default: the leaf's "
          "skill phase)"),
    Param("residual_selection", "bool", True, "whether the residual may change this leaf's "
          "selection matrix Sigma (false: the leaf runs the policy's twist and gains with its "
          "nominal Sigma; a probe whose tilt axes leave pure torque control holds the face "
          "off flat and never settles)"),
    Param("max_pose_lead_m", "float", 0.0, "reference lead limit for this leaf [m] (bounds "
          "the servo force on a blocked motion axis; 0: the controller's limits)", lo=0.0,
          hi=0.02),
    Param("max_rot_lead_rad", "float", 0.0, "orientation lead limit for this leaf [rad] (0: "
          "the controller's limits)", lo=0.0, hi=0.2),
)


class ControlAction(PlannedMove, ActionBehaviour):
    """Shared machinery: goal, gains, residual, timeout. Subclasses set ``DEFAULT_GAINS``,
    ``PHASE`` and implement :meth:`start` (latch goals) and :meth:`progress` (status)."""

    DEFAULT_GAINS = "approach"
    PHASE = "align"
    FRAGILE_LEAD = True
    """Whether a fragile part scales this leaf's position lead down (:meth:`fragile_factor`):
    true for the contact leaves; the motion leaves, which pass surfaces but are not meant to
    touch them, keep theirs."""
    FRAGILE_PUSH = False
    """Whether a fragile part also scales this leaf's force gain along task z by
    :meth:`push_factor`: for the leaves that press the peg on a surface that may fall away
    under it (a face turning flat, a spiral over the entrance), where the push follows the
    surface down at ``kp_f * (f_des - f)`` and lands on whatever stops it at that speed."""

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.goal_pos = np.zeros(3)
        self.goal_rot = np.eye(3)
        self.t0 = 0.0

    def gains(self) -> HybridGains:
        """The leaf's gain set (:meth:`gain_set` of ``gains``, else :attr:`DEFAULT_GAINS`)."""
        return self.gain_set(self.params.get("gains") or self.DEFAULT_GAINS, "gains")

    def gain_set(self, name: str, field: str) -> HybridGains:
        """The gain set ``name`` (named by this leaf's parameter ``field``), its contact force
        set-point capped by the part's force limit (:func:`setpoint_for_limit`) and, with
        :attr:`FRAGILE_PUSH`, its force gain along z scaled by :meth:`push_factor`: a
        fragile part gets a gentler skill."""
        g = self.context.gains.get(name, where=f"{self.name}.{field}")
        limit = self.context.force_limit
        push = self.push_factor() if self.fragile_push() else 1.0

        def capped() -> HybridGains:
            f = float(np.linalg.norm(g.f_des[:3]))
            cap = setpoint_for_limit(f, limit)
            if cap >= f and push == 1.0:
                return g
            kp_f = g.kp_f.copy()
            kp_f[2] *= push
            f_des = g.f_des if cap >= f else np.concatenate([g.f_des[:3] * (cap / f),
                                                              g.f_des[3:]])
            return HybridGains(g.kp_x, kp_f, g.sigma, f_des)

        return self.derived("gains:" + name, (id(g), limit, push), capped)

    def derived(self, slot: str, key: tuple[Any, ...], make: Callable[[], T]) -> T:
        """``make()``, built again only when ``key`` changes (one cache entry per ``slot``):
        the leaf hands the loop the same gain or limit object while nothing it depends on
        changed, and the compiled loop reloads its parameters only for a new object."""
        cache: dict[str, tuple[tuple[Any, ...], Any]] = self.__dict__.setdefault("_derived", {})
        hit = cache.get(slot)
        if hit is None or hit[0] != key:
            hit = cache[slot] = (key, make())
        return hit[1]  # type: ignore[no-any-return]

    def initialise(self) -> None:
        """Starts the leaf (py_trees ``initialise``): sets the context's phase, the start time and
        no planned move, then latches the goal from a fresh observation (:meth:`start`)."""
        ctx = self.context
        ctx.phase = self.PHASE
        self.t0 = ctx.sim_time
        self.move = None
        obs = ctx.loop.observe()
        self.start(obs)

    def start(self, obs: Any) -> None:
        """Latches the goal from the observation ``obs`` (task frame); the base holds the current
        pose. Subclasses set their goal (and plan) here."""
        self.goal_pos = obs.pos.copy()
        self.goal_rot = obs.rot.copy()

    def progress(self, obs: Any) -> Status:
        """The leaf's status after a period, from the period's last observation ``obs``; the base
        never finishes (RUNNING)."""
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        """On a halt while RUNNING (``new_status`` INVALID) begins a smooth stop of the loop
        (:meth:`~bt_assembly.skills.context.SkillContext.stop`: in contact the motion
        decelerates over the next ticks, whoever drives them, the safe hold included, and
        the contact force is released gradually, not in a jump; in free space the reference
        is the measured joints at once); finished leaves reaching INVALID
        are left alone. A reference jumped to the measured joints in contact would brake the
        arm within a tick and press the peg into the fixture."""
        # Halted while moving (py_trees also calls terminate(INVALID) on finished leaves).
        if (new_status == Status.INVALID and self.status == Status.RUNNING
                and self.context is not None):
            self.context.stop()

    def contact_limits(self, base: CommandLimits) -> CommandLimits:
        """``base`` with this leaf's lead limits where it sets them, the position lead scaled
        by :meth:`lead_factor` (the lead bounds the servo force on a blocked axis) and the
        rotation speed limit of :meth:`rate_limit`; one object per leaf and base, so the
        compiled loop keeps its parameters between periods."""
        p = self.params
        lead = (p["max_pose_lead_m"] or base.max_pose_lead) * self.lead_factor()
        rot = p["max_rot_lead_rad"]
        w_max = self.rate_limit(base)
        if lead == base.max_pose_lead and not rot and w_max == base.w_max:
            return base
        return self.derived("limits", (id(base), lead, rot, w_max),
                            lambda: dataclasses.replace(base, max_pose_lead=lead,
                                                        max_rot_lead=rot or base.max_rot_lead,
                                                        w_max=w_max))

    def fragile_factor(self) -> float:
        """How much a fragile part slows this leaf's contact motion: ``force_limit_n /
        CONTACT_FULL_SPEED_N`` below that limit, else 1 (always 1 without
        :attr:`FRAGILE_LEAD`)."""
        if not self.FRAGILE_LEAD or self.context is None:
            return 1.0
        return speed_for_limit(1.0, self.context.force_limit, CONTACT_FULL_SPEED_N)

    def fragile_push(self) -> bool:
        """Whether a fragile part scales this leaf's force gain along z (:attr:`FRAGILE_PUSH`)."""
        return self.FRAGILE_PUSH

    def push_factor(self) -> float:
        """The factor on the force gain along z of a :attr:`FRAGILE_PUSH` leaf:
        ``force_limit_n / PRESS_FULL_SPEED_N`` below that limit (the push lands on whatever
        stops it in one tick's impact in proportion to its speed)."""
        if self.context is None:
            return 1.0
        return speed_for_limit(1.0, self.context.force_limit, PRESS_FULL_SPEED_N)

    def lead_factor(self) -> float:
        """The factor on this leaf's position lead (:meth:`contact_limits`):
        :meth:`fragile_factor`."""
        return self.fragile_factor()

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
        cmd = policy(ctx.history.stacked(), gains)
        if cmd is None:
            ctx.log.nan_actions += 1
            warnings.warn(f"{self.name}: non-finite policy action; using the nominal command",
                          RuntimeWarning, stacklevel=2)
            return gains, None
        twist, new_gains = cmd
        if not self.params.get("residual_selection", True):
            new_gains = HybridGains(new_gains.kp_x, new_gains.kp_f, gains.sigma, new_gains.f_des)
        return new_gains, np.asarray(twist, float)

    def step(self) -> Status:
        """One policy period (one tick): runs the controller with the leaf's gains, residual, plan
        and guard (:meth:`period_plan`), records the period's sample and depth in the context, then
        returns :meth:`progress`; FAILURE on a physics failure, a force-limit trip of the loop
        (the reason from :meth:`~bt_assembly.skills.context.SkillContext.take_force_trip`),
        a blocked move or the time-out (:meth:`time_allowed`)."""
        ctx = self.context
        if ctx.sim_error is not None:
            self.feedback_message = f"simulation failed: {ctx.sim_error}"
            return Status.FAILURE
        ctx.estimates.follow_in_hand_rotation()
        base = self.gains()
        gains, residual = self._residual(base)
        loop = ctx.loop
        contact_limits = loop.limits
        plan, guard, limits = self.period_plan(gains, self.contact_limits(contact_limits))
        loop.limits = limits
        try:
            obs = ctx.run_period(self.goal_pos, self.goal_rot, gains, residual, leaf=self.name,
                                 plan=plan, stop=guard)
        finally:
            loop.limits = contact_limits
        trip = ctx.take_force_trip()
        if trip is not None and obs is not None:  # the loop stopped and backed off
            self.move = None
            self.goal_pos, self.goal_rot = obs.pos.copy(), obs.rot.copy()
            self.feedback_message = trip
            ctx.log.failed_leaves.append(self.name)
            return Status.FAILURE
        if self.blocked is not None and obs is not None:
            self.stop_blocked(obs)
            ctx.log.failed_leaves.append(self.name)
            return Status.FAILURE
        if obs is None:
            self.feedback_message = f"simulation failed: {ctx.sim_error}"
            return Status.FAILURE
        x_err = np.concatenate([self.goal_pos - obs.pos, rotation_error(self.goal_rot, obs.rot)])
        ctx.history.push(x_err, obs.twist, base.f_des - obs.wrench)
        ctx.log.depth_trace.append((ctx.sim_time, -float(obs.pos[2])))
        status = self.progress(obs)
        elapsed = ctx.sim_time - self.t0
        allowed = self.time_allowed()
        if status == Status.RUNNING and elapsed > allowed:
            self.feedback_message = (f"timed out after {elapsed:.2f} s (limit "
                                     f"{allowed:.2f} s): {self.feedback_message}")
            status = Status.FAILURE
        if status == Status.FAILURE:
            ctx.log.failed_leaves.append(self.name)
        return status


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
