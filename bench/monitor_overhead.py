"""The live monitor's cost on `bt-assembly run`: wall time of one episode with and without it.

    python bench/monitor_overhead.py [--seeds 3,4,5,6] [--repeats 5] [--budget 20] [--no-browser]

Runs the same nominal episodes (one per seed, on the same warm cell; one sample = all of
them) alternately

* ``plain``: no hooks (``bt-assembly run``);
* ``monitor+sse``: ``run --monitor``'s hook with one event-stream client reading every tick
  on a thread (what a browser's EventSource does on the server's side);
* ``monitor+chromium``: the same with headless Chromium showing the live page (skipped
  without Chromium or with ``--no-browser``; the browser is another process, so on a small
  machine it also competes for the CPU),

and prints, per configuration, the median wall time, the median CPU time of this process
(all its threads: the episode's and the server's) and of the episode's thread alone, each as
a ratio to ``plain`` (target: < 1.10), and the CPU the browser's processes used (from
/proc). The Chromium run's wall ratio is printed for what it is: the browser's own CPU
competes with the episode when the machine has no free core. Every configuration must end
the same way (steps, success), which is checked.

On a shared machine those ratios wander with the other processes' load, so the verdict uses
the direct account of the monitor's cost: the wall time the episode's thread spent inside
the monitor's hook plus the CPU time of the process's other threads (the server's streams
and the benchmark's client), as a share of the plain episodes' own CPU time.
"""

from __future__ import annotations

import argparse
import http.client
import os
import statistics
import sys
import threading
import time
from typing import Any


def _descendants_cpu_s() -> float:
    """CPU seconds (user + system) used so far by this process's descendants that are still
    running (Playwright's driver and the Chromium processes), from /proc; 0 without /proc."""
    if not os.path.isdir("/proc"):
        return 0.0
    parent: dict[int, int] = {}
    ticks: dict[int, int] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(d)] = int(fields[1])
        ticks[int(d)] = int(fields[11]) + int(fields[12])  # utime, stime
    me, total = os.getpid(), 0
    for pid in parent:
        p = pid
        while p in parent and p != me and p > 1:
            p = parent[p]
        if p == me and pid != me:
            total += ticks[pid]
    return total / os.sysconf("SC_CLK_TCK")


