"""Nominal (or residual) success rate over seeded episodes of a scenario.

    python bench/nominal_sweep.py --episodes 50 [--set key=value ...] [--policy none]

Prints progress, then success rate, median time to insert and p95 peak force; ``--out`` writes
the per-episode records as JSON (atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
from tqdm import tqdm


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed0", type=int, default=1000)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--tree", default=None)
    ap.add_argument("--policy", default="none")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from bt_assembly.learn.policy_select import load_policies
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.runner import Runner

    sc = default_scenario().with_overrides(a.set) if a.set else default_scenario()
    tree = a.tree or str(resource("trees", "assembly.yaml"))
    policies, _ = load_policies(a.policy, tree)
    recs = []
    for i in tqdm(range(a.episodes), desc="episodes", file=sys.stderr):
        r = Runner(tree, sc, a.seed0 + i, str(resource("controllers", "nominal.yaml")),
                   policies=policies)
        r.run()
        rec = r.record()
        recs.append({k: rec[k] for k in ("success", "sim_time_s", "peak_force_n",
                                          "final_depth_m", "failure", "seed")})
    ok = [r for r in recs if r["success"]]
    print(f"success {len(ok)}/{len(recs)} = {len(ok) / len(recs):.2%}")
    if ok:
        print(f"median time to insert {np.median([r['sim_time_s'] for r in ok]):.2f} s")
    print(f"p95 peak force {np.percentile([r['peak_force_n'] for r in recs], 95):.1f} N")
    fails: dict[str, int] = {}
    for r in recs:
        if not r["success"]:
            key = (r["failure"] or "?").split(":")[0:2]
            fails[":".join(key)] = fails.get(":".join(key), 0) + 1
    for k, n in sorted(fails.items(), key=lambda kv: -kv[1]):
        print(f"  {n:3d} x {k}")
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump(recs, fh, indent=1)
        os.replace(tmp, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
