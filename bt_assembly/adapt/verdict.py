"""Whether an adapted skill beat the nominal on the held-out seeds, and the report's text.

Per seed, the adapted skill's episode is paired with the nominal's
(:func:`bt_assembly.suites.paired.paired_comparison`: success counts and sign test, force
and time differences with 95 % bootstrap intervals); the success difference (1, 0 or -1 per
seed) gets its own 95 % bootstrap interval (:func:`~bt_assembly.suites.paired.bootstrap_mean_ci`).

The adapted skill wins when, on the held-out seeds, it has no unsafe episode and its p95
peak force is within the row's limit, and one of:

* its success is measurably higher: the interval of the success difference lies above zero
  over at least :data:`~bt_assembly.suites.paired.MIN_PAIRS` seeds;
* it succeeds at least as often and is measurably faster (the time difference's interval
  lies below zero);
* it succeeds at least as often, and the nominal breaks a constraint (an unsafe episode or a
  p95 peak force above the limit) that it keeps.

With stage 2, the residual arm is picked when it wins and succeeds at least as often as
stage 1; otherwise stage 1 is judged alone. That choice between the two arms is made on the
held-out seeds themselves, so the picked arm's held-out numbers are slightly optimistic (the
report gives both arms, and stage 2 against stage 1 paired); an ``eval`` of the folder on the
suite row's own ``seeds`` is a check on seeds neither stage saw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from bt_assembly.suites.paired import MIN_PAIRS, bootstrap_mean_ci, paired_comparison


def success_delta(base: Sequence[Mapping[str, Any]], other: Sequence[Mapping[str, Any]],
                  seed: int = 0) -> dict[str, Any]:
    """Mean per-seed success difference ``other - base`` and its 95 % bootstrap interval."""
    b = {int(e["seed"]): bool(e["success"]) for e in base}
    diffs = [float(bool(e["success"])) - float(b[int(e["seed"])]) for e in other
             if int(e["seed"]) in b]
    if not diffs:
        return {"pairs": 0, "mean": None, "ci95": None, "above_zero": False}
    lo, hi = bootstrap_mean_ci(diffs, np.random.default_rng(seed))
    return {"pairs": len(diffs), "mean": round(float(np.mean(diffs)), 4),
            "ci95": [round(lo, 4), round(hi, 4)],
            "above_zero": bool(len(diffs) >= MIN_PAIRS and lo > 0.0)}


def _arm(nom: list[dict[str, Any]], arm: list[dict[str, Any]], m_nom: dict[str, Any],
         m_arm: dict[str, Any]) -> dict[str, Any]:
    paired = paired_comparison(nom, arm, against="nominal")
    sd = success_delta(nom, arm)
    safe = m_arm["unsafe"] == 0 and m_arm["p95_peak_force_n"] <= m_arm["force_limit_n"]
    nom_ok = m_nom["unsafe"] == 0 and m_nom["p95_peak_force_n"] <= m_nom["force_limit_n"]
    not_worse = m_arm["successes"] >= m_nom["successes"]
    t = paired["time_delta_s"]
    faster = bool(t["measurable"] and t["ci95"] is not None and t["ci95"][1] < 0)
    reason = None
    if not safe:
        reason = (f"not shipped: over the limits on the held-out seeds ({m_arm['unsafe']} "
                  f"unsafe episodes, p95 peak force {m_arm['p95_peak_force_n']:.1f} N against "
                  f"the {m_arm['force_limit_n']:g} N limit)")
    elif sd["above_zero"]:
        reason = "shipped: measurably more successes than the nominal"
    elif not_worse and faster:
        reason = "shipped: as many successes as the nominal and measurably faster"
    elif not_worse and not nom_ok:
        reason = "shipped: as many successes, within the force limit that the nominal breaks"
    won = reason is not None and reason.startswith("shipped")
    if reason is None:
        reason = ("not shipped: the adapted skill does not beat the nominal on the held-out "
                  f"seeds ({m_arm['successes']}/{m_arm['episodes']} against "
                  f"{m_nom['successes']}/{m_nom['episodes']}, success difference "
                  f"{sd['mean']:+.2f}, 95 % interval {sd['ci95']})")
    return {"won": won, "line": reason, "paired": paired, "success_delta": sd}


def _keyed(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The records with a pairing key in ``seed``: the seed itself when every seed is
    distinct (one row), else the record's position (several rows share seeds; every arm's
    tasks are built in the same order)."""
    if len({r["seed"] for r in records}) == len(records):
        return records
    return [{**r, "seed": i} for i, r in enumerate(records)]


