"""bt-assembly adapt: the search space, overlays, the adapted controller, the study's resume
and a tiny study that must find a planted better parameter (toy episodes, no simulation,
except the overlay round trip: 2 sanity episodes per controller)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bt_assembly.adapt.space import build_space, overlay_of
from bt_assembly.adapt.study import Row, best_feasible, completed, open_study, run_study
from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.skills import registry

TREE = os.fspath(resource("trees", "assembly.yaml"))
GAINS = os.fspath(resource("controllers", "nominal.yaml"))
REPO = Path(__file__).resolve().parent.parent


def test_space_from_the_shipped_tree_ties_sets_and_keeps_declared_bounds() -> None:
    dims = {d.key: d for d in build_space(TREE, GAINS)}
    registry.load_builtin_types()
    probe = {p.name: p for p in registry.get("ProbeTilt").PARAMS}
    # one dimension per key of the probe set, however many nodes use it
    d = dims["param_sets.probe.max_rot_lead_rad"]
    assert (d.lo, d.hi, d.nominal) == (probe["max_rot_lead_rad"].lo,
                                      probe["max_rot_lead_rad"].hi, 0.04)
    assert not any(k.endswith(".max_rot_lead_rad") and k.startswith("nodes.") for k in dims)
    for key in ("param_sets.spiral.max_radius_m", "param_sets.engage.grace_s",
                "param_sets.touch.speed_m_s", "param_sets.probe.follow_rotation",
                "nodes.EngageDirect.timeout_s", "gains.engage.f_des.2"):
        assert key in dims
    assert dims["param_sets.probe.follow_rotation"].choices == (False, True)
    assert (dims["gains.engage.f_des.2"].lo, dims["gains.engage.f_des.2"].hi) == (-100, 100)
    # names, residual switches and composites are not dimensions
    assert not any(k.rsplit(".", 1)[-1] in ("residual", "gains", "memory") for k in dims)


def test_space_file_narrows_and_refuses_in_one_line(tmp_path: Path) -> None:
    good = tmp_path / "space.yaml"
    good.write_text("only: [param_sets.spiral.*]\nfreeze: [param_sets.spiral.drop_m]\n"
                    "ranges: {param_sets.spiral.max_radius_m: [0.002, 0.01]}\n")
    dims = {d.key: d for d in build_space(TREE, GAINS, os.fspath(good))}
    assert all(k.startswith("param_sets.spiral.") for k in dims)
    assert "param_sets.spiral.drop_m" not in dims
    assert (dims["param_sets.spiral.max_radius_m"].lo,
            dims["param_sets.spiral.max_radius_m"].hi) == (0.002, 0.01)
    for text, field in (("ranges: {param_sets.spiral.max_radius_m: [0.0, 0.5]}",
                         "ranges.param_sets.spiral.max_radius_m"),
                        ("only: [param_sets.spirl.*]", "only[0]"),
                        ("frieze: [gains.*]", "frieze")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text + "\n")
        with pytest.raises(ConfigError) as exc:
            build_space(TREE, GAINS, os.fspath(bad))
        msg = str(exc.value)
        assert "\n" not in msg and str(bad) in msg and field in msg


def test_overlay_writes_only_what_changed_and_applies_on_load() -> None:
    from bt_assembly.skills.loader import load_tree

    dims = build_space(TREE, GAINS)
    ov = overlay_of(dims, {"param_sets.engage.grace_s": 0.9, "nodes.EngageDirect.timeout_s":
                           2.5, "gains.engage.f_des.2": -5.0, "param_sets.probe.timeout_s": 9.0,
                           "conditions.aligned.max_lateral_force_n": 16.0}, GAINS)
    data = ov.as_data()
    assert data["tree"] == {"param_sets": {"engage": {"grace_s": 0.9}},
                            "nodes": {"EngageDirect": {"timeout_s": 2.5}},
                            "conditions": {"aligned": {"max_lateral_force_n": 16.0}}}
    assert data["gains"] == {"engage": {"f_des": [0.0, 0.0, -5.0, 0.0, 0.0, 0.0]}}
    tree = load_tree(TREE, overlay=ov)
    nodes = {n.name: n for n in tree.root.iterate()}
    assert nodes["EngageDirect"].params["timeout_s"] == 2.5
    graces = {n.name: n.params["grace_s"] for n in nodes.values()
              if type(n).__name__ == "Engage"}
    assert len(graces) > 2 and set(graces.values()) == {0.9}  # the tied set: every user
    aligned = [n for n in nodes.values() if type(n).__name__ == "Aligned"]
    assert aligned and all(n.params["max_lateral_force_n"] == 16.0 for n in aligned)
    from bt_assembly.control.gains import load_gains

    g = load_gains(GAINS, ov.gains, "x.yaml")
    assert float(g.gains["engage"].f_des[2]) == -5.0


def _adapted(tmp_path: Path, text: str) -> Path:
    folder = tmp_path / "skill"
    folder.mkdir(exist_ok=True)
    (folder / "overlay.yaml").write_text(textwrap.dedent(text))
    return folder


@pytest.mark.parametrize("text, field", [
    ("tree: {nodes: {EngageNowhere: {timeout_s: 2}}}\n", "tree.nodes.EngageNowhere"),
    ("tree: {param_sets: {probe: {max_rot_lead_rad: 0.9}}}\n",
     "tree.param_sets.probe.max_rot_lead_rad"),
    ("tree: {param_sets: {probe: {speed: 1}}}\n", "tree.param_sets.probe.speed"),
    ("gains: {engag: {kp_x: 10}}\n", "gains.engag"),
    ("tree: {param_set: {}}\n", "tree.param_set"),
    ("tree: {conditions: {aligned: {max_lateral_force_n: -1}}}\n",
     "tree.conditions.aligned.max_lateral_force_n"),
])
def test_a_refused_overlay_key_is_one_line_and_exit_2(tmp_path: Path, text: str, field: str,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    from bt_assembly.cli import main

    folder = _adapted(tmp_path, text)
    rc = main(["run", "--adapted", os.fspath(folder), "--policy", "none"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and field in err and "overlay.yaml" in err, err


def test_an_empty_overlay_gives_identical_records(tmp_path: Path) -> None:
    from bt_assembly.suites.evaluate import evaluate
    from bt_assembly.suites.suite import find_suite, load_suite

    folder = _adapted(tmp_path, "# nothing changed\n")
    suite = load_suite(find_suite("sanity"))
    res = evaluate(suite, controllers=["nominal", f"same=adapted:{folder}"],
                   scenarios=["straight"], episodes=2)
    rows = res.report["scenarios"][0]["results"]
    a, b = rows["nominal"]["per_episode"], rows["same"]["per_episode"]
    assert len(a) == len(b) == 2
    for ea, eb in zip(a, b, strict=True):
        ka = {k: v for k, v in ea.items() if k not in ("wall_s", "controller")}
        kb = {k: v for k, v in eb.items() if k not in ("wall_s", "controller")}
        assert ka == kb


# -- the study, on toy episodes: a planted better parameter ---------------------------------

PLANT = "param_sets.spiral.max_radius_m"


class ToyEpisodes:
    """Episodes of a toy row: success when the spiral's radius reaches 6 mm; time grows with
    the spiral's pitch away from 1 mm; the force is over the 40 N limit when the touch is
    faster than 10 mm/s."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.batches, self.stop_after = 0, stop_after

    def run(self, tasks: list) -> list[dict]:
        self.batches += 1
        if self.stop_after is not None and self.batches > self.stop_after:
            os.kill(os.getpid(), 9)  # a hard kill mid-trial
        out = []
        for t in tasks:
            data = (t.overlay or {}).get("data") or {}
            sets = data.get("tree", {}).get("param_sets", {})
            radius = sets.get("spiral", {}).get("max_radius_m", 0.004)
            pitch = sets.get("spiral", {}).get("pitch_m", 0.0008)
            ok = radius >= 0.006
            out.append({"seed": t.seed, "success": ok, "safe": True, "peak_force_n": 20.0,
                        "sim_time_s": 5.0 + 2000.0 * abs(pitch - 0.001) if ok else 30.0})
        return out


