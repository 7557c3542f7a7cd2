"""Cost of a round-pin episode against a square-peg episode, in the same process.

Runs ``--episodes`` episodes of the nominal skill (``trees/assembly.yaml``,
``controllers/nominal.yaml``) on each of two scenarios, after one warm-up episode each (the
model compile and the settled grasp are cached per geometry, as in an evaluation): the paper's
square peg (the default scenario) and a round pin (suite ``suites/nist_atb1.yaml``, row
``--row``, default ``round_12``). Wall time and simulated time per episode are summed; the
figure of merit is wall seconds per simulated second (an episode of either takes as long as its
skill needs), and its ratio round / square against the target of at most 3x. Timing is wall
clock; the garbage collector is off while timing.

Usage::

    python bench/part_cost.py [--episodes 3] [--row round_12]
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from bt_assembly.paths import resource  # noqa: E402
from bt_assembly.sim.scenario import Scenario, default_scenario  # noqa: E402
from bt_assembly.skills.runner import Runner  # noqa: E402
from bt_assembly.suites.suite import load_suite  # noqa: E402

TARGET = 3.0


def run(scenario: Scenario, seed: int) -> tuple[float, float, bool]:
    """One episode: wall seconds, simulated seconds, success."""
    runner = Runner(str(resource("trees", "assembly.yaml")), scenario, seed,
                    str(resource("controllers", "nominal.yaml")))
    t0 = time.perf_counter()
    runner.run()
    wall = time.perf_counter() - t0
    rec = runner.record()
    return wall, float(rec["sim_time_s"]), bool(rec["success"])


def measure(scenario: Scenario, seeds: list[int]) -> tuple[float, float, int]:
    run(scenario, seeds[0])  # warm-up: compile and settle the grasp once
    gc.disable()
    try:
        out = [run(scenario, s) for s in seeds]
    finally:
        gc.enable()
    return sum(w for w, _, _ in out), sum(t for _, t, _ in out), sum(ok for *_, ok in out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--row", default="round_12")
    args = ap.parse_args(argv)
    seeds = list(range(3600, 3600 + args.episodes))
    row = load_suite(REPO_ROOT / "suites" / "nist_atb1.yaml").get(args.row).scenario()
    res = {}
    for name, sc in (("square (paper)", default_scenario()), (f"round ({args.row})", row)):
        wall, sim, ok = measure(sc, seeds)
        res[name] = wall / sim
        print(f"{name:22s}: {args.episodes} episodes, {wall:6.2f} s wall for {sim:6.2f} s "
              f"simulated ({wall / args.episodes:5.2f} s per episode, {wall / sim:5.3f} s wall "
              f"per simulated s), {ok}/{args.episodes} succeeded", flush=True)
    sq, rd = res.values()
    ratio = rd / sq
    print(f"round / square, wall per simulated second: {ratio:.2f}x (target <= {TARGET:g}x: "
          f"{'met' if ratio <= TARGET else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
