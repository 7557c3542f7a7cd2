"""Every guard of issue #34 tested at its trigger (item 7): each test fails when its
threshold moves. The blocked-move guard of a free-space move (``skills/planned_move.py``):
the path criterion (``BLOCKED_M`` on ``BLOCKED_TICKS`` ticks, once the plan is
``BLOCKED_CLEAR_M`` from its start), the force criterion (``blocked_force_threshold`` on
``BLOCKED_FORCE_TICKS`` consecutive ticks or 3 of the last 8) and its declared false-trip
rate measured at the declared noise; the loop's smooth stop and the hold's margins."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bt_assembly.skills import planned_move as pm
from bt_assembly.skills.planned_move import (
    BLOCKED_CLEAR_M,
    BLOCKED_FORCE_TICKS,
    BLOCKED_FORCE_WINDOW,
    BLOCKED_M,
    BLOCKED_MIN_N,
    BLOCKED_NOISE_SIGMAS,
    BLOCKED_TICKS,
    PlannedMove,
    blocked_false_trip_rate,
    blocked_force_threshold,
)


def test_the_declared_thresholds() -> None:
    assert (BLOCKED_M, BLOCKED_TICKS, BLOCKED_CLEAR_M) == (0.006, 2, 0.002)
    assert (BLOCKED_MIN_N, BLOCKED_FORCE_TICKS, BLOCKED_FORCE_WINDOW) == (10.0, 2, (3, 8))
    assert BLOCKED_NOISE_SIGMAS == 5.0
    assert blocked_force_threshold(40.0, 0.3) == 20.0  # half the limit
    assert blocked_force_threshold(15.0, 0.3) == 10.0  # at least BLOCKED_MIN_N
    assert blocked_force_threshold(15.0, 3.5) == pytest.approx(17.5)  # above the noise
    assert blocked_false_trip_rate(17.5, 3.5) < 1e-9


class _Host(PlannedMove):
    """A planned move's guard state on a stand-in context (no simulator)."""

    def __init__(self, limit_n: float = 40.0, noise_n: float = 0.3) -> None:
        super().__init__()
        self.frozen: list[np.ndarray] = []
        loop = SimpleNamespace(freeze_reference=lambda q: self.frozen.append(np.array(q)))
        self.context = SimpleNamespace(force_limit=limit_n, declared_noise_n=lambda: noise_n,
                                       loop=loop)  # type: ignore[assignment]
        self.move = SimpleNamespace(p0=np.zeros(3))  # type: ignore[assignment]

    def test(self, off_m: float, push_n: float = 0.0, along_m: float = 0.01,
             path: bool = True) -> bool:
        planned = np.array([along_m, 0.0, 0.0])
        obs = SimpleNamespace(pos=planned + np.array([0.0, off_m, 0.0]), q=np.zeros(6),
                              wrench=np.array([0.0, 0.0, -push_n, 0.0, 0.0, 0.0]))
        return self._blocked(obs, planned, path=path)


@pytest.mark.parametrize("off_m, ticks_to_block", [
    (BLOCKED_M - 1e-4, None),  # 5.9 mm off the plan: never
    (BLOCKED_M + 1e-4, BLOCKED_TICKS),  # 6.1 mm: on the second tick
])
def test_the_path_criterion_trips_at_6_mm_on_2_ticks(off_m: float, ticks_to_block) -> None:
    h = _Host()
    got = next((k + 1 for k in range(50) if h.test(off_m)), None)
    assert got == ticks_to_block
    if got is not None:
        assert len(h.frozen) == 1 and h.blocked == pytest.approx(off_m)


def test_the_path_criterion_waits_until_the_plan_is_clear_of_its_start() -> None:
    h = _Host()
    assert not any(h.test(0.05, along_m=BLOCKED_CLEAR_M - 1e-4) for _ in range(20))
    assert any(h.test(0.05, along_m=BLOCKED_CLEAR_M + 1e-4) for _ in range(2))
    h = _Host()
    assert not any(h.test(0.05, path=False) for _ in range(20))  # the crawl: force only


@pytest.mark.parametrize("limit_n, noise_n", [(40.0, 0.3), (15.0, 0.3), (15.0, 3.5)])
def test_the_force_criterion_trips_at_its_threshold(limit_n: float, noise_n: float) -> None:
    thr = blocked_force_threshold(limit_n, noise_n)
    h = _Host(limit_n, noise_n)
    assert not any(h.test(0.0, thr - 0.1) for _ in range(50))
    h = _Host(limit_n, noise_n)
    assert [h.test(0.0, thr + 0.1) for _ in range(2)] == [False, True]  # 2 consecutive
    h = _Host(limit_n, noise_n)  # one tick above, then below: an F/T spike
    assert not any(h.test(0.0, f) for f in [thr + 50.0] + [0.0] * 7)
    h = _Host(limit_n, noise_n)  # a chattering contact: above on 3 of the last 8 ticks
    seq = [thr + 1.0, 0.0, 0.0, thr + 1.0, 0.0, 0.0, thr + 1.0]
    assert [h.test(0.0, f) for f in seq] == [False] * 6 + [True]


