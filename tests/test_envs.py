"""Gymnasium environments over the skill trees, the residual action, the policy runtime."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import bt_assembly.learn.envs  # noqa: F401  (registers the ids)
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.errors import PolicyError
from bt_assembly.learn.residual import apply_action
from bt_assembly.learn.runtime import policies_from_file

NOMINAL = HybridGains(kp_x=[25, 25, 25, 20, 20, 20], kp_f=[0.002, 0.002, 0, 0.2, 0.2, 0],
                      sigma=[1, 1, 0, 1, 1, 0], f_des=[0, 0, -5, 0, 0, 0])


def test_zero_action_is_the_nominal_controller() -> None:
    twist, g = apply_action(np.zeros(24), NOMINAL)  # type: ignore[misc]
    assert np.all(twist == 0)
    np.testing.assert_allclose(g.kp_x, NOMINAL.kp_x)
    np.testing.assert_allclose(g.kp_f, NOMINAL.kp_f)
    np.testing.assert_allclose(g.sigma, NOMINAL.sigma)
    np.testing.assert_allclose(g.f_des, NOMINAL.f_des)


def test_relative_action_ranges() -> None:
    a = np.ones(24)
    twist, g = apply_action(a, NOMINAL)  # type: ignore[misc]
    np.testing.assert_allclose(twist, [0.001] * 3 + [0.01] * 3)
    np.testing.assert_allclose(g.kp_x, np.sqrt(2) * NOMINAL.kp_x)
    np.testing.assert_allclose(g.kp_f, np.sqrt(2) * NOMINAL.kp_f)
    np.testing.assert_allclose(g.sigma, [1, 1, 0.3, 1, 1, 0.3])
    _, g2 = apply_action(-a, NOMINAL)  # type: ignore[misc]
    np.testing.assert_allclose(g2.kp_x, NOMINAL.kp_x / np.sqrt(2))
    np.testing.assert_allclose(g2.sigma, [0.7, 0.7, 0, 0.7, 0.7, 0])
    # out-of-range actions saturate; non-finite ones fall back (None)
    t3, _ = apply_action(5 * a, NOMINAL)  # type: ignore[misc]
    np.testing.assert_allclose(t3, twist)
    bad = np.zeros(24)
    bad[3] = np.nan
    assert apply_action(bad, NOMINAL) is None
    with pytest.raises(ValueError, match="24 values"):
        apply_action(np.zeros(5), NOMINAL)


def test_missing_policy_file_is_a_clear_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(PolicyError, match="not found"):
        policies_from_file(tmp_path / "nope.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(PolicyError, match="bad.npz"):
        policies_from_file(bad)


@pytest.mark.slow
def test_check_env_and_seeded_determinism() -> None:
    env = gym.make("bt_assembly/Insert-v0",
                   overrides={"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0})
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (72,)
    assert env.action_space.shape == (24,)
    traces = []
    for _ in range(2):
        obs, _ = env.reset(seed=4)
        seq = [obs]
        for _ in range(5):
            obs, r, term, trunc, info = env.step(np.full(24, 0.1, np.float32))
            seq.append(obs)
            assert np.isfinite(r)
        traces.append(np.stack(seq))
    np.testing.assert_array_equal(traces[0], traces[1])
    env.close()


def test_assembly_env_nominal_episode_succeeds_with_sparse_rewards() -> None:
    env = gym.make("bt_assembly/Assembly-v0",
                   overrides={"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0,
                              "start_offset_m": 0.0, "detector_pos_err_m": 0.0})
    obs, _ = env.reset(seed=2)
    total, big, done, info = 0.0, [], False, {}
    while not done:
        obs, r, term, trunc, info = env.step(np.zeros(24, np.float32))
        total += r
        if r > 40:
            big.append(r)
        done = term or trunc
    assert term and info["is_success"] is True
    # the align bonus (50) and the insert bonus (500) each arrive once
    assert len(big) == 2 and 40 < big[0] < 60 and big[1] > 450
    env.close()


def test_peak_force_price_pays_once_for_the_episode_peak() -> None:
    # Same seed, zero action: the priced episode's return is the paper's minus weight per N
    # of its true peak force above the free force (the peak when the first decision was
    # asked for counts as already paid)
    kw = {"overrides": {"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
                        "detector_pos_err_m": 0.0}}
    returns, peaks = [], []
    for price in ({}, {"peak_force_weight": 4.0, "peak_force_free_n": 1.0}):
        env = gym.make("bt_assembly/Assembly-v0", **kw, **price)
        env.reset(seed=2)
        first = env.unwrapped.runner.episode.plant.peak_force
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(np.zeros(24, np.float32))
            total += r
            done = term or trunc
        returns.append(total)
        peaks.append((first, env.unwrapped.runner.episode.plant.peak_force))
        env.close()
    assert peaks[0] == peaks[1]  # the price changes the reward, not the episode
    first, peak = peaks[1]
    assert peak > 1.0
    assert returns[1] - returns[0] == pytest.approx(-4.0 * (peak - max(first, 1.0)), abs=1e-9)


@pytest.mark.parametrize("field, value", [("peak_force_weight", -1.0),
                                          ("peak_force_free_n", float("nan")),
                                          ("peak_force_weight", "high")])
def test_peak_force_price_rejects_bad_values(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"SkillEnv {field} .* is not a finite number >= 0"):
        bt_assembly.learn.envs.SkillEnv(**{field: value})  # type: ignore[arg-type]
