"""``bt-assembly eval``: run a scenario suite for each controller and report.

    bt-assembly eval --suite FILE|NAME [--controllers nominal,residual,per_skill,NAME=POLICY[@TREE]]
                     [--episodes N]
                     [--ci] [--workers K] [--ray [ADDRESS]] [--json] [--out DIR]
                     [--scenario NAME ...] [--no-plots] [--list]

Runs every selected scenario of the suite for each controller on the same seeds, in ``K``
worker processes (default: the CPU count, at most 8) with a progress bar on stderr,
and writes ``report.md``, ``report.json`` and the plots into ``DIR`` (default
``runs/eval-<suite>``). ``--json`` prints the JSON report on stdout. ``--ci`` runs each
scenario's ``episodes_ci`` (those with 0 are left out); ``--episodes`` overrides the counts.
``--list`` validates the suite and prints its scenarios without running anything.
``--ray`` runs the episodes as Ray tasks instead, on a local Ray instance of ``K`` CPUs
(default: all of the machine's) or,
with an ADDRESS (``host:port`` of ``ray start --head``, or ``auto``), on that cluster; the
report is the same (optional extra: ``pip install -e '.[ray]'``).
Each controller is also compared with ``nominal`` seed by seed (success, peak force, time:
mean difference with a 95 % bootstrap interval), in the report and one line per controller.
``--controllers`` takes the built-in ``nominal``, ``residual`` (the shipped shared policy)
and ``per_skill`` (the shipped per-skill models on the per-skill tree), or ``NAME=POLICY``
for any policy file, ``NAME=POLICY@TREE`` to run it on another tree.

Exit codes: 0 every expectation holds, 1 an expectation failed, 2 bad input (malformed suite,
unknown scenario or controller, unloadable tree or policy).
"""

from __future__ import annotations

import argparse
import os
import sys

from bt_assembly.argtypes import int_range
from bt_assembly.errors import BtAssemblyError
from bt_assembly.reader import check_writable

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
MAX_EPISODES = 1_000_000
"""Most episodes per scenario ``--episodes`` takes."""
MAX_WORKERS = 256
"""Most worker processes ``--workers`` starts."""


def default_workers() -> int:
    return max(1, min(8, os.cpu_count() or 1))


def resolve_workers(args: argparse.Namespace) -> int:
    """``--workers`` as given, else the default: the CPU count (at most 8) for the local
    pool, every CPU of the machine for a local Ray instance (``--ray`` without address)."""
    if args.workers is not None:
        return int(args.workers)
    if args.ray == "local":
        return max(1, os.cpu_count() or 1)
    return default_workers()


