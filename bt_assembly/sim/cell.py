"""The assembly cell: a Menagerie arm and gripper holding a square peg over a square hole.

Robots (:data:`ROBOTS`, the scenario's ``robot`` field):

* ``ur5e`` (default): Menagerie UR5e + Robotiq 2F-85. The 2F-85 is attached at the UR5e
  ``attachment_site`` with the prefix ``gripper/``. The arm spec takes the gripper's
  ``cone="elliptic"`` and ``impratio=10`` before attaching, so attaching keeps them (MuJoCo
  keeps the parent's value on a conflict).
* ``panda``: Menagerie Franka Emika Panda with its own hand (``franka_emika_panda/panda.xml``),
  given the same ``cone="elliptic"``, ``impratio=10``. Its fingertip pad boxes are named
  ``left_pad1`` ... ``right_pad5``; the hand's tendon actuator is made a stiffer position
  servo (:data:`PANDA_GRIP_KP`, :data:`PANDA_GRIP_FORCE`) so that the closed hand squeezes a
  29.5 mm peg with about 72 N per finger (144 N on the tendon), Franka's continuous grasp
  force being 70 N (the Menagerie servo, 100 N/m, would squeeze it with 0.7 N per finger and
  drop it at the first contact; at 43 N per finger the peg slid in the hand and the probe's
  peak forces reached 84 N).

In both, the *mount* is the body the tool frame hangs from (``gripper/base_mount``, the Panda's
``hand``: the flange, z along the fingers), and the pads close along the mount axis
:attr:`Robot.pad_axis` (x on the 2F-85, y on the Panda hand).
Added: a table plane, a hole fixture body ``hole`` (frame at the centre of the bore entrance,
z out of the bore), a free ``peg`` body (box), a ``ft`` site and force/torque sensors at the
tool flange, and a ``tcp`` site at the *nominal* peg tip.

Frames. World = the arm's base frame, z up. ``tcp``: origin at the nominal peg tip, z along the
peg towards the gripper, x along the pads' normal (closing axis). In the start pose the tool points
down and ``tcp`` is aligned with the world axes. The nominal tip assumes the peg sits straight
in the grasp; the true peg may be tilted (``tilt_alpha_rad``), which only contact reveals.

Gravity compensation. The real UR controller compensates gravity; here every arm and gripper
body has ``gravcomp = 1`` (MuJoCo applies the exact gravity counter-force as a passive force),
so the position servos do not sag. The peg is *not* compensated: its weight loads the grasp.

Contacts. Peg and hole geoms use ``solref = (0.004, 1)`` (the stiffest time constant MuJoCo
keeps stable at a 2 ms step, ``2 dt``) and ``solimp = (0.99, 0.999, 0.001)``; this keeps the
wall penetration at 30 N far below the 0.25 mm clearance (see ``tests/test_cell.py``), while the
default softness lets a peg pass through walls by more than a millimetre.

Grasp. The peg is held between the pads by friction. A settled grasp is computed once per
geometry (weld the peg while the fingers close, release it, let it settle) and cached; resets
restore it in microseconds. ``grasp: weld`` keeps the weld on (ablation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from bt_assembly.sim import menagerie
from bt_assembly.sim.scenario import EpisodeParams

TIMESTEP = 0.002
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint")
HOME_Q = np.array([-1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
PANDA_GRIP_KP = 10000.0  # Panda hand tendon servo stiffness [N/m] (Menagerie: 100)
PANDA_GRIP_KV = 100.0  # its damping [N s/m]
PANDA_GRIP_FORCE = 150.0  # its force limit on the tendon [N] (Menagerie: 100)


@dataclass(frozen=True)
class Robot:
    """What the cell needs to know of an arm and its gripper (names after composition).

    ``home_q``: the start guess of the reset IK [rad]; ``mount``: the body of the tool frame
    (flange, z along the fingers); ``pad_axis``: the mount axis (0 x, 1 y) the pads close
    along; ``pads``: the finger pad geoms; ``finger_actuator``: the gripper's actuator,
    ``open_ctrl`` / ``closed_ctrl`` its commands; ``finger_open_qpos``: finger joint position
    of the open gripper (None: the model's ``qpos0``); ``ft_pos``: where the F/T site sits in
    the mount frame [m].
    """

    name: str
    arm_joints: tuple[str, ...]
    home_q: tuple[float, ...]
    mount: str
    pad_axis: int
    pads: tuple[str, ...]
    finger_actuator: str
    open_ctrl: float
    closed_ctrl: float
    finger_open_qpos: float | None = None

    @property
    def n_joints(self) -> int:
        return len(self.arm_joints)


UR5E = Robot("ur5e", ARM_JOINTS, tuple(float(x) for x in HOME_Q), "gripper/base_mount", 0,
             ("gripper/right_pad1", "gripper/right_pad2", "gripper/left_pad1",
              "gripper/left_pad2"), "gripper/fingers_actuator", 0.0, 255.0)
PANDA = Robot("panda", tuple(f"joint{i}" for i in range(1, 8)),
              (1.8, -0.3, 0.0, -2.4, 0.0, 2.1, -1.6), "hand", 1,
              tuple(f"{side}_pad{k}" for side in ("left", "right") for k in range(1, 6)),
              "actuator8", 255.0, 0.0, 0.04)
ROBOTS = {"ur5e": UR5E, "panda": PANDA}
ENTRANCE_HEIGHT = 0.05  # height of the bore entrance above the table [m]
FLOOR_BELOW_BORE = 0.005  # fixture material under the deepest bore [m]


def entrance_height(depth: float) -> float:
    """Height [m] of the bore entrance above the table for a bore ``depth`` [m] deep: the
    standard :data:`ENTRANCE_HEIGHT`, raised where a deeper bore needs a taller fixture."""
    return max(ENTRANCE_HEIGHT, float(depth) + FLOOR_BELOW_BORE)

PEG_SOLREF = (0.004, 1.0)
PEG_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
FIXTURE_WALL = 0.05  # width of the fixture top around the bore (room to probe on) [m]
PEG_TOP_ABOVE_PADS = 0.002  # the peg's top sits this far above the pads' top edge [m]


@dataclass(frozen=True)
class Geometry:
    """Model-shaping values (a change needs a rebuild), SI units."""

    peg_side: float = 0.0295
    peg_length: float = 0.08
    peg_mass: float = 0.12
    clearance: float = 0.00025
    depth: float = 0.03
    chamfer: float = 0.001
    robot: str = "ur5e"

    @staticmethod
    def of(ep: EpisodeParams, robot: str = "ur5e") -> Geometry:
        return Geometry(ep.peg_side, ep.peg_length, ep.peg_mass, ep.clearance, ep.depth,
                        ep.chamfer, robot)


def _quat_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle)
    return q


def _add_hole(spec: mujoco.MjSpec, g: Geometry) -> None:
    top = entrance_height(g.depth)
    body = spec.worldbody.add_body(name="hole", pos=[0.0, 0.0, top])
    b = g.peg_side / 2 + g.clearance  # bore half-width
    c = g.chamfer
    w = b + c + FIXTURE_WALL  # outer half-width
    # contype 2 / conaffinity 3: touches the peg and the robot, never the table.
    common = dict(solref=PEG_SOLREF, solimp=PEG_SOLIMP, rgba=[0.55, 0.6, 0.7, 1.0],
                  condim=3, contype=2, conaffinity=3)

    def box(name: str, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float,
            **kw: object) -> None:
        body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                      pos=[(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2],
                      size=[(x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2], **common, **kw)

    # Walls: the +x/-x walls span the full width, the +y/-y walls fit between them.
    for zlo, zhi, inner, tag in ((-g.depth, -c, b, "low"), (-c, 0.0, b + c, "top")):
        if zhi - zlo <= 1e-9:
            continue
        box(f"wall_px_{tag}", inner, w, -w, w, zlo, zhi)
        box(f"wall_nx_{tag}", -w, -inner, -w, w, zlo, zhi)
        box(f"wall_py_{tag}", -inner, inner, inner, w, zlo, zhi)
        box(f"wall_ny_{tag}", -inner, inner, -w, -inner, zlo, zhi)
    box("floor", -w, w, -w, w, -top + 0.001, -g.depth)
    if c > 0:
        # Chamfer: triangular prisms whose hypotenuse is the 45-degree entrance face.
        tri = [(b, -c), (b + c, -c), (b + c, 0.0)]
        half = b + c
        for k, yaw in enumerate((0.0, math.pi / 2, math.pi, 3 * math.pi / 2)):
            verts = []
            for along in (-half, half):
                for r, z in tri:
                    x, y = r, along
                    verts += [x * math.cos(yaw) - y * math.sin(yaw),
                              x * math.sin(yaw) + y * math.cos(yaw), z]
            spec.add_mesh(name=f"chamfer_{k}", uservert=verts)
            body.add_geom(name=f"chamfer_{k}", type=mujoco.mjtGeom.mjGEOM_MESH,
                          meshname=f"chamfer_{k}", **common)


def _robot_spec(robot: Robot) -> mujoco.MjSpec:
    """The arm with its gripper, composed as the module docstring says."""
    if robot.name == "ur5e":
        arm = menagerie.load_spec(*menagerie.UR5E)
        grip = menagerie.load_spec(*menagerie.ROBOTIQ_2F85)
        arm.option.cone = grip.option.cone
        arm.option.impratio = grip.option.impratio
        arm.option.timestep = TIMESTEP
        arm.attach(grip, prefix="gripper/", site=arm.site("attachment_site"))
        return arm
    arm = menagerie.load_spec(*menagerie.PANDA)
    arm.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    arm.option.impratio = 10.0
    arm.option.timestep = TIMESTEP
    for side in ("left", "right"):
        boxes = [g for g in arm.body(f"{side}_finger").geoms
                 if g.type == mujoco.mjtGeom.mjGEOM_BOX]
        for k, geom in enumerate(boxes, start=1):
            geom.name = f"{side}_pad{k}"
    grip = arm.actuator(robot.finger_actuator)
    # position servo on the tendon (0 .. 0.04 m for ctrl 0 .. 255)
    grip.gainprm[0] = PANDA_GRIP_KP * 0.04 / 255.0
    grip.biasprm[1] = -PANDA_GRIP_KP
    grip.biasprm[2] = -PANDA_GRIP_KV
    grip.forcerange = [-PANDA_GRIP_FORCE, PANDA_GRIP_FORCE]
    return arm


def build_spec(g: Geometry) -> tuple[mujoco.MjSpec, dict[str, float]]:
    """The cell's spec for geometry ``g`` (its robot included) and the derived grasp
    dimensions."""
    robot = ROBOTS[g.robot]
    arm = _robot_spec(robot)
    arm.modelname = "bt_assembly_cell"
    for b in arm.bodies:
        if b.name != "world":
            b.gravcomp = 1.0
    world = arm.worldbody
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.05],
                   rgba=[0.3, 0.3, 0.32, 1.0], contype=4, conaffinity=1)
    if not any(light.name == "top" for light in arm.lights):  # the Panda's model has one
        world.add_light(name="top", pos=[0, 0, 2.0], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    mount = arm.body(robot.mount)
    mount.add_site(name="ft", pos=[0, 0, 0], size=[0.005, 0.005, 0.005])
    arm.add_sensor(name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE, objname="ft",
                   objtype=mujoco.mjtObj.mjOBJ_SITE)
    arm.add_sensor(name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objname="ft",
                   objtype=mujoco.mjtObj.mjOBJ_SITE)
    _add_hole(arm, g)

    # Where the pads are, in the mount frame (z along the fingers), from a compiled copy.
    probe = arm.compile()
    pd = mujoco.MjData(probe)
    mujoco.mj_forward(probe, pd)
    mid = probe.body(robot.mount).id
    r_mount = pd.xmat[mid].reshape(3, 3)
    p_mount = pd.xpos[mid]
    zs = []
    for name in robot.pads:
        gid = probe.geom(name).id
        local = r_mount.T @ (pd.geom_xpos[gid] - p_mount)
        zs.append(local[2] - probe.geom_size[gid][2])
        zs.append(local[2] + probe.geom_size[gid][2])
    pad_top, pad_bottom = min(zs), max(zs)  # along mount z (pointing to the finger tips)
    peg_top = pad_top - PEG_TOP_ABOVE_PADS
    grasp = {"peg_top": peg_top, "peg_centre": peg_top + g.peg_length / 2,
             "tcp": peg_top + g.peg_length, "pad_mid": (pad_top + pad_bottom) / 2}
    # Nominal tip frame: z along the peg towards the gripper (= -mount z), x = the pad
    # normal (mount x: pi about x; mount y: pi about (x + y) / sqrt 2).
    quat = [0, 1, 0, 0] if robot.pad_axis == 0 else [0, math.sqrt(0.5), math.sqrt(0.5), 0]
    mount.add_site(name="tcp", pos=[0, 0, grasp["tcp"]], quat=quat,
                   size=[0.003, 0.003, 0.003])
    peg = world.add_body(name="peg", pos=[0, 0, 0.5])
    peg.add_freejoint(name="peg_free")
    half = g.peg_side / 2
    peg.add_geom(name="peg", type=mujoco.mjtGeom.mjGEOM_BOX,
                 size=[half, half, g.peg_length / 2], mass=g.peg_mass, solref=PEG_SOLREF,
                 solimp=PEG_SOLIMP, rgba=[0.85, 0.55, 0.2, 1.0], condim=3)
    peg.add_site(name="peg_tip", pos=[0, 0, g.peg_length / 2], size=[0.002, 0.002, 0.002])
    arm.add_equality(name="grasp_weld", type=mujoco.mjtEq.mjEQ_WELD,
                     name1="peg", name2=robot.mount,
                     objtype=mujoco.mjtObj.mjOBJ_BODY, active=False)
    return arm, grasp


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
        return self.data.site_xpos[self.peg_tip_site].copy()

    def peg_axis(self) -> np.ndarray:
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
        m = self.model
        m.geom_friction[self.peg_geom, 0] = friction_peg
        for g in self.hole_geoms:
            m.geom_friction[g, 0] = friction_hole

    def set_hole_pose(self, x: float, y: float, yaw: float, beta: float) -> None:
        """True hole pose: at (x, y) on the table, yaw about z, tilted by ``beta`` about its
        own y axis (through the entrance centre)."""
        q_yaw = _quat_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
        q_tilt = _quat_axis_angle(np.array([0.0, 1.0, 0.0]), beta)
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, q_yaw, q_tilt)
        self.model.body_pos[self.hole_body] = [x, y, entrance_height(self.geometry.depth)]
        self.model.body_quat[self.hole_body] = q

    def set_arm(self, q: np.ndarray) -> None:
        d = self.data
        d.qpos[self.arm_qpos_adr] = q
        d.qvel[self.arm_dof_adr] = 0.0
        d.ctrl[:self.robot.n_joints] = q

    def place_peg_in_grasp(self, alpha: float = 0.0) -> None:
        """Restores the cached grasp relative to the current mount pose, with the peg
        rotated by ``alpha`` about the pad normal (:attr:`Robot.pad_axis` of the mount)
        through the pads' middle."""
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
    spec, dims = build_spec(g)
    model = spec.compile()
    cell = Cell(g, model, mujoco.MjData(model), dims)
    grasp = cell.settle_grasp()
    _CACHE[g] = (_copy_model(model), dims, grasp)
    return cell


def _copy_model(m: mujoco.MjModel) -> mujoco.MjModel:
    import copy
    return copy.copy(m)
