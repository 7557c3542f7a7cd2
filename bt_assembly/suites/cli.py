"""``bt-assembly eval``: run a scenario suite for each controller and report.

    bt-assembly eval --suite FILE|NAME [--controllers nominal,residual,per_skill,NAME=POLICY[@TREE]]
                     [--episodes N] [--seed-offset K]
                     [--ci] [--workers K] [--ray [ADDRESS]] [--json] [--out DIR]
                     [--scenario NAME ...] [--no-plots] [--list]

Runs every selected scenario of the suite for each controller on the same seeds, in ``K``
worker processes (default: the CPU count, at most 8) with a progress bar on stderr,
and writes ``report.md``, ``report.json`` and the plots into ``DIR`` (default
``runs/eval-<suite>``). ``--json`` prints the JSON report on stdout. ``--ci`` runs each
scenario's ``episodes_ci`` (those with 0 are left out); ``--episodes`` overrides the counts.
``--seed-offset K`` adds K to every episode seed: the same rows on seeds the suite's
expectations were not set from (the report lists the seeds run).
``--list`` validates the suite and prints its scenarios without running anything.
``--ray`` runs the episodes as Ray tasks instead, on a local Ray instance of ``K`` CPUs
(default: all of the machine's) or,
with an ADDRESS (``host:port`` of ``ray start --head``, or ``auto``), on that cluster; the
report is the same (optional extra: ``pip install -e '.[ray]'``).
Each controller is also compared with ``nominal`` seed by seed (success, peak force, time:
mean difference with a 95 % bootstrap interval), in the report and one line per controller.
``--controllers`` takes the built-in ``nominal``, ``residual`` (the shipped shared policy)
and ``per_skill`` (the shipped per-skill models on the per-skill tree), or ``NAME=POLICY``
for any policy file, ``NAME=POLICY@TREE`` to run it on another tree, ``NAME=adapted:DIR``
for an adapted skill folder (``bt-assembly adapt``); ``--adapted DIR`` adds that folder as the
controller ``adapted``.

Exit codes: 0 every expectation holds, 1 an expectation failed, 2 bad input (malformed suite,
unknown scenario or controller, unloadable tree or policy).

``bt-assembly sweep`` (its usage and outputs: :mod:`bt_assembly.suites.sweep`) is registered
here too; the two share the suite, worker and Ray options and the run's last line.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from bt_assembly.argtypes import SEED_MAX, int_range, run_subcommand
from bt_assembly.errors import BtAssemblyError
from bt_assembly.reader import check_writable

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
MAX_EPISODES = 1_000_000
"""Most episodes per scenario ``--episodes`` takes."""
MAX_WORKERS = 256
"""Most worker processes ``--workers`` starts."""


def default_workers() -> int:
    """The default local pool size: the CPU count, at most 8."""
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
    """``bt-assembly eval``: runs the suite (module docstring), writes the report and prints its
    lines; with ``--list`` only prints the selected scenarios. Returns 0 when every expectation
    holds, else 1."""
    from bt_assembly.suites.evaluate import episode_count, evaluate
    from bt_assembly.suites.report import write_report
    from bt_assembly.suites.suite import find_suite, given, load_suite
    from bt_assembly.suites.suite_model import seeds_text

    suite = load_suite(find_suite(args.suite)).with_seed_offset(args.seed_offset)
    controllers = with_adapted(args, suite)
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
    _start_ray(args)
    workers = resolve_workers(args)
    result = evaluate(suite, controllers=controllers, scenarios=names, episodes=args.episodes,
                      ci=args.ci, workers=workers, progress=not args.quiet, ray=args.ray)
    paths = write_report(result, out, plots=not args.no_plots)
    rep = result.report
    _show(rep, args.json, _eval_lines(rep), paths)
    for line in rep["failed"]:
        print(f"FAILED {line}", file=sys.stderr)
    print(_run_line(result.episodes_run, result.wall_s, workers, args.ray), file=sys.stderr)
    return EXIT_OK if rep["ok"] else EXIT_FAILED


def cmd_sweep(args: argparse.Namespace) -> int:
    """``bt-assembly sweep``: runs the grid (:mod:`bt_assembly.suites.sweep`), writes its outputs
    and prints one line per controller and cell; returns 0."""
    from bt_assembly.suites.suite import find_suite, load_suite
    from bt_assembly.suites.sweep import parse_grid, sweep
    from bt_assembly.suites.sweep_report import write_sweep

    suite = load_suite(find_suite(args.suite)).with_seed_offset(args.seed_offset)
    axes = parse_grid(args.grid)
    controllers = with_adapted(args, suite)
    if args.scenario:
        suite.get(args.scenario)
    _start_ray(args)
    workers = resolve_workers(args)
    out = args.out or os.path.join("runs", f"sweep-{suite.name}")
    check_writable(out, "--out", folder=True)
    result = sweep(suite, axes, scenario=args.scenario, controllers=controllers,
                   episodes=args.episodes, workers=workers, ray=args.ray,
                   progress=not args.quiet)
    paths = write_sweep(result, out, plots=not args.no_plots)
    rep = result.report
    _show(rep, args.json, _sweep_lines(rep), paths)
    print(_run_line(result.episodes_run, result.wall_s, workers, args.ray), file=sys.stderr)
    return EXIT_OK


def with_adapted(args: argparse.Namespace, suite: Any) -> Any:
    """``--controllers`` (default: the suite's), plus the controller ``adapted`` for
    ``--adapted DIR`` (None: the suite's controllers unchanged)."""
    from bt_assembly.suites.controllers import adapted_spec, parse_controllers

    controllers = parse_controllers(args.controllers) if args.controllers else None
    if not getattr(args, "adapted", None):
        return controllers
    base = list(controllers or suite.controllers)
    if any(c.name == "adapted" for c in base):
        raise BtAssemblyError("--adapted: a controller is already named 'adapted'")
    return tuple(base) + (adapted_spec("adapted", args.adapted),)


def _add_adapted_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--adapted", metavar="DIR",
                   help="also run the adapted skill folder DIR (bt-assembly adapt) as the "
                   "controller 'adapted' (the same as adding adapted=adapted:DIR)")


def _eval_lines(rep: dict[str, Any]) -> list[str]:
    """One line per scenario and controller of an eval report, then its paired comparisons."""
    lines = []
    for sc in rep["scenarios"]:
        for ctrl, row in sc["results"].items():
            if row["status"] == "skipped":
                lines.append(f"{sc['name']:>22s} {ctrl:>8s}: skipped")
                continue
            lines.append(f"{sc['name']:>22s} {ctrl:>8s}: success {row['success_rate']:.0%} "
                         f"({row['successes']}/{row['episodes']}), p95 peak force "
                         f"{row['p95_peak_force_n']:.1f} N, over limit "
                         f"{row.get('episodes_over_limit', 0)} ({row.get('ticks_over_limit', 0)}"
                         f" ticks), force trips {row.get('force_trips', 0)}, unsafe "
                         f"{row['unsafe_episodes']}, first-tick stops "
                         f"{row.get('first_tick_violations', 0)}: {row['status']}")
        for ctrl, cmp in sc.get("paired", {}).items():
            lines.append(f"{sc['name']:>22s} {ctrl:>8s}: {cmp['summary']}")
    return lines


def _sweep_lines(rep: dict[str, Any]) -> list[str]:
    """One line per controller and cell of a sweep report."""
    lines = []
    for row in rep["cells"]:
        t = row["median_time_to_insert_s"]
        lines.append(f"{row['controller']:>10s} {row['cell']}: success "
                     f"{row['successes']}/{row['episodes']}, median time "
                     f"{'–' if t is None else format(t, '.2f')} s, p95 peak force "
                     f"{row['p95_peak_force_n']:.1f} N")
    return lines


def _show(rep: dict[str, Any], as_json: bool, lines: list[str], paths: list[str]) -> None:
    """The JSON report on stdout (``--json``), else ``lines`` and the files written; then the
    report's notes on stderr."""
    from bt_assembly.suites.report import report_json

    if as_json:
        sys.stdout.write(report_json(rep))
    else:
        for line in lines:
            print(line)
        print(f"wrote {', '.join(paths)}")
    for note in rep["notes"]:
        print(f"note: {note}", file=sys.stderr)


def _start_ray(args: argparse.Namespace) -> None:
    """With ``--ray``, imports Ray now: a missing extra is a one-line error before anything
    runs."""
    if args.ray is not None:
        from bt_assembly.suites.ray_backend import import_ray

        import_ray()


def _run_line(episodes_run: int, wall_s: float, workers: int, ray: str | None) -> str:
    """The run's last line (stderr): how many episodes, in how long [s], on what."""
    where = (f"{workers} worker(s)" if ray is None
             else f"Ray {ray}" + (f", {workers} CPUs" if ray == "local" else ""))
    return f"{episodes_run} episodes in {wall_s:.1f} s ({where})"


def add_ray_option(p: argparse.ArgumentParser) -> None:
    """``--ray [ADDRESS]`` (shared by ``eval`` and ``sweep``)."""
    p.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                   help="run the episodes as Ray tasks: on a local Ray instance of --workers "
                   "CPUs, or on the cluster at ADDRESS (host:port of 'ray start --head', or "
                   "auto); needs pip install -e '.[ray]'")


