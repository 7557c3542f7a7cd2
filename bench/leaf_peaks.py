"""Peak true contact force per leaf: where an episode's force peaks come from, and how high
each leaf presses (the touch against its 1.5x set-point, the engage, the push).

Runs nominal episodes of a suite scenario (the suite's own seeds, or ``--seed-offset K``
later) on a tree, with the plant's true contact force norm sampled at every 500 Hz control
tick, and prints per leaf (by name): the episodes it ran in, its median time per episode [s]
and the median / p95 / maximum of its per-episode peak force [N]; then the episodes'
successes, median time to insert and p95 peak force. ``--json`` prints the same as one JSON
object.

Usage::

    python bench/leaf_peaks.py skill paper --episodes 100
    python bench/leaf_peaks.py skill small_misalignment --episodes 100 --seed-offset 20000
    python bench/leaf_peaks.py hard combined --tree trees/probe/assembly.yaml
"""

from __future__ import annotations

import argparse
import json
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

Episode = tuple[bool, float, float, dict[str, float], dict[str, float]]


def episode(scenario: Any, gains: str, seed: int, tree: str) -> Episode:
    """One nominal episode of ``scenario`` (a :class:`~bt_assembly.sim.scenario.Scenario`)
    with the gain file ``gains``: ``(success, sim time [s], peak force [N], {leaf: peak [N]},
    {leaf: time [s]})``."""
    from bt_assembly.skills.context import SkillContext
    from bt_assembly.skills.runner import Runner

    r = Runner(tree, scenario, seed, gains, policies={})
    plant = r.episode.plant
    peaks: dict[str, float] = {}
    orig = SkillContext.run_period

    def spy(self: SkillContext, *a: Any, leaf: str = "?", **k: Any) -> Any:
        before = plant.peak_force
        plant.peak_force = 0.0  # this period's own peak, restored to the running one after
        try:
            return orig(self, *a, leaf=leaf, **k)
        finally:
            peaks[leaf] = max(peaks.get(leaf, 0.0), plant.peak_force)
            plant.peak_force = max(before, plant.peak_force)

    SkillContext.run_period = spy  # type: ignore[method-assign]
    try:
        r.run()
    finally:
        SkillContext.run_period = orig  # type: ignore[method-assign]
    rec = r.record()
    return (bool(rec["success"]), float(rec["sim_time_s"]), float(rec["peak_force_n"]), peaks,
            r.context.log.leaf_times())


def summary(results: list[Episode]) -> dict[str, Any]:
    """Per-leaf and per-run statistics of :func:`episode` results."""
    leaves: dict[str, dict[str, list[float]]] = {}
    for _, _, _, peaks, times in results:
        for name, peak in peaks.items():
            row = leaves.setdefault(name, {"peak": [], "time": []})
            row["peak"].append(peak)
            row["time"].append(times.get(name, 0.0))
    ok = [r for r in results if r[0]]
    return {
        "episodes": len(results), "successes": len(ok),
        "median_time_s": float(np.median([r[1] for r in ok])) if ok else None,
        "p95_peak_force_n": float(np.percentile([r[2] for r in results], 95)),
        "leaves": {name: {"episodes": len(v["peak"]), "median_time_s": float(np.median(v["time"])),
                          "median_peak_n": float(np.median(v["peak"])),
                          "p95_peak_n": float(np.percentile(v["peak"], 95)),
                          "max_peak_n": float(np.max(v["peak"]))}
                   for name, v in sorted(leaves.items(),
                                         key=lambda kv: -float(np.median(kv[1]["peak"])))},
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite", help="suite file or shipped suite name")
    ap.add_argument("scenario", help="the suite's scenario (row)")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--seed-offset", type=int, default=0)
    ap.add_argument("--tree", default=None, help="tree file (default: trees/assembly.yaml)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import Scenario
    from bt_assembly.suites.suite import find_suite, load_suite

    tree = a.tree or str(resource("trees", "assembly.yaml"))
    path = find_suite(a.suite)
    suite = load_suite(path)
    sc = suite.get(a.scenario)
    scenario = Scenario(sc.scenario().values, path)
    seeds = [seed + a.seed_offset for seed in sc.seed_list(a.episodes)]
    n = len(seeds)
    with ProcessPoolExecutor(a.workers) as pool:
        results = list(pool.map(episode, [scenario] * n, [suite.gains] * n, seeds, [tree] * n))
    out = summary(results)
    out.update(suite=a.suite, scenario=a.scenario, seeds=[seeds[0], seeds[-1]], tree=tree)
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{a.suite}/{a.scenario}, seeds {seeds[0]}-{seeds[-1]}: {out['successes']}/"
          f"{out['episodes']}, median time {out['median_time_s']:.3f} s, p95 peak force "
          f"{out['p95_peak_force_n']:.2f} N")
    print(f"  {'leaf':24s} {'episodes':>8s} {'time':>7s} {'peak median':>12s} {'p95':>7s} "
          f"{'max':>7s}")
    for name, v in out["leaves"].items():
        print(f"  {name:24s} {v['episodes']:8d} {v['median_time_s']:6.2f}s "
              f"{v['median_peak_n']:11.2f}N {v['p95_peak_n']:6.2f}N {v['max_peak_n']:6.2f}N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
