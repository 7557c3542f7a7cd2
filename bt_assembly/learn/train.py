"""Training the residual policy with sbx (SAC, as the paper; or CrossQ).

:class:`TrainConfig` holds every hyperparameter as a flat typed field and loads from YAML
through :mod:`bt_assembly.config` (errors name file, line and field; unknown keys get "did you
mean"). :func:`train` runs one training into an output directory::

    out_dir/
      config.yaml           the resolved config (total_steps = the step target of this call)
      eval.jsonl            one line per evaluation: step, success_rate, mean_return, ...
      best_model.zip        the sbx model with the best evaluation so far (as the paper keeps)
      best.json             step, success_rate and mean_return of that evaluation
      policy.npz            the compact actor artefact of the best model (artefact.py)
      checkpoints/          step_<N>.zip (model), step_<N>.yaml (config), step_<N>.replay.pkl
      tb/                   TensorBoard logs (``log_dir``)

Experience collection: ``n_envs`` envs. With 1 (the default, and the presets') the env runs
in this process, as it always did, so existing runs give the same results. With more, each
runs in its own spawned process (SB3's ``SubprocVecEnv``, :func:`build_vec_env`) and sbx's
SAC/CrossQ steps them together: one vec step stores ``n_envs`` transitions. Env ``i`` is
seeded ``seed + i``. Every count is in env steps of all envs together (``total_steps``,
``eval_every``, ``checkpoint_every``, the step numbers in files and lines), which advance by
``n_envs`` at a time, so a target that is not a multiple of ``n_envs`` is passed by up to
``n_envs - 1``. ``train_freq`` counts vec steps and ``gradient_steps`` updates per phase, as in
SB3: ``gradient_steps: 1`` with ``n_envs: 2`` does one update per two env steps; ``-1`` keeps
one update per env step.

Evaluation: every ``eval_every`` env steps (and once at the end) ``eval_episodes`` episodes run
with the deterministic policy on a separate env instance, episode ``i`` reset with seed
``eval_seeds_base + i`` (the same set every time). Success is ``info["is_success"]`` of the
last step of each episode. The best model is the one with the highest success rate, ties
broken by the mean return (by the mean return alone if the env reports no ``is_success``).
In-process (the default) the evaluation pauses learning. With ``eval_async`` it runs in a
separate spawned process on a snapshot of the model taken at that step
(:class:`_AsyncEvaluator`) while learning goes on; the rows, the best model and the artefact
are the same, the rows only come later (``wall_s`` when recorded, ``eval_s`` the evaluation
process's time); at the end, and after a stop, the evaluations under way are waited for.

Checkpoints: every ``checkpoint_every`` env steps and at the end. Each file is written to
``<name>.tmp`` and renamed; the model zip is written last, so a checkpoint whose zip exists is
complete. Only the newest checkpoint keeps its replay buffer (``save_replay_buffer``); older
buffers are deleted (they are large: about 0.7 GB at 1e6 transitions of 72 + 24 numbers).
``resume=True`` loads the newest checkpoint's model and replay buffer and continues its step
count to the target; the model hyperparameters (``n_envs`` among them: the replay buffer is
laid out per env) must equal the checkpoint's. A resume reseeds the RNGs with
:func:`resume_seed` of the seed and the checkpoint's step, so it is repeatable.

Interruption: SIGINT (Ctrl-C) or SIGTERM during learning stops at the end of the current env
step (or of an evaluation under way), writes a checkpoint at that step first, then the best
model's ``policy.npz``, and returns with ``TrainResult.interrupted`` set to the signal's name
(no final evaluation, unless none ran yet), so ``resume=True`` continues from there; an
evaluation that was due is run after the resume. The transition of the interrupted step is
not stored (sb3 stops before storing it). A second signal is not caught; a signal that was
ignored when training started (``SIG_IGN``) stays ignored. A signal during the last step
leaves a complete run. With ``n_envs > 1`` the env worker processes ignore both signals (a
Ctrl-C reaches the whole process group), so the stop is the same: at the end of the current
vec step, with the checkpoint; the workers end with the run.

Progress: a progress bar on a terminal (sb3's, rich), and after every evaluation one line on
stderr (flushed, so a log file shows it too): step, eval success and return, the best so far,
env steps/s and the time left at that rate. ``on_eval(row)`` is called after each evaluation
(the CLI redraws ``curve.png`` there).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import multiprocessing as mp
import os
import re
import signal
import sys
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bt_assembly.atomic import atomic_write, atomic_write_text
from bt_assembly.config import Param, check_params, did_you_mean, line_of, load_yaml
from bt_assembly.errors import BtAssemblyError, ConfigError
from bt_assembly.reader import json_loads, read_json, read_text

OBS_PER_STEP = 18
"""Numbers per history entry ``S_t = [X_e, Xdot, F_e]``; observations are (18 * l,)."""
ACT_DIM = 24

ALGOS = ("sac", "crossq")

MAX_ENVS = 256
"""Most training env processes ``n_envs`` takes."""

TRAIN_PARAMS: tuple[Param, ...] = (
    Param("algo", "str", "sac", "learning algorithm (sbx)", choices=ALGOS),
    Param("env_id", "str", "bt_assembly/Assembly-v0", "gymnasium id of the training env"),
    Param("env_kwargs", "any", None, "keyword arguments of gymnasium.make (a mapping)"),
    Param("total_steps", "int", 250_000, "env steps to train for", lo=1),
    Param("learning_rate", "float", 1e-4, "Adam learning rate (actor, critics, entropy)",
          lo=1e-12, hi=1.0),
    Param("batch_size", "int", 400, "minibatch size", lo=1),
    Param("buffer_size", "int", 1_000_000, "replay buffer capacity [transitions]", lo=1),
    Param("net_arch", "any", [400, 400, 200], "hidden layer sizes of actor and critics"),
    Param("gamma", "float", 0.99, "discount factor", lo=0.0, hi=1.0),
    Param("tau", "float", 0.005, "target network soft-update rate (SAC only)", lo=0.0, hi=1.0),
    Param("train_freq", "int", 1, "env steps between update phases", lo=1),
    Param("gradient_steps", "int", 1, "updates per phase (-1: one per env step collected in "
          "the phase, all envs counted)", lo=-1),
    Param("policy_delay", "int", 1, "critic updates per actor update", lo=1),
    Param("learning_starts", "int", 1000, "env steps of random actions before learning",
          lo=0),
    Param("ent_coef", "any", "auto", "entropy coefficient: 'auto', 'auto_<initial>' or a "
          "number > 0"),
    Param("seed", "int", 0, "seed of the networks, the replay sampling and the env (env i "
          "of n_envs: seed + i)", lo=0),
    Param("n_envs", "int", 1, "envs collecting experience: 1 in this process, more each in "
          "its own process (SubprocVecEnv, spawn)", lo=1, hi=MAX_ENVS),
    Param("eval_every", "int", 5000, "env steps between evaluations", lo=1),
    Param("eval_episodes", "int", 20, "episodes per evaluation", lo=1),
    Param("eval_async", "bool", False, "evaluate in a separate process on a snapshot of the "
          "model while learning goes on (the same evaluations, later)"),
    Param("eval_seeds_base", "int", 1_000_000, "evaluation episode i uses seed base + i",
          lo=0),
    Param("checkpoint_every", "int", 25_000, "env steps between checkpoints", lo=1),
    Param("history_len", "int", 4, "observation history length l (obs = 18 * l)", lo=1),
    Param("log_dir", "str", "tb", "TensorBoard directory (relative to the output dir)"),
    Param("save_replay_buffer", "bool", True, "keep the replay buffer with the newest "
          "checkpoint (needed for an exact resume)"),
)

# Fields that define the model; a resume must not change them.
_MODEL_FIELDS = ("algo", "env_id", "env_kwargs", "learning_rate", "batch_size", "buffer_size",
                 "net_arch", "gamma", "tau", "train_freq", "gradient_steps", "policy_delay",
                 "learning_starts", "ent_coef", "seed", "history_len", "n_envs")
# n_envs is one: the replay buffer is laid out per env (buffer_size // n_envs rows of n_envs).


def _plain(value: Any) -> Any:
    """Deep copy of YAML data as plain dicts/lists (LineDict/LineList are not dumpable)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _check_extra(v: dict[str, Any], raw: Mapping[str, Any] | None, file: str | None,
                 where: str) -> dict[str, Any]:
    """Checks of the ``any``-kind fields; returns the normalised values."""
    def err(key: str, msg: str) -> ConfigError:
        return ConfigError(msg, file=file, line=line_of(raw, key) if raw is not None else None,
                           field=f"{where}.{key}" if where else key)

    arch = v["net_arch"]
    if (isinstance(arch, (str, bytes)) or not isinstance(arch, (list, tuple)) or not arch
            or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in arch)):
        raise err("net_arch", f"{_plain(arch)!r} is not a non-empty list of positive integers")
    v["net_arch"] = tuple(int(n) for n in arch)
    kwargs = v["env_kwargs"]
    if kwargs is None:
        kwargs = {}
    if not isinstance(kwargs, Mapping) or not all(isinstance(k, str) for k in kwargs):
        raise err("env_kwargs", f"{_plain(kwargs)!r} is not a mapping of names to values")
    if "history_len" in kwargs:
        raise err("env_kwargs", "set history_len as the top-level key 'history_len' (it is "
                  "passed to the env), not in env_kwargs")
    v["env_kwargs"] = _plain(kwargs)
    ent = v["ent_coef"]
    if isinstance(ent, str):
        init = ent[5:] if ent.startswith("auto_") else ""
        try:
            ok_init = float(init) > 0 if init else False
        except ValueError:
            ok_init = False
        if ent != "auto" and not ok_init:
            raise err("ent_coef", f"{ent!r} is neither 'auto', 'auto_<initial value>' nor a "
                      f"number > 0{did_you_mean(ent, ['auto'])}")
    elif (isinstance(ent, bool) or not isinstance(ent, (int, float)) or not math.isfinite(ent)
          or ent <= 0):
        raise err("ent_coef", f"{ent!r} is neither 'auto' nor a number > 0")
    else:
        v["ent_coef"] = float(ent)
    if v["gradient_steps"] == 0:
        raise err("gradient_steps", "0 would never update; use >= 1, or -1 for one update per "
                  "env step")
    return v


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training (see :data:`TRAIN_PARAMS` for ranges and meaning).

    Defaults are the paper's: SAC, [400, 400, 200], lr 1e-4, batch 400, buffer 1e6, 2.5e5
    steps. ``net_arch`` is shared by the actor and both critics. ``tau`` is unused by CrossQ
    (it has no target networks); ``policy_delay`` is CrossQ's/SAC's actor update delay.
    """

    algo: str = "sac"
    env_id: str = "bt_assembly/Assembly-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    total_steps: int = 250_000
    learning_rate: float = 1e-4
    batch_size: int = 400
    buffer_size: int = 1_000_000
    net_arch: tuple[int, ...] = (400, 400, 200)
    gamma: float = 0.99
    tau: float = 0.005
    train_freq: int = 1
    gradient_steps: int = 1
    policy_delay: int = 1
    learning_starts: int = 1000
    ent_coef: str | float = "auto"
    seed: int = 0
    n_envs: int = 1
    eval_every: int = 5000
    eval_episodes: int = 20
    eval_async: bool = False
    eval_seeds_base: int = 1_000_000
    checkpoint_every: int = 25_000
    history_len: int = 4
    log_dir: str = "tb"
    save_replay_buffer: bool = True

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if isinstance(values["net_arch"], tuple):
            values["net_arch"] = list(values["net_arch"])
        checked = _check_extra(check_params(values, TRAIN_PARAMS, where=""), None, None, "")
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None, *, file: str | None = None,
                     where: str = "") -> TrainConfig:
        """Validates a (YAML) mapping; errors name ``file``, the line and the field."""
        checked = check_params(values, TRAIN_PARAMS, where=where, file=file)
        return cls(**_check_extra(checked, values, file, where))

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
        merged = base.to_dict() | _plain(overrides)
        return cls.from_mapping(merged, where="override")

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML/JSON-ready values."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["net_arch"] = list(self.net_arch)
        out["env_kwargs"] = _plain(self.env_kwargs)
        return out

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes`` applied (validated)."""
        return dataclasses.replace(self, **changes)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def save_yaml(self, path: str | os.PathLike[str]) -> Path:
        """Writes :meth:`to_yaml` atomically."""
        text = self.to_yaml().encode("utf-8")
        return atomic_write(Path(path), lambda fh: fh.write(text))


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced."""

    out_dir: Path
    policy_path: Path
    best_model_path: Path
    best_step: int
    best_success_rate: float | None
    best_mean_return: float
    num_timesteps: int
    resumed_from: int | None
    evals: tuple[dict[str, Any], ...]
    wall_s: float
    interrupted: str | None = None
    """The signal (``SIGINT``, ``SIGTERM``) that stopped the run early, else ``None``."""


@dataclass(frozen=True)
class Checkpoint:
    """One complete checkpoint in ``out_dir/checkpoints``."""

    step: int
    model_path: Path
    config_path: Path
    replay_path: Path | None


_CKPT_RE = re.compile(r"^step_(\d+)\.zip$")


def _ckpt_paths(ckpt_dir: Path, step: int) -> tuple[Path, Path, Path]:
    stem = ckpt_dir / f"step_{step:09d}"
    return (stem.with_name(stem.name + ".zip"), stem.with_name(stem.name + ".yaml"),
            stem.with_name(stem.name + ".replay.pkl"))


def list_checkpoints(out_dir: str | os.PathLike[str]) -> list[Checkpoint]:
    """Complete checkpoints of a training directory, oldest first."""
    ckpt_dir = Path(out_dir) / "checkpoints"
    if not ckpt_dir.is_dir():
        return []
    out = []
    for p in ckpt_dir.iterdir():
        m = _CKPT_RE.match(p.name)
        if m:
            step = int(m.group(1))
            zip_path, cfg_path, replay = _ckpt_paths(ckpt_dir, step)
            out.append(Checkpoint(step, zip_path, cfg_path, replay if replay.exists() else None))
    return sorted(out, key=lambda c: c.step)


def latest_checkpoint(out_dir: str | os.PathLike[str]) -> Checkpoint | None:
    """The newest complete checkpoint, or ``None``."""
    ckpts = list_checkpoints(out_dir)
    return ckpts[-1] if ckpts else None


def _algo_class(algo: str) -> Any:
    from sbx import SAC, CrossQ

    return {"sac": SAC, "crossq": CrossQ}[algo]


def build_env(config: TrainConfig, make_env: Callable[[], Any] | None = None) -> Any:
    """The env :func:`train` uses: ``make_env()`` if given, else
    ``gymnasium.make(config.env_id, history_len=config.history_len, **config.env_kwargs)``
    with its spaces checked against ``(18 * history_len,)`` and ``(24,)``.

    Ids under ``bt_assembly/`` are registered by importing :mod:`bt_assembly.learn.envs`
    first; other ids must be registered already or written ``module:EnvId``.
    """
    import gymnasium

    if make_env is not None:
        return make_env()
    env_id = config.env_id
    if env_id.startswith("bt_assembly/") and env_id not in gymnasium.registry:
        import bt_assembly.learn.envs  # noqa: F401  (registers the bt_assembly/ ids)
    if ":" not in env_id and env_id not in gymnasium.registry:
        raise ConfigError(f"environment {env_id!r} is not registered"
                          f"{did_you_mean(env_id, gymnasium.registry.keys())}; import the "
                          "module that registers it, or write 'module:EnvId'", field="env_id")
    env = gymnasium.make(env_id, history_len=config.history_len, **config.env_kwargs)
    want = (OBS_PER_STEP * config.history_len,)
    if tuple(env.observation_space.shape or ()) != want:
        env.close()
        raise ConfigError(f"env {env_id!r} has observation shape {env.observation_space.shape},"
                          f" expected {want} (18 * history_len {config.history_len})",
                          field="env_id")
    if tuple(env.action_space.shape or ()) != (ACT_DIM,):
        env.close()
        raise ConfigError(f"env {env_id!r} has action shape {env.action_space.shape}, "
                          f"expected ({ACT_DIM},)", field="env_id")
    return env


_build_env = build_env  # the name bt_assembly.learn.cli imports


class _EnvFactory:
    """Builds one training env in a :class:`SubprocVecEnv` worker process (picklable: the
    config and ``make_env``, which must then be a module-level function or class).

    The worker ignores SIGINT and SIGTERM: a Ctrl-C reaches the whole process group, and the
    main process must be able to finish its step and write its checkpoint; a worker ends
    when the main process closes the VecEnv or its pipe (the main process died)."""

    def __init__(self, config: TrainConfig, make_env: Callable[[], Any] | None) -> None:
        self.config = config
        self.make_env = make_env

    def __call__(self) -> Any:
        from stable_baselines3.common.monitor import Monitor

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        return Monitor(build_env(self.config, self.make_env))


def build_vec_env(config: TrainConfig, make_env: Callable[[], Any] | None = None) -> Any:
    """``config.n_envs`` training envs (:func:`build_env` each), every one in its own
    spawned process (stable-baselines3's ``SubprocVecEnv``). One vec step is one env step of
    each env; the model seeds env ``i`` with ``seed + i`` (sb3's ``VecEnv.seed``)."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return SubprocVecEnv([_EnvFactory(config, make_env) for _ in range(config.n_envs)],
                         start_method="spawn")


def resume_seed(seed: int, step: int) -> int:
    """The seed a resumed run reseeds its RNGs with (the networks' noise, the replay sampling,
    env ``i`` with this + i): derived from the config seed and the checkpoint's step count
    (numpy ``SeedSequence``), so resuming the same checkpoint twice gives the same run."""
    return int(np.random.SeedSequence([seed, step]).generate_state(1)[0] % 2**31)


def _new_model(config: TrainConfig, env: Any, tb_dir: Path) -> Any:
    kwargs: dict[str, Any] = dict(
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=config.gamma, train_freq=config.train_freq,
        gradient_steps=config.gradient_steps, policy_delay=config.policy_delay,
        ent_coef=config.ent_coef, policy_kwargs={"net_arch": list(config.net_arch)},
        tensorboard_log=str(tb_dir), seed=config.seed, verbose=0)
    if config.algo == "sac":
        kwargs["tau"] = config.tau
    return _algo_class(config.algo)("MlpPolicy", env, **kwargs)


def _mean_or_none(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def evaluate(model: Any, env: Any, episodes: int, seeds_base: int,
             max_steps: int = 100_000) -> dict[str, Any]:
    """Runs ``episodes`` deterministic episodes (episode ``i`` reset with seed
    ``seeds_base + i``). Returns ``success_rate`` (``None`` if the env never reports
    ``info["is_success"]``), ``mean_return``, ``std_return`` and ``episodes``.

    An episode that has not ended after ``max_steps`` steps raises :class:`BtAssemblyError`
    (the env must be time-limited). A reset whose info already holds ``is_success`` is an
    episode that ended before any decision: it counts with return 0 and is not stepped.
    """
    returns: list[float] = []
    successes: list[float] = []
    for i in range(episodes):
        obs, info = env.reset(seed=seeds_base + i)
        total = 0.0
        if "is_success" in info:  # the episode ended at reset, before any decision
            returns.append(total)
            successes.append(float(bool(info["is_success"])))
            continue
        for _ in range(max_steps):
            action, _ = model.predict(obs, deterministic=True)
            obs, rew, terminated, truncated, info = env.step(action)
            total += float(rew)
            if terminated or truncated:
                break
        else:
            raise BtAssemblyError(f"evaluation episode {i} did not end within {max_steps} "
                                  "steps; the env must terminate or truncate (TimeLimit)")
        returns.append(total)
        if "is_success" in info:
            successes.append(float(bool(info["is_success"])))
    if successes and len(successes) != len(returns):
        raise BtAssemblyError(f"the env reported info['is_success'] at the end of only "
                              f"{len(successes)} of {len(returns)} evaluation episodes")
    return {"success_rate": _mean_or_none(successes), "mean_return": float(np.mean(returns)),
            "std_return": float(np.std(returns)), "episodes": episodes}


_EVAL_WORKER: dict[str, Any] = {}
"""The evaluation process's config and env (:class:`_AsyncEvaluator`)."""


def _eval_worker_init(config: TrainConfig, make_env: Callable[[], Any] | None) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):  # the learner handles them (see _EnvFactory)
        signal.signal(sig, signal.SIG_IGN)
    _EVAL_WORKER["config"] = config
    _EVAL_WORKER["env"] = build_env(config, make_env)


def _eval_worker_run(model_zip: str) -> tuple[dict[str, Any], float]:
    cfg: TrainConfig = _EVAL_WORKER["config"]
    t0 = time.perf_counter()
    model = _algo_class(cfg.algo).load(model_zip)
    res = evaluate(model, _EVAL_WORKER["env"], cfg.eval_episodes, cfg.eval_seeds_base)
    return res, round(time.perf_counter() - t0, 3)


class _AsyncEvaluator:
    """``eval_async``: evaluations in one spawned process with its own eval env, each on a
    snapshot of the model (``out_dir/eval_snapshots/step_<N>.zip``, written atomically when
    the evaluation falls due), while learning goes on. The snapshot has the parameters the
    in-process evaluation would have used and :func:`evaluate` is deterministic, so the
    results are the same; they come back later and are taken in step order. At most
    :data:`MAX_IN_FLIGHT` evaluations are under way: one more falling due waits for the
    oldest. A snapshot that scores best becomes ``best_model.zip`` (renamed), the others are
    deleted."""

    MAX_IN_FLIGHT = 2

    def __init__(self, config: TrainConfig, make_env: Callable[[], Any] | None,
                 out_dir: Path) -> None:
        import shutil
        from concurrent.futures import ProcessPoolExecutor

        self.dir = out_dir / "eval_snapshots"
        shutil.rmtree(self.dir, ignore_errors=True)  # a killed run's leftovers
        self.dir.mkdir(parents=True)
        self.pending: deque[tuple[int, Path, Any]] = deque()
        self.executor = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"),
                                            initializer=_eval_worker_init,
                                            initargs=(config, make_env))

    def submit(self, model: Any, step: int) -> None:
        snap = self.dir / f"step_{step:09d}.zip"
        atomic_write(snap, model.save)
        self.pending.append((step, snap, self.executor.submit(_eval_worker_run, str(snap))))

    def results(self, block: bool, keep: int = 0
                ) -> Iterator[tuple[int, dict[str, Any], float, Path]]:
        """The finished evaluations, oldest first, as ``(step, result, eval_s, snapshot)``:
        those done already, or with ``block`` all but the ``keep`` newest (waiting)."""
        from concurrent.futures.process import BrokenProcessPool

        while len(self.pending) > keep and (block or self.pending[0][2].done()):
            step, snap, fut = self.pending.popleft()
            try:
                res, eval_s = fut.result()
            except BrokenProcessPool:
                raise BtAssemblyError(f"the evaluation process died while evaluating step "
                                      f"{step}") from None
            yield step, res, eval_s, snap

    def close(self) -> None:
        import shutil

        self.executor.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self.dir, ignore_errors=True)


