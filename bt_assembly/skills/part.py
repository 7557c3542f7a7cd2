"""What a skill may know of the part it assembles: the geometry the user declares for it and
what its sensors read, and nothing of the simulated cell's true state.

:class:`Part` is a read-only view that :class:`~bt_assembly.skills.context.SkillContext`
hands the nodes as ``context.part``; the leaves and conditions read the part through it
rather than through the episode.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from bt_assembly.config import as_range

if TYPE_CHECKING:
    from bt_assembly.sim.episode import Episode


class Part:
    """The declared part of one run (over its ``episode``): the peg's shape and side, the chamfer
    and radial clearance, the insertion depth the task asks for and the scenario's deepest,
    and the in-hand slip sensor's reading."""

    def __init__(self, episode: Episode) -> None:
        self._episode = episode

    @property
    def shape(self) -> str:
        """The peg's declared cross-section: ``square``, ``round`` or ``rectangular``."""
        return str(self._episode.params.peg_shape)

    @property
    def peg_side(self) -> float:
        """The side [m] of the peg's face that the in-hand tilt rocks it over (the tilt probe's
        and the flat-contact test's lever): a square's side, a round pin's diameter, a
        rectangle's width (across the fingers, task y, the plane the in-hand tilt turns in)."""
        ep = self._episode.params
        return float(ep.peg_width if ep.peg_shape == "rectangular" else ep.peg_side)

    @property
    def yaw_period(self) -> float:
        """The yaw symmetry of the cross-section [rad] (a quarter turn for a square, half for a
        rectangle; 0 for a round pin, which has no yaw to align)."""
        from bt_assembly.sim.part_rules import yaw_period

        return yaw_period(self.shape)

    @property
    def chamfer(self) -> float:
        """The entrance's chamfer [m]: the hole's plus the pin's (either widens the width the
        entrance captures the tip over)."""
        ep = self._episode.params
        return float(ep.chamfer + ep.pin_chamfer)

    @property
    def clearance(self) -> float:
        """The hole's radial clearance [m] (a rectangle's: the smaller of its two)."""
        ep = self._episode.params
        if ep.clearance_width:
            return float(min(ep.clearance, ep.clearance_width))
        return float(ep.clearance)

    @property
    def insert_depth(self) -> float:
        """The insertion depth this run's task asks for [m]."""
        return float(self._episode.params.insert_depth)

    @property
    def deepest_insert_depth(self) -> float:
        """The deepest insertion depth the scenario declares [m] (the upper end of its
        ``insert_depth_m``)."""
        return float(as_range(self._episode.scenario["insert_depth_m"])[1])

    @property
    def scenario(self) -> Any:
        """The declared scenario (its fields and ranges, as the user wrote them; not the values
        this episode drew from them)."""
        return self._episode.scenario

    def in_hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The in-hand slip sensor's reading: the peg's pose (position [m], rotation (3, 3)) in
        the gripper mount frame."""
        return self._episode.peg_in_mount()


__all__ = ["Part"]
