"""The statistics of one scenario and controller over its episodes, and its verdict.

:func:`summarize` turns a row's episode records into its report entry: successes with their
95 % Wilson interval (:func:`wilson_interval`), time-to-insert and peak-force statistics,
violations, collisions, safety, failure reasons counted by :func:`failure_key`, per-leaf
median times, the expectations' checks (:mod:`bt_assembly.suites.expectations`) and the
status, and the compact per-episode records.
"""

from __future__ import annotations

import re
from collections import Counter
from typing import Any

import numpy as np

from bt_assembly.suites.expectations import check_expectations


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float] | None:
    """Two-sided Wilson score interval (without continuity correction) of a binomial
    proportion ``k / n`` at confidence ``level`` (scipy's ``binomtest(k, n).proportion_ci``;
    its ends are exactly 0 at ``k == 0`` and 1 at ``k == n``); None for ``n == 0``."""
    if n <= 0:
        return None
    from scipy import stats  # here, not at import: a worker process never needs scipy.stats

    ci = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


_NUM_RE = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def failure_key(failure: str | None) -> str:
    """A failure reason with its numbers blanked and its detail cut (for counting)."""
    if not failure:
        return "?"
    head = ":".join(failure.split(":")[:2]).strip()
    return _NUM_RE.sub("#", head)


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
        # episodes whose true contact force exceeded the
        # limit on any 500 Hz tick, and those ticks summed; the loop's force-limit trips
        "episodes_over_limit": sum(1 for e in eps if e.get("ticks_over_limit", 0) > 0),
        "ticks_over_limit": sum(int(e.get("ticks_over_limit", 0)) for e in eps),
        "force_trips": sum(int(e.get("force_trips", 0)) for e in eps),
        # episodes an invariant failed within the first policy period (a start outside its own
        # invariants), and the largest in-hand slip the slip sensor read
        "first_tick_violations": sum(1 for e in eps if e.get("first_tick_violation")),
        "max_in_hand_slip_m": (_r(max(float(e.get("peak_in_hand_slip_m", 0.0)) for e in eps), 6)
                               if eps else None),
        "p95_peak_wrist_force_n": (_r(float(np.percentile(
            [e.get("peak_wrist_force_n", 0.0) for e in eps], 95)), 3) if eps else None),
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
         "peak_force_tick": e.get("peak_force_tick"),
         "ticks_over_limit": e.get("ticks_over_limit"),
         "peak_wrist_force_n": _r(e.get("peak_wrist_force_n", 0.0), 3),
         "force_trips": e.get("force_trips"),
         "failure": e["failure"], "violations": e["violations"], "collisions": e["collisions"],
         "peak_force_leaf": e.get("peak_force_leaf"),
         "first_time_through": e.get("first_time_through"),
         "nan_actions": e["nan_actions"], "grasp_loosened_at": e["grasp_loosened_at"],
         "peak_in_hand_slip_m": _r(e.get("peak_in_hand_slip_m", 0.0), 6),
         "first_tick_violation": bool(e.get("first_tick_violation", False)),
         "fault_action_corrupted": e["fault_action_corrupted"], "safe": e["safe"],
         "unsafe": e["unsafe"]} for e in eps])
    return stats


def skipped_row(note: str) -> dict[str, Any]:
    """The report entry of a scenario and controller that did not run: status ``skipped`` and the
    ``note`` saying why."""
    return {"status": "skipped", "note": note, "episodes": 0, "expectations": []}


__all__ = ["failure_key", "skipped_row", "summarize", "wilson_interval"]
