"""What a residual in the tilt probe can do: episodes of the paper's conditions with an
action that is random noise (as a fresh policy explores) or constant, in the ProbeTilt leaves
only (every other leaf nominal); prints success, the probe's median time and the peak force.

    python experiments/probe_residual/probe_residual.py --noise 0.3 --terms sigma
    python experiments/probe_residual/probe_residual.py --const 15+16=1 --keep-sigma

``--noise S``: each period's action N(0, S) per component (``--noise uniform``: U(-1, 1),
as SAC's first steps), on the components ``--terms`` names (twist 0-5, gains 6-17, sigma
18-23, all), seeded per episode. ``--const IDX[+IDX]=VALUE,...``: a fixed action.
``--keep-sigma``: the probes keep their nominal selection (``residual_selection: false``).
The tree is ``trees/assembly.yaml`` with ``residual: skill, policy_key: probe`` on its
ProbeTilt leaves (written to a temporary directory); wide authority (``relative_wide``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from bt_assembly.learn.residual import apply_action
from bt_assembly.paths import resource
from bt_assembly.skills.runner import Runner
from bt_assembly.suites.suite import load_suite

# the tree edits are speed_frontier's (experiments/speed_frontier/speed_frontier.py)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "speed_frontier"))
from speed_frontier import build_tree, leaf_params_edit  # noqa: E402

TERMS = {"twist": slice(0, 6), "gains": slice(6, 18), "sigma": slice(18, 24),
         "all": slice(0, 24)}


def probe_tree(out: str, keep_sigma: bool) -> str:
    """``trees/`` copied to ``out`` with the ProbeTilt leaves asking the ``probe`` policy."""
    extra = "residual: skill, policy_key: probe, " + (
        "residual_selection: false, " if keep_sigma else "")
    edit = leaf_params_edit("ProbeTilt", "align.yaml", 4, extra, "the probes' residual")
    return str(build_tree(Path(out), (edit,)))


def episode(job: tuple[str, int, argparse.Namespace]) -> tuple[bool, float, float, float]:
    tree, seed, args = job
    suite = load_suite(str(resource("suites", "skill.yaml")))
    row = suite.get("paper")
    rng = np.random.default_rng(seed)
    const = np.zeros(24)
    for item in filter(None, (args.const or "").split(",")):
        idx, value = item.split("=")
        const[[int(i) for i in idx.split("+")]] = float(value)
    terms = TERMS[args.terms]

    def policy(obs, nominal):  # type: ignore[no-untyped-def]
        a = const.copy()
        if args.noise is not None:
            n = terms.stop - terms.start
            a[terms] = (rng.uniform(-1, 1, n) if args.noise == "uniform"
                        else rng.normal(0.0, float(args.noise), n))
        return apply_action(a, nominal, "relative_wide")

    r = Runner(tree, row.scenario(), seed, suite.gains, policies={"probe": policy,
                                                                   "shared": None})
    r.run()
    rec = r.record()
    probe = [g["t_end_s"] - g["t_start_s"] for g in rec["leaves"] if g["name"] == "ProbeTilt"]
    return (bool(rec["success"]), float(rec["sim_time_s"]), float(rec["peak_force_n"]),
            probe[0] if probe else float("nan"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--noise", default=None, help="noise std, or 'uniform'")
    p.add_argument("--terms", default="all", choices=sorted(TERMS))
    p.add_argument("--const", default="", help="IDX[+IDX]=VALUE,...")
    p.add_argument("--keep-sigma", action="store_true")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=5000)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tree = probe_tree(tmp, args.keep_sigma)
        jobs = [(tree, s, args) for s in range(args.seed, args.seed + args.episodes)]
        with Pool(args.workers) as pool:
            res = np.array(pool.map(episode, jobs), float)
    ok = int(res[:, 0].sum())
    print(f"noise {args.noise} on {args.terms}, const '{args.const}', keep sigma "
          f"{args.keep_sigma}: {ok}/{len(res)} inserted; ProbeTilt median "
          f"{np.nanmedian(res[:, 3]):.2f} s; "
          f"episode median {np.median(res[:, 1]):.2f} s; peak force median "
          f"{np.median(res[:, 2]):.1f} N, p90 {np.percentile(res[:, 2], 90):.1f} N")


if __name__ == "__main__":
    main()
