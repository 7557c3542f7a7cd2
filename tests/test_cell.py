"""The composed MuJoCo cell: model options, gravity compensation, friction grasp, F/T sensing,
contact stiffness, reset cost and determinism, and that noise never touches the true state."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.errors import ModelNotFoundError
from bt_assembly.sim import menagerie
from bt_assembly.sim.cell import TIMESTEP, make_cell
from bt_assembly.sim.episode import setup_episode


def test_missing_model_names_both_fixes(tmp_path, monkeypatch):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(ModelNotFoundError) as info:
        menagerie.load_spec(*menagerie.UR5E)
    msg = str(info.value)
    assert "MENAGERIE_ROOT" in msg and str(tmp_path) in msg, msg
    assert "internet" in msg or "download" in msg, msg
    assert "universal_robots_ur5e" in msg, msg


def test_model_options_and_gravity_compensation(warm_cell):
    m = warm_cell.model
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == pytest.approx(10.0)
    assert m.opt.timestep == pytest.approx(TIMESTEP) and TIMESTEP == 0.002
    for name in ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
                 "wrist_2_link", "wrist_3_link", "gripper/base_mount", "gripper/left_pad"):
        assert m.body_gravcomp[m.body(name).id] == 1.0, name
    assert m.body_gravcomp[m.body("peg").id] == 0.0  # its weight loads the grasp


def _sag_over(cell, seconds: float, scenario) -> float:
    """Tcp displacement [m] after holding ``ctrl = qpos`` for ``seconds`` from a fresh reset."""
    setup_episode(scenario, np.random.default_rng(0), cell=cell)
    m, d = cell.model, cell.data
    d.ctrl[:6] = d.qpos[cell.arm_qpos_adr]
    p0 = d.site_xpos[cell.tcp_site].copy()
    for _ in range(round(seconds / TIMESTEP)):
        mujoco.mj_step(m, d)
    return float(np.linalg.norm(d.site_xpos[cell.tcp_site] - p0))


def test_arm_holds_still_under_gravity(warm_cell, quiet_scenario):
    sag = _sag_over(warm_cell, 1.0, quiet_scenario)
    assert sag < 0.5e-3, f"tcp sagged {sag * 1e3:.3f} mm in 1 s"
    # Control: the same hold without gravity compensation sags by centimetres, so the
    # bound above really measures the compensation.
    bare = make_cell()
    bare.model.body_gravcomp[:] = 0.0
    assert _sag_over(bare, 0.5, quiet_scenario) > 5e-3


def test_grasp_holds_by_friction(warm_cell, quiet_scenario):
    ep = setup_episode(quiet_scenario, np.random.default_rng(0), cell=warm_cell)
    c = ep.cell
    m, d = c.model, c.data
    assert d.eq_active[c.weld_eq] == 0, "the peg must be held by friction, not the weld"
    d.ctrl[:6] = d.qpos[c.arm_qpos_adr]
    p0, r0 = c.peg_in_mount()
    for _ in range(round(2.0 / TIMESTEP)):
        mujoco.mj_step(m, d)
    p1, r1 = c.peg_in_mount()
    rest_slip = float(np.linalg.norm(p1 - p0))
    assert rest_slip < 0.2e-3, f"peg slipped {rest_slip * 1e3:.3f} mm at rest in 2 s"
    assert np.degrees(np.arccos(np.clip((np.trace(r1.T @ r0) - 1) / 2, -1, 1))) < 0.1

    # Pull 20 N along the peg axis, away from the gripper (peg z = mount z = finger
    # direction), for 0.5 s.
    axis_mount = c.peg_in_mount()[1][:, 2]
    assert axis_mount[2] > 0.99  # the peg's z points away from the gripper
    for _ in range(round(0.5 / TIMESTEP)):
        d.xfrc_applied[c.peg_body, :3] = 20.0 * c.peg_axis()
        mujoco.mj_step(m, d)
    d.xfrc_applied[c.peg_body] = 0.0
    p2, _ = c.peg_in_mount()
    pull = p2 - p1
    slip = float(np.linalg.norm(pull))
    # Measured 0.2 mm; a welded peg would not move, a loose one would fall out.
    assert 2e-5 < slip < 3e-3, f"axial pull moved the peg {slip * 1e3:.4f} mm"
    assert pull[2] > 0.9 * slip  # along the pull, away from the gripper
    assert slip > 3 * rest_slip


def test_wrench_reading_matches_true_contact_force(start_episode, top_scenario,
                                                   peg_hole_contacts):
    """Press the peg on the fixture's flat top with force control (F_z = -10 N)."""
    sc = top_scenario
    # The default 2 mm pose-reference lead caps the servo force near 8 N on this cell; allow
    # 4 mm so that the 10 N setpoint is reachable (this test is about the sensing).
    ep, loop = start_episode(sc, limits=CommandLimits(max_pose_lead=0.004))
    c = ep.cell
    p_h, r_h = c.hole_pose()
    tip = r_h.T @ (c.peg_tip() - p_h)
    half = c.geometry.peg_side / 2
    reach = max(abs(tip[0]), abs(tip[1]))
    assert 0.016 + half < reach < 0.066 - half, "the peg must start over the flat top"

    gains = HybridGains(kp_x=25, kp_f=[0, 0, 0.002, 0, 0, 0], sigma=[0, 0, 1, 0, 0, 0],
                        f_des=[0, 0, -10, 0, 0, 0])
    goal = np.zeros(3)
    read, true = [], []
    for k in range(1000):
        obs = loop.tick(goal, np.eye(3), gains)
        if k >= 750:  # the last 0.5 s
            read.append(obs.wrench[2])
            true.append(peg_hole_contacts(c)[0][2])
    f_read = float(np.mean(read))
    f_true = float(np.mean(true))
    assert f_read == pytest.approx(-10.0, rel=0.10), f"F_z read {f_read:.3f} N"
    assert f_true == pytest.approx(f_read, rel=0.10), f"true {f_true:.3f} vs read {f_read:.3f}"
    assert abs(c.insertion_depth()) < 0.2e-3  # resting on the top, not in the bore