def _toy_row() -> Row:
    values = {"force_limit_n": 40.0, "time_budget_s": 30.0}
    return Row("toy.yaml", "toy", TREE, GAINS, values, list(range(5)), [100, 101])


def _toy_dims(tmp_path: Path) -> list:
    space = tmp_path / "space.yaml"
    space.write_text("only: [param_sets.spiral.max_radius_m, param_sets.spiral.pitch_m]\n"
                     "ranges: {param_sets.spiral.max_radius_m: [0.002, 0.01], "
                     "param_sets.spiral.pitch_m: [0.0004, 0.002]}\n")
    return build_space(TREE, GAINS, os.fspath(space))


def test_a_tiny_study_finds_the_planted_parameter(tmp_path: Path) -> None:
    dims = _toy_dims(tmp_path)
    study = open_study(os.fspath(tmp_path), "toy", {"row": "toy"}, seed=3)
    run_study(study, _toy_row(), dims, 16, ToyEpisodes())
    trials = completed(study)
    assert len(trials) == 16 and trials[0].user_attrs["nominal"]
    assert trials[0].values[0] == 1.0  # the nominal's 4 mm radius never succeeds
    best = best_feasible(study)
    assert best is not None and best.values[0] == 0.0
    assert best.params[PLANT] >= 0.006


