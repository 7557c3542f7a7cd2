"""The plant interface: what :class:`~bt_assembly.control.loop.ControlLoop` needs of a robot.

Control owns this interface; a plant implements it (the simulated cell:
:class:`bt_assembly.sim.plant.SimPlant`). Nothing in :mod:`bt_assembly.control` knows how a
plant senses, steps or is modelled, only these calls:

* :meth:`Plant.joints` / :meth:`Plant.wrench`: one measurement each (whatever noise or faults
  the plant has), joints first; :meth:`Plant.measure` is both at once into a flat buffer, for
  the compiled loop, and must equal ``joints()`` followed by ``wrench()``;
* :meth:`Plant.servo_positions`: the joint positions the servo controller holds (the start of
  a joint reference, not an observation);
* :meth:`Plant.command` / :meth:`Plant.target_buffer`: the joint targets of the position
  servos (the next :meth:`Plant.step` sends them);
* :meth:`Plant.step`: advances the plant by :attr:`Plant.dt`; a physical failure raises
  :class:`~bt_assembly.errors.SimulationError`;
* :meth:`Plant.tool_kinematics`: forward kinematics and tool Jacobian of given joint
  positions; :meth:`Plant.kinematic_model`: the same kinematics as arrays the compiled kernel
  evaluates (:mod:`bt_assembly.control.kernel`), or ``None`` where the plant has none.

Frames and units. World frame of the plant, metres, radians, newtons. The *tool point* (tcp)
is the nominal peg tip; the *sensor frame* is the F/T sensor's. A wrench is ``(force (3),
torque (3))`` applied **by the tool to the environment**, in the sensor frame, torque about
the sensor origin. Joint vectors have :attr:`Plant.n_joints` entries in the arm's order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

# -- layout of KinematicModel.idx ---------------------------------------------------------
I_QPOS = 0  # the n arm joints' qpos addresses (room for 7, the kernel's NMAX)
I_TCP, I_FT = 7, 8  # site ids of the tool point and the F/T sensor
I_TCP_LINK, I_FT_LINK = 9, 10  # position of each site's body in the chain
I_TCP_SAME, I_FT_SAME = 11, 12  # each site's mjtSameFrame
I_SIZE = 13
# chain rows (root first): body id, hinge joint id or -1, arm joint index (0..n-1) or -1
C_BODY, C_JNT, C_ARM = 0, 1, 2


@dataclass(frozen=True)
class ToolKinematics:
    """Forward kinematics of one joint configuration, world frame.

    ``tcp_pos`` (3,) [m] and ``tcp_rot`` (3, 3) of the tool point; ``ft_pos`` (3,) [m] and
    ``ft_rot`` (3, 3) of the F/T sensor frame; ``jac`` (6, n): the tool point's Jacobian,
    translation rows [m/rad] first, then rotation rows [1], columns in joint order.
    """

    tcp_pos: np.ndarray
    tcp_rot: np.ndarray
    ft_pos: np.ndarray
    ft_rot: np.ndarray
    jac: np.ndarray


@dataclass(frozen=True)
class KinematicModel:
    """A serial hinge chain in MuJoCo's model format, as the compiled kernel evaluates it
    (:mod:`bt_assembly.control.kernel_chain`, MuJoCo's own formulas).

    ``body_pos`` (nbody, 3), ``body_quat`` (nbody, 4), ``jnt_pos`` (njnt, 3), ``jnt_axis``
    (njnt, 3), ``qpos0`` (nq,), ``site_pos`` (nsite, 3), ``site_quat`` (nsite, 4): the model
    arrays (live views: a change to the model shows at the next tick). ``idx``: int64
    (:data:`I_SIZE`, offsets ``I_*``): the arm's qpos addresses, the tcp and F/T site ids,
    the positions of their bodies in ``chain`` and their ``mjtSameFrame``. ``chain``: int64
    (nrows, 3) rows
    (body id, hinge joint id or -1, arm joint index or -1) from the world's child to the tcp
    site's body.
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    jnt_pos: np.ndarray
    jnt_axis: np.ndarray
    qpos0: np.ndarray
    site_pos: np.ndarray
    site_quat: np.ndarray
    idx: np.ndarray
    chain: np.ndarray


class Plant(Protocol):
    """A position-controlled arm with a wrist F/T sensor (see the module docstring)."""

    dt: float
    """Length of one :meth:`step` [s]."""
    n_joints: int
    """Number of arm joints ``n``."""

    @property
    def time(self) -> float:
        """The plant's clock [s]."""
        ...

    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured joint positions [rad] and velocities [rad/s], (n,) each (fresh arrays)."""
        ...

    def wrench(self) -> np.ndarray:
        """Measured tool wrench (6,) [N, N m], sensor frame (a fresh array)."""
        ...

    def measure(self, out: np.ndarray) -> None:
        """``joints()`` then ``wrench()`` into ``out[:2n + 6]`` (float64): positions,
        velocities, wrench."""
        ...

    def servo_positions(self) -> np.ndarray:
        """Joint positions (n,) [rad] as the servo controller holds them (a copy)."""
        ...

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint position limits (n,) each [rad]."""
        ...

    def command(self, q_target: np.ndarray) -> None:
        """Sets the servos' joint targets (n,) [rad] for the next :meth:`step`."""
        ...

    def target_buffer(self) -> np.ndarray:
        """The float64 array whose first n entries are the servos' joint targets (written in
        place by the compiled loop; the same array for the plant's life)."""
        ...

    def step(self) -> None:
        """Advances by :attr:`dt`; raises :class:`~bt_assembly.errors.SimulationError` on a
        physical failure (NaN/Inf, instability)."""
        ...

    def tool_kinematics(self, q: np.ndarray) -> ToolKinematics:
        """Forward kinematics of the joint positions ``q`` (n,) [rad]."""
        ...

    def kinematic_model(self) -> KinematicModel | None:
        """The kinematics as arrays for the compiled kernel; ``None``: the plant has none
        (the loop then needs ``backend="numpy"``). Raises ValueError where the chain is not
        one the kernel covers."""
        ...
