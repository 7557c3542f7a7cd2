"""How a part's force limit scales the action leaves' set-points, thresholds and speeds.

A scenario's ``force_limit_n`` (the most the part may feel) caps every leaf's contact force
set-point at :data:`SETPOINT_FRACTION` of it (:func:`setpoint_for_limit`), caps the force
thresholds that detect contact or a jam below that (:func:`threshold_for_limit`), and slows the
contact motions of a fragile part (:func:`speed_for_limit`). At the default 40 N limit no
shipped value changes.
"""

from __future__ import annotations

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
PRESS_FULL_SPEED_N = 30.0
"""Below this force limit [N] the leaves that press the peg on a surface that may fall away
(``ControlAction.FRAGILE_PUSH``) scale their force gain along z in proportion: the push
follows the surface down at ``kp_f (f_des - f)`` and lands on what stops it in one tick's
impact in proportion to that speed (the tilt probe's face landing at 3.2 mm/s struck a 20 N
part at up to 25 N)."""
PUSH_FULL_SPEED_N = 40.0
"""Likewise for the insertion's blend, below the default limit: a peg that wedges strikes the
bore wall in one tick with a force about in proportion to the blend's speed, so the speed
follows the limit (at 10 / 16, a nearly aligned peg at 10 N wedged at 22 N)."""


def speed_for_limit(speed: float, force_limit_n: float, full_speed_n: float) -> float:
    """``speed`` [m/s] scaled by ``force_limit_n / full_speed_n`` below ``full_speed_n``: a
    fragile part is touched, searched and pushed more gently."""
    return float(speed) * min(1.0, float(force_limit_n) / full_speed_n)
