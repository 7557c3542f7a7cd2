"""The compiled control loop (``backend="numba"``, bt_assembly.control.kernel) against the
numpy reference (``backend="numpy"``), both driving the simulated plant (the reference reads
``Sensors.joints``/``wrench`` and ``SimPlant.tool_kinematics``, the compiled loop the compiled
``Sensors.measure`` and the plant's kinematic model).

Lockstep comparisons: both loops drive the same cell and sensors. Every tick starts from the
same state (physics copied with ``mj_copyData``, the noise generator's state restored, the
loop state of the reference copied into the compiled loop); the compiled loop ticks, its
results are recorded, the state is put back and the reference ticks. Everything a tick
produces must agree to rounding, and the generator must end in the same state (the same
draws in the same order). Each comparison follows the reference trajectory, so contact
dynamics cannot amplify rounding into a disagreement (a free run agrees only until they do:
``test_free_run_agrees_until_contact_amplifies_rounding``).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from bt_assembly.control import compiled
from bt_assembly.control.gains import load_gains
from bt_assembly.control.hybrid import CommandLimits, HybridGains
from bt_assembly.control.loop import BACKENDS, ControlLoop
from bt_assembly.errors import SimulationError
from bt_assembly.sim.episode import setup_episode
from bt_assembly.sim.plant import SimPlant
from bt_assembly.sim.sensors import Sensors

NOMINAL = Path(__file__).resolve().parent.parent / "controllers" / "nominal.yaml"
# Agreement to rounding: observed differences are below 1e-14 (joints, poses, commands) and
# 1e-13 (velocities, wrench, in N); a wrong formula, frame or noise draw moves them by 1e-6 or
# more.
ATOL = {"qpos": 1e-13, "qvel": 1e-11, "ctrl": 1e-13, "pos": 1e-13, "rot": 1e-13,
        "twist": 1e-13, "wrench": 1e-12, "q": 1e-13, "qd": 1e-13, "jac": 1e-13,
        "q_ref": 1e-13, "f_int": 1e-13, "last_u": 1e-12, "last_true": 1e-12,
        "peak_force": 1e-12}
COUNTS = ("bad_commands", "ticks")


def _record(ep, loop: ControlLoop, obs) -> dict[str, object]:
    d = ep.cell.data
    out: dict[str, object] = {
        "qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "ctrl": d.ctrl[:6].copy(),
        "q_ref": np.array(loop.q_ref), "f_int": np.array(loop.f_int),
        "last_u": np.array(loop.last_u), "last_true": np.array(ep.sensors.last_true),
        "peak_force": np.array(ep.plant.peak_force), "bad_commands": loop.bad_commands,
        "ticks": loop.ticks, "rng": ep.sensors.rng.bit_generator.state}
    for name in ("pos", "rot", "twist", "wrench", "q", "qd", "jac"):
        out[name] = np.array(getattr(obs, name))
    assert loop.last_obs is obs
    return out


def _compare(a: dict[str, object], b: dict[str, object], tick: int,
             worst: dict[str, float]) -> None:
    for name, tol in ATOL.items():
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert x.shape == y.shape, (name, tick)
        assert np.isfinite(x).all() == np.isfinite(y).all(), (name, tick)
        err = float(np.max(np.abs(x - y))) if x.size else 0.0
        worst[name] = max(worst.get(name, 0.0), err)
        assert err <= tol, f"tick {tick}: {name} differs by {err:.3g} (> {tol:g})"
    for name in COUNTS:
        assert a[name] == b[name], (name, tick, a[name], b[name])
    assert a["rng"] == b["rng"], f"tick {tick}: the noise draws differ"


def _loop(ep, backend: str, limits: CommandLimits | None = None) -> ControlLoop:
    """A reset loop of ``backend`` on the episode, its task frame the detected hole."""
    loop = ControlLoop(ep.plant, limits, backend=backend)
    loop.set_task_frame(ep.detected_pos, ep.detected_rot)
    loop.reset()
    return loop


def _pair(warm_cell, scenario, seed: int = 0, limits: CommandLimits | None = None):
    ep = setup_episode(scenario, np.random.default_rng(seed), cell=warm_cell)
    return ep, _loop(ep, "numpy", limits), _loop(ep, "numba", limits)


def _sync(src: ControlLoop, dst: ControlLoop) -> None:
    dst.q_ref = src.q_ref.copy()
    dst.set_posture(src.posture)
    dst.f_int = src.f_int.copy()
    dst.last_u = src.last_u.copy()
    dst.bad_commands = src.bad_commands
    dst.ticks = src.ticks
    dst.task_pos, dst.task_rot = src.task_pos.copy(), src.task_rot.copy()
    dst.tool_offset, dst.tool_rot = src.tool_offset.copy(), src.tool_rot.copy()


def _lockstep(ep, ref: ControlLoop, fast: ControlLoop, n: int, step) -> dict[str, float]:
    """``step(loop, i)`` runs tick ``i`` on ``loop`` and returns its observation; returns the
    largest difference seen per quantity."""
    m, d = ep.cell.model, ep.cell.data
    snap = mujoco.MjData(m)
    rng = ep.sensors.rng
    plant = ep.plant
    worst: dict[str, float] = {}
    for i in range(n):
        mujoco.mj_copyData(snap, m, d)
        state = rng.bit_generator.state
        peak = plant.peak_force, plant.peak_force_t
        _sync(ref, fast)
        rec_fast = _record(ep, fast, step(fast, i))
        mujoco.mj_copyData(d, m, snap)
        rng.bit_generator.state = state
        plant.peak_force, plant.peak_force_t = peak
        rec_ref = _record(ep, ref, step(ref, i))
        _compare(rec_ref, rec_fast, i, worst)
    return worst


@pytest.fixture(scope="module")
def contact_gains() -> HybridGains:
    return load_gains(NOMINAL).get("contact")


def test_backend_argument_is_validated(warm_cell, quiet_scenario):
    ep = setup_episode(quiet_scenario, np.random.default_rng(0), cell=warm_cell)
    assert ControlLoop(ep.plant).backend == "numba"
    assert BACKENDS == ("numba", "numpy")
    for bad in ("cuda", "Numba", "", None):
        with pytest.raises(ValueError, match=r"backend must be one of 'numba', 'numpy'"):
            ControlLoop(ep.plant, backend=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="damping"):
        ControlLoop(ep.plant, damping=-1.0)


def test_kinematics_match_mujoco(warm_cell):
    """The compiled forward kinematics and site Jacobian against mj_kinematics, mj_comPos
    and mj_jacSite on random arm configurations."""
    from bt_assembly.control import kernel_chain

    c = warm_cell
    m = c.model
    plant = SimPlant(c, Sensors(c, np.random.default_rng(0)))
    km = plant.kinematic_model()
    k = mujoco.MjData(m)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 6)
        k.qpos[c.arm_qpos_adr] = q
        mujoco.mj_kinematics(m, k)
        mujoco.mj_comPos(m, k)
        mujoco.mj_jacSite(m, k, jacp, jacr, c.tcp_site)
        tcp_pos, tcp_rot, ft_pos, ft_rot, jac = kernel_chain.kinematics(
            q, km.idx, km.chain, km.body_pos, km.body_quat, km.jnt_pos, km.jnt_axis,
            km.qpos0, km.site_pos, km.site_quat)
        np.testing.assert_allclose(tcp_pos, k.site_xpos[c.tcp_site], rtol=0, atol=1e-14)
        np.testing.assert_allclose(tcp_rot.ravel(), k.site_xmat[c.tcp_site], rtol=0, atol=1e-14)
        np.testing.assert_allclose(ft_pos, k.site_xpos[c.ft_site], rtol=0, atol=1e-14)
        np.testing.assert_allclose(ft_rot.ravel(), k.site_xmat[c.ft_site], rtol=0, atol=1e-14)
        ref = np.vstack([jacp[:, c.arm_dof_adr], jacr[:, c.arm_dof_adr]])
        np.testing.assert_allclose(jac, ref, rtol=0, atol=1e-14)
        # the plant's own (reference) kinematics is MuJoCo's
        kin = plant.tool_kinematics(q)
        np.testing.assert_array_equal(kin.tcp_pos, k.site_xpos[c.tcp_site])
        np.testing.assert_array_equal(kin.ft_rot.ravel(), k.site_xmat[c.ft_site])
        np.testing.assert_array_equal(kin.jac, ref)


@pytest.mark.parametrize("residual", ["none", "constant", "varying"])
def test_pressing_on_the_fixture_top_same_as_reference(warm_cell, top_scenario,
                                                       contact_gains, residual):
    """Descent, touch-down and pressing with the nominal contact gains (sensor noise on)."""
    ep, ref, fast = _pair(warm_cell, top_scenario, seed=3)
    const = np.array([0.002, -0.001, -0.003, 0.01, -0.02, 0.005], dtype=np.float32)
    wave = np.random.default_rng(5).normal(0.0, 0.005, (400, 6))

    def step(loop, i):
        res = {"none": None, "constant": const, "varying": wave[i]}[residual]
        return loop.tick(np.zeros(3), np.eye(3), contact_gains, res)

    _lockstep(ep, ref, fast, 400, step)
    assert ref.last_obs is not None and ref.last_obs.wrench[2] < -3.0, "never pressed"


def test_tool_correction_task_frame_and_goal_rotation(warm_cell, zero_tilt_scenario):
    """A corrected tip (offset and rotation, as apply_tilt_estimate sets it), a yawed task
    frame and an orientation goal, with motion and force axes mixed."""
    ep, ref, fast = _pair(warm_cell, zero_tilt_scenario, seed=4)
    a = 0.05
    r = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    offset = np.array([0.0, 0.012, -0.004])
    yaw = 0.3
    task_rot = ep.detected_rot @ np.array([[np.cos(yaw), -np.sin(yaw), 0.0],
                                           [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    for loop in (ref, fast):
        loop.set_task_frame(ep.detected_pos + np.array([0.001, -0.002, 0.0]), task_rot)
        loop.set_tool_correction(offset, r)
    gains = HybridGains(kp_x=[20, 20, 20, 10, 10, 10], kp_f=[0, 0, 0.002, 0, 0, 0.01],
                        sigma=[0, 0, 1, 0, 0, 0.5], f_des=[0, 0, -5, 0, 0, 0.1])
    goal_rot = np.array([[np.cos(0.1), -np.sin(0.1), 0.0], [np.sin(0.1), np.cos(0.1), 0.0],
                         [0.0, 0.0, 1.0]])
    _lockstep(ep, ref, fast, 200,
              lambda loop, i: loop.tick(np.array([0.002, 0.0, 0.03]), goal_rot, gains))
    # A rotation without an offset is ignored by the reference (tool_offset.any() gates the
    # whole correction): the compiled path must do the same.
    for loop in (ref, fast):
        loop.set_tool_correction(np.zeros(3), r)
    _lockstep(ep, ref, fast, 50,
              lambda loop, i: loop.tick(np.array([0.002, 0.0, 0.03]), goal_rot, gains))
    assert np.array_equal(fast.tool_rot, r)


def test_saturated_integral_and_lead_limit_same_as_reference(warm_cell, zero_tilt_scenario):
    """Force axes in free space (the integral runs into a small anti-windup clamp) and a far
    motion goal (the pose-lead limit scales every step), with a small damping."""
    limits = CommandLimits(int_limit=0.05, max_pose_lead=0.0005, max_rot_lead=0.004)
    ep, ref, fast = _pair(warm_cell, zero_tilt_scenario, seed=8, limits=limits)
    for loop in (ref, fast):
        loop.damping = 0.002
    gains = HybridGains(kp_x=[40, 40, 0, 30, 30, 30], kp_f=[0, 0, 0.003, 0.02, 0, 0],
                        sigma=[0, 0, 1, 0.5, 0, 0], f_des=[0, 0, -20, 0.5, 0, 0])
    _lockstep(ep, ref, fast, 200,
              lambda loop, i: loop.tick(np.array([0.03, -0.02, 0.0]), np.eye(3), gains))
    assert abs(fast.f_int[2]) == pytest.approx(0.05)  # clamped
    lead = np.linalg.norm((fast.last_obs.jac @ (fast.q_ref - fast.last_obs.q))[:3])
    assert lead == pytest.approx(0.0005, rel=1e-6)  # scaled to the limit


def test_sensor_faults_same_as_reference(warm_cell, top_scenario, contact_gains):
    """Dropout, spikes and a frozen joint: the sensors measure with their numpy code."""
    sc = top_scenario.with_overrides({"fault_wrench_dropout": 0.2, "fault_wrench_spike_n": 15.0,
                                      "fault_wrench_spike_prob": 0.1, "fault_frozen_joint": 4})
    ep, ref, fast = _pair(warm_cell, sc, seed=6)
    assert not ep.sensors._compiled
    _lockstep(ep, ref, fast, 300,
              lambda loop, i: loop.tick(np.zeros(3), np.eye(3), contact_gains))
    # the fault really acted: joint 4 reads its frozen value
    assert ref.last_obs is not None and fast.last_obs is not None
    assert ref.last_obs.qd[4] == 0.0 and fast.last_obs.qd[4] == 0.0


def test_injected_glitches_are_honoured(warm_cell, top_scenario, contact_gains):
    """A glitch injected into the readings (Sensors.set_glitch, as tests inject them) is
    what both backends see; removing it brings back the compiled measurement."""
    ep, ref, fast = _pair(warm_cell, top_scenario, seed=7)
    assert ep.sensors._compiled

    def biased(w: np.ndarray) -> np.ndarray:
        w[2] -= 3.0
        return w

    ep.sensors.set_glitch(wrench=biased)
    assert not ep.sensors._compiled
    w = ep.sensors.wrench()
    assert w[2] - ep.sensors.last_true[2] < -2.0  # the glitch is in the reading
    _lockstep(ep, ref, fast, 60, lambda loop, i: loop.tick(np.zeros(3), np.eye(3),
                                                           contact_gains))
    ep.sensors.set_glitch()
    assert ep.sensors._compiled
    ep.sensors.set_glitch(joints=lambda q, qd: (q + 0.001, qd))
    assert not ep.sensors._compiled
    _lockstep(ep, ref, fast, 60, lambda loop, i: loop.tick(np.zeros(3), np.eye(3),
                                                           contact_gains))
    ep.sensors.set_glitch()


def test_compiled_measurement_equals_the_numpy_readings(warm_cell, top_scenario):
    """Sensors.measure (compiled) gives exactly joints() then wrench(): the same draws, the
    same values and the same true wrench."""
    ep = setup_episode(top_scenario, np.random.default_rng(9), cell=warm_cell)
    s = ep.sensors
    assert s._compiled
    for _ in range(20):
        state = s.rng.bit_generator.state
        out = np.empty(18)
        s.measure(out)
        true_c, state_c = s.last_true.copy(), s.rng.bit_generator.state
        s.rng.bit_generator.state = state
        q, qd = s.joints()
        w = s.wrench()
        np.testing.assert_array_equal(out, np.concatenate([q, qd, w]))
        np.testing.assert_array_equal(true_c, s.last_true)
        assert s.rng.bit_generator.state == state_c
        ep.plant.step()


def test_nan_residual_holds_like_the_reference(warm_cell, quiet_scenario):
    ep, ref, fast = _pair(warm_cell, quiet_scenario, seed=0)
    g = HybridGains(kp_x=20, kp_f=0.0, sigma=0.0)
    bad = np.full(6, np.nan)
    inf = np.array([0.0, np.inf, 0.0, 0.0, 0.0, 0.0])
    ok = np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])

    def step(loop, i):
        return loop.tick(np.array([0.0, 0.0, 0.015]), np.eye(3), g,
                         residual=bad if i % 3 == 0 else (inf if i % 3 == 1 else ok))

    _lockstep(ep, ref, fast, 60, step)
    assert ref.bad_commands == fast.bad_commands == 40
    assert np.isfinite(ep.cell.data.ctrl).all()
    assert np.array_equal(fast.f_int, np.zeros(6))


def test_orientation_error_near_pi_uses_the_reference_law(warm_cell, quiet_scenario,
                                                          monkeypatch):
    """Half a turn from the goal: the reference takes an eigenvector, the compiled path
    hands that tick to it."""
    ep, ref, fast = _pair(warm_cell, quiet_scenario, seed=1)
    obs = ref.observe()
    flip = np.diag([1.0, -1.0, -1.0]) @ obs.rot  # pi about x
    g = HybridGains(kp_x=[0, 0, 0, 1, 1, 1], kp_f=0.0, sigma=0.0)
    handed = []
    reference_law = compiled.reference_command

    def spy(loop, *args):
        assert loop is fast
        handed.append(fast.ticks)
        return reference_law(loop, *args)

    monkeypatch.setattr(compiled, "reference_command", spy)  # the compiled path's hand-over
    # Three ticks: near pi the rotation axis divides by sin(angle), so rounding differences
    # grow tick by tick, and the magnitude saturation passes the axis on to u (by tick 5 the
    # commands differ by ~3e-11, still rounding, but above the lockstep tolerance).
    _lockstep(ep, ref, fast, 3, lambda loop, i: loop.tick(obs.pos, flip, g))
    assert handed, "the near-pi tick never reached the reference law"


def test_observe_hold_reset_and_external_q_ref(warm_cell, zero_tilt_scenario, contact_gains):
    """observe() and hold() draw the same noise and give the same results; a q_ref set from
    outside (as a halted skill does) and reset_integral() are honoured."""
    ep, ref, fast = _pair(warm_cell, zero_tilt_scenario, seed=2)

    def step(loop, i):
        if i % 10 == 3:
            obs = loop.observe()
            loop.q_ref = obs.q.copy()
            return obs
        if i % 10 == 7:
            loop.hold()
            assert loop.last_obs is not None
            return loop.last_obs
        if i % 10 == 9:
            loop.reset_integral()
        return loop.tick(np.array([0.0, 0.0, 0.002]), np.eye(3), contact_gains)

    _lockstep(ep, ref, fast, 100, step)
    for loop in (ref, fast):
        loop.reset()
        assert loop.ticks == 0 and loop.last_obs is None
        assert not loop.f_int.any() and not loop.last_u.any()
    np.testing.assert_array_equal(ref.q_ref, fast.q_ref)


def test_free_run_agrees_until_contact_amplifies_rounding(warm_cell, top_scenario,
                                                          contact_gains):
    """Two episodes from the same seed, one per backend, each run freely: the same trajectory
    to rounding through the descent (contact later amplifies rounding, as a 1e-15 rad
    perturbation of either backend does)."""
    runs = []
    for backend in ("numpy", "numba"):
        ep = setup_episode(top_scenario, np.random.default_rng(11), cell=warm_cell)
        loop = _loop(ep, backend)
        rows = []
        for _ in range(150):
            obs = loop.tick(np.zeros(3), np.eye(3), contact_gains)
            rows.append(np.concatenate([ep.cell.data.qpos, ep.cell.data.ctrl[:6], obs.pos,
                                        obs.rot.ravel(), obs.twist, obs.wrench, obs.q,
                                        loop.q_ref, loop.f_int]))
        runs.append((np.array(rows), ep.sensors.rng.bit_generator.state))
    (a, state_a), (b, state_b) = runs
    assert state_a == state_b
    assert np.max(np.abs(a - b)) < 1e-9


def test_instability_raises_the_same_error(warm_cell, quiet_scenario):
    messages = []
    for backend in ("numpy", "numba"):
        ep = setup_episode(quiet_scenario, np.random.default_rng(0), cell=warm_cell)
        loop = _loop(ep, backend)
        loop.tick(np.zeros(3), np.eye(3), HybridGains(kp_x=20, kp_f=0.0, sigma=0.0))
        ep.cell.data.qvel[ep.cell.arm_dof_adr[1]] = 1e12  # far beyond MuJoCo's limit
        with pytest.raises(SimulationError) as err:
            loop.tick(np.zeros(3), np.eye(3), HybridGains(kp_x=20, kp_f=0.0, sigma=0.0))
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "mjWARN_BADQVEL" in messages[0]


def test_wrong_shapes_raise_in_both(warm_cell, quiet_scenario):
    ep, ref, fast = _pair(warm_cell, quiet_scenario, seed=0)
    g = HybridGains(kp_x=20, kp_f=0.0, sigma=0.0)
    for loop in (ref, fast):
        with pytest.raises(ValueError):
            loop.tick(np.zeros(2), np.eye(3), g)
        with pytest.raises(ValueError):
            loop.tick(np.zeros(3), np.eye(3), g, residual=np.zeros(3))
    # a scalar residual broadcasts in both, as numpy does
    _lockstep(ep, ref, fast, 5, lambda loop, i: loop.tick(np.zeros(3), np.eye(3), g, 0.001))


def test_control_does_not_import_sim():
    """The plant interface is the only way the control layer reaches a robot: no module of
    bt_assembly.control imports bt_assembly.sim (or mujoco's data structures)."""
    import ast

    root = Path(__file__).resolve().parent.parent / "bt_assembly" / "control"
    bad = []
    for path in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad += [f"{path.name}: {n}" for n in names
                    if n.startswith(("bt_assembly.sim", "mujoco"))]
    assert not bad, bad


@pytest.fixture(scope="module")
def panda_cell():
    from bt_assembly.sim.cell import make_cell
    from bt_assembly.sim.cell_spec import Geometry

    return make_cell(Geometry(robot="panda"))


def test_panda_kinematics_match_mujoco(panda_cell):
    """The compiled kinematics of the 7-joint chain against mj_kinematics/mj_jacSite."""
    from bt_assembly.control import kernel_chain

    c = panda_cell
    m = c.model
    plant = SimPlant(c, Sensors(c, np.random.default_rng(0)))
    km = plant.kinematic_model()
    rng = np.random.default_rng(2)
    for _ in range(30):
        q = rng.uniform(c.arm_range[:, 0], c.arm_range[:, 1])
        ref = plant.tool_kinematics(q)
        tcp_pos, tcp_rot, ft_pos, ft_rot, jac = kernel_chain.kinematics(
            q, km.idx, km.chain, km.body_pos, km.body_quat, km.jnt_pos, km.jnt_axis,
            km.qpos0, km.site_pos, km.site_quat)
        assert jac.shape == (6, 7)
        np.testing.assert_allclose(tcp_pos, ref.tcp_pos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(tcp_rot, ref.tcp_rot, rtol=0, atol=1e-14)
        np.testing.assert_allclose(ft_pos, ref.ft_pos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(ft_rot, ref.ft_rot, rtol=0, atol=1e-14)
        np.testing.assert_allclose(jac, ref.jac, rtol=0, atol=1e-14)
    assert m.nu == 8  # seven arm servos and the hand


@pytest.mark.parametrize("residual", ["none", "varying"])
def test_panda_pressing_with_null_space_same_as_reference(panda_cell, top_scenario,
                                                          contact_gains, residual):
    """Seven joints: descent, touch-down and pressing, with the null-space posture task and
    the joint-reference bounds of the compiled law against the numpy reference."""
    sc = top_scenario.with_overrides({"robot": "panda"})
    ep, ref, fast = _pair(panda_cell, sc, seed=3)
    assert ep.plant.n_joints == 7 and fast.backend == "numba" and ep.sensors._compiled
    wave = np.random.default_rng(5).normal(0.0, 0.005, (300, 6))
    for loop in (ref, fast):
        loop.set_posture(loop.posture + 0.05)  # away from the start: the posture task pulls

    def step(loop, i):
        return loop.tick(np.zeros(3), np.eye(3), contact_gains,
                         None if residual == "none" else wave[i])

    worst = _lockstep(ep, ref, fast, 300, step)
    assert ref.last_obs is not None and ref.last_obs.wrench[2] < -3.0, "never pressed"
    assert ref.last_obs.jac.shape == fast.last_obs.jac.shape == (6, 7)
    assert worst["q_ref"] > 0.0
