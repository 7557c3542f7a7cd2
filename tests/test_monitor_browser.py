"""The monitor page in a real browser: Playwright driving the system's headless Chromium
(``apt-get install chromium``; Playwright's own browser download is not used).

A recorded log loads and draws every node; scrubbing to tick k shows the statuses recorded
at tick k; the live page updates while an episode runs, survives a closed tab, and serves a
tab opened late; a malformed log shows a readable message instead of a blank page."""

from __future__ import annotations

import contextlib
import io
import json
import os
import queue
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_assembly.cli import main
from bt_assembly.monitor import browser as chromium
from bt_assembly.monitor.model import read_log
from bt_assembly.paths import resource

REASON = chromium.missing_reason()
pytestmark = pytest.mark.skipif(REASON is not None, reason=f"browser tests: {REASON}")

STRAIGHT = ["--set", "tilt_alpha_rad=0", "--set", "tilt_beta_rad=0", "--set",
            "start_offset_m=0", "--set", "detector_pos_err_m=0"]
TIMEOUT_MS = 20_000


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = chromium.launch(pw)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    pg = ctx.new_page()
    pg.set_default_timeout(TIMEOUT_MS)
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.js_errors = errors  # type: ignore[attr-defined]
    yield pg
    ctx.close()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, Path, dict[str, Any]]:
    """A real 1.5 s episode: its tick log, the page `view -o` wrote, and the --json record."""
    d = tmp_path_factory.mktemp("view")
    log, html = d / "run.jsonl", d / "page.html"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["run", "--json", "--policy", "none", "--seed", "2", *STRAIGHT,
              "--set", "time_budget_s=1.5", "--log", str(log)])
        assert main(["view", str(log), "-o", str(html)]) == 0
    return log, html, json.loads(out.getvalue().splitlines()[0])


def log_ticks(log: Path) -> list[dict[str, Any]]:
    return [r for r in map(json.loads, log.read_text().splitlines()) if "tick" in r]


def node_statuses(pg) -> dict[str, str]:
    """{node path: status} as the page draws it (every drawn node)."""
    return pg.eval_on_selector_all(
        "#tree g.node", "els => Object.fromEntries(els.map(e => "
                        "[e.dataset.key, e.getAttribute('data-status') || 'INVALID']))")


def expected_tip(tree: dict[str, Any], statuses: dict[str, str]) -> str:
    """py_trees' tip: down the last child that was ticked (not INVALID)."""
    node = tree
    while True:
        ticked = [c for c in node["children"] if c["path"] in statuses]
        if not ticked:
            return node["path"]
        node = ticked[-1]


def scrub(pg, index: int) -> None:
    pg.eval_on_selector("#scrub", "(el, k) => { el.value = k; "
                                  "el.dispatchEvent(new Event('input')); }", index)


def open_file(pg, html: Path) -> None:
    pg.goto(html.as_uri())
    pg.wait_for_selector("body[data-state=ready], body[data-state=error]", state="attached")


def test_page_loads_a_recorded_log_and_draws_every_node(recorded, page) -> None:
    log, html, record = recorded
    open_file(page, html)
    assert page.get_attribute("body", "data-state") == "ready", page.text_content("#error")
    header = json.loads(log.read_text().splitlines()[0])["header"]
    n_nodes = len(read_log(log)["layout"]["nodes"])
    assert page.locator("#tree g.node").count() == n_nodes
    assert page.locator("#tree path.edge").count() == n_nodes - 1
    assert set(node_statuses(page)) == {n["key"] for n in read_log(log)["layout"]["nodes"]}
    assert header["tree"]["name"] in page.text_content("#tree")
    assert page.evaluate("window.btMonitor.count()") == record["policy_steps"]
    assert page.get_attribute("#scrub", "max") == str(record["policy_steps"] - 1)
    # the episode record and the skills
    rows = page.eval_on_selector_all("#record tr", "els => els.map(e => e.dataset.key)")
    assert {"success", "sim_time_s", "peak_force_n", "skills", "leaves"} <= set(rows)
    assert page.text_content("#record tr[data-key=policy_steps] td:last-child") == \
        str(record["policy_steps"])
    scrub(page, record["policy_steps"] - 1)
    skills = page.eval_on_selector_all("#skills tbody tr", "els => els.map(e => e.dataset.skill)")
    assert skills == [s["name"] for s in record["skills"]]
    # the plots found the force and pose error, and show a cursor at the selected tick
    for plot in ("force", "torque", "pose", "depth"):
        assert page.is_visible(f"#plot-{plot} .cursor"), plot
    assert page.js_errors == []
    assert os.path.getsize(html) < 400_000


