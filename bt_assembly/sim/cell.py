"""The assembly cell: a Menagerie arm and gripper holding a square peg over a square hole,
compiled (:func:`make_cell`), with its ids, true-state readings and scene setters
(:class:`Cell`). The robots: :mod:`bt_assembly.sim.robots`; the model, its frames, contacts
and gravity compensation: :mod:`bt_assembly.sim.cell_spec`.

Grasp. The peg is held between the pads by friction. A settled grasp is computed once per
geometry (weld the peg while the fingers close, release it, let it settle) and cached; resets
restore it in microseconds. ``grasp: weld`` keeps the weld on (ablation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from bt_assembly.sim.cell_spec import Geometry, build_spec, entrance_height
from bt_assembly.sim.robots import ROBOTS

TIMESTEP = 0.002
"""The physics step of every cell [s]."""


def _quat_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle)
    return q


@dataclass
class GraspState:
    """A settled grasp, stored relative to the gripper mount (restored at every reset)."""

    finger_qpos: np.ndarray
    peg_pos_in_mount: np.ndarray
    peg_quat_in_mount: np.ndarray
    finger_ctrl: float


@dataclass
class Cell:
    """A compiled cell: model, data, ids and the cached settled grasp.

    Build with :func:`make_cell`. ``data`` is the true physical state; controllers observe it
    only through :mod:`bt_assembly.sim.sensors` (which adds noise) and never write it except
    through ``data.ctrl``.
    """

    geometry: Geometry
    model: mujoco.MjModel
    data: mujoco.MjData
    grasp_dims: dict[str, float]
    arm_qpos_adr: np.ndarray = field(init=False)
    arm_dof_adr: np.ndarray = field(init=False)
    finger_qpos_adr: np.ndarray = field(init=False)
    grasp: GraspState | None = None

    def __post_init__(self) -> None:
        m = self.model
        self.robot = robot = ROBOTS[self.geometry.robot]
        self.arm_qpos_adr = np.array([m.joint(n).qposadr[0] for n in robot.arm_joints])
        self.arm_dof_adr = np.array([m.joint(n).dofadr[0] for n in robot.arm_joints])
        arm_jnt = {m.joint(n).id for n in robot.arm_joints}
        self.arm_ctrl_adr = np.array([next(a for a in range(m.nu)
                                           if int(m.actuator_trntype[a])
                                           == int(mujoco.mjtTrn.mjTRN_JOINT)
                                           and int(m.actuator_trnid[a, 0]) == j)
                                      for j in (m.joint(n).id for n in robot.arm_joints)])
        if list(self.arm_ctrl_adr) != list(range(robot.n_joints)):
            raise ValueError(f"cell: the {robot.name} arm's actuators are not ctrl[0:"
                             f"{robot.n_joints}] in joint order")
        fj = [j for j in range(m.njnt) if j not in arm_jnt
              and int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                         int(mujoco.mjtJoint.mjJNT_SLIDE))]
        self.finger_qpos_adr = np.array([m.jnt_qposadr[j] for j in fj], dtype=np.int64)
        self.arm_range = np.array([m.jnt_range[j] for j in
                                   (m.joint(n).id for n in robot.arm_joints)])
        self.peg_qpos_adr = int(m.joint("peg_free").qposadr[0])
        self.peg_dof_adr = int(m.joint("peg_free").dofadr[0])
        self.peg_body = m.body("peg").id
        self.peg_geom = m.geom("peg").id
        self.peg_geoms = np.array([i for i in range(m.ngeom) if m.geom_bodyid[i]
                                   == self.peg_body])
        self.hole_body = m.body("hole").id
        self.mount_body = m.body(robot.mount).id
        self.tcp_site = m.site("tcp").id
        self.ft_site = m.site("ft").id
        self.peg_tip_site = m.site("peg_tip").id
        self.weld_eq = m.equality("grasp_weld").id
        self.finger_act = m.actuator(robot.finger_actuator).id
        self.hole_geoms = np.array([i for i in range(m.ngeom) if m.geom_bodyid[i] ==
                                    self.hole_body])
        self.pad_geoms = np.array([m.geom(n).id for n in robot.pads])
        # robot-environment contact: any geom of the arm or gripper (the robot's kinematic
        # tree, pads included) against a geom of the world body (table) or of the fixture
        body_of = np.asarray(m.geom_bodyid)
        self.robot_geom_mask = (np.asarray(m.body_rootid)[body_of]
                                == int(m.body_rootid[self.mount_body]))
        self.env_geom_mask = body_of == 0
        self.env_geom_mask[self.hole_geoms] = True
        self.grip_forcerange0 = np.array(m.actuator_forcerange[self.finger_act])
        self.grip_forcelimited0 = int(m.actuator_forcelimited[self.finger_act])
        adr = m.sensor("ft_force").adr[0]
        self.force_adr = slice(adr, adr + 3)
        adr = m.sensor("ft_torque").adr[0]
        self.torque_adr = slice(adr, adr + 3)

    # -- poses ------------------------------------------------------------------------------
    def mount_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True pose of the gripper mount (the tool flange) in the world: position (3,) [m] and
        rotation (3, 3), copies."""
        d = self.data
        return d.xpos[self.mount_body].copy(), d.xmat[self.mount_body].reshape(3, 3).copy()

    def peg_in_mount(self) -> tuple[np.ndarray, np.ndarray]:
        """True peg pose (position [m], rotation matrix) in the gripper mount frame."""
        d = self.data
        p_m, r_m = self.mount_pose()
        p = d.xpos[self.peg_body]
        r = d.xmat[self.peg_body].reshape(3, 3)
        return r_m.T @ (p - p_m), r_m.T @ r

    def peg_tip_in_mount(self) -> np.ndarray:
        """True peg tip position [m] in the gripper mount frame (what an in-hand slip sensor
        reads)."""
        p_m, r_m = self.mount_pose()
        return r_m.T @ (self.data.site_xpos[self.peg_tip_site] - p_m)

    def robot_env_contact(self) -> bool:
        """Whether any arm or gripper geom (finger pads included) touches the table or the
        hole fixture now (penetrating contacts only, ``dist <= 0``)."""
        d = self.data
        n = int(d.ncon)
        if n == 0:
            return False
        g1 = np.asarray(d.contact.geom1[:n])
        g2 = np.asarray(d.contact.geom2[:n])
        rob, env = self.robot_geom_mask, self.env_geom_mask
        hit = (rob[g1] & env[g2]) | (rob[g2] & env[g1])
        return bool(np.any(hit & (np.asarray(d.contact.dist[:n]) <= 0.0)))

    def set_grip_force_loss(self, loss_n: float) -> None:
        """Weakens the grasp: the finger actuator's force range shrinks by ``loss_n`` newtons
        of actuator force (0 restores the model's own range)."""
        if not math.isfinite(loss_n) or loss_n < 0.0:
            raise ValueError(f"grip force loss must be a finite number >= 0 N, got {loss_n}")
        m, a = self.model, self.finger_act
        if loss_n == 0.0:
            m.actuator_forcerange[a] = self.grip_forcerange0
            m.actuator_forcelimited[a] = self.grip_forcelimited0
            return
        full = float(np.max(np.abs(self.grip_forcerange0)))
        left = max(full - loss_n, 0.0)
        m.actuator_forcerange[a] = [-left, left]
        m.actuator_forcelimited[a] = 1

    def hole_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """True hole entrance frame (position, rotation) in the world."""
        d = self.data
        return d.xpos[self.hole_body].copy(), d.xmat[self.hole_body].reshape(3, 3).copy()

    def peg_tip(self) -> np.ndarray:
        """True peg tip position (3,) [m] in the world (the ``peg_tip`` site), a copy."""
        return self.data.site_xpos[self.peg_tip_site].copy()

    def peg_axis(self) -> np.ndarray:
        """The peg's true long axis in the world, unit (3,), pointing from its centre to its tip."""
        return self.data.xmat[self.peg_body].reshape(3, 3)[:, 2].copy()

    def insertion_depth(self) -> float:
        """Depth [m] of the true peg tip below the true entrance, along the true bore axis."""
        p_h, r_h = self.hole_pose()
        return float(-(r_h.T @ (self.peg_tip() - p_h))[2])

    def lateral_error(self) -> float:
        """Radial distance [m] of the true peg tip from the true bore axis."""
        p_h, r_h = self.hole_pose()
        local = r_h.T @ (self.peg_tip() - p_h)
        return float(np.hypot(local[0], local[1]))

    # -- setting the scene ------------------------------------------------------------------
    def set_materials(self, friction_peg: float, friction_hole: float) -> None:
        """Sets the sliding friction coefficients of the peg and of every hole fixture geom."""
        m = self.model
        for g in self.peg_geoms:
            m.geom_friction[g, 0] = friction_peg
        for g in self.hole_geoms:
            m.geom_friction[g, 0] = friction_hole

    def set_hole_pose(self, x: float, y: float, yaw: float, beta: float) -> None:
        """True hole pose: at (x, y) on the table, yaw about z, tilted by ``beta`` about its
        own y axis (through the entrance centre)."""
        q_yaw = _quat_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
        q_tilt = _quat_axis_angle(np.array([0.0, 1.0, 0.0]), beta)
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, q_yaw, q_tilt)
        self.model.body_pos[self.hole_body] = [x, y, entrance_height(self.geometry.depth,
                                                                     self.geometry.support_gap)]
        self.model.body_quat[self.hole_body] = q

    def set_arm(self, q: np.ndarray) -> None:
        """Puts the arm at joint positions ``q`` (n,) [rad] at rest, with the position servos'
        targets there too; the kinematics are not recomputed here."""
        d = self.data
        d.qpos[self.arm_qpos_adr] = q
        d.qvel[self.arm_dof_adr] = 0.0
        d.ctrl[:self.robot.n_joints] = q

    def place_peg_in_grasp(self, alpha: float = 0.0) -> None:
        """Restores the cached grasp relative to the current mount pose, with the peg
        rotated by ``alpha`` about the pad normal
        (:attr:`~bt_assembly.sim.robots.Robot.pad_axis` of the mount) through the pads'
        middle."""
        if self.grasp is None:
            raise RuntimeError("no settled grasp cached: call settle_grasp() first")
        d, m = self.data, self.model
        gs = self.grasp
        d.qpos[self.finger_qpos_adr] = gs.finger_qpos
        d.ctrl[self.finger_act] = gs.finger_ctrl
        mujoco.mj_kinematics(m, d)
        p_m, r_m = self.mount_pose()
        pivot = np.array([0.0, 0.0, self.grasp_dims["pad_mid"]])
        r_flat = np.zeros(9)
        mujoco.mju_quat2Mat(r_flat, _quat_axis_angle(np.eye(3)[self.robot.pad_axis], alpha))
        r_tilt = r_flat.reshape(3, 3)
        p_local = pivot + r_tilt @ (gs.peg_pos_in_mount - pivot)
        r_local = np.zeros(9)
        mujoco.mju_quat2Mat(r_local, gs.peg_quat_in_mount)
        r_local = r_tilt @ r_local.reshape(3, 3)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, (r_m @ r_local).ravel())
        a = self.peg_qpos_adr
        d.qpos[a:a + 3] = p_m + r_m @ p_local
        d.qpos[a + 3:a + 7] = q
        d.qvel[self.peg_dof_adr:self.peg_dof_adr + 6] = 0.0

    def settle_grasp(self, q_arm: np.ndarray | None = None) -> GraspState:
        """Closes the fingers on the peg (welded while closing), releases it and lets it
        settle; caches and returns the in-hand state. About 1 s of simulated time. ``q_arm``:
        the arm's pose meanwhile (default: the robot's ``home_q``)."""
        m, d = self.model, self.data
        robot = self.robot
        mujoco.mj_resetData(m, d)
        self.set_arm(np.array(robot.home_q) if q_arm is None else q_arm)
        if robot.finger_open_qpos is not None:
            d.qpos[self.finger_qpos_adr] = robot.finger_open_qpos
        d.ctrl[self.finger_act] = robot.open_ctrl
        mujoco.mj_kinematics(m, d)
        p_m, r_m = self.mount_pose()
        centre = np.array([0.0, 0.0, self.grasp_dims["peg_centre"]])
        self.grasp = GraspState(d.qpos[self.finger_qpos_adr].copy(), centre,
                                np.array([1.0, 0, 0, 0]), robot.open_ctrl)
        self.place_peg_in_grasp(0.0)
        # Weld the peg where it is while the fingers close.
        m.eq_data[self.weld_eq, :] = 0.0
        m.eq_data[self.weld_eq, 3:6] = 0.0
        mujoco.mj_forward(m, d)
        _set_weld_relpose(self)
        d.eq_active[self.weld_eq] = 1
        c0, c1 = robot.open_ctrl, robot.closed_ctrl
        for k in range(400):
            if c0 == 0.0:
                d.ctrl[self.finger_act] = min(c1, c1 * k / 150)
            else:
                d.ctrl[self.finger_act] = c0 + (c1 - c0) * min(k, 150) / 150
            mujoco.mj_step(m, d)
        d.eq_active[self.weld_eq] = 0
        for _ in range(250):
            mujoco.mj_step(m, d)
        pos, rot = self.peg_in_mount()
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, rot.ravel())
        self.grasp = GraspState(d.qpos[self.finger_qpos_adr].copy(), pos, q,
                                float(d.ctrl[self.finger_act]))
        return self.grasp


