"""The peg's geoms per shape (:mod:`bt_assembly.sim.part_rules` declares the shapes), and the
contact settings each shape's cell compiles with.

* square / rectangular: a box; with a pin chamfer, a shorter box and a convex frustum mesh at
  the tip (the chamfered end);
* round: a ``cylinder`` (MuJoCo's primitive: its contacts with the bore's boxes are exact
  convex-convex contacts, not a polygon's), with a frustum mesh of :data:`FRUSTUM_SEGMENTS` for a
  chamfer.

The peg body's frame lies at the peg's centre, z towards its tip, x along the pads' normal.
A peg without a pin chamfer is the single box geom ``peg`` the cell always had.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import mujoco

from bt_assembly.sim.robots import ROBOTS

if TYPE_CHECKING:
    from bt_assembly.sim.cell_spec import Geometry

FRUSTUM_SEGMENTS = 48
"""Sides of the polygon that stands for a round pin's chamfered end (its radius error is
``r (1 - cos(pi / 48))``, 0.2 % of the radius, on the chamfer only)."""


STIFF_SOLREF = (0.004, 1.0)
STIFF_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
CONTACT_SETTINGS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "square": (STIFF_SOLREF, STIFF_SOLIMP),
    "rectangular": (STIFF_SOLREF, STIFF_SOLIMP),
    "round": (STIFF_SOLREF, STIFF_SOLIMP),
}
"""``solref``/``solimp`` of the peg's and the fixture's geoms per shape. ``solref`` 0.004 s is
the stiffest time constant MuJoCo keeps stable at the cell's 2 ms step (``2 dt``); the
penetration each shape shows with them is measured in ``tests/test_parts.py`` and listed in
``docs/parts.md`` (MuJoCo 4's convex collider already returns several points per
cylinder-box contact: ``multiccd`` is on unless disabled)."""


def cross_half_extents(g: Geometry) -> tuple[float, float]:
    """The peg's cross-section half-extents along its body x and y [m]: a rectangle's
    ``peg_depth`` lies along the pads' normal (the mount's x on the UR5e's 2F-85, its y on the
    Panda's hand)."""
    if g.shape == "rectangular":
        between, across = g.peg_depth / 2, g.peg_width / 2
        return (across, between) if ROBOTS[g.robot].pad_axis == 1 else (between, across)
    return g.peg_side / 2, g.peg_side / 2


def add_peg_geoms(spec: mujoco.MjSpec, peg: mujoco.MjsBody, g: Geometry,
                  common: dict[str, Any]) -> None:
    """Adds the peg's geoms (its mass split between them by volume) to body ``peg``."""
    hx, hy = cross_half_extents(g)
    half_len = g.peg_length / 2
    c = g.pin_chamfer
    if g.shape != "round" and c <= 0.0:
        peg.add_geom(name="peg", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=[hx, hy, half_len], mass=g.peg_mass, **common)
        return
    body_len = g.peg_length - c
    if g.shape == "round":
        body_vol = math.pi * hx * hx * body_len
        tip_vol = math.pi * c / 3 * (hx * hx + hx * (hx - c) + (hx - c) ** 2)
    else:
        body_vol = 4 * hx * hy * body_len
        tip_vol = c / 3 * (4 * hx * hy + 4 * (hx - c) * (hy - c)
                           + 4 * math.sqrt(hx * hy * (hx - c) * (hy - c)))
    m_body = g.peg_mass * body_vol / (body_vol + tip_vol)
    kind = mujoco.mjtGeom.mjGEOM_CYLINDER if g.shape == "round" else mujoco.mjtGeom.mjGEOM_BOX
    size = [hx, body_len / 2, 0.0] if g.shape == "round" else [hx, hy, body_len / 2]
    peg.add_geom(name="peg", type=kind, size=size, pos=[0.0, 0.0, -c / 2], mass=m_body,
                 **common)
    if c <= 0.0:
        return
    z0, z1 = half_len - c, half_len
    verts: list[float] = []
    if g.shape == "round":
        for k in range(FRUSTUM_SEGMENTS):
            th = 2 * math.pi * k / FRUSTUM_SEGMENTS
            for r, z in ((hx, z0), (hx - c, z1)):
                verts += [r * math.cos(th), r * math.sin(th), z]
    else:
        for ax, ay, z in ((hx, hy, z0), (hx - c, hy - c, z1)):
            for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                verts += [sx * ax, sy * ay, z]
    spec.add_mesh(name="peg_chamfer", uservert=verts)
    peg.add_geom(name="peg_chamfer", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="peg_chamfer",
                 mass=g.peg_mass - m_body, **common)


def contact_settings(g: Geometry) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The peg-bore contacts' ``solref`` and ``solimp`` for the part's shape
    (:data:`CONTACT_SETTINGS`)."""
    return CONTACT_SETTINGS[g.shape]


__all__ = ["FRUSTUM_SEGMENTS", "CONTACT_SETTINGS", "add_peg_geoms", "contact_settings",
           "cross_half_extents"]
