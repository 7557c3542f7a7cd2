"""Training the residual policy with sbx (SAC, as the paper; or CrossQ).

:class:`~bt_assembly.learn.train_config.TrainConfig` holds every hyperparameter as a flat typed
field and loads from YAML through :mod:`bt_assembly.config` (errors name file, line and field;
unknown keys get "did you mean"). :func:`train` runs one training into an output directory::

    out_dir/
      config.yaml           the resolved config (total_steps = the step target of this call)
      eval.jsonl            one line per evaluation: step, success_rate, mean_return, ...
      best_model.zip        the sbx model with the best evaluation so far (as the paper keeps)
      best.json             step, success_rate and mean_return of that evaluation
      policy.npz            the compact actor artefact of the best model (artefact.py)
      checkpoints/          step_<N>.zip (model), step_<N>.yaml (config), step_<N>.replay.pkl
      tb/                   TensorBoard logs (``log_dir``)

Experience collection: ``n_envs`` envs. With 1 (the default, and the presets') the env runs
in this process, stepped by the learner itself (no worker process). With more, each
runs in its own spawned process (SB3's ``SubprocVecEnv``,
:func:`~bt_assembly.learn.train_envs.build_vec_env`) and sbx's SAC/CrossQ steps them together:
one vec step stores ``n_envs`` transitions. Env ``i`` is seeded ``seed + i``. Every count is
in env steps of all envs together (``total_steps``, ``eval_every``, ``checkpoint_every``, the
step numbers in files and lines), which advance by ``n_envs`` at a time, so a target that is
not a multiple of ``n_envs`` is passed by up to ``n_envs - 1``. ``train_freq`` counts vec
steps and ``gradient_steps`` updates per phase, as in SB3: ``gradient_steps: 1`` with
``n_envs: 2`` does one update per two env steps; ``-1`` keeps one update per env step.

Evaluation: every ``eval_every`` env steps (and once at the end) ``eval_episodes`` episodes run
with the deterministic policy on a separate env instance, episode ``i`` reset with seed
``eval_seeds_base + i`` (the same set every time). Success is ``info["is_success"]`` of the
last step of each episode. The best model is the one with the highest success rate, ties
broken by the mean return (by the mean return alone if the env reports no ``is_success``).
In-process (the default) the evaluation pauses learning. With ``eval_async`` it runs in a
separate spawned process on a snapshot of the model taken at that step
(:class:`~bt_assembly.learn.evaluation.AsyncEvaluator`) while learning goes on; the rows, the
best model and the artefact are the same, the rows only come later (``wall_s`` when recorded,
``eval_s`` the evaluation process's time); at the end, and after a stop, the evaluations under
way are waited for.

Checkpoints: every ``checkpoint_every`` env steps and at the end. Each file is written to
``<name>.tmp`` and renamed; the model zip is written last, so a checkpoint whose zip exists is
complete. Only the newest checkpoint keeps its replay buffer (``save_replay_buffer``); older
buffers are deleted (they are large: about 0.7 GB at 1e6 transitions of 72 + 24 numbers).
``resume=True`` loads the newest checkpoint's model and replay buffer and continues its step
count to the target; the model hyperparameters (``n_envs`` among them: the replay buffer is
laid out per env) must equal the checkpoint's. A resume reseeds the RNGs with
:func:`~bt_assembly.learn.checkpoints.resume_seed` of the seed and the checkpoint's step, so
it is repeatable.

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

This module holds :func:`train`, which puts the parts together: the config
(:mod:`~bt_assembly.learn.train_config`), the envs (:mod:`~bt_assembly.learn.train_envs`), the
evaluations (:mod:`~bt_assembly.learn.evaluation`), the callback and the signal stop
(:mod:`~bt_assembly.learn.callbacks`), the checkpoint store
(:mod:`~bt_assembly.learn.checkpoints`), the warm start (:mod:`~bt_assembly.learn.warm_start`)
and the evaluation log and curves (:mod:`~bt_assembly.learn.curves`).
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.atomic import atomic_write
from bt_assembly.errors import ConfigError
from bt_assembly.learn.checkpoints import (
    check_resume,
    derived_seed,
    latest_checkpoint,
    resume_seed,
)
from bt_assembly.learn.curves import read_eval_log
from bt_assembly.learn.evaluation import AsyncEvaluator
from bt_assembly.learn.train_config import TrainConfig, algo_class, to_plain
from bt_assembly.learn.train_envs import build_env, build_vec_env, learner_env
from bt_assembly.reader import read_json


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


def _open_two(first: Callable[[], Any], second: Callable[[], Any]) -> tuple[Any, Any]:
    """``(first(), second())`` for two env factories, in that order; when ``second`` raises,
    the env ``first`` made is closed before the error goes on."""
    a = first()
    try:
        b = second()
    except BaseException:
        a.close()
        raise
    return a, b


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
        if config.critic_layer_norm:
            kwargs["policy_kwargs"]["layer_norm"] = True
    return algo_class(config.algo)("MlpPolicy", env, **kwargs)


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

    if resume and init is not None:  # before anything is created or loaded
        raise ConfigError("--init starts a new run from a policy; --resume continues a run "
                          "from its checkpoint: give one of them", field="init")
    t_start = time.perf_counter()
    out = Path(out_dir)
    target = int(steps) if steps is not None else config.total_steps
    cfg = config.replace(total_steps=target)
    out.mkdir(parents=True, exist_ok=True)
    ckpt = latest_checkpoint(out)
    if resume:
        if ckpt is None:
            raise FileNotFoundError(f"{out}: no checkpoint to resume from "
                                    f"(expected {out / 'checkpoints'}/step_<N>.zip)")
        check_resume(cfg, ckpt)
    elif ckpt is not None or (out / "eval.jsonl").exists():
        raise FileExistsError(f"{out} already holds a training run; pass resume=True to "
                              "continue it or choose another directory")
    logged_steps = ([int(r["step"]) for r in read_eval_log(out / "eval.jsonl", True)]
                    if resume and (out / "eval.jsonl").exists() else [])
    cfg.save_yaml(out / "config.yaml")
    tb_dir = out / cfg.log_dir if not os.path.isabs(cfg.log_dir) else Path(cfg.log_dir)

    if cfg.n_envs == 1:
        env, eval_env = _open_two(lambda: learner_env(build_env(cfg, make_env), cfg),
                                  lambda: build_env(cfg, make_env))
    else:  # the in-process eval env first: a bad env id or shape fails before any spawn
        eval_env, env = _open_two(lambda: build_env(cfg, make_env),
                                  lambda: build_vec_env(cfg, make_env))
    state: dict[str, Any] = {"t_start": t_start, "evals": [], "config": cfg,
                             "on_eval": on_eval, "stop": None, "logged_steps": logged_steps}
    if (out / "best.json").exists():
        state["best"] = read_json(out / "best.json")
    evaluator: AsyncEvaluator | None = None
    try:
        if resume:
            assert ckpt is not None
            model = algo_class(cfg.algo).load(ckpt.model_path, env=env,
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
            evaluator = AsyncEvaluator(cfg, make_env, out)
        from bt_assembly.learn.callbacks import StopOnSignal, make_callback  # imports sb3

        cb = make_callback(cfg, out, eval_env, state, evaluator)
        state["start_step"] = int(model.num_timesteps)
        remaining = target - int(model.num_timesteps)
        if remaining > 0:
            with warnings.catch_warnings(), StopOnSignal(state):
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
            cb.checkpoints.save()  # first: a SIGKILL may follow a SIGTERM soon
        cb.evals.collect(block=True)  # the evaluations under way (eval_async)
        if cb.evals.last_step != n and ((remaining > 0 and stopped is None)
                                        or "best" not in state):
            cb.evals.run()
        newest = latest_checkpoint(out)
        if newest is None or newest.step != n:
            cb.checkpoints.save()
        best = state["best"]
        best_model = algo_class(cfg.algo).load(out / "best_model.zip")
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


WARM_START_STREAM = 1
"""The :func:`~bt_assembly.learn.checkpoints.derived_seed` stream of a warm start's episodes."""


def _warm_start(model: Any, init: str | os.PathLike[str], cfg: TrainConfig, eval_env: Any,
                out: Path) -> dict[str, Any]:
    """Starts ``model``'s actor from the artefact ``init`` (its normalisation data collected on
    ``eval_env``, episodes seeded from the config seed) and writes ``out/init.json``."""
    from bt_assembly.learn.warm_start import warm_start

    seed = derived_seed(cfg.seed, WARM_START_STREAM)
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
        return to_plain(fn())
    if type(base).__module__.startswith("bt_assembly."):
        from bt_assembly.skills.obs import SCALE

        space = env.observation_space
        return {"source": "bt_assembly.skills.obs.SCALE (sample / SCALE, then clipped)",
                "scale": np.asarray(SCALE, float).tolist(),
                "clip": [float(np.min(space.low)), float(np.max(space.high))]}
    return None


__all__ = ["TrainResult", "train"]
