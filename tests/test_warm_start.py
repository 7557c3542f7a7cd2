"""Warm start (``train --init``): the new actor equals the artefact; misfits are one-line
errors; a warm-started run evaluates the artefact itself at step 0."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bt_assembly.cli import main
from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.learn.artefact import CompactPolicy, export_actor
from bt_assembly.learn.train import read_eval_log, train
from bt_assembly.learn.warm_start import check_fits, load_actor, max_action_error

sbx = pytest.importorskip("sbx")
from test_train_smoke import HISTORY, Reach, small_config  # noqa: E402  (after the skip)


def _perturbed_crossq(seed: int):
    """A CrossQ model whose BatchRenorm layers are far from the identity (random running
    statistics and affine parameters), so that the export's folding is exercised."""
    import jax.numpy as jnp

    model = sbx.CrossQ("MlpPolicy", Reach(), policy_kwargs={"net_arch": [32, 32]}, seed=seed,
                       verbose=0)
    rng = np.random.default_rng(seed)
    st = model.policy.actor_state
    params = {k: dict(v) for k, v in st.params.items()}
    stats = {k: dict(v) for k, v in st.batch_stats.items()}
    for name in [k for k in params if k.startswith("BatchRenorm_")]:
        n = params[name]["scale"].shape[0]
        params[name]["scale"] = jnp.asarray(rng.uniform(0.5, 2.0, n), jnp.float32)
        params[name]["bias"] = jnp.asarray(rng.normal(0.0, 0.3, n), jnp.float32)
        stats[name]["mean"] = jnp.asarray(rng.normal(0.0, 0.5, n), jnp.float32)
        stats[name]["var"] = jnp.asarray(rng.uniform(0.2, 3.0, n), jnp.float32)
    model.policy.actor_state = st.replace(params=params, batch_stats=stats)
    return model


def _obs(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-2.0, 2.0, (n, 18 * HISTORY)).astype(np.float32)


@pytest.fixture(scope="module")
def artefact(tmp_path_factory):
    path = tmp_path_factory.mktemp("init") / "source.npz"
    export_actor(_perturbed_crossq(1), path, {"history_len": HISTORY})
    return path


@pytest.mark.parametrize("algo", ["CrossQ", "SAC"])
def test_loaded_actor_equals_the_artefact(artefact, algo):
    policy = CompactPolicy.load(artefact)
    model = getattr(sbx, algo)("MlpPolicy", Reach(), policy_kwargs={"net_arch": [32, 32]},
                               seed=7, verbose=0)
    obs = _obs(300)
    assert max_action_error(model, policy, obs) > 1e-2  # a fresh model acts otherwise
    load_actor(model, policy, obs)
    assert max_action_error(model, policy, obs) < 1e-5
    # observations the statistics were not computed on: the identity holds for any input
    assert max_action_error(model, policy, _obs(50, seed=3)) < 1e-5


def test_crossq_needs_observations(artefact):
    model = sbx.CrossQ("MlpPolicy", Reach(), policy_kwargs={"net_arch": [32, 32]}, verbose=0)
    with pytest.raises(ValueError, match="observations"):
        load_actor(model, CompactPolicy.load(artefact))


def test_misfits_name_the_file_and_field(artefact):
    policy = CompactPolicy.load(artefact)
    ok = dict(net_arch=[32, 32], activation="relu", obs_shape=(18 * HISTORY,),
              action_low=-np.ones(24, np.float32), action_high=np.ones(24, np.float32))
    check_fits(policy, str(artefact), **ok)  # fits: no error
    for change, field in ((dict(net_arch=[64, 64]), "net_arch"),
                          (dict(activation="tanh"), "activation"),
                          (dict(obs_shape=(72,)), "obs_shape"),
                          (dict(action_high=np.full(24, 2.0, np.float32)), "action_high"),
                          (dict(history_len=4), "meta.history_len")):
        with pytest.raises(PolicyError) as exc:
            check_fits(policy, str(artefact), **(ok | change))
        msg = str(exc.value)
        assert str(artefact) in msg and field in msg and "\n" not in msg


def test_train_from_init_evaluates_it_first(artefact, tmp_path):
    out = tmp_path / "ft"
    cfg = small_config(algo="crossq", total_steps=200, eval_every=200, checkpoint_every=200)
    res = train(cfg, out, progress=False, make_env=Reach, init=artefact)
    rows = read_eval_log(out / "eval.jsonl")
    assert [r["step"] for r in rows] == [0, 200]
    record = json.loads((out / "init.json").read_text())
    assert record["max_action_error"] < 1e-5 and record["samples"] == 256
    meta = CompactPolicy.load(res.policy_path).meta
    assert meta["init"]["sha256"] == record["sha256"]
    # the step-0 row is the artefact's own score: the same episodes as a plain evaluation
    from bt_assembly.learn.train import evaluate

    class _Artefact:
        def __init__(self) -> None:
            self.policy = CompactPolicy.load(artefact)

        def predict(self, obs, deterministic=True):
            return self.policy.act(np.asarray(obs, np.float32)), None

    ref = evaluate(_Artefact(), Reach(), cfg.eval_episodes, cfg.eval_seeds_base)
    assert rows[0]["mean_return"] == pytest.approx(ref["mean_return"], abs=1e-3)
    with pytest.raises(ConfigError, match="--resume"):
        train(cfg, out, progress=False, make_env=Reach, init=artefact, resume=True)


def test_cli_init_errors_are_one_line(tmp_path, capsys):
    missing = tmp_path / "missing.npz"
    assert main(["train", "--config", "fast", "--init", str(missing),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(missing) in err and len(err.splitlines()) == 1
    assert main(["train", "--config", "fast", "--init", str(missing), "--resume",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--init" in err and "--resume" in err and len(err.splitlines()) == 1
