"""The tilt probe: ``ProbeTilt`` presses the peg face flat on the fixture and reads the
in-hand and fixture tilts from the rotation this took. Its thresholds follow the part's force
limit (:mod:`bt_assembly.skills.force_scaling`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import CommandLimits, HybridGains, rotation_error
from bt_assembly.geometry import tilt_from_rotation
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import threshold_for_limit
from bt_assembly.skills.registry import register
from bt_assembly.skills.touch import with_f_des

Status = py_trees.common.Status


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
    FRAGILE_PUSH = True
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
              "(a loaded peg turns in the grasp while it is probed and engaged, so a tip "
              "model fixed at the estimate drifts from the peg)"),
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
        return min(base.w_max, land * self.push_factor() / self.context.part.peg_side)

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
        speed = self.push_factor() * (p["landing_speed_m_s"] + 2.0 * max(
            h - p["landing_flat_m"], 0.0) / p["landing_ramp_s"])
        err = g.f_des[3:5] - ctx.period.wrench_mean[3:5]
        rate = float(np.hypot(g.kp_f[3] * err[0], g.kp_f[4] * err[1]))
        cap = speed / ctx.part.peg_side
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
        limit = est.pivot_tilt(self.context.part.peg_side) + margin
        if abs(turn) <= limit:
            return None
        est.mirror_sense = -math.copysign(1.0, turn)
        return (f"the tool turned {turn:+.3f} rad about the pad normal (max {limit:.3f}): the "
                "face is turning away from flat, its lowest corner beyond the grasp pivot")

    def _flat_height(self, obs: Any, alpha: float) -> float:
        """The tip height [m] above the fixture top that the tip model corrected for ``alpha``
        puts at the last observation (``settle_on_means``: the mean over the window's
        periods, since one tick's tip height carries the joint noise, which must stay well
        below the flatness limit ``max_flat_height_m``)."""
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
        magnitudes, so noise cancels and a torque that persists (an edge) does not: a mean
        of magnitudes keeps the noise's share, and where the noise is large beside the
        torque limit (heavy noise, the light push of a fragile part) a settled face would
        not pass the magnitude test."""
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
        # duration) are small. Means over a window, not one period: the torque noise
        # through the nulling gain makes the tool jitter within a period, and that jitter
        # averages out over the window.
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
        edge = max(push, 0.0) * self.context.part.peg_side / 2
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
