"""Elementary rotation matrices about the coordinate axes (numpy only, no MuJoCo).

Each returns the (3, 3) matrix rotating vectors by ``angle`` [rad] about its axis,
right-handed: ``rot_z(a) @ [1, 0, 0] = [cos a, sin a, 0]``. The cell's sampled poses
(:mod:`bt_assembly.sim.episode`), the tip model's in-hand tilt correction
(:mod:`bt_assembly.skills.estimates`) and the estimated bore axis use them. MuJoCo's
``mju_axisAngle2Quat`` then ``mju_quat2Mat`` give these matrices only to within 2.2e-16 per
element (unequal for 74 % to 81 % of 100 000 random angles per axis), which changes
per-episode results of the residual suite (10 fields of 30 nominal ``paper`` episodes through
``rot_z``, 1 through ``rot_x``/``rot_y``), so the closed forms stay.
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
