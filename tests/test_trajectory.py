"""Planned free-space moves (bt_assembly.control.trajectory): pure numpy, no MuJoCo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bt_assembly.control.hybrid import rotation_error
from bt_assembly.control.trajectory import FreeSpaceLimits, LinearMove, _axis_angle

LIM = FreeSpaceLimits(v_max=0.25, w_max=1.5, a_max=2.0, dw_max=10.0)


def _samples(move: LinearMove, dt: float = 1e-4):
    ts = np.arange(0.0, move.duration + 10 * dt, dt)
    return ts, [move.sample(float(t)) for t in ts]


def test_a_long_move_cruises_at_the_speed_limit_and_ends_at_rest_on_the_goal() -> None:
    p1 = np.array([0.0, 0.041, -0.0085])
    move = LinearMove(np.zeros(3), np.eye(3), p1, np.eye(3), LIM)
    # 42 mm: accelerate 62.5 ms to 0.25 m/s (7.8 mm), cruise, decelerate
    d = float(np.linalg.norm(p1))
    assert move.duration == pytest.approx(d / 0.25 + 0.25 / 2.0, rel=1e-9)
    ts, s = _samples(move)
    speeds = np.array([np.linalg.norm(x[2][:3]) for x in s])
    assert speeds.max() == pytest.approx(0.25, rel=1e-6)
    assert speeds.max() <= 0.25 + 1e-12
    pos = np.array([x[0] for x in s])
    acc = np.linalg.norm(np.diff(pos, 2, axis=0), axis=1) / (ts[1] - ts[0]) ** 2
    assert acc.max() <= 2.0 * 1.01  # finite differences of the position: the a_max limit
    np.testing.assert_allclose(s[-1][0], p1, atol=1e-12)
    assert np.linalg.norm(s[-1][2]) == 0.0
    # the twist is the derivative of the position
    v_fd = (pos[2:] - pos[:-2]) / (2 * (ts[1] - ts[0]))
    v_plan = np.array([x[2][:3] for x in s])[1:-1]
    assert np.abs(v_fd - v_plan).max() < 2.0 * (ts[1] - ts[0]) * 1.01


def test_a_short_move_is_triangular_below_the_speed_limit() -> None:
    move = LinearMove(np.zeros(3), np.eye(3), np.array([0.0, 0.0, 0.002]), np.eye(3), LIM)
    t_acc = math.sqrt(0.002 / 2.0)
    assert move.duration == pytest.approx(2 * t_acc)
    peak = max(np.linalg.norm(move.sample(t)[2]) for t in np.linspace(0, move.duration, 401))
    assert peak == pytest.approx(2.0 * t_acc, rel=1e-3) and peak < 0.25


def test_rotation_and_translation_share_one_profile_set_by_the_slower_part() -> None:
    r1 = _axis_angle(np.array([1.0, 0.0, 0.0]), 0.6)  # 0.6 rad at 1.5 rad/s: 0.55 s
    p1 = np.array([0.01, 0.0, 0.0])  # 10 mm at 0.25 m/s: 0.165 s
    move = LinearMove(np.zeros(3), np.eye(3), p1, r1, LIM)
    assert move.duration == pytest.approx(0.6 / 1.5 + 1.5 / 10.0)
    for t in np.linspace(0.0, move.duration, 57):
        pos, rot, tw, _ = move.sample(float(t))
        frac_p = np.linalg.norm(pos) / 0.01
        frac_r = np.linalg.norm(rotation_error(rot, np.eye(3))) / 0.6
        assert frac_p == pytest.approx(frac_r, abs=1e-9)  # on the same path fraction
        assert np.linalg.norm(tw[3:]) <= 1.5 + 1e-9 and np.linalg.norm(tw[:3]) <= 0.25
    np.testing.assert_allclose(move.sample(move.duration)[1], r1, atol=1e-12)


def test_a_zero_move_stays_put() -> None:
    move = LinearMove(np.ones(3), np.eye(3), np.ones(3), np.eye(3), LIM)
    assert move.duration == 0.0
    pos, rot, tw, acc = move.sample(0.3)
    np.testing.assert_array_equal(pos, np.ones(3))
    assert not tw.any() and not acc.any()


def test_feedforward_compensates_the_servo_lag_and_the_laws_damping() -> None:
    move = LinearMove(np.zeros(3), np.eye(3), np.array([0.05, 0.0, 0.0]), np.eye(3), LIM)
    kd = np.full(6, 20.0)
    t = 0.03  # accelerating
    _, _, v, a = move.sample(t)
    np.testing.assert_allclose(move.feedforward(t, kd), v + 0.2 * a + kd * v)
    # a first-order servo lag of tau driven by the reference p + tau v tracks p exactly
    dt, x = 1e-4, 0.0
    for k in range(int(move.duration / dt) + 1):
        p, _, vk, _ = move.sample(k * dt)
        x += dt / 0.2 * (p[0] + 0.2 * vk[0] - x)
        assert abs(x - p[0]) < 2e-5


@pytest.mark.parametrize("speed", [0.0079, 0.008, 0.0082, 0.009, 0.25])
@pytest.mark.parametrize("phase", [0.0, 0.3, 1.0])
def test_a_stepped_feedforward_builds_the_lead_the_speed_needs_exactly(speed, phase) -> None:
    # Held for dt = 2 ms, the twist advances the reference by ff dt; its part beyond the
    # plan's own twist (ff - v, no damping) builds the lead over the plan. A guarded descent
    # at 8 mm/s accelerates (at 2 m/s^2) within 4 ms, about two steps: the lead must be
    # exactly tau v at every step's end, whatever fraction of a step the acceleration fills
    # and wherever the steps fall on the plan (``phase``: the first step's start, in steps).
    lim = FreeSpaceLimits(v_max=speed, w_max=1.5, a_max=2.0, dw_max=10.0)
    move = LinearMove(np.zeros(3), np.eye(3), np.array([0.0, 0.0, -0.03]), np.eye(3), lim)
    dt, zero = 0.002, np.zeros(6)

    def lead_after(steps: int, step_dt: float) -> float:
        lead = 0.0
        for k in range(steps):
            t = (k + phase) * dt
            lead += (move.feedforward(t, zero, step_dt)[2] - move.sample(t)[2][2]) * dt
        return lead

    for k in (1, 2, 3, 5, 40):
        want = 0.2 * (move.sample((k + phase) * dt)[2][2] - move.sample(phase * dt)[2][2])
        assert lead_after(k, dt) == pytest.approx(want, rel=1e-9, abs=1e-12)
    if speed == 0.0079 and phase == 1.0:
        # sampled at each step's start, the acceleration counts whole steps: here one of
        # the two the descent accelerates in, half the lead 7.9 mm/s needs (the measured
        # slow start of the touch before the stepped form)
        want = 0.2 * move.sample(41 * dt)[2][2]
        assert lead_after(40, 0.0) == pytest.approx(want / 2, rel=0.05)


@pytest.mark.parametrize("field", ["v_max", "w_max", "a_max", "dw_max", "max_pose_lead",
                                   "max_rot_lead"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_free_space_limits_reject_non_positive_or_non_finite(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"FreeSpaceLimits.{field}"):
        FreeSpaceLimits(**{field: value})


def test_a_non_finite_pose_is_refused() -> None:
    with pytest.raises(ValueError, match="p1 is not finite"):
        LinearMove(np.zeros(3), np.eye(3), np.array([np.nan, 0, 0]), np.eye(3), LIM)
