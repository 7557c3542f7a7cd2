"""Warm start: a new sbx model's actor initialised from a compact policy artefact.

``bt-assembly train --init POLICY.npz`` fine-tunes a shipped residual (for example the UR5e's
on the Panda) instead of starting from random weights. The artefact holds only the actor's
deterministic path (:mod:`bt_assembly.learn.artefact`): hidden layers and the mean head, with
any BatchRenorm statistics folded in. So a warm start

* copies the artefact's kernels and biases into the new actor's ``Dense_0 .. Dense_n`` (the
  hidden layers and the mean head); the ``log_std`` head, the critics, their targets and the
  entropy coefficient start as a fresh model's do (the artefact does not hold them);
* for CrossQ, whose actor normalises the input of every dense layer with a BatchRenorm layer,
  sets each of those layers to the identity on the data it will see: the running mean and
  variance are the per-feature mean ``m`` and variance ``v`` of that layer's input over
  ``samples`` observations collected with the artefact's own actions, and the affine
  parameters are ``bias = m`` and ``scale = sqrt(v + eps)``, so
  ``(x - m) / sqrt(v + eps) * scale + bias = x``: exact with the running statistics (the
  deterministic ``predict``), and close to exact with batch statistics of the same data
  (training);
* checks first that the artefact fits the run: hidden sizes, activation, observation and
  action sizes and bounds, and, where the artefact records them, ``history_len``, the
  observation scaling and the action mode. Each mismatch is a one-line
  :class:`~bt_assembly.errors.PolicyError` naming the file and the field.

After a warm start the deterministic actor equals the artefact to float32 rounding
(:func:`max_action_error` measures it on the collected observations; ``train`` records it).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from bt_assembly.errors import PolicyError
from bt_assembly.learn.artefact import CompactPolicy, activation_name
from bt_assembly.learn.train_config import to_plain

DEFAULT_SAMPLES = 256
"""Observations collected with the artefact's actions for CrossQ's normalisation statistics."""


def _mismatch(path: str, field: str, got: Any, expected: Any) -> PolicyError:
    return PolicyError(f"{path}: --init policy does not fit this run: {field} is {got!r}, the "
                       f"run's is {expected!r}")


def check_fits(policy: CompactPolicy, path: str, *, net_arch: list[int], activation: str,
               obs_shape: tuple[int, ...], action_low: np.ndarray, action_high: np.ndarray,
               history_len: int | None = None, observation_scaling: Any = None,
               action_mode: str | None = None) -> None:
    """Raises a one-line :class:`PolicyError` naming ``path`` and the field where ``policy``
    does not fit a run with these properties (``None``: not checked)."""
    if list(policy.net_arch) != list(net_arch):
        raise _mismatch(path, "net_arch", list(policy.net_arch), list(net_arch))
    if policy.activation != activation:
        raise _mismatch(path, "activation", policy.activation, activation)
    if tuple(policy.obs_shape) != tuple(obs_shape):
        raise _mismatch(path, "obs_shape", list(policy.obs_shape), list(obs_shape))
    if policy.act_dim != int(np.prod(np.shape(action_low))):
        raise _mismatch(path, "act_dim", policy.act_dim, int(np.prod(np.shape(action_low))))
    for name, mine, theirs in (("action_low", policy.action_low, action_low),
                               ("action_high", policy.action_high, action_high)):
        if not np.array_equal(np.asarray(mine, np.float32), np.asarray(theirs, np.float32)):
            raise _mismatch(path, name, np.asarray(mine).tolist(), np.asarray(theirs).tolist())
    meta = policy.meta
    checks: tuple[tuple[str, Any], ...] = (("history_len", history_len),
                                           ("observation_scaling", observation_scaling),
                                           ("action_mode", action_mode))
    for key, expected in checks:
        if expected is not None and key in meta and to_plain(meta[key]) != to_plain(expected):
            raise _mismatch(path, f"meta.{key}", meta[key], expected)


def collect_observations(policy: CompactPolicy, env: Any, n: int, seed: int) -> np.ndarray:
    """``n`` observations of ``env`` (a gymnasium env) under ``policy``'s deterministic
    actions, episodes seeded ``seed``, ``seed + 1``, ...; shape ``(n, obs_dim)``, float32."""
    if n < 2:
        raise ValueError(f"need at least 2 observations for the statistics, got {n}")
    obs_list: list[np.ndarray] = []
    episode = 0
    obs, _ = env.reset(seed=seed)
    while len(obs_list) < n:
        obs_list.append(np.asarray(obs, np.float32).reshape(-1))
        obs, _, terminated, truncated, _ = env.step(policy.act(np.asarray(obs, np.float32)))
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=seed + episode)
    return np.stack(obs_list)


def load_actor(model: Any, policy: CompactPolicy, obs: np.ndarray | None = None) -> None:
    """Writes ``policy``'s layers into ``model``'s actor (an sbx SAC or CrossQ model whose
    actor has the same sizes: :func:`check_fits`). CrossQ needs ``obs`` (``(n, obs_dim)``,
    the data the BatchRenorm layers are set to the identity on; module docstring)."""
    from sbx.common.jax_layers import BatchRenorm

    state = model.policy.actor_state
    batch_norm = hasattr(state, "batch_stats") and "BatchRenorm_0" in state.params
    n_dense = len(policy.weights)
    if batch_norm:
        params = {k: dict(v) for k, v in state.params.items()}
        stats = {k: dict(v) for k, v in state.batch_stats.items()}
        if obs is None:
            raise ValueError("a CrossQ warm start needs observations for its normalisation")
        eps = float(BatchRenorm.epsilon)
        for i, x in enumerate(policy.layer_inputs(obs, np.float64)):
            name = f"BatchRenorm_{i}"
            mean, var = x.mean(axis=0), x.var(axis=0)
            like = params[name]["scale"]
            params[name]["bias"] = _as(mean, like)
            params[name]["scale"] = _as(np.sqrt(var + eps), like)
            stats[name]["mean"] = _as(mean, stats[name]["mean"])
            stats[name]["var"] = _as(var, stats[name]["var"])
    else:
        params = {k: dict(v) for k, v in state.params.items()}
        params["params"] = {k: dict(v) for k, v in params["params"].items()}
    dense = params if batch_norm else params["params"]
    for i in range(n_dense):
        layer = dense[f"Dense_{i}"]
        layer["kernel"] = _as(policy.weights[i], layer["kernel"])
        layer["bias"] = _as(policy.biases[i], layer["bias"])
    if batch_norm:
        new_state = state.replace(params=params, batch_stats=stats)
    else:
        new_state = state.replace(params=params)
    model.policy.actor_state = new_state
    if hasattr(model, "actor_state"):  # some sbx versions keep a second reference
        model.actor_state = new_state


def _as(value: np.ndarray, like: Any) -> Any:
    """``value`` as a jax array of ``like``'s shape and dtype (shape mismatch: ValueError)."""
    import jax.numpy as jnp

    arr = np.asarray(value)
    if arr.shape != tuple(like.shape):
        raise ValueError(f"shape {arr.shape} does not match the model's {tuple(like.shape)}")
    return jnp.asarray(arr, dtype=like.dtype)