def test_wall_penetration_under_lateral_force(start_episode, zero_tilt_scenario,
                                              peg_hole_contacts):
    """Insert straight, then press the peg sideways on the bore wall with ~30 N while
    sliding down: the soft contact must stay far below the 0.25 mm clearance."""
    sc = zero_tilt_scenario.with_overrides({"start_height_m": 0.005})
    # A 10 mm lead lets the servo build ~30 N laterally (2 mm gives about 7 N).
    ep, loop = start_episode(sc, limits=CommandLimits(max_pose_lead=0.01))
    c = ep.cell
    down = HybridGains(kp_x=25, kp_f=[0, 0, 0.002, 0, 0, 0], sigma=[0, 0, 1, 0, 0, 0],
                       f_des=[0, 0, -10, 0, 0, 0])
    dist = np.inf
    for _ in range(1000):
        obs = loop.tick(np.zeros(3), np.eye(3), down)
        dist = min(dist, peg_hole_contacts(c)[1])
        if c.insertion_depth() > 0.008:
            break
    assert c.insertion_depth() > 0.008, "the peg did not enter the bore"

    side = HybridGains(kp_x=25, kp_f=[0.002, 0, 0, 0, 0, 0], sigma=[1, 0, 0, 0, 0, 0],
                       f_des=[30, 0, 0, 0, 0, 0])
    goal = obs.pos.copy()
    goal[2] -= 0.004  # keep sliding down along the wall
    wall = []
    for _ in range(500):
        loop.tick(goal, np.eye(3), side)
        f, d_min, _ = peg_hole_contacts(c)
        dist = min(dist, d_min)
        wall.append(f[0])
    peak = float(np.max(np.convolve(wall, np.ones(25) / 25, mode="valid")))
    assert peak > 25.0, f"only {peak:.1f} N on the wall: the test did not load the contact"
    penetration = -dist
    assert penetration < 0.1e-3, f"wall penetration {penetration * 1e3:.4f} mm at {peak:.1f} N"


def test_reset_reuses_the_warm_cell_and_is_deterministic(warm_cell, zero_tilt_scenario):
    """A reset restarts the cell it is given (its cost: bench/reset_speed.py), and the same
    generator state gives the same start."""
    sc = zero_tilt_scenario.with_overrides({"tilt_alpha_rad": [0.1, 0.15],
                                            "start_offset_m": [0.0, 0.004]})
    for seed in range(3):
        ep = setup_episode(sc, np.random.default_rng(seed), cell=warm_cell)
        assert ep.cell is warm_cell and warm_cell.data.time == 0.0
        assert warm_cell.data.eq_active[warm_cell.weld_eq] == 0  # held by friction again

    a = setup_episode(sc, np.random.default_rng(42), cell=warm_cell)
    qpos_a = a.cell.data.qpos.copy()
    qvel_a = a.cell.data.qvel.copy()
    setup_episode(sc, np.random.default_rng(7), cell=warm_cell)  # something else in between
    assert not np.array_equal(warm_cell.data.qpos, qpos_a)
    b = setup_episode(sc, np.random.default_rng(42), cell=warm_cell)
    np.testing.assert_array_equal(b.cell.data.qpos, qpos_a)
    np.testing.assert_array_equal(b.cell.data.qvel, qvel_a)
    np.testing.assert_array_equal(b.detected_pos, a.detected_pos)
    # A fresh cell from the cache reproduces it too.
    c = setup_episode(sc, np.random.default_rng(42), cell=make_cell())
    np.testing.assert_array_equal(c.cell.data.qpos, qpos_a)


def test_noise_changes_observations_not_the_true_state(start_episode, zero_tilt_scenario):
    ep, loop = start_episode(zero_tilt_scenario)
    d = ep.cell.data
    qpos, qvel, t = d.qpos.copy(), d.qvel.copy(), d.time
    o1 = loop.observe()
    o2 = loop.observe()
    assert not np.array_equal(o1.q, o2.q)
    assert not np.array_equal(o1.wrench, o2.wrench)
    # Noise of the scenario's size around the true value.
    q_true = qpos[ep.cell.arm_qpos_adr]
    assert np.max(np.abs(o1.q - q_true)) < 10 * ep.params.noise_q
    np.testing.assert_array_equal(d.qpos, qpos)
    np.testing.assert_array_equal(d.qvel, qvel)
    assert d.time == t

    # Without noise the same observation is exact and repeatable.
    quiet = zero_tilt_scenario.with_overrides({"noise_joint_pos_rad": 0.0,
                                               "noise_joint_vel_rad_s": 0.0,
                                               "noise_force_n": 0.0, "noise_torque_nm": 0.0})
    ep, loop = start_episode(quiet)
    o1, o2 = loop.observe(), loop.observe()
    np.testing.assert_array_equal(o1.q, ep.cell.data.qpos[ep.cell.arm_qpos_adr])
    np.testing.assert_array_equal(o1.wrench, o2.wrench)
