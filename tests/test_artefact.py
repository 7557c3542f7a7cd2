import json
import os
import zipfile

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium import spaces

from bt_assembly.errors import PolicyError
from bt_assembly.learn.action_map import ACTION_DIM
from bt_assembly.learn.artefact import (
    SCHEMA_VERSION,
    CompactPolicy,
    activation_name,
    export_actor,
)

sbx = pytest.importorskip("sbx")

HISTORY = 4
OBS_DIM = 18 * HISTORY


class ShapeEnv(gym.Env):
    """Only spaces matter: the models here are built, never trained."""

    def __init__(self, obs_dim: int, low: float = -1.0, high: float = 1.0):
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(low, high, (ACTION_DIM,), np.float32)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, True, {}


def _perturb(tree, rng, scale):
    """Adds seeded noise to every leaf (zero biases would hide a bias bug)."""
    return jax.tree_util.tree_map(
        lambda x: jnp.asarray(np.asarray(x) + rng.normal(0.0, scale, np.shape(x)),
                              dtype=jnp.float32), tree)


@pytest.fixture(scope="module")
def paper_model():
    """sbx SAC at the paper's size (obs 18*4, act 24, [400, 400, 200]), untrained."""
    model = sbx.SAC("MlpPolicy", ShapeEnv(OBS_DIM),
                    policy_kwargs={"net_arch": [400, 400, 200]}, seed=0)
    rng = np.random.default_rng(0)
    state = model.policy.actor_state
    model.policy.actor_state = state.replace(params=_perturb(state.params, rng, 0.05))
    return model


@pytest.fixture(scope="module")
def crossq_model():
    """sbx CrossQ (BatchRenorm in the actor) with non-trivial running statistics and an
    action space that is not [-1, 1] (exercises BN folding and action rescaling)."""
    model = sbx.CrossQ("MlpPolicy", ShapeEnv(54, low=-2.0, high=3.0),
                       policy_kwargs={"net_arch": [64, 64]}, seed=1)
    rng = np.random.default_rng(1)
    state = model.policy.actor_state
    stats = {}
    for name, s in state.batch_stats.items():
        n = np.shape(s["mean"])[0]
        stats[name] = dict(s, mean=jnp.asarray(rng.normal(0, 1.0, n), jnp.float32),
                           var=jnp.asarray(rng.uniform(0.3, 3.0, n), jnp.float32))
    model.policy.actor_state = state.replace(params=_perturb(state.params, rng, 0.1),
                                             batch_stats=stats)
    return model


@pytest.fixture(scope="module")
def paper_npz(paper_model, tmp_path_factory):
    path = tmp_path_factory.mktemp("art") / "paper.npz"
    export_actor(paper_model, path, {"obs_scale": np.full(3, 0.5), "note": "test"})
    return path


def _obs(rng, n, dim):
    return (rng.normal(0.0, 2.0, (n, dim)) + 0.5).astype(np.float32)


def test_act_matches_sbx_predict_sac(paper_model, paper_npz):
    pol = CompactPolicy.load(paper_npz)
    obs = _obs(np.random.default_rng(5), 50, OBS_DIM)
    ref = np.stack([paper_model.predict(o, deterministic=True)[0] for o in obs])
    got = np.stack([pol.act(o) for o in obs])
    assert got.dtype == np.float32 and got.shape == (50, ACTION_DIM)
    assert np.max(np.abs(got - ref)) < 1e-5
    assert np.max(np.abs(pol.act(obs) - ref)) < 1e-5          # batch path
    out = np.empty(ACTION_DIM, np.float32)
    assert pol.act(obs[0], out=out) is out
    np.testing.assert_allclose(out, ref[0], atol=1e-5)
    assert np.abs(ref).max() > 0.1  # the check is not vacuous (actions far from zero)


def test_act_matches_sbx_predict_crossq_rescaled(crossq_model, tmp_path):
    path = export_actor(crossq_model, tmp_path / "cq.npz", None)
    pol = CompactPolicy.load(path)
    assert pol.header["batch_norm_folded"] and pol.header["rescale_action"]
    obs = _obs(np.random.default_rng(6), 50, 54)
    ref = np.stack([crossq_model.predict(o, deterministic=True)[0] for o in obs])
    got = np.stack([pol.act(o) for o in obs])
    assert np.max(np.abs(got - ref)) < 1e-5
    assert np.max(np.abs(pol.act(obs) - ref)) < 1e-5
    assert got.min() < -1.0 and got.max() > 1.0  # really rescaled to [-2, 3]


def test_header_and_meta(paper_npz):
    pol = CompactPolicy.load(paper_npz)
    h = pol.header
    assert h["schema_version"] == SCHEMA_VERSION
    assert (h["obs_dim"], h["act_dim"], h["obs_shape"]) == (OBS_DIM, ACTION_DIM, [OBS_DIM])
    assert h["net_arch"] == [400, 400, 200] and h["activation"] == "relu"
    assert h["algo"] == "SAC" and h["squash"] == "tanh" and not h["rescale_action"]
    assert pol.meta == {"obs_scale": [0.5, 0.5, 0.5], "note": "test"}


