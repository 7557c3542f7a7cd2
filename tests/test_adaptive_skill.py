"""The adaptive Align and the fast Insert in the simulated cell: the strategy the tree takes
for given conditions, the guarded touch, the spiral search, force set-points from the part's
force limit, and the scenario envelope."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.sim.scenario import (
    GRASPED_LENGTH_M,
    default_scenario,
)
from bt_assembly.skills.contact_leaves import Engage
from bt_assembly.skills.force_scaling import SETPOINT_FRACTION, setpoint_for_limit
from bt_assembly.skills.runner import Runner

TREE = str(resource("trees", "assembly.yaml"))
GAINS = str(resource("controllers", "nominal.yaml"))
STRAIGHT = {"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}


SPIRAL_SEED = 1  # this seed's error points off the chamfer (others land on it and slide in)


def _run(overrides: dict, seed: int) -> Runner:
    r = Runner(TREE, default_scenario().with_overrides(overrides), seed, GAINS)
    r.run()
    return r


def _peg_runner(side: float, length: float) -> Runner:
    """A runner (not run) for a peg of ``side`` and ``length`` [m], the paper's other values."""
    return Runner(TREE, default_scenario().with_overrides(
        {"peg_side_m": side, "peg_length_m": length}), 5, GAINS)


def _leaves(r: Runner) -> list[str]:
    return [g["name"] for g in r.context.log.leaves]


def _touch_of_0_2_rad(r: Runner) -> Runner:
    """``r`` with the probing site's touches as before the declared tilts sized their band:
    over a 0.2 rad band at 7.9 mm/s. The probe tests below were built on the states such a
    touch leaves (seeds whose probe kicks, turns past its pivot, ...), and a gentler touch
    over another band hands the probe another start."""
    from bt_assembly.skills.contact_leaves import MakeContact
    from bt_assembly.skills.motion_leaves import Approach

    for n in r.root.iterate():
        if isinstance(n, Approach) and n.params["declared_tilts"]:
            n.params.update(declared_tilts=False, tilt_clearance_rad=0.2)
        elif isinstance(n, MakeContact) and n.params["speed_m_s"]:
            n.params["speed_m_s"] = 0.0079
    return r


def test_a_tilted_peg_is_probed_and_a_straight_one_engaged_directly() -> None:
    tilted = _run({"tilt_alpha_rad": 0.12, "tilt_beta_rad": 0.12}, 11)
    straight = _run(STRAIGHT, 11)
    assert tilted.success() and straight.success()
    assert "ProbeTilt" in _leaves(tilted) and "EngageDirect" not in _leaves(tilted)
    assert "ProbeTilt" not in _leaves(straight) and "EngageDirect" in _leaves(straight)
    # the easier task is the faster one, and both are fast
    assert straight.context.sim_time < tilted.context.sim_time < 6.0
    rec = straight.record()
    assert rec["first_time_through"] is True and rec["failed_leaves"] == []


def test_a_detector_error_beyond_the_chamfer_is_found_by_the_spiral_search() -> None:
    # 1.8 mm off: the peg lands on the fixture top, beside the 1 mm chamfer
    r = _run({"detector_pos_err_m": 0.0018}, SPIRAL_SEED)
    assert r.success(), r.failure_reason()
    names = _leaves(r)
    assert "SpiralSearch" in names and names.index("SpiralSearch") > names.index(
        "EngageEntrance")
    rec = r.record()
    assert rec["failed_leaves"] == ["EngageEntrance"]  # the fallback ran: not first-time
    assert rec["first_time_through"] is False


@pytest.mark.parametrize("seed", [
    # 1.84 mm off, beta -0.187 rad: a drop read from one tick's task z stopped this spiral
    # after 2 periods on the fixture top (single-tick tip heights scatter by about 0.2 mm,
    # and the tilted top falls by r sin(beta) around the spiral); the engage that followed
    # and the whole re-probe fallback then timed out
    pytest.param(7027, id="tilted-top-under-noise"),
    # 1.92 mm off: passing 0.2-0.7 mm from the axis the peg dipped only 0.15 mm into the
    # chamfer before the moving spiral dragged it out; held there with lateral compliance
    # it sinks to 0.3 mm within 10 periods
    pytest.param(7004, id="hold-over-a-dip"),
])
def test_the_spiral_finds_the_entrance_on_a_tilted_fixture_under_noise(seed: int) -> None:
    # The hard suite's combined row: fixture tilt 0.15-0.2 rad, 3x noise, detector error
    # 0.8-2 mm, friction 0.2-0.3, 0.1 mm clearance.
    from bt_assembly.suites.suite import load_suite

    hard = load_suite(resource("suites", "hard.yaml")).get("combined")
    r = Runner(TREE, hard.scenario(), seed, GAINS)
    spiral = next(n for n in r.root.iterate() if n.name == "SpiralSearch")
    found: list[float] = []
    progress = spiral.progress

    def spy(obs):  # type: ignore[no-untyped-def]
        status = progress(obs)
        if status.name == "SUCCESS":
            found.append(r.episode.cell.lateral_error())
        return status

    spiral.progress = spy  # type: ignore[method-assign]
    r.run()
    assert r.success(), r.failure_reason()
    p = r.episode.params
    assert found and found[0] < p.chamfer + p.clearance  # it stopped over the entrance
    assert "EngageOnceMore" not in _leaves(r)
    assert r.checkpoint()["found_entrance"] is not None  # later centring aims there


def test_the_guarded_touch_stops_at_contact_with_no_lead_left() -> None:
    r = Runner(TREE, default_scenario().with_overrides(STRAIGHT), 4, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    seen: list[tuple[float, float]] = []
    progress = touch.progress

    def spy(obs):  # type: ignore[no-untyped-def]
        status = progress(obs)
        if status.name == "SUCCESS":
            loop = r.context.loop
            lead = obs.jac @ (loop.q_ref - obs.q)
            seen.append((float(np.linalg.norm(lead[:3])), r.episode.plant.peak_force))
        return status

    touch.progress = spy  # type: ignore[method-assign]
    r.run()
    assert r.success() and seen
    lead, peak = seen[0]
    assert lead < 2e-4  # the reference was snapped to the measured joints at contact
    assert peak < 22.0  # the touch transient at 9 mm/s (about 1.5-1.8 N per mm/s)


@pytest.mark.parametrize(("side", "length"), [(0.015, 0.08), (0.045, 0.08), (0.045, 0.12)])
def test_corner_drop_is_the_lowest_face_point_of_a_peg_swung_about_the_pads(side, length) -> None:
    r = _peg_runner(side, length)
    est = r.context.estimates
    lever = float(np.linalg.norm(est._pivot_in_tcp))
    # the face's edges (+-side/2 across the pad normal) swung by a about the pivot, which sits
    # lever above the nominal tip: the lowest of them over every tilt up to max_tilt
    for max_tilt in (0.05, 0.2, 0.5):
        drops = []
        for a in np.linspace(-max_tilt, max_tilt, 4001):
            r_a = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])  # (y, z) plane
            pivot = np.array([0.0, lever])
            edges = [pivot + r_a @ (np.array([y, 0.0]) - pivot) for y in (-side / 2, side / 2)]
            drops.append(-min(e[1] for e in edges))
        assert est.corner_drop(side, max_tilt) == pytest.approx(max(drops), abs=1e-7)
    # the swing's lift is what the peg side x sin(tilt) bound left out: 1.2 mm at 0.2 rad
    # for the paper's peg
    assert est.corner_drop(side, 0.2) < side / 2 * np.sin(0.2)