def _score(success: float | None, ret: float) -> tuple[float, float]:
    return (success if success is not None else -1.0, ret)


def _make_callback(config: TrainConfig, out_dir: Path, eval_env: Any, state: dict[str, Any],
                   evaluator: _AsyncEvaluator | None = None):
    from stable_baselines3.common.callbacks import BaseCallback

    class _EvalCheckpoint(BaseCallback):
        """Evaluation and checkpoints at the start of each rollout (after the previous
        rollout's transitions are stored and its updates done). With ``evaluator`` the
        evaluation is only started there, and finished ones are recorded there."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.next_eval = 0
            self.next_ckpt = 0
            self.last_eval_step = -1
            self.last_ckpt_step = -1
            self.warned_success = False

        def _on_training_start(self) -> None:
            n = self.model.num_timesteps
            # The next evaluation follows the last one logged up to the checkpoint, so a run
            # stopped right at an evaluation step still gets it when it resumes (rows past
            # the checkpoint, from a run killed before it could write one, are redone).
            logged = max((s for s in state.get("logged_steps", ()) if s <= n), default=0)
            self.next_eval = (logged // config.eval_every + 1) * config.eval_every
            if n == 0 and "init" in state:  # a warm start: evaluate the initial policy too
                self.next_eval = 0
            self.next_ckpt = (n // config.checkpoint_every + 1) * config.checkpoint_every

        def _on_rollout_start(self) -> None:
            n = self.model.num_timesteps
            self.collect(block=False)
            if n >= self.next_eval:
                self.start_eval()
                self.next_eval = (n // config.eval_every + 1) * config.eval_every
            if n >= self.next_ckpt:
                self.save_checkpoint()
                self.next_ckpt = (n // config.checkpoint_every + 1) * config.checkpoint_every

        def _on_step(self) -> bool:
            return state.get("stop") is None

        def run_eval(self) -> None:
            """Evaluates the model now and records the result (with ``evaluator``: after
            every evaluation still under way)."""
            self.start_eval()
            self.collect(block=True)

        def start_eval(self) -> None:
            n = self.model.num_timesteps
            if evaluator is None:
                t0 = time.perf_counter()
                res = evaluate(self.model, eval_env, config.eval_episodes,
                               config.eval_seeds_base)
                self.record_eval(n, res, round(time.perf_counter() - t0, 3), None)
                return
            self.collect(block=True, keep=evaluator.MAX_IN_FLIGHT - 1)
            evaluator.submit(self.model, n)
            self.last_eval_step = n

        def collect(self, block: bool, keep: int = 0) -> None:
            """Records the evaluations that came back (``block``: waits for all but the
            ``keep`` newest)."""
            if evaluator is not None:
                for step, res, eval_s, snap in evaluator.results(block, keep):
                    self.record_eval(step, res, eval_s, snap)

        def record_eval(self, n: int, res: dict[str, Any], eval_s: float,
                        snapshot: Path | None) -> None:
            """One evaluation's row, TensorBoard values, best model and progress line;
            ``snapshot``: the evaluated model's zip (else the live model is the one)."""
            if res["success_rate"] is None and not self.warned_success:
                warnings.warn("the env does not report info['is_success'] at episode end; "
                              "success rates are not recorded and the best model is chosen "
                              "by mean return", stacklevel=2)
                self.warned_success = True
            row = {"step": int(n), **res, "eval_s": eval_s,
                   "wall_s": round(time.perf_counter() - state["t_start"], 3)}
            with open(out_dir / "eval.jsonl", "a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
            state["evals"].append(row)
            if res["success_rate"] is not None:
                self.logger.record("eval/success_rate", res["success_rate"])
            self.logger.record("eval/mean_return", res["mean_return"])
            self.logger.dump(n)
            best = state.get("best")
            if best is None or (_score(res["success_rate"], res["mean_return"])
                                > _score(best["success_rate"], best["mean_return"])):
                if snapshot is None:
                    atomic_write(out_dir / "best_model.zip", self.model.save)  # type: ignore[arg-type]
                else:
                    os.replace(snapshot, out_dir / "best_model.zip")
                state["best"] = {"step": int(n), "success_rate": res["success_rate"],
                                 "mean_return": res["mean_return"]}
                text = json.dumps(state["best"]).encode()
                atomic_write(out_dir / "best.json", lambda fh: fh.write(text))
            elif snapshot is not None:
                snapshot.unlink()
            if evaluator is None:
                self.last_eval_step = n
            _progress_line(row, state, config.total_steps)
            hook = state.get("on_eval")
            if hook is not None and state.get("stop") is None:
                try:
                    hook(row)
                except Exception as exc:  # noqa: BLE001 - a plot must not end the training
                    warnings.warn(f"on_eval hook failed at step {n}: {exc}", stacklevel=2)

        def save_checkpoint(self) -> None:
            n = self.model.num_timesteps
            ckpt_dir = out_dir / "checkpoints"
            ckpt_dir.mkdir(exist_ok=True)
            zip_path, cfg_path, replay_path = _ckpt_paths(ckpt_dir, n)
            if config.save_replay_buffer:
                atomic_write(replay_path, self.model.save_replay_buffer)  # type: ignore[attr-defined]
            state["config"].save_yaml(cfg_path)
            atomic_write(zip_path, self.model.save)  # type: ignore[arg-type]
            for old in list_checkpoints(out_dir):
                if old.step != n and old.replay_path is not None:
                    old.replay_path.unlink()
            self.last_ckpt_step = n

    return _EvalCheckpoint()


def _progress_line(row: Mapping[str, Any], state: Mapping[str, Any], target: int) -> None:
    """One flushed stderr line per evaluation (readable in a log file, unlike a bar)."""
    n = int(row["step"])
    start = int(state.get("start_step", 0))
    wall = float(row["wall_s"])
    rate = (n - start) / wall if wall > 0 and n > start else 0.0
    left = f"{(target - n) / rate / 60.0:.0f} min left" if rate > 0 and n < target else ""
    best = state.get("best") or {}
    succ = row["success_rate"]
    sys.stderr.write(
        f"[train] step {n}/{target}: eval success "
        f"{'-' if succ is None else format(succ, '.2f')}, return {row['mean_return']:.1f}; "
        f"best {best.get('mean_return', float('nan')):.1f} at {best.get('step', '-')}; "
        f"{rate:.1f} env steps/s{'; ' + left if left else ''}\n")
    sys.stderr.flush()


class _StopOnSignal:
    """Within ``with``: SIGINT and SIGTERM set ``state["stop"]`` to the signal's name instead
    of killing the process (the callback then ends learning); the previous handlers come
    back after the first signal and on exit. Does nothing outside the main thread."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, state: dict[str, Any]) -> None:
        self.state = state
        self.previous: dict[int, Any] = {}

    def _handler(self, signum: int, frame: Any) -> None:
        self.state["stop"] = signal.Signals(signum).name
        sys.stderr.write(f"[train] {self.state['stop']}: stopping after this step and "
                         "writing a checkpoint (send it again to abort)\n")
        sys.stderr.flush()
        self._restore()

    def _restore(self) -> None:
        for sig, old in self.previous.items():
            signal.signal(sig, old)
        self.previous = {}

    def __enter__(self) -> _StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                if signal.getsignal(sig) is signal.SIG_IGN:
                    continue  # e.g. SIGINT of a job started with '&': keep ignoring it
                self.previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        self._restore()


def _check_resume(config: TrainConfig, ckpt: Checkpoint) -> None:
    saved = TrainConfig.from_yaml(ckpt.config_path).to_dict()
    now = config.to_dict()
    diff = [k for k in _MODEL_FIELDS if saved[k] != now[k]]
    if diff:
        shown = ", ".join(f"{k}: {saved[k]!r} -> {now[k]!r}" for k in diff)
        raise ConfigError(f"cannot resume with changed model hyperparameters ({shown}); "
                          "use the checkpoint's values or start a new run",
                          file=str(ckpt.config_path))


def train(config: TrainConfig, out_dir: str | os.PathLike[str], steps: int | None = None,
          resume: bool = False, progress: bool = True,
          make_env: Callable[[], Any] | None = None,
          on_eval: Callable[[dict[str, Any]], None] | None = None,
          init: str | os.PathLike[str] | None = None) -> TrainResult:
    """Trains (or, with ``resume``, continues) a residual policy into ``out_dir``.

    Args:
        config: the hyperparameters.
        out_dir: output directory (module docstring); created if missing. Without
            ``resume`` it must not already hold a run.
        steps: the total env-step target, overriding ``config.total_steps``; on resume the
            run continues from the checkpoint's step count up to it.
        resume: continue from the newest checkpoint (model and replay buffer).
        progress: show a progress bar (tqdm/rich, through sb3).
        make_env: a factory ``() -> gymnasium.Env`` used instead of
            ``gymnasium.make(config.env_id, history_len=config.history_len,
            **config.env_kwargs)``; called for the evaluation env and each training env
            (with ``n_envs > 1`` in the worker processes: it must then be picklable, a
            module-level function or class).
        on_eval: called with each evaluation's row (as written to ``eval.jsonl``).
        init: a compact policy artefact (``.npz``) whose actor the new model starts from
            (:mod:`bt_assembly.learn.warm_start`; critics and entropy start fresh). The run
            then also evaluates at step 0, i.e. the artefact itself, and writes
            ``init.json`` (the file, its sha256, the fit check). Not with ``resume``.

    Returns a :class:`TrainResult`; ``out_dir/policy.npz`` is the best model's compact
    artefact.
    """
    from bt_assembly.learn.artefact import export_actor

    t_start = time.perf_counter()
    out = Path(out_dir)
    target = int(steps) if steps is not None else config.total_steps
    cfg = config.replace(total_steps=target)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = latest_checkpoint(out)
    if resume and init is not None:
        raise ConfigError("--init starts a new run from a policy; --resume continues a run "
                          "from its checkpoint: give one of them", field="init")
    if resume:
        if ckpt is None:
            raise FileNotFoundError(f"{out}: no checkpoint to resume from "
                                    f"(expected {out / 'checkpoints'}/step_<N>.zip)")
        _check_resume(cfg, ckpt)
    elif ckpt is not None or (out / "eval.jsonl").exists():
        raise FileExistsError(f"{out} already holds a training run; pass resume=True to "
                              "continue it or choose another directory")
    logged_steps = ([int(r["step"]) for r in read_eval_log(out / "eval.jsonl", True)]
                    if resume and (out / "eval.jsonl").exists() else [])
    cfg.save_yaml(out / "config.yaml")
    tb_dir = out / cfg.log_dir if not os.path.isabs(cfg.log_dir) else Path(cfg.log_dir)

    if cfg.n_envs == 1:
        env = build_env(cfg, make_env)
        try:
            eval_env = build_env(cfg, make_env)
        except BaseException:
            env.close()
            raise
    else:  # the in-process eval env first: a bad env id or shape fails before any spawn
        eval_env = build_env(cfg, make_env)
        try:
            env = build_vec_env(cfg, make_env)
        except BaseException:
            eval_env.close()
            raise
    state: dict[str, Any] = {"t_start": t_start, "evals": [], "config": cfg,
                             "on_eval": on_eval, "stop": None, "logged_steps": logged_steps}
    if (out / "best.json").exists():
        state["best"] = read_json(out / "best.json")
    evaluator: _AsyncEvaluator | None = None
    try:
        if resume:
            assert ckpt is not None
            model = _algo_class(cfg.algo).load(ckpt.model_path, env=env,
                                               tensorboard_log=str(tb_dir))
            if ckpt.replay_path is not None:
                model.load_replay_buffer(ckpt.replay_path)
            else:
                warnings.warn(f"{ckpt.model_path}: no replay buffer saved; resuming with an "
                              "empty buffer", stacklevel=2)
            resumed_from: int | None = int(model.num_timesteps)
            # Reseeded (networks' noise, replay sampling, each env at its next reset): the
            # same checkpoint resumes the same way. A fresh run is seeded by the model.
            model.set_random_seed(resume_seed(cfg.seed, int(model.num_timesteps)))
        else:
            model = _new_model(cfg, env, tb_dir)
            resumed_from = None
            if init is not None:
                state["init"] = _warm_start(model, init, cfg, eval_env, out)
        if cfg.eval_async:
            evaluator = _AsyncEvaluator(cfg, make_env, out)
        cb = _make_callback(cfg, out, eval_env, state, evaluator)
        state["start_step"] = int(model.num_timesteps)
        remaining = target - int(model.num_timesteps)
        if remaining > 0:
            with warnings.catch_warnings(), _StopOnSignal(state):
                warnings.filterwarnings("ignore", message="rich is experimental")
                model.learn(total_timesteps=remaining, callback=cb, progress_bar=progress,
                            reset_num_timesteps=resumed_from is None, tb_log_name="run")
        else:  # already at the target: no learning, but the callback needs its model
            from stable_baselines3.common.logger import configure

            model.set_logger(configure(str(tb_dir / "run_1"), ["tensorboard"]))
            cb.init_callback(model)
        n = int(model.num_timesteps)
        # A signal during the last step changes nothing: the run is complete.
        stopped = state["stop"] if n < target else None
        state["stop"] = stopped
        newest = latest_checkpoint(out)
        if stopped is not None and (newest is None or newest.step != n):
            cb.save_checkpoint()  # first: a SIGKILL may follow a SIGTERM soon
        cb.collect(block=True)  # the evaluations under way (eval_async)
        if cb.last_eval_step != n and ((remaining > 0 and stopped is None)
                                       or "best" not in state):
            cb.run_eval()
        newest = latest_checkpoint(out)
        if newest is None or newest.step != n:
            cb.save_checkpoint()
        best = state["best"]
        best_model = _algo_class(cfg.algo).load(out / "best_model.zip")
        meta = {"train_config": cfg.to_dict(), "best": best, "env_id": cfg.env_id,
                "history_len": cfg.history_len,
                "observation_scaling": _observation_scaling(eval_env)}
        if "init" in state:
            meta["init"] = state["init"]
        action_mode = getattr(getattr(eval_env, "unwrapped", eval_env), "action_mode", None)
        if action_mode is not None:  # read by bt_assembly.learn.runtime
            meta["action_mode"] = action_mode
        policy_path = export_actor(best_model, out / "policy.npz", meta)
    finally:
        if evaluator is not None:
            evaluator.close()
        env.close()
        eval_env.close()
    return TrainResult(out_dir=out, policy_path=policy_path,
                       best_model_path=out / "best_model.zip", best_step=int(best["step"]),
                       best_success_rate=best["success_rate"],
                       best_mean_return=float(best["mean_return"]), num_timesteps=n,
                       resumed_from=resumed_from, evals=tuple(state["evals"]),
                       wall_s=time.perf_counter() - t_start, interrupted=stopped)


def _warm_start(model: Any, init: str | os.PathLike[str], cfg: TrainConfig, eval_env: Any,
                out: Path) -> dict[str, Any]:
    """Starts ``model``'s actor from the artefact ``init`` (its normalisation data collected on
    ``eval_env``, episodes seeded from the config seed) and writes ``out/init.json``."""
    from bt_assembly.learn.warm_start import warm_start

    seed = int(np.random.SeedSequence([cfg.seed, 1]).generate_state(1)[0] % 2**31)
    record = warm_start(model, init, eval_env, history_len=cfg.history_len,
                        observation_scaling=_observation_scaling(eval_env), seed=seed)
    text = json.dumps(record, indent=1).encode()
    atomic_write(out / "init.json", lambda fh: fh.write(text))
    return record


def _observation_scaling(env: Any) -> Any:
    """How the env scales observations, recorded in the artefact's meta so a deployment can
    check it feeds the policy the same way: ``env.unwrapped.observation_scaling()`` if the env
    provides it; for this package's envs, ``bt_assembly.skills.obs.SCALE`` and the
    observation bounds; else ``None``."""
    base = getattr(env, "unwrapped", env)
    fn = getattr(base, "observation_scaling", None)
    if callable(fn):
        return _plain(fn())
    if type(base).__module__.startswith("bt_assembly."):
        from bt_assembly.skills.obs import SCALE

        space = env.observation_space
        return {"source": "bt_assembly.skills.obs.SCALE (sample / SCALE, then clipped)",
                "scale": np.asarray(SCALE, float).tolist(),
                "clip": [float(np.min(space.low)), float(np.max(space.high))]}
    return None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def read_eval_log(eval_jsonl: str | os.PathLike[str],
                  drop_torn_tail: bool = False) -> list[dict[str, Any]]:
    """The rows of an ``eval.jsonl``; a malformed line raises :class:`ConfigError` (a
    ``ValueError``) naming file and line. With ``drop_torn_tail`` a malformed *last* line (a
    crash while it was written) is instead removed from the file, with a warning."""
    p = os.fspath(eval_jsonl)
    lines = read_text(p, "eval log").splitlines()
    last = max((i for i, line in enumerate(lines, 1) if line.strip()), default=0)
    rows = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json_loads(line, p, i)
        except json.JSONDecodeError:
            row = None
        if not isinstance(row, dict) or "step" not in row or "mean_return" not in row:
            if drop_torn_tail and i == last:
                warnings.warn(f"{p}:{i}: dropping a torn last line", stacklevel=2)
                atomic_write_text(p, "".join(f"{x}\n" for x in lines[:i - 1]))
                break
            reason = ("not a JSON line" if row is None
                      else "expected an object with 'step' and 'mean_return'")
            raise ConfigError(reason, file=p, line=i)
        succ = row.get("success_rate")
        if isinstance(row["step"], bool) or not isinstance(row["step"], int) \
                or not _is_number(row["mean_return"]) \
                or not (succ is None or _is_number(succ)):
            raise ConfigError("'step' must be an integer, 'mean_return' a number and "
                              "'success_rate' a number or null", file=p, line=i)
        rows.append(row)
    return rows


def plot_training_curve(eval_jsonl: str | os.PathLike[str], out_png: str | os.PathLike[str],
                        nominal_success: float | None = None,
                        nominal_return: float | None = None) -> Path:
    """Success rate and mean return of one run's evaluations against env steps (PNG).

    ``nominal_success`` (a rate in [0, 1]) and ``nominal_return`` draw the nominal
    controller's values on the same seeds as horizontal lines."""
    return plot_training_curves({"residual policy (eval)": eval_jsonl}, out_png,
                                nominal_success, nominal_return)


