"""Paired comparison of controllers on the same seeds, declared ``NAME=POLICY[@TREE]``
controllers, and the check that a policy set covers its tree's residual leaves.

Most tests use hand-made episode rows or stop before an episode would run (the simulation
entry points are replaced by stubs that fail the test when reached); one small evaluation (two
seeds, two controllers) runs for real to check the ``paired`` block of the report.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.paths import resource, resource_root
from bt_assembly.sim.scenario import default_scenario
from bt_assembly.skills import runner as runner_mod
from bt_assembly.skills.actions import check_policy_keys, residual_leaves
from bt_assembly.skills.loader import load_tree
from bt_assembly.suites import evaluate as ev
from bt_assembly.suites.controllers import (
    ControllerSpec,
    parse_controllers,
    per_skill_tree_path,
)
from bt_assembly.suites.expectations import check_paired_expectations, failure_lines
from bt_assembly.suites.paired import (
    MIN_PAIRS,
    bootstrap_mean_ci,
    paired_comparison,
    sign_test_p,
    summary_line,
)
from bt_assembly.suites.suite import load_suite

SHARED_TREE = os.fspath(resource("trees", "assembly.yaml"))
PER_SKILL_TREE = os.fspath(resource("trees", "per_skill", "assembly.yaml"))
INSERT_NPZ = os.fspath(resource("policies", "shipped", "insert.npz"))
PER_SKILL_YAML = os.fspath(resource("policies", "shipped", "per_skill.yaml"))
GAINS = os.fspath(resource("controllers", "nominal.yaml"))

STRAIGHT = ("conditions:\n  tilt_alpha_rad: 0.0\n  tilt_beta_rad: 0.0\n  start_offset_m: 0.0\n"
            "  detector_pos_err_m: 0.0\n  detector_yaw_err_rad: 0.0\n")


class Reached(Exception):
    """Raised by a stub where the code under test must not (or must) arrive."""


def _ep(seed: int, success: bool = True, peak: float = 20.0, t: float = 14.0) -> dict[str, Any]:
    return {"seed": seed, "success": success, "peak_force_n": peak, "sim_time_s": t}


# --- sign test and bootstrap -------------------------------------------------------------


@pytest.mark.parametrize(("k", "n", "p"), [
    (0, 5, 2 / 32), (5, 5, 2 / 32), (0, 6, 2 / 64), (1, 5, 12 / 32), (2, 6, 44 / 64),
    (2, 4, 1.0), (3, 6, 1.0), (0, 1, 1.0), (0, 0, 1.0)])
def test_sign_test_known_values(k: int, n: int, p: float) -> None:
    """Two-sided exact binomial p at 1/2: 2 * P(X <= min(k, n-k)), capped at 1; 1 for n=0."""
    assert sign_test_p(k, n) == pytest.approx(p, abs=1e-12)


@pytest.mark.parametrize(("k", "n"), [(-1, 3), (4, 3), (0, -1), (1, 0)])
def test_sign_test_rejects_bad_counts(k: int, n: int) -> None:
    """k outside [0, n] or a negative n is a ValueError, not a probability."""
    with pytest.raises(ValueError, match="0 <= k <= n"):
        sign_test_p(k, n)


def test_bootstrap_interval_contains_mean_and_is_deterministic() -> None:
    """The percentile interval brackets the sample mean, is a proper interval for spread
    data, and the same Generator seed gives the same interval (another seed need not)."""
    diffs = [0.8, -1.3, 0.2, 2.1, -0.4, 0.9, -0.7, 1.5, 0.1, -0.2]
    lo, hi = bootstrap_mean_ci(diffs, np.random.default_rng(3))
    assert lo < float(np.mean(diffs)) < hi
    assert min(diffs) < lo and hi < max(diffs)
    assert bootstrap_mean_ci(diffs, np.random.default_rng(3)) == (lo, hi)
    assert bootstrap_mean_ci(diffs, np.random.default_rng(4)) != (lo, hi)
    wide = bootstrap_mean_ci(diffs, np.random.default_rng(3), level=0.99)
    assert wide[0] <= lo and hi <= wide[1]


def test_bootstrap_constant_shift_is_a_point_interval() -> None:
    """Every resample of a constant shift has the same mean: the interval is that point."""
    assert bootstrap_mean_ci([-0.5] * 12, np.random.default_rng(0)) == pytest.approx(
        (-0.5, -0.5))
    assert bootstrap_mean_ci([2.0], np.random.default_rng(0), n_boot=5) == (2.0, 2.0)


def test_sign_test_is_the_binomial_tail() -> None:
    """The two-sided binomial test at 1/2 is twice the smaller tail, capped at 1."""
    for n in range(1, 61):
        for k in range(n + 1):
            tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1)) / 2.0 ** n
            assert sign_test_p(k, n) == pytest.approx(min(1.0, 2.0 * tail), rel=1e-12)


def test_bootstrap_is_the_percentile_of_resampled_means() -> None:
    """The interval ends are the quantiles of the means of ``rng.integers(0, n, (n_boot, n))``
    resamples, drawn from the generator given (seeded: the same draws as scipy makes)."""
    data = np.random.default_rng(11)
    for n, n_boot, level in ((2, 50, 0.95), (10, 2000, 0.95), (37, 999, 0.9), (5, 7, 0.99)):
        d = data.normal(0.0, 2.0, n)
        lo, hi = bootstrap_mean_ci(d, np.random.default_rng(n), n_boot, level)
        means = d[np.random.default_rng(n).integers(0, n, (n_boot, n))].mean(axis=1)
        a = (1.0 - level) / 2.0
        assert (lo, hi) == pytest.approx((np.quantile(means, a), np.quantile(means, 1 - a)),
                                         rel=1e-12, abs=1e-12)


def test_bootstrap_rejects_empty_input_and_bad_n_boot() -> None:
    """No differences, or fewer than one resample, is a ValueError."""
    with pytest.raises(ValueError, match="no differences"):
        bootstrap_mean_ci([], np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_boot"):
        bootstrap_mean_ci([1.0], np.random.default_rng(0), n_boot=0)


# --- paired_comparison -------------------------------------------------------------------


def test_pairs_by_seed_not_by_position() -> None:
    """The other controller's rows in reverse order, plus seeds the baseline lacks (and the
    baseline with a seed the other lacks), give the same pairs as the aligned lists."""
    base = [_ep(s, peak=10.0 + s) for s in range(5)]
    other = [_ep(s, peak=10.0 + s - 0.5 * s) for s in range(5)]
    aligned = paired_comparison(base, other)
    shuffled = paired_comparison(base + [_ep(99, peak=0.0)],
                                 list(reversed(other)) + [_ep(50, peak=500.0), _ep(51)])
    assert aligned["episodes"] == shuffled["episodes"] == 5
    assert aligned["peak_force_delta_n"] == shuffled["peak_force_delta_n"]
    assert aligned["peak_force_delta_n"]["mean"] == pytest.approx(-0.5 * np.mean(range(5)))
    assert aligned["peak_force_delta_n"]["lower"] == 4
    assert aligned["peak_force_delta_n"]["equal"] == 1  # seed 0: no change


def test_success_counts_and_sign_test() -> None:
    """The four outcome counts of the pairs, and the sign test on the discordant ones."""
    outcomes = [(True, True)] * 3 + [(True, False)] + [(False, True)] * 5 + [(False, False)] * 2
    base = [_ep(i, success=b) for i, (b, _) in enumerate(outcomes)]
    other = [_ep(i, success=o) for i, (_, o) in enumerate(outcomes)]
    s = paired_comparison(base, other)["success"]
    assert (s["both"], s["only_baseline"], s["only_this"], s["neither"]) == (3, 1, 5, 2)
    assert s["sign_test_p"] == pytest.approx(round(sign_test_p(5, 6), 4))  # 14/64
    assert s["measurable"] is False
    six = paired_comparison([_ep(i, success=False) for i in range(6)],
                            [_ep(i, success=True) for i in range(6)])["success"]
    assert (six["only_this"], six["only_baseline"]) == (6, 0)
    assert six["sign_test_p"] == pytest.approx(0.0312, abs=1e-4) and six["measurable"] is True


def test_consistent_force_drop_is_measurable_and_lower() -> None:
    """A -1 N shift on every one of 20 seeds (baseline peaks spread 12-25 N) is measurable,
    called 'lower' in the summary, and leaves the equal-time pairs unchanged."""
    rng = np.random.default_rng(7)
    peaks = rng.uniform(12.0, 25.0, 20)
    base = [_ep(100 + i, peak=float(p)) for i, p in enumerate(peaks)]
    other = [_ep(100 + i, peak=float(p) - 1.0) for i, p in enumerate(peaks)]
    cmp = paired_comparison(base, other)
    f = cmp["peak_force_delta_n"]
    assert f["episodes"] == 20 and f["mean"] == pytest.approx(-1.0)
    assert f["ci95"] == pytest.approx([-1.0, -1.0], abs=1e-4)
    assert (f["lower"], f["higher"], f["equal"]) == (20, 0, 0)
    assert f["measurable"] is True
    assert cmp["time_delta_s"]["measurable"] is False and cmp["time_delta_s"]["equal"] == 20
    assert cmp["summary"] == summary_line(cmp)
    assert "peak force lower (-1.000 N" in cmp["summary"]
    assert "vs nominal on 20 seeds" in cmp["summary"]
    higher = paired_comparison(base, [_ep(100 + i, peak=float(p) + 1.0)
                                      for i, p in enumerate(peaks)], against="residual")
    assert "peak force higher (+1.000 N" in higher["summary"]
    assert higher["summary"].startswith("vs residual on 20 seeds")


def test_zero_mean_noise_on_few_seeds_is_not_measurable() -> None:
    """Differences of both signs averaging zero on six seeds: the interval straddles 0."""
    base = [_ep(i, peak=20.0) for i in range(6)]
    other = [_ep(i, peak=20.0 + d) for i, d in enumerate([0.3, -0.3, 0.2, -0.2, 0.1, -0.1])]
    cmp = paired_comparison(base, other)
    f = cmp["peak_force_delta_n"]
    assert f["mean"] == pytest.approx(0.0, abs=1e-9)
    assert f["ci95"][0] < 0.0 < f["ci95"][1]
    assert f["measurable"] is False and (f["lower"], f["higher"]) == (3, 3)
    assert "peak force no measurable change" in cmp["summary"]
    assert paired_comparison(base, other, seed=5) == paired_comparison(base, other, seed=5)


def test_time_delta_only_over_seeds_where_both_succeeded() -> None:
    """A failure's time (the budget) on either side is left out of the time difference."""
    base = [_ep(0, t=10.0), _ep(1, t=10.0), _ep(2, success=False, t=30.0), _ep(3, t=12.0)]
    other = [_ep(0, t=9.0), _ep(1, t=9.5), _ep(2, t=11.0), _ep(3, success=False, t=30.0)]
    cmp = paired_comparison(base, other)
    t = cmp["time_delta_s"]
    assert t["episodes"] == 2
    assert t["mean"] == pytest.approx(-0.75)
    assert t["lower"] == 2
    assert cmp["peak_force_delta_n"]["episodes"] == 4
    none = paired_comparison([_ep(0, success=False)], [_ep(0)])
    assert none["time_delta_s"]["episodes"] == 0 and none["time_delta_s"]["mean"] is None
    assert "time to insert no pairs for s" in none["summary"]


