"""The free-space action leaves: moves that pass surfaces but are not meant to touch them.

``Approach`` (to a height above the detected entrance), ``Retract`` (a lift) and
``CenterOverHole`` (over the estimated bore axis) succeed once the goal pose is reached
(:class:`ReachPose`); each plans a fast move under the controller's free-space limits unless
``planned: false`` (:mod:`bt_assembly.skills.planned_move`). The lead limits of a fragile part
do not apply to them (``FRAGILE_LEAD``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import rotation_error
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import PUSH_FULL_SPEED_N, speed_for_limit
from bt_assembly.skills.registry import register

Status = py_trees.common.Status

PLANNED = Param("planned", "bool", True, "plan a fast move under the controller's free-space "
                "limits (only where no contact is possible); false: crawl under the contact "
                "lead limit")


def _reached(obs: Any, pos: np.ndarray, rot: np.ndarray, tol: float, rtol: float) -> tuple[
        bool, float, float]:
    e = float(np.linalg.norm(pos - obs.pos))
    r = float(np.linalg.norm(rotation_error(rot, obs.rot)))
    return e <= tol and r <= rtol, e, r


class ReachPose(ControlAction):
    """A motion leaf that succeeds once the latched goal pose is reached (``tol_m``,
    ``rot_tol_rad``)."""

    FRAGILE_LEAD = False

    def progress(self, obs: Any) -> Status:
        """SUCCESS once the position and rotation errors to the goal are within ``tol_m`` and
        ``rot_tol_rad``, else RUNNING."""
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
        Param("tilt_clearance_rad", "float", 0.0, "raise the goal by how far below the "
              "nominal tip a face corner may reach when the peg tilts in the grasp (about the "
              "pads' middle: (side / 2) sin(a) - L (1 - cos(a)), L the pivot-to-tip lever) "
              "and the surface under it tilts ((side / 2) sin(a)), each by up to this angle "
              "(so height_m is the clearance above the highest possible contact; 0: height_m "
              "as given)", lo=0.0, hi=0.5),
        Param("declared_tilts", "bool", False, "size that clearance from the scenario's "
              "declared tilt bounds instead of tilt_clearance_rad: the upper end of "
              "tilt_alpha_rad for the tilt in the grasp, of tilt_beta_rad for the surface "
              "(SkillContext.declared_tilts), so the guarded touch that follows crosses only "
              "the band the declared envelope leaves; the clearance also covers the rise of "
              "the tilted fixture top over the declared fault_hole_shift_m"),
        Param("mirror_tilt_rad", "float", 0.0, "after a probe that turned the face away from "
              "flat (ProbeTilt.pivot_margin_rad): the tip model assumes the in-hand tilt "
              "beyond the grasp pivot in the sense that probe recorded, the middle of the "
              "tilts from the pivot tilt up to this bound [rad] (Estimates.mirrored_tilt), so "
              "the move turns the tool to lay such a face flat and the next probe starts "
              "with its lowest corner inside the pivot (0: no such correction)",
              lo=0.0, hi=0.5),
        Param("mirror_estimate", "bool", False, "with mirror_tilt_rad: mirror the tilt "
              "estimate itself when it lies inside the pivot tilt and that lies below the "
              "bound, i.e. take the twin beyond the pivot (where the probe settles on the "
              "edge under the pivot, which reads as a small tilt of the other sense) after an "
              "estimate that did not lead into the bore"),
    )

    def initialise(self) -> None:
        """With ``reset_tip_model``: clears the tip model's tilt correction and the tilt estimate
        first; with ``mirror_tilt_rad`` and a recorded mirror sense, corrects the tip model for
        the mirrored tilt; then starts as every leaf does."""
        if self.context is not None:
            est = self.context.estimates
            if self.params["reset_tip_model"]:
                est.clear_tilt()
            bound = self.params["mirror_tilt_rad"]
            side = self.context.part.peg_side
            if (bound and self.params["mirror_estimate"] and est.tilt is not None
                    and 0.0 < abs(est.tilt[0]) < est.pivot_tilt(side) < bound):
                est.mirror_sense = -math.copysign(1.0, est.tilt[0])
            if bound and est.mirror_sense:
                est.apply_tilt(est.mirrored_tilt(side, bound), 0.0)
        super().initialise()

    def clearance_tilts(self) -> tuple[float, float]:
        """The tilts [rad] the goal's clearance covers: in the grasp and of the surface
        (``declared_tilts``: the scenario's declared bounds; else ``tilt_clearance_rad`` for
        both)."""
        if self.params["declared_tilts"]:
            return self.context.declared_tilts()
        tilt = float(self.params["tilt_clearance_rad"])
        return tilt, tilt

    def start(self, obs: Any) -> None:
        """Goal: ``offset_m`` off the detected axis at ``height_m`` (raised by the clearance
        of :meth:`clearance_tilts`), tool aligned with the detected hole frame; planned unless
        ``planned: false``."""
        off = self.params["offset_m"]
        height = self.params["height_m"]
        in_hand, surface = self.clearance_tilts()
        if in_hand or surface:
            side = self.context.part.peg_side
            height += (self.context.estimates.corner_drop(side, in_hand)
                       + side / 2.0 * math.sin(surface))
        if self.params["declared_tilts"]:
            # the fixture tilts about an axis through the true bore: a hole moved by up to the
            # declared shift puts the site that far off that axis, where the top rises by
            # shift sin(beta) (faults/hole_far: 47 mm at 0.15 rad, 7 mm; the approach struck
            # it at free-space speed, 76-87 N in one or two ticks)
            shift = float(self.context.part.scenario["fault_hole_shift_m"])
            height += shift * math.sin(surface)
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
        """Goal: ``lift_m`` up task z with the current orientation; planned unless ``planned:
        false`` or no lift."""
        self.goal_pos = obs.pos + np.array([0.0, 0.0, self.params["lift_m"]])
        self.goal_rot = obs.rot.copy()
        if self.params["planned"] and self.params["lift_m"] > 0:
            self.plan_move(obs.pos, obs.rot, self.goal_pos, self.goal_rot)

    def progress(self, obs: Any) -> Status:
        """SUCCESS once the position error is within ``tol_m``, else RUNNING."""
        e = float(np.linalg.norm(self.goal_pos - obs.pos))
        tol = self.params["tol_m"]
        self.feedback_message = f"lift error {e * 1e3:.2f} mm (tol {tol * 1e3:.2f})"
        return Status.SUCCESS if e <= self.params["tol_m"] else Status.RUNNING


SHIFTED_CENTER_SPEED = 0.03
"""The centring move's speed [m/s] (at the 40 N limit, slower in proportion below it) where
the scenario's declared hole shift lets the tilted fixture top rise above the move's end
(:meth:`CenterOverHole.start`): the move still runs under the blocked-move guard, but meets
the top slowly. At free-space speed it scraped along it at 58-62 N (faults/hole_far seeds
3000, 3009); the top rises at 0.15 rad, so at 30 mm/s the tip closes on it at 4.5 mm/s."""


@register("CenterOverHole")
class CenterOverHole(ReachPose):
    """Move the (corrected) tip to ``height_m`` above the entrance along the estimated bore
    axis, with the peg aligned to it: above the detected entrance, or above the one a search
    found (:meth:`~bt_assembly.skills.estimates.Estimates.entrance_offset`)."""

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
        """Goal: ``height_m`` above the entrance on the estimated bore axis, the peg along it; a
        planned move ends ``clearance_m`` higher, the rest runs under the contact lead limit.
        The plan is a free-space one, at :data:`SHIFTED_CENTER_SPEED` where
        :meth:`top_may_rise_above` its end."""
        est = self.context.estimates
        r, off = est.bore_rotation(), est.entrance_offset()
        goal = r @ (off + np.array([0.0, 0.0, self.params["height_m"]]))
        if self.params["planned"]:
            above = r @ (off + np.array([0.0, 0.0, self.params["height_m"]
                                         + self.params["clearance_m"]]))
            speed = None
            if self.top_may_rise_above(self.params["height_m"] + self.params["clearance_m"]):
                speed = speed_for_limit(SHIFTED_CENTER_SPEED, self.context.force_limit,
                                        PUSH_FULL_SPEED_N)
            self.plan_move(obs.pos, obs.rot, above, r, speed=speed)  # the goal: the plan's end
            self.move_free = True  # nothing is expected in the way: the blocked-move guard
        self.goal_pos, self.goal_rot = goal, r

    def top_may_rise_above(self, height: float) -> bool:
        """Whether the declared hole shift (``fault_hole_shift_m``) lets the fixture top,
        tilted by up to the declared ``tilt_beta_rad`` about the true bore, rise more than
        ``height`` [m] above the detected entrance where the move ends."""
        ctx = self.context
        shift = float(ctx.part.scenario["fault_hole_shift_m"])
        return shift * math.sin(ctx.declared_tilts()[1]) > height
