import itertools
import math

import numpy as np
import pytest

from bt_assembly.learn.rewards import (
    DENSE_WEIGHTS,
    dense_reward,
    is_collision,
    peak_force_penalty,
    reward,
    sparse_reward,
)


@pytest.mark.parametrize("inserted, aligned, collision",
                         list(itertools.product([False, True], repeat=3)))
def test_sparse_reward_is_the_papers(inserted, aligned, collision):
    want = 500.0 * inserted + 50.0 * aligned - 80.0 * collision
    assert sparse_reward(inserted, aligned, collision) == want


def test_dense_reward_weights_the_three_norms():
    assert DENSE_WEIGHTS == (-5.0, -0.001, -0.005)
    x_err = np.array([0.03, 0.04, 0.0, 0.0, 0.0, 0.0])     # norm 0.05
    xdot = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0])       # norm 2
    f_err = np.array([0.0, 0.0, 12.0, 0.0, 0.0, 5.0])     # norm 13
    want = -5 * 0.05 - 0.001 * 2 - 0.005 * 13
    assert dense_reward(x_err, xdot, f_err) == pytest.approx(want, abs=1e-15)
    assert dense_reward(x_err, xdot, f_err, w=(1.0, 0.0, 0.0)) == pytest.approx(0.05)
    assert dense_reward(np.zeros(6), np.zeros(6), np.zeros(6)) == 0.0


def test_reward_is_sparse_plus_dense():
    rng = np.random.default_rng(11)
    for flags in itertools.product([False, True], repeat=3):
        x, v, f = rng.normal(size=(3, 6))
        assert reward(*flags, x, v, f) == pytest.approx(
            sparse_reward(*flags) + dense_reward(x, v, f), abs=1e-12)


def test_dense_reward_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r"f_err must have shape \(6,\)"):
        dense_reward(np.zeros(6), np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match="3 weights"):
        dense_reward(np.zeros(6), np.zeros(6), np.zeros(6), w=(1.0, 2.0))


def test_is_collision():
    assert is_collision(True, 0.0, 40.0)
    assert not is_collision(False, 39.9, 40.0)
    assert not is_collision(False, 40.0, 40.0)
    assert is_collision(False, 40.1, 40.0)
    assert is_collision(False, math.nan, 40.0)
    assert is_collision(False, math.inf, 40.0)
    with pytest.raises(ValueError, match="force_limit"):
        is_collision(False, 1.0, 0.0)


def test_peak_force_penalty_charges_the_rise_above_the_free_force():
    # below the free force nothing is charged, above it weight per N of the rise
    assert peak_force_penalty(2.0, 5.0, free_n=6.0, weight=10.0) == 0.0
    assert peak_force_penalty(5.0, 9.0, free_n=6.0, weight=10.0) == pytest.approx(-30.0)
    assert peak_force_penalty(9.0, 9.5, free_n=6.0, weight=10.0) == pytest.approx(-5.0)
    assert peak_force_penalty(9.5, 9.5, free_n=6.0, weight=10.0) == 0.0
    assert peak_force_penalty(1.0, 30.0, free_n=6.0, weight=0.0) == 0.0
    # a non-finite peak (a failed simulation) is left to the collision penalty
    assert peak_force_penalty(5.0, math.nan, free_n=6.0, weight=10.0) == 0.0
    assert peak_force_penalty(5.0, math.inf, free_n=6.0, weight=10.0) == 0.0


def test_peak_force_penalty_telescopes_to_one_charge_per_episode():
    rng = np.random.default_rng(3)
    peaks = np.maximum.accumulate(rng.uniform(0.0, 20.0, size=50))
    total = sum(peak_force_penalty(a, b, 6.0, 2.5)
                for a, b in zip(peaks[:-1], peaks[1:], strict=True))
    assert total == pytest.approx(-2.5 * (max(peaks[-1], 6.0) - max(peaks[0], 6.0)))


@pytest.mark.parametrize("field, value", [("weight", -1.0), ("weight", math.nan),
                                          ("free_n", -0.1), ("free_n", math.inf)])
def test_peak_force_penalty_rejects_bad_parameters(field, value):
    kwargs = {"free_n": 6.0, "weight": 1.0, field: value}
    with pytest.raises(ValueError, match=field):
        peak_force_penalty(1.0, 2.0, **kwargs)
