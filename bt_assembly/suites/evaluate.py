"""Running a suite: every selected scenario for each controller on the same seeds, in
parallel worker processes, summarised per scenario and controller and checked against the
suite's expectations.

:func:`evaluate` resolves the controllers and checks every input first (:func:`precheck`),
builds one :class:`~bt_assembly.suites.episode.EpisodeTask` per scenario, controller and seed
(:func:`build_tasks`), runs them in this process, a worker pool or as Ray tasks
(:func:`run_tasks`), and assembles the report: each row's statistics and expectations
(:mod:`bt_assembly.suites.summary`), the paired comparison of each controller with
:data:`~bt_assembly.suites.expectations.BASELINE` (:mod:`bt_assembly.suites.paired`), the
notes and the failure lines. The episodes depend on their tasks alone
(:mod:`bt_assembly.suites.episode`), so the report does not depend on the backend or the
number of workers.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.suites.controllers import (
    ControllerSpec,
    cached_policies,
    parse_controllers,
    per_skill_tree_path,
    resolve_controller,
    task_overlays,
)
from bt_assembly.suites.episode import EpisodeTask, run_episode
from bt_assembly.suites.expectations import BASELINE, check_paired_expectations, failure_lines
from bt_assembly.suites.paired import paired_comparison
from bt_assembly.suites.suite_model import Suite, SuiteScenario
from bt_assembly.suites.summary import skipped_row, summarize

TRACES_KEPT = 3
"""Force traces kept per scenario and controller (the first episodes), for the plots."""


@dataclass
class EvalResult:
    """``report`` (the JSON), ``traces`` ``{(scenario, controller): [(seed, trace, limit)]}``
    and the wall time (not part of the report, which depends only on the seeds)."""

    report: dict[str, Any]
    traces: dict[tuple[str, str], list[tuple[int, list[list[float]], float]]] = field(
        default_factory=dict)
    wall_s: float = 0.0
    episodes_run: int = 0

    @property
    def ok(self) -> bool:
        """Whether every checked expectation of the report holds."""
        return bool(self.report["ok"])


def episode_count(sc: SuiteScenario, episodes: int | None, ci: bool) -> int:
    """Episodes of ``sc`` to run: ``episodes`` when given, else its ``episodes_ci`` with ``ci``,
    else its ``episodes``."""
    if episodes is not None:
        return episodes
    return sc.episodes_ci if ci else sc.episodes


Resolved = dict[str, tuple[str | None, str, str | None]]


def precheck(suite: Suite, controllers: Sequence[ControllerSpec]) -> Resolved:
    """``{name: (policy, tree, note)}`` for each controller, after loading every tree, the
    gains and every policy and checking that each policy covers its tree's residual leaves
    (so bad input fails before any episode runs)."""
    from bt_assembly.control.gains import load_gains
    from bt_assembly.skills.actions import check_policy_keys
    from bt_assembly.skills.loader import load_tree

    load_tree(suite.tree)
    load_gains(suite.gains)
    out: Resolved = {}
    for c in controllers:
        policy, tree, note = resolve_controller(c, suite.tree)
        overlay = None
        if c.adapted is not None:  # the overlay fits the tree and the gains
            from bt_assembly.suites.adapted import load_adapted

            overlay = load_adapted(c.adapted).overlay
            load_gains(suite.gains, overlay.gains, overlay.file)
            load_tree(tree, overlay=overlay)
        if policy is not None and policy != "none":
            check_policy_keys(load_tree(tree, overlay=overlay).root,
                              cached_policies(policy, tree),
                              f"controller {c.name} ({policy})")
        out[c.name] = (policy, tree, note)
    return out


def build_tasks(suite: Suite, scenarios: Sequence[SuiteScenario], controllers: Sequence[str],
                specs: Resolved, episodes: int | None, ci: bool,
                overlays: dict[str, dict[str, Any]] | None = None,
                ) -> tuple[list[EpisodeTask], dict[tuple[str, str], str]]:
    """The episode tasks and the notes of the rows that will not run (keyed by scenario and
    controller name); ``overlays`` holds the overlay of each adapted controller
    (:func:`~bt_assembly.suites.controllers.task_overlays`)."""
    tasks, skipped = [], {}
    for sc in scenarios:
        n = episode_count(sc, episodes, ci)
        try:
            seeds = sc.seed_list(n)
        except ConfigError as exc:
            raise ConfigError(exc.reason, file=suite.file, line=sc.line,
                              field=f"scenarios.{sc.name}.seeds") from None
        values = sc.scenario().values
        for name in controllers:
            policy, tree, note = specs[name]
            if policy is None:
                skipped[(sc.name, name)] = note or f"{name}: unavailable"
                continue
            for i, seed in enumerate(seeds):
                tasks.append(EpisodeTask(sc.name, name, i, seed, values,
                                         f"{suite.file}#{sc.name}", tree, suite.gains,
                                         policy, keep_trace=i < TRACES_KEPT,
                                         overlay=(overlays or {}).get(name)))
    return tasks, skipped


def run_tasks(tasks: Sequence[EpisodeTask], workers: int = 1, progress: bool = False,
              desc: str = "episodes", ray: str | None = None) -> list[dict[str, Any]]:
    """Runs the tasks and returns the results in task order: with ``ray`` (an address, or
    ``local`` for a local instance of ``workers`` CPUs) as Ray tasks, else in this process
    for one worker, else in a pool of ``workers`` processes
    (:mod:`bt_assembly.suites.pool`, :mod:`bt_assembly.suites.ray_backend`). The records are
    the same either way."""
    from tqdm import tqdm

    from bt_assembly.suites.pool import LocalPool
    from bt_assembly.suites.ray_backend import RaySession, run_ray

    def bar() -> Any:
        return tqdm(total=len(tasks), desc=desc, file=sys.stderr, disable=not progress,
                    dynamic_ncols=True)

    if ray is not None:
        with RaySession(ray, num_cpus=workers if ray == "local" else None), \
                bar() as b:
            return run_ray(tasks, on_result=lambda i, r: b.update(1))
    if workers <= 1 or len(tasks) <= 1:
        out = []
        with bar() as b:
            for t in tasks:
                out.append(run_episode(t))
                b.update(1)
        return out
    # The pool first: forked workers (LocalPool(start_method="fork")) want no thread running.
    with LocalPool(min(workers, len(tasks)), warm_tasks=tasks) as pool, bar() as b:
        return pool.run(tasks, on_result=lambda i, r: b.update(1))


def evaluate(suite: Suite, *, controllers: Sequence[str | ControllerSpec] | None = None,
             scenarios: Sequence[str] | None = None, episodes: int | None = None,
             ci: bool = False, workers: int = 1, progress: bool = False,
             ray: str | None = None) -> EvalResult:
    """Runs the selected scenarios (all; with ``ci`` those whose ``episodes_ci`` > 0) for
    each controller and checks the expectations. ``episodes`` overrides the counts; ``ray``
    runs the episodes as Ray tasks (see :func:`run_tasks`)."""
    t0 = time.perf_counter()
    ctrls = parse_controllers(list(controllers)) if controllers else suite.controllers
    if episodes is not None and episodes < 1:
        raise ConfigError(f"{episodes} is not a positive number of episodes", field="--episodes")
    chosen = suite.select(scenarios)
    notes = [f"{s.name}: not in the CI selection (episodes_ci: 0)" for s in chosen
             if episode_count(s, episodes, ci) == 0 and scenarios]
    chosen = [s for s in chosen if episode_count(s, episodes, ci) > 0]
    specs = precheck(suite, ctrls)
    names = [c.name for c in ctrls]
    same = {os.path.realpath(p) for p in (resource("trees", "assembly.yaml"),
                                          per_skill_tree_path())}
    if (specs.get("per_skill", (None,))[0] is not None
            and os.path.realpath(suite.tree) not in same):
        notes.append(f"per_skill ran on {per_skill_tree_path()}, not on the suite's tree "
                     f"{suite.tree} (declare NAME=POLICY@TREE to run a manifest on another "
                     "tree)")
    tasks, skipped = build_tasks(suite, chosen, names, specs, episodes, ci,
                                 task_overlays(ctrls))
    results = run_tasks(tasks, workers=workers, progress=progress, desc=f"eval {suite.name}",
                        ray=ray)
    by_row: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in results:
        by_row.setdefault((r["scenario"], r["controller"]), []).append(r)
    notes.extend(skipped.values())
    report_scenarios = []
    traces: dict[tuple[str, str], list[tuple[int, list[list[float]], float]]] = {}
    for sc in chosen:
        n = episode_count(sc, episodes, ci)
        rows: dict[str, Any] = {}
        ran: dict[str, list[dict[str, Any]]] = {}
        limit = float(sc.scenario()["force_limit_n"])
        for ctrl in names:
            if (sc.name, ctrl) in skipped:
                rows[ctrl] = skipped_row(skipped[(sc.name, ctrl)])
                continue
            eps = sorted(by_row.get((sc.name, ctrl), []), key=lambda e: e["index"])
            row = summarize(eps, sc.expect.get(ctrl))
            mode = sc.scenario()["fault_action"]
            if mode != "none" and not any(e["fault_action_calls"] for e in eps):
                note = (f"{ctrl}: fault_action={mode} was not exercised: the tree never "
                        "consulted the residual policy (skipped, not a pass)")
                row.update(status="skipped", note=note, expectations=[])
                notes.append(note)
            rows[ctrl] = row
            if row["status"] != "skipped":
                ran[ctrl] = eps
            traces[(sc.name, ctrl)] = [(e["seed"], e["trace"], limit) for e in eps
                                       if e.get("trace")]
        paired = ({c: paired_comparison(ran[BASELINE], e, against=BASELINE)
                   for c, e in ran.items() if c != BASELINE} if BASELINE in ran else {})
        for ctrl in ran:
            unchecked = check_paired_expectations(rows[ctrl], sc.expect.get(ctrl) or {},
                                                  paired.get(ctrl))
            if unchecked:
                notes.append(f"{sc.name} / {ctrl}: {unchecked}")
        report_scenarios.append({"name": sc.name, "description": sc.description,
                                 "conditions": sc.conditions_json(),
                                 "seeds": sc.seed_list(n), "episodes": n, "results": rows,
                                 "paired": paired})
    report: dict[str, Any] = {
        "suite": suite.name, "file": suite.file, "tree": suite.tree, "gains": suite.gains,
        "controllers": names,
        "controller_specs": {c.name: {"policy": specs[c.name][0], "tree": specs[c.name][1]}
                             for c in ctrls},
        "selection": ("ci" if ci else "full") if episodes is None else f"episodes={episodes}",
        "scenarios": report_scenarios, "notes": sorted(set(notes)),
    }
    failed = failure_lines(report)
    report["failed"] = failed
    report["ok"] = not failed
    return EvalResult(report, traces, time.perf_counter() - t0, len(tasks))


__all__ = ["TRACES_KEPT", "EvalResult", "build_tasks", "episode_count", "evaluate", "precheck",
           "run_tasks"]