def deterministic_actions(model: Any, obs: np.ndarray) -> np.ndarray:
    """``model.predict(obs, deterministic=True)`` for a batch, float64 ``(n, act_dim)``."""
    act, _ = model.predict(np.asarray(obs, np.float32), deterministic=True)
    return np.asarray(act, np.float64)


def max_action_error(model: Any, policy: CompactPolicy, obs: np.ndarray) -> float:
    """The largest absolute difference between ``model``'s deterministic actions and
    ``policy``'s over the batch ``obs`` (action units, [-1, 1] for this package's envs)."""
    return float(np.max(np.abs(deterministic_actions(model, obs)
                               - np.asarray(policy.act(obs), np.float64))))


def warm_start(model: Any, path: str | os.PathLike[str], env: Any, *, history_len: int | None,
               observation_scaling: Any, seed: int,
               samples: int = DEFAULT_SAMPLES) -> dict[str, Any]:
    """Loads the artefact at ``path``, checks it fits ``model`` and ``env`` and writes it into
    ``model``'s actor; ``env`` (the evaluation env, reset and stepped here) gives CrossQ its
    normalisation data. Returns a record for the run directory: the file, its sha256, the
    samples used and :func:`max_action_error` after loading."""
    import hashlib

    p = os.fspath(path)
    policy = CompactPolicy.load(p)
    actor = model.policy.actor
    space = model.policy.action_space
    base = getattr(env, "unwrapped", env)
    check_fits(policy, p, net_arch=[int(n) for n in actor.net_arch],
               activation=activation_name(actor.activation_fn),
               obs_shape=tuple(int(d) for d in model.policy.observation_space.shape),
               action_low=space.low, action_high=space.high, history_len=history_len,
               observation_scaling=observation_scaling,
               action_mode=getattr(base, "action_mode", None))
    obs = collect_observations(policy, env, samples, seed)
    load_actor(model, policy, obs)
    with open(p, "rb") as fh:
        digest = hashlib.sha256(fh.read()).hexdigest()
    return {"init_policy": os.path.abspath(p), "sha256": digest,
            "algo_of_policy": policy.header.get("algo"), "samples": int(len(obs)),
            "seed": int(seed), "max_action_error": max_action_error(model, policy, obs)}