def judge(runs: Mapping[str, list[dict[str, Any]]], held: Mapping[str, dict[str, Any]],
          force_limit: float | None = None) -> tuple[bool, str, dict[str, Any]]:
    """``(won, arm, detail)``: whether the adapted skill ships, which arm (``stage1`` or
    ``stage2``) and, per arm, the paired comparison and the line (module docstring). The
    force limits are those in ``held`` (``force_limit`` is not used)."""
    runs = {k: _keyed(v) for k, v in runs.items()}
    arms = {k: _arm(runs["nominal"], runs[k], held["nominal"], held[k])
            for k in runs if k != "nominal"}
    pick = "stage1"
    if "stage2" in arms and arms["stage2"]["won"] and (
            held["stage2"]["successes"] >= held["stage1"]["successes"]):
        pick = "stage2"
    detail: dict[str, Any] = {"arms": arms, "line": arms[pick]["line"]}
    if "stage2" in runs:
        detail["stage2_vs_stage1"] = paired_comparison(runs["stage1"], runs["stage2"],
                                                       against="stage1")
        detail["stage2_vs_stage1_success"] = success_delta(runs["stage1"], runs["stage2"])
    return bool(arms[pick]["won"]), pick, detail


def _row(name: str, m: Mapping[str, Any] | None) -> str:
    if not m:
        return f"| {name} | – | – | – | – |"
    return (f"| {name} | {m['successes']}/{m['episodes']} | {m['median_time_s']:.2f} | "
            f"{m['p95_peak_force_n']:.1f} | {m['unsafe']} |")


def _seeds(s: Sequence[int] | Mapping[str, Sequence[int]]) -> str:
    from bt_assembly.suites.suite_model import seeds_text

    if isinstance(s, Mapping):
        return "; ".join(f"{k} {seeds_text(list(v))}" for k, v in s.items())
    return seeds_text(list(s))


def _count(s: Sequence[int] | Mapping[str, Sequence[int]]) -> int:
    return sum(len(v) for v in s.values()) if isinstance(s, Mapping) else len(s)


def markdown(rep: Mapping[str, Any]) -> str:
    """``report.md`` of an adapt run."""
    lines = [f"# Adapting the skill to {rep['suite']} / {rep['scenario']}", "",
             f"**{rep['verdict']}**", "",
             f"- conditions: `{rep['conditions']}`; force limit {rep['force_limit_n']:g} N",
             f"- tree {rep['tree']}, gains {rep['gains']}; {len(rep['space'])} dimensions",
             f"- tuning seeds ({_count(rep['tuning_seeds'])}): {_seeds(rep['tuning_seeds'])}",
             f"- held-out seeds ({_count(rep['heldout_seeds'])}): "
             f"{_seeds(rep['heldout_seeds'])}"
             " (none is a tuning seed)",
             f"- stage 1: {rep['trials']} trials ({rep['feasible_trials']} feasible) in "
             f"{rep['stage1_wall_s']:.0f} s wall on {rep['workers']} worker(s)"
             + (f", Ray {rep['ray']}" if rep.get("ray") else ""), "",
             "## Tuning seeds", "", "| trial | success | median time [s] | p95 peak [N] | "
             "unsafe |", "|---|---|---|---|---|",
             _row("nominal", rep["nominal_tuning"]),
             _row(f"best feasible ({rep['best_trial']})", rep["best_tuning"]), ""]
    if rep.get("stage2"):
        s2 = rep["stage2"]
        lines += [f"Stage 2: {s2['steps']} env steps"
                  + (f" from {s2['init']}" if s2.get("init") else "")
                  + f" in {s2['wall_s']:.0f} s wall.", ""]
    held = rep.get("heldout")
    if held:
        lines += ["## Held-out seeds", "", "| controller | success | median time [s] | "
                  "p95 peak [N] | unsafe |", "|---|---|---|---|---|"]
        lines += [_row(k, m) for k, m in held["metrics"].items()]
        lines.append("")
        if "per_row" in held["metrics"]["nominal"]:
            lines += ["| row | controller | success | median time [s] | p95 peak [N] | unsafe |",
                      "|---|---|---|---|---|---|"]
            for k, m in held["metrics"].items():
                lines += [f"| {r} " + _row(k, v) for r, v in m["per_row"].items()]
            lines.append("")
        for k, a in held["verdict_detail"]["arms"].items():
            sd = a["success_delta"]
            lines += [f"- {k} against nominal: {a['paired']['summary']}; success difference "
                      f"{sd['mean']:+.2f} (95 % interval {sd['ci95']}): {a['line']}"]
        if "stage2_vs_stage1" in held["verdict_detail"]:
            lines.append(f"- stage2 against stage1: "
                         f"{held['verdict_detail']['stage2_vs_stage1']['summary']}")
        lines += ["", f"Picked: {held['picked']}."]
    if rep.get("overlay") is not None:
        import yaml

        lines += ["", "## Overlay of the best feasible trial", "", "```yaml",
                  yaml.safe_dump(rep["overlay"], sort_keys=False).rstrip() or "{}", "```"]
    return "\n".join(lines) + "\n"


__all__ = ["judge", "markdown", "success_delta"]
