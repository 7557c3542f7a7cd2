"""The README keeps the commands CI and newcomers rely on and stays short, every page of the
documentation site's navigation exists, and the results page generator
(``bench/results_page.py``) writes its header line and tables from eval reports. The site
build itself (``mkdocs build --strict``) is a CI step of its own."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def _results_page():
    path = ROOT / "bench" / "results_page.py"
    spec = importlib.util.spec_from_file_location("results_page", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_is_short_and_keeps_the_commands() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    for line in ("    pip install torch==2.13.0 -e '.[dev,ray]'", "    bt-assembly run --json",
                 "    python -m pytest -q -n 2"):
        assert line in text.splitlines(), line
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert "pip install -q torch==2.13.0 -e '.[dev,ray]'" in ci
    assert "python -m pytest -q -n 2" in ci
    # links into the docs resolve
    for target in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (ROOT / target).exists(), target


def test_site_navigation_pages_exist() -> None:
    # mkdocs.yml uses no custom YAML tags, so a plain safe_load reads it
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    pages: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, str):
            pages.append(node)
        elif isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, dict):
            for value in node.values():
                walk(value)

    walk(config["nav"])
    assert "results.md" in pages and "api.md" in pages and "reference.md" in pages
    for page in pages:
        assert (ROOT / "docs" / page).is_file(), page


def _report() -> dict:
    result = {"episodes": 4, "successes": 3, "success_rate": 0.75, "success_ci95": [0.3, 0.95],
              "median_time_to_insert_s": 3.5, "mean_plus_3sd_time_s": 4.25,
              "first_time_through_rate": 0.5, "median_peak_force_n": 12.0,
              "p95_peak_force_n": 14.5, "unsafe_episodes": 0, "crashes": 0,
              "median_leaf_time_s": {"Touch": 0.3, "Push": 0.4},
              "expectations": [{"name": "min_success_rate", "ok": True},
                               {"name": "max_p95_peak_force_n", "ok": False}],
              "per_episode": []}
    paired = {"against": "nominal", "episodes": 4,
              "success": {"only_this": 1, "only_baseline": 0, "sign_test_p": 1.0},
              "peak_force_delta_n": {"mean": -1.5, "ci95": [-2.0, -1.0], "measurable": True},
              "time_delta_s": {"mean": 0.1, "ci95": [-0.2, 0.3], "measurable": False}}
    return {"suite": "demo", "file": "/nowhere/suites/demo.yaml", "controllers": ["nominal", "x"],
            "controller_specs": {"nominal": {"policy": "none", "tree": "/a/trees/assembly.yaml"}},
            "scenarios": [{"name": "paper", "conditions": {"tilt_alpha_rad": 0.0},
                           "seeds": [5, 6, 7, 8], "episodes": 4,
                           "results": {"nominal": result, "x": result},
                           "paired": {"x": paired}}],
            "notes": [], "failed": [], "ok": False}


def test_results_page_from_reports(tmp_path: Path) -> None:
    folder = tmp_path / "eval-demo"
    folder.mkdir()
    (folder / "report.json").write_text(json.dumps(_report()), encoding="utf-8")
    bench = tmp_path / "speed.txt"
    bench.write_text("loop 1.2x raw\n", encoding="utf-8")
    out = tmp_path / "results.md"
    mod = _results_page()
    assert mod.main([str(folder), "--bench", str(bench), "-o", str(out), "--commit", "abc1234",
                     "--machine", "test box", "--date", "2030-01-02"]) == 0
    text = out.read_text(encoding="utf-8")
    header = [line for line in text.splitlines() if line.startswith("*Generated")]
    assert len(header) == 1
    assert all(s in header[0] for s in ("2030-01-02", "`eval-demo`", "`demo`", "abc1234",
                                        "test box"))
    assert "| paper | nominal | 3/4 (30–95 %) | 50 % | 3.50 / 4.25 | 12.0 / 14.5 | 0 | 0 " \
           "| 1/2 (failed: max_p95_peak_force_n) |" in text
    assert "| paper | x | nominal | 4 | +1 / +0 (p 1.0) | **-1.50 (-2.00 to -1.00)** " \
           "| +0.100 (-0.200 to +0.300) |" in text
    assert "- paper: Touch 0.30, Push 0.40" in text
    assert "- paper: `tilt_alpha_rad=0.0`; seeds 5–8" in text
    assert "```text\nloop 1.2x raw\n```" in text
    assert mod.main([str(tmp_path / "missing"), "-o", str(out)]) == 2
