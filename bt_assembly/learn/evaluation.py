"""Evaluating a training's model: deterministic seeded episodes, in process or asynchronously.

:func:`evaluate` runs ``episodes`` deterministic episodes, episode ``i`` reset with seed
``seeds_base + i`` (the same set every time), and returns the success rate and the returns.
:class:`AsyncEvaluator` (``eval_async``) runs the same evaluations in one spawned process on
snapshots of the model while learning goes on; the results are the same, only later.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.atomic import atomic_write
from bt_assembly.errors import BtAssemblyError
from bt_assembly.learn.train_config import TrainConfig, algo_class
from bt_assembly.learn.train_envs import build_env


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
"""The evaluation process's config and env (:class:`AsyncEvaluator`)."""


def _eval_worker_init(config: TrainConfig, make_env: Callable[[], Any] | None) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):  # the learner handles them (see train_envs)
        signal.signal(sig, signal.SIG_IGN)
    _EVAL_WORKER["config"] = config
    _EVAL_WORKER["env"] = build_env(config, make_env)


def _eval_worker_run(model_zip: str) -> tuple[dict[str, Any], float]:
    cfg: TrainConfig = _EVAL_WORKER["config"]
    t0 = time.perf_counter()
    model = algo_class(cfg.algo).load(model_zip)
    res = evaluate(model, _EVAL_WORKER["env"], cfg.eval_episodes, cfg.eval_seeds_base)
    return res, round(time.perf_counter() - t0, 3)


class AsyncEvaluator:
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
        """Starts the evaluation of ``model`` at env step ``step``: its snapshot is written
        (atomically) and queued for the evaluation process."""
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
        """Stops the evaluation process (cancelling evaluations not yet started) and deletes the
        snapshot folder."""
        import shutil

        self.executor.shutdown(wait=True, cancel_futures=True)
        shutil.rmtree(self.dir, ignore_errors=True)


__all__ = ["AsyncEvaluator", "evaluate"]
