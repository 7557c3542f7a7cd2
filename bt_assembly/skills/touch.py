"""The touch: ``MakeContact``, a guarded descent until the push on the fixture is felt,
and :func:`with_f_des`, a gain set with its wrench set-point changed (the contact leaves
build their derived gain sets with it). Speeds and thresholds follow the part's force limit
(:mod:`bt_assembly.skills.force_scaling`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np
import py_trees

from bt_assembly.config import Param
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.skills.actions import COMMON, ControlAction
from bt_assembly.skills.force_scaling import (
    CONTACT_FULL_SPEED_N,
    speed_for_limit,
    threshold_for_limit,
)
from bt_assembly.skills.registry import register

Status = py_trees.common.Status

CONTACT_FALSE_RATE = 1e-6
"""The most a contact test may fire on the declared force noise alone, per control tick: on
each tick's own reading the chance that two consecutive ticks (``confirm_ticks``) exceed the
threshold."""
CONTACT_NOISE_SIGMAS = 5.0
"""Where each tick's reading would fire more often than :data:`CONTACT_FALSE_RATE`, the test
reads the push as a running mean over enough ticks that the noise's standard deviation over
that mean is at most ``detect_n / CONTACT_NOISE_SIGMAS`` (:func:`contact_window`)."""
MAX_CONTACT_WINDOW = 50
"""The longest running mean of the contact test [ticks] (100 ms at 500 Hz)."""


def contact_window(detect_n: float, noise_n: float) -> int:
    """Ticks [1, :data:`MAX_CONTACT_WINDOW`] a contact test's push is averaged over for a
    threshold ``detect_n`` [N] under a declared per-axis force noise ``noise_n`` [N]: 1 (the
    tick's own reading) while two consecutive ticks of noise exceed ``detect_n`` with a
    probability of at most :data:`CONTACT_FALSE_RATE` (the default 0.3 N and the hard suite's
    0.9 N at a 3 N threshold), else ``ceil((CONTACT_NOISE_SIGMAS * noise_n / detect_n) **
    2)`` (35 at the UR e-Series built-in sensor's 3.5 N)."""
    if noise_n <= 0.0 or detect_n <= 0.0:
        return 1
    one_tick = 0.5 * math.erfc(detect_n / (noise_n * math.sqrt(2.0)))
    if one_tick * one_tick <= CONTACT_FALSE_RATE:
        return 1
    n = math.ceil((CONTACT_NOISE_SIGMAS * noise_n / detect_n) ** 2 - 1e-9)
    return max(1, min(MAX_CONTACT_WINDOW, n))


class PushReading:
    """The push [N] a contact test reads: the running mean of the last ``window`` samples
    (0 until that many were seen; with ``window`` 1, the last sample itself). The touch
    feeds it each tick's push over :func:`contact_window` ticks, Engage each period's mean
    push over as many periods as span them."""

    def __init__(self, window: int) -> None:
        self.window = max(1, int(window))
        self.samples: deque[float] = deque(maxlen=self.window)

    def add(self, push: float) -> float:
        """Adds one sample [N]; returns :attr:`value`."""
        self.samples.append(float(push))
        return self.value

    @property
    def value(self) -> float:
        """The push the test reads now [N]."""
        if len(self.samples) < self.window:
            return 0.0
        return self.samples[-1] if self.window == 1 else float(np.mean(self.samples))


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
    consecutive control ticks or the tip drops ``drop_depth_m`` into the bore. Under a
    declared force noise the push is a running mean over :func:`contact_window` ticks. The test runs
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
        self.pushes = PushReading(contact_window(self.detect_n(),
                                                 self.context.declared_noise_n()))
        n = max(2, round(self.params["stall_s"] * CONTROL_HZ))
        self.recent: deque[tuple[float, float]] = deque(maxlen=n)
        self.ticks = 0
        if v > 0:
            target = obs.pos - np.array([0.0, 0.0, self.params["travel_m"]])
            self.plan_move(obs.pos, obs.rot, target, obs.rot, speed=v)
            # Room for the plan's servo-lag feed-forward (tau * a while it accelerates) above
            # the usual 2 v: capped at 2 v, the reference would build the lead of tau * v that
            # the servos need for speed v only once at v, and the tip would lag the plan by
            # about tau. The lead limit still bounds the servo force on contact.
            f = self.context.gains.free_space
            self.move_limits = replace(self.move_limits,
                                       v_max=self.move_limits.v_max + f.servo_lag_s * f.a_max)

    def fragile_push(self) -> bool:
        """With ``speed_m_s: 0`` the descent is the force law's (``kp_f * f_des``): a fragile
        part slows it through the force gain as a planned descent slows by its speed."""
        return not self.params["speed_m_s"]

    def time_allowed(self) -> float:
        """``timeout_s``, stretched for the force law's descent by as much as a fragile part
        slows it (:meth:`fragile_push`): the way down is the same."""
        allowed = float(self.params["timeout_s"])
        return allowed / self.push_factor() if self.fragile_push() else allowed

    def gains(self) -> HybridGains:
        """The gain set's, except during a planned descent before contact: no force set-point
        on the descent axis (task z). The force law would otherwise add its free-space push
        (``kp_f * f_des``) to the planned speed, and the tip would meet the surface faster
        than ``speed_m_s``. With no set-point the force law only yields to a measured push,
        and the plan alone sets the speed at contact."""
        g = super().gains()
        if not self.params["speed_m_s"] or getattr(self, "touched", True) or g.f_des[2] == 0.0:
            return g
        return self.derived("descent", (id(g),), lambda: with_f_des(g, {2: 0.0}))

    def detect_n(self) -> float:
        """The detection threshold [N]: ``detect_n``, at most 0.6 of the set-point scale."""
        return threshold_for_limit(self.params["detect_n"], self.context.force_limit, 0.6)

    def push(self, obs: Any) -> float:
        """The push [N] the contact test reads (:class:`PushReading`; ``obs``'s own before the
        leaf started)."""
        pushes = getattr(self, "pushes", None)
        if pushes is None or pushes.window == 1:
            return -float(obs.wrench[2])
        return pushes.value

    def _contact(self, obs: Any) -> bool:
        return (self.push(obs) >= self.detect_n()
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
        self.pushes.add(-float(obs.wrench[2]))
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
        push = self.push(obs)
        depth = -float(obs.pos[2])
        self.feedback_message = (f"push {push:.1f} N (contact at {self.detect_n():.1f}), "
                                 f"depth {depth * 1e3:.2f} mm")
        if self.stalled:
            self.feedback_message += " (a soft landing: the descent stalled)"
        if self.touched or self._contact(obs):
            return Status.SUCCESS
        return Status.RUNNING
