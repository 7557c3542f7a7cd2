"""Writes the documentation's results page (``docs/results.md``) from suite reports.

    python bench/results_page.py REPORT [REPORT ...] [--bench FILE ...] [-o docs/results.md]
        [--commit REV] [--machine TEXT] [--date YYYY-MM-DD]

Each ``REPORT`` is a ``bt-assembly eval --out`` folder (or the ``report.json`` in it). The page
gets one section per report, in the order given: a row per scenario and controller (episodes,
successes with the Wilson interval, first-time-through rate, time to insert, peak contact
force, unsafe episodes, expectations held), the paired comparisons against the baseline
controller on the same seeds, where the nominal controller's time went (median seconds per
leaf), and each scenario's conditions and seeds. Each ``--bench FILE`` (the saved output of a
``bench/`` script: text, or JSON such as ``bench/leaf_peaks.py --json``) is reproduced
verbatim under *Benchmarks*.

The first line of the page says when, from what, at which commit and on which machine the
figures were produced. Defaults: the date of the newest report file, the commit of the git
checkout that holds the first report's suite file (else this checkout), and this machine's
CPU model and count; ``--date``, ``--commit`` and ``--machine`` override them (use them when
the reports were made elsewhere). The page is only ever written by this script: regenerate
it, do not edit it.

Exit 0 with the path written; a report that cannot be read is a one-line error (exit 2).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
for _p in (REPO_ROOT, REPO_ROOT / "bench"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from compare_reports import load_report  # noqa: E402

from bt_assembly.errors import ConfigError  # noqa: E402

DEFAULT_OUT = REPO_ROOT / "docs" / "results.md"


def _report_file(path: str) -> Path:
    p = Path(path)
    return p / "report.json" if p.is_dir() else p


def _fmt(x: Any, digits: int = 2, unit: str = "") -> str:
    if x is None:
        return "–"
    return f"{x:.{digits}f}{unit}"


def _pct(x: Any) -> str:
    return "–" if x is None else f"{100 * x:.0f} %"


def _git_commit(start: Path) -> str | None:
    folder = start if start.is_dir() else start.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        out = subprocess.run(["git", "-C", str(folder), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def machine_description() -> str:
    """This machine's CPU model and logical CPU count, e.g. ``AMD EPYC 7B13, 2 CPUs``."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} CPUs, {platform.system()}"


def _success(res: dict[str, Any]) -> str:
    text = f"{res['successes']}/{res['episodes']}"
    ci = res.get("success_ci95")
    if ci:
        text += f" ({100 * ci[0]:.0f}–{100 * ci[1]:.0f} %)"
    return text


def _expectations(res: dict[str, Any]) -> str:
    exp = res.get("expectations") or []
    if not exp:
        return "–"
    held = sum(1 for e in exp if e.get("ok"))
    failed = [e["name"] for e in exp if not e.get("ok")]
    return f"{held}/{len(exp)}" + (f" (failed: {', '.join(failed)})" if failed else "")


def _interval(d: dict[str, Any] | None, digits: int) -> str:
    if not d or d.get("mean") is None:
        return "–"
    text = f"{d['mean']:+.{digits}f}"
    if d.get("ci95"):
        lo, hi = d["ci95"]
        text += f" ({lo:+.{digits}f} to {hi:+.{digits}f})"
    return f"**{text}**" if d.get("measurable") else text


def report_section(report: dict[str, Any]) -> list[str]:
    """The Markdown lines of one report's section."""
    lines = [f"## Suite `{report.get('suite', '?')}`", ""]
    ran = [sc["name"] for sc in report["scenarios"]]
    left = [name for name in _suite_scenarios(report.get("file")) if name not in ran]
    if left:
        lines += [f"Scenarios in this report: {', '.join(ran)}; not run for it: "
                  f"{', '.join(left)}.", ""]
    specs = report.get("controller_specs") or {}
    if specs:
        lines.append("Controllers: " + "; ".join(
            f"`{name}`: policy `{Path(str(s.get('policy'))).name}` on "
            f"`{_short(s.get('tree'))}`" for name, s in specs.items()) + ".")
        lines.append("")
    lines += ["| scenario | controller | success (95 % interval) | first-time-through "
              "| time to insert, median / mean + 3σ [s] | peak force, median / p95 [N] "
              "| unsafe | crashes | expectations held |",
              "|---|---|---|---:|---|---|---:|---:|---|"]
    for sc in report["scenarios"]:
        for ctrl, res in sc["results"].items():
            lines.append(
                f"| {sc['name']} | {ctrl} | {_success(res)} "
                f"| {_pct(res.get('first_time_through_rate'))} "
                f"| {_fmt(res.get('median_time_to_insert_s'))} / "
                f"{_fmt(res.get('mean_plus_3sd_time_s'))} "
                f"| {_fmt(res.get('median_peak_force_n'), 1)} / "
                f"{_fmt(res.get('p95_peak_force_n'), 1)} "
                f"| {res.get('unsafe_episodes', '–')} | {res.get('crashes', '–')} "
                f"| {_expectations(res)} |")
    paired = [(sc["name"], ctrl, p) for sc in report["scenarios"]
              for ctrl, p in (sc.get("paired") or {}).items()]
    if paired:
        lines += ["", "Paired on the same seeds (this − baseline; mean with the 95 % "
                  "bootstrap interval, **bold** where it excludes 0):", "",
                  "| scenario | controller | baseline | pairs | successes only this / only "
                  "baseline (sign test p) | Δ peak force [N] | Δ time to insert [s] |",
                  "|---|---|---|---:|---|---|---|"]
        for name, ctrl, p in paired:
            s = p.get("success") or {}
            lines.append(
                f"| {name} | {ctrl} | {p.get('against', '?')} | {p.get('episodes', '–')} "
                f"| +{s.get('only_this', 0)} / +{s.get('only_baseline', 0)} "
                f"(p {s.get('sign_test_p', '–')}) "
                f"| {_interval(p.get('peak_force_delta_n'), 2)} "
                f"| {_interval(p.get('time_delta_s'), 3)} |")
    leaf_lines = []
    for sc in report["scenarios"]:
        res = sc["results"].get("nominal")
        leaves = (res or {}).get("median_leaf_time_s") or {}
        if leaves:
            leaf_lines.append(f"- {sc['name']}: " + ", ".join(
                f"{leaf} {t:.2f}" for leaf, t in leaves.items()))
    if leaf_lines:
        lines += ["", "Where the nominal controller's time goes (median seconds per leaf):",
                  "", *leaf_lines]
    lines += ["", "Conditions (fields set over the scenario defaults) and seeds:", ""]
    for sc in report["scenarios"]:
        cond = ", ".join(f"`{k}={v}`" for k, v in (sc.get("conditions") or {}).items())
        seeds = sc.get("seeds") or []
        span = (f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
                else ", ".join(map(str, seeds))) if seeds else "–"
        lines.append(f"- {sc['name']}: {cond or 'the defaults'}; seeds {span}")
    lines.append("")
    return lines


