"""The residual action modes' authority (bt_assembly/learn/residual.py): the wide mode's
documented ranges, its zero action as the nominal command bit for bit (per gain set and over a
whole episode), and the mode recorded in an artefact and checked where it is read."""

from __future__ import annotations

import numpy as np
import pytest

from bt_assembly.control.gains import load_gains
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.learn.residual import (
    ACTION_MODES,
    AUTHORITIES,
    ResidualPolicy,
    apply_action,
    check_action_mode,
    make_policy,
)
from bt_assembly.paths import resource

NOMINAL = HybridGains(kp_x=[25, 25, 25, 100, 100, 100],
                      kp_f=[0.002, 0.002, 0.002, 8.0, 8.0, 0.0],
                      sigma=[1, 1, 0.5, 1, 0, 0], f_des=[0, 0, -8, 0, 0, 0])


def _gain_sets() -> dict[str, HybridGains]:
    return dict(load_gains(str(resource("controllers", "nominal.yaml"))).gains)


def test_modes_are_declared_once() -> None:
    assert ACTION_MODES == ("relative", "relative_wide", "absolute")
    assert set(AUTHORITIES) == {"relative", "relative_wide"}
    for mode in ACTION_MODES:
        assert check_action_mode(mode) == mode
    with pytest.raises(ValueError) as exc:
        check_action_mode("relative_wid", "here.yaml: action_mode")
    msg = str(exc.value)
    assert "here.yaml: action_mode" in msg and "relative_wide" in msg and "\n" not in msg
    with pytest.raises(ValueError, match="action mode"):
        make_policy(lambda o: np.zeros(24), "wide")


def test_wide_zero_action_is_every_nominal_gain_set_bit_for_bit() -> None:
    sets = _gain_sets()
    assert {"contact", "probe", "engage", "search", "insert"} <= set(sets)
    for name, g in sets.items():
        twist, out = apply_action(np.zeros(24), g, "relative_wide")  # type: ignore[misc]
        assert twist.tobytes() == np.zeros(6).tobytes(), name
        for field in ("kp_x", "kp_f", "sigma", "f_des"):
            assert getattr(out, field).tobytes() == getattr(g, field).tobytes(), (name, field)
    # the legacy mode's Kp^F clip at 1 is kept for its artefacts: it caps the probe's 8.0
    _, probe = apply_action(np.zeros(24), sets["probe"], "relative")  # type: ignore[misc]
    assert probe.kp_f[3] == 1.0 and sets["probe"].kp_f[3] == 8.0


def test_wide_ranges_are_the_documented_ones() -> None:
    auth = AUTHORITIES["relative_wide"]
    assert (auth.twist_lin, auth.twist_rot, auth.gain_octaves, auth.sigma_span) == (
        0.01, 0.05, 2.0, 1.0)
    one = np.ones(24)
    twist, up = apply_action(one, NOMINAL, "relative_wide")  # type: ignore[misc]
    np.testing.assert_allclose(twist, [0.01] * 3 + [0.05] * 3)
    np.testing.assert_allclose(up.kp_x, 4 * NOMINAL.kp_x)
    # x4, clipped only at the gain bound every set obeys (10): 8.0 -> 10
    np.testing.assert_allclose(up.kp_f, [0.008, 0.008, 0.008, 10.0, 10.0, 0.0])
    np.testing.assert_array_equal(up.sigma, np.ones(6))
    twist, down = apply_action(-one, NOMINAL, "relative_wide")  # type: ignore[misc]
    np.testing.assert_allclose(twist, [-0.01] * 3 + [-0.05] * 3)
    np.testing.assert_allclose(down.kp_x, NOMINAL.kp_x / 4)
    np.testing.assert_allclose(down.kp_f, NOMINAL.kp_f / 4)
    np.testing.assert_array_equal(down.sigma, np.zeros(6))
    # Sigma reaches all of [0, 1] from any nominal: 0.5 - 0.5 = 0, 0 + 0.7 = 0.7
    a = np.zeros(24)
    a[18:24] = [0.0, 0.0, -0.5, 0.0, 0.7, 0.25]
    _, mid = apply_action(a, NOMINAL, "relative_wide")  # type: ignore[misc]
    np.testing.assert_allclose(mid.sigma, [1, 1, 0, 1, 0.7, 0.25])
    # saturation, the force set-point untouched, the non-finite fallback
    t5, g5 = apply_action(5 * one, NOMINAL, "relative_wide")  # type: ignore[misc]
    np.testing.assert_array_equal(t5, apply_action(one, NOMINAL, "relative_wide")[0])  # type: ignore[index]
    np.testing.assert_array_equal(g5.f_des, NOMINAL.f_des)
    bad = np.zeros(24)
    bad[7] = np.inf
    assert apply_action(bad, NOMINAL, "relative_wide") is None
    # ten times the legacy mode's twist, four octaves of gain against one
    t_rel, g_rel = apply_action(one, NOMINAL, "relative")  # type: ignore[misc]
    np.testing.assert_allclose(t_rel * np.array([10] * 3 + [5] * 3), twist * -1)
    np.testing.assert_allclose(g_rel.kp_x, np.sqrt(2) * NOMINAL.kp_x)


