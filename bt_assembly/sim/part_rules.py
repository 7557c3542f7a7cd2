"""The part's declared geometry in a scenario: its shape, the pin's chamfer, how much of it
the gripper holds, and whether the hole goes through a plate over a support; with the
cross-field rules that refuse, at load, a part that cannot be built or held.

Shapes (``peg_shape``):

* ``square`` -- a box of side ``peg_side_m`` (the paper's peg, the default);
* ``round`` -- a cylinder whose **diameter** is ``peg_side_m`` (the same field, so a sweep over
  ``peg_side_m`` sweeps the size of either);
* ``rectangular`` -- a box of ``peg_width_m`` (across the fingers, task y) by ``peg_depth_m``
  (between the pads, along their normal, task x); ``peg_side_m`` is unused.

Frames: the pads close along task x, so the extent the gripper's stroke must span is the square's
side, the round pin's diameter or the rectangle's ``peg_depth_m``.

The hole (``hole_type``): ``blind`` -- a bore ``hole_depth_m`` deep with a floor (the default);
``through`` -- a hole through a plate ``hole_depth_m`` thick, with a support ``support_gap_m``
below the plate's underside. A pin is seated when it reaches the depth goal; on a through hole the
goal may be the support itself (``insert_depth_m`` up to the plate's thickness plus the gap).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bt_assembly.config import Param, as_range, line_of
from bt_assembly.errors import ConfigError

R = "range"
SHAPES = ("square", "round", "rectangular")
DEFAULT_GRASP_DEPTH_M = 0.042
"""The default grasp: the gripper covers the peg's top 42 mm (the 2F-85's pads, 37.6 mm, plus the
2 mm the peg's top stands above them, rounded up)."""
MIN_PART_SIZE_M = 0.004
"""The smallest cross-section side or diameter a part may declare [m]."""
STROKE_M = {"ur5e": 0.085, "panda": 0.08}
"""The gripper's stroke per robot [m]: the Robotiq 2F-85 opens 85 mm, the Franka hand 80 mm."""
MIN_FACE_FRAC = 0.5
"""The pin's chamfer leaves at least this fraction of its smallest side as a flat end face."""

PART_PARAMS: tuple[Param, ...] = (
    Param("peg_shape", "str", "square", "cross-section of the peg: square (side peg_side_m), "
          "round (diameter peg_side_m) or rectangular (peg_width_m x peg_depth_m)",
          choices=SHAPES),
    Param("peg_width_m", R, (0.0, 0.0), "rectangular peg: its side across the fingers "
          "(task y); 0 for the other shapes", lo=0.0, hi=0.12),
    Param("peg_depth_m", R, (0.0, 0.0), "rectangular peg: its side between the pads (along "
          "their normal, task x); 0 for the other shapes", lo=0.0, hi=0.12),
    Param("hole_clearance_width_m", R, (0.0, 0.0), "rectangular: the radial clearance along "
          "the width (task y), where it differs from hole_clearance_m (0: the same)", lo=0.0,
          hi=0.003),
    Param("peg_chamfer_m", R, (0.0, 0.0), "45-degree chamfer on the pin's tip edges (the "
          "hole's is hole_chamfer_m)", lo=0.0, hi=0.005),
    Param("grasp_depth_m", "float", DEFAULT_GRASP_DEPTH_M, "how much of the peg, from its "
          "top, the gripper's fingers cover", lo=0.005, hi=DEFAULT_GRASP_DEPTH_M),
    Param("hole_type", "str", "blind", "blind (a bore hole_depth_m deep with a floor) or "
          "through (a hole through a plate hole_depth_m thick over a support)",
          choices=("blind", "through")),
    Param("support_gap_m", "float", 0.02, "through holes: the support lies this far below "
          "the plate's underside (a pin resting on it is seated)", lo=0.0, hi=0.05),
)


def _field(pre: str, name: str) -> str:
    return pre + name


