"""Setting up one episode: sample the scenario, place hole and robot, restore the grasp, tare.

Reset cost: the model and the settled grasp are cached per geometry (:func:`make_cell`), so a
reset is a few IK iterations, a state restore and a short settle (``SETTLE_STEPS``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from bt_assembly.control.ik import dls_step, posture_step
from bt_assembly.geometry import rot_z
from bt_assembly.sim.cell import Cell, make_cell
from bt_assembly.sim.cell_spec import Geometry, entrance_height
from bt_assembly.sim.faults import GraspLoosen
from bt_assembly.sim.part_rules import fitting_yaw
from bt_assembly.sim.plant import SimPlant
from bt_assembly.sim.robots import HOME_Q
from bt_assembly.sim.scenario import EpisodeParams, Scenario
from bt_assembly.sim.sensors import Faults, Sensors

SETTLE_STEPS = 10


@dataclass
class Episode:
    """One episode's world: the cell, its sensing, the plant the controller drives, the
    sampled values, the detector's hole frame (what the controller is told) and the start
    pose (task frame).

    The methods below are the simulation's true-state readings (the in-hand slip sensor,
    the insertion depth that decides success, collisions, the true contact force) and its
    per-period faults: what the skills' checks and the records read, never the controller.
    """

    cell: Cell
    sensors: Sensors
    params: EpisodeParams
    scenario: Scenario
    detected_pos: np.ndarray
    detected_rot: np.ndarray
    start_pos_task: np.ndarray
    rng: np.random.Generator
    grasp_fault: GraspLoosen | None = None
    plant: SimPlant = field(init=False)

    def __post_init__(self) -> None:
        self.plant = SimPlant(self.cell, self.sensors)
        self.plant.contact_limit = float(self.scenario["force_limit_n"])

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.cell.data.time)

    @property
    def grasp_dims(self) -> dict[str, float]:
        """Grasp dimensions along the gripper mount's z [m] (``peg_top``, ``peg_centre``,
        ``tcp``, ``pad_mid``; see :func:`~bt_assembly.sim.cell_spec.build_spec`)."""
        return self.cell.grasp_dims

    def peg_in_mount(self) -> tuple[np.ndarray, np.ndarray]:
        """True peg pose (position [m], rotation matrix) in the gripper mount frame (what an
        in-hand slip sensor reads)."""
        return self.cell.peg_in_mount()

    def peg_tip_in_mount(self) -> np.ndarray:
        """True peg tip position (3,) [m] in the gripper mount frame."""
        return self.cell.peg_tip_in_mount()

    def insertion_depth(self) -> float:
        """Depth [m] of the true peg tip below the true entrance, along the true bore axis."""
        return self.cell.insertion_depth()

    def robot_env_contact(self) -> bool:
        """Whether an arm or gripper geom touches the table or the fixture now."""
        return self.cell.robot_env_contact()

    def true_force(self) -> float:
        """Norm [N] of the true wrist force at the last measurement (noise-free; contact
        plus tool inertia)."""
        return self.plant.true_force()

    def contact_force(self) -> float:
        """True peg-fixture contact force [N] after the last step
        (:mod:`bt_assembly.sim.contact_force`)."""
        return self.plant.contact_force

    def end_period(self) -> None:
        """After every policy period: the faults that act per period (the grasp loosening at
        the first contact, :class:`~bt_assembly.sim.faults.GraspLoosen`, on the last step's
        true peg-fixture contact force: the wrist's also reads the tool's inertia, about 5 N
        as a move starts)."""
        if self.grasp_fault is not None:
            self.grasp_fault.update(self.plant.contact_force, self.time)


RESET_POSTURE_GAIN = 0.5
"""Share of the way back to ``q0`` a redundant arm's reset IK takes per iteration, inside
the null space of the tool Jacobian (the Panda's seventh joint)."""
RESET_JOINT_MARGIN = 0.05
"""The reset IK keeps the joints this far inside their limits [rad] (the control loop's
``Redundancy.joint_margin``)."""


def solve_ik(cell: Cell, pos: np.ndarray, rot: np.ndarray, q0: np.ndarray = HOME_Q,
             iters: int = 60, tol: float = 1e-7) -> np.ndarray:
    """Arm joints [rad] placing the nominal tip at ``pos`` with orientation ``rot`` (world),
    by damped least squares from ``q0``. A redundant arm (more than six joints) holds the
    posture ``q0`` in the null space of the tool Jacobian (:func:`posture_step`), and every
    iterate is kept :data:`RESET_JOINT_MARGIN` inside the limits of the limited joints."""
    from bt_assembly.control.hybrid import rotation_error

    m = cell.model
    k = mujoco.MjData(m)
    q = np.array(q0, float)
    q0 = q.copy()
    limited = np.array([bool(m.jnt_limited[m.joint(n).id]) for n in cell.robot.arm_joints])
    lo = np.where(limited, cell.arm_range[:, 0] + RESET_JOINT_MARGIN, -np.inf)
    hi = np.where(limited, cell.arm_range[:, 1] - RESET_JOINT_MARGIN, np.inf)
    jacp = np.zeros((3, m.nv))
    jacr = np.zeros((3, m.nv))
    for _ in range(iters):
        k.qpos[cell.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        err = np.concatenate([pos - k.site_xpos[cell.tcp_site],
                              rotation_error(rot, k.site_xmat[cell.tcp_site].reshape(3, 3))])
        if float(err @ err) < tol * tol:
            break
        mujoco.mj_jacSite(m, k, jacp, jacr, cell.tcp_site)
        jac = np.vstack([jacp[:, cell.arm_dof_adr], jacr[:, cell.arm_dof_adr]])
        if len(q) > 6:
            q = q + posture_step(jac, err, RESET_POSTURE_GAIN * (q0 - q), 1e-4)
        else:
            q = q + dls_step(jac, err, 1e-4)
        q = np.clip(q, lo, hi)
    return q


def setup_episode(scenario: Scenario, rng: np.random.Generator,
                  cell: Cell | None = None) -> Episode:
    """Samples ``scenario`` with ``rng`` and puts ``cell`` (or a cached one) in the start
    state. Same generator state, same episode."""
    ep = scenario.sample(rng)
    g = Geometry.of(ep, str(scenario["robot"]))
    if cell is None or cell.geometry != g:
        cell = make_cell(g)
    m, d = cell.model, cell.data
    mujoco.mj_resetData(m, d)
    cell.set_grip_force_loss(0.0)  # a cached cell may carry the last episode's grasp fault
    cell.set_materials(ep.friction_peg, ep.friction_hole)
    cell.set_hole_pose(ep.hole_xy[0], ep.hole_xy[1], ep.hole_yaw, ep.beta)
    det_pos = np.array([ep.hole_xy[0] + ep.detector_xy_err[0],
                        ep.hole_xy[1] + ep.detector_xy_err[1],
                        entrance_height(ep.depth, ep.support_gap)])
    det_rot = rot_z(fitting_yaw(ep.peg_shape, ep.hole_yaw + ep.detector_yaw_err))
    start_task = np.array([ep.start_offset[0], ep.start_offset[1], ep.start_height])
    q = solve_ik(cell, det_pos + det_rot @ start_task, det_rot, np.array(cell.robot.home_q))
    cell.set_arm(q)
    cell.place_peg_in_grasp(ep.alpha)
    weld = scenario["grasp"] == "weld"
    if weld:
        from bt_assembly.sim.cell import _set_weld_relpose

        mujoco.mj_kinematics(m, d)
        _set_weld_relpose(cell)
    d.eq_active[cell.weld_eq] = 1 if weld else 0
    for _ in range(SETTLE_STEPS):
        mujoco.mj_step(m, d)
    d.time = 0.0
    v = scenario.values
    faults = Faults(v["fault_wrench_dropout"], v["fault_wrench_spike_n"],
                    v["fault_wrench_spike_prob"], v["fault_frozen_joint"])
    sensors = Sensors(cell, rng, ep.noise_q, ep.noise_qd, ep.noise_f, ep.noise_t, faults)
    sensors.tare()
    grasp_fault = GraspLoosen(cell, float(v["fault_grasp_loosen_n"]))
    return Episode(cell, sensors, ep, scenario, det_pos, det_rot, start_task, rng, grasp_fault)