def test_paper_size_artefact_is_small(paper_model, paper_npz, tmp_path):
    size = os.path.getsize(paper_npz)
    assert size < 5_000_000
    paper_model.save(tmp_path / "full.zip")
    assert size < os.path.getsize(tmp_path / "full.zip") / 10


def test_export_is_atomic_and_overwrites(paper_model, tmp_path):
    path = tmp_path / "p.npz"
    path.write_bytes(b"old")
    export_actor(paper_model, path, {"v": 2})
    assert CompactPolicy.load(path).meta == {"v": 2}
    assert not (tmp_path / "p.npz.tmp").exists()


def test_export_rejects_unserialisable_meta(paper_model, tmp_path):
    with pytest.raises(PolicyError, match="JSON"):
        export_actor(paper_model, tmp_path / "p.npz", {"bad": object()})
    assert not (tmp_path / "p.npz").exists() and not (tmp_path / "p.npz.tmp").exists()


def test_wrong_observation_shape(paper_npz):
    pol = CompactPolicy.load(paper_npz)
    with pytest.raises(PolicyError, match=r"policy paper\.npz expects observation shape "
                                          r"\(72,\), got \(54,\)"):
        pol.act(np.zeros(54, np.float32))
    with pytest.raises(PolicyError, match=r"got \(2, 3, 72\)"):
        pol.act(np.zeros((2, 3, 72), np.float32))


def _rewrite(src, dst, drop=(), header_update=None):
    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files if k not in drop}
    if header_update is not None:
        h = json.loads(str(data["header"][()]))
        h.update(header_update)
        data["header"] = np.array(json.dumps(h))
    with open(dst, "wb") as fh:
        np.savez(fh, **data)
    return dst


def test_missing_file(tmp_path):
    with pytest.raises(PolicyError, match=r"nothere\.npz: policy file not found"):
        CompactPolicy.load(tmp_path / "nothere.npz")


def test_corrupt_files(paper_npz, tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(np.random.default_rng(0).bytes(1000))
    with pytest.raises(PolicyError, match=r"junk\.npz: not a compact policy"):
        CompactPolicy.load(junk)
    truncated = tmp_path / "trunc.npz"
    truncated.write_bytes(paper_npz.read_bytes()[:200_000])
    with pytest.raises(PolicyError, match=r"trunc\.npz: not a compact policy"):
        CompactPolicy.load(truncated)
    npy = tmp_path / "arr.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(PolicyError, match=r"arr\.npz: not a compact policy"):
        CompactPolicy.load(npy)
    other = tmp_path / "other.npz"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("hello.txt", "not numpy")
    with pytest.raises(PolicyError, match=r"other\.npz: not a compact policy"):
        CompactPolicy.load(other)


def test_missing_keys_and_bad_header(paper_npz, tmp_path):
    p = _rewrite(paper_npz, tmp_path / "nokey.npz", drop=("w1",))
    with pytest.raises(PolicyError, match=r"nokey\.npz: missing key 'w1'"):
        CompactPolicy.load(p)
    p = _rewrite(paper_npz, tmp_path / "nohead.npz", drop=("header",))
    with pytest.raises(PolicyError, match=r"nohead\.npz: not a compact policy \(missing key "
                                          r"'header'\)"):
        CompactPolicy.load(p)
    p = _rewrite(paper_npz, tmp_path / "v99.npz", header_update={"schema_version": 99})
    with pytest.raises(PolicyError, match=r"v99\.npz: schema version 99 is not supported"):
        CompactPolicy.load(p)
    p = _rewrite(paper_npz, tmp_path / "arch.npz", header_update={"net_arch": [400, 300, 200]})
    with pytest.raises(PolicyError, match=r"arch\.npz: layer 1 has shapes"):
        CompactPolicy.load(p)
    p = _rewrite(paper_npz, tmp_path / "schema.npz", header_update={"schema": "other"})
    with pytest.raises(PolicyError, match=r"schema\.npz: not a compact policy \(header schema"):
        CompactPolicy.load(p)


def test_non_finite_weights_rejected(paper_npz, tmp_path):
    with np.load(paper_npz, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    data["b2"] = data["b2"].copy()
    data["b2"][3] = np.nan
    p = tmp_path / "nan.npz"
    with open(p, "wb") as fh:
        np.savez(fh, **data)
    with pytest.raises(PolicyError, match=r"nan\.npz: layer 2 holds NaN"):
        CompactPolicy.load(p)


def test_activation_detection():
    assert activation_name(jax.nn.relu) == "relu"
    assert activation_name(jnp.tanh) == "tanh"
    with pytest.raises(PolicyError, match="supported: relu, tanh"):
        activation_name(jax.nn.elu)


def test_export_rejects_non_sbx_model(tmp_path):
    with pytest.raises(PolicyError, match="not an sbx SAC/CrossQ model"):
        export_actor(object(), tmp_path / "x.npz")
