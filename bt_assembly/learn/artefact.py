"""Compact, actor-only policy artefacts: one ``.npz`` and a pure-numpy forward pass.

An sbx SAC zip holds the actor, both critics, their targets and the optimiser states (about
33 MB at the paper's [400, 400, 200]). Deployment needs only the actor's deterministic path,
so :func:`export_actor` writes that alone (about 1.1 MB at the paper's size, float32):

``header``        a JSON string (0-d unicode array): ``schema``, ``schema_version``,
                  ``obs_shape``, ``obs_dim``, ``act_dim``, ``net_arch``, ``activation``,
                  ``squash`` (``"tanh"``), ``algo``, ``rescale_action`` and ``meta`` (whatever
                  the caller passed: observation scaling, training config, ...).
``w0 .. wN``      float32 kernels, shape (in, out); ``wN`` is the mean head.
``b0 .. bN``      float32 biases.
``action_low``, ``action_high``  float32 (act_dim,), the action space's bounds.

The forward pass matches sbx ``predict(obs, deterministic=True)``: hidden layers
``h = act(h @ W + b)``, the mean head, ``tanh`` (the mode of sbx's tanh-squashed Gaussian; the
``log_std`` head plays no part), then, only if the action space is not [-1, 1], sbx's clip and
rescale ``low + (a + 1) / 2 (high - low)``. For sbx CrossQ, whose actor has BatchRenorm layers,
the running statistics (used by ``predict``) are folded into the following dense layer at
export, so the artefact is the same plain MLP. Observations are used as given: the artefact
applies no observation scaling (record the environment's scaling in ``meta``; the environment
applies it).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.atomic import atomic_write
from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.reader import json_loads, read_bytes

SCHEMA = "bt_assembly.compact_policy"
SCHEMA_VERSION = 1
ACTIVATIONS = ("relu", "tanh")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (tuple, set, frozenset)):
        return list(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def activation_name(fn: Any) -> str:
    """``"relu"`` or ``"tanh"``, identified by evaluating ``fn`` (a model loaded from a zip
    holds an unpickled copy of the function, not the identical object)."""
    probe = np.linspace(-3.0, 3.0, 25, dtype=np.float32)
    try:
        got = np.asarray(fn(probe), dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - any failure means "unsupported"
        raise PolicyError(f"cannot export an actor with activation {fn!r}: {exc}") from None
    for name, ref in (("relu", np.maximum(probe, 0.0)), ("tanh", np.tanh(probe))):
        if got.shape == probe.shape and np.allclose(got, ref, rtol=0.0, atol=1e-6):
            return name
    raise PolicyError(f"cannot export an actor with activation "
                      f"{getattr(fn, '__name__', fn)!r}; supported: {', '.join(ACTIVATIONS)}")


def _dense_layers(params: Mapping[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
    names = sorted((k for k in params if k.startswith("Dense_")), key=lambda k: int(k[6:]))
    return [(np.asarray(params[k]["kernel"], np.float64), np.asarray(params[k]["bias"],
                                                                      np.float64))
            for k in names]


def _fold_batch_renorm(params: Mapping[str, Any], stats: Mapping[str, Any],
                       layers: list[tuple[np.ndarray, np.ndarray]],
                       eps: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Folds ``BatchRenorm_i`` (before ``Dense_i``, running statistics) into ``Dense_i``.

    ``BN(x) = x * s + (beta - mean * s)`` with ``s = scale / sqrt(var + eps)``, so
    ``BN(x) @ W + b = x @ (s[:, None] W) + (b + (beta - mean s) @ W)``.
    """
    out = []
    for i, (w, b) in enumerate(layers):
        name = f"BatchRenorm_{i}"
        if i >= len(layers) - 1 or name not in params:  # the log_std head is not exported
            out.append((w, b))
            continue
        s = (np.asarray(params[name]["scale"], np.float64)
             / np.sqrt(np.asarray(stats[name]["var"], np.float64) + eps))
        shift = (np.asarray(params[name]["bias"], np.float64)
                 - np.asarray(stats[name]["mean"], np.float64) * s)
        out.append((s[:, None] * w, b + shift @ w))
    return out