# --- controller specs --------------------------------------------------------------------


def test_custom_controller_spec_round_trip(monkeypatch: pytest.MonkeyPatch,
                                           tmp_path: Path) -> None:
    """Relative paths are taken under ``base`` (default: the working directory) and come back
    absolute; name, policy and tree split off again; built-ins pass through."""
    monkeypatch.chdir(tmp_path)
    rel = "mine=policies/shipped/insert.npz@trees/per_skill/assembly.yaml"
    out = parse_controllers(f"nominal, {rel}, per_skill", base=resource_root())
    policy = os.fspath(Path(INSERT_NPZ).resolve())
    tree = os.fspath(Path(PER_SKILL_TREE).resolve())
    assert out == (ControllerSpec("nominal"), ControllerSpec("mine", policy, tree),
                   ControllerSpec("per_skill"))
    assert [c.name for c in out] == ["nominal", "mine", "per_skill"]
    assert str(out[1]) == f"mine={policy}@{tree}" and str(out[0]) == "nominal"
    assert parse_controllers(out) == out  # parsed specs pass through
    assert parse_controllers([str(c) for c in out]) == out  # absolute text round-trips
    monkeypatch.chdir(resource_root())
    only = parse_controllers(["ins=policies/shipped/insert.npz"])
    assert only == (ControllerSpec("ins", policy, None),)
    assert Path(only[0].policy or "").is_absolute()


