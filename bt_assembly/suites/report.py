"""Writing an evaluation: ``report.json``, ``report.md`` and plots (matplotlib, Agg).

Files (each written to a temporary name in the same folder, then ``os.replace``-d):

``report.json``         the report of :func:`bt_assembly.suites.evaluate.evaluate` (it depends
                        on the seeds only, not on timing: the same seeds give the same file)
``report.md``           a table per scenario and controller: success rate with its 95 %
                        Wilson interval, median time to insert (successes), median and p95 peak
                        force, invariant violations by name, collisions, the episodes (and
                        ticks) whose true contact force exceeded the limit, the loop's force
                        trips, unsafe episodes, the
                        expectations' verdict; the paired comparison of each controller
                        with the nominal on the same seeds (:mod:`bt_assembly.suites.paired`);
                        then the failed expectations and the notes
``success.png``         success rate by scenario and controller (bars, Wilson intervals)
``force_<ctrl>.png``    true peg-fixture contact force versus time of the first episodes of each
                        scenario (``context.log.force_trace``: each policy period's largest
                        500 Hz value), with the limit
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bt_assembly.suites.evaluate import TRACES_KEPT, EvalResult
from bt_assembly.suites.suite_model import seeds_text


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> None:
    """Writes ``data`` to ``path`` through a temporary file and ``os.replace``."""
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    raw = data if isinstance(data, bytes) else data.encode("utf-8")
    try:
        with open(tmp, "wb") as fh:
            fh.write(raw)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def report_json(report: dict[str, Any]) -> str:
    """``report.json``'s text: the report indented one space per level, keys in their order."""
    return json.dumps(report, indent=1, sort_keys=False) + "\n"


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "–" if x is None else format(x, fmt)


def _dict_text(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items()) if d else "0"


def _verdict(row: dict[str, Any]) -> str:
    if row["status"] == "skipped":
        return "skipped"
    if row["status"] == "no expectations":
        return "–"
    if row["status"] == "not checked":
        return "not checked (see the notes)"
    parts = []
    for c in row["expectations"]:
        parts.append(("✓ " if c["ok"] else "✗ ") + c["name"])
    return "<br>".join(parts)


def _spec_lines(rep: dict[str, Any]) -> list[str]:
    """What each controller ran: its policy file and, when not the suite's, its tree."""
    specs = rep.get("controller_specs") or {}
    out = []
    for name, sp in specs.items():
        if sp["policy"] in (None, "none"):
            continue
        tree = "" if sp["tree"] == rep["tree"] else f" on `{sp['tree']}`"
        out.append(f"- `{name}`: policy `{sp['policy']}`{tree}")
    return [*out, ""] if out else []


