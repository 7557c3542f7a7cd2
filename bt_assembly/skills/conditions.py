"""Condition leaves: predicates over the controller's view of the world.

Each returns SUCCESS when it holds and FAILURE otherwise, with ``feedback_message`` giving
actual and expected values. They read *measured* quantities (noisy joints, tared wrench,
the controller's tip model), except :class:`PegGrasped`, which reads the in-hand peg pose as a
simulated in-hand slip sensor would, and :class:`SimHealthy`, which reads the simulator state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bt_assembly.config import Param
from bt_assembly.skills.base import ConditionBehaviour
from bt_assembly.skills.registry import register


def _obs(ctx):  # type: ignore[no-untyped-def]
    return ctx.loop.last_obs if ctx.loop.last_obs is not None else ctx.loop.observe()


def _above_entrance(o: Any, radius: float, min_height: float) -> tuple[bool, float]:
    """Whether the tip is within ``radius`` [m] of the detected axis and at least
    ``min_height`` [m] above the entrance, and its distance from the axis [m]."""
    r = float(np.hypot(o.pos[0], o.pos[1]))
    return r <= radius and o.pos[2] >= min_height, r


@register("PegGrasped")
class PegGrasped(ConditionBehaviour):
    """The peg is still where the grasp put it (slip detection)."""

    PARAMS = (
        Param("max_slip_m", "float", 0.004, "allowed in-hand translation [m]", lo=0.0, hi=0.05),
        Param("max_rot_rad", "float", 0.12, "allowed in-hand rotation [rad]", lo=0.0, hi=1.0),
    )

    def evaluate(self) -> tuple[bool, str]:
        """The in-hand peg pose against its pose when the run started: position slip [m] and
        rotation [rad], each within its limit."""
        ctx = self.context
        slip = ctx.estimates.in_hand_slip()
        ang = ctx.estimates.in_hand_turn()
        ok = slip <= self.params["max_slip_m"] and ang <= self.params["max_rot_rad"]
        return ok, (f"in-hand slip {slip * 1e3:.2f} mm (max {self.params['max_slip_m'] * 1e3:.2f}"
                    f"), rotation {ang:.3f} rad (max {self.params['max_rot_rad']:.3f})")


@register("GripHolds")
class GripHolds(ConditionBehaviour):
    """The grasp holds: the in-hand slip that lasts (the slip sensor's reading held for
    :data:`~bt_assembly.skills.estimates.SLIP_HOLD_S`) stands at most ``max_slip_m`` above the
    settled grasp's (:class:`~bt_assembly.skills.estimates.SlipEstimate`). A loosening grip
    shows as a growing slip long before :class:`PegGrasped`'s bound; as an invariant it stops
    the robot before the peg is lost."""

    PARAMS = (
        Param("max_slip_m", "float", 0.001, "allowed lasting in-hand slip beyond the "
              "settled grasp [m]", lo=0.0, hi=0.05),
        Param("max_fast_slip_m", "float", 0.0, "in-hand slip [m] that stops the robot on the "
              "control tick it is reached (the skill context watches it at 500 Hz; above the "
              "grasp's elastic give; 0: no watch)", lo=0.0, hi=0.05),
    )

    def evaluate(self) -> tuple[bool, str]:
        """The per-tick watch's trip (``max_fast_slip_m``), else the lasting slip's growth
        against ``max_slip_m``."""
        slip = self.context.estimates.slip
        fast = self.params["max_fast_slip_m"]
        if fast and (not slip.fast_m or fast < slip.fast_m):
            slip.fast_m = fast  # the context watches the tightest GripHolds' threshold
        if slip.fast_trip is not None:
            t, s = slip.fast_trip
            return False, (f"in-hand slip {s * 1e3:.2f} mm at t = {t:.3f} s (max "
                           f"{slip.fast_m * 1e3:.2f}): the grip is giving way")
        grow = slip.growth
        lim = self.params["max_slip_m"]
        text = (f"lasting in-hand slip {grow * 1e3:.2f} mm beyond the settled grasp (max "
                f"{lim * 1e3:.2f})")
        return grow <= lim, text if grow <= lim else text + ": the grip is loosening"


@register("AboveHole")
class AboveHole(ConditionBehaviour):
    """The tip is above the detected entrance, within ``radius_m`` of its axis."""

    PARAMS = (
        Param("radius_m", "float", 0.008, "lateral radius [m]", lo=0.0, hi=0.1),
        Param("min_height_m", "float", 0.0, "minimum tip height above the entrance [m]",
              lo=-0.01, hi=0.2),
    )

    def evaluate(self) -> tuple[bool, str]:
        """The tip's distance from the detected axis and its height above the entrance (task
        frame)."""
        o = _obs(self.context)
        ok, r = _above_entrance(o, self.params["radius_m"], self.params["min_height_m"])
        return ok, (f"tip {r * 1e3:.2f} mm off axis (max {self.params['radius_m'] * 1e3:.2f}), "
                    f"height {o.pos[2] * 1e3:.2f} mm (min {self.params['min_height_m'] * 1e3:.2f})")


@register("ClearToAlign")
class ClearToAlign(ConditionBehaviour):
    """Nothing to retreat from: the tip is where Align may start (above the detected
    entrance, within ``radius_m`` of its axis and at least ``min_height_m`` high, as
    :class:`AboveHole`), or the peg is already ``in_bore_m`` deep in the bore (Align has done
    its work; its own post-condition decides whether it runs again). False after an
    interrupt left the tip elsewhere, e.g. on the probing site: the post-condition of a
    retreat skill."""

    PARAMS = (
        Param("radius_m", "float", 0.008, "lateral radius [m]", lo=0.0, hi=0.1),
        Param("min_height_m", "float", 0.002, "minimum tip height above the entrance [m]",
              lo=-0.01, hi=0.2),
        Param("in_bore_m", "float", 0.003, "depth that counts as in the bore [m]", lo=0.0,
              hi=0.05),
    )

    def evaluate(self) -> tuple[bool, str]:
        """Above the entrance as :class:`AboveHole`, or ``in_bore_m`` deep within ``radius_m`` of
        the axis."""
        o = _obs(self.context)
        p = self.params
        above, r = _above_entrance(o, p["radius_m"], p["min_height_m"])
        in_bore = -float(o.pos[2]) >= p["in_bore_m"] and r <= p["radius_m"]
        return above or in_bore, (
            f"tip {r * 1e3:.2f} mm off axis (max {p['radius_m'] * 1e3:.2f}), height "
            f"{o.pos[2] * 1e3:.2f} mm (above {p['min_height_m'] * 1e3:.2f}, or in the bore "
            f"below {-p['in_bore_m'] * 1e3:.2f})")


@register("Aligned")
class Aligned(ConditionBehaviour):
    """C_post(Align) = C_pre(Insert): the peg has entered the bore (position goal: tip at
    least ``engage_depth_m`` below the entrance) and is not side-loaded (force goal: lateral
    force and tilting torque below their limits)."""

    PARAMS = (
        Param("engage_depth_m", "float", 0.003, "position goal: depth below the entrance [m]",
              lo=0.0, hi=0.05),
        Param("pos_tol_m", "float", 0.005, "position goal: tip distance from the detected "
              "bore axis [m]", lo=0.0, hi=0.05),
        Param("max_lateral_force_n", "float", 12.0, "force goal: lateral force [N]", lo=0.0,
              hi=100.0),
        Param("max_torque_nm", "float", 0.6, "force goal: tilting torque [N m]", lo=0.0,
              hi=10.0),
    )

    def evaluate(self) -> tuple[bool, str]:
        """Depth, distance from the axis, lateral force and tilting torque of the observation (task
        frame) against their limits."""
        o = _obs(self.context)
        depth = -float(o.pos[2])
        off = float(np.hypot(o.pos[0], o.pos[1]))
        f_lat = float(np.hypot(o.wrench[0], o.wrench[1]))
        tau = float(np.hypot(o.wrench[3], o.wrench[4]))
        p = self.params
        ok = (depth >= p["engage_depth_m"] and off <= p["pos_tol_m"]
              and f_lat <= p["max_lateral_force_n"] and tau <= p["max_torque_nm"])
        return ok, (f"depth {depth * 1e3:.2f} mm (min {p['engage_depth_m'] * 1e3:.2f}), off axis "
                    f"{off * 1e3:.2f} mm (max {p['pos_tol_m'] * 1e3:.2f}), lateral "
                    f"force {f_lat:.1f} N (max {p['max_lateral_force_n']:.1f}), torque "
                    f"{tau:.2f} N m (max {p['max_torque_nm']:.2f})")


@register("FlatContact")
class FlatContact(ConditionBehaviour):
    """At first contact with the fixture top (task z = 0 plane, whose height the detector
    reports exactly) the tip is within the height that a peg tilted by at most
    ``max_tilt_rad`` in the grasp and against the fixture could hold it: the lowest edge of
    a square face of side ``s`` tilted by ``a`` and ``b`` lies about ``s/2 (sin a + sin b)``
    below its centre. A low contact means both tilts are small, so the skill may engage
    without probing them. Reads the measured tip height (kinematics) and the declared peg
    side."""

    PARAMS = (
        Param("max_tilt_rad", "float", 0.02, "largest in-hand and fixture tilt that counts as "
              "small [rad]", lo=0.0, hi=0.3),
        Param("margin_m", "float", 0.0003, "allowance for the contact's penetration, the "
              "joint noise and how far the settled grasp leaves the peg out of the hand "
              "beyond the nominal tip model (a property of the gripper) [m]",
              lo=0.0, hi=0.005),
        Param("max_admitted_rad", "float", 0.0, "the test bounds the tilts only for a face "
              "wide enough: a face of side s lets the height limit admit in-hand tilts up to "
              "asin(limit / (s / 2)); when that exceeds this bound and the scenario declares "
              "in-hand tilts beyond max_tilt_rad, a low contact says nothing of the tilt and the "
              "test fails (the tree probes) [rad] (0: no check)", lo=0.0, hi=1.6),
    )

    def admitted_tilt(self, side: float, limit: float) -> float:
        """The largest in-hand tilt [rad] whose lowest edge stays within ``limit`` [m] of the
        centre of a face of side ``side`` [m]: ``asin(limit / (side / 2))``, pi / 2 for a
        face too small to reach it."""
        return float(np.arcsin(min(1.0, limit / max(side / 2, 1e-9))))

    def evaluate(self) -> tuple[bool, str]:
        """The tip height (task z) against ``peg_side sin(max_tilt_rad) + margin_m``; with
        ``max_admitted_rad``, false for a face too small for that height to bound the
        declared in-hand tilts (:meth:`admitted_tilt`)."""
        ctx = self.context
        o = _obs(ctx)
        side = ctx.part.peg_side
        p = self.params
        limit = side * float(np.sin(p["max_tilt_rad"])) + p["margin_m"]
        bound = p["max_admitted_rad"]
        if bound and ctx.declared_tilts()[0] > p["max_tilt_rad"]:
            admitted = self.admitted_tilt(side, limit)
            if admitted > bound:
                return False, (f"a {side * 1e3:.1f} mm face admits in-hand tilts up to "
                               f"{admitted:.3f} rad within the {limit * 1e3:.2f} mm height "
                               f"limit (max {bound:.3f}): the contact height cannot bound "
                               "the tilt")
        h = float(o.pos[2])
        return h <= limit, (f"contact height {h * 1e3:.2f} mm (max {limit * 1e3:.2f} for tilts "
                            f"up to {p['max_tilt_rad']:.3f} rad)")


@register("ProbeTurnedAway")
class ProbeTurnedAway(ConditionBehaviour):
    """The last probe turned the peg face away from flat (``ProbeTilt.pivot_margin_rad``):
    the estimates hold the sense of an in-hand tilt whose lowest corner lies beyond the grasp
    pivot, for a mirrored re-probe (``Approach.mirror_tilt_rad``)."""

    PARAMS = ()

    def evaluate(self) -> tuple[bool, str]:
        """Whether a mirror sense is recorded."""
        sense = self.context.estimates.mirror_sense
        if sense:
            return True, (f"the probe turned the face away from flat (in-hand tilt sense "
                          f"{sense:+.0f})")
        return False, "no probe turned the face away from flat"


@register("Inserted")
class Inserted(ConditionBehaviour):
    """C_post(Insert): the tip is at the depth goal (within ``tol_m``).

    The depth is the kinematic tip's less the axial in-hand slip the slip sensor reads
    (:meth:`~bt_assembly.skills.estimates.Estimates.tip_depth`): a peg pushed back into a
    loosening grasp stays short of the goal while the arm goes on, and must not count as
    inserted (``correct_slip: false`` gives the kinematic depth alone)."""

    PARAMS = (
        Param("depth_m", "float", 0.0, "depth goal [m]; 0 takes the scenario's insert_depth_m",
              lo=0.0, hi=0.1),
        Param("tol_m", "float", 0.001, "tolerance [m]", lo=0.0, hi=0.01),
        Param("correct_slip", "bool", True, "correct the kinematic depth by the in-hand slip"),
    )

    def goal(self) -> float:
        """The depth goal [m]: ``depth_m`` when set, else the episode's sampled insertion depth."""
        d = self.params["depth_m"]
        return float(d) if d > 0 else self.context.part.insert_depth

    def evaluate(self) -> tuple[bool, str]:
        """The slip-corrected tip depth (or the kinematic one) against :meth:`goal` less
        ``tol_m``."""
        o = _obs(self.context)
        kin = -float(o.pos[2])
        depth = self.context.estimates.tip_depth(o) if self.params["correct_slip"] else kin
        slip = kin - depth
        need = self.goal() - self.params["tol_m"]
        return depth >= need, (f"depth {depth * 1e3:.2f} mm (goal >= {need * 1e3:.2f}; "
                               f"kinematic {kin * 1e3:.2f} mm, in-hand slip "
                               f"{slip * 1e3:.2f} mm)")