def test_env_and_config_reject_an_unknown_mode(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from bt_assembly.learn.envs import SkillEnv
    from bt_assembly.learn.train_config import TrainConfig

    with pytest.raises(ValueError, match="relative_wide"):
        SkillEnv(action_mode="wide")
    env = SkillEnv(action_mode="relative_wide")
    assert env.action_mode == "relative_wide"
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("algo: crossq\nenv_kwargs: {action_mode: relative_wde}\n")
    with pytest.raises(ConfigError) as exc:
        TrainConfig.from_yaml(str(cfg))
    msg = str(exc.value)
    assert "bad.yaml" in msg and "env_kwargs" in msg and "relative_wide" in msg
    assert "\n" not in msg
    ok = TrainConfig.from_yaml(str(resource("policies", "fast_wide.yaml")))
    assert ok.env_kwargs == {"action_mode": "relative_wide"}
    assert ok.algo == "crossq" and ok.n_envs == 1


@pytest.fixture(scope="module")
def wide_npz(tmp_path_factory):  # type: ignore[no-untyped-def]
    sbx = pytest.importorskip("sbx")
    import gymnasium as gym

    class Shape(gym.Env):  # type: ignore[type-arg]
        observation_space = gym.spaces.Box(-5.0, 5.0, (72,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (24,), np.float32)

    from bt_assembly.learn.artefact import export_actor

    model = sbx.CrossQ("MlpPolicy", Shape(), policy_kwargs={"net_arch": [16]}, seed=0,
                       verbose=0)
    d = tmp_path_factory.mktemp("wide")
    return {mode: export_actor(model, d / f"{mode}.npz",
                               {"history_len": 4, "action_mode": mode})
            for mode in ("relative", "relative_wide", "bogus")}


def test_artefact_runs_with_the_mode_it_was_trained_with(wide_npz) -> None:  # type: ignore[no-untyped-def]
    from bt_assembly.learn.artefact import CompactPolicy
    from bt_assembly.learn.faults import policy_action_mode
    from bt_assembly.learn.runtime import policies_from_file

    obs = np.linspace(-1, 1, 72).astype(np.float32)
    wide = policies_from_file(wide_npz["relative_wide"])["shared"]
    rel = policies_from_file(wide_npz["relative"])["shared"]
    a = CompactPolicy.load(wide_npz["relative_wide"]).act(obs)
    np.testing.assert_array_equal(wide(obs, NOMINAL)[0],  # type: ignore[index]
                                  apply_action(a, NOMINAL, "relative_wide")[0])  # type: ignore[index]
    np.testing.assert_array_equal(rel(obs, NOMINAL)[0],  # type: ignore[index]
                                  apply_action(a, NOMINAL, "relative")[0])  # type: ignore[index]
    assert policy_action_mode(str(wide_npz["relative_wide"])) == "relative_wide"
    with pytest.raises(PolicyError) as exc:
        policies_from_file(wide_npz["bogus"])
    msg = str(exc.value)
    assert "bogus.npz" in msg and "meta.action_mode" in msg and "\n" not in msg


def test_warm_start_refuses_another_mode(wide_npz) -> None:  # type: ignore[no-untyped-def]
    from bt_assembly.learn.artefact import CompactPolicy
    from bt_assembly.learn.warm_start import check_fits

    path = str(wide_npz["relative"])
    pol = CompactPolicy.load(path)
    ok = dict(net_arch=[16], activation="relu", obs_shape=(72,),
              action_low=-np.ones(24, np.float32), action_high=np.ones(24, np.float32))
    check_fits(pol, path, **ok, action_mode="relative")  # type: ignore[arg-type]
    with pytest.raises(PolicyError) as exc:
        check_fits(pol, path, **ok, action_mode="relative_wide")  # type: ignore[arg-type]
    msg = str(exc.value)
    assert path in msg and "meta.action_mode" in msg and "relative_wide" in msg
    assert "\n" not in msg


@pytest.mark.slow
def test_wide_zero_policy_on_every_residual_leaf_is_the_nominal_episode() -> None:
    """Every residual leaf of trees/assembly.yaml (touch, centring, engaging, search, push)
    consulting the zero wide-mode action gives the nominal episode bit for bit."""
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.runner import Runner

    calls = []

    def act(obs: np.ndarray) -> np.ndarray:
        calls.append(1)
        return np.zeros(24)

    runs = []
    for policies in ({}, dict.fromkeys(("shared", "align", "insert"),
                                       make_policy(act, "relative_wide"))):
        r = Runner(str(resource("trees", "assembly.yaml")), default_scenario(), 3,
                   str(resource("controllers", "nominal.yaml")), policies=policies,
                   history_len=4)
        r.run()
        log = r.context.log
        runs.append((r.success(), r.context.sim_time, r.episode.plant.peak_force,
                     r.context.loop.last_obs.q.tobytes(), r.context.history.stacked().tobytes(),
                     log.force_trace, log.depth_trace))
    assert runs[0][0] and len(calls) > 20
    assert runs[0] == runs[1]


def test_the_fast_skill_consults_the_residual_wherever_it_is_in_contact() -> None:
    """trees/assembly.yaml: every contact leaf but the tilt probe (left nominal on a
    measurement: experiments/probe_residual/README.md) asks the
    shared policy."""
    from bt_assembly.skills.actions import ControlAction, residual_leaves
    from bt_assembly.skills.loader import load_tree

    root = load_tree(str(resource("trees", "assembly.yaml"))).root
    asked = set(residual_leaves(root)["shared"])
    contact = {n.name: type(n).__name__ for n in root.iterate()
               if isinstance(n, ControlAction) and type(n).__name__ in
               ("MakeContact", "ProbeTilt", "Engage", "SpiralSearch", "Push")}
    nominal = {name for name in contact if name not in asked}
    assert {contact[n] for n in nominal} == {"ProbeTilt"}
    assert {"TouchFixture", "TouchAgain", "TouchOnceMore", "SpiralSearch",
            "PushAlongBore", "EngageEntrance", "EngageFound"} <= asked


def test_a_corrupted_decision_gets_the_authority_of_the_policy_it_replaces() -> None:
    """fault_action huge: saturated in the wrapped policy's own mode (a manifest's models may
    differ), the wrapper's mode only for a policy that declares none."""
    from bt_assembly.learn.faults import FaultyPolicy

    obs = np.zeros(72)
    wide = ResidualPolicy(lambda o: np.zeros(24), "relative_wide")
    assert wide.action_mode == "relative_wide"
    huge = FaultyPolicy(wide, "huge", np.random.default_rng(0), prob=1.0)
    twist, _ = huge(obs, NOMINAL)
    np.testing.assert_allclose(np.abs(twist), [0.01] * 3 + [0.05] * 3)

    def plain(o: np.ndarray, nominal: HybridGains) -> tuple[np.ndarray, HybridGains]:
        return np.zeros(6), nominal

    legacy = FaultyPolicy(plain, "huge", np.random.default_rng(0), prob=1.0)
    twist, _ = legacy(obs, NOMINAL)
    np.testing.assert_allclose(np.abs(twist), [0.001] * 3 + [0.01] * 3)


@pytest.mark.parametrize("keep_sigma", [False, True])
def test_a_leaf_can_keep_its_nominal_selection_under_the_residual(keep_sigma: bool) -> None:
    """``residual_selection: false``: the leaf runs the policy's twist and gains with its
    nominal Sigma (measured: Sigma noise in the tilt probe holds the face off flat)."""
    from types import SimpleNamespace

    from bt_assembly.skills.contact_leaves import ProbeTilt

    a = np.zeros(24)
    a[0], a[12], a[18:24] = 0.5, 1.0, -1.0  # a twist, Kp^F x4 on x, every Sigma down
    leaf = ProbeTilt("P", residual="shared", residual_selection=not keep_sigma)
    leaf.context = SimpleNamespace(  # type: ignore[assignment]
        policies={"shared": make_policy(lambda o: a, "relative_wide")},
        history=SimpleNamespace(stacked=lambda: np.zeros(72)),
        log=SimpleNamespace(nan_actions=0))
    gains, twist = leaf._residual(NOMINAL)
    want_twist, want = apply_action(a, NOMINAL, "relative_wide")  # type: ignore[misc]
    np.testing.assert_array_equal(twist, want_twist)
    np.testing.assert_array_equal(gains.kp_f, want.kp_f)
    np.testing.assert_array_equal(gains.kp_x, want.kp_x)
    np.testing.assert_array_equal(gains.sigma, NOMINAL.sigma if keep_sigma else want.sigma)
    assert gains.kp_f[0] == pytest.approx(4 * NOMINAL.kp_f[0])
    assert not np.array_equal(want.sigma, NOMINAL.sigma)
