"""The Pareto plot of an adapt study: median time against p95 peak force, coloured by
success."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from typing import Any

from bt_assembly.atomic import atomic_write


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point dominates (both coordinates minimised)."""
    out = []
    for i, (a, b) in enumerate(points):
        if not any((c <= a and d <= b) and (c < a or d < b) for j, (c, d) in enumerate(points)
                   if j != i):
            out.append(i)
    return out


def pareto_plot(trials: Sequence[Any], force_limit: float, path: str) -> str:
    """Writes the plot of the complete ``trials`` to ``path`` (PNG, atomically): one point per
    trial at (median time, p95 peak force), its colour the success rate, a cross where it
    broke a constraint, a star for the nominal; the feasible trials' front (time, force)
    joined by a line; the force limit dashed. Returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    xs = [float(t.user_attrs["median_time_s"]) for t in trials]
    ys = [float(t.user_attrs["p95_peak_force_n"]) for t in trials]
    cs = [1.0 - float(t.values[0]) for t in trials]
    ok = [all(c <= 0 for c in t.user_attrs["constraints"]) for t in trials]
    sc = None
    for feas, marker in ((True, "o"), (False, "X")):
        idx = [i for i in range(len(trials)) if ok[i] == feas]
        if idx:
            sc = ax.scatter([xs[i] for i in idx], [ys[i] for i in idx], c=[cs[i] for i in idx],
                            cmap="viridis", vmin=0.0, vmax=1.0, marker=marker, s=42,
                            edgecolors="k", linewidths=0.4,
                            label="feasible" if feas else "unsafe or over the limit")
    nom = [i for i, t in enumerate(trials) if t.user_attrs.get("nominal")]
    if nom:
        ax.scatter([xs[nom[0]]], [ys[nom[0]]], marker="*", s=260, facecolors="none",
                   edgecolors="r", linewidths=1.5, label="nominal")
    good = [i for i in range(len(trials)) if ok[i]]
    if good:
        front = sorted((good[j] for j in pareto_front([(xs[i], ys[i]) for i in good])),
                       key=lambda i: xs[i])
        ax.plot([xs[i] for i in front], [ys[i] for i in front], "k-", lw=0.8, alpha=0.6)
    ax.axhline(force_limit, color="r", ls="--", lw=0.8, label=f"force limit {force_limit:g} N")
    ax.set_xlabel("median time to insert [s] (tuning seeds; budget when none inserted)")
    ax.set_ylabel("p95 peak force [N]")
    ax.set_title(f"adapt: {len(trials)} trials")
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="success rate")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write(os.fspath(path), lambda fh: fh.write(buf.getvalue()))
    return path


__all__ = ["pareto_front", "pareto_plot"]
