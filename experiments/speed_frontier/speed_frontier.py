"""How fast the shipped skill can run at all, and what each gain in time costs in peak force.

    python experiments/speed_frontier/speed_frontier.py [--episodes 100] [--workers 2]
        [--out runs/speed_frontier]

Builds nominal variants of the shipped trees (``trees/``) whose contact leaves run faster than
the shipped settings: up to three times as fast, with the tilt probe's rate cap and landing
control removed, and with the residual's widest gain factor (x4) as a constant. It runs them
with the nominal on the skill suite's paper row (``bt-assembly eval --suite skill --scenario
paper``, the same seeds for all, paired against ``nominal``; the suite is copied with a gain
file that adds the x4 sets to the shipped ones). No policy is involved. A residual moves these
same quantities (its twist adds to the leaf's reference under the same leads, its gains scale
the same force law), so the variants show what its authority, held constant, can take out of
the episode, and at what force.

Writes into ``--out``: the variant trees (``trees/<variant>/``), the gain file and suite copy
(``controllers.yaml``, ``skill.yaml``), the eval folder (``eval/``,
``report.md`` with the paired table and the per-leaf medians), ``frontier.md`` (one row per
variant: median time and its ratio to the nominal's, p95 peak force, paired differences) and
``frontier.png`` (ratio against p95, with issue #11's target region). Each edit must match the
count of nodes it was written for, so a changed tree is an error here, not a silent no-op.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from bt_assembly.atomic import atomic_write, atomic_write_text

ROOT = Path(__file__).resolve().parents[2]  # experiments/speed_frontier/ -> the checkout
TREES = ROOT / "trees"


@dataclass(frozen=True)
class Edit:
    """A regular-expression substitution in one tree file that must match ``count`` times."""

    file: str
    pattern: str
    repl: str
    count: int
    what: str


def probe_lead(rad: float) -> Edit:
    return Edit("align.yaml", r"max_rot_lead_rad: 0\.04\b", f"max_rot_lead_rad: {rad}", 1,
                f"the probes' orientation lead 0.04 -> {rad} rad")


PROBE_FAST_LANDING = Edit(
    "align.yaml", r"landing_speed_m_s: 0\.003,(\s*)landing_ramp_s: 0\.3,",
    r"landing_speed_m_s: 0.006,\1landing_ramp_s: 0.1,", 1,
    "the probes' landing: 6 mm/s over a 0.1 s ramp (shipped: 3 mm/s, 0.3 s)")
PROBE_NO_LANDING = Edit(
    "align.yaml", r"landing_speed_m_s: 0\.003,(\s*)landing_ramp_s: 0\.3, landing_flat_m: 0\.0003",
    r"landing_speed_m_s: 0.0,\1landing_ramp_s: 0.0, landing_flat_m: 0.0", 1,
    "the probes' landing control off")
PROBE_SHORT_SETTLE = Edit(
    "align.yaml", r"(max_rot_lead_rad: [0-9.]+),", r"\1, settle_periods: 3,", 1,
    "the probes' settle window 3 periods (shipped: 6)")


def contact_speeds(k: int) -> tuple[Edit, ...]:
    """Every guarded touch, engage and the push ``k`` times as fast (their speed or lead)."""
    return (
        Edit("align.yaml", r"\bspeed_m_s: 0\.0045\b", f"speed_m_s: {0.0045 * k:g}", 1,
             f"touch descent x{k}"),
        Edit("align.yaml", r"max_pose_lead_m: 0\.0012\b", f"max_pose_lead_m: {0.0012 * k:g}", 1,
             f"direct engage lead x{k}"),
        Edit("align.yaml", r"max_pose_lead_m: 0\.001(?=[,}])", f"max_pose_lead_m: {0.001 * k:g}",
             1, f"engage lead x{k}"),
        Edit("insert.yaml", r"blend_rate: 3\.0\b", f"blend_rate: {3.0 * k:.1f}", 1,
             f"push blend rate x{k}"),
        Edit("insert.yaml", r"max_pose_lead_m: 0\.008\b",
             f"max_pose_lead_m: {min(0.008 * k, 0.02):g}", 1,
             f"push lead x{k} (at most the parameter's 0.02 m)"),
    )


WIDE = "relative_wide"
GAIN_SCALE = 4.0
"""The residual's widest gain authority as a constant factor (``relative_wide``: x2^+-2;
checked against :data:`bt_assembly.learn.residual.AUTHORITIES` in :func:`write_gains`)."""
LEAF_GAINS = {"MakeContact": ("contact", "align.yaml", 4), "ProbeTilt": ("probe", "align.yaml", 4),
              "Engage": ("engage", "align.yaml", 7), "SpiralSearch": ("search", "align.yaml", 3),
              "CenterOverHole": ("center", "align.yaml", 4), "Push": ("insert", "insert.yaml", 1)}
"""The leaves a residual acts in or could act in: their default gain set (the leaf class's
``DEFAULT_GAINS``), their tree file and how many the shipped trees hold."""


def leaf_params_edit(leaf: str, file: str, count: int, params: str, what: str) -> Edit:
    """``params`` (``"key: value, "`` text) put first in the ``params`` of every node of type
    ``leaf`` in ``file``, which holds ``count`` of them."""
    return Edit(file, rf"(\{{type: {leaf}, name: \w+,\s*params: \{{)", rf"\1{params}", count,
                what)


def gains_x4(*leaves: str) -> tuple[Edit, ...]:
    """These leaf types (default: all of :data:`LEAF_GAINS`) on their gain sets with Kp^X and
    Kp^F scaled by :data:`GAIN_SCALE` (the sets ``<set>_x4`` that :func:`write_gains` adds)."""
    edits = []
    for leaf in leaves or tuple(LEAF_GAINS):
        gain_set, file, count = LEAF_GAINS[leaf]
        edits.append(leaf_params_edit(leaf, file, count, f"gains: {gain_set}_x4, ",
                                      f"{leaf}: Kp x{GAIN_SCALE:g} ({gain_set}_x4)"))
    return tuple(edits)


def write_gains(out: Path) -> Path:
    """The shipped gain file plus a ``<set>_x4`` copy of every set with Kp^X and Kp^F scaled
    by :data:`GAIN_SCALE` and clipped at their bounds, as the residual's are (Sigma and the
    force set-points unchanged), written to ``out``."""
    import yaml

    from bt_assembly.control.hybrid import GAIN_PARAMS
    from bt_assembly.learn.residual import AUTHORITIES

    if 2.0 ** AUTHORITIES[WIDE].gain_octaves != GAIN_SCALE:
        raise SystemExit(f"{WIDE}'s gain authority is no longer x{GAIN_SCALE:g}")
    hi = {p.name: float(p.hi) for p in GAIN_PARAMS if p.hi is not None}
    data = yaml.safe_load((ROOT / "controllers" / "nominal.yaml").read_text())

    def scaled(v: float | list[float], key: str) -> float | list[float]:
        # clipped at the gain bound, as the residual's gains are
        if isinstance(v, list):
            return [min(x * GAIN_SCALE, hi[key]) for x in v]
        return min(v * GAIN_SCALE, hi[key])

    for name, g in list(data["gains"].items()):
        data["gains"][f"{name}_x4"] = dict(g, kp_x=scaled(g["kp_x"], "kp_x"),
                                           kp_f=scaled(g["kp_f"], "kp_f"))
    out.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out / "controllers.yaml", yaml.safe_dump(data, sort_keys=False))


def write_suite(out: Path, gains: Path) -> Path:
    """The skill suite with ``gains`` as its gain file (every controller reads the same file;
    the nominal's sets in it are the shipped ones)."""
    text = (ROOT / "suites" / "skill.yaml").read_text()
    text, n = re.subn(r"^suite: skill$", f"suite: skill\ngains: {gains}", text, flags=re.M)
    if n != 1:
        raise SystemExit(f"{ROOT / 'suites/skill.yaml'}: no 'suite: skill' line")
    return atomic_write_text(out / "skill.yaml", text)


FREE_PROBE = (probe_lead(0.16), PROBE_NO_LANDING)
VARIANTS: dict[str, tuple[Edit, ...]] = {
    "probe_lead_008": (probe_lead(0.08),),
    "probe_lead_016": (probe_lead(0.16),),
    "probe_fast_landing": (probe_lead(0.16), PROBE_FAST_LANDING),
    "probe_free": FREE_PROBE,
    "contact_x2": contact_speeds(2),
    "all_x2": FREE_PROBE + (PROBE_SHORT_SETTLE,) + contact_speeds(2),
    "all_x3": FREE_PROBE + (PROBE_SHORT_SETTLE,) + contact_speeds(3),
    "all_x3_gains_x4": FREE_PROBE + (PROBE_SHORT_SETTLE,) + contact_speeds(3) + gains_x4(),
    # the probe is slower on its x4 set (its torque-nulling gain at the bound): the rest only
    "all_x3_gains_x4_not_probe": FREE_PROBE + (PROBE_SHORT_SETTLE,) + contact_speeds(3)
    + gains_x4(*(leaf for leaf in LEAF_GAINS if leaf != "ProbeTilt")),
}


def build_tree(out: Path, edits: tuple[Edit, ...]) -> Path:
    """Copy ``trees/*.yaml`` into ``out`` and apply ``edits``; returns the assembly tree."""
    out.mkdir(parents=True, exist_ok=True)
    for f in TREES.glob("*.yaml"):
        shutil.copy(f, out / f.name)
    for e in edits:
        path = out / e.file
        text, n = re.subn(e.pattern, e.repl, path.read_text())
        if n != e.count:
            raise SystemExit(f"{TREES / e.file}: {e.what}: pattern {e.pattern!r} matched {n} "
                             f"times, expected {e.count} (the tree changed; update this edit)")
        atomic_write_text(path, text)
    return out / "assembly.yaml"


def plot(rows: list[dict], nominal: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 5))
    ax.axvline(0.75, color="0.5", ls="--", lw=1)
    ax.axhline(nominal["p95"], color="0.5", ls="--", lw=1)
    ax.fill_between([0.0, 0.75], 0.0, nominal["p95"], color="tab:green", alpha=0.15,
                    label="issue #11 target: time <= 0.75x, p95 <= nominal's")
    ax.plot([1.0], [nominal["p95"]], "ko", ms=8, label="nominal (shipped)")
    markers = "s^v<>DPX*"
    for i, r in enumerate(rows):
        ax.plot([r["ratio"]], [r["p95"]], markers[i % len(markers)], ms=8, alpha=0.85,
                label=f"{r['name']}: {r['ratio']:.2f}x, {r['p95']:.1f} N")
    ax.set_xlim(0.6, 1.05)
    ax.set_ylim(0.0, max([r["p95"] for r in rows] + [nominal["p95"]]) * 1.15)
    ax.set_xlabel("median time to insert / nominal's (paired seeds)")
    ax.set_ylabel("p95 peak contact force [N]")
    ax.set_title(f"Nominal speed variants of the shipped skill, paper row, "
                 f"{nominal['episodes']} seeds")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=120))
    plt.close(fig)


