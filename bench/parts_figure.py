"""Draws the ATB1 parts' cross-sections, from the compiled cells, for ``docs/parts.md``.

For each base row of ``suites/nist_atb1.yaml`` builds the cell and draws, in the fixture's
frame at the plate's mid-plane, the footprints of the fixture's wall geoms (the tangent boxes
round a round hole, the four walls of a rectangular one) and the pin's cross-section centred
in the hole, with the clearance exaggerated 20x so that it shows. Writes
``docs/parts_sections.png``.

Usage::

    python bench/parts_figure.py [--out docs/parts_sections.png]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from bt_assembly.sim.cell import make_cell  # noqa: E402
from bt_assembly.sim.cell_spec import Geometry  # noqa: E402
from bt_assembly.suites.suite import load_suite  # noqa: E402

EXAGGERATE = 20.0


def draw(ax, g: Geometry, title: str) -> None:
    cell = make_cell(g)
    m = cell.model
    hx, hy = ((g.peg_depth / 2, g.peg_width / 2) if g.shape == "rectangular"
              else (g.peg_side / 2, g.peg_side / 2))
    cl = g.clearance
    span = 1.6 * max(hx, hy) + 0.002

    def grow(p: np.ndarray) -> np.ndarray:
        """Exaggerates the clearance: points beyond the pin's outline move out."""
        return p * (1 + (EXAGGERATE - 1) * cl / max(hx, hy))

    for gid in cell.hole_geoms:
        if int(m.geom_type[gid]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            continue
        pos, size = m.geom_pos[gid], m.geom_size[gid]
        if pos[2] - size[2] > -g.depth / 2 or pos[2] + size[2] < -g.depth / 2:
            continue  # not cut by the mid-plane (the floor, the support)
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, m.geom_quat[gid])
        r = r.reshape(3, 3)[:2, :2]
        corners = np.array([[sx * size[0], sy * size[1]] for sx, sy in
                            ((1, 1), (1, -1), (-1, -1), (-1, 1))]) @ r.T + pos[:2]
        ax.add_patch(Polygon(grow(corners), closed=True, fc="#8c99b3", ec="#3b4660", lw=0.6))
    if g.shape == "round":
        ax.add_patch(Circle((0, 0), hx, fc="#d98c33", ec="k", lw=0.6))
        ax.add_patch(Circle((0, 0), hx - g.pin_chamfer, fill=False, ec="k", lw=0.4, ls="--"))
    else:
        ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, fc="#d98c33", ec="k", lw=0.6))
    ax.set_xlim(-span, span)
    ax.set_ylim(-span, span)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO_ROOT / "docs" / "parts_sections.png"))
    args = ap.parse_args(argv)
    suite = load_suite(REPO_ROOT / "suites" / "nist_atb1.yaml")
    rows = [s for s in suite.scenarios if not s.name.endswith(("_half", "_fifth"))]
    fig, axes = plt.subplots(2, 4, figsize=(10, 5.4))
    for ax, sc in zip(axes.ravel(), rows, strict=True):
        g = Geometry.of(sc.scenario().sample(np.random.default_rng(0)))
        cw = (g.clearance_width or g.clearance) * 1e3
        draw(ax, g, f"{sc.name}: {g.clearance * 1e3:.3g}"
                    + (f" / {cw:.3g}" if g.shape == "rectangular" else "") + " mm per side")
    fig.suptitle(f"ATB1 pins in their holes at the plate's mid-plane (clearance drawn "
                 f"{EXAGGERATE:g}x; dashed: the pin chamfer's tip)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
