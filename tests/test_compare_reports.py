"""bench/compare_reports.py: two eval reports compared episode by episode."""

from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "bench" / "compare_reports.py"


@pytest.fixture(scope="module")
def cr():
    spec = importlib.util.spec_from_file_location("compare_reports", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _episode(seed: int, peak: float, success: bool = True) -> dict:
    return {"seed": seed, "success": success, "sim_time_s": 2.3, "peak_force_n": peak,
            "final_depth_m": 0.0206, "failure": None if success else "timeout",
            "violations": {}, "collisions": 0, "safe": True, "unsafe": []}


def _report() -> dict:
    eps = [_episode(100, 28.1), _episode(101, 27.5), _episode(102, 30.2, success=False)]
    return {"suite": "sanity", "ok": False, "failed": ["x"], "notes": [],
            "scenarios": [{"name": "straight", "paired": {"residual": {"episodes": 3}},
                           "results": {
                               "nominal": {"success_rate": 0.6667,
                                           "success_ci95": [0.2077, 0.9385],
                                           "per_episode": eps},
                               "residual": {"success_rate": 1.0, "per_episode": [
                                   _episode(100, 27.0), _episode(101, 26.0)]},
                               "per_skill": {"status": "skipped", "episodes": 0}}}]}


def _write(tmp_path: Path, name: str, report: dict) -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "report.json").write_text(json.dumps(report))
    return folder


def test_identical_reports_but_the_wall_clock(cr, tmp_path, capsys):
    a = _report()
    b = copy.deepcopy(a)
    for e in b["scenarios"][0]["results"]["nominal"]["per_episode"]:
        e["wall_s"] = 3.2  # machine time, not a result
        e["eval_wall_s"] = 1.0
    assert cr.main([str(_write(tmp_path, "a", a)), str(_write(tmp_path, "b", b)),
                    "--stats"]) == 0
    assert "identical: 5 episodes" in capsys.readouterr().out


def test_every_difference_is_listed(cr, tmp_path, capsys):
    a = _report()
    b = copy.deepcopy(a)
    nominal = b["scenarios"][0]["results"]["nominal"]
    nominal["per_episode"][1]["peak_force_n"] = 27.6
    nominal["per_episode"][2]["unsafe"] = ["crashed: x"]
    del b["scenarios"][0]["results"]["residual"]["per_episode"][1]
    nominal["success_ci95"] = [0.2, 0.94]
    pa, pb = _write(tmp_path, "a", a), _write(tmp_path, "b", b)
    assert cr.main([str(pa), str(pb)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out == ["straight/nominal/seed 101: peak_force_n: 27.5 != 27.6",
                   "straight/nominal/seed 102: unsafe: [] != ['crashed: x']",
                   "straight/residual/seed 101: only in A",
                   f"3 difference(s) (A: {pa}, B: {pb})"]
    # the rows' statistics only with --stats
    assert cr.main([str(pa / "report.json"), str(pb / "report.json"), "--stats"]) == 1
    out = capsys.readouterr().out
    assert "straight/nominal: success_ci95: [0.2077, 0.9385] != [0.2, 0.94]" in out
    assert "4 difference(s)" in out


def test_bad_input_is_one_line_naming_the_file(tmp_path):
    good = _write(tmp_path, "a", _report())
    bad = tmp_path / "bad.json"
    bad.write_text('{"scenarios": [{"name": "s", "results": {"n": {"per_episode": [{}]}}}]}')
    res = subprocess.run([sys.executable, str(SCRIPT), str(good), str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    (line,) = res.stderr.splitlines()
    assert str(bad) in line and "per_episode" in line and "seed" in line
    res = subprocess.run([sys.executable, str(SCRIPT), str(good), str(tmp_path / "none")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and str(tmp_path / "none") in res.stderr


def test_a_suite_sized_report_is_read(cr, tmp_path, capsys):
    """A 600-episode report (the residual suite's, about 0.27 MiB) is compared, not refused
    as too large for a YAML file."""
    a = _report()
    eps = [_episode(1000 + i, 20.0 + i * 1e-3) for i in range(600)]
    a["scenarios"][0]["results"]["nominal"]["per_episode"] = eps
    pa = _write(tmp_path, "a", a)
    assert (pa / "report.json").stat().st_size > 64 * 1024
    assert cr.main([str(pa), str(_write(tmp_path, "b", copy.deepcopy(a)))]) == 0
    assert "identical: 602 episodes" in capsys.readouterr().out


def test_notes_compare_relative_to_each_checkout(cr, tmp_path, capsys):
    a, b = _report(), _report()
    a["tree"], b["tree"] = "/x/old/trees/assembly.yaml", "/y/new/trees/assembly.yaml"
    a["notes"] = ["ran /x/old/trees/per_skill/a.yaml"]
    b["notes"] = ["ran /y/new/trees/per_skill/a.yaml"]
    assert cr.main([str(_write(tmp_path, "a", a)), str(_write(tmp_path, "b", b)), "--stats"]) == 0
    b["notes"] = ["ran /y/new/trees/other.yaml"]
    assert cr.main([str(_write(tmp_path, "c", a)), str(_write(tmp_path, "d", b)), "--stats"]) == 1
    capsys.readouterr()
