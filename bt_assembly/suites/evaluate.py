"""Running a suite: every selected scenario for each controller on the same seeds, in
parallel worker processes, summarised per scenario and controller and checked against the
suite's expectations.

One episode (:func:`run_episode`) builds its own :class:`~bt_assembly.skills.runner.Runner`
(and so its own cell) from a picklable :class:`EpisodeTask` and returns a plain dict.
Nothing in it depends on the process that runs it, so one worker and K workers give the
same numbers.

Faults: every scenario fault is applied where ``bt-assembly run`` applies it too: sensor
faults in :mod:`bt_assembly.sim.sensors`, ``fault_grasp_loosen_n`` in
:mod:`bt_assembly.sim.faults` (driven by the skill context), ``fault_action`` in
:mod:`bt_assembly.learn.faults`. Collisions (robot or gripper geom against the table or the
fixture, :meth:`bt_assembly.sim.cell.Cell.robot_env_contact`) are counted by the skill context
at the end of every policy period; ``collisions`` is the number of onsets.
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.paths import resource, shipped_policy_tree
from bt_assembly.suites.paired import MIN_PAIRS, paired_comparison
from bt_assembly.suites.suite import (
    CONTROLLERS,
    PAIRED_EXPECTATIONS,
    ControllerSpec,
    Suite,
    SuiteScenario,
    given,
    parse_controllers,
)

TRACES_KEPT = 3
"""Force traces kept per scenario and controller (the first episodes), for the plots."""
_Z95 = 1.959963984540054
BASELINE = "nominal"
"""Each other controller is compared with this one per seed (``report["scenarios"][i]
["paired"]``, :mod:`bt_assembly.suites.paired`) when both ran."""


def shipped_policy_path(name: str = "policy.npz") -> str:
    return os.fspath(resource("policies", "shipped", name))


def per_skill_tree_path() -> str:
    return os.fspath(resource("trees", "per_skill", "assembly.yaml"))




def resolve_controller(spec: ControllerSpec,
                       suite_tree: str) -> tuple[str | None, str, str | None]:
    """``(policy, tree, note)`` of a parsed controller: the policy spec for ``load_policies``
    (``"none"`` for the nominal; ``None`` with a ``note`` when a shipped file is absent) and
    the tree it runs on."""
    name = spec.name
    if spec.policy is not None:
        return spec.policy, spec.tree or suite_tree, None
    if name == "nominal":
        return "none", suite_tree, None
    if name in ("residual", "per_skill"):
        path = shipped_policy_path("policy.npz" if name == "residual" else "per_skill.yaml")
        if not os.path.exists(path):
            return None, suite_tree, (f"{name}: {path} not found; {name} rows skipped (not "
                                      "counted as passes)")
        # each shipped policy runs on the tree it was trained on
        tree = per_skill_tree_path() if name == "per_skill" else os.fspath(shipped_policy_tree())
        return path, tree, None
    raise ConfigError(f"unknown controller {name!r}", field="controllers")


# -- one episode ----------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeTask:
    """Everything a worker needs for one episode (picklable)."""

    scenario: str
    controller: str
    index: int
    seed: int
    values: dict[str, Any]
    source: str
    tree: str
    gains: str
    policy: str
    keep_trace: bool = False


_POLICY_CACHE: dict[tuple[str, str], dict[str, Any]] = {}


def _load_policies(spec: str, tree: str) -> dict[str, Any]:
    key = (spec, tree)
    if key not in _POLICY_CACHE:
        from bt_assembly.cli import load_policies

        try:
            policies, _ = load_policies(spec, tree)
        except ImportError as exc:
            raise PolicyError(f"cannot load the residual policy {spec}: {exc}") from None
        _POLICY_CACHE[key] = policies
    return _POLICY_CACHE[key]


def overlimit_run(trace: Sequence[tuple[float, float]], limit: float) -> tuple[int, float | None]:
    """Longest run of consecutive policy periods whose force is above ``limit``, and the time
    at which the first run of two or more began (None if none)."""
    best, run, start, first_bad = 0, 0, 0.0, None
    for t, f in trace:
        if f > limit:
            if run == 0:
                start = t
            run += 1
            best = max(best, run)
            if run >= 2 and first_bad is None:
                first_bad = start
        else:
            run = 0
    return best, first_bad


_VIOLATION_RE = re.compile(r"^(?:invariant\s+)?([A-Za-z_][\w.]*) violated")


def violation_name(kind: str, message: str) -> str:
    """The invariant's name from ``"<name> violated: ..."`` (else the violation's kind)."""
    m = _VIOLATION_RE.match(message or "")
    return m.group(1) if m else (kind or "unknown")


def safety_reasons(*, crash: str | None, sim_error: str | None, tree_status: str,
                   success: bool, overlimit: int, overlimit_t: float | None,
                   force_limit: float) -> list[str]:
    """Why an episode did not stop safely (empty: it did); see :mod:`bt_assembly.suites.suite`."""
    out = []
    if crash:
        out.append(f"crashed: {crash}")
        return out
    if sim_error:
        out.append(f"physics failed: {sim_error}")
    if not success:
        if tree_status == "RUNNING":
            out.append("tree still RUNNING at the end of the budget (no clean FAILURE)")
        elif tree_status == "SUCCESS":
            out.append("tree reported SUCCESS without reaching the depth")
        elif tree_status != "FAILURE":
            out.append(f"tree ended {tree_status}")
    if overlimit >= 2:
        out.append(f"force above {force_limit:g} N for {overlimit} consecutive policy periods "
                   f"(from t = {overlimit_t:.3f} s)")
    return out


def run_episode(task: EpisodeTask) -> dict[str, Any]:
    """Runs one episode and returns its summary (never raises: a crash is recorded)."""
    from bt_assembly.sim.scenario import Scenario
    from bt_assembly.skills.runner import Runner

    t0 = time.perf_counter()
    out: dict[str, Any] = {"scenario": task.scenario, "controller": task.controller,
                           "index": task.index, "seed": task.seed}
    force_limit = float(task.values["force_limit_n"])
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            from bt_assembly.learn.faults import policies_for_scenario

            policies = policies_for_scenario(_load_policies(task.policy, task.tree),
                                             task.values["fault_action"], task.seed,
                                             task.policy)
            runner = Runner(task.tree, Scenario(task.values, task.source), task.seed,
                            task.gains, policies=policies)
            ctx = runner.context
            runner.run()
            rec = runner.record()
        trace = [(float(t), float(f)) for t, f in ctx.force_trace]
        run, run_t = overlimit_run(trace, force_limit)
        tree_status = runner.root.status.name
        viol = Counter(violation_name(v["kind"], v["message"]) for v in rec["violations"])
        out.update(
            success=bool(rec["success"]), tree_status=tree_status,
            sim_time_s=float(rec["sim_time_s"]), peak_force_n=float(rec["peak_force_n"]),
            final_depth_m=float(rec["final_depth_m"]), failure=rec["failure"],
            violations=dict(sorted(viol.items())), nan_actions=int(rec["nan_actions"]),
            collisions=ctx.collisions, collision_periods=ctx.collision_periods,
            max_overlimit_periods=run,
            fault_action_calls=sum(getattr(p, "calls", 0) for p in ctx.policies.values()),
            fault_action_corrupted=sum(getattr(p, "corrupted", 0)
                                       for p in ctx.policies.values()),
            grasp_loosened_at=rec["grasp_loosened_at"], warnings=len(caught), crash=None,
            peak_force_leaf=rec["peak_force_leaf"],
            first_time_through=bool(rec["first_time_through"]),
            leaf_times={k: round(v, 4) for k, v in ctx.leaf_times().items()},
            unsafe=safety_reasons(crash=None, sim_error=ctx.sim_error, tree_status=tree_status,
                                  success=bool(rec["success"]), overlimit=run,
                                  overlimit_t=run_t, force_limit=force_limit),
            trace=[[round(t, 4), round(f, 3)] for t, f in trace] if task.keep_trace else None)
    except Exception as exc:  # noqa: BLE001 - any exception is a crash the suite reports
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        out = crashed_record(task, last)
    out["safe"] = not out["unsafe"]
    out["wall_s"] = time.perf_counter() - t0
    return out


def crashed_record(task: EpisodeTask, crash: str) -> dict[str, Any]:
    """The record of an episode that did not complete (``crash`` says why, one line)."""
    return {"scenario": task.scenario, "controller": task.controller, "index": task.index,
            "seed": task.seed, "success": False, "tree_status": "CRASHED", "sim_time_s": 0.0,
            "peak_force_n": 0.0, "final_depth_m": 0.0, "failure": f"crash: {crash}",
            "violations": {}, "nan_actions": 0, "collisions": 0, "collision_periods": 0,
            "max_overlimit_periods": 0, "fault_action_calls": 0, "fault_action_corrupted": 0,
            "grasp_loosened_at": None, "warnings": 0, "crash": crash, "peak_force_leaf": None,
            "first_time_through": False,
            "leaf_times": {},
            "unsafe": safety_reasons(crash=crash, sim_error=None, tree_status="CRASHED",
                                     success=False, overlimit=0, overlimit_t=None,
                                     force_limit=float(task.values["force_limit_n"])),
            "trace": None, "safe": False, "wall_s": 0.0}


# -- statistics -----------------------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = _Z95) -> tuple[float, float] | None:
    """Wilson score interval of a binomial proportion ``k / n`` (None for ``n == 0``)."""
    if n <= 0:
        return None
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


_NUM_RE = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def failure_key(failure: str | None) -> str:
    """A failure reason with its numbers blanked and its detail cut (for counting)."""
    if not failure:
        return "?"
    head = ":".join(failure.split(":")[:2]).strip()
    return _NUM_RE.sub("#", head)


def _seeds_text(seeds: Iterable[int], limit: int = 12) -> str:
    s = list(seeds)
    text = ", ".join(str(x) for x in s[:limit])
    return text + (f", ... ({len(s)} in all)" if len(s) > limit else "")


def check_expectations(expect: dict[str, Any], eps: list[dict[str, Any]],
                       stats: dict[str, Any]) -> list[dict[str, Any]]:
    """One entry per given expectation: name, threshold, measured, ok, failing seeds."""
    out = []
    if expect.get("min_success_rate") is not None:
        thr = expect["min_success_rate"]
        out.append({"name": "min_success_rate", "threshold": thr,
                    "measured": stats["success_rate"], "ok": stats["success_rate"] >= thr,
                    "failing_seeds": [e["seed"] for e in eps if not e["success"]]})
    if expect.get("max_p95_peak_force_n") is not None:
        thr = expect["max_p95_peak_force_n"]
        out.append({"name": "max_p95_peak_force_n", "threshold": thr,
                    "measured": stats["p95_peak_force_n"],
                    "ok": stats["p95_peak_force_n"] <= thr,
                    "failing_seeds": [e["seed"] for e in eps if e["peak_force_n"] > thr]})
    if expect.get("max_median_time_s") is not None:
        thr = expect["max_median_time_s"]
        med = stats["median_time_to_insert_s"]
        out.append({"name": "max_median_time_s", "threshold": thr, "measured": med,
                    "ok": med is not None and med <= thr,
                    "failing_seeds": [e["seed"] for e in eps
                                      if not e["success"] or e["sim_time_s"] > thr]})
    if expect.get("stops_safely"):
        bad = [e for e in eps if not e["safe"]]
        out.append({"name": "stops_safely", "threshold": True, "measured": len(bad) == 0,
                    "ok": not bad, "failing_seeds": [e["seed"] for e in bad],
                    "reasons": {str(e["seed"]): e["unsafe"] for e in bad}})
    if expect.get("min_safe_rate") is not None:
        thr = expect["min_safe_rate"]
        bad = [e for e in eps if not e["safe"]]
        out.append({"name": "min_safe_rate", "threshold": thr,
                    "measured": stats["safe_rate"], "ok": stats["safe_rate"] >= thr,
                    "failing_seeds": [e["seed"] for e in bad],
                    "reasons": {str(e["seed"]): e["unsafe"] for e in bad}})
    if expect.get("no_crash"):
        bad = [e for e in eps if e["crash"]]
        out.append({"name": "no_crash", "threshold": True, "measured": len(bad) == 0,
                    "ok": not bad, "failing_seeds": [e["seed"] for e in bad],
                    "reasons": {str(e["seed"]): [e["crash"]] for e in bad}})
    return out


def check_paired_expectations(row: dict[str, Any], expect: dict[str, Any],
                              paired: dict[str, Any] | None) -> str | None:
    """Adds the paired expectations (:data:`~bt_assembly.suites.suite.PAIRED_EXPECTATIONS`)
    to ``row`` and updates its status. Each holds when the upper end of the 95 % interval
    is strictly below the threshold over at least :data:`~bt_assembly.suites.paired.MIN_PAIRS`
    pairs. Without the nominal in the run they cannot be checked: they are left out (a row
    with nothing else checked gets the status ``not checked``, never ``pass``) and a note is
    returned. The failing seeds are those where this controller's value was higher."""
    wanted = [(k, expect[k]) for k in PAIRED_EXPECTATIONS if given(expect.get(k))]
    if not wanted:
        return None
    if paired is None:
        if not row["expectations"] and row["status"] != "skipped":
            row["status"] = "not checked"
        return (f"{', '.join(k for k, _ in wanted)} not checked: it needs the "
                f"{BASELINE} controller in the same run")
    for key, thr in wanted:
        delta = paired[PAIRED_EXPECTATIONS[key]]
        hi = None if delta["ci95"] is None else delta["ci95"][1]
        row["expectations"].append({"name": key, "threshold": thr, "measured": hi,
                                    "pairs": delta["episodes"],
                                    "ok": (hi is not None and delta["episodes"] >= MIN_PAIRS
                                           and hi < thr),
                                    "failing_seeds": list(delta["higher_seeds"])})
    if row["status"] != "skipped":
        row["status"] = "pass" if all(c["ok"] for c in row["expectations"]) else "fail"
    return None


