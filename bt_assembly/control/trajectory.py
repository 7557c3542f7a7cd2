"""Planned free-space motion: a straight-line move with a time-optimal trapezoidal (or
triangular) speed profile under speed and acceleration limits, position and orientation
synchronised (pure numpy, no MuJoCo).

Why plan. The UR5e servos are PD position actuators whose damping-to-stiffness ratio
``kv/kp`` is 0.2 s: driven at speed ``v`` the arm lags its joint reference by about
``tau v`` (``tau`` = :attr:`FreeSpaceLimits.servo_lag_s`). A move that only saturates the
command twist would either crawl (when the reference may lead by 2 mm, ~10 mm/s) or jerk
(an unlimited step to 0.25 m/s). A planned move instead gives, at every control tick, the
pose the tip should have, its twist, and a feed-forward twist that compensates the servo
lag (:meth:`LinearMove.feedforward`), so the hybrid law's feedback only corrects small
deviations and the arm arrives at rest.

Frames and units: poses in the task frame (m, 3x3 rotation), twists ``[v, w]`` [m/s, rad/s],
times in seconds from the start of the move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bt_assembly.config import declared
from bt_assembly.control.hybrid import rotation_error


@dataclass(frozen=True)
class FreeSpaceLimits:
    """Limits of planned moves where no contact is possible.

    Args:
        v_max: translational speed [m/s], > 0.
        w_max: rotational speed [rad/s], > 0.
        a_max: translational acceleration [m/s^2], > 0.
        dw_max: rotational acceleration [rad/s^2], > 0.
        max_pose_lead: the joint reference may lead the measured tip by this much [m] while a
            planned move runs (it must exceed ``servo_lag_s * v_max``).
        max_rot_lead: the same for the orientation [rad].
        servo_lag_s: time constant of the position servos (``kv/kp``) [s], >= 0.
    """

    # Each field with its default and the bounds of the controller YAML's ``free_space:``
    # (:data:`bt_assembly.control.gains.FREE_SPACE_PARAMS`); __post_init__ holds what the
    # planner itself needs.
    v_max: float = declared("float", 0.25, "planned move speed [m/s]", lo=1e-3, hi=1.0)
    w_max: float = declared("float", 1.5, "planned move rotational speed [rad/s]", lo=1e-3,
                            hi=5.0)
    a_max: float = declared("float", 2.0, "planned move acceleration [m/s^2]", lo=1e-3, hi=50.0)
    dw_max: float = declared("float", 10.0, "planned move rotational acceleration [rad/s^2]",
                             lo=1e-3, hi=500.0)
    max_pose_lead: float = declared("float", 0.08, "reference lead limit during a planned move "
                                    "[m]", lo=1e-6, hi=0.1)
    max_rot_lead: float = declared("float", 0.4, "orientation lead limit during a planned move "
                                   "[rad]", lo=1e-6, hi=0.5)
    servo_lag_s: float = declared("float", 0.2, "servo time constant kv/kp [s]", lo=0.0, hi=2.0)

    def __post_init__(self) -> None:
        for name in ("v_max", "w_max", "a_max", "dw_max", "max_pose_lead", "max_rot_lead"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"FreeSpaceLimits.{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.servo_lag_s) and self.servo_lag_s >= 0):
            raise ValueError(f"FreeSpaceLimits.servo_lag_s must be >= 0, got {self.servo_lag_s}")


def _profile(dist: float, v_max: float, a_max: float) -> tuple[float, float, float]:
    """Time-optimal rest-to-rest profile over ``dist`` >= 0: ``(t_acc, t_cruise, v_peak)``."""
    if dist <= 0.0:
        return 0.0, 0.0, 0.0
    t_acc = v_max / a_max
    if a_max * t_acc * t_acc >= dist:  # never reaches v_max: triangular
        t_acc = math.sqrt(dist / a_max)
        return t_acc, 0.0, a_max * t_acc
    return t_acc, (dist - a_max * t_acc * t_acc) / v_max, v_max


def _sample(s: float, t_acc: float, t_cruise: float, v_peak: float,
            total: float) -> tuple[float, float, float]:
    """Arc length, speed and acceleration at scaled time ``s`` of a trapezoid of length
    ``total`` (all normalised by the caller's time scaling)."""
    if v_peak == 0.0:
        return 0.0, 0.0, 0.0
    a = v_peak / t_acc
    t_end = 2 * t_acc + t_cruise
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    if s < t_acc:
        return 0.5 * a * s * s, a * s, a
    if s < t_acc + t_cruise:
        return 0.5 * a * t_acc * t_acc + v_peak * (s - t_acc), v_peak, 0.0
    if s < t_end:
        r = t_end - s
        return total - 0.5 * a * r * r, a * r, -a
    return total, 0.0, 0.0


class LinearMove:
    """A straight-line move from ``(p0, r0)`` to ``(p1, r1)`` (task frame) whose translation
    and rotation (about the fixed axis of ``r1 r0^T``) follow one trapezoidal profile, scaled
    so that neither the speed nor the acceleration limits of :class:`FreeSpaceLimits` are
    exceeded on either part.

    Raises:
        ValueError: a pose that is not finite or a rotation that is not 3x3.
    """

    def __init__(self, p0: np.ndarray, r0: np.ndarray, p1: np.ndarray, r1: np.ndarray,
                 limits: FreeSpaceLimits) -> None:
        p0, p1 = np.asarray(p0, float).reshape(3), np.asarray(p1, float).reshape(3)
        r0, r1 = np.asarray(r0, float).reshape(3, 3), np.asarray(r1, float).reshape(3, 3)
        for name, a in (("p0", p0), ("p1", p1), ("r0", r0), ("r1", r1)):
            if not np.isfinite(a).all():
                raise ValueError(f"LinearMove: {name} is not finite: {a.tolist()}")
        self.p0, self.p1, self.r0, self.r1 = p0, p1, r0, r1
        self.limits = limits
        d = p1 - p0
        self.dist = float(np.linalg.norm(d))
        self.dir = d / self.dist if self.dist > 0 else np.zeros(3)
        rv = rotation_error(r1, r0)  # rotation vector of r1 r0^T (world-fixed axis)
        self.angle = float(np.linalg.norm(rv))
        self.axis = rv / self.angle if self.angle > 0 else np.zeros(3)
        # one unit-length profile shared by both parts: the slower part sets its duration
        tp = _profile(self.dist, limits.v_max, limits.a_max)
        tr = _profile(self.angle, limits.w_max, limits.dw_max)
        self.duration = max(2 * tp[0] + tp[1], 2 * tr[0] + tr[1])
        if self.duration > 0:
            # the unit profile (length 1) with the same shape as the slower part's
            slow = tp if 2 * tp[0] + tp[1] >= 2 * tr[0] + tr[1] else tr
            length = self.dist if slow is tp else self.angle
            self._unit = (slow[0], slow[1], slow[2] / length)
        else:
            self._unit = (0.0, 0.0, 0.0)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(pos, rot, twist, accel)`` of the plan at time ``t`` [s] (clamped to the move):
        pose in the task frame, twist and its derivative ``[v, w]`` (6,)."""
        s, ds, dds = _sample(t, *self._unit, 1.0)
        pos = self.p0 + self.dir * (self.dist * s)
        ang = self.angle * s
        rot = _axis_angle(self.axis, ang) @ self.r0
        return pos, rot, self._rate(ds), self._rate(dds)

    def _rate(self, ds: float) -> np.ndarray:
        """The twist (6,) ``[v, w]`` of the unit profile's rate ``ds`` (or its derivative's)."""
        return np.concatenate([self.dir * (self.dist * ds), self.axis * (self.angle * ds)])

    def feedforward(self, t: float, kd_x: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """The twist to add to the hybrid law's motion feedback at time ``t`` so that the
        lagging servos track the plan: ``v + tau a`` (the reference leads the plan by
        ``tau v``, which a first-order servo lag of ``tau`` turns back into the plan) plus
        ``Kd^X v`` (the law damps ``-twist``; with a moving goal the twist error is
        ``v - twist``). ``kd_x`` (6,) is the gain set's derived damping.

        With ``dt`` [s] (the control step the twist is held for) ``a`` is the change of the
        plan's twist over that step, ``(v(t + dt) - v(t)) / dt``, so the reference's lead
        grows by exactly ``tau (v(t + dt) - v(t))``: a slow move accelerates within one or two
        steps (a 8 mm/s descent at 2 m/s^2 in 4 ms), where the acceleration sampled at the
        step's start counts a whole step or none of the last partial one (measured: the lead
        built for 7.9 mm/s was 1.6 mm and for 8.2 mm/s 2.4 mm, against 1.6 mm needed)."""
        _, ds, dds = _sample(t, *self._unit, 1.0)  # the rates alone: no pose needed here
        v = self._rate(ds)
        if dt > 0.0:
            a = (self._rate(_sample(t + dt, *self._unit, 1.0)[1]) - v) / dt
        else:
            a = self._rate(dds)
        return v + self.limits.servo_lag_s * a + np.asarray(kd_x, float) * v


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    if angle == 0.0:
        return np.eye(3)
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
