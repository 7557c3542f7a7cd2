"""The contact action leaves: touch, probe, search and insert under force control.

``MakeContact`` (a guarded descent until the push is felt), ``ProbeTilt`` (press the peg face
flat on the fixture and read the in-hand and fixture tilts from the rotation this took),
``Engage`` (push into the entrance with lateral compliance), ``SpiralSearch`` (search the
entrance over the detector's error region) and ``Push`` (the insertion's align-to-insert
blend). Their set-points, thresholds and speeds follow the part's force limit
(:mod:`bt_assembly.skills.force_scaling`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains, rotation_error
from bt_assembly.sim.rotations import tilt_from_rotation
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import (
    CONTACT_FULL_SPEED_N,
    PUSH_FULL_SPEED_N,
    speed_for_limit,
    threshold_for_limit,
)
from bt_assembly.skills.planned_move import Plan
from bt_assembly.skills.registry import register

Status = py_trees.common.Status


def with_f_des(g: HybridGains, changes: dict[int, float]) -> HybridGains:
    """``g`` with the wrench set-point components ``{axis: value}`` replaced."""
    f_des = g.f_des.copy()
    for axis, value in changes.items():
        f_des[axis] = value
    return HybridGains(g.kp_x, g.kp_f, g.sigma, f_des)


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
        Param("stall_s", "float", 0.1, "a soft landing counts as contact too: a planned "
              "descent whose tip, over the last stall_s, came down less than a quarter of "
              "the plan's way while the push averaged at least a third of detect_n (a light "
              "corner contact below detect_n, which the lead limit then holds there) [s]; "
              "tested from 2 stall_s into the descent, once the approach's settling has "
              "passed (0: off)", lo=0.0, hi=1.0),
    )

    def start(self, obs: Any) -> None:
        """Holds the pose and, with ``speed_m_s``, plans the descent of ``travel_m`` along task z at
        that speed (slowed for a fragile part)."""
        super().start(obs)
        self.above = 0
        self.touched = False
        self.stalled = False
        v = speed_for_limit(self.params["speed_m_s"], self.context.force_limit,
                            CONTACT_FULL_SPEED_N)
        from bt_assembly.skills.context import CONTROL_HZ  # lazily: loading trees skips MuJoCo

        self.speed, self.tick_s = v, 1.0 / CONTROL_HZ
        n = max(2, round(self.params["stall_s"] * CONTROL_HZ))
        self.recent: deque[tuple[float, float]] = deque(maxlen=n)
        self.ticks = 0
        if v > 0:
            target = obs.pos - np.array([0.0, 0.0, self.params["travel_m"]])
            self.plan_move(obs.pos, obs.rot, target, obs.rot, speed=v)
            # Room for the plan's servo-lag feed-forward (tau * a while it accelerates) above
            # the usual 2 v: capped at 2 v, the reference builds the lead of tau * v that the
            # servos need for speed v only at v, and the tip reaches v after about tau
            # (measured: 0.15 s more per touch). The lead limit still bounds the servo force
            # on contact.
            f = self.context.gains.free_space
            self.move_limits = replace(self.move_limits,
                                       v_max=self.move_limits.v_max + f.servo_lag_s * f.a_max)

    def gains(self) -> HybridGains:
        """The gain set's, except during a planned descent before contact: no force set-point
        on the descent axis (task z). The force law would otherwise add its free-space push
        (``kp_f * f_des``, 12 mm/s with the ``contact`` set) to the planned speed, and the
        tip would meet the surface faster than ``speed_m_s`` (measured: 9-10 mm/s at the
        contact of a 6.5 mm/s descent). With no set-point the force law only yields to a
        measured push, and the plan alone sets the speed at contact."""
        g = super().gains()
        if not self.params["speed_m_s"] or getattr(self, "touched", True) or g.f_des[2] == 0.0:
            return g
        return self.derived("descent", (id(g),), lambda: with_f_des(g, {2: 0.0}))

    def detect_n(self) -> float:
        """The detection threshold [N]: ``detect_n``, at most 0.6 of the set-point scale."""
        return threshold_for_limit(self.params["detect_n"], self.context.force_limit, 0.6)

    def _contact(self, obs: Any) -> bool:
        return (-float(obs.wrench[2]) >= self.detect_n()
                or -float(obs.pos[2]) >= self.params["drop_depth_m"])

    def _stalled(self, obs: Any) -> bool:
        """The soft-landing test of ``stall_s`` on this tick's sample (see the parameter)."""
        self.ticks += 1
        self.recent.append((float(obs.pos[2]), -float(obs.wrench[2])))
        n = self.recent.maxlen or 0
        if not self.params["stall_s"] or self.ticks < 2 * n:
            return False
        z = np.array([s[0] for s in self.recent])
        half = n // 2
        came_down = float(z[:half].mean() - z[n - half:].mean())  # over n - half ticks
        planned = self.speed * (n - half) * self.tick_s
        push = float(np.mean([s[1] for s in self.recent]))
        return came_down < 0.25 * planned and push >= self.detect_n() / 3.0

    def guard(self, obs: Any) -> bool:
        """The 500 Hz contact test of a planned descent: on ``confirm_ticks`` consecutive ticks of
        contact, or on a soft landing (``stall_s``), the joint reference is snapped to the
        measured joints and the goal to the measured pose, and the period ends. Never true for
        the force law's descent."""
        if not self.params["speed_m_s"]:
            return False  # the force law's descent: contact is tested once per period
        self.above = self.above + 1 if self._contact(obs) else 0
        if not self.touched and self.above < self.params["confirm_ticks"] and self._stalled(obs):
            self.stalled = True
            self.above = self.params["confirm_ticks"]
        if self.above >= self.params["confirm_ticks"] and not self.touched:
            self.touched = True
            self.context.loop.freeze_reference(obs.q)  # no lead left to push: no transient
            self.move = None
            self.goal_pos = obs.pos.copy()
        return self.touched

    def progress(self, obs: Any) -> Status:
        """SUCCESS once contact was felt (by the guard, or at the period's end), else RUNNING."""
        push = -float(obs.wrench[2])
        depth = -float(obs.pos[2])
        self.feedback_message = (f"push {push:.1f} N (contact at {self.detect_n():.1f}), "
                                 f"depth {depth * 1e3:.2f} mm")
        if self.stalled:
            self.feedback_message += " (a soft landing: the descent stalled)"
        if self.touched or self._contact(obs):
            return Status.SUCCESS
        return Status.RUNNING