def test_the_force_criterion_does_not_fire_on_the_built_in_sensors_noise() -> None:
    # issue #34: a 15 N part under the UR's built-in sensor (3.5 N per axis) stopped 19 of 20
    # free-space approaches as blocked. 200k free-space ticks of that noise: no stop, and at a
    # measurable threshold the measured rate stays under the declared one
    rng = np.random.default_rng(34)
    h = _Host(15.0, 3.5)
    noise = rng.normal(0.0, 3.5, (200_000, 3))

    def run(host: _Host) -> int:
        stops = 0
        for f in noise:
            planned = np.array([0.01, 0.0, 0.0])
            obs = SimpleNamespace(pos=planned, q=np.zeros(6), wrench=np.r_[f, 0.0, 0.0, 0.0])
            if host._blocked(obs, planned, path=False):
                stops += 1
                host.press_history = 0
        return stops

    assert run(h) == 0
    old = _Host(15.0, 3.5)  # the old threshold, half the limit and >= 10 N: it fires
    old.context.declared_noise_n = lambda: 0.0
    assert run(old) > 5
    thr = blocked_force_threshold(15.0, 0.0)
    assert run(old) / len(noise) <= blocked_false_trip_rate(thr, 3.5)


def test_the_stop_decelerates_within_its_declared_travel() -> None:
    from bt_assembly.control import loop as lp

    assert (lp.STOP_S, lp.STOP_TRAVEL_M) == (0.08, 0.002)
    fake = SimpleNamespace(dt=0.002)
    obs = SimpleNamespace(q=np.zeros(6), qd=np.full(6, 0.1), twist=np.r_[0.25, 0.0, 0.0,
                                                                         0.0, 0.0, 0.0])
    loop = lp.ControlLoop.__new__(lp.ControlLoop)
    loop.dt, loop.last_obs, loop.q_ref = fake.dt, obs, np.full(6, 0.02)
    loop.plant = SimpleNamespace(command=lambda q: None)
    loop.begin_stop(0.2)
    targets = [loop.stop_target() for _ in range(60)]
    # 0.25 m/s: stops within 2 mm of travel, i.e. 16 ms; the target then rests
    stop_s = 2 * lp.STOP_TRAVEL_M / 0.25
    rest = 0.1 * stop_s / 2
    np.testing.assert_allclose(targets[-1], rest, atol=1e-12)
    assert int(round(stop_s / 0.002)) == 8
    np.testing.assert_allclose(targets[7], rest, atol=1e-12)
    assert not np.allclose(targets[6], rest)
    # the target starts at the reference (no jump) and falls to the rest point smoothly
    assert abs(targets[0][0] - 0.02) < 0.004
    loop.begin_stop(0.2, in_contact=False)  # free space: the measured joints at once
    np.testing.assert_allclose(loop.q_ref, obs.q)


def test_the_guards_threshold_helpers_are_what_the_guard_uses(monkeypatch) -> None:
    # moving a threshold constant moves the guard (the constants are read, not copied)
    h = _Host(40.0, 0.3)
    monkeypatch.setattr(pm, "BLOCKED_M", 0.06)
    assert not any(h.test(0.0061) for _ in range(10))
    monkeypatch.setattr(pm, "BLOCKED_M", 0.006)
    assert any(h.test(0.0061) for _ in range(2))


def test_the_lasting_slip_ignores_the_grasps_elastic_give_and_trips_at_1_mm() -> None:
    from bt_assembly.skills.estimates import SLIP_HOLD_S, SlipEstimate

    est = SlipEstimate()
    t = 0.0
    # the first move's inertia: 1.3 mm of give for 75 ms (two policy periods), then back
    for s in [0.0002, 0.0013, 0.0013, 0.0013, 0.0002, 0.0002, 0.0002, 0.0002, 0.0002, 0.0002]:
        est.update(t, s)
        t += 0.025
    assert est.settled == pytest.approx(0.0002)
    assert est.growth == pytest.approx(0.0)
    # a slip that lasts: it counts once it has held for SLIP_HOLD_S
    grown = []
    for _ in range(12):
        est.update(t, 0.0002 + 0.00101)
        grown.append(est.growth)
        t += 0.025
    held = round(SLIP_HOLD_S / 0.025)
    assert all(g < 0.00101 - 1e-9 for g in grown[:held])
    assert grown[held] == pytest.approx(0.00101)


@pytest.mark.parametrize("slip_mm, ok", [(0.99, True), (1.01, False)])
def test_grip_holds_trips_at_its_threshold(slip_mm: float, ok: bool) -> None:
    from bt_assembly.skills.conditions import GripHolds
    from bt_assembly.skills.estimates import SlipEstimate

    est = SlipEstimate()
    for k in range(6):
        est.update(0.025 * k, 0.0)
    for k in range(6, 12):
        est.update(0.025 * k, slip_mm * 1e-3)
    node = GripHolds("grip_holds", max_slip_m=0.001)
    node.context = SimpleNamespace(estimates=SimpleNamespace(slip=est))  # type: ignore[assignment]
    holds, text = node.evaluate()
    assert holds is ok
    assert f"{slip_mm:.2f} mm" in text and ("loosening" in text) is not ok


def test_the_500_hz_slip_watch_trips_at_grip_holds_fast_threshold() -> None:
    from bt_assembly.skills.conditions import GripHolds
    from bt_assembly.skills.estimates import SlipEstimate

    est = SlipEstimate()
    node = GripHolds("grip_holds", max_slip_m=0.0015, max_fast_slip_m=0.0018)
    node.context = SimpleNamespace(estimates=SimpleNamespace(slip=est))  # type: ignore[assignment]
    assert not est.check_fast(0.1, 0.005)  # not watched before the invariant's first check
    assert node.evaluate()[0] and est.fast_m == pytest.approx(0.0018)
    assert not est.check_fast(0.2, 0.00179)
    assert est.check_fast(0.202, 0.00181) and est.fast_trip == (0.202, 0.00181)
    holds, text = node.evaluate()
    assert not holds and "1.81 mm at t = 0.202 s (max 1.80)" in text
