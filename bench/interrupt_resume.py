"""Interrupt-and-resume benchmark: episodes of the paper's conditions interrupted at a random
tick of the whole episode (1 to 160 tree ticks, about the nominal episode's length) and held
for a random 0 to 40 policy periods (a paused cell), then run to the end.

Reports the success rate (target >= 99 %) and how many interrupted episodes ticked a
finished skill's action leaves again (target 0), by the skill that was running at the
interrupt.

    python bench/interrupt_resume.py [--episodes 120] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

if "MENAGERIE_ROOT" not in os.environ:
    shared = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "menagerie")
    if os.path.isdir(shared):
        os.environ["MENAGERIE_ROOT"] = os.path.abspath(shared)


def _one(args: tuple[int, int, int]):  # type: ignore[no-untyped-def]
    from bt_assembly.paths import resource
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.interrupts import interrupted_episode
    from bt_assembly.skills.runner import Runner

    seed, tick, hold = args
    r = Runner(str(resource("trees", "assembly.yaml")), default_scenario(), seed,
               str(resource("controllers", "nominal.yaml")))
    return interrupted_episode(r, tick, hold)


def main(argv: list[str] | None = None) -> int:
    from bt_assembly.skills.interrupts import random_interrupt

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=120)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0, help="seed of the interrupt draws")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(a.seed)
    jobs = [(7000 + i, *random_interrupt(rng, max_tick=160)) for i in range(a.episodes)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.workers) as ex:
        res = []
        for k, r in enumerate(ex.map(_one, jobs), 1):
            res.append(r)
            if k % 20 == 0 or k == len(jobs):
                print(f"  {k}/{len(jobs)} episodes, {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr, flush=True)
    ok = sum(r.success for r in res)
    redone = [r for r in res if r.redone]
    by = collections.Counter(r.running or "between skills" for r in res)
    ok_by = collections.Counter(r.running or "between skills" for r in res if r.success)
    print(f"interrupted episodes: {len(res)}; succeeded {ok} ({ok / len(res):.1%}); "
          f"finished skills redone: {len(redone)}")
    for k in sorted(by):
        print(f"  interrupted during {k}: {ok_by[k]}/{by[k]} succeeded")
    for r in res:
        if not r.success:
            print(f"  failed: seed {r.seed} tick {r.interrupt_tick} hold {r.hold_periods}: "
                  f"{r.failure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
