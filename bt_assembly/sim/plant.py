"""The simulated cell as the control loop's plant (:class:`bt_assembly.control.plant.Plant`).

:class:`SimPlant` joins a :class:`~bt_assembly.sim.cell.Cell` (MuJoCo model and true state)
and its :class:`~bt_assembly.sim.sensors.Sensors` (noise, faults, tare) behind the plant
interface: measurements come from the sensors, joint targets go to the arm's position
actuators (``data.ctrl[:6]``), a step is one ``mj_step`` with its NaN/Inf and instability
checks, and the kinematics are the model's (``mj_kinematics`` / ``mj_jacSite`` for the numpy
reference, the hinge chain's model arrays for the compiled kernel).

It also keeps what only the simulation knows, for the record and the checks, never for
control: per step, the true force between the peg and the fixture
(:attr:`SimPlant.contact_force`, :mod:`bt_assembly.sim.contact_force`), its peak, the step it
came on and the count of steps above :attr:`SimPlant.contact_limit` (the honest accounting of
:mod:`bt_assembly.suites.episode`); the peak true wrist force over the steps
(:attr:`SimPlant.peak_force`, the norm of the noise-free compensated F/T force of each step's
measurement, tool inertia included) and :meth:`true_force`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from bt_assembly.control.plant import (
    C_ARM,
    I_FT,
    I_FT_LINK,
    I_FT_SAME,
    I_QPOS,
    I_SIZE,
    I_TCP,
    I_TCP_LINK,
    I_TCP_SAME,
    KinematicModel,
    ToolKinematics,
)
from bt_assembly.errors import SimulationError
from bt_assembly.sim.cell import Cell
from bt_assembly.sim.contact_force import peg_fixture_force
from bt_assembly.sim.sensors import Sensors

_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADCTRL)


@njit(cache=True, error_model="numpy")
def physics_status(qacc: np.ndarray, qpos: np.ndarray, warning_number: np.ndarray,
                   warnings: np.ndarray, last_true: np.ndarray) -> float:
    """After ``mj_step``: ``-1`` when ``qacc`` or ``qpos`` holds NaN/Inf, else ``-2 - w``
    for the first ``w`` of ``warnings`` (indices into ``warning_number``) raised since the
    last reset, else the norm of the true force ``last_true[:3]`` [N] (>= 0, for the
    peak)."""
    for i in range(qacc.shape[0]):
        if not math.isfinite(qacc[i]):
            return -1.0
    for i in range(qpos.shape[0]):
        if not math.isfinite(qpos[i]):
            return -1.0
    for w in warnings:
        if warning_number[w] > 0:
            return -2.0 - w
    return math.sqrt(last_true[0] * last_true[0] + last_true[1] * last_true[1]
                     + last_true[2] * last_true[2])


class SimPlant:
    """The cell's arm, gripper and F/T sensor as a :class:`~bt_assembly.control.plant.Plant`.

    Args:
        cell: the cell (its ``data`` object stays the same for the plant's life).
        sensors: the episode's sensing of that cell.
    """

    peak_force: float
    """Largest true wrist force [N] (the compensated F/T force, noise-free: contact plus
    tool inertia) seen after a step since the last reset_peak."""
    peak_force_t: float
    """Simulated time [s] of that step."""
    steps: int
    """Steps since the last reset_peak (the 500 Hz tick count)."""
    peak_contact_force: float
    """Largest :attr:`contact_force` [N] since the last reset_peak."""
    peak_contact_step: int
    """The step (1-based, :attr:`steps`) of that peak; 0: none yet."""
    peak_contact_t: float
    """Simulated time [s] of that step."""
    steps_over_limit: int
    """Steps whose :attr:`contact_force` exceeded :attr:`contact_limit`."""
    first_over_t: float | None
    """Simulated time [s] of the first such step (None: none)."""
    window_peak: float
    """Largest :attr:`contact_force` [N] since the last :meth:`take_window_peak`."""

    def __init__(self, cell: Cell, sensors: Sensors) -> None:
        if sensors.cell is not cell:
            raise ValueError("SimPlant: the sensors read another cell")
        self.cell = cell
        self.sensors = sensors
        self.n_joints = int(cell.robot.n_joints)
        self.dt = float(cell.model.opt.timestep)
        d = cell.data
        self._model, self._data = cell.model, d
        self._ctrl = d.ctrl
        self._status_views = (d.qacc, d.qpos, d.warning.number)
        self._warn_idx = np.array([int(w) for w in _WARNINGS], dtype=np.int64)
        self._kin: mujoco.MjData | None = None  # private data of tool_kinematics
        self._jacp = np.zeros((3, cell.model.nv))
        self._jacr = np.zeros((3, cell.model.nv))
        self._fixture_mask = np.zeros(cell.model.ngeom, dtype=np.bool_)
        self._fixture_mask[cell.hole_geoms] = True
        self._peg_geom = int(cell.peg_geom)
        self.contact_limit = math.inf
        """The part's force limit [N] the steps above which are counted (the scenario's
        ``force_limit_n``, set by the episode)."""
        self.contact_force = 0.0
        """True peg-fixture contact force [N] after the last step."""
        self.reset_peak()
        self.joints = sensors.joints
        self.wrench = sensors.wrench
        self.measure = sensors.measure

    # -- the Plant interface -------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self._data.time)

    def servo_positions(self) -> np.ndarray:
        """The arm's true joint positions (n,) [rad]: where the position servos are."""
        return self._data.qpos[self.cell.arm_qpos_adr].copy()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits (n,) each [rad] (the model's joint ranges)."""
        r = self.cell.arm_range
        return r[:, 0].copy(), r[:, 1].copy()

    def command(self, q_target: np.ndarray) -> None:
        """Arm joint targets (n,) [rad] into the position actuators (``ctrl[:n]``)."""
        self._ctrl[:self.n_joints] = q_target

    def target_buffer(self) -> np.ndarray:
        """``data.ctrl``: its first n entries are the arm's joint targets."""
        return self._ctrl

    def step(self) -> None:
        """One ``mj_step``; NaN/Inf or a MuJoCo instability warning raises
        :class:`SimulationError`. Updates :attr:`peak_force` from the step's measurement."""
        d = self._data
        mujoco.mj_step(self._model, d)
        qacc, qpos, warn = self._status_views
        f = physics_status(qacc, qpos, warn, self._warn_idx, self.sensors.last_true)
        if f < 0.0:
            self._raise_physics(-1 if f == -1.0 else int(-2.0 - f))
        if f > self.peak_force:
            self.peak_force, self.peak_force_t = f, float(d.time)
        self.steps += 1
        if d.ncon:
            c = d.contact
            fc = peg_fixture_force(c.geom1, c.geom2, c.efc_address, c.dim, c.frame,
                                   d.efc_force, self._peg_geom, self._fixture_mask)
        else:
            fc = 0.0
        self.contact_force = fc
        if fc > self.window_peak:
            self.window_peak = fc
        if fc > self.peak_contact_force:
            self.peak_contact_force, self.peak_contact_step = fc, self.steps
            self.peak_contact_t = float(d.time)
        if fc > self.contact_limit:
            self.steps_over_limit += 1
            if self.first_over_t is None:
                self.first_over_t = float(d.time)

    def tool_kinematics(self, q: np.ndarray) -> ToolKinematics:
        """``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` of the arm joints ``q`` (n,) on a
        private ``MjData``: tcp and F/T site poses and the tcp Jacobian (6, n), world frame."""
        c, m = self.cell, self._model
        if self._kin is None:
            self._kin = mujoco.MjData(m)
        k = self._kin
        k.qpos[c.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        mujoco.mj_jacSite(m, k, self._jacp, self._jacr, c.tcp_site)
        jac = np.vstack([self._jacp[:, c.arm_dof_adr], self._jacr[:, c.arm_dof_adr]])
        return ToolKinematics(k.site_xpos[c.tcp_site], k.site_xmat[c.tcp_site].reshape(3, 3),
                              k.site_xpos[c.ft_site], k.site_xmat[c.ft_site].reshape(3, 3),
                              jac)

    def kinematic_model(self) -> KinematicModel:
        """The hinge chain from the world to the tcp site (see :func:`arm_chain`)."""
        c, m = self.cell, self._model
        chain, links = arm_chain(c)
        idx = np.zeros(I_SIZE, dtype=np.int64)
        idx[I_QPOS:I_QPOS + self.n_joints] = c.arm_qpos_adr
        idx[I_TCP] = c.tcp_site
        idx[I_FT] = c.ft_site
        idx[I_TCP_LINK] = links[0]
        idx[I_FT_LINK] = links[1]
        idx[I_TCP_SAME] = m.site_sameframe[c.tcp_site]
        idx[I_FT_SAME] = m.site_sameframe[c.ft_site]
        return KinematicModel(m.body_pos, m.body_quat, m.jnt_pos, m.jnt_axis, m.qpos0,
                              m.site_pos, m.site_quat, idx, chain)

    # -- the simulation's own readings (records and checks) ------------------------------
    def reset_peak(self) -> None:
        """Clears the peaks, the step count and the steps above the limit (at construction
        and at the start of an episode)."""
        self.peak_force = 0.0
        self.peak_force_t = 0.0
        self.steps = 0
        self.peak_contact_force = 0.0
        self.peak_contact_step = 0
        self.peak_contact_t = 0.0
        self.steps_over_limit = 0
        self.first_over_t = None
        self.window_peak = 0.0

    def take_window_peak(self) -> float:
        """:attr:`window_peak` [N], cleared for the next window (a policy period's trace
        value)."""
        f, self.window_peak = self.window_peak, 0.0
        return f

    def true_force(self) -> float:
        """Norm [N] of the true (noise-free, compensated) F/T force of the last
        measurement."""
        return float(np.linalg.norm(self.sensors.last_true[:3]))

    def _raise_physics(self, code: int) -> None:
        """Raises the SimulationError for ``code``: -1 NaN/Inf, else an mjtWarning."""
        t = self._data.time
        if code == -1:
            raise SimulationError(f"physics produced NaN/Inf at t={t:.3f} s")
        raise SimulationError(f"MuJoCo instability warning {mujoco.mjtWarning(code).name} at "
                              f"t={t:.3f} s")


def arm_chain(cell: Cell) -> tuple[np.ndarray, tuple[int, int]]:
    """The kinematic chain from the world to the tcp site's body, for the compiled
    kinematics: rows (body, hinge joint or -1, arm joint index or -1), root first, and the
    chain positions of the tcp and ft site bodies. Raises ValueError where the model is not
    one the compiled path covers (the numpy backend covers any)."""
    m = cell.model
    arm_q = [int(a) for a in cell.arm_qpos_adr]
    body = int(m.site_bodyid[cell.tcp_site])
    bodies = []
    while body != 0:
        bodies.append(body)
        body = int(m.body_parentid[body])
    bodies.reverse()
    rows = []
    for b in bodies:
        nj = int(m.body_jntnum[b])
        if nj > 1 or int(m.body_mocapid[b]) >= 0:
            raise ValueError(f"backend='numba': body {m.body(b).name!r} on the tcp chain has "
                             f"{nj} joints or is a mocap body; use backend='numpy'")
        j = int(m.body_jntadr[b]) if nj else -1
        k = -1
        if j >= 0:
            qadr = int(m.jnt_qposadr[j])
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or qadr not in arm_q:
                raise ValueError(f"backend='numba': joint {m.joint(j).name!r} on the tcp chain "
                                 "is not one of the arm's hinges; use backend='numpy'")
            k = arm_q.index(qadr)
        rows.append((b, j, k))
    if sorted(r[C_ARM] for r in rows if r[C_ARM] >= 0) != list(range(len(arm_q))):
        raise ValueError("backend='numba': the arm joints are not all on the tcp chain; "
                         "use backend='numpy'")
    ft_body = int(m.site_bodyid[cell.ft_site])
    if ft_body not in bodies:
        raise ValueError("backend='numba': the ft site is not on the tcp chain; use "
                         "backend='numpy'")
    for site in (cell.tcp_site, cell.ft_site):
        if int(m.site_sameframe[site]) not in (0, 1, 3):  # none, body, body rotation
            raise ValueError("backend='numba': a site framed by the body inertia; use "
                             "backend='numpy'")
    links = (bodies.index(int(m.site_bodyid[cell.tcp_site])), bodies.index(ft_body))
    return np.array(rows, dtype=np.int64).reshape(-1, 3), links
