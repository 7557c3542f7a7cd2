"""Where a batch of episodes runs: in this process, in a local pool of worker processes
(:class:`LocalPool`, :mod:`concurrent.futures`), or as Ray tasks on a local Ray instance or a
cluster (:func:`run_ray`).

Every backend returns one record per task, in task order, each from
:func:`bt_assembly.suites.episode.run_episode`, which depends on its task alone: the same
tasks give the same records wherever they run (the tests hold the local pool and Ray to the
in-process records).

Start-up is paid once per worker process, not once per episode: a worker keeps its imports,
the compiled control kernels (numba) and a model with a settled grasp per geometry
(:func:`bt_assembly.sim.cell.make_cell`) for every later episode. The local pool spawns its
workers where it can fork them (Linux, no other thread running: :func:`fork_safe`): this
process warms itself once (:func:`warm`) and the forked workers inherit its imports, kernels
and cells, so no worker pays a start-up of its own. Elsewhere (or with
``start_method="spawn"``) it spawns them and each warms itself (in parallel, about 2.5 s)
before its first episode. ``bench/scale_speed.py`` measures both.

A worker process that dies (killed, out of memory) loses no episode and counts none twice:
the local pool starts new workers and resubmits the episodes that had not returned; Ray
retries the task (``max_retries``) on another worker. Each task's record is stored once, at
its index. An episode whose worker dies on every try is recorded as a crash.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from bt_assembly.errors import BtAssemblyError
from bt_assembly.suites.episode import EpisodeTask, crashed_record, run_episode

RAY_INSTALL = "pip install -e '.[ray]' (or: pip install ray)"
"""How to install the optional Ray extra (named in the error when it is missing)."""

RAY_RETRIES = 3
"""Ray retries of a task whose worker process died (Ray's ``max_retries``)."""

POOL_RESTARTS = 3
"""Times the local pool is restarted after a worker died before the run gives up."""

Record = dict[str, Any]
OnResult = Callable[[int, Record], None]


class BackendError(BtAssemblyError):
    """A backend cannot run (Ray missing or unreachable, workers dying over and over)."""


# -- warm-up --------------------------------------------------------------------------------
def warm(tasks: Sequence[EpisodeTask]) -> None:
    """Loads, in this process, what the episodes of ``tasks`` reuse: the policies, the
    compiled kernels and a cell with a settled grasp for each task's first geometry (one tree
    tick of each). The records of later episodes do not change (every cache is keyed by what
    it depends on and restored per episode)."""
    from bt_assembly.sim.scenario import Scenario
    from bt_assembly.skills.runner import Runner
    from bt_assembly.suites.controllers import cached_policies

    seen: set[tuple[str, str, str]] = set()
    for t in tasks:
        key = (t.tree, t.policy, t.gains)
        if key in seen:
            continue
        seen.add(key)
        runner = Runner(t.tree, Scenario(t.values, t.source), t.seed, t.gains,
                        policies=cached_policies(t.policy, t.tree))
        runner.tick()


_heap_frozen = False


def freeze_heap() -> None:
    """Once per worker process, after its warm-up or its first episode: a full collection,
    then :func:`gc.freeze`, which moves every object alive then (the imported libraries, the
    compiled kernels, the cached cells and policies) into the collector's permanent
    generation. Later collections, the runner's periodic full one included
    (:func:`bt_assembly.skills.runner.collect_finished_runs`), then walk only what the
    episodes allocate. A forked worker also stops writing into the pages it shares with its
    parent when it collects. Nothing alive at that moment is garbage (the collection just
    ran), so nothing is kept that would have been freed; the records do not change.
    Measured (``python bench/gc_freeze.py``, paper episodes): about 152,000 tracked objects
    frozen; the collector's time per episode 0.47x (11.7 to 5.4 ms, 6 pairs of 20 episodes
    in one process); a forked worker's private memory after 20 episodes 143 to 103 MB."""
    global _heap_frozen
    if not _heap_frozen:
        _heap_frozen = True
        gc.collect()
        gc.freeze()


def die_with_parent(parent_pid: int) -> None:
    """Linux: asks the kernel to kill this process when its parent ends
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), so that a run stopped with SIGTERM or SIGKILL
    leaves no worker running its queued episodes; exits now if ``parent_pid`` has already
    gone. Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent ended before the request took effect
        os._exit(1)


def _warm_worker(tasks: Sequence[EpisodeTask], parent_pid: int) -> None:
    die_with_parent(parent_pid)
    try:
        warm(tasks)
    except Exception:  # noqa: BLE001 - the episode itself reports the error as a crash
        pass
    freeze_heap()


def models_compiled() -> int:
    """MuJoCo models this process has compiled so far (one per geometry it met: the cache of
    :func:`bt_assembly.sim.cell.make_cell`)."""
    from bt_assembly.sim import cell

    return len(cell._CACHE)


def _indexed(item: tuple[int, EpisodeTask]) -> tuple[int, int, int, Record]:
    """Runs one task; returns its index, this worker's pid, the models this worker has
    compiled so far (:func:`models_compiled`) and the record."""
    index, task = item
    rec = run_episode(task)
    freeze_heap()  # a no-op after the first episode (or the warm-up) of this process
    return index, os.getpid(), models_compiled(), rec


# -- local pool -----------------------------------------------------------------------------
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
            initializer=_warm_worker, initargs=initargs)
        if self.start_method == "fork":
            # A fork-context executor forks all its workers at the first submit: do it now,
            # before the caller starts any thread (a progress bar's).
            try:
                self._executor.submit(_noop, 0).result()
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
                    futures[self._executor.submit(_indexed, (i, tasks[i]))] = i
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


# -- Ray ------------------------------------------------------------------------------------
def import_ray() -> Any:
    """The ``ray`` module, or a one-line :class:`BackendError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"--ray needs Ray, which is not installed: {RAY_INSTALL}") from None
    return ray


class RaySession:
    """Ray for the duration of a run: joins ``address`` (a cluster's ``host:port``,
    ``auto`` or ``ray://...``) or, for ``local``/None, starts a local instance with
    ``num_cpus`` CPUs (None: the machine's) whose workers run at this process's niceness
    (Ray's default adds 15; a cluster started with ``ray start`` keeps its own setting).
    One already initialised in this process (a test, a notebook) is used as it is and left
    running."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        self.ray = import_ray()
        self.owned = False
        if address not in (None, "", "local"):
            check_reachable(address)
        if not self.ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address in (None, "", "local"):
                kwargs["address"] = "local"
                # Ray starts its workers 15 niceness steps below its daemons (which inherit
                # this process's), so every other process on the machine (the daemons, this
                # driver, other jobs) runs before them; the local pool's workers run at this
                # process's niceness, and with 0 so do these.
                kwargs["_system_config"] = {"worker_niceness": 0}
                if num_cpus is not None:
                    kwargs["num_cpus"] = num_cpus
            else:
                kwargs["address"] = address
            try:
                self.ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise BackendError(f"--ray {address or 'local'}: cannot start or join Ray: "
                                   f"{first}") from None
            self.owned = True

    def cpus(self) -> int:
        """CPUs of the Ray cluster this session is connected to."""
        return int(self.ray.cluster_resources().get("CPU", 0))

    def close(self) -> None:
        """Shuts down a Ray instance this session started; one it joined is left running."""
        if self.owned and self.ray.is_initialized():
            self.ray.shutdown()
            self.owned = False

    def __enter__(self) -> RaySession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``host:port`` (or ``ray://host:port``) address must accept a TCP connection within
    ``timeout_s``: Ray itself retries an unreachable head for minutes."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # 'auto' and other forms: Ray reports those itself
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise BackendError(f"--ray {address}: no Ray head reachable there ({why}); start one "
                           f"with 'ray start --head --port={port}' or check the address"
                           ) from None


def _ray_remote(ray: Any) -> Any:
    return ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(_indexed)


def run_ray(tasks: Sequence[EpisodeTask], on_result: OnResult | None = None,
            served_by: dict[int, int] | None = None,
            compiled_by: dict[int, int] | None = None) -> list[Record]:
    """Runs ``tasks`` as Ray tasks (one CPU each) on the Ray this process is connected to
    (see :class:`RaySession`) and returns their records in task order. A task whose worker
    died is retried by Ray up to :data:`RAY_RETRIES` times; one that fails every try is
    recorded as a crash. ``served_by`` (if given) gets task index -> worker pid,
    ``compiled_by`` worker pid -> the models it had compiled by its last episode.

    Tasks, not actors: Ray keeps its worker processes (here as many as CPUs) and runs task
    after task in each, so a worker's imports, kernels and compiled cells serve all its later
    episodes, as in the local pool (``tests/test_scale_out.py`` checks one compile per worker
    and geometry), and a killed worker's task is simply retried elsewhere."""
    import ray

    remote = _ray_remote(ray)
    # Paths are resolved here, where the suite was read: a worker's working directory may differ.
    refs = {remote.remote((i, _absolute(t))): i for i, t in enumerate(tasks)}
    results: list[Record | None] = [None] * len(tasks)
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            i = refs[ref]
            try:
                _, pid, built, rec = ray.get(ref)
            except ray.exceptions.RayError as exc:
                last = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                pid, rec = -1, crashed_record(tasks[i], f"Ray task failed after "
                                                         f"{RAY_RETRIES} retries: {last}")
            else:
                if compiled_by is not None:
                    compiled_by[pid] = built
            if results[i] is None:
                results[i] = rec
                if served_by is not None:
                    served_by[i] = pid
                if on_result is not None:
                    on_result(i, rec)
    return [r for r in results if r is not None]


def _absolute(t: EpisodeTask) -> EpisodeTask:
    from dataclasses import replace

    def ab(p: str) -> str:
        return p if p == "none" or not os.path.exists(p) else os.path.abspath(p)

    return replace(t, tree=ab(t.tree), gains=ab(t.gains), policy=ab(t.policy))


def ray_task_overhead(n: int = 200) -> float:
    """Mean round-trip seconds of a no-op Ray task over ``n`` tasks submitted at once (the
    scheduling and transfer cost a task pays on top of its episode)."""
    import ray

    noop = ray.remote(num_cpus=1)(_noop)
    ray.get([noop.remote(0) for _ in range(4)])  # workers up
    t0 = time.perf_counter()
    ray.get([noop.remote(i) for i in range(n)])
    return (time.perf_counter() - t0) / n


def _noop(x: int) -> int:
    return x


__all__ = ["RAY_INSTALL", "BackendError", "LocalPool", "RaySession", "fork_safe",
           "import_ray", "models_compiled", "ray_task_overhead", "run_ray", "warm"]
