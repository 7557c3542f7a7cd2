"""What freezing a warmed worker's heap (:func:`bt_assembly.suites.backends.freeze_heap`,
``gc.freeze``) saves: the cyclic collector's time per episode, the CPU per episode, and the
memory a forked worker copies from its parent.

    python bench/gc_freeze.py [--suite paper] [--episodes 20] [--chunks 8] [--fork-episodes 20]

* GC time and CPU: in this process, once warmed, chunks of ``--episodes`` episodes run
  alternately with the heap as it is and frozen (``gc.collect(); gc.freeze()``, then
  ``gc.unfreeze()`` after the chunk), the order alternating per pair, so that each pair sees
  nearly the same machine. The collector's time comes from :data:`gc.callbacks` (every
  generation, the runner's periodic full collection included); the CPU is this process's.
  Printed: each pair's figures and the frozen / unfrozen ratios' geometric mean with a 95 %
  bootstrap interval (``scipy.stats.bootstrap``).
* Memory: a worker forked from this warmed process runs ``--fork-episodes`` episodes, once
  with the parent's heap frozen before the fork and once without; its private dirty memory
  (``/proc/self/smaps_rollup``, the pages it has copied or allocated) is printed.

Every episode's record must be the same in both conditions (checked).
"""

from __future__ import annotations

import argparse
import gc
import multiprocessing as mp
import os
import sys
import time
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import scale_speed  # noqa: E402
from scale_speed import digest, geo_mean_ci  # noqa: E402


def build(suite: str, n: int) -> list[Any]:
    """The nominal controller's tasks on the suite's first scenario, its first ``n`` seeds."""
    return scale_speed.build(argparse.Namespace(suite=suite, scenario=None,
                                                controller="nominal", episodes=n))


class GcTimer:
    """Seconds spent in the cyclic collector, all generations, via :data:`gc.callbacks`."""

    def __init__(self) -> None:
        self.total = 0.0
        self._t = 0.0
        gc.callbacks.append(self._cb)

    def _cb(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t = time.perf_counter()
        else:
            self.total += time.perf_counter() - self._t


def chunk(tasks: list[Any], frozen: bool, timer: GcTimer) -> tuple[float, float, str]:
    """Runs ``tasks`` in this process; returns (GC s, CPU s) per episode and the records'
    digest."""
    from bt_assembly.suites.episode import run_episode

    if frozen:
        gc.collect()
        gc.freeze()
    g0, c0 = timer.total, time.process_time()
    recs = [run_episode(t) for t in tasks]
    g, c = timer.total - g0, time.process_time() - c0
    if frozen:
        gc.unfreeze()
    return g / len(tasks), c / len(tasks), digest(recs)


def private_dirty_kb() -> int:
    with open("/proc/self/smaps_rollup") as fh:
        for line in fh:
            if line.startswith("Private_Dirty:"):
                return int(line.split()[1])
    return -1


def _forked(tasks: list[Any], q: Any) -> None:
    from bt_assembly.suites.episode import run_episode

    before = private_dirty_kb()
    recs = [run_episode(t) for t in tasks]
    q.put((before, private_dirty_kb(), digest(recs)))


def forked_memory(tasks: list[Any], frozen: bool) -> tuple[int, int, str]:
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    gc.collect()
    if frozen:
        gc.freeze()
    p = ctx.Process(target=_forked, args=(tasks, q))
    p.start()
    if frozen:
        gc.unfreeze()
    out = q.get()
    p.join()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="paper")
    ap.add_argument("--episodes", type=int, default=20,
                    help="episodes per chunk (a multiple of the runner's GC_EVERY, 20, so "
                         "that each chunk holds as many of its full collections)")
    ap.add_argument("--chunks", type=int, default=8, help="pairs of chunks")
    ap.add_argument("--fork-episodes", type=int, default=20)
    a = ap.parse_args()
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from bt_assembly.suites import backends

    tasks = build(a.suite, a.episodes)
    backends.warm(tasks[:1])
    timer = GcTimer()
    chunk(tasks[:2], False, timer)  # first episodes: caches, numba, allocator
    gc.collect()
    print(f"{a.suite}: {len(gc.get_objects())} objects tracked once warmed; "
          f"{a.chunks} pairs of {len(tasks)} episodes", flush=True)
    digests: set[str] = set()
    gc_ratio, cpu_ratio = [], []
    for i in range(a.chunks):
        res = {}
        for frozen in ((False, True) if i % 2 == 0 else (True, False)):
            g, c, d = chunk(tasks, frozen, timer)
            res[frozen] = (g, c)
            digests.add(d)
        (g0, c0), (g1, c1) = res[False], res[True]
        gc_ratio.append(g1 / g0)
        cpu_ratio.append(c1 / c0)
        print(f"  pair {i + 1}: GC per episode {g0 * 1e3:.2f} -> {g1 * 1e3:.2f} ms frozen, CPU "
              f"per episode {c0 * 1e3:.0f} -> {c1 * 1e3:.0f} ms", flush=True)
    for what, vals in (("GC time", gc_ratio), ("CPU", cpu_ratio)):
        m, lo, hi = geo_mean_ci(vals)
        print(f"{what} per episode, frozen / as is: {m:.3f} (95 % CI {lo:.3f} to {hi:.3f})")
    ftasks = build(a.suite, a.fork_episodes)
    fork_digests: set[str] = set()
    for frozen in (False, True):
        before, after, d = forked_memory(ftasks, frozen)
        fork_digests.add(d)
        print(f"forked worker, parent heap {'frozen' if frozen else 'as is'}: private dirty "
              f"{before / 1024:.1f} MB at start, {after / 1024:.1f} MB after "
              f"{len(ftasks)} episodes")
    same = len(digests) == 1 and len(fork_digests) == 1
    print(f"records identical frozen and as is: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
