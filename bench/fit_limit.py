"""The physics honesty check over whole episodes: how far the pin's axis leaves its clearance.

For each scenario of a suite (default ``suites/nist_atb1.yaml``) runs ``--episodes`` episodes
of the nominal skill (``trees/assembly.yaml``, ``controllers/nominal.yaml``) and, after every
policy period, :func:`bt_assembly.sim.fit_check.clearance_excess` of the true state: the
largest distance by which the pin's axis stood beyond its clearance while a full cross-section
was in the bore. Prints one line per scenario: the clearance, the worst excess in um, the
declared tolerance (``FIT_TOLERANCE_FRAC`` of the clearance) and whether the check held, with
the episodes' success; ``--json`` writes them to a file.

Usage::

    python bench/fit_limit.py [--suite suites/nist_atb1.yaml] [--episodes 1] [--only a,b]
                              [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from bt_assembly.paths import resource  # noqa: E402
from bt_assembly.sim.fit_check import allowed_excess, watch_fit  # noqa: E402
from bt_assembly.skills.runner import Runner  # noqa: E402
from bt_assembly.suites.suite import load_suite  # noqa: E402


def episode_fit(scenario, seed: int) -> dict[str, object]:
    """One episode's worst clearance excess [m] (``None``: never in the bore), its tolerance,
    success and wall time."""
    runner = Runner(str(resource("trees", "assembly.yaml")), scenario, seed,
                    str(resource("controllers", "nominal.yaml")))
    worst = watch_fit(runner)
    t0 = time.perf_counter()
    runner.run()
    rec = runner.record()
    cell = runner.context.episode.cell
    return {"seed": seed, "success": bool(rec["success"]),
            "worst_excess_m": max(worst) if worst else None,
            "tolerance_m": allowed_excess(cell), "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default=str(REPO_ROOT / "suites" / "nist_atb1.yaml"))
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--only", default="", help="comma-separated scenario names")
    ap.add_argument("--json", default="")
    args = ap.parse_args(argv)
    suite = load_suite(args.suite)
    only = {s for s in args.only.split(",") if s}
    out = []
    for sc in suite.scenarios:
        if only and sc.name not in only:
            continue
        scenario = sc.scenario()
        for seed in sc.seeds.first(args.episodes):
            r = episode_fit(scenario, seed)
            r["scenario"] = sc.name
            r["clearance_m"] = float(scenario["hole_clearance_m"][0])
            out.append(r)
            ex = r["worst_excess_m"]
            held = ex is None or ex <= r["tolerance_m"]
            print(f"{sc.name:16s} seed {seed}: clearance {r['clearance_m'] * 1e6:6.1f} um, "
                  f"worst excess {'-' if ex is None else f'{ex * 1e6:7.1f}'} um, tolerance "
                  f"{r['tolerance_m'] * 1e6:5.1f} um: {'holds' if held else 'BROKEN'}; "
                  f"success {r['success']}, {r['wall_s']:.1f} s", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
