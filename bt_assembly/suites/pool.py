"""The local pool: worker processes on this machine (:class:`LocalPool`,
:mod:`concurrent.futures`), started once and reused by every batch.

The pool forks its workers where it can (Linux, no other thread running: :func:`fork_safe`):
this process warms itself once (:func:`bt_assembly.suites.worker.warm`) and the forked
workers inherit its imports, kernels and cells, so no worker pays a start-up of its own.
Elsewhere (or with ``start_method="spawn"``) it spawns them and each warms itself (in
parallel) before its first episode. ``bench/scale_speed.py`` measures both.

A worker process that dies (killed, out of memory) loses no episode and counts none twice:
the pool starts new workers and resubmits the episodes that had not returned. Each task's
record is stored once, at its index.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import sys
import threading
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from bt_assembly.suites.episode import EpisodeTask
from bt_assembly.suites.worker import (
    BackendError,
    OnResult,
    Record,
    noop,
    run_indexed,
    warm,
    warm_worker,
)

POOL_RESTARTS = 3
"""Times the local pool is restarted after a worker died before the run gives up."""


def fork_safe() -> bool:
    """Whether workers may be forked from this process: Linux, no other Python thread
    running (a fork copies locks that another thread may hold), and JAX not imported (its
    runtime keeps native threads that ``threading`` does not see)."""
    return (sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()
            and threading.active_count() == 1 and "jax" not in sys.modules)


class LocalPool:
    """``workers`` worker processes on this machine, started once and reused by every
    :meth:`run` (a sweep runs all its cells through one pool)."""

    def __init__(self, workers: int, warm_tasks: Sequence[EpisodeTask] = (),
                 start_method: str | None = None) -> None:
        if workers < 1:
            raise BackendError(f"{workers} is not a positive number of workers")
        self.workers = workers
        self.warm_tasks = list(warm_tasks[:1])
        self.requested_method = start_method
        """``fork`` (used only where :func:`fork_safe`), ``spawn``, or None: fork where it is
        safe, else spawn."""
        self.start_method = ""
        self.restarts = 0
        self.served_by: dict[int, int] = {}
        """Task index -> pid of the worker whose record was kept (the last :meth:`run`)."""
        self.compiled_by: dict[int, int] = {}
        """Worker pid -> models it had compiled by its last episode (every :meth:`run`)."""
        self._executor: ProcessPoolExecutor | None = None
        self._start()

    def _start(self) -> None:
        self.start_method = ("fork" if self.requested_method in (None, "fork") and fork_safe()
                             else "spawn")
        caller_froze = gc.get_freeze_count() > 0
        if self.start_method == "fork":
            if self.warm_tasks:
                warm(self.warm_tasks)  # the forked workers inherit it
            # Frozen before the fork (see freeze_heap), so that the workers inherit the
            # warmed heap in the permanent generation; this process unfreezes its own below
            # (unless its caller had frozen it already).
            gc.collect()
            gc.freeze()
            initargs: tuple[Any, ...] = ((), os.getpid())
        else:
            initargs = (self.warm_tasks, os.getpid())
        self._executor = ProcessPoolExecutor(
            self.workers, mp_context=mp.get_context(self.start_method),
            initializer=warm_worker, initargs=initargs)
        if self.start_method == "fork":
            # A fork-context executor forks all its workers at the first submit: do it now,
            # before the caller starts any thread (a progress bar's).
            try:
                self._executor.submit(noop, 0).result()
            finally:
                if not caller_froze:
                    gc.unfreeze()

    def pids(self) -> list[int]:
        """The worker processes' ids (after the first :meth:`run` has started them)."""
        ex = self._executor
        procs = getattr(ex, "_processes", None) or {}
        return [p.pid for p in procs.values() if p.pid is not None]

    def run(self, tasks: Sequence[EpisodeTask],
            on_result: OnResult | None = None) -> list[Record]:
        """Runs ``tasks`` and returns their records in task order; ``on_result(i, record)``
        is called as each arrives."""
        results: list[Record | None] = [None] * len(tasks)
        self.served_by = {}
        todo = list(range(len(tasks)))
        breaks = 0
        while todo:
            assert self._executor is not None
            futures: dict[Future[tuple[int, int, int, Record]], int] = {}
            broken = False
            try:
                for i in todo:
                    futures[self._executor.submit(run_indexed, (i, tasks[i]))] = i
            except BrokenProcessPool:
                broken = True
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        i, pid, built, rec = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    self.compiled_by[pid] = built
                    if results[i] is None:
                        results[i] = rec
                        self.served_by[i] = pid
                        if on_result is not None:
                            on_result(i, rec)
            todo = [i for i in range(len(tasks)) if results[i] is None]
            if todo and not broken:
                raise BackendError(f"{len(todo)} episode(s) returned no record")
            if broken:
                breaks += 1
                self.restarts += 1
                self._executor.shutdown(wait=True, cancel_futures=True)
                if breaks > POOL_RESTARTS:
                    seeds = ", ".join(str(tasks[i].seed) for i in todo[:8])
                    raise BackendError(f"worker processes died {breaks} times; "
                                       f"{len(todo)} episode(s) not run (seeds {seeds})")
                self._start()
        return [r for r in results if r is not None]

    def close(self) -> None:
        """Shuts the worker processes down (waiting for them; tasks not started are cancelled)."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["POOL_RESTARTS", "LocalPool", "fork_safe"]
