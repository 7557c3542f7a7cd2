"""The robots of the cell: what the cell needs to know of each arm and gripper, and how each
is composed from the MuJoCo Menagerie models.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from bt_assembly.sim import menagerie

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
        """Number of arm joints (6 for the UR5e, 7 for the Panda)."""
        return len(self.arm_joints)


UR5E = Robot("ur5e", ARM_JOINTS, tuple(float(x) for x in HOME_Q), "gripper/base_mount", 0,
             ("gripper/right_pad1", "gripper/right_pad2", "gripper/left_pad1",
              "gripper/left_pad2"), "gripper/fingers_actuator", 0.0, 255.0)
PANDA = Robot("panda", tuple(f"joint{i}" for i in range(1, 8)),
              (1.8, -0.3, 0.0, -2.4, 0.0, 2.1, -1.6), "hand", 1,
              tuple(f"{side}_pad{k}" for side in ("left", "right") for k in range(1, 6)),
              "actuator8", 255.0, 0.0, 0.04)
ROBOTS = {"ur5e": UR5E, "panda": PANDA}


def robot_spec(robot: Robot, timestep: float) -> mujoco.MjSpec:
    """The arm with its gripper, composed as the module docstring says, stepping at
    ``timestep`` [s]."""
    if robot.name == "ur5e":
        arm = menagerie.load_spec(*menagerie.UR5E)
        grip = menagerie.load_spec(*menagerie.ROBOTIQ_2F85)
        arm.option.cone = grip.option.cone
        arm.option.impratio = grip.option.impratio
        arm.option.timestep = timestep
        arm.attach(grip, prefix="gripper/", site=arm.site("attachment_site"))
        return arm
    arm = menagerie.load_spec(*menagerie.PANDA)
    arm.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    arm.option.impratio = 10.0
    arm.option.timestep = timestep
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
