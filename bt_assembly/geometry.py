"""Pure geometry (numpy only): the elementary rotations about the coordinate axes and the
tilts a tip rotation encodes.

Each ``rot_*`` returns the (3, 3) matrix rotating vectors by ``angle`` [rad] about its axis,
right-handed: ``rot_z(a) @ [1, 0, 0] = [cos a, sin a, 0]``. The cell's sampled poses
(:mod:`bt_assembly.sim.episode`), the tip model's in-hand tilt correction
(:mod:`bt_assembly.skills.estimates`) and the estimated bore axis use them. They are closed
forms, not MuJoCo's axis-angle conversions: those agree only to within rounding, and the
episodes' records depend on these matrices bit for bit.

This module sits below :mod:`bt_assembly.control`, :mod:`bt_assembly.skills` and
:mod:`bt_assembly.sim` and imports none of them.
"""

from __future__ import annotations

import math

import numpy as np


def rot_x(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about y."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilt_from_rotation(r: np.ndarray) -> tuple[float, float]:
    """The inverse of ``R = rot_y(beta) @ rot_x(-alpha)`` (a tip rotation, task frame, after
    the peg face was flattened on the fixture): ``alpha`` = the in-hand tilt about the pad
    normal, ``beta`` = the fixture's tilt. Returns ``(alpha, beta)`` [rad]."""
    a = math.atan2(-r[1, 2], r[1, 1])
    b = math.atan2(-r[2, 0], r[0, 0])
    return -a, b
