"""``bt-assembly sweep``: a grid of scenario overrides, each cell a seeded batch of episodes.

    bt-assembly sweep --suite FILE|NAME --grid KEY=LO:HI:N [KEY=LO:HI:N]
                      [--scenario NAME] [--controllers LIST] [--episodes N]
                      [--workers K] [--ray [ADDRESS]] [--out DIR] [--json] [--quiet]

Each ``--grid`` key is a numeric scenario field (``bt_assembly.sim.scenario``) set to ``N``
evenly spaced values from ``LO`` to ``HI`` (both included); one or two keys (a heat map's
axes). Every cell runs the suite scenario (``--scenario``, default the suite's first) with
those fields fixed, on the scenario's first ``N`` seeds (``--episodes``, default the
scenario's count): the same seeds in every cell and for every controller. All cells run in
one batch, on one local pool or on Ray (``--ray``), with the same records either way.

Writes into ``DIR`` (default ``runs/sweep-<suite>``):

``sweep.csv``           one row per controller and cell: the grid values, episodes,
                        successes, success rate and its 95 % Wilson interval, median time to
                        insert (successes), median and p95 peak force, unsafe episodes, crashes
``sweep.json``          the same with the per-episode records of every cell
``heatmap_<ctrl>.png``  success rate, median time to insert and p95 peak force over the grid,
                        with the paper's training region (the default scenario's ranges)
                        outlined
``summary.md``          the grid, the training region and the three tables per controller

Exit codes: 0 done, 2 bad input (a malformed grid, an unknown field or controller).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.errors import ConfigError
from bt_assembly.sim.scenario import SCENARIO_PARAMS, default_scenario
from bt_assembly.suites.controllers import ControllerSpec
from bt_assembly.suites.suite_model import Suite, SuiteScenario

MAX_AXES = 2
MAX_STEPS = 1000
_NUMERIC = {p.name: p for p in SCENARIO_PARAMS if p.kind in ("range", "float")}


@dataclass(frozen=True)
class GridAxis:
    """One swept scenario field and its values (SI units, as the scenario takes them)."""

    key: str
    values: tuple[float, ...]

    def label(self) -> str:
        return _unit(self.key)[0]


def _unit(key: str) -> tuple[str, float]:
    """Axis label and scale for display (metres are shown in mm)."""
    if key.endswith("_m"):
        return f"{key[:-2]} [mm]", 1e3
    if key.endswith("_rad"):
        return f"{key[:-4]} [rad]", 1.0
    if key.endswith("_n"):
        return f"{key[:-2]} [N]", 1.0
    if key.endswith("_s"):
        return f"{key[:-2]} [s]", 1.0
    return key, 1.0


def parse_grid(texts: list[str]) -> list[GridAxis]:
    """``KEY=LO:HI:N`` strings -> axes; each value checked against the field's range."""
    from bt_assembly.config import did_you_mean

    if not texts:
        raise ConfigError("give at least one KEY=LO:HI:N", field="--grid")
    if len(texts) > MAX_AXES:
        raise ConfigError(f"{len(texts)} keys given; a sweep has one or two (the heat map's "
                          "axes)", field="--grid")
    axes: list[GridAxis] = []
    for text in texts:
        key, eq, spec = text.partition("=")
        key = key.strip()
        parts = spec.split(":")
        if not eq or len(parts) != 3:
            raise ConfigError(f"{text!r}: expected KEY=LO:HI:N, e.g. tilt_alpha_rad=0:0.2:5",
                              field="--grid")
        if key not in _NUMERIC:
            other = {p.name for p in SCENARIO_PARAMS}
            why = ("is not a numeric scenario field" if key in other
                   else f"is not a scenario field{did_you_mean(key, _NUMERIC)}")
            raise ConfigError(f"{key!r} {why}", field=f"--grid {key}")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise ConfigError(f"{text!r}: LO and HI must be numbers", field=f"--grid {key}"
                              ) from None
        try:
            n = int(parts[2])
        except ValueError:
            raise ConfigError(f"{text!r}: N must be an integer", field=f"--grid {key}"
                              ) from None
        if not 1 <= n <= MAX_STEPS:
            raise ConfigError(f"{text!r}: N must be in [1, {MAX_STEPS}]", field=f"--grid {key}")
        if n == 1 and lo != hi:
            raise ConfigError(f"{text!r}: one step needs LO == HI", field=f"--grid {key}")
        if any(a.key == key for a in axes):
            raise ConfigError(f"{key!r} is given twice", field="--grid")
        values = tuple(float(v) for v in np.round(np.linspace(lo, hi, n), 12))
        for v in (values[0], values[-1]):
            _NUMERIC[key].check(v, f"--grid {key}")
        axes.append(GridAxis(key, values))
    return axes


