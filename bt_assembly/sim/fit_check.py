"""The physics honesty check of a peg in its hole: how far the peg's axis has left the room
its clearance gives it (the walls' penetration, as the geometry sees it), from the true state.

The clearance lets the axis of a peg inside the bore stand off the bore's axis by at most the
clearance (a round hole's tangent boxes: ``p . n_k <= c`` for every face normal ``n_k``; a
rectangular bore: ``|x| <= c_x`` and ``|y| <= c_y``). :func:`clearance_excess` is the largest
amount by which the axis breaks that, over the stretch of the axis that lies within the plate
or bore and behind the pin's chamfer (where the full cross-section is). A contact solver that
lets the peg sink into a wall shows here; a stiff one keeps the excess at its penetration,
a few hundredths of a millimetre (``docs/parts.md``). A tilted peg's cross-section grows by
``1 / cos(tilt)``; that is left out (the check is the lenient one by ``r (1 / cos - 1)``, 0.1 %
of the radius at 0.05 rad).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from bt_assembly.sim.bore import ROUND_BORE_BOXES

if TYPE_CHECKING:
    from bt_assembly.sim.cell import Cell

FIT_TOLERANCE_FRAC = 0.5
"""The declared tolerance of the check: the axis may leave the clearance by at most this
fraction of the clearance (a larger excess and the physics no longer represents the fit)."""


def clearance_excess(cell: Cell) -> float | None:
    """How far [m] the true peg axis stands beyond its clearance in the bore now (negative:
    inside it), or ``None`` while no full cross-section of the peg is inside the bore."""
    g = cell.geometry
    p_h, r_h = cell.hole_pose()
    axis = r_h.T @ cell.peg_axis()
    if axis[2] > -1e-6:  # the peg does not point into the bore
        return None
    tip = r_h.T @ (cell.peg_tip() - p_h) - axis * g.pin_chamfer  # behind the chamfer
    if tip[2] >= 0.0:
        return None
    z_lo, z_hi = max(float(tip[2]), -g.depth), 0.0

    def at(z: float) -> np.ndarray:
        return tip + axis * (z - tip[2]) / axis[2]

    points = [at(z_lo)[:2], at(z_hi)[:2]]
    if g.shape == "round":
        th = 2 * math.pi * np.arange(ROUND_BORE_BOXES) / ROUND_BORE_BOXES
        normals = np.stack([np.cos(th), np.sin(th)], axis=1)
        return float(max(np.max(normals @ p) for p in points) - g.clearance)
    cx = g.clearance
    cy = (g.clearance_width or g.clearance) if g.shape == "rectangular" else g.clearance
    return float(max(max(abs(p[0]) - cx, abs(p[1]) - cy) for p in points))


def allowed_excess(cell: Cell) -> float:
    """The declared tolerance [m] for ``cell``: :data:`FIT_TOLERANCE_FRAC` of its (smaller)
    clearance."""
    g = cell.geometry
    c = min(g.clearance, g.clearance_width) if g.clearance_width else g.clearance
    return FIT_TOLERANCE_FRAC * c


def watch_fit(runner: Any) -> list[float]:
    """Sets ``runner.on_tick`` (a :class:`~bt_assembly.skills.runner.Runner`, not yet run) to
    record :func:`clearance_excess` on every tree tick the pin is in the bore; returns the list
    it fills."""
    seen: list[float] = []

    def on_tick(r: Any) -> None:
        ex = clearance_excess(r.context.episode.cell)
        if ex is not None:
            seen.append(ex)

    runner.on_tick = on_tick
    return seen


__all__ = ["FIT_TOLERANCE_FRAC", "allowed_excess", "clearance_excess", "watch_fit"]