def markdown(result: EvalResult, images: Sequence[str] = ()) -> str:
    """``report.md``'s text for ``result`` (module docstring), linking the plot files ``images``."""
    rep = result.report
    lines = [f"# Evaluation: suite `{rep['suite']}`", "",
             f"Suite file `{rep['file']}`; tree `{rep['tree']}`; controllers "
             f"{', '.join(rep['controllers'])}; selection {rep['selection']}.", "",
             *_spec_lines(rep),
             "| scenario | controller | episodes | success (95 % CI) | first-time-through | "
             "time to insert median / mean / mean + 3σ [s] | peak force median / p95 [N] | "
             "invariant violations | collisions | over limit: episodes (ticks) | force trips | "
             "unsafe | expectations |",
             "|---|---|---:|---|---:|---|---|---|---:|---:|---:|---:|---|"]
    for sc in rep["scenarios"]:
        for ctrl, row in sc["results"].items():
            if row["status"] == "skipped":
                lines.append(f"| {sc['name']} | {ctrl} | 0 | skipped | – | – | – | – | – | – | "
                             "– | – | skipped (see the notes) |")
                continue
            ci = row["success_ci95"]
            succ = (f"{row['success_rate']:.0%} ({row['successes']}/{row['episodes']}; "
                    f"{ci[0]:.0%}–{ci[1]:.0%})" if ci else "–")
            lines.append(
                f"| {sc['name']} | {ctrl} | {row['episodes']} | {succ} | "
                f"{_f(row.get('first_time_through_rate'), '.0%')} | "
                f"{_f(row['median_time_to_insert_s'])} / {_f(row.get('mean_time_to_insert_s'))}"
                f" / {_f(row.get('mean_plus_3sd_time_s'))} | "
                f"{_f(row['median_peak_force_n'], '.1f')}"
                f" / {_f(row['p95_peak_force_n'], '.1f')} | {_dict_text(row['violations'])} | "
                f"{row['collisions']} | {row.get('episodes_over_limit', 0)} "
                f"({row.get('ticks_over_limit', 0)}) | {row.get('force_trips', 0)} | "
                f"{row['unsafe_episodes']} | {_verdict(row)} |")
    lines.append("")
    lines.extend(paired_markdown(rep))
    checked = sum(len(row.get("expectations", [])) for sc in rep["scenarios"]
                  for row in sc["results"].values())
    if not rep["ok"]:
        lines.append("**Failed expectations:**")
    elif checked:
        lines.append(f"**All {checked} expectations checked hold.**")
    else:
        lines.append("**No expectation was checked.**")
    lines.extend(f"- {f}" for f in rep["failed"])
    if rep["notes"]:
        lines += ["", "Notes:"]
        lines.extend(f"- {n}" for n in rep["notes"])
    lines.extend(phases_markdown(rep))
    fail_rows = [(sc["name"], ctrl, row["failures"]) for sc in rep["scenarios"]
                 for ctrl, row in sc["results"].items() if row.get("failures")]
    if fail_rows:
        lines += ["", "Failure reasons (count):"]
        for name, ctrl, fails in fail_rows:
            lines.append(f"- {name} / {ctrl}: " + "; ".join(f"{k} ×{v}" for k, v in
                                                           fails.items()))
    if images:
        lines += ["", "## Plots", ""]
        lines.extend(f"![{Path(i).stem}]({Path(i).name})" for i in images)
    lines += ["", "Scenario conditions (fields over the paper's defaults) and seeds:", ""]
    for sc in rep["scenarios"]:
        cond = ", ".join(f"{k}={v}" for k, v in sc["conditions"].items()) or "paper defaults"
        lines.append(f"- **{sc['name']}**: {cond}; seeds {seeds_text(sc['seeds'])}"
                     + (f". {sc['description']}" if sc["description"] else ""))
    return "\n".join(lines) + "\n"


def phases_markdown(rep: dict[str, Any]) -> list[str]:
    """Where the time and the peak force go: the median simulated time of each leaf and the
    leaf whose period held each episode's peak force (counts), per scenario and controller."""
    rows = [(sc["name"], ctrl, row) for sc in rep["scenarios"]
            for ctrl, row in sc["results"].items() if row.get("median_leaf_time_s")]
    if not rows:
        return []
    lines = ["", "Where the time and the peak force go (median seconds per leaf; the leaf "
             "running when each episode's peak force occurred, episode counts):", ""]
    for name, ctrl, row in rows:
        times = ", ".join(f"{k} {v:.2f}" for k, v in row["median_leaf_time_s"].items())
        peaks = ", ".join(f"{k} {v}" for k, v in row.get("peak_force_leaf", {}).items())
        lines.append(f"- {name} / {ctrl}: time {times}; peak force in {peaks or '–'}")
    return lines


def _ci(delta: dict[str, Any], fmt: str) -> str:
    if delta["mean"] is None:
        return "–"
    lo, hi = delta["ci95"]
    b = "**" if delta["measurable"] else ""
    return (f"{b}{delta['mean']:{fmt}}{b} ({lo:{fmt}} to {hi:{fmt}}); "
            f"lower {delta['lower']}, higher {delta['higher']}, equal {delta['equal']}")


