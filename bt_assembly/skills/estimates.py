"""What the skills estimate about the peg and the bore beyond the detector's hole frame.

The detector reports the hole frame (the task frame, :meth:`ControlLoop.set_task_frame
<bt_assembly.control.loop.ControlLoop.set_task_frame>`) level, and forward kinematics
assumes the peg sits straight in the grasp. A run refines both:

* the probed tilts (``ProbeTilt``): the in-hand tilt ``alpha`` corrects the controller's tip
  model (:meth:`Estimates.apply_tilt`), the fixture tilt ``beta`` gives the bore axis
  (:meth:`Estimates.bore_rotation`); optionally the estimate then follows the peg's in-hand
  rotation about the pad normal as the in-hand slip sensor reads it
  (:meth:`Estimates.follow_in_hand_rotation`: the peg turns in the grasp when loaded);
* the localised entrance (``Engage``): the align goal ``x_g^align`` the insertion starts from;
* the entrance a search found (``SpiralSearch``): where the tip dropped, as an offset from the
  detected axis, which later centring moves aim at instead of the detector's estimate
  (:meth:`Estimates.entrance_offset`);
* the lasting in-hand slip (:class:`SlipEstimate`), which tells a loosening grasp from its
  elastic give;
* the in-hand axial slip, read as an in-hand slip sensor would (the true peg pose in the
  gripper mount frame against the pose at the start of the run), which corrects the tip
  depth (:meth:`Estimates.tip_depth`).

The tilt estimate, the align goal and the found entrance are what a resume carries over
(:meth:`Runner.checkpoint <bt_assembly.skills.runner.Runner.checkpoint>`).
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from bt_assembly.geometry import rot_x, rot_y

if TYPE_CHECKING:
    from bt_assembly.control.loop import ControlLoop
    from bt_assembly.control.reference import Observation
    from bt_assembly.sim.episode import Episode


SLIP_HOLD_S = 0.1
"""How long [s] an in-hand slip must last to count (:class:`SlipEstimate`): the grasp's elastic
give under the tool's inertia (0.45 mm on the 2F-85, 1.3 mm on the Panda hand as the first
move starts) springs back within it, a slip does not."""


class SlipEstimate:
    """The in-hand slip that lasts: fed the slip sensor's reading at the end of every policy
    period (:meth:`update`), :attr:`sustained` is the least reading over the last ``hold_s``
    and :attr:`growth` how far that stands above the least it has been in the run (the
    settled grasp).

    A grip that lets go slips faster than a period's check can follow (a peg with no grip
    force pushed 2 mm up the pads within 75 ms by a 3 N touch): with :attr:`fast_m` set,
    the skill context reads the sensor on every control tick and ends the period on the
    tick the slip passes it (:meth:`check_fast`), recording :attr:`fast_trip`; the tree's
    ``GripHolds`` invariant then stops the robot. :attr:`fast_m` must stand above the
    grasp's elastic give, which the lasting slip ignores."""

    def __init__(self, hold_s: float = SLIP_HOLD_S) -> None:
        self.hold_s = float(hold_s)
        self._recent: deque[tuple[float, float]] = deque()
        self.sustained = 0.0
        """The least slip [m] over the last ``hold_s`` (0 until that long has been seen)."""
        self.settled: float | None = None
        """The least :attr:`sustained` so far [m]; ``None`` before the first full window."""
        self.fast_m = 0.0
        """The slip [m] that ends a period at once (0: not watched)."""
        self.fast_trip: tuple[float, float] | None = None
        """``(t, slip)`` of the tick the slip passed :attr:`fast_m`."""

    def check_fast(self, t: float, slip: float) -> bool:
        """One control tick's reading ``slip`` [m] at time ``t`` [s]: True (and
        :attr:`fast_trip` recorded) when it passes :attr:`fast_m`."""
        if self.fast_m and slip > self.fast_m:
            if self.fast_trip is None:
                self.fast_trip = (t, slip)
            return True
        return False

    def update(self, t: float, slip: float) -> None:
        """Adds the reading ``slip`` [m] at simulated time ``t`` [s]."""
        recent = self._recent
        recent.append((t, slip))
        while len(recent) > 1 and recent[1][0] <= t - self.hold_s:
            recent.popleft()
        if t - recent[0][0] < self.hold_s - 1e-9:
            return
        self.sustained = min(s for _, s in recent)
        self.settled = (self.sustained if self.settled is None
                        else min(self.settled, self.sustained))

    @property
    def growth(self) -> float:
        """How far [m] the lasting slip stands above the settled grasp's."""
        return 0.0 if self.settled is None else self.sustained - self.settled


