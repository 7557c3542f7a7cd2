"""``bt-assembly sweep``: a grid of scenario overrides, each cell a seeded batch of episodes.

    bt-assembly sweep --suite FILE|NAME --grid KEY=LO:HI:N [KEY=LO:HI:N]
                      [--scenario NAME] [--controllers LIST] [--episodes N]
                      [--seed-offset K] [--workers K] [--ray [ADDRESS]] [--out DIR]
                      [--json] [--quiet]

Each ``--grid`` key is a numeric scenario field (``bt_assembly.sim.scenario``) set to ``N``
evenly spaced values from ``LO`` to ``HI`` (both included); one or two keys (a heat map's
axes). Every cell runs the suite scenario (``--scenario``, default the suite's first) with
those fields fixed, on the scenario's first ``N`` seeds (``--episodes``, default the
scenario's count; ``--seed-offset K`` adds K to each): the same seeds in every cell and for
every controller. All cells run in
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

This module holds the grid and the run; the outputs: :mod:`bt_assembly.suites.sweep_report`;
the command line: :mod:`bt_assembly.suites.cli`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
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
        """The axis label with its display unit (:func:`axis_unit`), e.g. ``clearance [mm]``."""
        return axis_unit(self.key)[0]


def axis_unit(key: str) -> tuple[str, float]:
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
    """A grid cell's name, ``key=value`` per axis joined by commas (``%g`` values)."""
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
    each cell (:func:`bt_assembly.suites.summary.summarize`)."""
    from bt_assembly.suites.controllers import task_overlays
    from bt_assembly.suites.episode import EpisodeTask
    from bt_assembly.suites.evaluate import precheck, run_tasks
    from bt_assembly.suites.summary import summarize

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
    overlays = task_overlays(ctrls)
    for cell in grid:
        values = base.with_overrides(cell, where="--grid").values
        label = cell_name(cell)
        for ctrl in names:
            policy, tree, _ = specs[ctrl]
            assert policy is not None
            tasks.extend(EpisodeTask(label, ctrl, i, seed, values,
                                     f"{suite.file}#{sc.name}[{label}]", tree, suite.gains,
                                     policy, overlay=overlays.get(ctrl))
                         for i, seed in enumerate(seeds))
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


__all__ = ["GridAxis", "SweepResult", "axis_unit", "cells", "parse_grid", "sweep",
           "training_region"]