def test_a_killed_study_resumes_and_counts_on(tmp_path: Path) -> None:
    script = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(REPO)!r}); sys.path.insert(0, {str(REPO / 'tests')!r})
        from pathlib import Path
        from test_adapt import ToyEpisodes, _toy_dims, _toy_row
        from bt_assembly.adapt.study import open_study, run_study
        tmp = Path({str(tmp_path)!r})
        study = open_study(str(tmp), "toy", {{"row": "toy"}}, seed=1)
        run_study(study, _toy_row(), _toy_dims(tmp), 5, ToyEpisodes(stop_after=2))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == -9, proc.stderr[-2000:]
    study = open_study(os.fspath(tmp_path), "toy", {"row": "toy"}, seed=1)
    assert len(completed(study)) == 2
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE", "FAIL"]
    run_study(study, _toy_row(), _toy_dims(tmp_path), 4, ToyEpisodes())
    numbers = [t.number for t in completed(study)]
    assert numbers == [0, 1, 3, 4]
    assert sum(1 for t in completed(study) if t.user_attrs["nominal"]) == 1
    with pytest.raises(ConfigError, match="another row"):
        open_study(os.fspath(tmp_path), "toy", {"row": "other"}, seed=1)


def test_suite_rows_declare_disjoint_tuning_and_heldout_seeds(tmp_path: Path) -> None:
    from bt_assembly.suites.suite import find_suite, load_suite

    sc = load_suite(find_suite("frontier")).scenarios[0]
    tun, held = sc.adapt_seeds(10, 50)
    assert tun[0] == 21000 and held[0] == 22000 and not set(tun) & set(held)
    bad = tmp_path / "s.yaml"
    bad.write_text("tuning_seeds: [1, 2, 3]\nheldout_seeds: [3, 4]\n"
                   "scenarios: {a: {}}\n")
    with pytest.raises(ConfigError, match="held-out seed 3 is also a tuning seed"):
        load_suite(os.fspath(bad))
    overlap = tmp_path / "o.yaml"
    overlap.write_text("tuning_seeds: {base: 10}\nheldout_seeds: {base: 15}\n"
                       "scenarios: {a: {}}\n")
    with pytest.raises(ConfigError, match="also a tuning seed"):
        load_suite(os.fspath(overlap)).scenarios[0].adapt_seeds(10, 5)


def _recs(successes: list[bool], peak: float = 20.0, time: float = 5.0,
          safe: bool = True) -> list[dict]:
    return [{"seed": i, "success": ok, "safe": safe, "peak_force_n": peak,
             "sim_time_s": time if ok else 30.0} for i, ok in enumerate(successes)]


def test_the_verdict_ships_only_a_measurable_win() -> None:
    from bt_assembly.adapt.study import metrics
    from bt_assembly.adapt.verdict import judge

    def verdict(nom: list[dict], arm: list[dict]) -> tuple[bool, str]:
        runs = {"nominal": nom, "stage1": arm}
        held = {k: metrics(r, 40.0, 30.0) for k, r in runs.items()}
        won, _, detail = judge(runs, held, 40.0)
        return won, detail["line"]

    half = [i % 2 == 0 for i in range(20)]
    assert verdict(_recs(half), _recs([True] * 20))[0]  # +0.5, interval above zero
    won, line = verdict(_recs(half), _recs(half))
    assert not won and line.startswith("not shipped: the adapted skill does not beat")
    # more successes, but over the force limit: not shipped
    won, line = verdict(_recs(half), _recs([True] * 20, peak=45.0))
    assert not won and "p95 peak force 45.0 N" in line
    # as many successes and measurably faster
    assert verdict(_recs([True] * 20, time=8.0), _recs([True] * 20, time=6.0))[0]
    # too few pairs to call it: not shipped
    assert not verdict(_recs([False] * 5), _recs([True] * 5))[0]


