"""What runs inside ``model.learn``: evaluations, checkpoints and the signal stop, on
stable-baselines3's callback classes.

:func:`make_callback` builds the :class:`TrainingCallbacks` of a training, a
:class:`~stable_baselines3.common.callbacks.CallbackList` of three, run in this order at the
start of each rollout (after the previous rollout's transitions are stored and its updates
done) and at each env step:

:class:`Evaluations`   an :class:`~stable_baselines3.common.callbacks.EvalCallback`: records the
                       evaluations that came back and starts the one that fell due
                       (:func:`~bt_assembly.learn.evaluation.evaluate`, or an
                       :class:`~bt_assembly.learn.evaluation.AsyncEvaluator`). Each appends its
                       row to ``eval.jsonl``, logs to TensorBoard, keeps the best model
                       (``best_model.zip``, ``best.json``: highest success rate, ties broken by
                       the mean return), prints one progress line on stderr and calls
                       ``state["on_eval"]``;
:class:`Checkpoints`   a :class:`~stable_baselines3.common.callbacks.CheckpointCallback`: writes
                       the checkpoint that fell due
                       (:func:`~bt_assembly.learn.checkpoints.write_checkpoint`);
:class:`StopOnFlag`    ends learning at the next env step once ``state["stop"]`` is set, which
                       :class:`StopOnSignal` does on SIGINT or SIGTERM.

Each SB3 class is subclassed where its own behaviour would change the run's files or results;
the class docstrings say what is overridden and why.

``state`` is the run's shared record, kept by :func:`bt_assembly.learn.train.train`:
``t_start``, ``evals`` (the rows), ``config``, ``on_eval``, ``stop``, ``logged_steps`` (the
steps of ``eval.jsonl`` before a resume), ``start_step``, ``best`` and, for a warm start,
``init``.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
)

from bt_assembly.atomic import atomic_write
from bt_assembly.learn.checkpoints import write_checkpoint
from bt_assembly.learn.evaluation import AsyncEvaluator, evaluate
from bt_assembly.learn.train_config import TrainConfig


def _score(success: float | None, ret: float) -> tuple[float, float]:
    return (success if success is not None else -1.0, ret)


def _next_due(step: int, every: int) -> int:
    """The first multiple of ``every`` after ``step``."""
    return (step // every + 1) * every


def _if_due(cb: Any, every: int, action: Callable[[], None]) -> None:
    """Runs ``action`` when the model's step count has reached ``cb.next_step``, then moves
    ``cb.next_step`` to the next multiple of ``every``."""
    n = cb.model.num_timesteps
    if n >= cb.next_step:
        action()
        cb.next_step = _next_due(n, every)


class Checkpoints(CheckpointCallback):
    """SB3's checkpoint callback, writing this project's checkpoints every ``save_freq`` env
    steps.

    Overridden, because SB3's own would change the run: ``_on_step`` (SB3 saves there, every
    ``save_freq`` calls, before the step's transition is stored and the rollout's updates
    done, so a resume from it would not continue the same run; here a checkpoint falls due at
    the start of a rollout, :meth:`_on_rollout_start`, counted in env steps, all envs
    counted) and the writing (SB3's ``model.save`` writes the file in place, so a kill during
    the write leaves a broken zip; :meth:`save` goes through
    :func:`~bt_assembly.learn.checkpoints.write_checkpoint`: atomic files
    ``checkpoints/step_<N>.zip``, ``.yaml`` and ``.replay.pkl``, the older replay buffers
    deleted). ``_init_callback`` does not create the folder: the first checkpoint does.
    """

    def __init__(self, out_dir: Path, config: TrainConfig) -> None:
        super().__init__(save_freq=config.checkpoint_every, save_path=str(out_dir / "checkpoints"),
                         name_prefix="step", save_replay_buffer=config.save_replay_buffer)
        self.out_dir = out_dir
        self.config = config
        self.next_step = 0
        self.last_step = -1
        """The step of the newest checkpoint written (-1: none yet)."""

    def _init_callback(self) -> None:
        pass

    def _on_training_start(self) -> None:
        self.next_step = _next_due(self.model.num_timesteps, self.save_freq)

    def _on_rollout_start(self) -> None:
        _if_due(self, self.save_freq, self.save)

    def _on_step(self) -> bool:
        return True

    def save(self) -> None:
        """Writes the checkpoint of the model at its step count now."""
        self.last_step = write_checkpoint(self.out_dir, self.model, self.config)


class Evaluations(EvalCallback):
    """SB3's evaluation callback, with this project's schedule, episodes and records.

    ``eval_freq`` is counted in env steps (all envs counted), ``n_eval_episodes`` episodes per
    evaluation; ``last_mean_reward``, ``best_mean_reward``, ``evaluations_timesteps`` and
    ``evaluations_results`` (each evaluation's mean return) are kept as SB3 keeps them.
    Overridden, because SB3's own would change the results or the files: ``_on_step`` (SB3
    evaluates there, every ``eval_freq`` calls, on the weights before the rollout's updates;
    here an evaluation falls due at the start of a rollout, :meth:`_on_rollout_start`, and a
    resumed run continues the schedule of the evaluations logged up to its checkpoint); the
    episodes (SB3's ``evaluate_policy`` steps a ``DummyVecEnv`` around the env, which resets
    itself; :func:`~bt_assembly.learn.evaluation.evaluate` resets episode ``i`` with seed
    ``eval_seeds_base + i`` on the env as given, ``eval_env``, or in an
    :class:`~bt_assembly.learn.evaluation.AsyncEvaluator`); the records (a row of
    ``eval.jsonl`` instead of ``evaluations.npz``; the best model by success rate, then mean
    return, written atomically with ``best.json``); ``_init_callback`` (SB3 warns when the
    training env is not a ``DummyVecEnv`` like its wrapper of the eval env, which the
    evaluations do not use, and creates folders that exist).
    """

    def __init__(self, config: TrainConfig, out_dir: Path, eval_env: Any,
                 state: dict[str, Any], evaluator: AsyncEvaluator | None = None) -> None:
        super().__init__(eval_env, n_eval_episodes=config.eval_episodes,
                         eval_freq=config.eval_every, best_model_save_path=str(out_dir),
                         verbose=0, warn=False)
        self.env = eval_env
        self.config = config
        self.out_dir = out_dir
        self.state = state
        self.evaluator = evaluator
        self.next_step = 0
        self.last_step = -1
        """The step of the newest evaluation recorded (started, with ``evaluator``; -1:
        none yet)."""
        self.warned_success = False

    def _init_callback(self) -> None:
        pass

    def _on_training_start(self) -> None:
        super()._on_training_start()
        n = self.model.num_timesteps
        # The next evaluation follows the last one logged up to the checkpoint, so a run
        # stopped right at an evaluation step still gets it when it resumes (rows past the
        # checkpoint, from a run killed before it could write one, are redone).
        logged = max((s for s in self.state.get("logged_steps", ()) if s <= n), default=0)
        self.next_step = _next_due(logged, self.eval_freq)
        if n == 0 and "init" in self.state:  # a warm start: evaluate the initial policy too
            self.next_step = 0

    def _on_rollout_start(self) -> None:
        self.collect(block=False)
        _if_due(self, self.eval_freq, self.start)

    def _on_step(self) -> bool:
        return True

    def run(self) -> None:
        """Evaluates the model now and records the result (with ``evaluator``: after every
        evaluation still under way)."""
        self.start()
        self.collect(block=True)

    def start(self) -> None:
        """Evaluates the model now (with ``evaluator``: starts its evaluation)."""
        n = self.model.num_timesteps
        if self.evaluator is None:
            t0 = time.perf_counter()
            res = evaluate(self.model, self.env, self.n_eval_episodes,
                           self.config.eval_seeds_base)
            self.record(n, res, round(time.perf_counter() - t0, 3), None)
            return
        self.collect(block=True, keep=self.evaluator.MAX_IN_FLIGHT - 1)
        self.evaluator.submit(self.model, n)
        self.last_step = n

    def collect(self, block: bool, keep: int = 0) -> None:
        """Records the evaluations that came back (``block``: waits for all but the ``keep``
        newest)."""
        if self.evaluator is not None:
            for step, res, eval_s, snap in self.evaluator.results(block, keep):
                self.record(step, res, eval_s, snap)

    def record(self, n: int, res: dict[str, Any], eval_s: float,
               snapshot: Path | None) -> None:
        """One evaluation's row, TensorBoard values, best model and progress line;
        ``snapshot``: the evaluated model's zip (else the live model is the one)."""
        state, out_dir = self.state, self.out_dir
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
        self.evaluations_timesteps.append(int(n))
        self.evaluations_results.append([res["mean_return"]])
        self.last_mean_reward = float(res["mean_return"])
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
        self.best_mean_reward = float(state["best"]["mean_return"])
        if self.evaluator is None:
            self.last_step = n
        _progress_line(row, state, self.config.total_steps)
        hook = state.get("on_eval")
        if hook is not None and state.get("stop") is None:
            try:
                hook(row)
            except Exception as exc:  # noqa: BLE001 - a plot must not end the training
                warnings.warn(f"on_eval hook failed at step {n}: {exc}", stacklevel=2)