def cmd_eval(args: argparse.Namespace) -> int:
    from bt_assembly.suites.controllers import parse_controllers
    from bt_assembly.suites.evaluate import episode_count, evaluate
    from bt_assembly.suites.report import report_json, write_report
    from bt_assembly.suites.suite import find_suite, given, load_suite
    from bt_assembly.suites.suite_model import seeds_text

    suite = load_suite(find_suite(args.suite))
    controllers = parse_controllers(args.controllers) if args.controllers else None
    names = list(args.scenario or [])
    chosen = suite.select(names)
    if args.list:
        for sc in chosen:
            n = episode_count(sc, args.episodes, args.ci)
            seeds = seeds_text(sc.seed_list(n)) if n else "-"
            exp = "; ".join(f"{c}: " + ", ".join(f"{k}={v}" for k, v in e.items()
                                                 if given(v))
                            for c, e in sc.expect.items()) or "none"
            print(f"{sc.name}: {n} episodes (seeds {seeds}); expectations {exp}")
        return EXIT_OK
    out = args.out or os.path.join("runs", f"eval-{suite.name}")
    check_writable(out, "--out", folder=True)
    if args.ray is not None:
        from bt_assembly.suites.backends import import_ray

        import_ray()  # a missing extra is a one-line error before anything runs
    workers = resolve_workers(args)
    result = evaluate(suite, controllers=controllers, scenarios=names, episodes=args.episodes,
                      ci=args.ci, workers=workers, progress=not args.quiet, ray=args.ray)
    paths = write_report(result, out, plots=not args.no_plots)
    rep = result.report
    if args.json:
        sys.stdout.write(report_json(rep))
    else:
        for sc in rep["scenarios"]:
            for ctrl, row in sc["results"].items():
                if row["status"] == "skipped":
                    print(f"{sc['name']:>22s} {ctrl:>8s}: skipped")
                    continue
                print(f"{sc['name']:>22s} {ctrl:>8s}: success {row['success_rate']:.0%} "
                      f"({row['successes']}/{row['episodes']}), p95 peak force "
                      f"{row['p95_peak_force_n']:.1f} N, unsafe {row['unsafe_episodes']}: "
                      f"{row['status']}")
            for ctrl, cmp in sc.get("paired", {}).items():
                print(f"{sc['name']:>22s} {ctrl:>8s}: {cmp['summary']}")
        print(f"wrote {', '.join(paths)}")
    for note in rep["notes"]:
        print(f"note: {note}", file=sys.stderr)
    for line in rep["failed"]:
        print(f"FAILED {line}", file=sys.stderr)
    where = (f"{workers} worker(s)" if args.ray is None
             else f"Ray {args.ray}" + (f", {workers} CPUs" if args.ray == "local" else ""))
    print(f"{result.episodes_run} episodes in {result.wall_s:.1f} s ({where})",
          file=sys.stderr)
    return EXIT_OK if rep["ok"] else EXIT_FAILED


def add_ray_option(p: argparse.ArgumentParser) -> None:
    """``--ray [ADDRESS]`` (shared by ``eval`` and ``sweep``)."""
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the episodes as Ray tasks: on a local Ray instance of --workers "
                   "CPUs, or on the cluster at ADDRESS (host:port of 'ray start --head', or "
                   "auto); needs pip install -e '.[ray]'")


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``eval`` and ``sweep`` (sets ``func``)."""
    from bt_assembly.suites.sweep import add_sweep_subcommand

    add_sweep_subcommand(subparsers)
    p = subparsers.add_parser(
        "eval", help="run a scenario suite for each controller and write a report",
        description=__doc__.split("\n\n")[2].replace("\n", " ").replace("``", ""))
    p.add_argument("--suite", required=True, metavar="FILE",
                   help="suite YAML, or the name of a shipped suite (tests/scenarios/NAME.yaml)")
    p.add_argument("--controllers", metavar="LIST",
                   help="comma-separated controllers: nominal, residual, per_skill or "
                   "NAME=POLICY[@TREE] (default: the suite's; nominal,residual)")
    p.add_argument("--episodes", type=int_range(1, MAX_EPISODES), metavar="N",
                   help="episodes per scenario (default: the suite's)")
    p.add_argument("--ci", action="store_true",
                   help="the CI selection: each scenario's episodes_ci")
    p.add_argument("--workers", type=int_range(1, MAX_WORKERS), default=None,
                   metavar="K", help=f"worker processes, 1 to {MAX_WORKERS} (default: CPU "
                   "count, at most 8); with --ray and no address, the local Ray instance's "
                   "CPUs (default: all of the machine's)")
    add_ray_option(p)
    p.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/eval-<suite>)")
    p.add_argument("--scenario", nargs="+", action="extend", metavar="NAME",
                   help="run only these scenarios (repeatable)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--list", action="store_true",
                   help="validate the suite, list its scenarios and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_eval)


def main(argv: list[str] | None = None) -> int:
    """``python -m bt_assembly.suites.cli ...`` (the same as ``bt-assembly eval ...``)."""
    parser = argparse.ArgumentParser(prog="bt-assembly")
    sub = parser.add_subparsers(dest="command", required=True)
    add_subcommands(sub)
    args = parser.parse_args(["eval", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args))
    except BtAssemblyError as exc:
        print(f"bt-assembly: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