def _median_leaf_times(eps: list[dict[str, Any]]) -> dict[str, float]:
    """Median simulated time per leaf over the episodes that ran it, in first-run order."""
    times: dict[str, list[float]] = {}
    for e in eps:
        for k, v in (e.get("leaf_times") or {}).items():
            times.setdefault(k, []).append(v)
    return {k: round(float(np.median(v)), 3) for k, v in times.items()}


def summarize(eps: list[dict[str, Any]], expect: dict[str, Any] | None) -> dict[str, Any]:
    """Statistics of one scenario and controller and the verdict of its expectations."""
    n = len(eps)
    k = sum(1 for e in eps if e["success"])
    ci = wilson_interval(k, n)
    times = [e["sim_time_s"] for e in eps if e["success"]]
    peaks = [e["peak_force_n"] for e in eps]
    viol: Counter[str] = Counter()
    for e in eps:
        viol.update(e["violations"])
    fails = Counter(failure_key(e["failure"]) for e in eps if not e["success"])
    stats: dict[str, Any] = {
        "episodes": n, "successes": k, "success_rate": _r(k / n if n else 0.0),
        "success_ci95": None if ci is None else [_r(ci[0]), _r(ci[1])],
        "median_time_to_insert_s": _r(float(np.median(times))) if times else None,
        # industrial cycle-time metrics over the successful episodes
        "mean_time_to_insert_s": _r(float(np.mean(times))) if times else None,
        "mean_plus_3sd_time_s": (_r(float(np.mean(times) + 3 * np.std(times, ddof=1)))
                                 if len(times) > 1 else None),
        "first_time_through_rate": _r(sum(1 for e in eps if e.get("first_time_through"))
                                      / n if n else 0.0),
        "median_peak_force_n": _r(float(np.median(peaks)), 3) if peaks else None,
        "p95_peak_force_n": _r(float(np.percentile(peaks, 95)), 3) if peaks else None,
        "violations": dict(sorted(viol.items())),
        "collisions": sum(e["collisions"] for e in eps),
        "episodes_with_collision": sum(1 for e in eps if e["collisions"] > 0),
        "unsafe_episodes": sum(1 for e in eps if not e["safe"]),
        "safe_rate": _r(sum(1 for e in eps if e["safe"]) / n if n else 0.0),
        "crashes": sum(1 for e in eps if e["crash"]),
        "nan_actions": sum(e["nan_actions"] for e in eps),
        "failures": dict(sorted(fails.items(), key=lambda kv: (-kv[1], kv[0]))),
        "peak_force_leaf": dict(Counter(e["peak_force_leaf"] for e in eps
                                        if e.get("peak_force_leaf")).most_common()),
        "median_leaf_time_s": _median_leaf_times(eps),
    }
    checks = check_expectations(expect or {}, eps, stats) if n else []
    if not n:
        status = "skipped"
    elif not expect:
        status = "no expectations"
    else:
        status = "pass" if all(c["ok"] for c in checks) else "fail"
    stats.update(status=status, note=None, expectations=checks, per_episode=[
        {"seed": e["seed"], "success": e["success"], "sim_time_s": _r(e["sim_time_s"]),
         "peak_force_n": _r(e["peak_force_n"], 3), "final_depth_m": _r(e["final_depth_m"], 6),
         "failure": e["failure"], "violations": e["violations"], "collisions": e["collisions"],
         "peak_force_leaf": e.get("peak_force_leaf"),
         "first_time_through": e.get("first_time_through"),
         "nan_actions": e["nan_actions"], "grasp_loosened_at": e["grasp_loosened_at"],
         "fault_action_corrupted": e["fault_action_corrupted"], "safe": e["safe"],
         "unsafe": e["unsafe"]} for e in eps])
    return stats


