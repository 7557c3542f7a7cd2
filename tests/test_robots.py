"""The robots of the cell (scenario field ``robot``): the UR5e with its Robotiq 2F-85 and the
Franka Panda with its hand, on the same trees. Kinematics against the published link
parameters, the reset state (grasp, tare, gravity compensation), the 7-joint IK's null space
and joint limits, the per-robot gain files, and a Panda episode end to end."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from bt_assembly.control.hybrid import HybridGains
from bt_assembly.control.loop import ControlLoop, Redundancy
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.sim.cell import make_cell
from bt_assembly.sim.cell_spec import Geometry
from bt_assembly.sim.episode import setup_episode
from bt_assembly.sim.scenario import default_scenario

TREE = str(resource("trees", "assembly.yaml"))
GAINS = str(resource("controllers", "nominal.yaml"))
QUIET = {"noise_joint_pos_rad": 0.0, "noise_joint_vel_rad_s": 0.0, "noise_force_n": 0.0,
         "noise_torque_nm": 0.0, "tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0,
         "start_offset_m": 0.0, "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}

# Franka's published kinematics (modified DH, Craig): (a_{i-1}, d_i, alpha_{i-1}) per joint,
# the flange 0.107 m along joint 7's axis.
PANDA_DH = ((0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
            (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
            (0.088, 0.0, math.pi / 2))
PANDA_FLANGE_D = 0.107
# Universal Robots' published UR5e kinematics (standard DH): (a_i, d_i, alpha_i) per joint.
UR5E_DH = ((0.0, 0.1625, math.pi / 2), (-0.425, 0.0, 0.0), (-0.3922, 0.0, 0.0),
           (0.0, 0.1333, math.pi / 2), (0.0, 0.0997, -math.pi / 2), (0.0, 0.0996, 0.0))


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(x: float = 0.0, z: float = 0.0) -> np.ndarray:
    out = np.eye(4)
    out[0, 3], out[2, 3] = x, z
    return out


@pytest.fixture(scope="module")
def panda_cell():
    return make_cell(Geometry(robot="panda"))


def test_panda_kinematics_match_the_published_dh_parameters(panda_cell) -> None:
    """The flange pose (Menagerie ``hand`` body origin; its axes are link 7's turned -45 deg
    about z) equals Franka's modified-DH chain, to rounding, over random joint values."""
    c = panda_cell
    m = c.model
    k = mujoco.MjData(m)
    hand, link7 = m.body("hand").id, m.body("link7").id
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(c.arm_range[:, 0], c.arm_range[:, 1])
        k.qpos[c.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        t = np.eye(4)
        for (a, d, alpha), theta in zip(PANDA_DH, q, strict=True):
            t = t @ _rx(alpha) @ _t(x=a) @ _rz(theta) @ _t(z=d)
        t = t @ _t(z=PANDA_FLANGE_D)
        np.testing.assert_allclose(k.xpos[hand], t[:3, 3], atol=1e-12)
        np.testing.assert_allclose(k.xmat[link7].reshape(3, 3), t[:3, :3], atol=1e-12)
        np.testing.assert_allclose(k.xmat[hand].reshape(3, 3), t[:3, :3] @ _rz(-math.pi / 4)
                                   [:3, :3], atol=1e-6)


def test_ur5e_kinematics_match_the_published_dh_parameters(warm_cell) -> None:
    """The UR5e flange (``attachment_site``) against Universal Robots' DH table: the
    Menagerie model rounds the link lengths to millimetres (d1 0.163 for 0.1625, d4 0.134 for
    0.1333, a3 0.392 for 0.3922, d5 and d6 0.1 for 0.0997 and 0.0996), so the flange agrees
    within 1.5 mm, not to rounding; its tool axis agrees within 0.01 rad."""
    c = warm_cell
    m = c.model
    k = mujoco.MjData(m)
    site = m.site("attachment_site").id
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 6)
        k.qpos[c.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        t = np.eye(4)
        for (a, d, alpha), theta in zip(UR5E_DH, q, strict=True):
            t = t @ _rz(theta) @ _t(z=d) @ _t(x=a) @ _rx(alpha)
        worst = max(worst, float(np.linalg.norm(k.site_xpos[site] - t[:3, 3])))
        z_site = k.site_xmat[site].reshape(3, 3)[:, 2]
        assert float(np.arccos(np.clip(z_site @ t[:3, 2], -1, 1))) < 0.01
    assert 2e-4 < worst < 1.5e-3, worst  # the millimetre rounding shows, nothing more


def test_panda_reset_grasp_tare_and_gravity_compensation(panda_cell) -> None:
    """As on the UR5e: the peg sits in the closed hand, the F/T reading is tared to zero, and
    with gravity compensation the servos hold the start pose (no sag) and the hand keeps the
    peg (it does not slide) while the arm holds still."""
    sc = default_scenario().with_overrides({**QUIET, "robot": "panda"})
    ep = setup_episode(sc, np.random.default_rng(0), cell=panda_cell)
    c = ep.cell
    assert c.robot.name == "panda" and ep.plant.n_joints == 7
    assert np.abs(ep.sensors.wrench_true()).max() < 1e-6
    target = ep.detected_pos + ep.detected_rot @ ep.start_pos_task
    assert np.linalg.norm(c.data.site_xpos[c.tcp_site] - target) < 1e-4
    q0 = c.data.qpos[c.arm_qpos_adr].copy()
    peg0, _ = ep.peg_in_mount()
    state = np.empty(mujoco.mj_stateSize(c.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(c.model, c.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    ep.plant.command(q0)
    for _ in range(500):  # 1 s on the start pose's reference
        ep.plant.step()
        ep.sensors.wrench()
    sag = float(np.abs(c.data.qpos[c.arm_qpos_adr] - q0).max())
    assert sag < 5e-4  # the peg's weight on the servos' stiffness, nothing else
    peg1, _ = ep.peg_in_mount()
    assert np.linalg.norm(peg1 - peg0) < 2e-4
    assert ep.true_force() < 0.05  # the tare holds while still
    gravcomp = c.model.body_gravcomp.copy()
    try:  # without the compensation the same servos sag by far more
        c.model.body_gravcomp[:] = 0.0
        mujoco.mj_setState(c.model, c.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        for _ in range(500):
            ep.plant.step()
        assert float(np.abs(c.data.qpos[c.arm_qpos_adr] - q0).max()) > 10 * sag
    finally:
        c.model.body_gravcomp[:] = gravcomp
    # the closed hand squeezes the peg (the fingers stop on it, not at their closed stop)
    assert np.all(c.data.qpos[c.finger_qpos_adr] > 0.01)


def test_panda_null_space_posture_and_joint_limits(panda_cell) -> None:
    """A 3 cm move: the tool gets there with or without the posture task, but only the
    posture task keeps the redundant joint where it started; a margin that makes a joint's
    limit active keeps the reference inside it."""
    sc = default_scenario().with_overrides({**QUIET, "robot": "panda"})
    g = HybridGains(kp_x=20, kp_f=0.0, sigma=0.0)
    drift = {}
    for gain in (0.0, 5.0):
        ep = setup_episode(sc, np.random.default_rng(1), cell=panda_cell)
        loop = ControlLoop(ep.plant, backend="numpy", redundancy=Redundancy(gain, 0.05))
        loop.set_task_frame(ep.detected_pos, ep.detected_rot)
        loop.reset()
        posture = loop.q_ref.copy()
        goal = loop.observe().pos + np.array([0.03, -0.02, 0.01])
        for _ in range(2000):  # 4 s: the 2 mm lead limit and 0.1 s servo lag give 20 mm/s
            obs = loop.tick(goal, np.eye(3), g)
        assert np.linalg.norm(obs.pos - goal) < 1e-3
        # null-space motion of the reference: what the Jacobian cannot see
        jinv = np.linalg.pinv(obs.jac)
        dq = loop.q_ref - posture
        drift[gain] = float(np.linalg.norm((np.eye(7) - jinv @ obs.jac) @ dq))
    assert drift[5.0] < 0.5 * drift[0.0], drift
    assert ControlLoop(ep.plant).backend == "numba"  # the compiled kernel covers 7 joints
    lo, hi = ep.plant.joint_limits()
    q = ep.plant.servo_positions()
    j = int(np.argmin(np.minimum(q - lo, hi - q)))  # the joint nearest a limit
    margin = float(min(q[j] - lo[j], hi[j] - q[j])) + 0.02
    loop = ControlLoop(ep.plant, backend="numpy", redundancy=Redundancy(1.0, margin))
    loop.set_task_frame(ep.detected_pos, ep.detected_rot)
    loop.tick(loop.observe().pos, np.eye(3), g)
    assert lo[j] + margin - 1e-12 <= loop.q_ref[j] <= hi[j] - margin + 1e-12


def test_panda_reset_ik_holds_the_posture_inside_the_limits(panda_cell) -> None:
    """The reset IK reaches start poses around the scenario's from the home posture; on the
    7-joint arm it does so with less null-space motion away from home than plain damped least
    squares, and every joint stays inside its limits less the margin."""
    from bt_assembly.control.hybrid import rotation_error
    from bt_assembly.sim import episode as episode_mod

    c = panda_cell
    m, k = c.model, mujoco.MjData(c.model)
    home = np.array(c.robot.home_q)
    lo, hi = c.arm_range[:, 0], c.arm_range[:, 1]
    sc = default_scenario().with_overrides({**QUIET, "robot": "panda"})
    ep = setup_episode(sc, np.random.default_rng(0), cell=c)
    start = ep.detected_pos + ep.detected_rot @ ep.start_pos_task
    rng = np.random.default_rng(4)
    offsets = rng.uniform([-0.08, -0.08, -0.02], [0.08, 0.08, 0.08], (8, 3))
    drift: dict[float, list[float]] = {}
    for gain in (0.0, episode_mod.RESET_POSTURE_GAIN):
        drift[gain] = []
        for off in offsets:
            old = episode_mod.RESET_POSTURE_GAIN
            episode_mod.RESET_POSTURE_GAIN = gain
            try:
                q = episode_mod.solve_ik(c, start + off, ep.detected_rot, home)
            finally:
                episode_mod.RESET_POSTURE_GAIN = old
            k.qpos[c.arm_qpos_adr] = q
            mujoco.mj_kinematics(m, k)
            mujoco.mj_comPos(m, k)
            assert np.linalg.norm(k.site_xpos[c.tcp_site] - start - off) < 1e-6
            got = k.site_xmat[c.tcp_site].reshape(3, 3)
            assert np.linalg.norm(rotation_error(ep.detected_rot, got)) < 1e-6
            margin = episode_mod.RESET_JOINT_MARGIN
            assert np.all(q >= lo + margin - 1e-12) and np.all(q <= hi - margin + 1e-12)
            jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, k, jacp, jacr, c.tcp_site)
            jac = np.vstack([jacp[:, c.arm_dof_adr], jacr[:, c.arm_dof_adr]])
            null = np.eye(7) - np.linalg.pinv(jac) @ jac
            drift[gain].append(float(np.linalg.norm(null @ (q - home))))
    assert np.mean(drift[episode_mod.RESET_POSTURE_GAIN]) < 0.5 * np.mean(drift[0.0]), drift


def test_gain_files_name_their_robot(tmp_path: Path) -> None:
    from bt_assembly.control.gains import load_gains
    from bt_assembly.skills.runner import Runner, robot_gains_file

    panda = resource("controllers", "panda.yaml")
    assert load_gains(panda).robot == "panda" and load_gains(GAINS).robot == "ur5e"
    assert load_gains(panda).free_space.servo_lag_s == pytest.approx(0.1)
    assert robot_gains_file(GAINS, "panda") == str(panda)
    assert robot_gains_file(GAINS, "ur5e") == GAINS
    mine = tmp_path / "mine.yaml"
    mine.write_text(Path(GAINS).read_text(encoding="utf-8"), encoding="utf-8")
    sc = default_scenario().with_overrides({"robot": "panda"})
    with pytest.raises(ConfigError) as err:
        Runner(TREE, sc, 0, str(mine))
    msg = str(err.value)
    assert str(mine) in msg and "robot" in msg and "'ur5e'" in msg and "\n" not in msg
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: kuka\ngains: {a: {kp_x: 1}}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="robot"):
        load_gains(bad)


def test_panda_episode_inserts_with_the_same_tree(capsys: pytest.CaptureFixture[str]) -> None:
    """``run --json --set robot=panda``: the shipped tree inserts on the Panda, and the record
    names the robot."""
    import json

    from bt_assembly.cli import main

    rc = main(["run", "--json", "--policy", "none", "--seed", "3", "--set", "robot=panda"])
    rec = json.loads(capsys.readouterr().out)
    assert rc == 0 and rec["success"] is True and rec["robot"] == "panda"
    assert rec["collisions"] == 0 and not rec["violations"]