def _set_weld_relpose(cell: Cell) -> None:
    """Sets the weld's relative pose to the current peg pose in the mount frame."""
    m = cell.model
    pos, rot = cell.peg_in_mount()
    # eq_data for weld: anchor(3), relpose pos(3), relpose quat(4), torquescale(1)
    # relpose is body2's pose in body1's frame; body1 = peg, body2 = mount.
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.T.ravel())
    m.eq_data[cell.weld_eq, 0:3] = 0.0
    m.eq_data[cell.weld_eq, 3:6] = -rot.T @ pos
    m.eq_data[cell.weld_eq, 6:10] = q
    m.eq_data[cell.weld_eq, 10] = 1.0


_CACHE: dict[Geometry, tuple[mujoco.MjModel, dict[str, float], GraspState]] = {}


def make_cell(g: Geometry | None = None) -> Cell:
    """A cell for geometry ``g`` with a settled grasp. Models and grasps are cached per
    geometry, so a second call costs a model copy, not a compile and a re-grasp."""
    g = g or Geometry()
    if g in _CACHE:
        model0, dims, grasp = _CACHE[g]
        model = _copy_model(model0)
        cell = Cell(g, model, mujoco.MjData(model), dict(dims))
        cell.grasp = grasp
        return cell
    spec, dims = build_spec(g, TIMESTEP)
    model = spec.compile()
    cell = Cell(g, model, mujoco.MjData(model), dims)
    grasp = cell.settle_grasp()
    _CACHE[g] = (_copy_model(model), dims, grasp)
    return cell


def _copy_model(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy
    return copy.copy(m)
