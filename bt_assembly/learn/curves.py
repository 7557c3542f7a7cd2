"""A training's evaluation log and its learning curves.

:func:`read_eval_log` reads ``eval.jsonl`` (one JSON row per evaluation, checked; a torn last
line can be dropped on resume); :func:`plot_training_curve` and :func:`plot_training_curves`
draw success rate and mean return against env steps, one run or several, with the nominal
controller's values on the same seeds as reference lines, and optionally the learner's
diagnostics (entropy coefficient and critic loss, :func:`read_training_scalars` from the run's
TensorBoard log) below them.
"""

from __future__ import annotations

import io
import json
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from bt_assembly.atomic import atomic_write, atomic_write_text
from bt_assembly.errors import ConfigError
from bt_assembly.reader import json_loads, read_text


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def read_eval_log(eval_jsonl: str | os.PathLike[str],
                  drop_torn_tail: bool = False) -> list[dict[str, Any]]:
    """The rows of an ``eval.jsonl``; a malformed line raises :class:`ConfigError` (a
    ``ValueError``) naming file and line. With ``drop_torn_tail`` a malformed *last* line (a
    crash while it was written) is instead removed from the file, with a warning."""
    p = os.fspath(eval_jsonl)
    lines = read_text(p, "eval log").splitlines()
    last = max((i for i, line in enumerate(lines, 1) if line.strip()), default=0)
    rows = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            row = json_loads(line, p, i)
        except json.JSONDecodeError:
            row = None
        if not isinstance(row, dict) or "step" not in row or "mean_return" not in row:
            if drop_torn_tail and i == last:
                warnings.warn(f"{p}:{i}: dropping a torn last line", stacklevel=2)
                atomic_write_text(p, "".join(f"{x}\n" for x in lines[:i - 1]))
                break
            reason = ("not a JSON line" if row is None
                      else "expected an object with 'step' and 'mean_return'")
            raise ConfigError(reason, file=p, line=i)
        succ = row.get("success_rate")
        if isinstance(row["step"], bool) or not isinstance(row["step"], int) \
                or not _is_number(row["mean_return"]) \
                or not (succ is None or _is_number(succ)):
            raise ConfigError("'step' must be an integer, 'mean_return' a number and "
                              "'success_rate' a number or null", file=p, line=i)
        rows.append(row)
    return rows


DIAGNOSTIC_TAGS = {"train/ent_coef": "entropy coefficient",
                   "train/critic_loss": "critic loss (env reward²)"}
"""TensorBoard scalars of sbx's SAC and CrossQ drawn by ``diagnostics`` (tag: axis label)."""


def read_training_scalars(tb_dir: str | os.PathLike[str],
                          tags: tuple[str, ...] = tuple(DIAGNOSTIC_TAGS)
                          ) -> dict[str, list[tuple[int, float]]]:
    """The scalars ``tags`` of every TensorBoard event file under ``tb_dir`` (a resumed run
    writes one more ``run_<k>`` folder), as ``{tag: [(step, value), ...]}`` sorted by step; a
    later file's value wins at a repeated step. Raises :class:`ConfigError` when ``tb_dir``
    holds no event file."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    root = Path(tb_dir)
    files = sorted(root.rglob("events.out.tfevents.*"), key=lambda f: f.stat().st_mtime)
    if not files:
        raise ConfigError(f"{root}: no TensorBoard event file (the run's log_dir)")
    merged: dict[str, dict[int, float]] = {t: {} for t in tags}
    for f in files:
        acc = EventAccumulator(str(f), size_guidance={"scalars": 0})
        acc.Reload()
        have = set(acc.Tags().get("scalars", []))
        for tag in tags:
            if tag in have:
                merged[tag].update({int(e.step): float(e.value) for e in acc.Scalars(tag)})
    return {t: sorted(v.items()) for t, v in merged.items()}


def plot_training_curve(eval_jsonl: str | os.PathLike[str], out_png: str | os.PathLike[str],
                        nominal_success: float | None = None,
                        nominal_return: float | None = None) -> Path:
    """Success rate and mean return of one run's evaluations against env steps (PNG).

    ``nominal_success`` (a rate in [0, 1]) and ``nominal_return`` draw the nominal
    controller's values on the same seeds as horizontal lines."""
    return plot_training_curves({"residual policy (eval)": eval_jsonl}, out_png,
                                nominal_success, nominal_return)


def plot_training_curves(runs: Mapping[str, str | os.PathLike[str]],
                         out_png: str | os.PathLike[str], nominal_success: float | None = None,
                         nominal_return: float | None = None,
                         diagnostics: Mapping[str, Mapping[str, list[tuple[int, float]]]]
                         | None = None) -> Path:
    """Several runs' evaluations (``{label: eval.jsonl}``) on one figure: success rate [%] and
    mean return against env steps, with the nominal's values as dashed lines. Compare runs
    only when they evaluated the same seeds. ``diagnostics`` (``{label: scalars}`` as
    :func:`read_training_scalars` returns them) adds one log-scale panel per tag of
    :data:`DIAGNOSTIC_TAGS`. Uses matplotlib's Agg canvas directly (no pyplot, no backend
    change); written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not runs:
        raise ValueError("no runs to plot")
    logs = {}
    for label, path in runs.items():
        rows = sorted(read_eval_log(path), key=lambda r: r["step"])
        if not rows:
            raise ValueError(f"{os.fspath(path)}: no evaluations to plot")
        logs[label] = rows
    tags = list(DIAGNOSTIC_TAGS) if diagnostics else []
    fig = Figure(figsize=(7, 5.5 + 2.4 * len(tags)), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 + len(tags), 1, sharex=True)
    ax_s, ax_r = axes[0], axes[1]
    for label, rows in logs.items():
        succ = [(r["step"], 100.0 * r["success_rate"]) for r in rows
                if r.get("success_rate") is not None]
        if succ:
            ax_s.plot(*zip(*succ, strict=True), marker="o", markersize=3, label=label)
        ax_r.plot([r["step"] for r in rows], [r["mean_return"] for r in rows], marker="o",
                  markersize=3, label=label)
    for ax, value in ((ax_s, None if nominal_success is None else 100.0 * nominal_success),
                      (ax_r, nominal_return)):
        if value is not None:
            ax.axhline(value, color="k", linestyle="--", label="nominal controller")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize="small")
    ax_s.set_ylabel("success rate [%]")
    ax_s.set_ylim(-2, 102)
    ax_r.set_ylabel("mean return")
    for ax, tag in zip(axes[2:], tags, strict=True):
        assert diagnostics is not None
        for label, scalars in diagnostics.items():
            points = [(st, v) for st, v in scalars.get(tag, []) if v > 0]
            if points:
                ax.plot(*zip(*points, strict=True), linewidth=1, label=label)
        ax.set_yscale("log")
        ax.set_ylabel(DIAGNOSTIC_TAGS[tag])
        ax.grid(True, alpha=0.3, which="both")
    axes[-1].set_xlabel("env steps")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    data = buf.getvalue()
    return atomic_write(Path(out_png), lambda fh: fh.write(data))


__all__ = ["DIAGNOSTIC_TAGS", "plot_training_curve", "plot_training_curves", "read_eval_log",
           "read_training_scalars"]