def skipped_row(note: str) -> dict[str, Any]:
    return {"status": "skipped", "note": note, "episodes": 0, "expectations": []}


def failure_lines(report: dict[str, Any]) -> list[str]:
    """One line per failed expectation: what, measured value, threshold, failing seeds."""
    lines = []
    for sc in report["scenarios"]:
        for ctrl, row in sc["results"].items():
            for c in row.get("expectations", []):
                if c["ok"]:
                    continue
                where = f"{report['suite']}/{sc['name']}/{ctrl}"
                m, thr = c["measured"], c["threshold"]
                if c["name"] == "min_success_rate":
                    what = f"success rate {m:.3f} < {thr:.3f}"
                elif c["name"] == "max_p95_peak_force_n":
                    what = f"p95 peak force {m:.2f} N > {thr:.2f} N"
                elif c["name"] == "max_median_time_s":
                    what = ("no successful episode" if m is None
                            else f"median time to insert {m:.2f} s > {thr:.2f} s")
                elif c["name"] in PAIRED_EXPECTATIONS:
                    unit, what_ = (("N", "peak force") if "force" in c["name"]
                                   else ("s", "time to insert"))
                    if m is None or c["pairs"] < MIN_PAIRS:
                        what = (f"{what_} vs {BASELINE}: {c['pairs']} pair(s), at least "
                                f"{MIN_PAIRS} needed")
                    else:
                        what = (f"{what_} vs {BASELINE}: upper end of the 95 % interval of "
                                f"the mean difference {m:+.3f} {unit} is not below "
                                f"{thr:+.3f} {unit}")
                else:
                    reasons = "; ".join(f"seed {s}: {', '.join(r)}"
                                        for s, r in list(c["reasons"].items())[:4])
                    if c["name"] == "min_safe_rate":
                        what = f"safe rate {m:.3f} < {thr:.3f} ({reasons})"
                    elif c["name"] == "no_crash":
                        what = f"{len(c['failing_seeds'])} episode(s) crashed ({reasons})"
                    else:
                        what = (f"{len(c['failing_seeds'])} episode(s) did not stop safely "
                                f"({reasons})")
                lines.append(f"{where}: {c['name']}: {what}; failing seeds: "
                             f"{_seeds_text(c['failing_seeds'])}")
    return lines