def plot_training_curves(runs: Mapping[str, str | os.PathLike[str]],
                         out_png: str | os.PathLike[str], nominal_success: float | None = None,
                         nominal_return: float | None = None) -> Path:
    """Several runs' evaluations (``{label: eval.jsonl}``) on one figure: success rate [%] and
    mean return against env steps, with the nominal's values as dashed lines. Compare runs
    only when they evaluated the same seeds. Uses matplotlib's Agg canvas directly (no
    pyplot, no backend change); written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not runs:
        raise ValueError("no runs to plot")
    logs = {}
    for label, path in runs.items():
        rows = sorted(read_eval_log(path), key=lambda r: r["step"])
        if not rows:
            raise ValueError(f"{os.fspath(path)}: no evaluations to plot")
        logs[label] = rows
    fig = Figure(figsize=(7, 5.5), dpi=100)
    FigureCanvasAgg(fig)
    ax_s, ax_r = fig.subplots(2, 1, sharex=True)
    for label, rows in logs.items():
        succ = [(r["step"], 100.0 * r["success_rate"]) for r in rows
                if r.get("success_rate") is not None]
        if succ:
            ax_s.plot(*zip(*succ, strict=True), marker="o", markersize=3, label=label)
        ax_r.plot([r["step"] for r in rows], [r["mean_return"] for r in rows], marker="o",
                  markersize=3, label=label)
    for ax, value in ((ax_s, None if nominal_success is None else 100.0 * nominal_success),
                      (ax_r, nominal_return)):
        if value is not None:
            ax.axhline(value, color="k", linestyle="--", label="nominal controller")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize="small")
    ax_s.set_ylabel("success rate [%]")
    ax_s.set_ylim(-2, 102)
    ax_r.set_ylabel("mean return")
    ax_r.set_xlabel("env steps")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    data = buf.getvalue()
    return atomic_write(Path(out_png), lambda fh: fh.write(data))
