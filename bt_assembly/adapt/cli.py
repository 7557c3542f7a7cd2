"""``bt-assembly adapt``: adapt the skill to one suite row, ship it only when it wins.

    bt-assembly adapt --suite FILE|NAME --scenario ROW [--out DIR] [--trials N]
                      [--episodes K] [--heldout M] [--workers K | --ray [ADDRESS]]
                      [--residual STEPS] [--init POLICY] [--space FILE] [--seed S]
                      [--json] [--quiet] [--list-space]

``ROW`` may name several rows joined by commas: one generalist is then tuned and judged on
their union (each row on its own tuning and held-out seeds; the force constraint holds for
every row against its own limit). Stage 1 searches the tree's declared leaf parameters and
the gain sets (:mod:`bt_assembly.adapt.space`, narrowed by ``--space``) with Optuna for
``N`` trials (default 20), the first the shipped nominal, each on the row's first ``K``
tuning seeds (default 10); objectives failure rate and median time, constraints 0 unsafe
episodes and p95 peak force within the row's limit (:mod:`bt_assembly.adapt.study`).
``--residual STEPS`` then trains a residual on the tuned tree and gains (``--init POLICY``:
fine-tune that one). The adapted skill and the nominal then run on the row's first ``M``
held-out seeds (default 50), and the adapted skill is kept only when it beats the nominal
there (:mod:`bt_assembly.adapt.verdict`).

Writes into ``DIR`` (default ``adapted/<row>``): ``study.db`` (resumed by a second run with
the same inputs; ``optuna-dashboard sqlite:///DIR/study.db`` opens it), ``pareto.png``,
``report.md``, ``report.json`` and, only when it won, ``overlay.yaml`` (and ``policy.npz``):
the folder that ``run``/``eval``/``sweep --adapted DIR`` and the controller
``NAME=adapted:DIR`` take. ``--list-space`` prints the search space and exits.

Exit codes: 0 the adapted skill beat the nominal and was written; 3 it did not (the report
says why; no ``overlay.yaml``); 2 bad input; 130 interrupted (the study resumes).
"""

from __future__ import annotations

import argparse
import os
import sys

from bt_assembly.argtypes import int_range, run_subcommand

EXIT_OK, EXIT_BAD_INPUT, EXIT_NOT_BETTER = 0, 2, 3


def cmd_adapt(args: argparse.Namespace) -> int:
    """Runs :func:`bt_assembly.adapt.pipeline.adapt` and prints its verdict."""
    from bt_assembly.adapt.pipeline import adapt, check_out, load_rows
    from bt_assembly.adapt.space import build_space
    from bt_assembly.reader import check_writable

    if args.list_space:
        _, rows = load_rows(args.suite, args.scenario, args.episodes, args.heldout)
        for d in build_space(rows[0].tree, rows[0].gains, args.space):
            print(d.text())
        return EXIT_OK
    out = args.out or os.path.join("adapted", args.scenario.replace(",", "+"))
    check_out(out)
    check_writable(out, "--out", folder=True)
    if args.ray is not None:
        from bt_assembly.suites.ray_backend import import_ray

        import_ray()
    if args.init and not os.path.isfile(args.init):
        from bt_assembly.errors import ConfigError

        raise ConfigError(f"{args.init}: file not found", field="--init")
    res = adapt(args.suite, args.scenario, out, trials=args.trials, episodes=args.episodes,
                heldout=args.heldout, workers=args.workers, ray=args.ray,
                residual=args.residual, space=args.space, init=args.init, seed=args.seed,
                progress=not args.quiet)
    if args.json:
        from bt_assembly.suites.report import report_json

        sys.stdout.write(report_json(res.report))
    else:
        rep = res.report
        for key, name in (("nominal_tuning", "nominal"), ("best_tuning", "best")):
            m = rep.get(key)
            if m:
                print(f"tuning  {name:>8s} (trial {m['trial']}): {m['successes']}/"
                      f"{m['episodes']}, median {m['median_time_s']:.2f} s, p95 "
                      f"{m['p95_peak_force_n']:.1f} N, unsafe {m['unsafe']}")
        for name, m in ((rep.get("heldout") or {}).get("metrics") or {}).items():
            print(f"held-out {name:>7s}: {m['successes']}/{m['episodes']}, median "
                  f"{m['median_time_s']:.2f} s, p95 {m['p95_peak_force_n']:.1f} N, unsafe "
                  f"{m['unsafe']}")
        print(rep["verdict"])
        print(f"wrote {', '.join(res.files)}")
    print(f"stage 1: {res.report['trials']} trials in {res.report['stage1_wall_s']:.0f} s",
          file=sys.stderr)
    return EXIT_OK if res.shipped else EXIT_NOT_BETTER


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``adapt`` (sets ``func``)."""
    from bt_assembly.suites.cli import MAX_WORKERS, add_ray_option

    p = subparsers.add_parser(
        "adapt", help="tune the skill's parameters (and a residual) to one suite row; ship "
        "the result only when it beats the nominal on held-out seeds",
        description=(__doc__ or "").split("\n\n")[2].replace("\n", " ").replace("``", ""))
    p.add_argument("--suite", required=True, metavar="FILE",
                   help="suite YAML, or the name of a shipped suite (suites/NAME.yaml)")
    p.add_argument("--scenario", required=True, metavar="ROW",
                   help="the suite row to adapt to; several joined by commas tune one "
                   "generalist on their union (each row's tuning and held-out seeds)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: adapted/<ROW>)")
    p.add_argument("--trials", type=int_range(1, 10000), default=20, metavar="N",
                   help="stage 1 trials, the nominal first (default 20)")
    p.add_argument("--episodes", type=int_range(1, 10000), default=10, metavar="K",
                   help="tuning seeds per trial (default 10)")
    p.add_argument("--heldout", type=int_range(1, 100000), default=50, metavar="M",
                   help="held-out seeds of the final comparison (default 50)")
    p.add_argument("--workers", type=int_range(1, MAX_WORKERS), default=1, metavar="K",
                   help="worker processes for a trial's episodes (default 1); with --ray and "
                   "no address, the local Ray instance's CPUs")
    add_ray_option(p)
    p.add_argument("--residual", type=int_range(0, 10**8), default=0, metavar="STEPS",
                   help="stage 2: train a residual for STEPS env steps on the tuned skill "
                   "(default 0: none)")
    p.add_argument("--init", metavar="POLICY",
                   help="with --residual: fine-tune this policy (a training run's "
                   "best_model.zip or checkpoint) instead of starting fresh")
    p.add_argument("--space", metavar="FILE",
                   help="space YAML narrowing the search (only/freeze/ranges)")
    p.add_argument("--seed", type=int_range(0, 2**31 - 1), default=0, metavar="S",
                   help="seed of the sampler (default 0)")
    p.add_argument("--list-space", action="store_true",
                   help="print the search space and exit")
    p.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_adapt)


def main(argv: list[str] | None = None) -> int:
    """``python -m bt_assembly.adapt.cli ...`` (the same as ``bt-assembly adapt ...``)."""
    return run_subcommand("adapt", add_subcommands, argv)


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["EXIT_NOT_BETTER", "add_subcommands", "cmd_adapt", "main"]