def run(out: Path, episodes: int, workers: int) -> int:
    """Build the variant trees under ``out/trees`` and run the paired eval into ``out/eval``;
    returns the eval's exit status."""
    specs = ["nominal"]
    for name, edits in VARIANTS.items():
        tree = build_tree(out / "trees" / name, edits)
        specs.append(f"{name}=none@{tree}")
    suite = write_suite(out, write_gains(out))
    cmd = [sys.executable, "-m", "bt_assembly.cli", "eval", "--suite", str(suite), "--scenario",
           "paper", "--controllers", ",".join(specs), "--episodes", str(episodes),
           "--workers", str(workers), "--out", str(out / "eval")]
    print(" ".join(cmd), file=sys.stderr)
    return subprocess.call(cmd, cwd=ROOT)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "runs" / "speed_frontier"))
    ap.add_argument("--report-only", action="store_true",
                    help="write frontier.md and frontier.png from --out's eval/report.json "
                         "without running anything")
    a = ap.parse_args()
    out = Path(a.out).resolve()
    if not a.report_only:
        rc = run(out, a.episodes, a.workers)
        if rc:
            return rc
    report_path = out / "eval" / "report.json"
    if not report_path.is_file():
        raise SystemExit(f"{report_path}: no eval report (run without --report-only first)")
    report = json.loads(report_path.read_text())
    scen = report["scenarios"][0]
    res, paired = scen["results"], scen["paired"]
    missing = [n for n in ("nominal", *VARIANTS) if n not in res or (n != "nominal"
                                                                     and n not in paired)]
    if missing:
        raise SystemExit(f"{report_path}: no paired results for {', '.join(missing)} "
                         "(a report of another run)")
    base = res["nominal"]
    nominal = {"p95": base["p95_peak_force_n"], "median": base["median_time_to_insert_s"],
               "episodes": base["episodes"]}
    rows = []
    lines = ["| variant | what changes | success | median time [s] | / nominal | p95 peak [N] "
             "| Δ time [s] (95 % CI) | Δ peak [N] (95 % CI) | probe median [s] |",
             "|---|---|---|---|---|---|---|---|---|",
             f"| nominal | shipped trees | {base['successes']}/{base['episodes']} | "
             f"{nominal['median']:.3f} | 1.00 | {nominal['p95']:.1f} | | | "
             f"{base['median_leaf_time_s'].get('ProbeTilt', float('nan')):.2f} |"]
    for name, edits in VARIANTS.items():
        r, p = res[name], paired[name]
        ratio = r["median_time_to_insert_s"] / nominal["median"]
        rows.append({"name": name, "ratio": ratio, "p95": r["p95_peak_force_n"]})
        dt, df = p["time_delta_s"], p["peak_force_delta_n"]
        what = "; ".join(dict.fromkeys(e.what for e in edits))
        lines.append(
            f"| {name} | {what} | {r['successes']}/{r['episodes']} | "
            f"{r['median_time_to_insert_s']:.3f} | {ratio:.2f} | {r['p95_peak_force_n']:.1f} | "
            f"{dt['mean']:+.3f} ({dt['ci95'][0]:+.3f} to {dt['ci95'][1]:+.3f}) | "
            f"{df['mean']:+.2f} ({df['ci95'][0]:+.2f} to {df['ci95'][1]:+.2f}) | "
            f"{r['median_leaf_time_s'].get('ProbeTilt', float('nan')):.2f} |")
    text = "\n".join(lines) + "\n"
    atomic_write_text(out / "frontier.md", text)
    plot(rows, nominal, out / "frontier.png")
    print(text)
    print(f"wrote {out / 'frontier.md'}, {out / 'frontier.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
