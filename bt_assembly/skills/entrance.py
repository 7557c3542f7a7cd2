"""The entrance: ``Engage`` pushes into the bore entrance with lateral compliance, and
``SpiralSearch`` searches for the entrance over the detector's error region. Speeds and
thresholds follow the part's force limit (:mod:`bt_assembly.skills.force_scaling`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import (
    CONTACT_FULL_SPEED_N,
    PUSH_FULL_SPEED_N,
    speed_for_limit,
    threshold_for_limit,
)
from bt_assembly.skills.registry import register
from bt_assembly.skills.touch import PushReading, contact_window

Status = py_trees.common.Status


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
        Param("grace_s", "float", 0.0, "time beyond the time-out while the peg is dropping "
              "in (:meth:`dropping`): an engage that would time out mid-drop runs on, at "
              "most this long [s] (0: none)", lo=0.0, hi=10.0),
        Param("grace_drop_m", "float", 0.0005, "below the entrance plane, a descent over the "
              "last grace_periods policy periods that counts as dropping in [m]", lo=1e-5,
              hi=0.01),
        Param("grace_periods", "int", 5, "policy periods the descent for grace_drop_m is "
              "measured over", lo=1, hi=100),
    )

    def __init__(self, name: str, **params: Any) -> None:
        super().__init__(name, **params)
        self.depths: deque[float] = deque(maxlen=self.params["grace_periods"] + 1)
        """Tip depth below the entrance plane after each period [m] (start() renews it)."""

    def start(self, obs: Any) -> None:
        """Goal: the current position with the peg along the estimated bore axis."""
        self.goal_rot = self.context.estimates.bore_rotation()
        self.goal_pos = obs.pos.copy()
        self.touched = False
        from bt_assembly.skills.context import CONTROL_HZ, POLICY_HZ  # lazily, as the touch

        ticks = contact_window(self.touch_threshold(), self.context.declared_noise_n())
        self.raw_touch = ticks == 1  # each period's last reading, as at the default noise
        self.pushes = PushReading(math.ceil(ticks * POLICY_HZ / CONTROL_HZ))
        self.depths = deque(maxlen=self.params["grace_periods"] + 1)  # the leaf's current value

    def dropping(self) -> bool:
        """Whether the peg is dropping in: its tip lies below the entrance plane and went
        ``grace_drop_m`` deeper over the last ``grace_periods`` periods. A time-out then
        would hand the fallback a peg half in the bore, and its lift out pulls on the walls."""
        d = self.depths
        return (len(d) == d.maxlen and d[-1] > 0.0
                and d[-1] - d[0] >= self.params["grace_drop_m"])

    def contact_limits(self, base: CommandLimits) -> CommandLimits:
        """The leaf's own lead limits until the chamfer is touched (``touch_n``), the controller's
        ``base`` limits after."""
        if self.touched:
            return base
        return super().contact_limits(base)

    def touch_threshold(self) -> float:
        """The push [N] that counts as touching the chamfer: ``touch_n``, at most 0.6 of the
        set-point scale."""
        return threshold_for_limit(self.params["touch_n"], self.context.force_limit, 0.6)

    def touch_push(self, obs: Any) -> float:
        """The push [N] the touch test reads at a period's end: ``obs``'s, or under a declared
        force noise the mean over the last periods' mean pushes that span
        :func:`~bt_assembly.skills.touch.contact_window` ticks (0 until that many)."""
        if self.raw_touch:
            return -float(obs.wrench[2])
        return self.pushes.add(-float(self.context.period.wrench_mean[2]))

    def lead_factor(self) -> float:
        """Until the chamfer is touched: the lead scaled by ``force_limit_n /
        PUSH_FULL_SPEED_N`` below that limit, since the descent ends on the chamfer in one
        tick's impact in proportion to its speed, as the push's wedging does (about 3.4 N per
        mm/s for a 15 mm peg); after it, :meth:`fragile_factor`'s."""
        if self.touched or not self.FRAGILE_LEAD or self.context is None:
            return self.fragile_factor()
        return speed_for_limit(1.0, self.context.force_limit, PUSH_FULL_SPEED_N)

    def time_allowed(self) -> float:
        """``timeout_s``, stretched for a fragile part as much as its lead limit is scaled
        down (:meth:`ControlAction.fragile_factor`): the descent is that much slower; and
        ``grace_s`` more while the peg is :meth:`dropping` in."""
        allowed = float(self.params["timeout_s"]) / self.fragile_factor()
        return allowed + float(self.params["grace_s"]) if self.dropping() else allowed

    def progress(self, obs: Any) -> Status:
        """SUCCESS at ``engage_depth_m`` (latching the align goal in the context), else RUNNING."""
        if self.params["touch_n"] and self.touch_push(obs) >= self.touch_threshold():
            self.touched = True
        depth = -float(obs.pos[2])
        self.depths.append(depth)
        self.feedback_message = (f"depth {depth * 1e3:.2f} mm (engaged at "
                                 f"{self.params['engage_depth_m'] * 1e3:.2f})")
        if depth >= self.params["engage_depth_m"]:
            self.context.estimates.align_goal = (obs.pos.copy(), obs.rot.copy())
            return Status.SUCCESS
        return Status.RUNNING


