"""The hyperparameters of one training: :class:`TrainConfig`, whose fields are its YAML table
:data:`TRAIN_PARAMS` (each declared once, with type, default, range and description).

Every hyperparameter is a flat typed field, loaded from YAML through :mod:`bt_assembly.config`
(errors name file, line and field; unknown keys get "did you mean"); the ``any``-kind fields
(``net_arch``, ``env_kwargs``, ``ent_coef``), ``critic_layer_norm`` against ``algo`` and
``gradient_steps: 0`` are checked by the declared :data:`TRAIN_RULES`, which the same
validation applies after the fields.
:data:`MODEL_FIELDS` are those a resume must not change; :func:`algo_class` is the sbx class
of ``algo``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bt_assembly.atomic import atomic_write
from bt_assembly.config import (
    Param,
    Rule,
    RuleBroken,
    check_params,
    declared,
    did_you_mean,
    load_yaml,
    params_of,
)
from bt_assembly.learn.action_map import ACTION_DIM
from bt_assembly.learn.residual import ACTION_MODES
from bt_assembly.learn.rewards import check_price
from bt_assembly.skills.obs import SCALE

PEAK_FORCE_KWARGS = ("peak_force_weight", "peak_force_free_n")
"""The env keyword arguments of the peak-force price (:class:`bt_assembly.learn.envs.SkillEnv`),
checked here so a config gets a one-line error naming the file and the field."""

OBS_PER_STEP = len(SCALE)
"""Numbers per history entry ``S_t = [X_e, Xdot, F_e]`` (18); observations are (18 * l,)."""

ACT_DIM = ACTION_DIM
"""Numbers per residual action (:data:`bt_assembly.learn.action_map.ACTION_DIM`)."""

ALGOS = ("sac", "crossq")

MAX_ENVS = 256
"""Most training env processes ``n_envs`` takes."""

MODEL_FIELDS = ("algo", "env_id", "env_kwargs", "learning_rate", "batch_size", "buffer_size",
                "net_arch", "gamma", "tau", "train_freq", "gradient_steps", "policy_delay",
                "learning_starts", "ent_coef", "critic_layer_norm", "reward_scale", "seed",
                "history_len", "n_envs")
"""Fields that define the model; a resume must not change them (``n_envs`` among them: the
replay buffer is laid out per env, ``buffer_size // n_envs`` rows of ``n_envs``)."""


def to_plain(value: Any) -> Any:
    """Deep copy of YAML or JSON-like data as plain dicts, lists and scalars (LineDict/LineList
    are not dumpable; tuples and numpy arrays become lists, numpy scalars Python numbers)."""
    if isinstance(value, Mapping):
        return {k: to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _net_arch(arch: Any, values: Mapping[str, Any]) -> tuple[int, ...]:
    if (isinstance(arch, (str, bytes)) or not isinstance(arch, (list, tuple)) or not arch
            or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in arch)):
        raise RuleBroken(f"{to_plain(arch)!r} is not a non-empty list of positive integers")
    return tuple(int(n) for n in arch)


def _env_kwargs(kwargs: Any, values: Mapping[str, Any]) -> dict[str, Any]:
    if kwargs is None:
        kwargs = {}
    if not isinstance(kwargs, Mapping) or not all(isinstance(k, str) for k in kwargs):
        raise RuleBroken(f"{to_plain(kwargs)!r} is not a mapping of names to values")
    if "history_len" in kwargs:
        raise RuleBroken("set history_len as the top-level key 'history_len' (it is passed to "
                         "the env), not in env_kwargs")
    mode = kwargs.get("action_mode", "relative")
    if mode not in ACTION_MODES:
        raise RuleBroken(f"action_mode {to_plain(mode)!r} is not one of "
                         f"{', '.join(ACTION_MODES)}{did_you_mean(str(mode), ACTION_MODES)}")
    for name in PEAK_FORCE_KWARGS:
        try:
            check_price(name, to_plain(kwargs.get(name, 0.0)))
        except ValueError as exc:
            raise RuleBroken(str(exc)) from None
    return to_plain(kwargs)  # type: ignore[no-any-return]


def _ent_coef(ent: Any, values: Mapping[str, Any]) -> str | float:
    if isinstance(ent, str):
        init = ent[5:] if ent.startswith("auto_") else ""
        try:
            ok_init = float(init) > 0 if init else False
        except ValueError:
            ok_init = False
        if ent != "auto" and not ok_init:
            raise RuleBroken(f"{ent!r} is neither 'auto', 'auto_<initial value>' nor a number "
                             f"> 0{did_you_mean(ent, ['auto'])}")
        return ent
    if (isinstance(ent, bool) or not isinstance(ent, (int, float)) or not math.isfinite(ent)
            or ent <= 0):
        raise RuleBroken(f"{ent!r} is neither 'auto' nor a number > 0")
    return float(ent)


def _critic_layer_norm(on: bool, values: Mapping[str, Any]) -> bool:
    if on and values["algo"] != "sac":
        raise RuleBroken(f"applies to algo 'sac' only ({values['algo']!r} normalises its "
                         "critics with batch renormalisation)")
    return on


def _gradient_steps(steps: int, values: Mapping[str, Any]) -> int:
    if steps == 0:
        raise RuleBroken("0 would never update; use >= 1, or -1 for one update per env step")
    return steps


TRAIN_RULES: tuple[Rule, ...] = (
    Rule("net_arch", _net_arch, "a non-empty list of positive integers (a tuple once checked)"),
    Rule("env_kwargs", _env_kwargs, "a mapping of names to values (null: none), without "
         "history_len (the top-level key sets it); an action_mode in it is one of the "
         "action modes; peak_force_weight and peak_force_free_n in it are numbers >= 0",
         {"not": {"required": ["history_len"]},
          "properties": {"action_mode": {"enum": list(ACTION_MODES)},
                         **{k: {"type": "number", "minimum": 0} for k in PEAK_FORCE_KWARGS}}}),
    Rule("ent_coef", _ent_coef, "'auto', 'auto_<initial value > 0>' or a number > 0"),
    Rule("critic_layer_norm", _critic_layer_norm, "true only with algo 'sac'",
         across={"if": {"properties": {"critic_layer_norm": {"const": True}},
                        "required": ["critic_layer_norm"]},
                 "then": {"properties": {"algo": {"const": "sac"}}}}),
    Rule("gradient_steps", _gradient_steps, "not 0 (it would never update)",
         {"not": {"const": 0}}),
)
"""The training config's checks beyond each field's own type and bounds (its ``any``-kind
fields, ``critic_layer_norm`` against ``algo``, and ``gradient_steps: 0``), applied in this
order once every field is valid."""


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training (each field declared with its range and meaning; the
    table of them is :data:`TRAIN_PARAMS`).

    Defaults are the paper's: SAC, [400, 400, 200], lr 1e-4, batch 400, buffer 1e6, 2.5e5
    steps. ``net_arch`` is shared by the actor and both critics. ``tau`` is unused by CrossQ
    (it has no target networks); ``policy_delay`` is CrossQ's/SAC's actor update delay.
    """

    algo: str = declared("str", "sac", "learning algorithm (sbx)", choices=ALGOS)
    env_id: str = declared("str", "bt_assembly/Assembly-v0", "gymnasium id of the training env")
    env_kwargs: dict[str, Any] = declared("any", doc="keyword arguments of gymnasium.make (a "
                                          "mapping)", factory=dict,
                                          schema={"type": "object"})
    total_steps: int = declared("int", 250_000, "env steps to train for", lo=1)
    learning_rate: float = declared("float", 1e-4, "Adam learning rate (actor, critics, "
                                    "entropy)", lo=1e-12, hi=1.0)
    batch_size: int = declared("int", 400, "minibatch size", lo=1)
    buffer_size: int = declared("int", 1_000_000, "replay buffer capacity [transitions]", lo=1)
    net_arch: tuple[int, ...] = declared("any", (400, 400, 200), "hidden layer sizes of actor "
                                         "and critics", schema={
                                             "type": "array", "minItems": 1,
                                             "items": {"type": "integer", "minimum": 1}})
    gamma: float = declared("float", 0.99, "discount factor", lo=0.0, hi=1.0)
    tau: float = declared("float", 0.005, "target network soft-update rate (SAC only)", lo=0.0,
                          hi=1.0)
    train_freq: int = declared("int", 1, "env steps between update phases", lo=1)
    gradient_steps: int = declared("int", 1, "updates per phase (-1: one per env step "
                                   "collected in the phase, all envs counted)", lo=-1)
    policy_delay: int = declared("int", 1, "critic updates per actor update", lo=1)
    learning_starts: int = declared("int", 1000, "env steps of random actions before "
                                    "learning", lo=0)
    ent_coef: str | float = declared("any", "auto", "entropy coefficient: 'auto', "
                                     "'auto_<initial>' or a number > 0", schema={"anyOf": [
                                         {"type": "string", "pattern": "^auto(_.+)?$"},
                                         {"type": "number", "exclusiveMinimum": 0}]})
    critic_layer_norm: bool = declared("bool", False, "layer normalisation after each hidden "
                                       "layer of the critics (sbx ``layer_norm``; SAC only): "
                                       "bounds the critic's features, so its Q values cannot "
                                       "extrapolate without limit")
    reward_scale: float = declared("float", 1.0, "factor on the reward the learner stores and "
                                   "fits (the replay buffer); logged returns and evaluations "
                                   "stay in the env's units", lo=1e-6, hi=1e6)
    seed: int = declared("int", 0, "seed of the networks, the replay sampling and the env (env "
                         "i of n_envs: seed + i)", lo=0)
    n_envs: int = declared("int", 1, "envs collecting experience: 1 in this process, more each "
                           "in its own process (SubprocVecEnv, spawn)", lo=1, hi=MAX_ENVS)
    eval_every: int = declared("int", 5000, "env steps between evaluations", lo=1)
    eval_episodes: int = declared("int", 20, "episodes per evaluation", lo=1)
    eval_async: bool = declared("bool", False, "evaluate in a separate process on a snapshot of "
                                "the model while learning goes on (the same evaluations, "
                                "later)")
    eval_seeds_base: int = declared("int", 1_000_000, "evaluation episode i uses seed base + i",
                                    lo=0)
    checkpoint_every: int = declared("int", 25_000, "env steps between checkpoints", lo=1)
    history_len: int = declared("int", 4, "observation history length l (obs = 18 * l)", lo=1)
    log_dir: str = declared("str", "tb", "TensorBoard directory (relative to the output dir)")
    save_replay_buffer: bool = declared("bool", True, "keep the replay buffer with the newest "
                                        "checkpoint (needed for an exact resume)")

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if isinstance(values["net_arch"], tuple):
            values["net_arch"] = list(values["net_arch"])
        checked = check_params(values, TRAIN_PARAMS, where="", rules=TRAIN_RULES)
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None, *, file: str | None = None,
                     where: str = "") -> TrainConfig:
        """Validates a (YAML) mapping; errors name ``file``, the line and the field."""
        return cls(**check_params(values, TRAIN_PARAMS, where=where, file=file,
                                  rules=TRAIN_RULES))

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str],
                  overrides: Mapping[str, Any] | None = None) -> TrainConfig:
        """Loads a YAML file (a flat mapping of the fields), then applies ``overrides``
        (e.g. from ``--set key=value``), which are validated on their own."""
        p = os.fspath(path)
        base = cls.from_mapping(load_yaml(p), file=p)
        if not overrides:
            return base
        check_params(overrides, TRAIN_PARAMS, where="override")
        merged = base.to_dict() | to_plain(overrides)
        return cls.from_mapping(merged, where="override")

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON-ready values."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["net_arch"] = list(self.net_arch)
        out["env_kwargs"] = to_plain(self.env_kwargs)
        return out

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def to_yaml(self) -> str:
        """The config as YAML text (:meth:`to_dict`, fields in declaration order)."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def save_yaml(self, path: str | os.PathLike[str]) -> Path:
        """Writes :meth:`to_yaml` atomically."""
        text = self.to_yaml().encode("utf-8")
        return atomic_write(Path(path), lambda fh: fh.write(text))


TRAIN_PARAMS: tuple[Param, ...] = params_of(TrainConfig)
"""The YAML table of :class:`TrainConfig`: its fields, with their types, defaults, ranges and
descriptions."""


def algo_class(algo: str) -> Any:
    """The sbx class of ``algo`` (``SAC`` or ``CrossQ``)."""
    from sbx import SAC, CrossQ

    return {"sac": SAC, "crossq": CrossQ}[algo]


__all__ = ["ACT_DIM", "ALGOS", "MAX_ENVS", "MODEL_FIELDS", "OBS_PER_STEP", "TRAIN_PARAMS",
           "TRAIN_RULES", "TrainConfig", "algo_class", "to_plain"]