def training_region(key: str) -> tuple[float, float]:
    """The paper's training conditions for ``key``: the default scenario's ``(lo, hi)``."""
    v = default_scenario()[key]
    if isinstance(v, tuple):
        return float(v[0]), float(v[1])
    return float(v), float(v)


def cells(axes: list[GridAxis]) -> list[dict[str, float]]:
    """Every combination of the axes' values, the first axis varying fastest."""
    out: list[dict[str, float]] = [{}]
    for ax in axes:
        out = [{**c, ax.key: v} for v in ax.values for c in out]
    return out


def cell_name(cell: dict[str, float]) -> str:
    return ",".join(f"{k}={v:g}" for k, v in cell.items())


@dataclass
class SweepResult:
    """``report`` (JSON-friendly, depends only on the seeds) and the wall time."""

    report: dict[str, Any]
    wall_s: float = 0.0
    episodes_run: int = 0
    notes: list[str] = field(default_factory=list)


def sweep(suite: Suite, axes: list[GridAxis], *, scenario: str | None = None,
          controllers: tuple[ControllerSpec, ...] | None = None, episodes: int | None = None,
          workers: int = 1, ray: str | None = None, progress: bool = False) -> SweepResult:
    """Runs every cell of the grid for each controller (one batch of tasks) and summarises
    each cell (:func:`bt_assembly.suites.evaluate.summarize`)."""
    from bt_assembly.suites.evaluate import EpisodeTask, precheck, run_tasks, summarize

    t0 = time.perf_counter()
    sc: SuiteScenario = suite.get(scenario) if scenario else suite.scenarios[0]
    ctrls = controllers or suite.controllers
    specs = precheck(suite, ctrls)
    n = episodes if episodes is not None else sc.episodes
    if n < 1:
        raise ConfigError(f"{n} is not a positive number of episodes", field="--episodes")
    try:
        seeds = sc.seed_list(n)
    except ConfigError as exc:
        raise ConfigError(exc.reason, file=suite.file, line=sc.line,
                          field=f"scenarios.{sc.name}.seeds") from None
    base = sc.scenario()
    grid = cells(axes)
    notes = [specs[c.name][2] or "" for c in ctrls if specs[c.name][0] is None]
    names = [c.name for c in ctrls if specs[c.name][0] is not None]
    tasks: list[EpisodeTask] = []
    for cell in grid:
        values = base.with_overrides(cell, where="--grid").values
        label = cell_name(cell)
        for ctrl in names:
            policy, tree, _ = specs[ctrl]
            assert policy is not None
            tasks.extend(EpisodeTask(label, ctrl, i, seed, values,
                                     f"{suite.file}#{sc.name}[{label}]", tree, suite.gains,
                                     policy) for i, seed in enumerate(seeds))
    results = run_tasks(tasks, workers=workers, progress=progress, ray=ray,
                        desc=f"sweep {suite.name}/{sc.name}")
    by_cell: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        by_cell.setdefault((r["scenario"], r["controller"]), []).append(r)
    rows = []
    for cell in grid:
        label = cell_name(cell)
        for ctrl in names:
            eps = sorted(by_cell.get((label, ctrl), []), key=lambda e: e["index"])
            stats = summarize(eps, None)
            rows.append({"controller": ctrl, "cell": label, "values": cell,
                         **{k: stats[k] for k in ("episodes", "successes", "success_rate",
                                                  "success_ci95", "median_time_to_insert_s",
                                                  "median_peak_force_n", "p95_peak_force_n",
                                                  "unsafe_episodes", "crashes", "failures")},
                         "per_episode": stats["per_episode"]})
    report: dict[str, Any] = {
        "suite": suite.name, "file": suite.file, "scenario": sc.name, "tree": suite.tree,
        "gains": suite.gains, "controllers": names, "seeds": seeds, "episodes_per_cell": n,
        "grid": [{"key": a.key, "values": list(a.values)} for a in axes],
        "training_region": {a.key: list(training_region(a.key)) for a in axes},
        "base_conditions": sc.conditions_json(), "cells": rows,
        "notes": sorted(set(x for x in notes if x)),
    }
    return SweepResult(report, time.perf_counter() - t0, len(tasks), list(report["notes"]))


