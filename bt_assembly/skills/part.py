"""What a skill may know of the part it assembles: the geometry the user declares for it and
what its sensors read, and nothing of the simulated cell's true state.

:class:`Part` is a read-only view that :class:`~bt_assembly.skills.context.SkillContext`
hands the nodes as ``context.part``; the leaves and conditions read the part through it
rather than through the episode.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from bt_assembly.config import as_range

if TYPE_CHECKING:
    from bt_assembly.sim.episode import Episode


class Part:
    """The declared part of one run (over its ``episode``): the peg's side, the hole's chamfer
    and radial clearance, the insertion depth the task asks for and the scenario's deepest,
    and the in-hand slip sensor's reading."""

    def __init__(self, episode: Episode) -> None:
        self._episode = episode

    @property
    def peg_side(self) -> float:
        """The peg's side [m] (a square peg)."""
        return float(self._episode.params.peg_side)

    @property
    def chamfer(self) -> float:
        """The hole's chamfer [m]."""
        return float(self._episode.params.chamfer)

    @property
    def clearance(self) -> float:
        """The hole's radial clearance [m]."""
        return float(self._episode.params.clearance)

    @property
    def insert_depth(self) -> float:
        """The insertion depth this run's task asks for [m]."""
        return float(self._episode.params.insert_depth)

    @property
    def deepest_insert_depth(self) -> float:
        """The deepest insertion depth the scenario declares [m] (the upper end of its
        ``insert_depth_m``)."""
        return float(as_range(self._episode.scenario["insert_depth_m"])[1])

    def in_hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The in-hand slip sensor's reading: the peg's pose (position [m], rotation (3, 3)) in
        the gripper mount frame."""
        return self._episode.peg_in_mount()


__all__ = ["Part"]