@register("ForceBelowLimit")
class ForceBelowLimit(ConditionBehaviour):
    """The median measured contact force over the last policy period is below the limit.

    The median, not the mean or the maximum: an isolated F/T spike (a glitch of one or a
    few samples) must not stop the robot, while a real contact force above the limit for
    more than half a period (6 ms) trips it in that period."""

    PARAMS = (Param("limit_n", "float", 0.0, "force limit [N]; 0 takes the scenario's "
                    "force_limit_n", lo=0.0, hi=500.0),)

    def evaluate(self) -> tuple[bool, str]:
        """The last period's median contact force against ``limit_n`` (0: the scenario's
        ``force_limit_n``)."""
        ctx = self.context
        lim = self.params["limit_n"] or ctx.force_limit
        f = ctx.period.force_median
        return f < lim, f"contact force {f:.1f} N (period median; limit {lim:.1f})"


DEFAULT_ABOVE_M = 0.1
"""The workspace box's ceiling above the entrance [m] when the scenario's starts are lower
(:class:`InWorkspace`)."""


@register("InWorkspace")
class InWorkspace(ConditionBehaviour):
    """The tip stays in a box around the detected hole (task frame)."""

    PARAMS = (
        Param("lateral_m", "float", 0.06, "half-width [m]", lo=0.0, hi=1.0),
        Param("below_m", "float", 0.0, "lowest point below the entrance [m]; 0: the "
              "scenario's deepest depth goal plus 25 mm", lo=0.0, hi=1.0),
        Param("above_m", "float", 0.0, "highest point above the entrance [m]; 0: 100 mm, or "
              "the scenario's highest start plus its headroom (WORKSPACE_HEADROOM_M, 25 mm) "
              "where that is higher", lo=0.0, hi=1.0),
    )

    def box(self, scenario: Any) -> dict[str, float]:
        """The box for ``scenario`` (a :class:`~bt_assembly.sim.scenario.Scenario`):
        ``lateral_m``, ``below_m`` and ``above_m`` [m], the derived defaults filled in."""
        from bt_assembly.config import as_range
        from bt_assembly.sim.scenario import WORKSPACE_HEADROOM_M

        p = {k: float(self.params[k]) for k in ("lateral_m", "below_m", "above_m")}
        if not p["below_m"]:
            p["below_m"] = float(as_range(scenario["insert_depth_m"])[1]) + 0.025
        if not p["above_m"]:
            p["above_m"] = max(DEFAULT_ABOVE_M, float(as_range(scenario["start_height_m"])[1])
                               + WORKSPACE_HEADROOM_M)
        return p

    def evaluate(self) -> tuple[bool, str]:
        """The tip (task frame) inside the box of ``lateral_m``, ``above_m`` and ``below_m``
        (:meth:`box`: 0 takes the deepest insertion goal plus 25 mm, and 100 mm or the highest
        declared start plus its headroom)."""
        o = _obs(self.context)
        p = self.box(self.context.part.scenario)
        lat = float(max(abs(o.pos[0]), abs(o.pos[1])))
        ok = lat <= p["lateral_m"] and -p["below_m"] <= o.pos[2] <= p["above_m"]
        return ok, (f"tip at ({o.pos[0] * 1e3:.1f}, {o.pos[1] * 1e3:.1f}, {o.pos[2] * 1e3:.1f}) mm"
                    f" (box +-{p['lateral_m'] * 1e3:.0f} mm, z in [-{p['below_m'] * 1e3:.0f}, "
                    f"{p['above_m'] * 1e3:.0f}] mm)")