class StopOnFlag(BaseCallback):
    """Ends learning at the next env step once ``state["stop"]`` is set (by
    :class:`StopOnSignal`); SB3's ``StopTrainingOn*`` callbacks stop on a reward, an episode
    count or no improvement, none on a flag set from outside."""

    def __init__(self, state: Mapping[str, Any]) -> None:
        super().__init__(verbose=0)
        self.state = state

    def _on_step(self) -> bool:
        return self.state.get("stop") is None


class TrainingCallbacks(CallbackList):
    """The callbacks of one ``model.learn``, run in this order: :attr:`evals`,
    :attr:`checkpoints`, the stop (module docstring)."""

    def __init__(self, evals: Evaluations, checkpoints: Checkpoints, stop: StopOnFlag) -> None:
        super().__init__([evals, checkpoints, stop])
        self.evals = evals
        self.checkpoints = checkpoints


def make_callback(config: TrainConfig, out_dir: Path, eval_env: Any, state: dict[str, Any],
                  evaluator: AsyncEvaluator | None = None) -> TrainingCallbacks:
    """The callbacks of one ``model.learn``: evaluations (in process on ``eval_env``, or
    through ``evaluator``) and checkpoints at their step intervals, the stop when
    ``state["stop"]`` is set; ``state`` is the run's shared record (module docstring)."""
    return TrainingCallbacks(Evaluations(config, out_dir, eval_env, state, evaluator),
                             Checkpoints(out_dir, state["config"]), StopOnFlag(state))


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


class StopOnSignal:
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

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                if signal.getsignal(sig) is signal.SIG_IGN:
                    continue  # e.g. SIGINT of a job started with '&': keep ignoring it
                self.previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        self._restore()


__all__ = ["Checkpoints", "Evaluations", "StopOnFlag", "StopOnSignal", "TrainingCallbacks",
           "make_callback"]
