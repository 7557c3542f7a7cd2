"""What runs in a worker process of either backend (:mod:`bt_assembly.suites.pool`,
:mod:`bt_assembly.suites.ray_backend`): the warm-up, the heap freeze, the task wrapper that
runs one episode, and the error both backends raise.

Every backend returns one record per task, in task order, each from
:func:`bt_assembly.suites.episode.run_episode`, which depends on its task alone: the same
tasks give the same records wherever they run (the tests hold the local pool and Ray to the
in-process records). Start-up is paid once per worker process, not once per episode: a worker
keeps its imports, the compiled control kernels (numba) and a model with a settled grasp per
geometry (:func:`bt_assembly.sim.cell.make_cell`) for every later episode.
"""

from __future__ import annotations

import gc
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from bt_assembly.errors import BtAssemblyError
from bt_assembly.suites.episode import EpisodeTask, run_episode

Record = dict[str, Any]
OnResult = Callable[[int, Record], None]


class BackendError(BtAssemblyError):
    """A backend cannot run (Ray missing or unreachable, workers dying over and over)."""


# -- warm-up ---------------------------------------------------------------------------------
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
    ``python bench/gc_freeze.py`` measures what it saves."""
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


def warm_worker(tasks: Sequence[EpisodeTask], parent_pid: int) -> None:
    """A pool worker's initializer: dies with ``parent_pid`` (:func:`die_with_parent`),
    warms itself on ``tasks`` (an error there is left for the episode to report as a crash)
    and freezes its heap (:func:`freeze_heap`)."""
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


def run_indexed(item: tuple[int, EpisodeTask]) -> tuple[int, int, int, Record]:
    """Runs one task; returns its index, this worker's pid, the models this worker has
    compiled so far (:func:`models_compiled`) and the record."""
    index, task = item
    rec = run_episode(task)
    freeze_heap()  # a no-op after the first episode (or the warm-up) of this process
    return index, os.getpid(), models_compiled(), rec


def noop(x: int) -> int:
    """``x``: a task that does nothing (starts a pool's workers, times Ray's task overhead)."""
    return x