def _suite_scenarios(file: Any) -> list[str]:
    """The scenario names of the suite file a report names, where it can still be read."""
    try:
        import yaml

        data = yaml.safe_load(Path(str(file)).read_text(encoding="utf-8"))
        return [str(k) for k in data.get("scenarios", {})]
    except Exception:  # the list is a courtesy: a suite file gone or changed shows nothing
        return []


def _short(path: Any) -> str:
    """A path shown relative to the checkout it lies in (``trees/...``), else as given."""
    text = str(path)
    for marker in ("/trees/", "/suites/", "/tests/scenarios/", "/policies/", "/experiments/"):
        if marker in text:
            return marker[1:] + text.split(marker, 1)[1]
    return text


def bench_section(files: Sequence[str]) -> list[str]:
    lines = ["## Benchmarks", ""]
    for f in files:
        text = Path(f).read_text(encoding="utf-8")
        try:
            text = json.dumps(json.loads(text), indent=2)
            lang = "json"
        except ValueError:
            lang = "text"
        lines += [f"`{Path(f).name}`:", "", f"```{lang}", text.rstrip("\n"), "```", ""]
    return lines


def build_page(reports: Sequence[str], bench: Sequence[str] = (), *, commit: str | None = None,
               machine: str | None = None, date: str | None = None) -> str:
    """The results page for the report folders ``reports`` and bench outputs ``bench``."""
    loaded = [load_report(r) for r in reports]
    files = [_report_file(r) for r in reports]
    if date is None:
        newest = max(f.stat().st_mtime for f in files)
        date = dt.datetime.fromtimestamp(newest, tz=dt.timezone.utc).strftime("%Y-%m-%d")
    if commit is None:
        commit = _git_commit(Path(str(loaded[0].get("file", REPO_ROOT)))) or _git_commit(
            REPO_ROOT) or "unknown"
    machine = machine or machine_description()
    suites = ", ".join(f"`{r.get('suite', '?')}`" for r in loaded)
    sources = ", ".join(f"`{Path(r).name if Path(r).is_dir() else r}`" for r in reports)
    header = (f"*Generated {date} by `python bench/results_page.py` from the suite reports "
              f"{sources} (suites {suites})" + (f" and {len(bench)} bench outputs"
                                                 if bench else "")
              + f"; commit `{commit}`; machine: {machine}.*")
    lines = ["<!-- generated by bench/results_page.py: regenerate, do not edit -->", "",
             "# Results", "", header, "",
             "Every figure on this page comes from the files named above; the page is "
             "regenerated, never edited. Time to insert is simulated time over the successful "
             "episodes; peak force is each episode's largest true contact force between the "
             "peg and the fixture at 500 Hz; an episode is unsafe when that force exceeded the "
             "scenario's `force_limit_n` on any 500 Hz tick. To reproduce a section, run its suite "
             "(`bt-assembly eval --suite NAME --out DIR`) and this script on the folders.", ""]
    for report in loaded:
        lines += report_section(report)
    if bench:
        lines += bench_section(bench)
    return "\n".join(lines).rstrip("\n") + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reports", nargs="+", metavar="REPORT",
                    help="bt-assembly eval --out folder, or its report.json")
    ap.add_argument("--bench", action="append", default=[], metavar="FILE",
                    help="saved output of a bench/ script to include verbatim (repeatable)")
    ap.add_argument("-o", "--out", default=str(DEFAULT_OUT), help="page to write "
                    "(default: docs/results.md)")
    ap.add_argument("--commit", help="commit the reports were made at (default: from git)")
    ap.add_argument("--machine", help="machine the reports were made on (default: this one)")
    ap.add_argument("--date", help="date of the runs (default: the newest report's mtime)")
    args = ap.parse_args(argv)
    try:
        page = build_page(args.reports, args.bench, commit=args.commit, machine=args.machine,
                          date=args.date)
    except ConfigError as exc:
        print(exc, file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{exc.filename}: {exc.strerror}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.write_text(page, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
