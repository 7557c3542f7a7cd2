"""What runs inside ``model.learn``: the evaluation and checkpoint callback, and the signal stop.

:func:`make_callback` builds the stable-baselines3 callback of a training. At the start of
each rollout it records the evaluations that came back, starts the one that fell due
(:func:`~bt_assembly.learn.evaluation.evaluate`, or an
:class:`~bt_assembly.learn.evaluation.AsyncEvaluator`) and writes the checkpoint that fell due
(:func:`~bt_assembly.learn.checkpoints.write_checkpoint`). Each evaluation appends its row to
``eval.jsonl``, logs to TensorBoard, keeps the best model (``best_model.zip``, ``best.json``:
highest success rate, ties broken by the mean return), prints one progress line on stderr and
calls ``state["on_eval"]``. It ends learning at the next env step once ``state["stop"]`` is
set, which :class:`StopOnSignal` does on SIGINT or SIGTERM.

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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bt_assembly.atomic import atomic_write
from bt_assembly.learn.checkpoints import write_checkpoint
from bt_assembly.learn.evaluation import AsyncEvaluator, evaluate
from bt_assembly.learn.train_config import TrainConfig


def _score(success: float | None, ret: float) -> tuple[float, float]:
    return (success if success is not None else -1.0, ret)


def make_callback(config: TrainConfig, out_dir: Path, eval_env: Any, state: dict[str, Any],
                  evaluator: AsyncEvaluator | None = None) -> Any:
    """The callback of one ``model.learn``: evaluations (in process on ``eval_env``, or
    through ``evaluator``) and checkpoints at their step intervals, the stop when
    ``state["stop"]`` is set; ``state`` is the run's shared record (module docstring)."""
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
            self.last_ckpt_step = write_checkpoint(out_dir, self.model, state["config"])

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


__all__ = ["StopOnSignal", "make_callback"]