def check_part(values: dict[str, Any], file: str | None = None, pre: str = "",
               lines: Any = None) -> None:
    """The part's cross-field rules, at the ranges' worst ends; a one-line
    :class:`ConfigError` naming the field:

    * a rectangular peg declares both sides, at least :data:`MIN_PART_SIZE_M`; the other shapes
      leave ``peg_width_m`` and ``peg_depth_m`` at 0;
    * the side between the pads fits the gripper's stroke (:data:`STROKE_M`);
    * the pin's chamfer leaves a flat end face (:data:`MIN_FACE_FRAC` of the smallest side);
    * the grasp is not deeper than the shortest peg;
    * a through hole's depth goal lies at most on the support.
    """
    def hi(key: str) -> float:
        return float(as_range(values[key])[1])

    def lo(key: str) -> float:
        return float(as_range(values[key])[0])

    def fail(msg: str, key: str) -> ConfigError:
        return ConfigError(msg, file=file, line=line_of(lines, key), field=_field(pre, key))

    shape = values.get("peg_shape", "square")
    if shape == "rectangular":
        for key in ("peg_width_m", "peg_depth_m"):
            if lo(key) < MIN_PART_SIZE_M - 1e-12:
                raise fail(f"a rectangular peg needs {key} of at least "
                           f"{MIN_PART_SIZE_M * 1e3:.0f} mm, got {lo(key) * 1e3:g} mm", key)
        between, smallest, across_key = hi("peg_depth_m"), min(lo("peg_width_m"),
                                                               lo("peg_depth_m")), "peg_depth_m"
    else:
        for key in ("peg_width_m", "peg_depth_m", "hole_clearance_width_m"):
            if hi(key) != 0.0:
                raise fail(f"{key} is for a rectangular peg (peg_shape is {shape}; "
                           f"peg_side_m is its {'diameter' if shape == 'round' else 'side'})",
                           key)
        between, smallest, across_key = hi("peg_side_m"), lo("peg_side_m"), "peg_side_m"
    robot = str(values.get("robot", "ur5e"))
    stroke = STROKE_M.get(robot, STROKE_M["ur5e"])
    if between > stroke + 1e-12:
        raise fail(f"a {between * 1e3:g} mm pin is wider than the {robot} gripper's "
                   f"{stroke * 1e3:.0f} mm stroke", across_key)
    chamfer = hi("peg_chamfer_m") if "peg_chamfer_m" in values else 0.0
    if 2 * chamfer > (1 - MIN_FACE_FRAC) * smallest + 1e-12:
        raise fail(f"a {chamfer * 1e3:g} mm pin chamfer leaves less than "
                   f"{MIN_FACE_FRAC:.0%} of the {smallest * 1e3:g} mm side as an end face",
                   "peg_chamfer_m")
    grasp = float(values.get("grasp_depth_m", DEFAULT_GRASP_DEPTH_M))
    if grasp > lo("peg_length_m") + 1e-12:
        raise fail(f"a {grasp * 1e3:g} mm grasp is deeper than the {lo('peg_length_m') * 1e3:g}"
                   f" mm peg", "grasp_depth_m")
    if values.get("hole_type", "blind") == "through":
        floor = lo("hole_depth_m") + float(values.get("support_gap_m", 0.02))
        if hi("insert_depth_m") > floor + 1e-12:
            raise fail(f"depth goal up to {hi('insert_depth_m') * 1e3:.1f} mm, below the "
                       f"support {floor * 1e3:.1f} mm under the plate's top",
                       "insert_depth_m")


def part_values(v: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """The part's sampled values for :class:`~bt_assembly.sim.scenario.EpisodeParams`,
    drawn after every other field (a range draws, a fixed value does not), so that a scenario
    that declares none of them samples as it did before they existed."""
    def u(key: str) -> float:
        a, b = as_range(v.get(key, 0.0))
        return float(a) if a == b else float(rng.uniform(a, b))

    through = v.get("hole_type", "blind") == "through"
    return {"peg_shape": str(v.get("peg_shape", "square")), "peg_width": u("peg_width_m"),
            "peg_depth": u("peg_depth_m"), "clearance_width": u("hole_clearance_width_m"),
            "pin_chamfer": u("peg_chamfer_m"),
            "grasp_depth": float(v.get("grasp_depth_m", DEFAULT_GRASP_DEPTH_M)),
            "through": through,
            "support_gap": float(v.get("support_gap_m", 0.02)) if through else 0.0}


def yaw_period(shape: str) -> float:
    """The yaw symmetry of a shape's cross-section [rad]: a quarter turn for a square, a half
    turn for a rectangle, 0 for a round pin (every yaw fits)."""
    return {"square": math.pi / 2, "rectangular": math.pi}.get(shape, 0.0)


def fitting_yaw(shape: str, yaw: float, reference: float = 0.0) -> float:
    """The yaw [rad] nearest ``reference`` at which the part fits a hole at ``yaw``: ``yaw``
    itself when it lies within half the symmetry period of ``reference`` (unchanged, bit for
    bit), else ``yaw`` shifted by whole periods; ``reference`` for a round pin, which has no
    yaw to align."""
    period = yaw_period(shape)
    if period == 0.0:
        return float(reference)
    d = float(yaw) - float(reference)
    if abs(d) <= period / 2:
        return float(yaw)
    return float(yaw) - period * round(d / period)


__all__ = ["DEFAULT_GRASP_DEPTH_M", "MIN_PART_SIZE_M", "PART_PARAMS", "SHAPES", "STROKE_M",
           "check_part", "fitting_yaw", "part_values", "yaw_period"]
