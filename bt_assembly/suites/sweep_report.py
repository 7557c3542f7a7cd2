"""The outputs of ``bt-assembly sweep`` (:mod:`bt_assembly.suites.sweep`): the CSV table, the
heat maps, the Markdown summary, and :func:`write_sweep`, which writes them with the JSON
report into the output folder.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.suites.sweep import SweepResult, axis_unit

CSV_COLUMNS = ("controller", "episodes", "successes", "success_rate", "success_ci95_lo",
               "success_ci95_hi", "median_time_to_insert_s", "median_peak_force_n",
               "p95_peak_force_n", "unsafe_episodes", "crashes")


def csv_text(report: dict[str, Any]) -> str:
    """``sweep.csv``'s text: a header, then one row per controller and cell (the grid values as
    Python ``repr``, a missing value empty)."""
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
    xlabel, xs = axis_unit(xk)
    xe = _edges(axes[0]["values"]) * xs
    two = len(axes) > 1
    if two:
        yk = axes[1]["key"]
        ylabel, ys = axis_unit(yk)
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
    """``summary.md``'s text for the sweep ``report``, embedding the heat maps ``images``
    (``{controller: file name}``)."""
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