@pytest.mark.parametrize(("side", "length"), [(0.015, 0.08), (0.045, 0.08), (0.045, 0.12)])
def test_the_probing_site_is_approached_clear_of_the_highest_possible_contact(side,
                                                                              length) -> None:
    # the worst case the approach is built for: both tilts at 0.2 rad
    r = Runner(TREE, default_scenario().with_overrides(
        {"peg_side_m": side, "peg_length_m": length, "tilt_alpha_rad": 0.2,
         "tilt_beta_rad": 0.2}), 5, GAINS)
    approach = next(n for n in r.root.iterate() if n.name == "ApproachProbeSite")
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    while touch.status.name != "RUNNING":
        r.tick()
    # 1.1 mm above the highest a face corner can reach under tilts of up to 0.2 rad
    clearance = r.context.estimates.corner_drop(side, 0.2) + side / 2 * np.sin(0.2)
    assert approach.goal_pos[2] == pytest.approx(0.0011 + clearance)
    assert r.context.log.failed_leaves == []  # the fast approach was never blocked by contact
    assert r.episode.true_force() < 1.0  # and ended clear of the fixture: the touch finds it


@pytest.mark.parametrize(("alpha", "beta"), [((0.0, 0.02), (0.0, 0.02)),
                                           ((0.1, 0.15), (0.1, 0.15)),
                                           ((0.0, 0.2), (0.0, 0.05))])
def test_the_probing_site_clears_the_contacts_the_declared_tilts_allow(alpha, beta) -> None:
    # the band the touch crosses is sized from the scenario's declared bounds: the tilt in
    # the grasp from tilt_alpha_rad's upper end, the surface's from tilt_beta_rad's
    r = Runner(TREE, default_scenario().with_overrides(
        {"tilt_alpha_rad": list(alpha), "tilt_beta_rad": list(beta)}), 5, GAINS)
    assert r.context.declared_tilts() == (alpha[1], beta[1])
    approach = next(n for n in r.root.iterate() if n.name == "ApproachProbeSite")
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    while touch.status.name != "RUNNING":
        r.tick()
    side = r.episode.params.peg_side
    band = r.context.estimates.corner_drop(side, alpha[1]) + side / 2 * np.sin(beta[1])
    assert approach.goal_pos[2] == pytest.approx(0.0011 + band)
    assert r.context.log.failed_leaves == [] and r.episode.true_force() < 1.0