def test_scrubbing_to_tick_k_shows_the_statuses_recorded_at_tick_k(recorded, page) -> None:
    log, html, _ = recorded
    ticks = log_ticks(log)
    tree = json.loads(log.read_text().splitlines()[0])["header"]["tree"]
    open_file(page, html)
    changes = [i for i in range(1, len(ticks)) if ticks[i]["statuses"] != ticks[i - 1]["statuses"]]
    picks = sorted({0, len(ticks) // 2, len(ticks) - 1, *changes[:3], *changes[-2:]})
    drawn = {n: "INVALID" for n in node_statuses(page)}
    for i in picks:
        scrub(page, i)
        rec = ticks[i]
        assert page.get_attribute("body", "data-tick") == str(rec["tick"])
        assert node_statuses(page) == {**drawn, **rec["statuses"]}, f"tick {rec['tick']}"
        assert f"tick {rec['tick']} /" in page.text_content("#tickinfo")
        tip = expected_tip(tree, rec["statuses"])
        assert page.get_attribute("#leafname", "data-key") == tip
        assert page.text_content("#leaffb") == rec["feedback"].get(tip, "")
    # a node's feedback (actual against expected) on hover, at the selected tick
    i = len(ticks) // 2
    scrub(page, i)
    path, msg = next(iter(ticks[i]["feedback"].items()))
    page.hover(f'#tree g.node[data-key="{path}"]', force=True)
    detail = page.text_content("#detail")
    assert path in detail and msg in detail
    # the arrow keys step one tick
    page.click("#tickinfo")
    k = page.evaluate("window.btMonitor.tick()")
    page.keyboard.press("ArrowRight") if k < len(ticks) - 1 else page.keyboard.press("ArrowLeft")
    assert abs(page.evaluate("window.btMonitor.tick()") - k) == 1
    assert page.js_errors == []


def test_play_advances_the_timeline(recorded, page) -> None:
    log, html, _ = recorded
    open_file(page, html)
    page.select_option("#speed", "1")  # real time: the 1.5 s episode plays for 1.5 s
    page.click("#play")
    page.wait_for_function("window.btMonitor.tick() > 5")
    page.click("#play")
    assert page.get_attribute("body", "data-tick") != str(len(log_ticks(log)))
    k = page.evaluate("window.btMonitor.tick()")
    page.wait_for_timeout(200)
    assert page.evaluate("window.btMonitor.tick()") == k  # paused


def test_malformed_log_shows_a_readable_message(tmp_path, recorded, page, capsys) -> None:
    log, _, _ = recorded
    lines = log.read_text().splitlines()
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([lines[0], lines[1], "{oops", *lines[2:]]) + "\n")
    html = tmp_path / "bad.html"
    assert main(["view", str(bad), "-o", str(html)]) == 2
    capsys.readouterr()
    open_file(page, html)
    assert page.get_attribute("body", "data-state") == "error"
    assert page.is_visible("#error")
    assert f"{bad}:3: not a JSON line" in page.text_content("#error")
    assert not page.is_visible("#main")
    # data that parses but does not fit the tree: a message too, not a blank page
    from bt_assembly.monitor.page import build_page

    model = read_log(log)
    model["ticks"][3]["s"] = model["ticks"][3]["s"][:-2]
    broken = tmp_path / "broken.html"
    broken.write_text(build_page(model))
    open_file(page, broken)
    assert page.get_attribute("body", "data-state") == "error"
    assert "does not match the tree" in page.text_content("#error")


def test_live_page_updates_while_an_episode_runs(warm_cell, browser) -> None:
    from bt_assembly.cli import _format_values, _tick_raw
    from bt_assembly.monitor.server import LiveMonitor
    from bt_assembly.sim.episode import setup_episode
    from bt_assembly.sim.scenario import default_scenario
    from bt_assembly.skills.runner import Runner
    from bt_assembly.skills.ticklog import node_paths

    sc = default_scenario().with_overrides({"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0,
                                            "time_budget_s": 2.0})
    ep = setup_episode(sc, np.random.default_rng(4), cell=warm_cell)
    runner = Runner(str(resource("trees", "assembly.yaml")), sc, 4,
                    str(resource("controllers", "nominal.yaml")), episode=ep)
    mon = LiveMonitor(runner.root, port=0, values=lambda: _tick_raw(runner),
                      format_values=_format_values).start()
    runner.on_tick = lambda r: mon.publish(r.context.sim_time)
    paths = node_paths(runner.root)

    def now() -> dict[str, str]:
        return {p: n.status.name for n, p in paths}

    try:
        ctx = browser.new_context()
        pg = ctx.new_page()
        pg.set_default_timeout(TIMEOUT_MS)
        pg.goto(mon.url)
        pg.wait_for_selector("body[data-state=ready]", state="attached")
        assert mon.wait_for_viewer(10)
        for target in (3, 12):
            while runner.policy_steps < target:
                runner.tick()
            pg.wait_for_function(f"window.btMonitor.count() === {target}")
            pg.wait_for_function(f"document.body.dataset.tick === '{target}'")
            assert node_statuses(pg) == now(), f"tick {target}"
        ctx.close()  # the browser goes away mid-run
        for _ in range(8):
            runner.tick()
        assert not mon.failed and runner.policy_steps == 20
        late = browser.new_context().new_page()  # a tab opened late gets every tick
        late.set_default_timeout(TIMEOUT_MS)
        late.goto(mon.url)
        late.wait_for_function("window.btMonitor.count() === 20")
        late.wait_for_function("document.body.dataset.tick === '20'")
        assert node_statuses(late) == now()
        mon.finish({"success": False, "policy_steps": 20})
        late.wait_for_selector("body[data-live=ended]", state="attached")
        assert late.text_content("#record tr[data-key=policy_steps] td:last-child") == "20"
        for plot in ("force", "pose", "depth"):  # the formatted values reached the plots
            assert late.is_visible(f"#plot-{plot} .cursor"), plot
        assert "episode ended" in late.text_content("#conn")
    finally:
        mon.close()


def test_run_monitor_cli_serves_the_episode_live(browser, tmp_path) -> None:
    """`bt-assembly run --monitor --port 0 --monitor-wait S`: the page sees every tick and
    the record; the run's exit code and output are those of a run without the monitor."""
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, "-m", "bt_assembly.cli", "run", "--json", "--policy", "none", "--seed",
         "1", *STRAIGHT, "--set", "time_budget_s=1.0", "--monitor", "--port", "0",
         "--monitor-wait", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True).start()
    try:
        url = None
        while url is None:
            line = lines.get(timeout=120)
            if line.startswith("monitor: http"):
                url = line.split(" ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:")
        pg = browser.new_page()
        pg.set_default_timeout(60_000)
        pg.goto(url)
        pg.wait_for_selector("body[data-live=ended]", state="attached")
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    record = json.loads(out)
    assert proc.returncode == (0 if record["success"] else 1)
    assert pg.evaluate("window.btMonitor.count()") == record["policy_steps"]
    assert pg.text_content("#record tr[data-key=policy_steps] td:last-child") == \
        str(record["policy_steps"])
    pg.close()