def _add_suite_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--suite", required=True, metavar="FILE",
                   help="suite YAML, or the name of a shipped suite (suites/NAME.yaml)")


def _add_seed_offset_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed-offset", type=int_range(-SEED_MAX, SEED_MAX), default=0,
                   metavar="K", help="add K to every episode seed: the same rows on fresh "
                   "seeds (default 0: the suite's)")


def _add_workers_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int_range(1, MAX_WORKERS), default=None,
                   metavar="K", help=f"worker processes, 1 to {MAX_WORKERS} (default: CPU "
                   "count, at most 8); with --ray and no address, the local Ray instance's "
                   "CPUs (default: all of the machine's)")


def _add_sweep_subcommand(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from bt_assembly.suites import sweep

    doc = sweep.__doc__ or ""
    p = subparsers.add_parser(
        "sweep", help="run a grid of scenario overrides; CSV, heat maps and a summary",
        description=doc.split("\n\n")[2].replace("\n", " ").replace("``", ""))
    _add_suite_option(p)
    p.add_argument("--grid", nargs="+", action="extend", required=True, metavar="KEY=LO:HI:N",
                   help="a numeric scenario field and its N values from LO to HI (one or two)")
    p.add_argument("--scenario", metavar="NAME",
                   help="the suite scenario the grid overrides (default: the first)")
    p.add_argument("--controllers", metavar="LIST",
                   help="comma-separated controllers (default: the suite's)")
    _add_adapted_option(p)
    p.add_argument("--episodes", type=int_range(1, MAX_EPISODES), metavar="N",
                   help="episodes per cell (default: the scenario's)")
    _add_seed_offset_option(p)
    _add_workers_option(p)
    add_ray_option(p)
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/sweep-<suite>)")
    p.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``eval`` and ``sweep`` (sets ``func``)."""
    _add_sweep_subcommand(subparsers)
    p = subparsers.add_parser(
        "eval", help="run a scenario suite for each controller and write a report",
        description=__doc__.split("\n\n")[2].replace("\n", " ").replace("``", ""))
    _add_suite_option(p)
    p.add_argument("--controllers", metavar="LIST",
                   help="comma-separated controllers: nominal, residual, per_skill or "
                   "NAME=POLICY[@TREE], NAME=adapted:DIR (default: the suite's; "
                   "nominal,residual)")
    _add_adapted_option(p)
    p.add_argument("--episodes", type=int_range(1, MAX_EPISODES), metavar="N",
                   help="episodes per scenario (default: the suite's)")
    _add_seed_offset_option(p)
    p.add_argument("--ci", action="store_true",
                   help="the CI selection: each scenario's episodes_ci")
    _add_workers_option(p)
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
    return run_subcommand("eval", add_subcommands, argv)


if __name__ == "__main__":
    sys.exit(main())
