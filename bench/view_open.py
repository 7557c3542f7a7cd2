"""The monitor page's size, and the time to open a 10,000-tick log in headless Chromium.

    python bench/view_open.py [--ticks 10000] [--repeats 3] [--log RUN.jsonl]

Makes a long log from a real one (``--log``, or a fresh nominal episode's ``run --log``) by
repeating its ticks with increasing tick numbers and times, then measures

* the fixed part of the page (HTML template, CSS and JS shipped in bt_assembly/data/monitor);
* ``bt-assembly view -o``: the time to read the log and write the page, and the page's size
  against the log's;
* in Chromium (Playwright, the system's ``chromium``): the time from navigation to the page
  being drawn (``body[data-state=ready]``, the tree, plots and panels at the first tick), and
  the time to redraw at another tick (a scrub), medians of ``--repeats`` fresh tabs.

Target: open < 2 s.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path


def long_log(src: Path, dst: Path, ticks: int) -> None:
    lines = [json.loads(x) for x in src.read_text().splitlines() if x.strip()]
    header = lines[0]
    body = [x for x in lines if "tick" in x]
    footer = next((x for x in lines if "footer" in x), None)
    dt = (body[-1]["t"] - body[0]["t"]) / max(len(body) - 1, 1) if body[0].get("t") else 0.025
    with dst.open("w") as fh:
        fh.write(json.dumps(header) + "\n")
        for k in range(ticks):
            rec = dict(body[k % len(body)])
            rec["tick"] = k + 1
            rec["t"] = round((k + 1) * dt, 4)
            fh.write(json.dumps(rec, separators=(",", ":")) + "\n")
        if footer is not None:
            footer["footer"]["ticks"] = ticks
            fh.write(json.dumps(footer) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--log", help="a tick log to repeat (default: run a nominal episode)")
    a = ap.parse_args()
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    from bt_assembly.cli import main as cli
    from bt_assembly.monitor import browser as chromium
    from bt_assembly.monitor.page import asset_bytes

    tmp = Path(tempfile.mkdtemp(prefix="bt-view-bench-"))
    src = Path(a.log) if a.log else tmp / "episode.jsonl"
    if not a.log:
        with contextlib.redirect_stdout(io.StringIO()):
            cli(["run", "--policy", "none", "--seed", "3", "--log", str(src)])
    log, page = tmp / "long.jsonl", tmp / "long.html"
    long_log(src, log, a.ticks)
    n_src = sum(1 for x in src.read_text().splitlines() if '"tick"' in x)
    print(f"page assets (HTML + CSS + JS): {asset_bytes() / 1024:.1f} KiB")
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        rc = cli(["view", str(log), "-o", str(page)])
    build = time.perf_counter() - t0
    if rc != 0:
        print("view failed", file=sys.stderr)
        return 1
    print(f"log: {a.ticks} ticks ({n_src}-tick episode repeated), "
          f"{log.stat().st_size / 2**20:.1f} MiB")
    print(f"view -o: {build:.2f} s, page {page.stat().st_size / 2**20:.2f} MiB "
          f"({page.stat().st_size / log.stat().st_size:.0%} of the log)")
    reason = chromium.missing_reason()
    if reason:
        print(f"(no browser timing: {reason})")
        return 0
    from playwright.sync_api import sync_playwright

    opens, scrubs = [], []
    with sync_playwright() as pw:
        browser = chromium.launch(pw)
        for _ in range(a.repeats):
            tab = browser.new_page(viewport={"width": 1400, "height": 900})
            t0 = time.perf_counter()
            tab.goto(page.as_uri(), wait_until="commit")
            tab.wait_for_selector("body[data-state=ready], body[data-state=error]",
                                  state="attached", timeout=60_000)
            opens.append(time.perf_counter() - t0)
            assert tab.get_attribute("body", "data-state") == "ready"
            assert tab.evaluate("window.btMonitor.count()") == a.ticks
            scrubs.append(tab.evaluate(
                "() => { const t0 = performance.now(); window.btMonitor.setTick("
                f"{a.ticks // 2}); return performance.now() - t0; }}"))
            tab.close()
        browser.close()
    med = statistics.median(opens)
    print(f"open in chromium: median {med:.2f} s (runs {', '.join(f'{x:.2f}' for x in opens)}); "
          f"scrub redraw {statistics.median(scrubs):.1f} ms; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"target < 2 s: {'ok' if med < 2.0 else 'OVER'}")
    return 0 if med < 2.0 else 1


if __name__ == "__main__":
    sys.exit(main())