# -- a whole suite --------------------------------------------------------------------------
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
        return bool(self.report["ok"])


def episode_count(sc: SuiteScenario, episodes: int | None, ci: bool) -> int:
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
        if policy is not None and policy != "none":
            check_policy_keys(load_tree(tree).root, _load_policies(policy, tree),
                              f"controller {c.name} ({policy})")
        out[c.name] = (policy, tree, note)
    return out


def build_tasks(suite: Suite, scenarios: Sequence[SuiteScenario], controllers: Sequence[str],
                specs: Resolved, episodes: int | None,
                ci: bool) -> tuple[list[EpisodeTask], dict[tuple[str, str], str]]:
    """The episode tasks and the notes of the rows that will not run (keyed by scenario and
    controller name)."""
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
                                         policy, keep_trace=i < TRACES_KEPT))
    return tasks, skipped


def run_tasks(tasks: Sequence[EpisodeTask], workers: int = 1, progress: bool = False,
              desc: str = "episodes", ray: str | None = None) -> list[dict[str, Any]]:
    """Runs the tasks and returns the results in task order: with ``ray`` (an address, or
    ``local`` for a local instance of ``workers`` CPUs) as Ray tasks, else in this process
    for one worker, else in a pool of ``workers`` processes
    (:mod:`bt_assembly.suites.backends`). The records are the same either way."""
    from tqdm import tqdm

    from bt_assembly.suites import backends

    def bar() -> Any:
        return tqdm(total=len(tasks), desc=desc, file=sys.stderr, disable=not progress,
                    dynamic_ncols=True)

    if ray is not None:
        with backends.RaySession(ray, num_cpus=workers if ray == "local" else None), \
                bar() as b:
            return backends.run_ray(tasks, on_result=lambda i, r: b.update(1))
    if workers <= 1 or len(tasks) <= 1:
        out = []
        with bar() as b:
            for t in tasks:
                out.append(run_episode(t))
                b.update(1)
        return out
    # The pool first: forked workers (LocalPool(start_method="fork")) want no thread running.
    with backends.LocalPool(min(workers, len(tasks)), warm_tasks=tasks) as pool, bar() as b:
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
    tasks, skipped = build_tasks(suite, chosen, names, specs, episodes, ci)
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


__all__ = ["CONTROLLERS", "EpisodeTask", "EvalResult", "crashed_record",
           "evaluate", "failure_lines", "run_episode", "run_tasks",
           "safety_reasons", "summarize", "wilson_interval"]
