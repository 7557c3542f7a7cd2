"""The 500 Hz force limit (issue #34): the filtered estimate, its declared false-trip rate
measured at the declared noise, the trip on the tick of the crossing in both backends, the
back-off and the leaf's failure, and the honest accounting of the true contact force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import NO_NOISE, OVER_FIXTURE_TOP, ZERO_TILT

from bt_assembly.control import force_limit as fl
from bt_assembly.control.force_limit import (
    FALSE_TRIP_RATE,
    MEDIAN_TICKS,
    TRIP_MARGIN,
    ForceEstimate,
    ForceLimitGuard,
    choose_alpha,
    false_trip_rate,
    filtered_noise_std,
    norm_exceed_probability,
)

UR_NOISE_N = 3.5  # the UR e-Series built-in sensor's force precision (issue #34)


def test_the_trip_threshold_is_the_declared_share_of_the_limit() -> None:
    assert TRIP_MARGIN == 0.8
    g = ForceLimitGuard(40.0, 0.3)
    assert g.threshold_n == pytest.approx(32.0) and g.alpha == 1.0
    # no averaging at low noise: a constant force trips once the running median holds it
    below, above = np.array([0.0, 0.0, -31.9]), np.array([0.0, 0.0, -32.1])
    assert not any(g.check(below) for _ in range(50))
    g = ForceLimitGuard(40.0, 0.3)
    trips = [g.check(above) for _ in range(MEDIAN_TICKS)]
    assert trips == [False, False, True, False, False]  # the median of 3 of 5 samples
    assert g.trips == 1 and g.tripped
    assert "32.1 N above 32.0 N (80% of the 40 N limit)" in g.reason()


def test_an_isolated_spike_never_trips_but_two_in_five_ticks_do_not_either() -> None:
    g = ForceLimitGuard(40.0, 0.3)
    quiet, spike = np.zeros(3), np.array([300.0, -300.0, 300.0])
    seq = [quiet] * 10 + [spike] + [quiet] * 3 + [spike] + [quiet] * 10
    assert not any(g.check(f) for f in seq)
    g = ForceLimitGuard(40.0, 0.3)
    seq = [quiet] * 10 + [spike, quiet, spike, quiet, spike]  # 3 of the last 5: a force
    assert any(g.check(f) for f in seq)


def test_the_chi_tail_is_the_norm_of_three_normals() -> None:
    rng = np.random.default_rng(11)
    x = np.linalg.norm(rng.standard_normal((400_000, 3)), axis=1)
    for t in (1.0, 2.5, 3.5):
        assert np.mean(x > t) == pytest.approx(norm_exceed_probability(t, 1.0), rel=0.03)
    assert norm_exceed_probability(1.0, 0.0) == 0.0


@pytest.mark.parametrize("alpha", [1.0, 0.6, 0.3, 0.1, 0.03])
def test_the_estimates_noise_stays_under_its_declared_bound(alpha: float) -> None:
    rng = np.random.default_rng(12)
    e = ForceEstimate(alpha)
    s = UR_NOISE_N
    out = np.array([e.update(f) and e.force[0] for f in rng.normal(0.0, s, (60_000, 3))])
    measured = float(np.std(out[2000:]))
    bound = filtered_noise_std(s, alpha)
    assert measured <= bound
    assert measured >= 0.4 * bound  # the bound is not vacuous


def test_the_declared_false_trip_rate_holds_where_it_can_be_measured() -> None:
    # a threshold where the declared rate is about 1e-3 per tick: the measured rate of the
    # guard on pure noise (re-armed after every trip) stays at or under it
    s, alpha = UR_NOISE_N, 0.3
    thr = 3.6 * filtered_noise_std(s, alpha) / fl.MEDIAN_EMA_NOISE_FACTOR * 1.25
    declared = false_trip_rate(thr, s, alpha)
    assert 1e-4 < declared < 1e-2
    e = ForceEstimate(alpha)
    rng = np.random.default_rng(13)
    n = 200_000
    above = sum(e.update(f) > thr for f in rng.normal(0.0, s, (n, 3)))
    assert above / n <= declared


@pytest.mark.parametrize("limit_n", [8.0, 15.0, 40.0])
def test_noise_at_the_built_in_sensors_level_never_trips(limit_n: float) -> None:
    # the declared noise of the UR's built-in sensor, no force: 100k ticks (200 s) without a
    # trip, at the declared rate <= 1e-9 per tick
    g = ForceLimitGuard(limit_n, UR_NOISE_N)
    assert g.rate <= FALSE_TRIP_RATE
    rng = np.random.default_rng(int(limit_n))
    assert not any(g.check(f) for f in rng.normal(0.0, UR_NOISE_N, (100_000, 3)))
    assert g.estimate.norm < g.threshold_n


def test_alpha_is_the_least_lag_that_meets_the_rate() -> None:
    assert choose_alpha(32.0, 0.3) == 1.0
    a = choose_alpha(12.0, UR_NOISE_N)
    assert 0.2 < a < 0.4
    assert false_trip_rate(12.0, UR_NOISE_N, a) <= FALSE_TRIP_RATE
    assert false_trip_rate(12.0, UR_NOISE_N, a * 1.05) > FALSE_TRIP_RATE
    assert choose_alpha(0.5, 10.0) == fl.MIN_ALPHA  # cannot be met: the heaviest filter


@pytest.mark.parametrize("kwargs, msg", [
    ({"limit_n": 0.0, "noise_n": 0.3}, "limit_n must be > 0"),
    ({"limit_n": 40.0, "noise_n": -1.0}, "noise_n must be >= 0"),
    ({"limit_n": 40.0, "noise_n": 0.3, "margin": 1.5}, "margin must be in"),
])
def test_bad_guard_arguments_are_one_line_errors(kwargs: dict, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        ForceLimitGuard(**kwargs)
    with pytest.raises(ValueError, match="alpha must be in"):
        ForceEstimate(0.0)


def _press(backend: str, limit_n: float = 10.0, ticks: int = 600):
    """Presses the peg down on the fixture's flat top under motion control (a goal 10 mm
    below it) with a force guard at ``limit_n``; returns what the trip left."""
    from bt_assembly.control.hybrid import CommandLimits, HybridGains
    from bt_assembly.control.loop import ControlLoop
    from bt_assembly.sim.episode import setup_episode
    from bt_assembly.sim.scenario import default_scenario

    sc = default_scenario().with_overrides({**ZERO_TILT, **OVER_FIXTURE_TOP,
                                            "force_limit_n": limit_n})
    ep = setup_episode(sc, np.random.default_rng(4))
    loop = ControlLoop(ep.plant, CommandLimits(), backend=backend)
    loop.set_task_frame(ep.detected_pos, ep.detected_rot)
    loop.reset()
    ep.plant.reset_peak()
    loop.force_guard = ForceLimitGuard(limit_n, 0.3)
    gains = HybridGains(kp_x=20.0, kp_f=0.0, sigma=0.0)
    obs = loop.observe()
    goal, rot = obs.pos - np.array([0.0, 0.0, 0.01]), obs.rot.copy()
    for _ in range(ticks):
        before = loop.q_ref.copy()
        obs = loop.tick(goal, rot, gains)
        if loop.force_guard.tripped:
            loop.q_before_trip = before
            return loop, obs, ep
    raise AssertionError("the press never tripped the guard")


def test_a_crossing_freezes_the_reference_on_its_tick_in_both_backends() -> None:
    out = {}
    for backend in ("numba", "numpy"):
        loop, obs, ep = _press(backend)
        # the reference (and the servos' target) did not advance on the crossing tick: it is
        # the reference before that tick's command
        np.testing.assert_array_equal(loop.q_ref, loop.q_before_trip)
        np.testing.assert_array_equal(ep.plant.cell.data.ctrl[:6], loop.q_before_trip)
        assert not loop.f_int.any() and not loop.last_u.any()
        assert np.linalg.norm(loop.force_guard.trip_force) > 8.0
        out[backend] = (loop.ticks, loop.force_guard.trip_time, obs.q.copy())
    assert out["numba"][:2] == out["numpy"][:2]
    np.testing.assert_allclose(out["numba"][2], out["numpy"][2], atol=1e-9)


def test_a_trip_fails_the_running_leaf_after_backing_off_along_the_normal() -> None:
    # a measured force the tool does not feel (a sensor glitch of -45 N along z for 20 ms
    # from 1.9 s, while PushAlongBore pushes the peg down the bore):
    # the loop freezes, backs off 1 mm up (away from the force the tool seems to apply) and
    # the running leaf fails with the guard's one-line reason
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills import context as sc_ctx
    from bt_assembly.skills.runner import Runner

    sc = default_scenario().with_overrides({**ZERO_TILT, **NO_NOISE})
    r = Runner("trees/assembly.yaml", sc, 5, str(resource("controllers", "nominal.yaml")))
    ep = r.episode
    assert ep is not None
    plant = ep.plant

    def glitch(w: np.ndarray) -> np.ndarray:
        if 1.9 <= plant.time < 1.92:
            w = w.copy()
            ft_rot = ep.cell.data.site_xmat[ep.cell.ft_site].reshape(3, 3)
            w[:3] += ft_rot.T @ np.array([0.0, 0.0, -45.0])
        return w

    ep.sensors.set_glitch(wrench=glitch)
    seen: list[tuple[np.ndarray, np.ndarray]] = []  # (goal, tip) of the back-off's ticks
    tick = r.loop.tick

    def spy(goal, rot, gains, residual=None):
        obs = tick(goal, rot, gains, residual)
        if guard is not None and not guard.armed:
            seen.append((np.array(goal), obs.pos.copy()))
        return obs

    guard = r.loop.force_guard
    r.loop.tick = spy  # type: ignore[method-assign]
    for _ in range(100):
        r.tick()
        if r.context.log.failed_leaves:
            break
    guard = r.loop.force_guard
    assert guard is not None and guard.trips == 1 and not guard.tripped and guard.armed
    assert 1.9 <= guard.trip_time < 1.92
    failed = r.context.log.failed_leaves[-1]
    assert failed == "PushAlongBore"
    leaf = next(n for n in r.root.iterate() if n.name == failed)
    assert leaf.feedback_message.startswith("force limit: measured contact force")
    assert "\n" not in leaf.feedback_message
    assert len(seen) == sc_ctx.BACKOFF_TICKS
    goal = seen[0][0]
    away = -guard.trip_force / np.linalg.norm(guard.trip_force)
    assert away[2] > 0.99  # the glitch reads as a push down: the back-off goes up
    start = goal - sc_ctx.BACKOFF_M * away  # the tip at the trip
    assert np.linalg.norm(goal - start) == pytest.approx(sc_ctx.BACKOFF_M)
    lowest = min(p[2] for _, p in seen)
    assert seen[-1][1][2] > lowest + 2e-4  # the arm's momentum spent, the tip moves up
    assert r.record()["force_trips"] == 1


def test_the_record_counts_the_true_contact_force_on_every_tick() -> None:
    from bt_assembly.sim.contact_force import peg_fixture_force

    loop, obs, ep = _press("numba", limit_n=10.0)
    plant = ep.plant
    d, cell = ep.cell.data, ep.cell
    import mujoco

    total = np.zeros(3)
    for i in range(d.ncon):
        c = d.contact[i]
        if {int(c.geom1), int(c.geom2)} & {cell.peg_geom} and (
                c.geom1 in cell.hole_geoms or c.geom2 in cell.hole_geoms) and c.efc_address >= 0:
            f6 = np.zeros(6)
            mujoco.mj_contactForce(cell.model, d, i, f6)
            w = c.frame.reshape(3, 3).T @ f6[:3]
            total += -w if c.geom1 == cell.peg_geom else w
    assert plant.contact_force == pytest.approx(float(np.linalg.norm(total)), abs=1e-9)
    assert total[2] > 0  # the fixture pushes the peg up
    mask = np.zeros(cell.model.ngeom, dtype=np.bool_)
    assert peg_fixture_force(d.contact.geom1, d.contact.geom2, d.contact.efc_address,
                             d.contact.dim, d.contact.frame, d.efc_force, cell.peg_geom,
                             mask) == 0.0  # no fixture geom: no force
    # the peak, its tick and the ticks above the part's limit (10 N): the impact
    assert plant.peak_contact_force > 10.0 and plant.steps_over_limit >= 1
    assert 0 < plant.peak_contact_step <= plant.steps
    assert math.isclose(plant.peak_contact_t, plant.peak_contact_step * 0.002, abs_tol=1e-9)


INVARIANT_KINDS = ["PegGrasped", "ForceBelowLimit", "InWorkspace", "WithinTimeBudget",
                   "SimHealthy"]  # every kind the shipped skills hold as invariants


@pytest.mark.parametrize("kind", INVARIANT_KINDS)
@pytest.mark.parametrize("t_stop", [0.8, 1.3, 1.9])
def test_a_safe_hold_adds_no_force(kind: str, t_stop: float, monkeypatch) -> None:
    # the invariant of ``kind`` fails at ``t_stop`` (the peg on the fixture while the probe
    # turns it, and pushed down the bore): the halted leaf and the safe hold stop the arm;
    # the true contact force stays within HOLD_MARGIN_N of its value at the stop (a jump of
    # the reference to the measured joints had it at 30 N from 3.5 N at 1.0 s)
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills import conditions
    from bt_assembly.skills.context import HOLD_MARGIN_N
    from bt_assembly.skills.runner import Runner

    r = Runner("trees/assembly.yaml", default_scenario(), 5,
               str(resource("controllers", "nominal.yaml")))
    ep = r.episode
    assert ep is not None
    plant = ep.plant
    while r.context.sim_time < t_stop:
        assert r.tick().name == "RUNNING"
    start = plant.contact_force
    assert start > 2.0  # in contact
    seen: list[float] = []
    step = plant.step

    def spy() -> None:
        step()
        seen.append(plant.contact_force)

    monkeypatch.setattr(plant, "step", spy)
    monkeypatch.setattr(getattr(conditions, kind), "evaluate",
                        lambda self: (False, "forced by the test"))
    r.tick()
    assert r.context.log.violations[-1].message.endswith("forced by the test")
    assert r.record()["leaves"][-1]["name"] == "safe hold"
    assert len(seen) >= 12
    assert max(seen) <= start + HOLD_MARGIN_N, (start, max(seen))