def test_an_at_sign_in_a_path_is_not_a_tree(tmp_path: Path) -> None:
    """``@`` separates POLICY from TREE only when the whole text is not a file: paths such as
    a CI workspace ``proj@2`` keep working, with and without a tree."""
    ws = tmp_path / "proj@2"
    ws.mkdir()
    pol = ws / "p.npz"
    pol.write_bytes(Path(INSERT_NPZ).read_bytes())
    (spec,) = parse_controllers("mine=p.npz", base=ws)
    assert spec == ControllerSpec("mine", os.fspath(pol.resolve()), None)
    (spec,) = parse_controllers(f"mine={pol}@{PER_SKILL_TREE}")
    assert spec.policy == os.fspath(pol.resolve())
    assert spec.tree == os.fspath(Path(PER_SKILL_TREE).resolve())
    assert parse_controllers([str(spec)]) == (spec,)
    tree = ws / "t.yaml"  # an '@' in both paths: the split with a file on each side wins
    tree.write_text(Path(PER_SKILL_TREE).read_text())
    (both,) = parse_controllers(f"mine={pol}@{tree}")
    assert (both.policy, both.tree) == (os.fspath(pol.resolve()), os.fspath(tree.resolve()))
    assert parse_controllers([str(both)]) == (both,)


@pytest.mark.parametrize(("spec", "fragment"), [
    ("mine=policies/shipped/nope.npz", "mine: file not found: "),
    ("mine=policies/shipped/insert.npz@trees/nope.yaml", "mine tree: file not found: "),
    ("mine=", "mine: empty path"),
    ("residual=policies/shipped/insert.npz", "'residual' is a built-in controller"),
    ("nominal=policies/shipped/insert.npz", "'nominal' is a built-in controller"),
    ("my ctrl=policies/shipped/insert.npz", "letters, digits, '_' and '-' only"),
    ("=policies/shipped/insert.npz", "letters, digits, '_' and '-' only"),
    ("a=policies/shipped/insert.npz,a=policies/shipped/policy.npz", "named twice"),
    ("nominal,nominal", "named twice"),
    ("per-skill", "unknown controller 'per-skill' (did you mean 'per_skill'?)"),
    ("resdual", "unknown controller 'resdual' (did you mean 'residual'?)"),
])
def test_bad_controller_specs(spec: str, fragment: str) -> None:
    """Each malformed spec is a one-line ConfigError naming the field and the reason."""
    with pytest.raises(ConfigError) as info:
        parse_controllers(spec, base=resource_root())
    msg = str(info.value)
    assert fragment in msg and "\n" not in msg
    assert msg.startswith("--controllers: ")


