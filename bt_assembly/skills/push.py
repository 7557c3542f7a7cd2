"""The insertion: ``Push`` drives the align-to-insert blend along the bore axis with lateral
and tilt compliance, pausing it on a jam. Its speed and jam threshold follow the part's force
limit (:mod:`bt_assembly.skills.force_scaling`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import PUSH_FULL_SPEED_N, speed_for_limit, threshold_for_limit
from bt_assembly.skills.planned_move import Plan
from bt_assembly.skills.registry import register

Status = py_trees.common.Status


@register("Push")
class Push(ControlAction):
    """Insert: motion along the bore axis with lateral and tilt compliance. The goal blends
    ``x_g(t) = (1 - a) x_g^align + a x_g^insert`` with ``a`` going from 0 to 1 at
    ``blend_rate`` per second (a planned move with acceleration limits and servo-lag
    feed-forward, under the leaf's contact lead limit); ``a`` pauses while the measured axial
    force exceeds ``jam_force_n`` (force-modulated insertion, against jamming), and a jam felt
    on ``confirm_ticks`` consecutive control ticks releases the servo lead at once and restarts
    the rest of the blend from where the tip stopped (:meth:`guard`).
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
        Param("max_speed_m_s", "float", 0.0, "the blend's speed along the bore at most [m/s]: "
              "a long push at blend_rate x distance slides the peg so fast along the walls "
              "that the wall contacts chatter, on one tick and off the next, at twice the "
              "mean friction (0: no cap)", lo=0.0, hi=1.0),
        Param("planned", "bool", True, "drive the blend as a planned move with servo-lag "
              "feed-forward; false: step the goal each period and let the feedback follow"),
        Param("confirm_ticks", "int", 2, "planned: consecutive control ticks at or above "
              "jam_force_n that snap the joint reference to the measured joints and restart "
              "the blend from there a period later, so the servo lead the blend's speed "
              "needs (tau v) does not press on the jam until the period's pause (0: the "
              "pause alone)", lo=0, hi=50),
    )
    jam_ticks = 0  # consecutive control ticks at or above the jam force (start() resets it)
    jam_hold: tuple[np.ndarray, np.ndarray] | None = None  # the pose held since a jam, task frame

    def depth_goal(self) -> float:
        """The depth goal [m]: ``depth_m`` when set, else the episode's sampled insertion depth."""
        d = self.params["depth_m"]
        return float(d) if d > 0 else self.context.part.insert_depth

    def start(self, obs: Any) -> None:
        """Latches ``x_g^align`` (the context's align goal, else the current pose) and
        ``x_g^insert`` (the depth goal plus ``overshoot_m``, on the detected axis), and plans the
        blend between them, or, with ``planned: false``, starts the stepped blend at
        ``x_g^align``."""
        ctx = self.context
        align_goal = ctx.estimates.align_goal
        if align_goal is not None:
            self.x_align, self.goal_rot = align_goal[0].copy(), align_goal[1].copy()
        else:
            self.x_align, self.goal_rot = obs.pos.copy(), obs.rot.copy()
        self.x_insert = np.array([0.0, 0.0, -(self.depth_goal() + self.params["overshoot_m"])])
        dist = float(np.linalg.norm(self.x_insert - self.x_align))
        rot = self.goal_rot
        self.stepped = 0.0  # the blend when not planned
        self.jam_ticks = 0
        self.jam_hold = None
        speed = self.params["blend_rate"] * dist
        if self.params["max_speed_m_s"]:
            speed = min(speed, self.params["max_speed_m_s"])
        self.speed = max(1e-3, speed_for_limit(speed, ctx.force_limit, PUSH_FULL_SPEED_N))
        if self.params["planned"]:
            self.plan_move(self.x_align, rot, self.x_insert, rot, speed=self.speed)
            self.goal_pos = self.x_insert.copy()
        else:
            self.goal_pos = self.x_align.copy()

    @property
    def blend(self) -> float:
        """The blend ``a`` in [0, 1] reached by the plan (from ``x_g^align`` to
        ``x_g^insert``, also after a restart)."""
        move = self.move
        if not self.params["planned"]:
            return self.stepped
        total = float(np.linalg.norm(self.x_insert - self.x_align))
        if move is None or total == 0.0:
            return 1.0
        pos, _, _, _ = move.sample(self.context.sim_time - self.move_t0)
        return float(np.clip(1.0 - np.linalg.norm(self.x_insert - pos) / total, 0.0, 1.0))

    def jam_force(self) -> float:
        """The jam threshold [N]: ``jam_force_n``, at most 1.5 of the set-point scale."""
        return threshold_for_limit(self.params["jam_force_n"], self.context.force_limit, 1.5)

    def period_plan(self, gains: HybridGains, limits: CommandLimits) -> tuple[
            Plan | None, Callable[[Any], bool], CommandLimits]:
        """The planned blend's period, except that once :meth:`guard` felt a jam the rest of
        the period holds the pose measured then, with no feed-forward."""
        plan, guard, limits = super().period_plan(gains, limits)
        if plan is None:
            return plan, guard, limits

        def held(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if self.jam_hold is None:
                return plan(t)
            return self.jam_hold[0], self.jam_hold[1], np.zeros(6)

        return held, guard, limits

    def guard(self, obs: Any) -> bool:
        """The 500 Hz jam test of a planned blend: on ``confirm_ticks`` consecutive ticks at or
        above the jam force the joint reference is snapped to the measured joints, so the
        servo lead that drove the blend does not press on the jam, and the period holds the
        measured pose from then on (:meth:`progress` then restarts the blend). The period
        runs on to its end, so the force limit is judged on a whole period. Never acts
        unplanned, with ``confirm_ticks: 0`` or once holding; never ends the period."""
        n = self.params["confirm_ticks"]
        if not (n and self.params["planned"]) or self.move is None or self.jam_hold is not None:
            return False
        self.jam_ticks = self.jam_ticks + 1 if -float(obs.wrench[2]) >= self.jam_force() else 0
        if self.jam_ticks >= n:
            self.context.loop.freeze_reference(obs.q)
            self.jam_hold = (obs.pos.copy(), obs.rot.copy())
        return False

    def progress(self, obs: Any) -> Status:
        """Pauses the blend for a period while the axial force is at or above the jam threshold;
        after a jam the guard felt, plans the rest of the blend afresh from the measured tip
        (from rest, so the lead builds again from zero), starting a period later. SUCCESS once
        the slip-corrected tip depth reaches the goal less ``tol_m``, else RUNNING."""
        from bt_assembly.skills.context import POLICY_HZ  # lazily: loading trees skips MuJoCo

        axial = -float(obs.wrench[2])
        jam = self.jam_force()
        if self.jam_hold is not None:
            self.jam_hold = None
            self.jam_ticks = 0
            self.plan_move(obs.pos, self.goal_rot, self.x_insert, self.goal_rot, speed=self.speed)
            self.move_t0 += 1.0 / POLICY_HZ  # held at the tip for the next period
        elif axial >= jam and self.move is not None:
            self.move_t0 += 1.0 / POLICY_HZ  # hold the blend for the next period
        if not self.params["planned"]:
            if axial < jam:
                self.stepped = min(1.0, self.stepped + self.params["blend_rate"] / POLICY_HZ)
            self.goal_pos = (1.0 - self.stepped) * self.x_align + self.stepped * self.x_insert
        depth = self.context.estimates.tip_depth(obs)  # kinematic depth less the in-hand slip
        need = self.depth_goal() - self.params["tol_m"]
        self.feedback_message = (f"depth {depth * 1e3:.2f} mm (goal >= {need * 1e3:.2f}), blend "
                                 f"{self.blend:.2f}, axial force {axial:.1f} N")
        return Status.SUCCESS if depth >= need else Status.RUNNING
