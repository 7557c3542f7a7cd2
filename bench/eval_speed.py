"""Evaluation speed: episodes per second with one worker and with K worker processes.

    python bench/eval_speed.py [--suite sanity] [--scenario straight] [--episodes 6]
                               [--workers 2] [--controller nominal]

Runs the same episodes (the scenario's first N seeds) once in this process and once in a
'spawn' pool of K workers (the pool's start-up, each worker's model compile and settled grasp
included, as in ``bt-assembly eval``), checks that both give the same results, and prints
episodes per second for each and the scaling ratio (ideal: K, bounded by the free cores).
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="sanity", help="suite file or shipped suite name")
    ap.add_argument("--scenario", default=None, help="scenario (default: the suite's first)")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2, help="K, the parallel run's workers")
    ap.add_argument("--controller", default="nominal")
    a = ap.parse_args()
    if a.episodes < 1 or a.workers < 1:
        ap.error("--episodes and --workers must be positive")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from bt_assembly.suites.controllers import parse_controllers
    from bt_assembly.suites.evaluate import build_tasks, precheck, run_tasks
    from bt_assembly.suites.suite import find_suite, load_suite

    suite = load_suite(find_suite(a.suite))
    sc = suite.get(a.scenario) if a.scenario else suite.scenarios[0]
    (ctrl,) = parse_controllers([a.controller])
    specs = precheck(suite, [ctrl])
    tasks, skipped = build_tasks(suite, [sc], [ctrl.name], specs, a.episodes, ci=False)
    if skipped:
        print(f"cannot run: {'; '.join(skipped.values())}", file=sys.stderr)
        return 2
    print(f"suite {suite.name}, scenario {sc.name}, controller {a.controller}: "
          f"{len(tasks)} episodes (seeds {tasks[0].seed}-{tasks[-1].seed}), "
          f"{os.cpu_count()} CPUs", flush=True)
    figures = {}
    results = {}
    for k in (1, a.workers):
        if k in figures:
            continue
        t0 = time.perf_counter()
        res = run_tasks(tasks, workers=k, progress=True, desc=f"{k} worker(s)")
        wall = time.perf_counter() - t0
        figures[k] = len(tasks) / wall
        results[k] = [{key: v for key, v in r.items() if key not in ("wall_s", "trace")}
                      for r in res]
        mean_ep = sum(r["wall_s"] for r in res) / len(res)
        print(f"{k:2d} worker(s): {wall:7.1f} s wall, {figures[k]:.3f} episodes/s "
              f"(mean {mean_ep:.2f} s per episode inside the workers)", flush=True)
    same = all(results[k] == results[1] for k in results)
    print(f"results identical across worker counts: {same}")
    if a.workers != 1:
        ratio = figures[a.workers] / figures[1]
        print(f"scaling {a.workers} workers / 1 worker: {ratio:.2f}x "
              f"(efficiency {ratio / a.workers:.0%})")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