class Estimates:
    """The estimates of one run (module docstring), over its ``episode`` and ``loop``.

    ``tilt``: ``(alpha, beta)`` [rad] once probed, else ``None``; ``align_goal``: the
    localised entrance pose ``(pos (3,), rot (3, 3))``, task frame, once engaged, else
    ``None``; ``found_entrance``: the lateral offset (2,) [m] from the detected axis, in the
    plane normal to the estimated bore axis, where a search felt the tip drop into the
    entrance, else ``None``; ``grasp_ref``: the true peg pose in the gripper mount frame at
    the start of the run (position [m], rotation), the slip sensor's reference;
    ``mirror_sense``: +1 or -1 once a probe turned the peg face away from flat
    (``ProbeTilt.pivot_margin_rad``: the sign the in-hand tilt then has, the opposite of the
    turn) or an approach mirrored an estimate (``Approach.mirror_estimate``), else 0; the
    next probe forgets it."""

    def __init__(self, episode: Episode, loop: ControlLoop) -> None:
        self.episode = episode
        self.loop = loop
        self.tilt: tuple[float, float] | None = None
        self.follows_rotation = False
        self._rot_at_tilt = 0.0
        self.align_goal: tuple[np.ndarray, np.ndarray] | None = None
        self.found_entrance: np.ndarray | None = None
        self.mirror_sense = 0.0
        p = episode.grasp_dims
        self._pivot_in_tcp = np.array([0.0, 0.0, p["tcp"] - p["pad_mid"]])
        self.grasp_ref = episode.peg_in_mount()
        tip = episode.peg_tip_in_mount() - self.grasp_ref[0]
        self._grasp_tip_dir = tip / np.linalg.norm(tip)  # peg centre -> tip, mount frame
        self.slip = SlipEstimate()

    def apply_tilt(self, alpha: float, beta: float, follow_rotation: bool = False) -> None:
        """Corrects the tip model for an estimated in-hand tilt ``alpha`` [rad] about the pad
        normal (tcp x), pivoting about the pads' middle; ``beta`` [rad] (the hole's tilt) is
        kept for the bore axis. With ``follow_rotation``, :meth:`follow_in_hand_rotation`
        adds the in-hand rotation from now on."""
        self._set_alpha(alpha)
        self.tilt = (float(alpha), float(beta))
        self.follows_rotation = bool(follow_rotation)
        self._rot_at_tilt = self.in_hand_rotation()

    def _correction(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
        """The tip model's correction (offset (3,) [m], rotation (3, 3); tcp-site frame) for an
        in-hand tilt ``alpha`` [rad] about the pad normal, pivoting about the pads' middle."""
        r = rot_x(alpha)
        return self._pivot_in_tcp - r @ self._pivot_in_tcp, r

    def _set_alpha(self, alpha: float) -> None:
        self.loop.set_tool_correction(*self._correction(alpha))

    def in_hand_rotation(self) -> float:
        """The peg's rotation [rad] in the grasp about the pad normal since the start of the
        run, as the in-hand slip sensor reads it (the one
        :class:`~bt_assembly.skills.conditions.PegGrasped` uses)."""
        d = self._in_hand_rotation_matrix()
        return float(np.arctan2(d[2, 1], d[1, 1]))

    def in_hand_turn(self) -> float:
        """The angle [rad] the peg has turned in the grasp since the start of the run, about any
        axis, as the in-hand slip sensor reads it (what
        :class:`~bt_assembly.skills.conditions.PegGrasped` bounds)."""
        cos = np.clip((np.trace(self._in_hand_rotation_matrix()) - 1.0) / 2.0, -1.0, 1.0)
        return float(np.arccos(cos))

    def _in_hand_rotation_matrix(self) -> np.ndarray:
        """The peg's rotation (3, 3) in the grasp since the start of the run, mount frame."""
        return self.grasp_ref[1].T @ self.episode.peg_in_mount()[1]

    def follow_in_hand_rotation(self) -> None:
        """With a following estimate (:meth:`apply_tilt`), adds the in-hand rotation since the
        last call to ``alpha`` and corrects the tip model again (called once per policy
        period); else nothing."""
        if not self.follows_rotation or self.tilt is None:
            return
        now = self.in_hand_rotation()
        if now == self._rot_at_tilt:
            return
        alpha = self.tilt[0] + now - self._rot_at_tilt
        self._rot_at_tilt = now
        self._set_alpha(alpha)
        self.tilt = (alpha, self.tilt[1])

    def pivot_tilt(self, side: float) -> float:
        """The in-hand tilt [rad] at which the lowest corner of a face of ``side`` [m] lies
        right under the grasp pivot, ``atan(side / (2 L))`` (``L`` the pivot-to-tip lever).
        Tilted less, the contact force on that corner turns the face flat about the pivot;
        tilted more, it lies beyond the pivot and turns the face further away, and so does a
        probe that yields to its torque."""
        return math.atan2(side / 2.0, float(np.linalg.norm(self._pivot_in_tcp)))

    def mirrored_tilt(self, side: float, max_tilt: float) -> float:
        """The in-hand tilt [rad] to assume after a probe turned the face away from flat
        (:attr:`mirror_sense`): the middle of the tilts beyond the pivot, ``(pivot_tilt +
        max_tilt) / 2``, in the sense of ``mirror_sense``; 0 without one. Any tilt within
        ``pivot_tilt`` of the true one leaves the face inside the pivot, where a probe turns
        it flat, so the middle serves every tilt up to ``max_tilt`` [rad] when
        ``max_tilt < 3 pivot_tilt``."""
        return self.mirror_sense * (self.pivot_tilt(side) + float(max_tilt)) / 2.0

    def corner_drop(self, side: float, max_tilt: float) -> float:
        """How far [m] below the nominal tip the lowest point of the peg's face can reach when
        the peg sits tilted in the grasp by up to ``max_tilt`` [rad] about the pad normal
        (pivoting about the pads' middle), for a face of ``side`` [m]: the face's edge drops
        ``(side / 2) sin(a)`` below the face centre while the swing about the pivot raises the
        centre by ``L (1 - cos(a))`` (``L`` the pivot-to-tip lever), largest over ``|a| <=
        max_tilt`` at ``a = min(max_tilt, atan(side / (2 L)))``."""
        lever = float(np.linalg.norm(self._pivot_in_tcp))
        a = min(float(max_tilt), self.pivot_tilt(side))
        return (side / 2.0) * math.sin(a) - lever * (1.0 - math.cos(a))

    def tip_height_with_tilt(self, obs: Observation, alpha: float) -> float:
        """Task-frame height [m] of the tip that the model corrected for an in-hand tilt
        ``alpha`` [rad] puts at ``obs`` (an observation taken with the nominal tip model). With
        the peg face lying flat on the fixture top this is about 0; with the face still on an
        edge it is about ``(side / 2) sin(tilt error)`` higher."""
        return self.tip_height_at(obs.pos, obs.rot, alpha)

    def tip_height_at(self, pos: np.ndarray, rot: np.ndarray, alpha: float) -> float:
        """:meth:`tip_height_with_tilt` for a nominal tip pose ``pos`` (3,) [m], ``rot`` (3, 3),
        task frame."""
        offset, _ = self._correction(alpha)
        return float(pos[2] + (rot @ offset)[2])

    def clear_tilt(self) -> None:
        """Forgets the tilt estimate: the nominal tip model, the detected bore axis."""
        self.loop.set_tool_correction(np.zeros(3), np.eye(3))
        self.tilt = None
        self.follows_rotation = False

    def entrance_offset(self) -> np.ndarray:
        """Where centring moves aim, as a lateral offset (3,) [m] from the detected axis in the
        plane normal to the estimated bore axis (z = 0): the found entrance once a search
        found one, else zero (the detector's estimate)."""
        if self.found_entrance is None:
            return np.zeros(3)
        return np.array([self.found_entrance[0], self.found_entrance[1], 0.0])

    def bore_rotation(self) -> np.ndarray:
        """The estimated bore axis as a rotation (3, 3) of the task frame: the probed fixture
        tilt ``beta`` about y, the identity before any estimate."""
        return rot_y(self.tilt[1]) if self.tilt is not None else np.eye(3)

    def in_hand_slip(self) -> float:
        """How far [m] the peg has moved in the hand since the start of the run (the norm of
        its translation in the gripper mount frame), as the in-hand slip sensor reads it."""
        pos, _ = self.episode.peg_in_mount()
        return float(np.linalg.norm(pos - self.grasp_ref[0]))

    def axial_slip(self) -> float:
        """How far [m] the peg has slid back into the hand along its own axis since the start
        of the run (positive: the tip is that much closer to the gripper than the tip model
        says), as the in-hand slip sensor reads it (the one
        :class:`~bt_assembly.skills.conditions.PegGrasped` uses)."""
        pos, _ = self.episode.peg_in_mount()
        return float(-(pos - self.grasp_ref[0]) @ self._grasp_tip_dir)

    def tip_depth(self, obs: Observation) -> float:
        """Depth [m] of the tip below the detected entrance: the kinematic tip's in ``obs``,
        less the axial in-hand slip (:meth:`axial_slip`)."""
        return -float(obs.pos[2]) - self.axial_slip()