@pytest.mark.parametrize("folder", sorted(p.name for p in (REPO / "adapted").iterdir()
                                          if (p / "overlay.yaml").is_file()))
def test_shipped_adapted_skills_load_as_controllers(folder: str) -> None:
    import json

    from bt_assembly.suites.controllers import parse_controllers
    from bt_assembly.suites.evaluate import precheck
    from bt_assembly.suites.suite import find_suite, load_suite

    path = REPO / "adapted" / folder
    report = json.loads((path / "report.json").read_text())
    assert report["shipped"] is True  # nothing is shipped that did not win on held-out seeds
    assert not set(report["tuning_seeds"]) & set(report["heldout_seeds"])
    suite = load_suite(find_suite(report["suite"]))
    specs = precheck(suite, parse_controllers(f"x=adapted:{path}"))
    assert specs["x"][1].endswith("trees/assembly.yaml")


def test_adapt_that_cannot_beat_the_nominal_ships_nothing_and_exits_3(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On the sanity row the peg never needs the spiral, so no spiral setting can beat the
    nominal: adapt says so, writes its report and no overlay, and exits 3 (2 trials of 2
    episodes, about 10 s)."""
    import json

    from bt_assembly.cli import main

    space = tmp_path / "space.yaml"
    space.write_text("only: [param_sets.spiral.max_radius_m]\n")
    out = tmp_path / "out"
    (out).mkdir()
    (out / "overlay.yaml").write_text("{}\n")  # a stale adapted skill from an earlier run
    rc = main(["adapt", "--suite", "sanity", "--scenario", "straight", "--out", str(out),
               "--trials", "2", "--episodes", "2", "--heldout", "2", "--space", str(space),
               "--quiet"])
    text = capsys.readouterr().out
    assert rc == 3
    assert "not shipped: no feasible trial beat the nominal" in text
    assert not (out / "overlay.yaml").exists()
    rep = json.loads((out / "report.json").read_text())
    assert rep["shipped"] is False and rep["trials"] == 2 and rep["scenario"] == "straight"
    assert rep["tuning_seeds"] == [100, 101] and not set(rep["heldout_seeds"]) & {100, 101}
    assert (out / "pareto.png").is_file() and (out / "study.db").is_file()


def test_a_generalist_pools_rows_and_holds_each_row_to_its_own_limit() -> None:
    from bt_assembly.adapt.study import constraints, pooled
    from bt_assembly.adapt.verdict import judge

    a = Row("s.yaml", "a", TREE, GAINS, {"force_limit_n": 40.0, "time_budget_s": 30.0},
            [1, 2], [9])
    b = Row("s.yaml", "b", TREE, GAINS, {"force_limit_n": 10.0, "time_budget_s": 30.0},
            [1, 2], [9])
    recs = ([{**r, "scenario": "a"} for r in _recs([True, True], peak=30.0)]
            + [{**r, "scenario": "b"} for r in _recs([True, False], peak=12.0)])
    m = pooled([a, b], recs)
    assert (m["episodes"], m["successes"], m["failure_rate"]) == (4, 3, 0.25)
    # row a is within its 40 N at 30 N, row b over its 10 N at 12 N: b decides
    assert (m["p95_peak_force_n"], m["force_limit_n"]) == (12.0, 10.0)
    assert constraints(m)[1] == 2.0 and m["per_row"]["b"]["successes"] == 1
    # seeds repeat across rows: the verdict pairs the episodes by position
    many = [{**r, "scenario": "a"} for r in _recs([i % 2 == 0 for i in range(12)])]
    many += [{**r, "scenario": "b"} for r in _recs([i % 2 == 0 for i in range(12)])]
    better = [{**r, "success": True, "sim_time_s": 5.0} for r in many]
    runs = {"nominal": many, "stage1": better}
    held = {k: pooled([a, b], v) for k, v in runs.items()}
    held["stage1"]["p95_peak_force_n"] = 9.0  # within both limits
    won, _, detail = judge(runs, held)
    assert won and detail["arms"]["stage1"]["success_delta"]["pairs"] == 24