def _extract(model: Any) -> tuple[list[tuple[np.ndarray, np.ndarray]], dict[str, Any]]:
    """Dense layers of the deterministic path (hidden..., mean head) and header fields."""
    from gymnasium import spaces
    from sbx.common.jax_layers import BatchRenorm
    from sbx.common.policies import SquashedGaussianActor
    from sbx.crossq.policies import Actor as CrossQActor

    policy = getattr(model, "policy", None)
    actor = getattr(policy, "actor", None)
    state = getattr(policy, "actor_state", None)
    if actor is None or state is None:
        raise PolicyError(f"cannot export {type(model).__name__}: not an sbx SAC/CrossQ model "
                          "(no policy.actor / policy.actor_state)")
    assert policy is not None  # checked above through getattr(policy, ...)
    if not isinstance(policy.action_space, spaces.Box):
        raise PolicyError("cannot export: the action space is not a Box")
    if not isinstance(policy.observation_space, spaces.Box):
        raise PolicyError("cannot export: the observation space is not a Box")
    net_arch = [int(n) for n in actor.net_arch]
    activation = activation_name(actor.activation_fn)
    if type(actor) is SquashedGaussianActor:
        params = state.params.get("params", state.params)
        layers = _dense_layers(params)
        folded = False
    elif type(actor) is CrossQActor:
        params = state.params
        layers = _dense_layers(params)
        folded = bool(actor.use_batch_norm)
        if folded:
            layers = _fold_batch_renorm(params, state.batch_stats, layers,
                                        float(BatchRenorm.epsilon))
    else:
        raise PolicyError(f"cannot export actor {type(actor).__name__}: only sbx's "
                          "SquashedGaussianActor (SAC, TQC) and CrossQ's Actor are supported")
    if len(layers) != len(net_arch) + 2:
        raise PolicyError(f"actor has {len(layers)} dense layers; expected {len(net_arch) + 2} "
                          f"for net_arch {net_arch} (hidden layers, mean head, log_std head)")
    layers = layers[:-1]  # drop the log_std head
    obs_shape = tuple(int(d) for d in policy.observation_space.shape)
    act_shape = tuple(int(d) for d in policy.action_space.shape)
    if len(act_shape) != 1:
        raise PolicyError(f"cannot export: action space shape {act_shape} is not 1-D")
    low = np.asarray(policy.action_space.low, np.float64)
    high = np.asarray(policy.action_space.high, np.float64)
    header = {
        "obs_shape": list(obs_shape), "obs_dim": int(np.prod(obs_shape)),
        "act_dim": act_shape[0], "net_arch": net_arch, "activation": activation,
        "squash": "tanh", "algo": type(model).__name__, "batch_norm_folded": folded,
        "rescale_action": not (np.all(low == -1.0) and np.all(high == 1.0)),
    }
    return layers, header | {"action_low": low, "action_high": high}


