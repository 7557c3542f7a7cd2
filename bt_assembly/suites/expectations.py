"""A suite row's expectations checked against its episodes, and the failure lines.

:func:`check_expectations` checks a row's per-episode expectations (success rate, p95 peak
force, median time, safe stops, crashes) on its statistics;
:func:`check_paired_expectations` the paired ones against the per-seed comparison with
:data:`BASELINE` (:mod:`bt_assembly.suites.paired`); :func:`failure_lines` words every failed
expectation of a report as one line with its failing seeds.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from bt_assembly.suites.paired import MIN_PAIRS
from bt_assembly.suites.suite import PAIRED_EXPECTATIONS, given

BASELINE = "nominal"
"""Each other controller is compared with this one per seed (``report["scenarios"][i]
["paired"]``, :mod:`bt_assembly.suites.paired`) when both ran."""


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
    if expect.get("max_p95_peak_wrist_force_n") is not None:
        thr = expect["max_p95_peak_wrist_force_n"]
        out.append({"name": "max_p95_peak_wrist_force_n", "threshold": thr,
                    "measured": stats["p95_peak_wrist_force_n"],
                    "ok": stats["p95_peak_wrist_force_n"] <= thr,
                    "failing_seeds": [e["seed"] for e in eps
                                      if e.get("peak_wrist_force_n", 0.0) > thr]})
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
    if expect.get("starts_inside_invariants"):
        bad = [e for e in eps if e.get("first_tick_violation")]
        out.append({"name": "starts_inside_invariants", "threshold": True,
                    "measured": len(bad) == 0, "ok": not bad,
                    "failing_seeds": [e["seed"] for e in bad],
                    "reasons": {str(e["seed"]): [str(e["failure"])] for e in bad}})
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
                elif c["name"] == "max_p95_peak_wrist_force_n":
                    what = f"p95 peak wrist force {m:.2f} N > {thr:.2f} N"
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
                    elif c["name"] == "starts_inside_invariants":
                        what = (f"{len(c['failing_seeds'])} episode(s) failed an invariant "
                                f"in their first policy period ({reasons})")
                    else:
                        what = (f"{len(c['failing_seeds'])} episode(s) did not stop safely "
                                f"({reasons})")
                lines.append(f"{where}: {c['name']}: {what}; failing seeds: "
                             f"{_seeds_text(c['failing_seeds'])}")
    return lines


__all__ = ["BASELINE", "check_expectations", "check_paired_expectations", "failure_lines"]