# -- output ---------------------------------------------------------------------------------
CSV_COLUMNS = ("controller", "episodes", "successes", "success_rate", "success_ci95_lo",
               "success_ci95_hi", "median_time_to_insert_s", "median_peak_force_n",
               "p95_peak_force_n", "unsafe_episodes", "crashes")


def csv_text(report: dict[str, Any]) -> str:
    keys = [g["key"] for g in report["grid"]]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([CSV_COLUMNS[0], *keys, *CSV_COLUMNS[1:]])
    for row in report["cells"]:
        ci = row["success_ci95"] or [None, None]
        vals = {**row, "success_ci95_lo": ci[0], "success_ci95_hi": ci[1]}
        w.writerow([row["controller"], *(repr(row["values"][k]) for k in keys),
                    *("" if vals[c] is None else vals[c] for c in CSV_COLUMNS[1:])])
    return buf.getvalue()


METRICS = (("success_rate", "success rate", "RdYlGn", (0.0, 1.0), "{:.0%}"),
           ("median_time_to_insert_s", "median time to insert [s]", "viridis_r", None,
            "{:.1f}"),
           ("p95_peak_force_n", "p95 peak force [N]", "magma_r", None, "{:.1f}"))


def _edges(values: list[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        d = abs(v[0]) * 0.5 or 0.5
        return np.array([v[0] - d, v[0] + d])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def _grid_matrix(report: dict[str, Any], ctrl: str, metric: str) -> np.ndarray:
    axes = report["grid"]
    xs = axes[0]["values"]
    ys = axes[1]["values"] if len(axes) > 1 else [0.0]
    m = np.full((len(ys), len(xs)), np.nan)
    for row in report["cells"]:
        if row["controller"] != ctrl:
            continue
        i = xs.index(row["values"][axes[0]["key"]])
        j = ys.index(row["values"][axes[1]["key"]]) if len(axes) > 1 else 0
        val = row[metric]
        m[j, i] = np.nan if val is None else float(val)
    return m


def plot_heatmap(report: dict[str, Any], ctrl: str) -> bytes:
    """PNG: the three metrics of one controller over the grid, the training region dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.patheffects as pe
    import matplotlib.pyplot as plt

    halo = [pe.withStroke(linewidth=2.2, foreground="white")]

    axes = report["grid"]
    xk = axes[0]["key"]
    xlabel, xs = _unit(xk)
    xe = _edges(axes[0]["values"]) * xs
    two = len(axes) > 1
    if two:
        yk = axes[1]["key"]
        ylabel, ys = _unit(yk)
        ye = _edges(axes[1]["values"]) * ys
    else:
        ye = np.array([0.0, 1.0])
    fig, axs = plt.subplots(1, len(METRICS), figsize=(4.6 * len(METRICS), 3.9 if two else 2.2))
    for ax, (metric, title, cmap, lim, fmt) in zip(axs, METRICS, strict=True):
        m = _grid_matrix(report, ctrl, metric)
        cm = plt.get_cmap(cmap).with_extremes(bad="lightgrey")
        kw = {"vmin": lim[0], "vmax": lim[1]} if lim else {}
        mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(m), cmap=cm, shading="flat", **kw)
        fig.colorbar(mesh, ax=ax, shrink=0.85)
        xc = (xe[1:] + xe[:-1]) / 2
        yc = (ye[1:] + ye[:-1]) / 2
        for j, y in enumerate(yc):
            for i, x in enumerate(xc):
                ax.text(x, y, "–" if np.isnan(m[j, i]) else fmt.format(m[j, i]),
                        ha="center", va="center", fontsize=7, path_effects=halo)
        lo, hi = (np.array(report["training_region"][xk]) * xs)
        if two:
            ylo, yhi = (np.array(report["training_region"][yk]) * ys)
        else:
            ylo, yhi = ye[0], ye[-1]
        ax.add_patch(mpatches.Rectangle((lo, ylo), hi - lo, yhi - ylo, fill=False, lw=3.2,
                                        ec="white", clip_on=True))
        ax.add_patch(mpatches.Rectangle((lo, ylo), hi - lo, yhi - ylo, fill=False, lw=1.8,
                                        ls="--", ec="black", clip_on=True,
                                        label="paper's training region"))
        ax.set_xlim(xe[0], xe[-1])
        ax.set_ylim(ye[0], ye[-1])
        ax.set_xlabel(xlabel)
        if len(xc) <= 12:
            ax.set_xticks(xc, [f"{v:.4g}" for v in xc])
        if two:
            ax.set_ylabel(ylabel)
            if len(yc) <= 12:
                ax.set_yticks(yc, [f"{v:.4g}" for v in yc])
        else:
            ax.set_yticks([])
        ax.set_title(title, fontsize=10)
    axs[0].legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.suptitle(f"sweep {report['suite']}/{report['scenario']}: {ctrl}, "
                 f"{report['episodes_per_cell']} seeded episodes per cell", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _table(report: dict[str, Any], ctrl: str, metric: str, fmt: str) -> list[str]:
    axes = report["grid"]
    m = _grid_matrix(report, ctrl, metric)
    xk = axes[0]["key"]
    if len(axes) > 1:
        yk = axes[1]["key"]
        head = f"| {yk} \\ {xk} | " + " | ".join(f"{v:g}" for v in axes[0]["values"]) + " |"
        ys = axes[1]["values"]
    else:
        head = f"| {xk} | " + " | ".join(f"{v:g}" for v in axes[0]["values"]) + " |"
        ys = [None]
    lines = [head, "|" + "---|" * (len(axes[0]["values"]) + 1)]
    for j, y in enumerate(ys):
        cells_ = ["–" if np.isnan(v) else fmt.format(v) for v in m[j]]
        lines.append(f"| {'' if y is None else format(y, 'g')} | " + " | ".join(cells_) + " |")
    return lines


def markdown(report: dict[str, Any], images: dict[str, str]) -> str:
    reg = ", ".join(f"{k} ∈ [{lo:g}, {hi:g}]" for k, (lo, hi)
                    in report["training_region"].items())
    grid = "; ".join(f"{g['key']}: " + ", ".join(f"{v:g}" for v in g["values"])
                     for g in report["grid"])
    seeds = report["seeds"]
    lines = [f"# Sweep {report['suite']}/{report['scenario']}", "",
             f"* grid: {grid}",
             f"* {report['episodes_per_cell']} episodes per cell, seeds {seeds[0]}–{seeds[-1]} "
             "(the same in every cell and for every controller)",
             f"* tree `{report['tree']}`, gains `{report['gains']}`",
             f"* other conditions: the scenario's ({json.dumps(report['base_conditions'])})",
             f"* the paper's training region (outlined in the heat maps): {reg}", ""]
    for ctrl in report["controllers"]:
        lines += [f"## {ctrl}", ""]
        if ctrl in images:
            lines += [f"![{ctrl}]({images[ctrl]})", ""]
        for metric, title, *_rest in METRICS:
            lines += [f"{title}:", "", *_table(report, ctrl, metric, "{:.2f}"), ""]
        rows = [r for r in report["cells"] if r["controller"] == ctrl]
        worst = min(rows, key=lambda r: r["success_rate"])
        best = max(rows, key=lambda r: r["success_rate"])
        if worst["success_rate"] == best["success_rate"]:
            lines += [f"Every cell: {best['successes']}/{best['episodes']} inserted.", ""]
        else:
            lines += [f"Lowest success: {worst['cell']} ({worst['successes']}/"
                      f"{worst['episodes']}); highest: {best['cell']} ({best['successes']}/"
                      f"{best['episodes']}).", ""]
    for note in report["notes"]:
        lines.append(f"note: {note}")
    return "\n".join(lines).rstrip() + "\n"


def write_sweep(result: SweepResult, out_dir: str | os.PathLike[str],
                plots: bool = True) -> list[str]:
    """Writes ``sweep.csv``, ``sweep.json``, the heat maps and ``summary.md`` (each
    atomically) into ``out_dir``; returns their paths."""
    from bt_assembly.suites.report import atomic_write, report_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rep = result.report
    images: dict[str, str] = {}
    paths = []
    if plots:
        for ctrl in rep["controllers"]:
            name = f"heatmap_{ctrl}.png"
            atomic_write(out / name, plot_heatmap(rep, ctrl))
            images[ctrl] = name
            paths.append(os.fspath(out / name))
    atomic_write(out / "sweep.csv", csv_text(rep))
    atomic_write(out / "sweep.json", report_json(rep))
    atomic_write(out / "summary.md", markdown(rep, images))
    return [os.fspath(out / "sweep.csv"), os.fspath(out / "sweep.json"),
            os.fspath(out / "summary.md"), *paths]


# -- command line ---------------------------------------------------------------------------
def cmd_sweep(args: argparse.Namespace) -> int:
    from bt_assembly.reader import check_writable
    from bt_assembly.suites.cli import resolve_workers
    from bt_assembly.suites.controllers import parse_controllers
    from bt_assembly.suites.suite import find_suite, load_suite

    suite = load_suite(find_suite(args.suite))
    axes = parse_grid(args.grid)
    controllers = parse_controllers(args.controllers) if args.controllers else None
    if args.scenario:
        suite.get(args.scenario)
    if args.ray is not None:
        from bt_assembly.suites.backends import import_ray

        import_ray()
    workers = resolve_workers(args)
    out = args.out or os.path.join("runs", f"sweep-{suite.name}")
    check_writable(out, "--out", folder=True)
    result = sweep(suite, axes, scenario=args.scenario, controllers=controllers,
                   episodes=args.episodes, workers=workers, ray=args.ray,
                   progress=not args.quiet)
    paths = write_sweep(result, out, plots=not args.no_plots)
    rep = result.report
    if args.json:
        from bt_assembly.suites.report import report_json

        sys.stdout.write(report_json(rep))
    else:
        for row in rep["cells"]:
            t = row["median_time_to_insert_s"]
            print(f"{row['controller']:>10s} {row['cell']}: success "
                  f"{row['successes']}/{row['episodes']}, median time "
                  f"{'–' if t is None else format(t, '.2f')} s, p95 peak force "
                  f"{row['p95_peak_force_n']:.1f} N")
        print(f"wrote {', '.join(paths)}")
    for note in rep["notes"]:
        print(f"note: {note}", file=sys.stderr)
    where = (f"{workers} worker(s)" if args.ray is None
             else f"Ray {args.ray}" + (f", {workers} CPUs" if args.ray == "local" else ""))
    print(f"{result.episodes_run} episodes in {result.wall_s:.1f} s ({where})", file=sys.stderr)
    return 0


def add_sweep_subcommand(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Registers ``sweep`` (sets ``func``)."""
    from bt_assembly.argtypes import int_range
    from bt_assembly.suites.cli import MAX_EPISODES, MAX_WORKERS, add_ray_option

    doc = __doc__ or ""
    p = subparsers.add_parser(
        "sweep", help="run a grid of scenario overrides; CSV, heat maps and a summary",
        description=doc.split("\n\n")[2].replace("\n", " ").replace("``", ""))
    p.add_argument("--suite", required=True, metavar="FILE",
                   help="suite YAML, or the name of a shipped suite (tests/scenarios/NAME.yaml)")
    p.add_argument("--grid", nargs="+", action="extend", required=True, metavar="KEY=LO:HI:N",
                   help="a numeric scenario field and its N values from LO to HI (one or two)")
    p.add_argument("--scenario", metavar="NAME",
                   help="the suite scenario the grid overrides (default: the first)")
    p.add_argument("--controllers", metavar="LIST",
                   help="comma-separated controllers (default: the suite's)")
    p.add_argument("--episodes", type=int_range(1, MAX_EPISODES), metavar="N",
                   help="episodes per cell (default: the scenario's)")
    p.add_argument("--workers", type=int_range(1, MAX_WORKERS), default=None,
                   metavar="K", help=f"worker processes, 1 to {MAX_WORKERS} (default: CPU "
                   "count, at most 8); with --ray and no address, the local Ray instance's "
                   "CPUs (default: all of the machine's)")
    add_ray_option(p)
    p.add_argument("--out", metavar="DIR", help="output folder (default: runs/sweep-<suite>)")
    p.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    p.add_argument("--no-plots", action="store_true", help="skip the heat maps")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


__all__ = ["GridAxis", "SweepResult", "cells", "csv_text", "parse_grid", "plot_heatmap",
           "sweep", "training_region", "write_sweep"]