def export_actor(model: Any, path: str | os.PathLike[str],
                 meta: Mapping[str, Any] | None = None) -> Path:
    """Writes ``model``'s deterministic actor to ``path`` (one ``.npz``) atomically.

    ``model`` is an sbx ``SAC`` (or ``TQC``/``CrossQ``) model; ``meta`` is any JSON-
    serialisable mapping (numpy arrays become lists) stored under ``header["meta"]``. The file
    is written to ``<path>.tmp`` and renamed over ``path``. Returns ``path``.
    """
    layers, header = _extract(model)
    low, high = header.pop("action_low"), header.pop("action_high")
    header = {"schema": SCHEMA, "schema_version": SCHEMA_VERSION, **header,
              "meta": dict(meta) if meta is not None else {}}
    try:
        header_text = json.dumps(header, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise PolicyError(f"policy meta is not JSON-serialisable: {exc}") from None
    arrays: dict[str, np.ndarray] = {"header": np.array(header_text),
                                     "action_low": low.astype(np.float32),
                                     "action_high": high.astype(np.float32)}
    for i, (w, b) in enumerate(layers):
        arrays[f"w{i}"] = np.ascontiguousarray(w, dtype=np.float32)
        arrays[f"b{i}"] = np.ascontiguousarray(b, dtype=np.float32)
    path = Path(path)
    atomic_write(path, lambda fh: np.savez(fh, **arrays))  # type: ignore[arg-type]
    return path


class CompactPolicy:
    """A loaded compact artefact; :meth:`act` is a deterministic numpy forward pass.

    One instance reuses its internal buffers across calls, so it is not thread-safe: give
    each thread its own (loading is cheap).
    """

    def __init__(self, weights: list[np.ndarray], biases: list[np.ndarray],
                 header: dict[str, Any], action_low: np.ndarray, action_high: np.ndarray,
                 name: str = "<memory>") -> None:
        self.name = name
        self.header = header
        self.obs_shape: tuple[int, ...] = tuple(header["obs_shape"])
        self.obs_dim = int(header["obs_dim"])
        self.act_dim = int(header["act_dim"])
        self.net_arch: list[int] = list(header["net_arch"])
        self.activation: str = header["activation"]
        self._w = [np.ascontiguousarray(w, dtype=np.float32) for w in weights]
        self._b = [np.ascontiguousarray(b, dtype=np.float32) for b in biases]
        # The single-observation path folds each bias into its kernel: the input buffer of a
        # layer ends with a constant 1 and the kernel with the bias row, so a layer is one
        # BLAS call and one in-place activation (no separate bias add).
        self._wa = [np.ascontiguousarray(np.vstack([w, b[None, :]])) for w, b in
                    zip(self._w, self._b, strict=True)]
        self._ins = [np.ones(w.shape[0] + 1, np.float32) for w in self._w]
        self._x = self._ins[0][:-1]
        self._outs = [a[:-1] for a in self._ins[1:]] + [np.empty(self.act_dim, np.float32)]
        self._zero = np.float32(0.0)
        self._relu = self.activation == "relu"
        self._rescale = bool(header["rescale_action"])
        self._low = np.asarray(action_low, np.float32)
        self._high = np.asarray(action_high, np.float32)
        self._span = (np.asarray(action_high, np.float32) - self._low).astype(np.float32)
        self._half_span = (np.float32(0.5) * self._span).astype(np.float32)
        self._n_hidden = len(self._w) - 1

    @property
    def meta(self) -> dict[str, Any]:
        """The ``meta`` mapping given to :func:`export_actor`."""
        return self.header.get("meta", {})

    @property
    def weights(self) -> list[np.ndarray]:
        """The dense kernels, float32 ``(in, out)``: the hidden layers, then the mean head."""
        return list(self._w)

    @property
    def biases(self) -> list[np.ndarray]:
        """The dense biases, float32 ``(out,)``, in the order of :attr:`weights`."""
        return list(self._b)

    @property
    def action_low(self) -> np.ndarray:
        """The action space's lower bounds, float32 ``(act_dim,)``."""
        return self._low.copy()

    @property
    def action_high(self) -> np.ndarray:
        """The action space's upper bounds, float32 ``(act_dim,)``."""
        return self._high.copy()

    @property
    def nbytes(self) -> int:
        """Bytes of the weights and biases."""
        return sum(a.nbytes for a in self._w + self._b)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CompactPolicy:
        """Reads and validates an artefact; every problem raises a one-line
        :class:`PolicyError` naming the file."""
        p = os.fspath(path)
        if not os.path.isfile(p):
            raise PolicyError(f"{p}: policy file not found")
        try:
            data_bytes = read_bytes(p, "policy")
        except ConfigError as exc:  # too large, a folder, unreadable
            raise PolicyError(str(exc)) from None
        try:
            npz = np.load(io.BytesIO(data_bytes), allow_pickle=False)
            if not isinstance(npz, np.lib.npyio.NpzFile):
                raise PolicyError(f"{p}: not a compact policy (a .npy array, not an .npz)")
            with npz:
                data = {k: npz[k] for k in npz.files}
        except PolicyError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise PolicyError(f"{p}: not a compact policy (unreadable or corrupt .npz: "
                              f"{why})") from None
        if "header" not in data:
            raise PolicyError(f"{p}: not a compact policy (missing key 'header')")
        try:
            header = json_loads(str(data["header"][()]), p)
        except (ValueError, TypeError, IndexError) as exc:
            raise PolicyError(f"{p}: corrupt header (not JSON: {exc})") from None
        if not isinstance(header, dict) or header.get("schema") != SCHEMA:
            raise PolicyError(f"{p}: not a compact policy (header schema is "
                              f"{header.get('schema') if isinstance(header, dict) else None!r},"
                              f" expected {SCHEMA!r})")
        version = header.get("schema_version")
        if version != SCHEMA_VERSION:
            raise PolicyError(f"{p}: schema version {version!r} is not supported (this version "
                              f"reads {SCHEMA_VERSION}); re-export the policy")
        required = ("obs_shape", "obs_dim", "act_dim", "net_arch", "activation",
                    "rescale_action")
        for key in required:
            if key not in header:
                raise PolicyError(f"{p}: header is missing key {key!r}")
        if header["activation"] not in ACTIVATIONS:
            raise PolicyError(f"{p}: unsupported activation {header['activation']!r}")
        n_layers = len(header["net_arch"]) + 1
        expect_keys = (["action_low", "action_high"]
                       + [f"{c}{i}" for i in range(n_layers) for c in "wb"])
        for key in expect_keys:
            if key not in data:
                raise PolicyError(f"{p}: missing key {key!r}")
        dims = [int(header["obs_dim"]), *[int(n) for n in header["net_arch"]],
                int(header["act_dim"])]
        if int(np.prod(header["obs_shape"])) != dims[0]:
            raise PolicyError(f"{p}: obs_shape {header['obs_shape']} does not match obs_dim "
                              f"{dims[0]}")
        weights, biases = [], []
        for i in range(n_layers):
            w, b = data[f"w{i}"], data[f"b{i}"]
            if w.shape != (dims[i], dims[i + 1]) or b.shape != (dims[i + 1],):
                raise PolicyError(f"{p}: layer {i} has shapes {w.shape}/{b.shape}, expected "
                                  f"{(dims[i], dims[i + 1])}/{(dims[i + 1],)}")
            if w.dtype != np.float32 or b.dtype != np.float32:
                raise PolicyError(f"{p}: layer {i} is {w.dtype}/{b.dtype}, expected float32")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise PolicyError(f"{p}: layer {i} holds NaN or Inf")
            weights.append(w)
            biases.append(b)
        for key in ("action_low", "action_high"):
            if data[key].shape != (dims[-1],):
                raise PolicyError(f"{p}: {key} has shape {data[key].shape}, expected "
                                  f"{(dims[-1],)}")
        return cls(weights, biases, header, data["action_low"], data["action_high"],
                   name=os.path.basename(p))

    def _shape_error(self, shape: tuple[int, ...]) -> PolicyError:
        return PolicyError(f"policy {self.name} expects observation shape {self.obs_shape}, "
                           f"got {shape}")

    def act(self, obs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The deterministic action for one observation ``obs_shape`` (or a batch
        ``(n, *obs_shape)``, returning ``(n, act_dim)``); float32.

        ``out`` (float32 (act_dim,)) receives the single-observation result without an
        allocation. Raises :class:`PolicyError` for any other observation shape.
        """
        obs = np.asarray(obs)
        if obs.shape != self.obs_shape:
            if obs.shape[1:] == self.obs_shape and obs.ndim == len(self.obs_shape) + 1:
                return self._act_batch(obs.reshape(obs.shape[0], self.obs_dim))
            raise self._shape_error(obs.shape)
        self._x[...] = obs.reshape(self.obs_dim)
        wa, ins, outs = self._wa, self._ins, self._outs
        for i in range(self._n_hidden):
            h = outs[i]
            np.dot(ins[i], wa[i], out=h)
            if self._relu:
                np.maximum(h, self._zero, out=h)
            else:
                np.tanh(h, out=h)
        last = outs[-1]
        np.dot(ins[-1], wa[-1], out=last)
        res = np.tanh(last, out=out)
        if self._rescale:
            np.clip(res, -1.0, 1.0, out=res)
            res += 1.0
            res *= self._half_span
            res += self._low
        return res

    def layer_inputs(self, obs: np.ndarray, dtype: Any = np.float32) -> list[np.ndarray]:
        """The input of each dense layer (the observations, then each hidden layer's
        activations) for a batch ``obs`` ``(n, obs_dim)``, computed in ``dtype``: one
        ``(n, width)`` array per layer, ``len(net_arch) + 1`` in all."""
        h = np.asarray(obs).reshape(len(obs), self.obs_dim).astype(dtype)
        out = [h]
        for i in range(self._n_hidden):
            h = h @ self._w[i].astype(dtype, copy=False) + self._b[i].astype(dtype, copy=False)
            h = np.maximum(h, dtype(0)) if self._relu else np.tanh(h)
            out.append(h)
        return out

    def _act_batch(self, x: np.ndarray) -> np.ndarray:
        h = self.layer_inputs(x)[-1]
        a = np.tanh(h @ self._w[-1] + self._b[-1])
        if self._rescale:
            a = self._low + (np.clip(a, -1.0, 1.0) + 1.0) * self._half_span
        return a.astype(np.float32, copy=False)