@register("WithinTimeBudget")
class WithinTimeBudget(ConditionBehaviour):
    """Simulated time is within the budget."""

    PARAMS = (Param("budget_s", "float", 0.0, "budget [s]; 0 takes the scenario's "
                    "time_budget_s", lo=0.0, hi=3600.0),)

    def evaluate(self) -> tuple[bool, str]:
        """Simulated time against ``budget_s`` (0: the scenario's ``time_budget_s``)."""
        ctx = self.context
        b = self.params["budget_s"] or ctx.time_budget
        return ctx.sim_time <= b, f"time {ctx.sim_time:.2f} s (budget {b:.2f} s)"


@register("SimHealthy")
class SimHealthy(ConditionBehaviour):
    """No NaN/Inf or MuJoCo instability in the physics, and finite observations."""

    def evaluate(self) -> tuple[bool, str]:
        """No recorded physics failure and a finite last observation (pose and wrench)."""
        ctx = self.context
        if ctx.sim_error is not None:
            return False, f"simulation unhealthy: {ctx.sim_error} (expected healthy)"
        o = ctx.loop.last_obs
        if o is not None and not (np.isfinite(o.pos).all() and np.isfinite(o.wrench).all()):
            return False, "non-finite observation (expected finite)"
        return True, "simulation healthy"


@register("NotJammed")
class NotJammed(ConditionBehaviour):
    """The tip made at least ``min_progress_m`` of depth progress in the last ``window_s``
    (false means jammed)."""

    PARAMS = (
        Param("window_s", "float", 1.5, "look-back window [s]", lo=0.05, hi=60.0),
        Param("min_progress_m", "float", 0.0005, "required depth progress [m]", lo=0.0,
              hi=0.05),
    )

    def evaluate(self) -> tuple[bool, str]:
        """The depth gained over the last ``window_s`` of the depth trace against
        ``min_progress_m``; holds while the trace is shorter than the window."""
        trace = self.context.log.depth_trace
        if not trace or trace[-1][0] - trace[0][0] < self.params["window_s"]:
            return True, "not enough history (expected progress)"
        t_now, d_now = trace[-1]
        past = [d for t, d in trace if t <= t_now - self.params["window_s"]]
        if not past:
            return True, "not enough history"
        prog = d_now - past[-1]
        ok = prog >= self.params["min_progress_m"]
        return ok, (f"depth progress {prog * 1e3:.2f} mm in {self.params['window_s']:.1f} s "
                    f"(min {self.params['min_progress_m'] * 1e3:.2f})")
