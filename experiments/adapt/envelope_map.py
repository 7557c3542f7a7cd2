"""The one-factor-at-a-time map of the envelope (docs/envelope.md) from sweep outputs.

    python experiments/adapt/envelope_map.py RUNS_DIR OUT.png

``RUNS_DIR`` holds one ``bt-assembly sweep --out`` folder per factor (each a ``sweep.json``);
every cell becomes one tile of a heat map: a row per sweep, its cells left to right, coloured
by the nominal's success rate and labelled with the value, the successes and the p95 peak
force. Writes the PNG atomically and prints one markdown table row per cell.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from bt_assembly.atomic import atomic_write  # noqa: E402


def main(argv: list[str]) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs, out = Path(argv[0]), Path(argv[1])
    rows = []
    for path in sorted(runs.glob("*/sweep.json")):
        rep = json.loads(path.read_text())
        cells = [c for c in rep["cells"] if c["controller"] == "nominal"]
        if cells:
            rows.append((path.parent.name, cells))
    width = max(len(c) for _, c in rows)
    fig, ax = plt.subplots(figsize=(3.0 + 2.6 * width, 0.55 * len(rows) + 1.2), dpi=110)
    grid = [[float("nan")] * width for _ in rows]
    for i, (_, cells) in enumerate(rows):
        for j, c in enumerate(cells):
            grid[i][j] = c["success_rate"]
            ax.text(j, i, f"{c['cell']}\n{c['successes']}/{c['episodes']}, p95 "
                    f"{c['p95_peak_force_n']:.0f} N", ha="center", va="center", fontsize=7)
            print(f"| {rows[i][0]} | {c['cell']} | {c['successes']}/{c['episodes']} | "
                  f"{c['median_time_to_insert_s'] or float('nan'):.2f} | "
                  f"{c['p95_peak_force_n']:.1f} | {c['unsafe_episodes']} |")
    im = ax.imshow(grid, cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=8)
    ax.set_xticks([])
    fig.colorbar(im, ax=ax, label="nominal success rate")
    ax.set_title("one factor at a time, paper row otherwise (10 episodes per cell)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write(out, lambda fh: fh.write(buf.getvalue()))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