def paired_markdown(rep: dict[str, Any]) -> list[str]:
    """The per-seed comparison table (each controller against the baseline), or nothing."""
    rows = [(sc["name"], ctrl, cmp) for sc in rep["scenarios"]
            for ctrl, cmp in sc.get("paired", {}).items()]
    if not rows:
        return []
    lines = [f"Paired against `{rows[0][2]['against']}` on the same seeds (this − baseline; "
             "mean, 95 % bootstrap interval; **bold**: the interval excludes 0):", "",
             "| scenario | controller | pairs | success +this / +baseline (sign test p) | "
             "Δ peak force [N] | Δ time to insert [s] (both succeeded) |",
             "|---|---|---:|---|---|---|"]
    for name, ctrl, cmp in rows:
        s = cmp["success"]
        lines.append(f"| {name} | {ctrl} | {cmp['episodes']} | +{s['only_this']} / "
                     f"+{s['only_baseline']} (p {s['sign_test_p']:.3g}) | "
                     f"{_ci(cmp['peak_force_delta_n'], '+.2f')} | "
                     f"{_ci(cmp['time_delta_s'], '+.3f')} |")
    return lines + [""]


def _png(fig: Any) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def plot_success(result: EvalResult) -> bytes | None:
    """Bar chart PNG: success rate by scenario and controller (with Wilson intervals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rep = result.report
    names = [sc["name"] for sc in rep["scenarios"]]
    ctrls = rep["controllers"]
    if not names:
        return None
    fig, ax = plt.subplots(figsize=(max(5.0, 1.2 * len(names) * max(1, len(ctrls))), 3.6))
    width = 0.8 / max(1, len(ctrls))
    for j, ctrl in enumerate(ctrls):
        xs, ys, lo, hi = [], [], [], []
        for i, sc in enumerate(rep["scenarios"]):
            row = sc["results"].get(ctrl)
            if row is None or row["status"] == "skipped" or not row.get("success_ci95"):
                ax.text(i + (j - (len(ctrls) - 1) / 2) * width, 0.02, "skipped",
                        rotation=90, ha="center", va="bottom", fontsize=7, color="grey")
                continue
            xs.append(i + (j - (len(ctrls) - 1) / 2) * width)
            ys.append(row["success_rate"])
            lo.append(row["success_rate"] - row["success_ci95"][0])
            hi.append(row["success_ci95"][1] - row["success_rate"])
        if xs:
            ax.bar(xs, ys, width * 0.9, yerr=[lo, hi], capsize=3, label=ctrl)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=20, ha="right")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("success rate (95 % Wilson)")
    ax.set_title(f"suite {rep['suite']}: success by scenario and controller")
    ax.legend(loc="lower right", fontsize=8)
    data = _png(fig)
    plt.close(fig)
    return data


def plot_forces(result: EvalResult, controller: str) -> bytes | None:
    """PNG: true force versus time of the first episodes of each scenario for one controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(sc["name"], result.traces.get((sc["name"], controller), []))
            for sc in result.report["scenarios"]]
    rows = [(n, t) for n, t in rows if t]
    if not rows:
        return None
    cols = min(3, len(rows))
    nrows = (len(rows) + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 2.8 * nrows), squeeze=False)
    for k, (name, traces) in enumerate(rows):
        ax = axes[k // cols][k % cols]
        limit = traces[0][2]
        for seed, trace, _ in traces[:TRACES_KEPT]:
            ax.plot([p[0] for p in trace], [p[1] for p in trace], lw=0.8, label=f"seed {seed}")
        ax.axhline(limit, color="red", ls="--", lw=0.8, label=f"limit {limit:g} N")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.set_ylabel("force [N]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="upper left")
    for k in range(len(rows), nrows * cols):
        axes[k // cols][k % cols].axis("off")
    fig.suptitle(f"suite {result.report['suite']}, {controller}: true contact force per policy "
                 "period", fontsize=10, y=1.0)
    fig.tight_layout()
    data = _png(fig)
    plt.close(fig)
    return data


def write_report(result: EvalResult, out_dir: str | os.PathLike[str],
                 plots: bool = True) -> list[str]:
    """Writes the report files into ``out_dir`` (created); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images: list[str] = []
    if plots:
        png = plot_success(result)
        if png is not None:
            atomic_write(out / "success.png", png)
            images.append(os.fspath(out / "success.png"))
        for ctrl in result.report["controllers"]:
            png = plot_forces(result, ctrl)
            if png is not None:
                atomic_write(out / f"force_{ctrl}.png", png)
                images.append(os.fspath(out / f"force_{ctrl}.png"))
    atomic_write(out / "report.json", report_json(result.report))
    atomic_write(out / "report.md", markdown(result, images))
    return [os.fspath(out / "report.json"), os.fspath(out / "report.md"), *images]
