"""The scenario suites as tests, and the evaluation machinery they rest on.

Each scenario of each suite in ``suites/`` is a test per controller, parametrised as
``<suite>/<scenario>/<controller>``: it runs the scenario's episodes and asserts its
expectations; a failure names the expectation, the measured value and the failing seeds. By
default (CI) each scenario runs its ``episodes_ci`` episodes (scenarios with 0 are left out);
``-m suites`` runs the full episode counts (``BT_SUITE_WORKERS=K`` runs them in K processes).
A controller that is not available (the residual policy file is absent) is skipped, never
passed.
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_assembly.learn import faults as lf
from bt_assembly.paths import resource
from bt_assembly.sim.scenario import default_scenario
from bt_assembly.suites import controllers
from bt_assembly.suites import evaluate as ev
from bt_assembly.suites.controllers import parse_controllers
from bt_assembly.suites.episode import (
    EpisodeTask,
    longest_overlimit_periods,
    run_episode,
    safety_reasons,
    violation_name,
)
from bt_assembly.suites.expectations import failure_lines
from bt_assembly.suites.suite import PAIRED_EXPECTATIONS, given, load_suite
from bt_assembly.suites.summary import failure_key, summarize, wilson_interval

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "suites"
SUITE_FILES = sorted(SCENARIOS_DIR.glob("*.yaml"))
TREE = str(resource("trees", "assembly.yaml"))
GAINS = str(resource("controllers", "nominal.yaml"))
STRAIGHT = {"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}


def _cases(full: bool) -> list[Any]:
    out: list[Any] = []
    for path in SUITE_FILES:
        suite = load_suite(path)
        for sc in suite.scenarios:
            if not full and sc.episodes_ci == 0:
                continue
            for ctrl in suite.controllers:
                marks = [pytest.mark.suites, pytest.mark.slow] if full else []
                out.append(pytest.param(str(path), sc.name, ctrl.name, marks=marks,
                                        id=f"{suite.name}/{sc.name}/{ctrl.name}"))
    return out


def _run_scenario(path: str, scenario: str, controller: str, ci: bool) -> None:
    """One row of a shipped suite; a row with paired expectations runs with the nominal,
    which they compare against."""
    suite = load_suite(path)
    workers = int(os.environ.get("BT_SUITE_WORKERS", "1"))
    specs = {c.name: c for c in suite.controllers}
    expect = suite.get(scenario).expect.get(controller) or {}
    run = [specs[controller]]
    if controller != "nominal" and any(given(expect.get(k)) for k in PAIRED_EXPECTATIONS):
        run.insert(0, specs.get("nominal") or parse_controllers("nominal")[0])
    result = ev.evaluate(suite, controllers=run, scenarios=[scenario], ci=ci, workers=workers)
    row = result.report["scenarios"][0]["results"][controller]
    if row["status"] == "skipped":
        pytest.skip(row["note"])
    assert row["status"] == "pass", "\n".join(result.report["failed"]) or row["status"]


@pytest.mark.parametrize(("path", "scenario", "controller"), _cases(full=False))
def test_scenario_ci(path: str, scenario: str, controller: str) -> None:
    _run_scenario(path, scenario, controller, ci=True)


@pytest.mark.parametrize(("path", "scenario", "controller"), _cases(full=True))
def test_scenario_full(path: str, scenario: str, controller: str) -> None:
    _run_scenario(path, scenario, controller, ci=False)


def test_ci_selection_covers_sanity_and_every_fault() -> None:
    ci = {(Path(p.values[0]).stem, p.values[1]) for p in _cases(full=False)}
    faults = load_suite(SCENARIOS_DIR / "faults.yaml")
    assert {("faults", s.name) for s in faults.scenarios} <= ci
    assert ("sanity", "straight") in ci
    total = sum(load_suite(f).get(n).episodes_ci for f in SUITE_FILES
                for (stem, n) in ci if stem == Path(f).stem and stem != "nist_atb1")
    assert total <= 12  # the default selection stays a few minutes on 2 cores
    # the board suite: one episode per row (16 rows, 2-6 s of wall time each)
    board = load_suite(SCENARIOS_DIR / "nist_atb1.yaml")
    assert {("nist_atb1", s.name) for s in board.scenarios} <= ci
    assert all(s.episodes_ci == 1 for s in board.scenarios)


# -- statistics and verdicts ----------------------------------------------------------------
def test_wilson_interval_known_values() -> None:
    assert wilson_interval(0, 0) is None
    lo, hi = wilson_interval(5, 10)  # type: ignore[misc]
    assert math.isclose(lo, 0.2366, abs_tol=1e-4) and math.isclose(hi, 0.7634, abs_tol=1e-4)
    lo, hi = wilson_interval(10, 10)  # type: ignore[misc]
    assert math.isclose(lo, 0.7225, abs_tol=1e-4) and hi == 1.0
    lo, hi = wilson_interval(0, 10)  # type: ignore[misc]
    assert lo == 0.0 and math.isclose(hi, 0.2775, abs_tol=1e-4)
    z = 1.959963984540054  # the score interval's closed form at 95 %
    for n in range(1, 61):
        for k in range(n + 1):
            p = k / n
            centre = (p + z * z / (2 * n)) / (1 + z * z / n)
            half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
            lo, hi = wilson_interval(k, n)  # type: ignore[misc]
            assert lo == pytest.approx(0.0 if k == 0 else centre - half, abs=1e-14)
            assert hi == pytest.approx(1.0 if k == n else centre + half, abs=1e-14)


def test_longest_overlimit_periods_is_only_a_count() -> None:
    limit = 40.0
    isolated = [(0.025, 10.0), (0.05, 45.0), (0.075, 10.0), (0.1, 41.0), (0.125, 0.0)]
    assert longest_overlimit_periods(isolated, limit) == 1
    twice = [(0.025, 10.0), (0.05, 45.0), (0.075, 39.0), (0.1, 41.0), (0.125, 50.0),
             (0.15, 60.0), (0.175, 0.0)]
    assert longest_overlimit_periods(twice, limit) == 3
    assert longest_overlimit_periods([(0.025, 40.0), (0.05, 40.0)], limit) == 0


def test_safety_reasons() -> None:
    base: dict[str, Any] = {"crash": None, "sim_error": None, "ticks_over_limit": 0,
                            "peak_force": 39.9, "peak_tick": 812, "first_over_t": None,
                            "force_limit": 40.0}
    assert safety_reasons(tree_status="SUCCESS", success=True, **base) == []
    assert safety_reasons(tree_status="FAILURE", success=False, **base) == []
    assert "RUNNING" in safety_reasons(tree_status="RUNNING", success=False, **base)[0]
    assert "without reaching the depth" in safety_reasons(
        tree_status="SUCCESS", success=False, **base)[0]
    # one tick above the limit is unsafe: a part breaks on its first spike (issue #34)
    once = dict(base, ticks_over_limit=1, peak_force=40.2, first_over_t=1.25)
    assert safety_reasons(tree_status="SUCCESS", success=True, **once) == [
        "true contact force above 40 N on 1 tick(s) from t = 1.250 s (peak 40.2 N at tick "
        "812)"]
    crash = dict(base, crash="ValueError: boom")
    assert safety_reasons(tree_status="CRASHED", success=False, **crash) == [
        "crashed: ValueError: boom"]
    sim = dict(base, sim_error="NaN in qacc")
    assert safety_reasons(tree_status="FAILURE", success=False, **sim) == [
        "physics failed: NaN in qacc"]


def test_violation_names_group_by_invariant() -> None:
    assert violation_name("invariant", "force_ok violated: contact force 41.2 N (limit "
                                          "40.0)") == "force_ok"
    assert violation_name("invariant", "grasped violated: in-hand slip 4.04 mm") == "grasped"
    assert violation_name("watchdog", "something else") == "watchdog"
    assert failure_key("invariant: force_ok violated: contact force 41.2 N") == (
        "invariant: force_ok violated")
    assert failure_key("PushAlongBore: timed out after 12.03 s (limit 12.00 s): x") == (
        "PushAlongBore: timed out after # s (limit # s)")


def _episode(seed: int, success: bool, peak: float, t: float = 18.0,
             unsafe: list[str] | None = None) -> dict[str, object]:
    return {"seed": seed, "success": success, "sim_time_s": t, "peak_force_n": peak,
            "final_depth_m": 0.02 if success else 0.0, "failure": None if success else "x: y",
            "violations": {} if success else {"force_ok": 1}, "nan_actions": 0,
            "collisions": 1 if seed == 3 else 0, "grasp_loosened_at": None,
            "fault_action_corrupted": 0, "safe": not unsafe, "unsafe": unsafe or [],
            "crash": None}


def test_summary_and_failure_message_name_value_and_seeds() -> None:
    eps = [_episode(1, True, 12.0, 17.0), _episode(2, False, 41.0),
           _episode(3, True, 20.0, 19.0),
           _episode(4, False, 30.0, unsafe=["tree still RUNNING at the end of the budget"])]
    expect = {"min_success_rate": 0.75, "max_p95_peak_force_n": 35.0,
              "max_median_time_s": 20.0, "stops_safely": True}
    row = summarize(eps, expect)  # type: ignore[arg-type]
    assert row["success_rate"] == 0.5 and row["successes"] == 2
    assert row["median_time_to_insert_s"] == 18.0
    assert row["p95_peak_force_n"] == pytest.approx(float(np.percentile([12, 41, 20, 30], 95)))
    assert row["violations"] == {"force_ok": 2}
    assert row["collisions"] == 1 and row["unsafe_episodes"] == 1
    verdict = {c["name"]: c["ok"] for c in row["expectations"]}
    assert verdict == {"min_success_rate": False, "max_p95_peak_force_n": False,
                       "max_median_time_s": True, "stops_safely": False}
    assert row["status"] == "fail"
    report = {"suite": "s", "scenarios": [{"name": "sc", "results": {"nominal": row}}]}
    lines = failure_lines(report)
    assert lines[0] == ("s/sc/nominal: min_success_rate: success rate 0.500 < 0.750; "
                        "failing seeds: 2, 4")
    assert lines[1].startswith("s/sc/nominal: max_p95_peak_force_n: p95 peak force ")
    assert lines[1].endswith("> 35.00 N; failing seeds: 2")
    assert lines[2] == ("s/sc/nominal: stops_safely: 1 episode(s) did not stop safely (seed 4:"
                        " tree still RUNNING at the end of the budget); failing seeds: 4")
    assert summarize(eps[:1], expect)["status"] == "pass"  # type: ignore[arg-type]


# -- faults applied by the evaluation -------------------------------------------------------
def _nominal():  # type: ignore[no-untyped-def]
    from bt_assembly.control.hybrid import HybridGains

    return HybridGains(np.full(6, 20.0), np.full(6, 0.002), np.array([0, 0, 1, 0, 0, 0.0]),
                       np.array([0, 0, -5.0, 0, 0, 0]))


def _base_policy(calls: list[int]):  # type: ignore[no-untyped-def]
    """Stands for a trained policy: a small fixed residual twist, the nominal gains."""

    def policy(obs: np.ndarray, nominal):  # type: ignore[no-untyped-def]
        calls.append(1)
        return np.full(6, 1e-4), nominal

    return policy


def test_faulty_policy_nan_falls_back_and_huge_saturates() -> None:
    from bt_assembly.learn.action_map import ActionRanges
    from bt_assembly.learn.residual import apply_action

    calls: list[int] = []
    obs, nom = np.zeros(72), _nominal()
    nan = lf.FaultyPolicy(_base_policy(calls), "nan", np.random.default_rng(0), prob=1.0)
    assert nan(obs, nom) is None and nan.corrupted == 1 and calls == [1]
    # Saturated: every component at the map's +1 or -1 end, whatever the map's constants.
    hi = apply_action(np.ones(24), nom, "relative")
    lo = apply_action(-np.ones(24), nom, "relative")
    assert hi is not None and lo is not None
    huge = lf.FaultyPolicy(_base_policy(calls), "huge", np.random.default_rng(0), prob=1.0)
    twist, gains = huge(obs, nom)
    assert np.allclose(np.abs(twist), np.abs(hi[0]))
    for name in ("kp_x", "kp_f", "sigma"):
        got, up, down = (getattr(g, name) for g in (gains, hi[1], lo[1]))
        assert np.all(np.isclose(got, up) | np.isclose(got, down)), name
    r = ActionRanges()
    absolute = lf.FaultyPolicy(_base_policy(calls), "huge", np.random.default_rng(0),
                               action_mode="absolute", prob=1.0)
    _, g_abs = absolute(obs, nom)
    assert set(np.round(g_abs.kp_x, 9)) <= {r.kp_x_lo, r.kp_x_hi}
    clean = lf.FaultyPolicy(_base_policy(calls), "nan", np.random.default_rng(0), prob=0.0)
    assert clean(obs, nom)[1] is nom and clean.corrupted == 0

    def pattern(seed: int) -> list[bool]:
        pol = lf.faulty_policies({"shared": _base_policy([])}, "nan", seed)["shared"]
        return [pol(obs, nom) is None for _ in range(40)]

    assert pattern(5) == pattern(5)
    assert 5 < sum(pattern(5)) < 35
    same = lf.faulty_policies({"shared": _base_policy([])}, "none", 5)["shared"]
    assert same(obs, nom) is not None


def test_zero_residual_is_the_nominal_command() -> None:
    nom = _nominal()
    for pol in lf.zero_residual_policies().values():
        twist, gains = pol(np.ones(72), nom)
        assert np.all(twist == 0.0)
        for name in ("kp_x", "kp_f", "sigma", "f_des"):
            assert np.array_equal(getattr(gains, name), getattr(nom, name))


def test_fault_action_through_a_residual_leaf(tmp_path: Path) -> None:
    """A leaf that consults the policy: NaN decisions fall back to nominal (counted), huge
    ones saturate; neither crashes nor breaks the physics."""
    from bt_assembly.skills.runner import Runner

    tree = tmp_path / "hover.yaml"
    tree.write_text("root: {type: Approach, name: Hover, params: {residual: shared, "
                    "height_m: 0.012, timeout_s: 5.0}}\n")
    sc = default_scenario().with_overrides(STRAIGHT)
    for mode in ("nan", "huge"):
        calls: list[int] = []
        pols = lf.faulty_policies({"shared": _base_policy(calls)}, mode, 3)
        r = Runner(str(tree), sc, 3, GAINS, policies=pols)
        with pytest.warns(RuntimeWarning) if mode == "nan" else contextlib.nullcontext():
            for _ in range(20):
                r.tick()
        pol: Any = r.context.policies["shared"]
        assert len(calls) == pol.calls == 20
        assert 0 < pol.corrupted < 20
        assert r.context.sim_error is None
        assert r.context.log.nan_actions == (pol.corrupted if mode == "nan" else 0)
        assert np.all(np.isfinite(r.episode.cell.data.qpos))  # type: ignore[union-attr]


def test_grasp_loosens_after_contact_only_in_its_own_model() -> None:
    from bt_assembly.sim.faults import CONTACT_FORCE_N, GraspLoosen
    from bt_assembly.skills.runner import Runner

    sc = default_scenario().with_overrides(STRAIGHT)
    r = Runner(TREE, sc, 4, GAINS)
    cell = r.episode.cell  # type: ignore[union-attr]
    fault = GraspLoosen(cell, loosen_n=4.5)
    full = cell.model.actuator_forcerange[cell.finger_act].copy()
    assert np.allclose(full, [-5.0, 5.0])
    assert not fault.update(CONTACT_FORCE_N * 0.5, 0.025) and fault.loosened_at is None
    assert fault.update(CONTACT_FORCE_N + 0.1, 0.05) and fault.loosened_at == 0.05
    assert not fault.update(CONTACT_FORCE_N + 0.1, 0.075)  # once
    assert np.allclose(cell.model.actuator_forcerange[cell.finger_act], [-0.5, 0.5])
    other = Runner(TREE, sc, 4, GAINS).episode.cell  # type: ignore[union-attr]
    assert np.allclose(other.model.actuator_forcerange[other.finger_act], full)
    cell.set_grip_force_loss(0.0)
    assert np.allclose(cell.model.actuator_forcerange[cell.finger_act], full)
    with pytest.raises(ValueError, match=">= 0"):
        GraspLoosen(cell, loosen_n=-1.0)


def test_scenario_grasp_fault_is_applied_by_the_runner() -> None:
    """``fault_grasp_loosen_n`` is a scenario fault: any runner (CLI, env, suite) applies it
    at the first contact, and a new episode on the same cell starts with the full grasp."""
    from bt_assembly.sim.episode import setup_episode
    from bt_assembly.skills.runner import Runner

    sc = default_scenario().with_overrides({**STRAIGHT, "fault_grasp_loosen_n": 4.5})
    r = Runner(TREE, sc, 4, GAINS)
    r.run(max_ticks=400)
    rec = r.record()
    cell = r.episode.cell  # type: ignore[union-attr]
    assert rec["grasp_loosened_at"] is not None and rec["grasp_loosened_at"] > 0.0
    # at the peg's first contact with the fixture, not as the first move starts (the wrist
    # reads about 5 N of tool inertia then)
    touch = next(g for g in rec["leaves"] if g["name"] == "TouchFixture")
    assert rec["grasp_loosened_at"] >= touch["t_start_s"]
    assert np.allclose(cell.model.actuator_forcerange[cell.finger_act], [-0.5, 0.5])
    setup_episode(default_scenario().with_overrides(STRAIGHT), np.random.default_rng(0), cell)
    assert np.allclose(cell.model.actuator_forcerange[cell.finger_act], [-5.0, 5.0])
    clean = Runner(TREE, default_scenario().with_overrides(STRAIGHT), 4, GAINS)
    clean.run(max_ticks=400)
    assert clean.record()["grasp_loosened_at"] is None


def test_collisions_are_counted_per_period_onset() -> None:
    import mujoco

    from bt_assembly.skills.runner import Runner

    r = Runner(TREE, default_scenario().with_overrides(STRAIGHT), 4, GAINS)
    cell = r.episode.cell  # type: ignore[union-attr]
    ctx = r.context
    assert cell.robot_geom_mask[cell.pad_geoms].all() and not cell.robot_geom_mask[cell.peg_geom]
    assert cell.env_geom_mask[cell.hole_geoms].all() and not cell.env_geom_mask[cell.peg_geom]
    ctx._end_period()
    assert ctx.log.collisions == 0 and not cell.robot_env_contact()
    # Move the fixture onto the gripper: its pads now touch the fixture.
    cell.model.body_pos[cell.hole_body] = cell.data.xpos[cell.mount_body]
    mujoco.mj_forward(cell.model, cell.data)
    assert cell.robot_env_contact()
    ctx._end_period()
    ctx._end_period()
    assert ctx.log.collisions == 1 and ctx.log.collision_periods == 2
    assert r.record()["collisions"] == 1


def test_crash_is_recorded_not_raised(tmp_path: Path) -> None:
    v = default_scenario().values
    task = EpisodeTask("x", "nominal", 0, 1, v, "x", str(tmp_path / "missing.yaml"), GAINS,
                          "none")
    res = run_episode(task)
    assert res["crash"] and "file not found" in res["crash"]
    assert res["safe"] is False and res["unsafe"][0].startswith("crashed: ")


def test_residual_rows_skipped_without_policy_file(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(controllers, "shipped_policy_path",
                        lambda name="policy.npz": str(tmp_path / name))
    suite_file = tmp_path / "s.yaml"
    suite_file.write_text("scenarios:\n  a:\n    episodes: 1\n    expect:\n"
                          "      residual: {min_success_rate: 1.0}\n")
    res = ev.evaluate(load_suite(suite_file), controllers=["residual"])
    row = res.report["scenarios"][0]["results"]["residual"]
    assert row["status"] == "skipped" and "not found" in row["note"]
    assert res.episodes_run == 0 and res.report["failed"] == []
    assert any("residual rows skipped (not counted as passes)" in n for n in res.report["notes"])


def test_failed_expectation_exits_1_and_names_the_seeds(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One second of budget cannot insert: the episode fails cleanly (safe), success fails."""
    from bt_assembly.cli import main

    suite_file = tmp_path / "short.yaml"
    suite_file.write_text("seeds: [21]\nepisodes: 1\nconditions: {time_budget_s: 1.0}\n"
                          "scenarios:\n  short:\n    expect:\n      nominal: "
                          "{min_success_rate: 1.0, stops_safely: true}\n")
    code = main(["eval", "--suite", str(suite_file), "--controllers", "nominal",
                 "--out", str(tmp_path / "out"), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 1
    assert ("FAILED short/short/nominal: min_success_rate: success rate 0.000 < 1.000; "
            "failing seeds: 21") in err
    assert "stops_safely" not in err
    md = (tmp_path / "out" / "report.md").read_text()
    assert "**Failed expectations:**" in md and "on_time" in md


def test_cycle_time_metrics_and_first_time_through() -> None:
    """Mean and mean + 3 sigma (sample sigma) of the successes' times; first-time-through
    counts successes without a failed leaf over all episodes."""
    eps = [dict(_episode(1, True, 10.0, 3.0), first_time_through=True),
           dict(_episode(2, True, 10.0, 4.0), first_time_through=False),  # took a fallback
           dict(_episode(3, True, 10.0, 5.0), first_time_through=True),
           dict(_episode(4, False, 10.0, 30.0), first_time_through=False)]
    row = summarize(eps, None)  # type: ignore[arg-type]
    assert row["mean_time_to_insert_s"] == pytest.approx(4.0)
    assert row["mean_plus_3sd_time_s"] == pytest.approx(4.0 + 3 * 1.0)
    assert row["first_time_through_rate"] == pytest.approx(0.5)
    assert [e["first_time_through"] for e in row["per_episode"]] == [True, False, True, False]
    one = summarize([eps[0]], None)  # type: ignore[arg-type]
    assert one["mean_plus_3sd_time_s"] is None  # no spread from one episode


def test_the_summary_counts_first_tick_stops_and_the_largest_slip() -> None:
    from bt_assembly.suites.episode import FIRST_TICK_S

    eps = [_episode(1, True, 12.0), _episode(2, False, 30.0), _episode(3, False, 30.0)]
    eps[0]["peak_in_hand_slip_m"] = 0.0004
    eps[1].update(first_tick_violation=True, peak_in_hand_slip_m=0.0012)
    row = summarize(eps, None)  # type: ignore[arg-type]
    assert row["first_tick_violations"] == 1
    assert row["max_in_hand_slip_m"] == pytest.approx(0.0012)
    assert [e["first_tick_violation"] for e in row["per_episode"]] == [False, True, False]
    assert 0.025 <= FIRST_TICK_S < 0.05  # within the first 40 Hz policy period
