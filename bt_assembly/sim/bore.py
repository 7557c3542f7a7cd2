"""The hole fixture per part shape: the bore's walls, its entrance chamfer, and the floor of a
blind bore or the support under a through hole's plate.

* square and rectangular pegs: four walls around a rectangular bore (half-widths
  :func:`bore_half_widths`), the +x/-x walls spanning the full width and the +y/-y walls fitting
  between them, and four triangular prisms for a chamfer;
* round pins: :data:`ROUND_BORE_BOXES` boxes whose inner faces are tangent to the hole's circle
  (the free space is a regular polygon with that inradius), each with a wedge for a chamfer,
  inside a square frame that carries the fixture top.

The fixture body's frame lies at the centre of the entrance, z out of the bore. All geoms share
the contact settings of :mod:`bt_assembly.sim.cell_spec` (``common``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import mujoco

if TYPE_CHECKING:
    from bt_assembly.sim.cell_spec import Geometry

ROUND_BORE_BOXES = 32
"""Boxes around a round hole. Their tangent faces leave a regular polygon whose inradius is the
hole's radius; a pin touching two faces at a corner sits ``(R - r)(1 / cos(pi / N) - 1)``
further out than on a face, 0.5 % of the clearance at 32 (``tests/test_parts.py`` measures the
contact geometry; the count is set in ``docs/parts.md`` from the penetration measured against
it)."""
ROUND_RING_MIN_M = 0.002
"""The smallest radial thickness of the boxes around a round hole [m]."""


def bore_half_widths(g: Geometry) -> tuple[float, float]:
    """The bore's half-widths along the fixture's x and y [m] (a round hole: its radius on
    both): the peg's half-extent there plus the radial clearance."""
    if g.shape == "rectangular":
        return (g.peg_depth / 2 + g.clearance,
                g.peg_width / 2 + (g.clearance_width or g.clearance))
    b = g.peg_side / 2 + g.clearance
    return b, b


def support_depth(g: Geometry) -> float:
    """Depth [m] below the entrance of the bore's floor (blind) or of the support under the
    plate (through)."""
    return g.depth + g.support_gap if g.through else g.depth


def add_bore(spec: mujoco.MjSpec, body: mujoco.MjsBody, g: Geometry, top: float,
             wall: float, common: dict[str, Any]) -> None:
    """Adds the fixture's geoms for ``g`` to ``body`` (its top ``top`` [m] above the table,
    ``wall`` [m] of fixture top around the entrance)."""
    def box(name: str, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float,
            **kw: object) -> None:
        body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=[(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2],
                      size=[(x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2], **common, **kw)

    c = g.chamfer
    if g.shape == "round":
        w = _round_walls(spec, body, g, wall, common, box)
    else:
        bx, by = bore_half_widths(g)
        w = max(bx, by) + c + wall  # outer half-width
        # Walls: the +x/-x walls span the full width, the +y/-y walls fit between them.
        for zlo, zhi, ix, iy, tag in ((-g.depth, -c, bx, by, "low"),
                                      (-c, 0.0, bx + c, by + c, "top")):
            if zhi - zlo <= 1e-9:
                continue
            box(f"wall_px_{tag}", ix, w, -w, w, zlo, zhi)
            box(f"wall_nx_{tag}", -w, -ix, -w, w, zlo, zhi)
            box(f"wall_py_{tag}", -ix, ix, iy, w, zlo, zhi)
            box(f"wall_ny_{tag}", -ix, ix, -w, -iy, zlo, zhi)
    box("floor", -w, w, -w, w, -top + 0.001, -support_depth(g))
    if c > 0 and g.shape != "round":
        _box_chamfer(spec, body, g, common)


def _box_chamfer(spec: mujoco.MjSpec, body: mujoco.MjsBody, g: Geometry,
                 common: dict[str, Any]) -> None:
    """Chamfer of a rectangular bore: triangular prisms whose hypotenuse is the 45-degree
    entrance face."""
    c = g.chamfer
    bx, by = bore_half_widths(g)
    for k, yaw in enumerate((0.0, math.pi / 2, math.pi, 3 * math.pi / 2)):
        b, half = (bx, by + c) if k % 2 == 0 else (by, bx + c)
        tri = [(b, -c), (b + c, -c), (b + c, 0.0)]
        verts = []
        for along in (-half, half):
            for r, z in tri:
                x, y = r, along
                verts += [x * math.cos(yaw) - y * math.sin(yaw),
                          x * math.sin(yaw) + y * math.cos(yaw), z]
        spec.add_mesh(name=f"chamfer_{k}", uservert=verts)
        body.add_geom(name=f"chamfer_{k}", type=mujoco.mjtGeom.mjGEOM_MESH,
                      meshname=f"chamfer_{k}", **common)


def _round_walls(spec: mujoco.MjSpec, body: mujoco.MjsBody, g: Geometry, wall: float,
                 common: dict[str, Any], box: Any) -> float:
    """A round hole: :data:`ROUND_BORE_BOXES` tangent boxes (and chamfer wedges) inside a
    square frame; returns the frame's outer half-width."""
    n = ROUND_BORE_BOXES
    c = g.chamfer
    r_hole = bore_half_widths(g)[0]
    r_out = r_hole + c
    ring = max(ROUND_RING_MIN_M, 0.5 * r_out) + 0.001
    outer = r_out + ring
    inner_frame = outer / math.sqrt(2.0)  # the frame's inner corners lie inside the ring
    w = r_out + wall
    tan = math.tan(math.pi / n)
    for k in range(n):
        th = 2 * math.pi * k / n
        quat = [math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
        for zlo, zhi, rin, tag in ((-g.depth, -c, r_hole, "low"), (-c, 0.0, r_out, "top")):
            if zhi - zlo <= 1e-9:
                continue
            rc = (rin + outer) / 2
            body.add_geom(name=f"ring_{tag}_{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=[rc * math.cos(th), rc * math.sin(th), (zlo + zhi) / 2],
                          quat=quat, size=[(outer - rin) / 2, outer * tan, (zhi - zlo) / 2],
                          **common)
        if c > 0:
            verts = []
            for r, z in ((r_hole, -c), (r_out, 0.0), (r_out, -c)):
                for side in (-1.0, 1.0):
                    y = side * r * tan * 1.001
                    verts += [r * math.cos(th) - y * math.sin(th),
                              r * math.sin(th) + y * math.cos(th), z]
            spec.add_mesh(name=f"chamfer_{k}", uservert=verts)
            body.add_geom(name=f"chamfer_{k}", type=mujoco.mjtGeom.mjGEOM_MESH,
                          meshname=f"chamfer_{k}", **common)
    box("frame_px", inner_frame, w, -w, w, -g.depth, 0.0)
    box("frame_nx", -w, -inner_frame, -w, w, -g.depth, 0.0)
    box("frame_py", -inner_frame, inner_frame, inner_frame, w, -g.depth, 0.0)
    box("frame_ny", -inner_frame, inner_frame, -w, -inner_frame, -g.depth, 0.0)
    return w


__all__ = ["ROUND_BORE_BOXES", "add_bore", "bore_half_widths", "support_depth"]