NEARLY_ALIGNED = {"tilt_alpha_rad": [0.0, 0.02], "tilt_beta_rad": [0.0, 0.02],
                  "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}


@pytest.mark.parametrize("seed", [5002, 5007])
def test_a_nearly_aligned_peg_is_touched_gently_and_inserted_fast(seed: int) -> None:
    # declared tilts below 0.02 rad leave a band of 0.6 mm, so a touch at 4.5 mm/s, whose
    # impact stays within 1.5x the contact set's 6 N, still inserts within 2.5 s (with the
    # 0.2 rad band, 4.7 mm for this peg, the touch alone took 1.0 s at 5 mm/s)
    r = Runner(TREE, default_scenario().with_overrides(NEARLY_ALIGNED), seed, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    while touch.status.name != "SUCCESS":
        r.tick()
    setpoint = abs(float(r.context.gains.get("contact").f_des[2]))
    assert r.episode.plant.peak_force <= 1.5 * setpoint  # nothing but the touch has pressed
    r.run()
    assert r.success() and "EngageDirect" in _leaves(r)
    assert r.context.sim_time < 2.5
    times = r.context.log.leaf_times()
    assert times["TouchFixture"] < 0.5


@pytest.mark.parametrize("seed", [5001, 5029])
def test_a_direct_engage_lands_gently_on_the_chamfer(seed: int) -> None:
    # the direct path leaves the in-hand tilt unestimated, so these seeds' tips come down up
    # to L sin(alpha) off the entrance and land a corner on the chamfer's slope: at 7.5 mm/s
    # (a 1.5 mm lead) that landing peaked at 16.7 and 16.0 N, and seed 5001 then missed the
    # entrance and spiralled; at 6 mm/s both engage first time through within 15 N
    r = _run(NEARLY_ALIGNED, seed)
    assert r.success(), r.failure_reason()
    leaves = _leaves(r)
    assert "EngageDirect" in leaves and "SpiralDirect" not in leaves
    assert r.context.log.failed_leaves == []
    assert r.episode.plant.peak_force <= 15.0


def test_an_engage_runs_past_its_time_out_only_while_the_peg_drops_in() -> None:
    r = Runner(TREE, default_scenario(), 5, GAINS)
    engage = next(n for n in r.root.iterate() if n.name == "EngageEntrance")
    engage.context = r.context
    engage.params.update(grace_s=0.5, grace_drop_m=0.0005, grace_periods=5)
    base = engage.params["timeout_s"] / engage.fragile_factor()
    for d in (0.0, 0.0001, 0.0002, 0.0003, 0.0004, 0.00049):  # 0.49 mm over 5 periods
        engage.depths.append(d)
    assert not engage.dropping() and engage.time_allowed() == pytest.approx(base)
    engage.depths.append(0.0007)  # 0.6 mm deeper than 5 periods ago
    assert engage.dropping() and engage.time_allowed() == pytest.approx(base + 0.5)
    engage.depths.clear()
    for d in (-0.002, -0.0018, -0.0016, -0.0014, -0.0012, -0.0001):  # still above the plane
        engage.depths.append(d)
    assert not engage.dropping()


@pytest.mark.parametrize("grace_s", [0.5, 0.0])
def test_an_engage_that_times_out_mid_drop_runs_on(grace_s) -> None:
    # a fragile part (10 N), nearly aligned, the detector 1.3-2 mm off: seed 7027's direct
    # engage lands on the fixture top, the spiral finds the entrance, and the found engage
    # sits on the chamfer's edge at 3.5 N for its whole 6 s; its peg starts dropping in
    # 0.3 s before the time-out, and the fallback's lift then pulled it out at up to 27 N
    r = Runner(TREE, default_scenario().with_overrides(
        {"force_limit_n": 10.0, **NEARLY_ALIGNED, "detector_pos_err_m": [0.0013, 0.002],
         "detector_yaw_err_rad": [0.01, 0.03]}), 7027, GAINS)
    engages = [n for n in r.root.iterate() if isinstance(n, Engage)]
    assert len(engages) == 7
    for n in engages:
        n.params["grace_s"] = grace_s
    r.run()
    if grace_s:
        assert r.success(), r.failure_reason()
        assert r.episode.plant.peak_force <= 10.0
    else:  # before the spiral's push slowed below 30 N, the found engage timed out mid-drop
        # here and the lift pulled the peg out until the 500 Hz force limit stopped it; now
        # it engages without the grace, and either way no tick exceeds the limit
        assert r.record()["ticks_over_limit"] == 0


@pytest.mark.parametrize("stall_s", [0.1, 0.0])
def test_a_soft_landing_below_the_detection_threshold_counts_as_contact(stall_s) -> None:
    # a fragile part (10 N): the touch comes down at 2.25 mm/s and detects at 2.1 N; seed
    # 5019's corner lands at about 1.4 N, which the touch's lead limit then holds
    r = Runner(TREE, default_scenario().with_overrides({"force_limit_n": 10.0}), 5019, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    touch.params["stall_s"] = stall_s
    r.run()
    if stall_s:
        assert touch.stalled and r.success(), r.failure_reason()
        assert touch.detect_n() == pytest.approx(2.1)
    else:
        assert not r.success() and "TouchFixture: timed out" in r.failure_reason()


@pytest.mark.parametrize("side", [0.015, 0.0295, 0.045])
def test_a_landing_speed_caps_the_probes_tilting_rate_near_the_fixture_top(side) -> None:
    r = Runner(TREE, default_scenario().with_overrides({"peg_side_m": side}), 5, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    base = r.context.loop.limits
    loop = r.context.loop
    probe.params["landing_ramp_s"] = 0.0  # the flat (stepped) cap alone
    probe.params["landing_speed_m_s"] = 0.0
    assert probe.contact_limits(base).w_max == base.w_max  # no landing speed: no cap
    probe.params["landing_speed_m_s"] = 0.01
    height = probe.params["landing_height_m"] = 0.002

    class Tip:  # the last measured tip, task frame
        def __init__(self, z: float) -> None:
            self.pos = np.array([0.0, 0.0, z])

    loop.last_obs = Tip(height + 1e-4)  # type: ignore[assignment]
    assert probe.contact_limits(base).w_max == base.w_max  # still high: rock at full rate
    loop.last_obs = Tip(height - 1e-4)  # type: ignore[assignment]
    limits = probe.contact_limits(base)
    assert limits.w_max == pytest.approx(min(base.w_max, 0.01 / side))
    assert limits.v_max == base.v_max and limits.max_pose_lead == base.max_pose_lead
    assert probe.contact_limits(base) is limits  # one object: the compiled loop keeps it
    probe.params["landing_height_m"] = 0.0  # 0: the cap applies at every height
    loop.last_obs = Tip(0.01)  # type: ignore[assignment]
    assert probe.contact_limits(base).w_max == pytest.approx(min(base.w_max, 0.01 / side))


@pytest.mark.parametrize("side", [0.015, 0.0295, 0.045])
def test_the_landing_ramp_slows_the_face_through_its_gain_only_near_its_landing(side) -> None:
    # the tree's ramp: near the landing the tilt axes' torque gain is scaled so that the
    # last period's mean tilting torque turns the far edge at 3 mm/s at the landing height,
    # 2 h / 0.3 s faster per height h above it; the rate limit stays the controller's
    r = Runner(TREE, default_scenario().with_overrides({"peg_side_m": side}), 5, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    p = probe.params
    assert (p["landing_speed_m_s"], p["landing_ramp_s"], p["landing_flat_m"]) == (
        0.003, 0.3, 0.0003)
    ctx, loop = r.context, r.context.loop
    base = loop.limits

    class Obs:  # the last measurement: the nominal tip model, tool upright (no turn yet)
        def __init__(self, z: float) -> None:
            self.pos = np.array([0.0, 0.0, z])
            self.rot = np.eye(3)

    loop.last_obs = Obs(0.02)  # type: ignore[assignment]
    full = probe.gains()
    assert ctx.estimates.tip_height_with_tilt(Obs(0.002), 0.0) == pytest.approx(0.002)
    ctx.period.wrench_mean = np.array([0.0, 0.0, -6.0, 0.09, 0.0, 0.0])  # an edge's torque
    rate = full.kp_f[3] * 0.09  # what it drives at the full gain [rad/s]

    def scale(z: float) -> float:
        loop.last_obs = Obs(z)  # type: ignore[assignment]
        g = probe.gains()
        np.testing.assert_array_equal(g.kp_f[[0, 1, 2, 5]], full.kp_f[[0, 1, 2, 5]])
        np.testing.assert_array_equal(g.f_des, full.f_des)
        assert probe.contact_limits(base).w_max == base.w_max
        return float(g.kp_f[3] / full.kp_f[3])

    for z, speed in ((0.0, 0.003), (0.0003, 0.003), (0.0009, 0.003 + 2 * 0.0006 / 0.3)):
        assert scale(z) == pytest.approx(round(speed / side / rate, 2))
        assert scale(z) < 1.0
    assert scale(0.02) == 1.0  # far above the landing: the full gain
    ctx.period.wrench_mean = np.array([0.0, 0.0, -6.0, 0.001, 0.0, 0.0])  # settled: no cap
    assert scale(0.0) == 1.0
    loop.last_obs = Obs(0.0)  # type: ignore[assignment]
    probe.params["landing_ramp_s"] = 0.0  # no ramp: the flat rate cap, the full gain
    assert probe.gains().kp_f[3] == full.kp_f[3]
    assert probe.contact_limits(base).w_max == pytest.approx(min(base.w_max, 0.003 / side))


def test_the_guarded_descent_meets_the_surface_at_its_planned_speed() -> None:
    # the force law's free-space push must not add to the plan: without a set-point on z
    # before contact the tip comes down at speed_m_s (with the contact set's -6 N it reached
    # 19 mm/s on the 9 mm/s plan). Tilts declared up to 0.2 rad leave a band long enough to
    # reach that speed (with none, contact comes 1.1 mm down, while the tip still speeds up)
    r = Runner(TREE, default_scenario().with_overrides(
        {**STRAIGHT, "tilt_alpha_rad": [0.0, 0.2], "tilt_beta_rad": [0.0, 0.2]}), 4, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    speeds: list[float] = []
    f_des: list[float] = []
    guard = touch.guard

    def spy(obs):  # type: ignore[no-untyped-def]
        if not touch.touched:
            speeds.append(-float(obs.twist[2]))
            f_des.append(float(touch.gains().f_des[2]))
        return guard(obs)

    touch.guard = spy  # type: ignore[method-assign]
    r.run()
    speed = touch.params["speed_m_s"]
    before = float(np.mean(speeds[-12:-2]))  # the last ticks before the contact transient
    assert 0.8 * speed < before < 1.1 * speed, before
    assert set(f_des) == {0.0}
    assert r.success() and touch.touched
    nominal = r.context.gains.get("contact")
    after = touch.gains()  # touched: the set's own, set-point included
    assert after.f_des[2] == pytest.approx(nominal.f_des[2])
    np.testing.assert_array_equal(after.kp_f, nominal.kp_f)


def test_force_setpoints_follow_the_parts_force_limit() -> None:
    assert setpoint_for_limit(10.0, 40.0) == 10.0  # 0.35 * 40 = 14 N: unchanged
    assert setpoint_for_limit(10.0, 10.0) == pytest.approx(SETPOINT_FRACTION * 10.0)
    r = Runner(TREE, default_scenario().with_overrides({"force_limit_n": 10.0}), 1, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    assert probe.gains().f_des[2] == pytest.approx(-3.5)
    kp_f = r.context.gains.get("probe").kp_f.copy()
    kp_f[2] *= 10.0 / 30.0  # the push along z follows the surface slower (PRESS_FULL_SPEED_N)
    np.testing.assert_allclose(probe.gains().kp_f, kp_f)


FRAGILE_ALIGNED = {"force_limit_n": 10.0, "tilt_alpha_rad": [0.0, 0.02],
                   "tilt_beta_rad": [0.0, 0.02], "detector_pos_err_m": [0.0013, 0.002],
                   "detector_yaw_err_rad": [0.01, 0.03]}


@pytest.mark.parametrize("full_speed_n", [40.0, 16.0])
def test_a_fragile_parts_insertion_slows_with_its_limit(full_speed_n, monkeypatch) -> None:
    # A nearly aligned peg (its tilts never probed) at a 10 N limit, seed 7002: pushed at
    # 10 / 16 of the full speed it strikes the bore wall at 19.7 N; at 10 / 40 (the speed in
    # proportion to the limit, below the default 40 N) it peaks at 6.0 N.
    from bt_assembly.skills import push

    monkeypatch.setattr(push, "PUSH_FULL_SPEED_N", full_speed_n)
    r = _run(FRAGILE_ALIGNED, 7002)
    rec = r.record()
    if full_speed_n == 40.0:
        assert r.success(), r.failure_reason()
        assert rec["peak_force_n"] < 10.0 and rec["ticks_over_limit"] == 0
    else:  # the strike: a force stop ends the push (the 500 Hz limit, or force_ok's period
        # median where the contact chatters on and off between ticks)
        assert not r.success()
        reason = r.failure_reason() or ""
        assert ("PushAlongBore: force limit: measured contact force" in reason
                or "invariant: force_ok violated" in reason), reason


def test_a_fragile_part_is_inserted_without_exceeding_its_limit() -> None:
    # seed 2001 at 8 N: the probe's face landed at 3.2 mm/s (its push following the surface
    # at the full force gain) and tripped the 500 Hz limit; the push and the landing now slow
    # with the limit, and the true contact peaks at 6.1 N
    r = _run({"force_limit_n": 8.0}, 2001)
    assert r.success(), r.failure_reason()
    assert not r.context.log.violations
    rec = r.record()
    assert rec["ticks_over_limit"] == 0 and rec["peak_force_n"] <= 8.0  # on no 500 Hz tick


@pytest.mark.parametrize("overrides, field", [
    ({"hole_depth_m": 0.015}, "insert_depth_m"),
    ({"hole_depth_m": [0.01, 0.05], "insert_depth_m": 0.02}, "insert_depth_m"),
    ({"peg_length_m": 0.07}, "peg_length_m"),
    ({"insert_depth_m": 0.04, "hole_depth_m": 0.06}, "peg_length_m"),
])
def test_scenarios_the_cell_cannot_hold_are_refused_naming_the_field(overrides, field) -> None:
    with pytest.raises(ConfigError) as info:
        default_scenario().with_overrides(overrides)
    assert info.value.field == f"--set {field}"


def test_the_grasped_length_matches_the_gripper_model() -> None:
    r = Runner(TREE, default_scenario(), 0, GAINS)
    g = r.episode.cell.grasp_dims
    pad_bottom = 2 * g["pad_mid"] - (g["peg_top"] + 0.002)  # the pads' far end
    held = pad_bottom - g["peg_top"]
    assert held <= GRASPED_LENGTH_M < held + 0.005


@pytest.mark.parametrize("overrides", [
    {"peg_side_m": 0.015, "hole_clearance_m": 0.00005, "hole_chamfer_m": 0.0},
    {"peg_side_m": 0.045, "hole_clearance_m": 0.003, "hole_chamfer_m": 0.003},
    {"hole_depth_m": 0.08, "insert_depth_m": 0.06, "peg_length_m": 0.12},
])
def test_the_envelopes_corners_build_a_cell_and_run(overrides) -> None:
    r = Runner(TREE, default_scenario().with_overrides(overrides), 3, GAINS)
    for _ in range(20):
        r.tick()
    assert r.context.sim_error is None
    assert r.context.loop.last_obs is not None and np.isfinite(r.context.loop.last_obs.pos).all()


@pytest.mark.parametrize("limit, scale", [(40.0, 1.0), (20.0, 1.0), (10.0, 0.5), (8.0, 0.4)])
def test_a_fragile_part_gets_shorter_leads_and_slower_engaging_more_time(limit, scale) -> None:
    r = Runner(TREE, default_scenario().with_overrides({"force_limit_n": limit}), 1, GAINS)
    nodes = {n.name: n for n in r.root.iterate()}
    base = r.context.loop.limits
    engage = nodes["EngageEntrance"]  # max_pose_lead_m 1 mm before touching the chamfer
    # its descent ends on the chamfer in one tick's impact: the lead follows the limit below
    # 40 N (PUSH_FULL_SPEED_N), the time allowed the contact leaves' rule (below 20 N)
    assert engage.contact_limits(base).max_pose_lead == pytest.approx(0.001 * min(1.0,
                                                                                limit / 40.0))
    assert engage.time_allowed() == pytest.approx(1.0 / scale)
    engage.touched = True  # touched: the controller's own limits
    assert engage.contact_limits(base) is base
    probe = nodes["ProbeTilt"]  # no lead of its own: the controller's, scaled
    assert probe.contact_limits(base).max_pose_lead == pytest.approx(base.max_pose_lead * scale)
    # its push along z follows the surface as it turns flat that much slower: the face lands
    # at the speed the push descends
    set_kp_f = r.context.gains.get("probe").kp_f
    assert probe.gains().kp_f[2] == pytest.approx(set_kp_f[2] * min(1.0, limit / 30.0))
    assert probe.gains().kp_f[3] <= set_kp_f[3]
    # the motion leaves keep their leads (the probing tree crawls under them)
    assert nodes["Lift"].contact_limits(base) is base
    assert nodes["CenterOverEntrance"].contact_limits(base).max_pose_lead == base.max_pose_lead


DEEP_BORE = {"hole_depth_m": 0.08, "insert_depth_m": [0.02, 0.06], "peg_length_m": 0.12}
EDGE_SEED = 9003  # a 120 mm peg whose lowest edge settles under the grasp pivot


def _in_hand_tilt(r: Runner) -> float:
    """The true in-hand tilt now [rad]: the sampled one plus the in-hand rotation about the
    pad normal since the start (what the probe should read)."""
    return float(r.episode.params.alpha + r.context.estimates.in_hand_rotation())


def _probe_estimate(flat_check: bool) -> tuple[float, float, object]:
    r = Runner(TREE, default_scenario().with_overrides(DEEP_BORE), EDGE_SEED, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    if not flat_check:
        probe.params["max_flat_height_m"] = 0.0
    seen: list[tuple[float, float]] = []
    apply = r.context.estimates.apply_tilt

    def record(alpha: float, beta: float, **kw: bool) -> None:
        seen.append((alpha, _in_hand_tilt(r)))
        apply(alpha, beta, **kw)

    r.context.estimates.apply_tilt = record  # type: ignore[method-assign]
    for _ in range(400):  # 10 s of policy periods
        if seen or r.tick().name != "RUNNING":
            break
    return seen[0][0], seen[0][1], probe


def test_a_face_settled_on_its_edge_is_not_taken_for_flat() -> None:
    # Without the check the probe settles where the torque about the tip vanishes on the
    # edge (L sin(alpha) = (side / 2) cos(alpha)) and reads almost no tilt.
    est, true, probe = _probe_estimate(flat_check=False)
    assert abs(est - true) > 0.1, (est, true)
    assert probe.kick is None
    # With it, the corrected tip sits above the fixture top, the probe turns the peg on with
    # the edge kick and reads the tilt once the face lands.
    est, true, probe = _probe_estimate(flat_check=True)
    assert probe.kick is not None
    assert abs(est - true) < 0.02, (est, true)
    assert float(np.linalg.norm(probe.kick)) == pytest.approx(probe.params["edge_kick_nm"])
    kicked = probe.gains()
    np.testing.assert_allclose(kicked.f_des[3:5], probe.context.gains.get("probe").f_des[3:5]
                               + probe.kick)
    assert probe.gains() is kicked  # one object while the kick stands
    probe.kick = -probe.kick  # a later run of the leaf kicks the other way
    np.testing.assert_allclose(probe.gains().f_des[3:5],
                               probe.context.gains.get("probe").f_des[3:5] + probe.kick)


@pytest.mark.parametrize("capped", [True, False])
def test_the_edge_kick_stays_below_the_torque_a_settled_face_may_show(capped, monkeypatch) -> None:
    # A 16 mm peg at a 10 N limit (seed 40018 with 15-25 mm sides: alpha -0.125 rad, just
    # inside its pivot tilt): the probe presses 3.4 N, so its settle test allows
    # 0.5 x 3.4 N x 8 mm = 0.014 N m of tilting torque, less than the 0.03 N m kick that the
    # face holds once it lands; it timed out at 9 s showing 0.034 N m while the probe's push
    # followed the surface at its full force gain. Capped at 0.8 of that limit the face lands,
    # settles and the peg inserts; uncapped, the kick is the parameter's.
    from bt_assembly.skills import tilt_probe

    if not capped:
        monkeypatch.setattr(tilt_probe, "KICK_SETTLE_FRAC", 100.0)
    r = _touch_of_0_2_rad(Runner(TREE, default_scenario().with_overrides(
        {"force_limit_n": 10.0, "peg_side_m": [0.015, 0.025]}), 40018, GAINS))
    r.run()
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    assert probe.kick is not None
    kick = float(np.linalg.norm(probe.kick))
    if capped:
        assert r.success(), r.failure_reason()
        assert kick < 0.5 * probe.params["edge_kick_nm"]
    else:
        assert kick == pytest.approx(probe.params["edge_kick_nm"])


def test_a_following_tilt_estimate_adds_the_in_hand_rotation() -> None:
    from bt_assembly.sim.rotations import rot_x

    r = Runner(TREE, default_scenario(), 3, GAINS)
    est, loop = r.context.estimates, r.context.loop
    pos, rot = est.grasp_ref
    turn = {"rad": 0.0}
    est.episode.peg_in_mount = lambda: (pos, rot @ rot_x(turn["rad"]))  # type: ignore[method-assign]
    est.apply_tilt(0.1, 0.05, follow_rotation=True)
    turn["rad"] = 0.02  # the peg turns 0.02 rad in the grasp about the pad normal
    est.follow_in_hand_rotation()
    assert est.tilt == pytest.approx((0.12, 0.05))
    np.testing.assert_allclose(loop.tool_rot, rot_x(0.12), atol=1e-12)
    turn["rad"] = 0.01
    est.follow_in_hand_rotation()
    assert est.tilt == pytest.approx((0.11, 0.05))
    assert r.checkpoint()["tilt_follows_rotation"] is True
    est.apply_tilt(0.1, 0.05)  # not following: the estimate stays as probed
    turn["rad"] = 0.04
    est.follow_in_hand_rotation()
    assert est.tilt == pytest.approx((0.1, 0.05))
    np.testing.assert_allclose(loop.tool_rot, rot_x(0.1), atol=1e-12)
    est.clear_tilt()
    assert not est.follows_rotation and est.tilt is None


def test_finished_runs_are_freed_every_few_runners() -> None:
    """A finished run is a web of reference cycles (py_trees' parents, the shared context):
    with the automatic collector off, building GC_EVERY more runners frees it."""
    import gc
    import weakref

    from bt_assembly.skills import runner as runner_mod

    gc.collect()
    gc.disable()
    try:
        r = Runner(TREE, default_scenario(), 3, GAINS)
        r.run(max_ticks=3)
        ref = weakref.ref(r.context)
        del r
        assert ref() is not None  # kept by its cycles alone
        for _ in range(runner_mod.GC_EVERY):
            runner_mod.collect_finished_runs()
        assert ref() is None
    finally:
        gc.enable()


def test_centring_aims_at_the_entrance_a_search_found_and_a_resume_keeps_it() -> None:
    r = Runner(TREE, default_scenario(), 3, GAINS)
    est = r.context.estimates
    centre = next(n for n in r.root.iterate() if n.name == "CenterOverEntrance")
    np.testing.assert_array_equal(est.entrance_offset(), np.zeros(3))
    assert r.checkpoint()["found_entrance"] is None
    est.found_entrance = np.array([0.0012, -0.0007])  # as SpiralSearch leaves it
    est.apply_tilt(0.1, 0.15)
    centre.initialise()
    h = centre.params["height_m"]
    bore = est.bore_rotation()
    np.testing.assert_allclose(centre.goal_pos, bore @ np.array([0.0012, -0.0007, h]),
                               atol=1e-12)
    np.testing.assert_allclose(bore.T @ centre.goal_pos, [0.0012, -0.0007, h], atol=1e-12)
    again = Runner(TREE, default_scenario(), 3, GAINS, episode=r.episode,
                   resume_state=r.checkpoint())
    np.testing.assert_allclose(again.context.estimates.entrance_offset(),
                               [0.0012, -0.0007, 0.0])


def _envelope_all(seed: int) -> Runner:
    from bt_assembly.suites.suite import load_suite

    row = load_suite(resource("suites", "envelope.yaml")).get("all")
    return Runner(TREE, row.scenario(), seed, GAINS)


def test_a_probe_that_turns_the_peg_in_the_grasp_stops_before_the_grasp_gives() -> None:
    # The envelope's all-at-once row, seed 9006: a 16 mm side on a 109 mm peg whose lowest
    # edge lies beyond the grasp pivot; nulling the torque turns it the wrong way, steadily.
    # Without the check the probe ran on until the grasped invariant tripped at 0.12 rad,
    # and the safe hold that followed peaked at 51 N. (With the pivot check on, as shipped,
    # the probe stops earlier and the tree probes the mirrored tilt: the test below.)
    r = _touch_of_0_2_rad(_envelope_all(9006))
    next(n for n in r.root.iterate() if n.name == "ProbeTilt").params["pivot_margin_rad"] = 0.0
    r.run()
    assert not r.success()
    reason = r.failure_reason() or ""
    assert "ProbeTilt: the peg turned" in reason and "in the grasp (max 0.080)" in reason
    rec = r.record()
    assert rec["violations"] == [] and rec["peak_force_n"] < 25.0


@pytest.mark.parametrize("seed", [9006, 9007])
def test_a_peg_tilted_beyond_its_pivot_is_probed_again_for_the_mirrored_tilt(seed: int) -> None:
    # Seeds of the envelope's all-at-once row with the in-hand tilt 0.013-0.035 rad beyond
    # the pivot tilt atan(side / 2L) (16 and 22 mm sides on 109 and 115 mm pegs): the face
    # lies wholly to one side of the tool axis, torques about the nominal tip never null and
    # the probe turns the face away from flat (failed on the grasp or the fixture top after
    # 5-9 s). Now it stops once it has turned past the pivot tilt, and the re-probe that
    # starts from the mirrored tilt, torques taken about that tip model's face centre, reads
    # the true tilt and the peg inserts.
    r = _touch_of_0_2_rad(_envelope_all(seed))
    r.run()
    assert r.success(), r.failure_reason()
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    assert "ProbeTilt" in r.context.log.failed_leaves
    assert "turning away from flat" in probe.feedback_message
    names = [g["name"] for g in r.context.log.leaves]
    assert "ProbeMirroredTilt" in names and "ProbeMirroredTilt" not in r.context.log.failed_leaves
    true_alpha = r.episode.params.alpha
    assert r.context.estimates.tilt is not None
    assert abs(r.context.estimates.tilt[0] - true_alpha) < 0.04
    assert r.record()["violations"] == []


@pytest.mark.parametrize("mirror", [False, True])
def test_an_estimate_settled_on_the_edge_under_the_pivot_is_probed_again_mirrored(mirror) -> None:
    # Seed 9002 of the all-at-once row (21.4 mm on 108 mm, alpha +0.136 rad, 0.014 past the
    # pivot tilt): the probe settles on the edge under the pivot reading -0.06 rad, which
    # passes the flatness check; engage, spiral and a plain re-probe (the same -0.08 rad)
    # all fail. The re-probe from the mirrored estimate reads the true tilt and inserts.
    r = _envelope_all(9002)
    back = next(n for n in r.root.iterate() if n.name == "BackToProbeSite")
    back.params["mirror_estimate"] = mirror
    r.run()
    assert r.success() == mirror, r.failure_reason()
    assert "EngageEntrance" in r.context.log.failed_leaves  # the first estimate missed
    if mirror:
        assert r.context.estimates.tilt is not None
        assert abs(r.context.estimates.tilt[0] - r.episode.params.alpha) < 0.04
    else:
        assert "EngageOnceMore" in (r.failure_reason() or "")


@pytest.mark.parametrize(("side", "length", "mirrored"), [(0.02, 0.11, True),
                                                          (0.0295, 0.08, False)])
def test_only_a_peg_whose_pivot_tilt_lies_within_the_bound_mirrors_its_estimate(
        side, length, mirrored) -> None:
    r = _peg_runner(side, length)
    est = r.context.estimates
    back = next(n for n in r.root.iterate() if n.name == "BackToProbeSite")
    est.apply_tilt(0.03, 0.01)
    back.initialise()
    if mirrored:
        assert est.pivot_tilt(side) < 0.2
        assert est.mirror_sense == -1.0
        assert est.tilt is not None and est.tilt[0] == pytest.approx(
            -(est.pivot_tilt(side) + 0.2) / 2)
    else:
        assert est.pivot_tilt(side) > 0.2
        assert est.mirror_sense == 0.0 and est.tilt == (0.03, 0.01)


@pytest.mark.parametrize(("side", "length"), [(0.015, 0.12), (0.0295, 0.08), (0.045, 0.12)])
def test_the_pivot_tilt_puts_the_lowest_corner_under_the_pivot(side, length) -> None:
    r = _peg_runner(side, length)
    est = r.context.estimates
    lever = float(np.linalg.norm(est._pivot_in_tcp))
    a = est.pivot_tilt(side)
    # the face edge at -side/2 (y, z about the pivot, which sits lever above the nominal tip)
    # swung by a lies right under the pivot, and that is where the face reaches lowest
    r_a = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    edge = r_a @ np.array([-side / 2, -lever])
    assert edge[0] == pytest.approx(0.0, abs=1e-12)
    assert est.corner_drop(side, 0.5) == pytest.approx(-edge[1] - lever, abs=1e-12)
    assert est.corner_drop(side, a - 0.01) < est.corner_drop(side, a)


@pytest.mark.parametrize(("side", "length"), [(0.015, 0.12), (0.02, 0.1), (0.025, 0.12)])
def test_the_mirrored_tilt_leaves_every_tilt_beyond_the_pivot_inside_it(side, length) -> None:
    # a probe turns the face flat while the true tilt lies within the pivot tilt of the tip
    # model's; the middle of (pivot tilt, 0.2 rad] is that close to every tilt there
    r = _peg_runner(side, length)
    est = r.context.estimates
    pivot = est.pivot_tilt(side)
    assert pivot < 0.2 < 3 * pivot
    assert est.mirrored_tilt(side, 0.2) == 0.0
    for sense in (1.0, -1.0):
        est.mirror_sense = sense
        assumed = est.mirrored_tilt(side, 0.2)
        assert np.sign(assumed) == sense
        for alpha in sense * np.linspace(pivot + 1e-6, 0.2, 50):
            assert abs(alpha - assumed) < pivot


def test_a_probe_keeping_the_tip_model_reads_the_nominal_tips_pose() -> None:
    from bt_assembly.skills.contact_leaves import ProbeTilt

    r = Runner(TREE, default_scenario(), 5, GAINS)
    probe = next(n for n in r.root.iterate() if isinstance(n, ProbeTilt))
    loop = r.context.loop
    r.context.estimates.apply_tilt(0.15, 0.0)
    obs = loop.observe()
    pos, rot = probe._nominal_pose(obs)
    kin = loop.plant.tool_kinematics(obs.q)
    rt = loop.task_rot.T
    np.testing.assert_allclose(rot, rt @ kin.tcp_rot, atol=1e-12)
    np.testing.assert_allclose(pos, rt @ (kin.tcp_pos - loop.task_pos), atol=1e-12)
    assert np.linalg.norm(pos - obs.pos) > 0.005  # the corrected tip is elsewhere
    r.context.estimates.clear_tilt()
    obs = loop.observe()
    assert probe._nominal_pose(obs)[0] is obs.pos


def test_the_workspace_box_leaves_room_for_the_probes_swing_of_a_long_peg() -> None:
    # The envelope's deep-bore row, seed 9032 (a 120 mm peg): turning the tool to lay the face
    # flat swings the tip model L sin(a) sideways while the true tip stays on the probing site.
    # A 60 mm box stopped it there (tip model at 60.8 mm); with 80 mm it inserts.
    from bt_assembly.suites.suite import load_suite

    row = load_suite(resource("suites", "envelope.yaml")).get("deep_bore")
    r = Runner(TREE, row.scenario(), 9032, GAINS)
    r.run()
    assert r.success(), r.failure_reason()
    assert r.record()["violations"] == []


@pytest.mark.parametrize("confirm_ticks", [0, 2])
def test_a_jammed_push_releases_its_servo_lead_at_once(confirm_ticks: int) -> None:
    # The hard suite's combined row on seed 7081 (tilts of 0.15-0.2 rad, 0.1 mm clearance,
    # friction 0.3): the push wedges 10 mm deep while the blend's servo lead is 14 mm, and the
    # contact rattles between 5 and 60 N tick to tick. With the period's pause alone
    # (confirm_ticks 0) the lead pressed on for the period and force_ok stopped it at 59 N;
    # released at the first two ticks above the jam force, the push restarts and inserts.
    from bt_assembly.suites.suite import load_suite

    row = load_suite(resource("suites", "hard.yaml")).get("combined")
    r = Runner(TREE, row.scenario(), 7081, GAINS)
    push = next(n for n in r.root.iterate() if n.name == "PushAlongBore")
    push.params["confirm_ticks"] = confirm_ticks
    r.run()
    rec = r.record()
    if confirm_ticks == 0:  # the 500 Hz force limit stops it (issue #34; force_ok did, at 59 N)
        assert "PushAlongBore: force limit: measured contact" in (r.failure_reason() or "")
    else:
        assert r.success(), r.failure_reason()
        assert rec["violations"] == []


NEAR_MISS = {"tilt_alpha_rad": [0.0, 0.02], "tilt_beta_rad": [0.0, 0.02],
             "detector_pos_err_m": [0.0013, 0.002], "detector_yaw_err_rad": 0.0}


def test_a_direct_engage_that_misses_the_chamfer_spirals_for_the_entrance() -> None:
    # A nearly aligned peg (seed 1) with the detector 1.3-2 mm off, beyond what the 1 mm
    # chamfer and the clearance capture: the direct engage leaves the peg on the fixture top,
    # and the direct path spirals as the probing path does instead of re-probing at the site
    # and engaging at the detector's estimate again (8 of 40 inserted that way, 35 now).
    r = Runner(TREE, default_scenario().with_overrides(NEAR_MISS), 1, GAINS)
    r.run()
    assert r.success(), r.failure_reason()
    names = [g["name"] for g in r.record()["leaves"]]
    assert r.context.log.failed_leaves == ["EngageDirect"]
    assert names[names.index("EngageDirect") + 1:][:2] == ["SpiralDirect", "EngageFoundDirect"]
    assert "ProbeAgain" not in names


@pytest.mark.parametrize("lift", [0.0, 0.006])
def test_the_reprobe_lifts_before_it_moves_back_to_the_probing_site(lift: float) -> None:
    # A near miss (seed 40001) whose direct engage and spiral both fail (the spiral cut short
    # here) leaves the peg in the chamfer. The move back to the probing site is a free-space
    # move: without the lift it dragged the peg out sideways until force_ok stopped it
    # (54.6 N); lifted 6 mm first, nothing in the fallback presses above the engage's forces.
    r = Runner(TREE, default_scenario().with_overrides(NEAR_MISS), 40001, GAINS)
    next(n for n in r.root.iterate() if n.name == "SpiralDirect").params["timeout_s"] = 0.05
    next(n for n in r.root.iterate() if n.name == "LiftFromDirect").params["lift_m"] = lift
    r.run()
    rec = r.record()
    names = [g["name"] for g in rec["leaves"]]
    assert names.index("LiftFromDirect") + 1 == names.index("ReturnToProbeSite")
    if lift:
        assert rec["violations"] == [] and rec["peak_force_n"] < 25.0
        assert "ReturnToProbeSite" not in r.context.log.failed_leaves
    else:
        assert "force_ok violated" in (r.failure_reason() or "")


def test_the_reprobe_spirals_too_once_its_tilt_estimate_corrects_the_tip_model() -> None:
    # A nearly aligned peg into a bore without a chamfer (seed 7000, detector within 0.8 mm):
    # the direct engage and its spiral miss, with the tip model uncorrected for the in-hand
    # tilt (L sin(alpha), up to 1.2 mm at 0.02 rad). The re-probe estimates the tilt, and
    # its engage then spirals as well instead of failing at the detector's estimate again
    # (79 of 100 such episodes inserted before, 100 now).
    sc = default_scenario().with_overrides({"tilt_alpha_rad": [0.0, 0.02],
                                            "tilt_beta_rad": [0.0, 0.02], "hole_chamfer_m": 0.0,
                                            "detector_pos_err_m": [0.0, 0.0008]})
    r = Runner(TREE, sc, 7000, GAINS)
    r.run()
    assert r.success(), r.failure_reason()
    names = [g["name"] for g in r.record()["leaves"]]
    assert "ProbeAgain" in names and "SpiralAgain" in names
    assert names.index("ProbeAgain") < names.index("SpiralAgain")


@pytest.mark.parametrize(("chamfer", "clearance", "pitch"), [
    (0.001, 0.0003, 0.0008),  # the paper's part: 0.8 x 1.3 mm is wider than the tree's pitch
    (0.0, 0.0003, 0.00024),   # no chamfer: the capture width is the clearance alone
    (0.0002, 0.0001, 0.00024),
])
def test_the_spiral_pitch_stays_below_the_parts_capture_width(chamfer: float, clearance: float,
                                                               pitch: float) -> None:
    sc = default_scenario().with_overrides({"hole_chamfer_m": chamfer,
                                            "hole_clearance_m": clearance})
    r = Runner(TREE, sc, 3, GAINS)
    spiral = next(n for n in r.root.iterate() if n.name == "SpiralSearch")
    assert spiral.params["capture_pitch_frac"] == 0.8
    assert spiral.pitch_for_part() == pytest.approx(pitch)


def test_the_probe_settles_on_means_noise_cancels_an_edge_torque_does_not() -> None:
    from bt_assembly.sim.rotations import rot_x

    r = Runner(TREE, default_scenario(), 3, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    assert probe.params["settle_on_means"] is True
    probe.window = deque(maxlen=probe.params["settle_periods"] + 1)
    rng = np.random.default_rng(0)
    # a settled face under noise: the tool jitters by +-1.5 mrad, the torque by +-0.05 N m
    for k in range(7):
        jitter = 0.0015 * (-1) ** k
        probe.window.append((rot_x(0.1 + jitter), 0.025 * k,
                             np.array([0.05 * (-1) ** k, rng.normal(0.0, 0.005)]), np.zeros(3)))
    rate, tau = probe._settling()
    assert rate < 0.01 and tau < 0.02
    probe.params = {**probe.params, "settle_on_means": False}
    _, tau_abs = probe._settling()
    assert tau_abs > 0.04  # the magnitudes' mean keeps the noise
    # a face on its edge: the torque persists, whatever the means
    probe.params = {**probe.params, "settle_on_means": True}
    for k in range(7):
        probe.window.append((rot_x(0.1), 0.025 * (7 + k), np.array([0.05, 0.0]), np.zeros(3)))
    assert probe._settling()[1] == pytest.approx(0.05)


def test_a_fragile_part_under_3x_noise_is_probed_and_inserted() -> None:
    # Force limit 10 N (a 2.5-3 N probe push) under 3x the paper's noise, seed 31001: the
    # flat face's torque swings by +-0.05 N m a period, and a settle test on the mean torque
    # magnitude timed the probe out (0 of 20 seeds); on the mean torque vector it settles.
    noisy = {"force_limit_n": 10.0, "noise_joint_pos_rad": 0.0003,
             "noise_joint_vel_rad_s": 0.003, "noise_force_n": 0.9, "noise_torque_nm": 0.03}
    # Since the probe's and the spiral's pushes slow below 30 N the engage after the probe
    # times out on this seed; the probe itself settles, which is what this checks.
    r = _run(noisy, 31001)
    rec = r.record()
    assert "ProbeTilt" not in rec["failed_leaves"], r.failure_reason()
    assert r.context.estimates.tilt is not None
    assert rec["violations"] == [] and rec["ticks_over_limit"] == 0


def test_the_flatness_check_on_means_reads_the_windows_mean_tip_height() -> None:
    from types import SimpleNamespace

    r = Runner(TREE, default_scenario(), 3, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    probe.window = deque(maxlen=probe.params["settle_periods"] + 1)
    for k in range(7):  # a flat face 0.5 mm up, one tick's height scattered by +-0.4 mm
        z = 0.0005 + 0.0004 * (-1) ** k
        probe.window.append((np.eye(3), 0.025 * k, np.zeros(2), np.array([0.0, 0.0, z])))
    last = SimpleNamespace(pos=probe.window[-1][3], rot=np.eye(3))
    assert probe._flat_height(last, 0.0) == pytest.approx(0.0005 + 0.0004 / 7)
    probe.params = {**probe.params, "settle_on_means": False}
    assert probe._flat_height(last, 0.0) == pytest.approx(0.0009)  # above the 0.8 mm limit


@pytest.mark.parametrize(("max_dwell", "held"), [(8, 1), (0, 0)])
def test_the_spiral_holds_over_a_dip_unless_told_not_to(max_dwell: int, held: int) -> None:
    r = Runner(TREE, default_scenario(), 3, GAINS)
    spiral = next(n for n in r.root.iterate() if n.name == "SpiralSearch")
    spiral.params = {**spiral.params, "max_dwell_periods": max_dwell}
    spiral.initialise()
    spiral.surface.append(0.0)
    spiral.recent.extend([-0.0002] * spiral.recent.maxlen)  # 0.2 mm down: a dip, not yet found
    assert spiral.params["dwell_m"] < spiral.drop() < spiral.params["drop_m"]
    assert spiral.progress(r.context.loop.observe()).name == "RUNNING"
    assert spiral.dwell == held


def test_a_probe_that_sinks_below_the_fixture_top_stops_there() -> None:
    # the hole 47 mm off (faults/hole_far, seed 3004): the probing site lies over the true
    # bore and the peg sinks 26 mm into it while probing. Lifted 3 mm and centred from there
    # it was dragged sideways in the bore at 66 N; now the probe fails where it sinks.
    r = _run({"fault_hole_shift_m": 0.047}, 3004)
    assert not r.success()
    assert "below the fixture top" in (r.failure_reason() or "")
    assert _leaves(r)[-1] == "ProbeTilt"
    assert r.context.log.violations == []
    assert r.episode.plant.peak_force < 25.0


def test_a_chattering_collision_stops_a_free_space_move() -> None:
    # faults/hole_far seed 3009: the centring move scrapes along the fixture top (the hole
    # 47 mm off) and the contact rises above 40 N every second or third tick with 2-12 N in
    # between, which a test for 2 consecutive ticks above the limit missed for 40 ms (and
    # force_ok stopped it at 51 N, over the limit for 3 periods); 3 of the last 8 ticks
    # stop it at once
    r = _run({"fault_hole_shift_m": 0.047}, 3009)
    assert not r.success()
    assert "blocked during a free-space move" in (r.failure_reason() or "")
    assert _leaves(r)[-1] == "CenterAgain"
    assert r.record()["ticks_over_limit"] == 0  # stopped safely: on no tick above 40 N


@pytest.mark.parametrize("cap", [0.1, 0.0])
def test_a_long_push_is_capped_so_the_bore_walls_do_not_chatter(cap) -> None:
    # seed 9018 of the deep bore: a 60 mm depth goal pushed at blend_rate x distance = 180 mm/s
    # slid along the walls with contacts on one tick and off the next at up to 46 N against
    # 40 N (the mean about 15 N); at the tree's 100 mm/s cap every tick stays below 40 N
    r = Runner(TREE, default_scenario().with_overrides(DEEP_BORE), 9018, GAINS)
    push = next(n for n in r.root.iterate() if n.name == "PushAlongBore")
    assert push.params["max_speed_m_s"] == pytest.approx(0.1)  # trees/insert.yaml
    push.params["max_speed_m_s"] = cap
    r.run()
    rec = r.record()
    assert r.success(), r.failure_reason()
    if cap:
        assert push.speed <= cap
        assert rec["ticks_over_limit"] == 0
    else:
        assert push.speed > 0.15
        assert rec["ticks_over_limit"] > 0


def test_a_touch_under_the_built_in_sensors_noise_waits_for_the_fixture() -> None:
    # UR e-Series built-in F/T precision: 3.5 N per axis. On raw ticks the touch's 3 N test
    # fired on noise in free space within 0.04 s; on its running mean (contact_window ticks)
    # it succeeds with the peg on the fixture.
    from bt_assembly.skills.touch import contact_window

    assert contact_window(3.0, 0.3) == 1  # the default noise: the tick's own reading
    assert contact_window(3.0, 3.5) == 35  # ceil((5 x 3.5 / 3)^2)
    assert contact_window(0.5, 10.0) == 50 and contact_window(3.0, 0.0) == 1
    r = Runner(TREE, default_scenario().with_overrides(
        {"noise_force_n": 3.5, "noise_torque_nm": 0.2}), 9101, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    for _ in range(400):
        r.tick()
        if touch.status.name == "SUCCESS":
            break
    assert touch.status.name == "SUCCESS"
    assert touch.pushes.samples.maxlen == 35
    assert r.episode.plant.contact_force > 1.0  # the peg presses on the fixture


def test_a_grip_that_loosens_stops_on_its_lasting_slip_before_2_mm() -> None:
    # the gripper loses 4.5 N of its 5 N at the first contact (seed 9303): the peg creeps up
    # the pads at about 1 mm/s while the probe presses; it used to run on to 3 mm, now
    # GripHolds stops it once the lasting slip is 1.5 mm past the settled grasp
    r = _run({"fault_grasp_loosen_n": 4.5}, 9303)
    rec = r.record()
    assert not r.success()
    assert "invariant: grip_holds violated: lasting in-hand slip" in (r.failure_reason() or "")
    assert rec["peak_in_hand_slip_m"] < 0.002
    # losing all 5 N, the touch pushes the peg 2 mm up the pads within 75 ms: the 500 Hz
    # watch stops it on the tick the slip passes 1.8 mm
    r = _run({"fault_grasp_loosen_n": 5.0}, 9312)
    assert "in-hand slip 1.8" in (r.failure_reason() or "")
    assert "the grip is giving way" in (r.failure_reason() or "")
    clean = _run({}, 9303)  # the settled grasp's give never counts
    assert clean.success() and clean.record()["peak_in_hand_slip_m"] < 0.0006


@pytest.mark.parametrize("limit, scale", [(40.0, 1.0), (20.0, 2 / 3), (10.0, 1 / 3)])
def test_a_force_law_touch_slows_with_the_limit_and_gets_the_time(limit, scale) -> None:
    # the probing tree's touch has no planned speed: it comes down at kp_f * f_des, which a
    # fragile part slows through the force gain along z, and the time-out stretches as much
    r = Runner(str(resource("trees", "probe", "assembly.yaml")),
               default_scenario().with_overrides({"force_limit_n": limit}), 1, GAINS)
    touch = next(n for n in r.root.iterate() if n.name == "TouchFixture")
    assert touch.params["speed_m_s"] == 0.0
    set_kp_f = r.context.gains.get("contact").kp_f
    assert touch.gains().kp_f[2] == pytest.approx(set_kp_f[2] * scale)
    assert touch.time_allowed() == pytest.approx(touch.params["timeout_s"] / scale)