def _reader(url: str, stop: threading.Event) -> threading.Thread:
    host, port = url.split("//")[1].strip("/").split(":")

    def run() -> None:
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        conn.request("GET", "/events")
        resp = conn.getresponse()
        try:
            while not stop.is_set():
                if not resp.readline():
                    break
        except OSError:
            pass
        conn.close()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="3,4,5,6", help="episode seeds of one sample")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--budget", type=float, default=20.0, help="time_budget_s of the episode")
    ap.add_argument("--no-browser", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    import numpy as np

    from bt_assembly.cli import _format_values, _tick_raw
    from bt_assembly.monitor import browser as chromium
    from bt_assembly.monitor.server import LiveMonitor
    from bt_assembly.paths import resource
    from bt_assembly.sim.cell import make_cell
    from bt_assembly.sim.episode import setup_episode
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.runner import Runner

    tree = str(resource("trees", "assembly.yaml"))
    gains = str(resource("controllers", "nominal.yaml"))
    sc = default_scenario().with_overrides({"time_budget_s": a.budget})
    cell = make_cell()
    configs = ["plain", "monitor+sse"]
    pw = browser = None
    if not a.no_browser and chromium.missing_reason() is None:
        from playwright.sync_api import sync_playwright

        pw = sync_playwright().start()
        browser = chromium.launch(pw)
        configs.append("monitor+chromium")
    elif not a.no_browser:
        print(f"(no browser run: {chromium.missing_reason()})")

    seeds = [int(s) for s in a.seeds.split(",")]

    def sample(config: str) -> tuple[float, float, dict[str, Any]]:
        wall = cpu = 0.0
        outs = []
        for seed in seeds:
            w, c, out = episode(config, seed)
            wall, cpu = wall + w, cpu + c
            outs.append(out)
        return wall, cpu, {"steps": sum(o["steps"] for o in outs),
                           "success": [o["success"] for o in outs]}

    def episode(config: str, seed: int) -> tuple[float, float, dict[str, Any]]:
        ep = setup_episode(sc, np.random.default_rng(seed), cell=cell)
        runner = Runner(tree, sc, seed, gains, episode=ep)
        mon = stop = page = None
        if config != "plain":
            mon = LiveMonitor(runner.root, port=0, values=lambda: _tick_raw(runner),
                              format_values=_format_values).start()
            stop = threading.Event()
            if config == "monitor+sse":
                _reader(mon.url, stop)
            else:
                assert browser is not None
                page = browser.new_page(viewport={"width": 1400, "height": 900})
                page.goto(mon.url)
                page.wait_for_selector("body[data-state=ready]", state="attached")
                page.wait_for_timeout(1000)  # the new tab's start-up is not the monitor's cost
            mon.wait_for_viewer(30)

            def hook(r: Any) -> None:
                h0 = time.perf_counter()
                mon.publish(r.context.sim_time)
                in_hook[config] += time.perf_counter() - h0

            runner.on_tick = hook
        t0, c0, b0 = time.perf_counter(), time.process_time(), _descendants_cpu_s()
        r0 = time.thread_time()
        runner.run()
        rec = runner.record()
        if mon is not None:
            mon.finish(rec)
        run_cpu[config].append(time.thread_time() - r0)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        other_cpu[config] += cpu - run_cpu[config][-1]
        browser_cpu[config].append(_descendants_cpu_s() - b0)
        if mon is not None:
            assert stop is not None
            stop.set()
            if page is not None:
                page.wait_for_selector("body[data-live=ended]", state="attached")
                shown = page.evaluate("window.btMonitor.count()")
                assert shown == rec["policy_steps"], (shown, rec["policy_steps"])
                page.close()
            mon.close()
        return wall, cpu, {"steps": rec["policy_steps"], "success": rec["success"]}

    browser_cpu: dict[str, list[float]] = {c: [] for c in configs}
    run_cpu: dict[str, list[float]] = {c: [] for c in configs}
    in_hook: dict[str, float] = dict.fromkeys(configs, 0.0)  # wall s inside the hook
    other_cpu: dict[str, float] = dict.fromkeys(configs, 0.0)  # CPU s of other threads
    episode("plain", seeds[0])  # warm-up: compiled kernels, caches
    in_hook.update(dict.fromkeys(configs, 0.0))
    other_cpu.update(dict.fromkeys(configs, 0.0))
    walls: dict[str, list[float]] = {c: [] for c in configs}
    cpus: dict[str, list[float]] = {c: [] for c in configs}
    outcome: dict[str, dict[str, Any]] = {}
    for i in range(a.repeats):
        order = configs if i % 2 == 0 else configs[::-1]
        for c in order:
            w, cpu, out = sample(c)
            walls[c].append(w)
            cpus[c].append(cpu)
            outcome.setdefault(c, out)
            if out != outcome["plain" if "plain" in outcome else c]:
                print(f"{c}: episode ended differently: {out} vs {outcome['plain']}")
                return 1
    base_w, base_c = statistics.median(walls["plain"]), statistics.median(cpus["plain"])
    steps = outcome["plain"]["steps"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"seeds {a.seeds}: {steps} ticks per sample, success {outcome['plain']['success']}, "
          f"{a.repeats} samples each, {os.cpu_count()} CPUs, load average {load:.1f}")
    for c in configs:
        w, cpu = statistics.median(walls[c]), statistics.median(cpus[c])
        bcpu = statistics.median(browser_cpu[c]) * len(seeds)
        rcpu = statistics.median(run_cpu[c]) / statistics.median(run_cpu["plain"])
        print(f"  {c:17s} wall {w:6.3f} s x{w / base_w:5.3f}   process cpu {cpu:6.3f} s "
              f"x{cpu / base_c:5.3f} ({1e3 * cpu / steps:4.2f} ms/tick)   episode-thread cpu "
              f"x{rcpu:5.3f}   browser cpu {bcpu:5.3f} s")
        print(f"  {'':17s} wall runs: {', '.join(f'{x:.3f}' for x in walls[c])}")
    if browser is not None and pw is not None:
        browser.close()
        pw.stop()
    # The direct account, less exposed to the machine's load: the time the episode's thread
    # spent inside the monitor's hook (wall, so preemption counts against the monitor) plus
    # the CPU of the process's other threads (the server's streams and, here, the client
    # reading them), over the plain episodes' own CPU time.
    total_plain = sum(run_cpu["plain"][1:])  # [0] is the warm-up
    for c in configs[1:]:
        share = (in_hook[c] + other_cpu[c]) / total_plain
        print(f"  {c:17s} in the hook {1e6 * in_hook[c] / (steps * a.repeats):5.1f} us/tick, "
              f"other threads {1e6 * other_cpu[c] / (steps * a.repeats):5.1f} us/tick: "
              f"{share:.1%} of the plain episodes' CPU time")
    ratio = statistics.median(cpus["monitor+sse"]) / base_c
    added = (in_hook["monitor+sse"] + other_cpu["monitor+sse"]) / total_plain
    print(f"monitor+sse: process cpu ratio {ratio:.3f}, direct account +{added:.1%} "
          f"(target < 10 %): {'ok' if added < 0.10 else 'OVER'}")
    return 0 if added < 0.10 else 1


if __name__ == "__main__":
    sys.exit(main())