def _suite_text(controllers: str, expect: str) -> str:
    return (f"suite: mine\ncontrollers: {controllers}\nepisodes: 1\n{STRAIGHT}scenarios:\n"
            f"  straight:\n    expect:\n{expect}")


def test_suite_declares_a_controller_that_expect_may_name(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """A suite's ``NAME=POLICY`` is resolved under the resource root (not the suite's folder
    or the working directory) and may carry expectations."""
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "s.yaml"
    f.write_text(_suite_text('[nominal, "mine=policies/shipped/insert.npz"]',
                             "      mine: {min_success_rate: 0.5}\n"
                             "      nominal: {stops_safely: true}\n"))
    suite = load_suite(f)
    assert suite.controllers == (ControllerSpec("nominal"),
                                 ControllerSpec("mine", os.fspath(Path(INSERT_NPZ).resolve())))
    assert suite.scenarios[0].expect["mine"]["min_success_rate"] == 0.5


def test_suite_expect_of_an_undeclared_controller_is_an_error(tmp_path: Path) -> None:
    """Only built-ins and the suite's declared names may be expected; the error has the line."""
    f = tmp_path / "s.yaml"
    f.write_text(_suite_text('[nominal, "mine=policies/shipped/insert.npz"]',
                             "      other: {min_success_rate: 0.5}\n"))
    with pytest.raises(ConfigError) as info:
        load_suite(f)
    msg = str(info.value)
    assert f"{f}:13: scenarios.straight.expect: unknown controller 'other'" in msg
    assert "mine" in msg.split("unknown controller 'other'")[1]  # listed as a valid name
    assert "must be declared in the suite's controllers" in msg
    f.write_text(_suite_text("[nominal]", "      mine: {min_success_rate: 0.5}\n"))
    with pytest.raises(ConfigError, match="unknown controller 'mine'"):
        load_suite(f)


def test_suite_with_a_missing_declared_policy_is_an_error(tmp_path: Path) -> None:
    """A declared policy that does not exist fails the suite file, on its line."""
    f = tmp_path / "s.yaml"
    f.write_text(_suite_text('[nominal, "mine=policies/shipped/gone.npz"]',
                             "      nominal: {stops_safely: true}\n"))
    with pytest.raises(ConfigError, match=r"s\.yaml:2: controllers: mine: file not found: "):
        load_suite(f)


# --- residual leaves and policy keys ------------------------------------------------------


def test_residual_leaves_of_the_shared_and_per_skill_trees() -> None:
    """The shipped tree's residual leaves all ask for 'shared'; the per-skill tree's ask for
    'align' (Align's two leaves) and 'insert' (the push)."""
    shared = residual_leaves(load_tree(SHARED_TREE).root)
    assert set(shared) == {"shared"}
    assert shared["shared"] == ["TouchFixture", "CenterDirect", "EngageDirect", "SpiralDirect",
                                "EngageFoundDirect", "TouchAgain", "CenterAgain",
                                "EngageAgain", "SpiralAgain", "EngageFoundAgain",
                                "TouchMirrored", "CenterOverEntrance", "EngageEntrance",
                                "SpiralSearch",
                                "EngageFound", "TouchOnceMore", "CenterOnceMore",
                                "EngageOnceMore", "PushAlongBore"]
    per_skill = residual_leaves(load_tree(PER_SKILL_TREE).root)
    assert per_skill == {"align": ["CenterOverEntrance", "EngageEntrance"],
                         "insert": ["PushAlongBore"]}


def test_check_policy_keys() -> None:
    """A per-skill manifest's keys on the shared tree name the missing key and its leaves;
    an .npz (every key) fits both trees; the per-skill keys fit the per-skill tree."""
    from bt_assembly.learn.runtime import policies_from_file

    shared_root = load_tree(SHARED_TREE).root
    per_skill_root = load_tree(PER_SKILL_TREE).root
    manifest = policies_from_file(PER_SKILL_YAML)
    assert set(manifest) == {"align", "insert"}
    with pytest.raises(PolicyError) as info:
        check_policy_keys(shared_root, manifest, "the manifest")
    msg = str(info.value)
    assert msg.startswith("the manifest provides align, insert, but ")
    assert ("TouchFixture, CenterDirect, EngageDirect, SpiralDirect, EngageFoundDirect, "
            "TouchAgain, CenterAgain, EngageAgain, SpiralAgain, EngageFoundAgain, "
            "TouchMirrored, CenterOverEntrance, EngageEntrance, SpiralSearch, EngageFound, "
            "TouchOnceMore, "
            "CenterOnceMore, EngageOnceMore, PushAlongBore ask for 'shared'") in msg
    npz_keys = set(policies_from_file(INSERT_NPZ))
    assert npz_keys == {"shared", "align", "insert"}
    check_policy_keys(shared_root, npz_keys)
    check_policy_keys(per_skill_root, npz_keys)
    check_policy_keys(per_skill_root, manifest)
    with pytest.raises(PolicyError, match="provides align, but the tree's leaves "
                                          "PushAlongBore ask for 'insert'"):
        check_policy_keys(per_skill_root, {"align"})


def _no_episode(*args: Any, **kwargs: Any) -> Any:
    raise Reached("an episode was set up")


def test_runner_rejects_policies_that_miss_the_tree_keys(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Runner checks the keys before it sets up the episode; no policy (nominal) and a
    matching set pass the check (and reach the episode set-up)."""
    monkeypatch.setattr(runner_mod, "setup_episode", _no_episode)
    pol = {"align": lambda *a: None, "insert": lambda *a: None}
    with pytest.raises(PolicyError, match="ask for 'shared'"):
        runner_mod.Runner(SHARED_TREE, default_scenario(), 1, GAINS, policies=pol)
    with pytest.raises(Reached):
        runner_mod.Runner(PER_SKILL_TREE, default_scenario(), 1, GAINS, policies=pol)
    with pytest.raises(Reached):
        runner_mod.Runner(SHARED_TREE, default_scenario(), 1, GAINS)


def test_cli_run_with_a_manifest_on_the_shared_tree_exits_2(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """``run --policy per_skill.yaml`` on the default tree is bad input: exit code 2, one
    'error:' line on stderr, no JSON record, no episode."""
    from bt_assembly.cli import EXIT_BAD_INPUT, main

    monkeypatch.setattr(runner_mod, "setup_episode", _no_episode)
    code = main(["run", "--policy", PER_SKILL_YAML, "--json"])
    out, err = capsys.readouterr()
    assert code == EXIT_BAD_INPUT == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("bt-assembly: error: ")
    assert "provides align, insert" in lines[0] and "ask for 'shared'" in lines[0]


def _one_scenario_suite(tmp_path: Path, episodes: int) -> Path:
    f = tmp_path / "one.yaml"
    f.write_text(f"suite: one\nepisodes: {episodes}\nseeds: {{base: 100}}\n{STRAIGHT}"
                 "scenarios:\n  straight:\n    description: straight\n")
    return f


def test_evaluate_rejects_a_manifest_on_the_shared_tree_before_running(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``x=per_skill.yaml`` on the suite's (shared) tree fails the precheck: no episode runs.
    The built-in ``per_skill`` runs on the per-skill tree and passes it."""
    seen: list[Any] = []

    def no_tasks(tasks: Any, **kwargs: Any) -> Any:
        seen.extend(tasks)
        raise Reached("episodes were started")

    monkeypatch.setattr(ev, "run_tasks", no_tasks)
    monkeypatch.setattr(ev, "run_episode", _no_episode)
    suite = load_suite(_one_scenario_suite(tmp_path, 1))
    with pytest.raises(PolicyError) as info:
        ev.evaluate(suite, controllers=["nominal", f"x={PER_SKILL_YAML}"])
    assert "controller x" in str(info.value) and "ask for 'shared'" in str(info.value)
    assert seen == []
    with pytest.raises(Reached):
        ev.evaluate(suite, controllers=["nominal", "per_skill"])
    assert [(t.controller, t.tree) for t in seen] == [("nominal", suite.tree),
                                                      ("per_skill", per_skill_tree_path())]


def test_small_evaluation_reports_the_paired_comparison(tmp_path: Path) -> None:
    """Two straight seeds, nominal and ``ins=insert.npz``: the report pairs ``ins`` with the
    nominal on both seeds, consistent with its rows, and the markdown has the paired table."""
    from bt_assembly.suites.report import markdown

    suite = load_suite(_one_scenario_suite(tmp_path, 2))
    res = ev.evaluate(suite, controllers=["nominal", f"ins={INSERT_NPZ}"], workers=1)
    assert res.episodes_run == 4
    rep = res.report
    assert rep["controllers"] == ["nominal", "ins"]
    assert rep["controller_specs"]["ins"]["policy"] == os.fspath(Path(INSERT_NPZ).resolve())
    sc = rep["scenarios"][0]
    assert set(sc["paired"]) == {"ins"}
    cmp = sc["paired"]["ins"]
    assert cmp["against"] == "nominal" and cmp["episodes"] == 2
    s = cmp["success"]
    assert s["both"] + s["only_baseline"] + s["only_this"] + s["neither"] == 2
    assert s["both"] + s["only_this"] == sc["results"]["ins"]["successes"]
    assert cmp["peak_force_delta_n"]["episodes"] == 2
    md = markdown(res)
    assert "Paired against `nominal`" in md
    assert "| straight | ins | 2 |" in md
    assert f"- `ins`: policy `{Path(INSERT_NPZ).resolve()}`" in md
    # Where the time and the peak force went, per row; the leaf times add up to the episode.
    row = sc["results"]["nominal"]
    assert sum(row["peak_force_leaf"].values()) == 2
    assert set(row["peak_force_leaf"]) <= set(row["median_leaf_time_s"])
    assert "ApproachProbeSite" in row["median_leaf_time_s"]
    assert "Where the time and the peak force go" in md


def test_crashed_pairs_are_left_out_of_force_and_time() -> None:
    """A crash records a peak force of 0 N; it must not read as a force reduction."""
    base = [{"seed": s, "success": True, "peak_force_n": 20.0, "sim_time_s": 16.0}
            for s in range(12)]
    other = [{"seed": s, "success": s != 0, "peak_force_n": 0.0 if s == 0 else 20.5,
              "sim_time_s": 0.0 if s == 0 else 16.0, "crash": "boom" if s == 0 else None}
             for s in range(12)]
    cmp = paired_comparison(base, other)
    assert cmp["excluded_crashed"] == 1 and cmp["success"]["only_baseline"] == 1
    force = cmp["peak_force_delta_n"]
    assert force["episodes"] == 11 and force["mean"] == 0.5 and force["higher"] == 11
    assert "peak force higher" in cmp["summary"]


# --- paired expectations -------------------------------------------------------------------


def _row() -> dict[str, Any]:
    return {"status": "pass", "expectations": [{"name": "min_success_rate", "ok": True}]}


def test_paired_force_expectation_checks_the_interval_not_the_mean() -> None:
    """``max_paired_force_delta_n: 0`` holds only when the whole 95 % interval is below 0;
    the failing seeds are those where this controller's peak force was higher."""
    base = [_ep(s, peak=20.0) for s in range(20)]
    lower = [_ep(s, peak=19.0) for s in range(20)]
    row = _row()
    note = check_paired_expectations(row, {"max_paired_force_delta_n": 0.0},
                                        paired_comparison(base, lower))
    assert note is None and row["status"] == "pass"
    check = row["expectations"][-1]
    assert check["name"] == "max_paired_force_delta_n" and check["ok"]
    assert check["measured"] == -1.0 and check["failing_seeds"] == []
    # A mean below 0 whose interval reaches above it fails, naming the worse seeds.
    mixed = [_ep(s, peak=20.0 + (0.5 if s % 2 else -0.6)) for s in range(12)]
    row = _row()
    check_paired_expectations(row, {"max_paired_force_delta_n": 0.0},
                                 paired_comparison(base, mixed))
    check = row["expectations"][-1]
    assert not check["ok"] and check["measured"] > 0.0 and row["status"] == "fail"
    assert check["failing_seeds"] == [1, 3, 5, 7, 9, 11]
    report = {"suite": "s", "scenarios": [{"name": "a", "results": {"x": row}}]}
    line = failure_lines(report)[0]
    assert line.startswith("s/a/x: max_paired_force_delta_n: peak force vs nominal")
    assert "is not below +0.000 N" in line and "failing seeds: 1, 3, 5, 7, 9, 11" in line
    # Identical episodes (a policy never consulted) give [0, 0]: not below 0, so it fails.
    row = _row()
    check_paired_expectations(row, {"max_paired_force_delta_n": 0.0},
                                 paired_comparison(base, base))
    assert row["expectations"][-1]["measured"] == 0.0 and row["status"] == "fail"
    # A clear drop on too few seeds is not enough.
    few = lower[:MIN_PAIRS - 1]
    row = _row()
    check_paired_expectations(row, {"max_paired_force_delta_n": 0.0},
                                 paired_comparison(base, few))
    assert not row["expectations"][-1]["ok"]
    report = {"suite": "s", "scenarios": [{"name": "a", "results": {"x": row}}]}
    assert f"{MIN_PAIRS - 1} pair(s), at least {MIN_PAIRS} needed" in failure_lines(report)[0]


def test_paired_time_expectation_and_missing_nominal() -> None:
    base = [_ep(s, t=16.0) for s in range(10)]
    slower = [_ep(s, t=16.3) for s in range(10)]
    row = _row()
    check_paired_expectations(row, {"max_paired_time_delta_s": 0.2},
                                 paired_comparison(base, slower))
    assert not row["expectations"][-1]["ok"] and row["status"] == "fail"
    assert row["expectations"][-1]["failing_seeds"] == list(range(10))
    # Without the nominal in the run the expectation is left out with a note, not passed.
    row = _row()
    note = check_paired_expectations(row, {"max_paired_time_delta_s": 0.2}, None)
    assert note is not None and "needs the nominal" in note
    assert [c["name"] for c in row["expectations"]] == ["min_success_rate"]
    assert row["status"] == "pass"  # what was checked holds
    # A row whose only expectation is paired is "not checked" then, never "pass".
    row = {"status": "pass", "expectations": []}
    check_paired_expectations(row, {"max_paired_force_delta_n": 0.0}, None)
    assert row["status"] == "not checked" and row["expectations"] == []


def test_paired_expectation_on_the_nominal_is_a_config_error(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(_suite_text("[nominal, residual]",
                             "      nominal: {max_paired_force_delta_n: 0.0}\n"))
    with pytest.raises(ConfigError, match=r"s\.yaml:\d+: scenarios\.straight\.expect\.nominal"
                       r"\.max_paired_force_delta_n: .*cannot be expected of the nominal"):
        load_suite(f)


def test_per_skill_on_a_suite_with_another_tree_says_so(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """The built-in per_skill always runs the per-skill assembly tree; on a suite with its own
    tree the report says that instead of silently comparing different trees."""
    monkeypatch.setattr(ev, "run_tasks", lambda tasks, **kw: [])
    f = tmp_path / "t.yaml"
    f.write_text(f"suite: t\ntree: trees/recovery.yaml\nepisodes: 1\n{STRAIGHT}"
                 "scenarios:\n  straight: {}\n")
    notes = ev.evaluate(load_suite(f), controllers=["nominal", "per_skill"]).report["notes"]
    assert any(n.startswith("per_skill ran on ") and "recovery.yaml" in n for n in notes)
    plain = ev.evaluate(load_suite(_one_scenario_suite(tmp_path, 1)),
                        controllers=["nominal", "per_skill"]).report["notes"]
    assert not any("per_skill ran on" in n for n in plain)


def test_a_manifest_key_given_as_none_runs_those_leaves_nominal(tmp_path: Path) -> None:
    """``align: none`` covers Align's leaves on purpose (an Insert model evaluated as
    Insert-v0 trained it): the check passes, the key maps to None, fault wrappers keep it."""
    from bt_assembly.learn.faults import faulty_policies
    from bt_assembly.learn.runtime import policies_from_file

    manifest = tmp_path / "insert_only.yaml"
    manifest.write_text(f"align: none\ninsert: {INSERT_NPZ}\n")
    pols = policies_from_file(manifest)
    assert pols["align"] is None and callable(pols["insert"]) and "shared" not in pols
    check_policy_keys(load_tree(PER_SKILL_TREE).root, pols)
    with pytest.raises(PolicyError, match="ask for 'shared'"):
        check_policy_keys(load_tree(SHARED_TREE).root, pols)
    wrapped = faulty_policies(pols, "nan", seed=1)
    assert wrapped["align"] is None and wrapped["insert"] is not None
