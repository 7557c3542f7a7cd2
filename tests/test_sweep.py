"""``bt-assembly sweep``: grid parsing, each cell is the suite scenario with the grid's values
fixed (the same records as an ``eval`` of those conditions on the same seeds), and the files
it writes (CSV, heat maps, summary)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from bt_assembly.errors import ConfigError
from bt_assembly.suites.controllers import parse_controllers
from bt_assembly.suites.evaluate import evaluate
from bt_assembly.suites.suite import load_suite
from bt_assembly.suites.sweep import cells, parse_grid, sweep, training_region
from bt_assembly.suites.sweep_report import csv_text, write_sweep

SUITE = """\
suite: grid
episodes: 2
seeds: {base: 810}
conditions: {time_budget_s: 8.0}
scenarios:
  paper:
    description: the paper's conditions, a short budget
"""


def test_grid_values_and_cells() -> None:
    a, b = parse_grid(["tilt_alpha_rad=0:0.2:5", "detector_pos_err_m=0.001:0.001:1"])
    assert a.values == (0.0, 0.05, 0.1, 0.15, 0.2) and b.values == (0.001,)
    grid = cells([a, b])
    assert len(grid) == 5 and grid[1] == {"tilt_alpha_rad": 0.05, "detector_pos_err_m": 0.001}
    assert training_region("tilt_alpha_rad") == (0.10, 0.15)
    assert training_region("force_limit_n") == (40.0, 40.0)


@pytest.mark.parametrize(("grid", "words"), [
    (["tilt_alpa_rad=0:0.1:2"], ["--grid tilt_alpa_rad", "did you mean 'tilt_alpha_rad'"]),
    (["grasp=0:1:2"], ["not a numeric scenario field"]),
    (["tilt_alpha_rad=0:0.1"], ["expected KEY=LO:HI:N"]),
    (["tilt_alpha_rad=0:x:2"], ["LO and HI must be numbers"]),
    (["tilt_alpha_rad=0:0.1:0"], ["N must be in"]),
    (["tilt_alpha_rad=0:9:3"], ["--grid tilt_alpha_rad", "out of range"]),
    (["tilt_alpha_rad=0:0.1:2", "tilt_alpha_rad=0:0.2:2"], ["given twice"]),
    (["tilt_alpha_rad=0:0.1:2", "tilt_beta_rad=0:0.1:2", "hole_clearance_m=1e-4:2e-4:2"],
     ["one or two"]),
])
def test_bad_grid_is_a_clear_error(grid: list[str], words: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_grid(grid)
    msg = str(exc.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


def test_bad_grid_exits_2_with_one_line(tmp_path: Path, capsys) -> None:
    from bt_assembly.cli import main

    suite = tmp_path / "grid.yaml"
    suite.write_text(SUITE)
    rc = main(["sweep", "--suite", str(suite), "--grid", "tilt=0:1:2", "--out",
               str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--grid tilt" in err[0]


def test_a_cell_is_the_eval_of_its_conditions(tmp_path: Path) -> None:
    path = tmp_path / "grid.yaml"
    path.write_text(SUITE)
    suite = load_suite(path)
    axes = parse_grid(["tilt_alpha_rad=0.05:0.15:2"])
    res = sweep(suite, axes, controllers=parse_controllers(["nominal"]), workers=1)
    rep = res.report
    assert [r["values"] for r in rep["cells"]] == [{"tilt_alpha_rad": 0.05},
                                                   {"tilt_alpha_rad": 0.15}]
    assert rep["seeds"] == [810, 811] and res.episodes_run == 4
    # The same conditions written into a suite give the same episodes.
    fixed = tmp_path / "fixed.yaml"
    fixed.write_text(SUITE.replace("{time_budget_s: 8.0}",
                                   "{time_budget_s: 8.0, tilt_alpha_rad: 0.15}"))
    ev = evaluate(load_suite(fixed), controllers=["nominal"], workers=1).report
    assert ev["scenarios"][0]["results"]["nominal"]["per_episode"] == \
        rep["cells"][1]["per_episode"]
    # ... and another value gives other episodes (the override is applied).
    assert rep["cells"][0]["per_episode"] != rep["cells"][1]["per_episode"]

    paths = write_sweep(res, tmp_path / "out")
    names = sorted(Path(p).name for p in paths)
    assert names == ["heatmap_nominal.png", "summary.md", "sweep.csv", "sweep.json"]
    rows = list(csv.DictReader(io.StringIO((tmp_path / "out" / "sweep.csv").read_text())))
    assert (tmp_path / "out" / "sweep.csv").read_text() == csv_text(rep)
    assert [float(r["tilt_alpha_rad"]) for r in rows] == [0.05, 0.15]
    for row, cell in zip(rows, rep["cells"], strict=True):
        assert int(row["successes"]) == cell["successes"]
        assert float(row["p95_peak_force_n"]) == cell["p95_peak_force_n"]
    png = (tmp_path / "out" / "heatmap_nominal.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "training region" in md and "tilt_alpha_rad ∈ [0.1, 0.15]" in md
    assert "![nominal](heatmap_nominal.png)" in md
