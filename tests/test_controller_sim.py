"""The hybrid controller in closed loop on the simulated cell (ControlLoop.tick at 500 Hz)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from bt_assembly.control.gains import load_gains
from bt_assembly.control.hybrid import CommandLimits, HybridGains, rotation_error

NOMINAL = Path(__file__).resolve().parent.parent / "controllers" / "nominal.yaml"


def _rot(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def test_free_space_motion_reaches_target(start_episode, quiet_scenario, true_tcp_in_task):
    ep, loop = start_episode(quiet_scenario)
    pos0, rot0 = true_tcp_in_task(ep)
    goal = pos0 + np.array([0.003, -0.003, 0.0025])  # 4.9 mm away, all three axes
    goal_rot = _rot([0.3, -0.2, 1.0], 0.03) @ rot0
    gains = HybridGains(kp_x=25, kp_f=0.0, sigma=0.0)
    for _ in range(750):  # 1.5 s
        obs = loop.tick(goal, goal_rot, gains)
    pos, rot = true_tcp_in_task(ep)
    pos_err = float(np.linalg.norm(goal - pos))
    rot_err = float(np.linalg.norm(rotation_error(goal_rot, rot)))
    assert pos_err < 0.5e-3, f"{pos_err * 1e3:.3f} mm from the goal"
    assert rot_err < 0.005, f"{rot_err:.4f} rad from the goal"
    assert np.linalg.norm(obs.twist[:3]) < 0.005  # it has come to rest
    assert ep.plant.peak_force < 2.0  # free space: nothing touched
    # Noise-free, the controller's view equals the truth (one step behind).
    np.testing.assert_allclose(obs.pos, pos, atol=1e-4)


@pytest.mark.parametrize("case", ["nominal contact gains", "10 N with 4 mm lead"])
def test_force_control_settles_on_setpoint(start_episode, quiet_top_scenario, case):
    table = load_gains(NOMINAL)
    if case == "nominal contact gains":
        gains, limits = table.get("contact"), table.limits
    else:
        # The default 2 mm reference lead caps the static force near 8 N (see
        # test_blocked_motion_axis_builds_bounded_force); a 4 mm lead makes 10 N reachable.
        gains = HybridGains(kp_x=25, kp_f=[0, 0, 0.002, 0, 0, 0], sigma=[0, 0, 1, 0, 0, 0],
                            f_des=[0, 0, -10, 0, 0, 0])
        limits = CommandLimits(max_pose_lead=0.004)
    f_des = float(gains.f_des[2])
    assert gains.sigma[2] == 1.0
    ep, loop = start_episode(quiet_top_scenario, limits=limits)
    fz = []
    for _ in range(1250):  # 2.5 s
        fz.append(loop.tick(np.zeros(3), np.eye(3), gains).wrench[2])
    fz = np.array(fz)
    touched = np.flatnonzero(fz < 0.5 * f_des)
    assert touched.size, "never reached the surface"
    first = int(touched[0])
    assert first < 600, f"contact only after {first * 2} ms"
    settled = fz[first + 300:]  # from 0.6 s after contact to the end
    assert settled.size >= 300
    err = np.abs(settled - f_des) / abs(f_des)
    assert err.max() < 0.10, f"F_z left the 10 % band: {settled.min():.2f}..{settled.max():.2f}"
    assert abs(settled[-250:].mean() - f_des) < 0.03 * abs(f_des)


def test_blocked_motion_axis_builds_bounded_force(start_episode, quiet_top_scenario):
    """Motion control towards a goal 20 mm inside the fixture top: the reference-lead limit
    (force-limited motion) keeps the servo force bounded."""
    ep, loop = start_episode(quiet_top_scenario)
    gains = HybridGains(kp_x=25, kp_f=0.0, sigma=0.0)
    goal = np.array([0.0, 0.0, -0.02])
    fz, lead = [], []
    for _ in range(1250):
        obs = loop.tick(goal, np.eye(3), gains)
        fz.append(obs.wrench[2])
        lead.append(np.linalg.norm((obs.jac @ (loop.q_ref - obs.q))[:3]))
    fz = np.array(fz)
    assert fz[-250:].mean() < -3.0, "the peg never pressed on the top"
    assert max(lead) <= loop.limits.max_pose_lead * 1.01
    # the impact transient at 50 mm/s: measured 20.1 N with per-axis clipping of u and
    # 26.5 N with magnitude saturation (the same speed, a slightly different approach);
    # what the lead limit must guarantee is a bound well under the 40 N force limit
    assert fz.min() > -32.0, f"peak {fz.min():.1f} N"
    assert fz[-250:].min() > -12.0, f"steady {fz[-250:].mean():.1f} N"
    assert ep.cell.insertion_depth() < 0.5e-3


def _jam_depth(theta: float, side: float, clearance: float, chamfer: float) -> float:
    """Deepest tip-centre depth [m] of a square peg of ``side`` tilted by ``theta`` in a bore
    of ``clearance`` per side with a 45-degree ``chamfer``: the lower corner touches one wall
    while the peg's side rests on the opposite wall's edge under the chamfer."""
    s, c = math.sin(theta), math.cos(theta)
    bore = side + 2 * clearance
    return c * (bore - side * c) / s + chamfer - 0.5 * side * s


@pytest.mark.parametrize("seed", [0, 1])  # the two signs of the tilt
def test_tilted_peg_cannot_go_deeper_than_geometry_allows(start_episode, quiet_scenario,
                                                          peg_hole_contacts, seed):
    sc = quiet_scenario.with_overrides({"tilt_alpha_rad": 0.15, "start_height_m": 0.005})
    # A 10 mm lead so that the push really reaches 20 N (2 mm would cap it near 9 N).
    ep, loop = start_episode(sc, seed=seed, limits=CommandLimits(max_pose_lead=0.01))
    c = ep.cell
    assert abs(ep.params.alpha) == pytest.approx(0.15)
    rt = ep.detected_rot.T
    obs = loop.observe()
    tip = rt @ (c.peg_tip() - ep.detected_pos)
    assert np.hypot(*tip[:2]) > 5e-3  # the tilt hides the true tip from the kinematics
    # Put the true tip over the bore axis (the controller is told where it is), then push
    # straight down along the detected axis without any alignment.
    goal = obs.pos.copy()
    goal[:2] -= tip[:2]
    for _ in range(500):
        loop.tick(goal, np.eye(3), HybridGains(kp_x=25, kp_f=0.0, sigma=0.0))
    assert c.lateral_error() < 1e-3
    push = HybridGains(kp_x=25, kp_f=[0, 0, 0.002, 0, 0, 0], sigma=[0, 0, 1, 0, 0, 0],
                       f_des=[0, 0, -20, 0, 0, 0])
    depth, fz = [], []
    for _ in range(600):
        fz.append(loop.tick(goal, np.eye(3), push).wrench[2])
        depth.append(c.insertion_depth())
    p_h, r_h = c.hole_pose()
    theta = math.acos(float(-c.peg_axis() @ r_h[:, 2]))  # true peg-to-bore tilt now
    # The jam is a wedge: depth grows by cot(theta) ~ 6x any extra width, so the soft
    # contacts' penetration widens the bound (by ~0.5 mm at 0.06 mm penetration).
    pen = max(0.0, -peg_hole_contacts(c)[1])
    bound = _jam_depth(theta, c.geometry.peg_side, c.geometry.clearance + pen,
                       c.geometry.chamfer)
    assert 0.12 < theta < 0.18
    assert max(depth) > 1e-3, "the peg did not even enter the bore"
    assert np.mean(fz[-100:]) < -15.0, "not pushing: the test would pass trivially"
    info = (f"theta {theta:.4f} rad, penetration {pen * 1e3:.3f} mm, geometric bound "
            f"{bound * 1e3:.2f} mm, friction {ep.params.friction_peg:.3f}/"
            f"{ep.params.friction_hole:.3f}")
    # Low friction lets the arm's compliance straighten the peg a little (theta 0.148 rad):
    # then it reaches 5.1 mm, still inside its bound.
    assert max(depth) < 5.5e-3, f"reached {max(depth) * 1e3:.2f} mm ({info})"
    assert max(depth) < bound + 0.1e-3, f"reached {max(depth) * 1e3:.2f} mm ({info})"


def test_nan_residual_never_reaches_the_servos(quiet_scenario) -> None:  # type: ignore[no-untyped-def]
    import numpy as np

    from bt_assembly.control.hybrid import HybridGains
    from bt_assembly.control.loop import ControlLoop
    from bt_assembly.sim.episode import setup_episode

    e = setup_episode(quiet_scenario, np.random.default_rng(0))
    loop = ControlLoop(e.plant)
    loop.set_task_frame(e.detected_pos, e.detected_rot)
    loop.reset()
    q0 = e.cell.data.qpos[e.cell.arm_qpos_adr].copy()
    g = HybridGains(kp_x=20, kp_f=0.0, sigma=0.0)
    bad = np.full(6, np.nan)
    for _ in range(50):
        loop.tick(np.array([0.0, 0.0, 0.015]), np.eye(3), g, residual=bad)
    assert loop.bad_commands == 50
    assert np.isfinite(e.cell.data.ctrl).all()
    assert np.abs(e.cell.data.qpos[e.cell.arm_qpos_adr] - q0).max() < 1e-3
