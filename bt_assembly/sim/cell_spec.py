"""The cell's MuJoCo model: the robot with its gripper, a table, the hole fixture, the peg
and the sensor and tool sites, shaped by a :class:`Geometry`.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

from bt_assembly.sim.bore import add_bore
from bt_assembly.sim.part_rules import DEFAULT_GRASP_DEPTH_M
from bt_assembly.sim.parts import STIFF_SOLIMP, STIFF_SOLREF, add_peg_geoms, contact_settings
from bt_assembly.sim.robots import ROBOTS, robot_spec
from bt_assembly.sim.scenario import EpisodeParams

ENTRANCE_HEIGHT = 0.05  # height of the bore entrance above the table [m]
FLOOR_BELOW_BORE = 0.005  # fixture material under the deepest bore [m]


def entrance_height(depth: float, support_gap: float = 0.0) -> float:
    """Height [m] of the bore entrance above the table for a bore ``depth`` [m] deep (a
    through hole's plate that thick, with its support ``support_gap`` [m] below it): the
    standard :data:`ENTRANCE_HEIGHT`, raised where a deeper bore needs a taller fixture."""
    return max(ENTRANCE_HEIGHT, float(depth) + float(support_gap) + FLOOR_BELOW_BORE)


PEG_SOLREF = STIFF_SOLREF
PEG_SOLIMP = STIFF_SOLIMP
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
    shape: str = "square"
    peg_width: float = 0.0
    peg_depth: float = 0.0
    clearance_width: float = 0.0
    pin_chamfer: float = 0.0
    grasp_depth: float = DEFAULT_GRASP_DEPTH_M
    through: bool = False
    support_gap: float = 0.0

    @staticmethod
    def of(ep: EpisodeParams, robot: str = "ur5e") -> Geometry:
        """The model-shaping values of one sampled episode ``ep`` on ``robot``."""
        return Geometry(ep.peg_side, ep.peg_length, ep.peg_mass, ep.clearance, ep.depth,
                        modelled_chamfer(ep.chamfer), robot, ep.peg_shape, ep.peg_width,
                        ep.peg_depth, ep.clearance_width, modelled_chamfer(ep.pin_chamfer),
                        ep.grasp_depth, ep.through, ep.support_gap)


MIN_CHAMFER_M = 1e-4
"""A chamfer narrower than this [m] is modelled as none: its prism's convex hull degenerates
(MuJoCo refused a 1e-173 m chamfer that the declared range allows, found by the envelope's
property test), and under 0.1 mm it is far inside the peg's clearance and the contact's
penetration."""


def modelled_chamfer(c: float) -> float:
    """The chamfer [m] the model is built with: ``c``, or none below :data:`MIN_CHAMFER_M`."""
    return c if c >= MIN_CHAMFER_M else 0.0


def _add_hole(spec: mujoco.MjSpec, g: Geometry) -> None:
    top = entrance_height(g.depth, g.support_gap)
    body = spec.worldbody.add_body(name="hole", pos=[0.0, 0.0, top])
    # contype 2 / conaffinity 3: touches the peg and the robot, never the table.
    solref, solimp = contact_settings(g)
    common = dict(solref=solref, solimp=solimp, rgba=[0.55, 0.6, 0.7, 1.0],
                  condim=3, contype=2, conaffinity=3)
    add_bore(spec, body, g, top, FIXTURE_WALL, common)


def build_spec(g: Geometry, timestep: float) -> tuple[mujoco.MjSpec, dict[str, float]]:
    """The cell's spec for geometry ``g`` (its robot included), stepping at ``timestep``
    [s], and the derived grasp dimensions."""
    robot = ROBOTS[g.robot]
    arm = robot_spec(robot, timestep)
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
    if g.grasp_depth < DEFAULT_GRASP_DEPTH_M:  # a shallower grasp: the top sits lower
        peg_top += DEFAULT_GRASP_DEPTH_M - g.grasp_depth
    grasp = {"peg_top": peg_top, "peg_centre": peg_top + g.peg_length / 2,
             "tcp": peg_top + g.peg_length,
             "pad_mid": (max(pad_top, peg_top) + pad_bottom) / 2}
    # Nominal tip frame: z along the peg towards the gripper (= -mount z), x = the pad
    # normal (mount x: pi about x; mount y: pi about (x + y) / sqrt 2).
    quat = [0, 1, 0, 0] if robot.pad_axis == 0 else [0, math.sqrt(0.5), math.sqrt(0.5), 0]
    mount.add_site(name="tcp", pos=[0, 0, grasp["tcp"]], quat=quat,
                   size=[0.003, 0.003, 0.003])
    peg = world.add_body(name="peg", pos=[0, 0, 0.5])
    peg.add_freejoint(name="peg_free")
    solref, solimp = contact_settings(g)
    add_peg_geoms(arm, peg, g, dict(solref=solref, solimp=solimp,
                                    rgba=[0.85, 0.55, 0.2, 1.0], condim=3))
    peg.add_site(name="peg_tip", pos=[0, 0, g.peg_length / 2], size=[0.002, 0.002, 0.002])
    arm.add_equality(name="grasp_weld", type=mujoco.mjtEq.mjEQ_WELD,
                     name1="peg", name2=robot.mount,
                     objtype=mujoco.mjtObj.mjOBJ_BODY, active=False)
    return arm, grasp