KICK_SETTLE_FRAC = 0.8
"""The largest edge kick of :class:`ProbeTilt` as a fraction of its settle test's torque limit
(the kick stays on once the face lands, so the settled torque is about the kick)."""


@register("ProbeTilt")
class ProbeTilt(ControlAction):
    """Compliant probing of the angular misalignment: press the peg on the fixture with
    force control on z and torque nulling on the tilt axes (and lateral compliance), until
    the peg face lies flat (tilting torque and rate settle). The rotation this took, read
    from forward kinematics, is split into the in-hand tilt (about the pad normal) and the
    fixture tilt; the first corrects the controller's tip model."""

    DEFAULT_GAINS = "probe"
    kick: np.ndarray | None = None  # the edge kick's torque (2,) [N m], task x, y (reset on start)
    PARAMS = COMMON + (
        Param("max_torque_nm", "float", 0.15, "settled tilting torque [N m]", lo=0.0, hi=5.0),
        Param("max_torque_frac", "float", 0.5, "settled tilting torque as a fraction of the "
              "torque of an edge contact (push x peg side / 2): a face on an edge carries "
              "that torque, a flat face almost none", lo=0.0, hi=1.0),
        Param("max_rate_rad_s", "float", 0.01, "settled tilting rate [rad/s]", lo=0.0, hi=1.0),
        Param("settle_periods", "int", 6, "policy periods of the settle window", lo=1, hi=1000),
        Param("min_push_n", "float", 2.0, "minimum push that counts as contact [N]", lo=0.0,
              hi=50.0),
        Param("settle_on_means", "bool", False, "settle test on means of signed values: the "
              "turn between the mean orientations of the window's halves and the magnitude of "
              "the window's mean torque vector (noise cancels, a persistent edge torque does "
              "not); false: the turn between the window's ends and the mean torque magnitude"),
        Param("landing_speed_m_s", "float", 0.0, "speed [m/s] at which the far edge of the "
              "peg's face may come down when the face lands flat: the tilting rate is capped "
              "at this over the peg side, since a faster landing slaps the surface; with "
              "landing_ramp_s the ramp's speed at the landing (0: the controller's rate "
              "limit)", lo=0.0, hi=0.1),
        Param("max_flat_height_m", "float", 0.0, "a settled face counts as flat only if the "
              "tip model corrected for the estimated tilt puts the tip at most this high above "
              "the fixture top (task z); higher, the face is still on an edge (the torque "
              "about the tip vanishes where the lowest edge lies under the grasp pivot, "
              "L sin(alpha) = (side / 2) cos(alpha)) and the probe goes on (0: no check)",
              lo=0.0, hi=0.01),
        Param("edge_kick_nm", "float", 0.0, "once a settled face fails the flatness check: a "
              "tilting-torque set-point [N m] about the pad normal, in the sense the probe has "
              "turned the tool so far (against the estimated in-hand tilt), which turns the "
              "peg on past the edge where the torque vanishes until the face lands; at most "
              "0.8 of the settle test's torque limit then (KICK_SETTLE_FRAC), since the landed "
              "face holds the kick (0: none, the probe waits for its time-out)", lo=0.0,
              hi=0.5),
        Param("follow_rotation", "bool", False, "after the estimate, the tip model follows the "
              "peg's in-hand rotation about the pad normal that the in-hand slip sensor reads "
              "(a loaded peg turns in the grasp: measured up to 0.03 rad while probing and "
              "engaging under 3x the paper's noise)"),
        Param("max_in_hand_turn_rad", "float", 0.0, "FAILURE once the peg has turned this "
              "far in the grasp since the run started (the in-hand slip sensor's reading, as "
              "the grasped condition bounds it): the torque is turning the peg in the hand, "
              "not its face onto the fixture, as where the lowest edge lies beyond the grasp "
              "pivot (0: no check)", lo=0.0, hi=1.0),
        Param("max_depth_m", "float", 0.0, "FAILURE once the nominal tip model's tip is this "
              "far below the fixture top (task z = 0): the face is not on the fixture top but "
              "in a bore or past the fixture's edge, where lifting off and centring would drag "
              "the peg sideways (0: no check)", lo=0.0, hi=0.1),
        Param("landing_ramp_s", "float", 0.0, "with landing_speed_m_s: the face is slowed "
              "through its torque-nulling gain instead of the rate limit, and only near its "
              "landing: the gain on the tilt axes is scaled so that the last period's mean "
              "tilting torque turns the far edge at most at landing_speed_m_s + 2 h / "
              "landing_ramp_s, h = how far the tip that the model corrected for the turn so "
              "far puts above landing_flat_m (the face centre falls half as far as the far "
              "edge while the face turns flat). A scaled gain slows the torque's mean and its "
              "noise alike, where a rate cap clips the noise's tick-to-tick jitter and with it "
              "the mean (0: the flat rate cap of landing_speed_m_s)", lo=0.0, hi=2.0),
        Param("landing_flat_m", "float", 0.0, "the corrected tip height [m] at which the face "
              "lands flat: where landing_ramp_s's speed reaches landing_speed_m_s",
              lo=-0.005, hi=0.005),
        Param("pivot_margin_rad", "float", 0.0, "FAILURE once the tool has turned more than "
              "the pivot tilt atan(side / 2L) plus this since the probe started: a face whose "
              "lowest corner lies inside the grasp pivot lands within that turn, so the face "
              "is turning away from flat, its lowest corner beyond the pivot, where the "
              "contact torque tilts it further (records the tilt's sense for a mirrored "
              "re-probe: Approach.mirror_tilt_rad; 0: no check)", lo=0.0, hi=0.5),
        Param("keep_tip_model", "bool", False, "after a mirrored approach (a mirror sense "
              "recorded, Approach.mirror_tilt_rad): start from its tip model instead of "
              "clearing it, so the torques are taken about the assumed face centre, which an "
              "in-hand tilt beyond the pivot keeps off the tool axis, and a flat face nulls "
              "them; the tilts are still read from the tool's rotation with the nominal tip "
              "model (without a mirror sense the tip model is cleared as usual)"),
        Param("landing_height_m", "float", 0.0, "without landing_ramp_s: the landing speed "
              "applies only once the tip is this low above the fixture top (task z): rocking "
              "about its lowest edge, the tip comes down as the face turns flat, and the face "
              "lands near z = 0 (0: everywhere)", lo=0.0, hi=0.02),
    )

    def rate_limit(self, base: CommandLimits) -> float:
        """``base.w_max``, capped at ``landing_speed_m_s`` over the peg side when set (with
        ``landing_height_m``: only while the last measured tip is that low)."""
        p = self.params
        land = p["landing_speed_m_s"]
        if not land or p["landing_ramp_s"] or self.context is None:
            return base.w_max  # with the ramp the slowdown acts through the gains
        obs = self.context.loop.last_obs
        if p["landing_height_m"] and (obs is None or obs.pos[2] > p["landing_height_m"]):
            return base.w_max
        return min(base.w_max, land / float(self.context.episode.params.peg_side))

    def landing_scale(self, g: HybridGains) -> float:
        """The factor (0, 1] on the torque-nulling gain of the tilt axes near the landing
        (``landing_ramp_s``; 1 without it): the ramp's far-edge speed over the peg side,
        over the rate ``kp_f |f_des - tau|`` that the last period's mean tilting torque
        ``tau`` drives, rounded to 0.01 (so the compiled loop's gains change only when the
        factor does)."""
        p = self.params
        ctx = self.context
        obs = ctx.loop.last_obs if ctx is not None else None
        if not (p["landing_speed_m_s"] and p["landing_ramp_s"]) or obs is None:
            return 1.0
        pos, rot = self._nominal_pose(obs)
        h = ctx.estimates.tip_height_at(pos, rot, tilt_from_rotation(rot)[0])
        speed = (p["landing_speed_m_s"]
                 + 2.0 * max(h - p["landing_flat_m"], 0.0) / p["landing_ramp_s"])
        err = g.f_des[3:5] - ctx.period.wrench_mean[3:5]
        rate = float(np.hypot(g.kp_f[3] * err[0], g.kp_f[4] * err[1]))
        cap = speed / float(ctx.episode.params.peg_side)
        return 1.0 if rate <= cap else max(round(cap / rate, 2), 0.01)

    def gains(self) -> HybridGains:
        """The gain set's, plus the edge kick's tilting torque (task x, y) once it is on, with
        the tilt axes' torque gain scaled near the landing (:meth:`landing_scale`)."""
        g = super().gains()
        kick = self.kick
        if kick is not None:
            g = self.derived("kick", (id(g), *kick.tolist()),
                             lambda: with_f_des(g, {3: g.f_des[3] + kick[0],
                                                    4: g.f_des[4] + kick[1]}))
        scale = self.landing_scale(g)
        if scale == 1.0:
            return g
        kp_f = g.kp_f.copy()
        kp_f[3:5] *= scale
        return self.derived("landing", (id(g), scale),
                            lambda: HybridGains(g.kp_x, kp_f, g.sigma, g.f_des))

    def initialise(self) -> None:
        """Clears the tip model's tilt correction and the context's tilt estimate, so the probe
        reads the whole tilt (with ``keep_tip_model`` after a mirrored approach: keeps its tip
        model), forgets the mirror sense, then starts as every leaf does."""
        est = self.context.estimates
        if not (self.params["keep_tip_model"] and est.mirror_sense):
            est.clear_tilt()
        est.mirror_sense = 0.0
        self.kick = None
        self.window: deque[tuple[np.ndarray, float, np.ndarray, np.ndarray]] = deque(
            maxlen=self.params["settle_periods"] + 1)
        super().initialise()

    def start(self, obs: Any) -> None:
        """Holds the pose and notes the tool's turn about the pad normal at the start."""
        super().start(obs)
        self.alpha0 = tilt_from_rotation(self._nominal_pose(obs)[1])[0]

    def _nominal_pose(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        """The nominal tip's pose (position (3,) [m], rotation (3, 3), task frame) at ``obs``,
        which ``keep_tip_model`` takes with a corrected tip model; ``obs``'s own without a
        correction (as the loop's observation applies one only with a tool offset)."""
        loop = self.context.loop
        if not loop.tool_offset.any():
            return obs.pos, obs.rot
        rot = obs.rot @ loop.tool_rot.T
        return obs.pos - rot @ loop.tool_offset, rot

    def _turned_away(self, rot: np.ndarray) -> str | None:
        """With ``pivot_margin_rad``: why the face is turning away from flat (the turn about
        the pad normal since the start beyond the pivot tilt plus the margin), from the nominal
        tip's rotation ``rot`` (3, 3), recording the in-hand tilt's sense (the opposite of the
        turn) as the estimates' ``mirror_sense``; else ``None``."""
        margin = self.params["pivot_margin_rad"]
        if not margin:
            return None
        est = self.context.estimates
        turn = tilt_from_rotation(rot)[0] - self.alpha0
        limit = est.pivot_tilt(float(self.context.episode.params.peg_side)) + margin
        if abs(turn) <= limit:
            return None
        est.mirror_sense = -math.copysign(1.0, turn)
        return (f"the tool turned {turn:+.3f} rad about the pad normal (max {limit:.3f}): the "
                "face is turning away from flat, its lowest corner beyond the grasp pivot")

    def _flat_height(self, obs: Any, alpha: float) -> float:
        """The tip height [m] above the fixture top that the tip model corrected for ``alpha``
        puts at the last observation (``settle_on_means``: the mean over the window's
        periods, as one tick's tip height scatters by about 0.2 mm under 3x the paper's
        joint noise, a quarter of the flatness limit)."""
        est = self.context.estimates
        if not self.params["settle_on_means"]:
            return est.tip_height_at(*self._nominal_pose(obs), alpha)
        return float(np.mean([est.tip_height_at(x[3], x[0], alpha) for x in self.window]))

    def _settling(self) -> tuple[float, float]:
        """The window's tilting rate [rad/s] and tilting torque [N m] (the settle test).

        ``settle_on_means`` false: the turn between the window's ends over its duration, and
        the mean of the periods' torque magnitudes (the last period's magnitude before the
        window is full). True: the turn between the mean orientations of the window's two
        halves over the time between their mean instants, and the magnitude of the mean
        torque vector over the window's periods. Means of signed values, not of
        magnitudes, so noise cancels and a torque that persists (an edge) does not: under
        3x the paper's noise with the push of a fragile part, the torque noise through the
        nulling gain moves the tool by a few milliradians a period and the torque by
        +-0.05 N m, and a settled face never passed the magnitude test."""
        win = list(self.window)
        if len(win) < 2:
            return float("inf"), float(np.hypot(*win[-1][2]))
        r0 = win[0][0]
        if not self.params["settle_on_means"]:
            turn = rotation_error(win[-1][0], r0)
            dt = max(win[-1][1] - win[0][1], 1e-9)
            full = len(win) == self.window.maxlen
            tau = (float(np.mean([np.hypot(*x[2]) for x in win[1:]])) if full
                   else float(np.hypot(*win[-1][2])))
            return float(np.hypot(turn[0], turn[1])) / dt, tau
        half = len(win) // 2
        e = np.array([rotation_error(x[0], r0)[:2] for x in win])
        t = np.array([x[1] for x in win])
        dt = max(float(np.mean(t[half:]) - np.mean(t[:half])), 1e-9)
        turn = e[half:].mean(axis=0) - e[:half].mean(axis=0)
        tau_mean = np.mean([x[2] for x in win[1:]], axis=0)
        return float(np.hypot(*turn)) / dt, float(np.hypot(*tau_mean))

    def progress(self, obs: Any) -> Status:
        """SUCCESS once the face lies flat over a full window (mean tilting torque, tilting rate and
        push within their limits): the rotation read from kinematics is split into the two tilts and
        applied as the tip model's correction. Else RUNNING."""
        # Settled = over the last ``settle_periods`` policy periods the mean tilting torque
        # and the mean tilting rate (the rotation between the window's ends over its
        # duration) are small. Means over a window, not one period: with 3x the paper's
        # noise the torque noise through the nulling gain makes the tool jitter at a few
        # hundredths of a rad/s within a period, which averages out over the window.
        p = self.params
        pos, rot = self._nominal_pose(obs)
        depth = -float(pos[2])
        if depth > p["max_depth_m"] > 0:
            self.feedback_message = (f"tip {depth * 1e3:.1f} mm below the fixture top (max "
                                     f"{p['max_depth_m'] * 1e3:.1f}): the face is not on the "
                                     "fixture top")
            return Status.FAILURE
        # after the depth check: a face sunk into a bore must not be lifted off and mirrored
        away = self._turned_away(rot)
        if away is not None:
            self.feedback_message = away
            return Status.FAILURE
        turned = self.context.estimates.in_hand_turn() if p["max_in_hand_turn_rad"] else 0.0
        if turned > p["max_in_hand_turn_rad"] > 0:
            self.feedback_message = (f"the peg turned {turned:.3f} rad in the grasp (max "
                                     f"{p['max_in_hand_turn_rad']:.3f}): the face is not "
                                     "landing")
            return Status.FAILURE
        w = self.context.period.wrench_mean
        push = -float(w[2])
        self.window.append((rot.copy(), self.context.sim_time, w[3:5].copy(), pos.copy()))
        min_push = threshold_for_limit(p["min_push_n"], self.context.force_limit, 0.4)
        full = len(self.window) == self.window.maxlen
        rate, tau = self._settling()
        edge = max(push, 0.0) * float(self.context.episode.params.peg_side) / 2
        tau_max = min(p["max_torque_nm"], p["max_torque_frac"] * edge)
        ok = full and tau <= tau_max and rate <= p["max_rate_rad_s"] and push >= min_push
        self.feedback_message = (f"tilting torque {tau:.3f} N m (max {tau_max:.3f}), "
                                 f"rate {rate:.4f} rad/s (max {p['max_rate_rad_s']:.4f}), push "
                                 f"{push:.1f} N (min {min_push:.1f}), window "
                                 f"{len(self.window) - 1}/{p['settle_periods']} periods")
        if ok:
            alpha, beta = tilt_from_rotation(rot)
            est = self.context.estimates
            if p["max_flat_height_m"]:
                h = self._flat_height(obs, alpha)
                if h > p["max_flat_height_m"]:
                    if self.kick is None and p["edge_kick_nm"]:
                        # the tool turns by -alpha about the pad normal (tcp x) to lay the
                        # face flat; the set-point asks for more of that turn
                        # at most KICK_SETTLE_FRAC of the settle test's torque limit: a face
                        # that lands holds the kick, and must still pass that test
                        kick = min(p["edge_kick_nm"], KICK_SETTLE_FRAC * tau_max)
                        axis = rot[:2, 0]
                        self.kick = (-math.copysign(kick, alpha)
                                     * axis / max(float(np.linalg.norm(axis)), 1e-9))
                    self.feedback_message += (f"; not flat: corrected tip {h * 1e3:.2f} mm above "
                                              f"the fixture top (max "
                                              f"{p['max_flat_height_m'] * 1e3:.2f})")
                    return Status.RUNNING
            est.apply_tilt(alpha, beta, follow_rotation=p["follow_rotation"])
            self.feedback_message += f"; tilt estimate alpha {alpha:.3f}, beta {beta:.3f} rad"
            return Status.SUCCESS
        return Status.RUNNING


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

    def time_allowed(self) -> float:
        """``timeout_s``, stretched for a fragile part as much as its lead limit is scaled
        down (:meth:`ControlAction.fragile_factor`): the descent is that much slower; and
        ``grace_s`` more while the peg is :meth:`dropping` in."""
        allowed = float(self.params["timeout_s"]) / self.fragile_factor()
        return allowed + float(self.params["grace_s"]) if self.dropping() else allowed

    def progress(self, obs: Any) -> Status:
        """SUCCESS at ``engage_depth_m`` (latching the align goal in the context), else RUNNING."""
        if self.params["touch_n"] and -float(obs.wrench[2]) >= threshold_for_limit(
                self.params["touch_n"], self.context.force_limit, 0.6):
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
        part = self.context.episode.params
        return min(float(p["pitch_m"]), frac * (float(part.chamfer) + float(part.clearance)))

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
        spiral. Means over ticks, not one tick: under 3x the paper's joint noise one tick's
        tip height scatters by about 0.2 mm. A median over recent periods, not the whole
        search: the height drifts by a few hundredths of a millimetre per second (the bore
        axis estimate's error around the spiral, the peg creeping in the grasp)."""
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
        Param("planned", "bool", True, "drive the blend as a planned move with servo-lag "
              "feed-forward; false: step the goal each period and let the feedback follow"),
        Param("confirm_ticks", "int", 2, "planned: consecutive control ticks at or above "
              "jam_force_n that snap the joint reference to the measured joints and restart "
              "the blend from there a period later (the lead the blend's speed needs, tau v, "
              "is about 11 mm at 57 mm/s and pressed a jam at 50-65 N before the period's "
              "pause; 0: the pause alone)", lo=0, hi=50),
    )
    jam_ticks = 0  # consecutive control ticks at or above the jam force (start() resets it)
    jam_hold: tuple[np.ndarray, np.ndarray] | None = None  # the pose held since a jam, task frame

    def depth_goal(self) -> float:
        """The depth goal [m]: ``depth_m`` when set, else the episode's sampled insertion depth."""
        d = self.params["depth_m"]
        return float(d) if d > 0 else float(self.context.episode.params.insert_depth)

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
        self.speed = max(1e-3, speed_for_limit(self.params["blend_rate"] * dist, ctx.force_limit,
                                               PUSH_FULL_SPEED_N))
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