@register("SpiralSearch")
class SpiralSearch(ControlAction):
    """Search for the entrance over the detector's error region: the tip follows an
    Archimedean spiral ``r = pitch * theta / (2 pi)`` about the detected bore axis at
    ``speed_m_s`` along the path, under motion control on x, y and force control on z (the
    gain set's ``f_des`` presses the peg on the fixture top), until the tip drops
    ``drop_m`` below the surface it slides on (:meth:`drop`; it found the chamfer: SUCCESS,
    and the place is kept as the found entrance) or the spiral passes
    ``max_radius_m`` (FAILURE). The pitch must stay below the capture width (chamfer plus
    clearance), or the spiral can step over the entrance."""

    DEFAULT_GAINS = "search"
    FRAGILE_PUSH = True
    dwell = 0  # policy periods held over a dip so far (start() resets it)
    PARAMS = COMMON + (
        Param("pitch_m", "float", 0.0008, "distance between spiral turns [m]", lo=1e-4,
              hi=0.01),
        Param("capture_pitch_frac", "float", 0.0, "cap the pitch at this fraction of the "
              "part's capture width (the hole's chamfer plus its radial clearance): a wider "
              "pitch can step over the entrance (0: pitch_m as given)", lo=0.0, hi=1.0),
        Param("max_radius_m", "float", 0.003, "search radius [m]", lo=1e-4, hi=0.02),
        Param("speed_m_s", "float", 0.012, "speed along the spiral [m/s] (scaled by "
              "force_limit_n / 20 N below 20 N)", lo=1e-4, hi=0.1),
        Param("drop_m", "float", 0.0006, "drop below the surface the spiral slides on, along "
              "the estimated bore axis, that counts as found [m]", lo=0.0, hi=0.01),
        Param("drop_ticks", "int", 12, "control ticks (500 Hz) the tip height is averaged "
              "over for the drop test", lo=1, hi=100),
        Param("surface_periods", "int", 20, "policy periods the spiral moved on whose median "
              "height is the surface, the drop's reference", lo=1, hi=1000),
        Param("dwell_m", "float", 0.00015, "drop at which the spiral holds its place (until the "
              "drop is certain or passes off) [m]", lo=0.0, hi=0.01),
        Param("max_dwell_periods", "int", 8, "policy periods the spiral holds in a row at "
              "most", lo=0, hi=1000),
        Param("dwell_gains", "str", "engage", "gain set while the spiral holds: lateral "
              "compliance, so the chamfer's slope can centre the dipping peg"),
    )

    def start(self, obs: Any) -> None:
        """Starts the spiral one turn out (radius ``pitch_m``), along the estimated bore axis;
        clears the drop measurement."""
        self.goal_rot = self.context.estimates.bore_rotation()
        self.axis = self.goal_rot[:, 2].copy()  # the estimated bore axis, task frame
        self.pitch = self.pitch_for_part()
        self.theta = 2 * math.pi  # one turn out: r = pitch
        self.goal_pos = self._point(obs.pos[2])
        self.recent: deque[float] = deque(maxlen=self.params["drop_ticks"])
        self.surface: deque[float] = deque(maxlen=self.params["surface_periods"])
        self.period_sum, self.period_n = 0.0, 0
        self.dwell = 0

    def gains(self) -> HybridGains:
        """The leaf's gain set; ``dwell_gains`` while the spiral holds over a dip."""
        if self.dwell:
            return self.gain_set(self.params["dwell_gains"], "dwell_gains")
        return super().gains()

    def pitch_for_part(self) -> float:
        """The spiral's pitch [m]: ``pitch_m``, at most ``capture_pitch_frac`` times the part's
        capture width (chamfer plus radial clearance) when that is set."""
        p = self.params
        frac = p["capture_pitch_frac"]
        if not frac:
            return float(p["pitch_m"])
        part = self.context.part
        return min(float(p["pitch_m"]), frac * (part.chamfer + part.clearance))

    def _point(self, z: float) -> np.ndarray:
        r = self.pitch * self.theta / (2 * math.pi)
        return self.goal_rot @ np.array([r * math.cos(self.theta), r * math.sin(self.theta),
                                         0.0]) + np.array([0.0, 0.0, z])

    def drop(self) -> float:
        """How far [m] the tip has dropped below the surface, along the estimated bore axis:
        the median of the mean heights of the last ``surface_periods`` periods the spiral
        moved on less the mean over the last ``drop_ticks`` control ticks (0 before the first
        period and until that window is full). Heights along the axis, not task z: on a
        tilted fixture the tip's task z changes by up to ``radius * sin(beta)`` around the
        spiral. Means over ticks, not one tick: one tick's tip height carries the joint
        noise, which must stay well below ``drop_m``. A median over recent periods, not the
        whole search: the surface height drifts slowly during a search (the bore axis
        estimate's error around the spiral, the peg creeping in the grasp), so the
        reference must be recent."""
        if not self.surface or len(self.recent) < (self.recent.maxlen or 0):
            return 0.0
        return float(np.median(self.surface)) - float(np.mean(self.recent))

    def guard(self, obs: Any) -> bool:
        """True once the tip has dropped ``drop_m`` (:meth:`drop`, checked at 500 Hz)."""
        h = float(self.axis @ obs.pos)
        self.recent.append(h)
        self.period_sum += h
        self.period_n += 1
        return self.drop() >= self.params["drop_m"]

    def progress(self, obs: Any) -> Status:
        """SUCCESS when the tip has dropped ``drop_m``, FAILURE past ``max_radius_m``, else RUNNING
        with the goal advanced one period along the spiral at the path speed, or, once the tip
        has dropped ``dwell_m``, held where it is for ``max_dwell_periods`` periods (0: never):
        passing over the entrance, the peg dips into the chamfer for a few periods, and
        a spiral that moves on drags it out again before the drop is certain."""
        from bt_assembly.skills.context import POLICY_HZ  # lazily: loading trees skips MuJoCo

        p = self.params
        r = self.pitch * self.theta / (2 * math.pi)
        drop = self.drop()
        self.feedback_message = (f"spiral radius {r * 1e3:.2f} mm (max "
                                 f"{p['max_radius_m'] * 1e3:.2f}), drop {drop * 1e3:.2f} mm "
                                 f"(found at {p['drop_m'] * 1e3:.2f})")
        if drop >= p["drop_m"]:
            # later centring moves (a re-probe's) aim here, not at the detected entrance
            self.context.estimates.found_entrance = (self.goal_rot.T @ obs.pos)[:2].copy()
            return Status.SUCCESS
        period_mean = self.period_sum / max(self.period_n, 1)
        self.period_sum, self.period_n = 0.0, 0
        # a hold, once started, runs its max_dwell_periods unless the drop becomes certain
        if self.dwell < p["max_dwell_periods"] and (self.dwell or drop >= p["dwell_m"]):
            self.dwell += 1
            if self.dwell == 1:  # hold where it dipped, not at the next spiral point
                self.goal_pos = obs.pos.copy()
            self.feedback_message += (f"; holding: drop above {p['dwell_m'] * 1e3:.2f} mm "
                                      f"({self.dwell}/{p['max_dwell_periods']} periods)")
            return Status.RUNNING
        if not self.dwell:
            self.surface.append(period_mean)
        self.dwell = 0
        if r > p["max_radius_m"]:
            self.feedback_message = "no entrance found: " + self.feedback_message
            return Status.FAILURE
        # the peg meets the chamfer's edge sideways when it drops
        speed = speed_for_limit(p["speed_m_s"], self.context.force_limit, CONTACT_FULL_SPEED_N)
        self.theta += speed / POLICY_HZ / max(r, 1e-4)
        self.goal_pos = self._point(float(obs.pos[2]))
        return Status.RUNNING
