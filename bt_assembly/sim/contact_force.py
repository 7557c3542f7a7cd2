"""The true contact force between the peg and the hole fixture: what breaks a part.

The suites' honest accounting (:mod:`bt_assembly.suites.episode`) counts this force, not the
wrist's reading: the wrist wrench also holds the tool's inertia (about 5 N in a 2 m/s^2
free-space move) and the grasp's own forces, while a fragile part breaks on the force the peg
puts on it. After every ``mj_step`` :class:`~bt_assembly.sim.plant.SimPlant` sums, over the
active contacts between the peg's geom and the fixture's geoms, the contact force in the
world frame (the cell's friction cone is elliptic, so a contact's ``efc_force`` block is its
force in the contact frame, as ``mj_contactForce`` returns it: normal, then the two tangents
where the contact has friction) and keeps the norm of the sum, the net force the fixture
puts on the peg.

The simulator knows it; the robot does not. Nothing in ``bt_assembly.control`` or the skills
reads it for control.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def peg_fixture_force(geom1: np.ndarray, geom2: np.ndarray, efc_address: np.ndarray,
                      dim: np.ndarray, frame: np.ndarray, efc_force: np.ndarray,
                      peg_geom: int, fixture: np.ndarray) -> float:
    """Norm [N] of the summed world-frame force the fixture geoms (``fixture``: a mask over
    all geoms) put on ``peg_geom``, over the contacts ``geom1``/``geom2`` (``d.contact``'s
    arrays of one step: ``frame`` (ncon, 9), rows normal, tangent 1, tangent 2; a contact
    whose ``efc_address`` is negative is not active and carries no force)."""
    fx = 0.0
    fy = 0.0
    fz = 0.0
    for i in range(geom1.shape[0]):
        a, b = geom1[i], geom2[i]
        if a == peg_geom and fixture[b]:
            sign = 1.0  # the contact force acts from geom1 on geom2: on the peg, reversed
        elif b == peg_geom and fixture[a]:
            sign = -1.0
        else:
            continue
        adr = efc_address[i]
        if adr < 0:
            continue
        k = min(dim[i], 3)
        for j in range(k):
            f = efc_force[adr + j] * sign
            fx -= f * frame[i, 3 * j]
            fy -= f * frame[i, 3 * j + 1]
            fz -= f * frame[i, 3 * j + 2]
    return math.sqrt(fx * fx + fy * fy + fz * fz)


__all__ = ["peg_fixture_force"]
