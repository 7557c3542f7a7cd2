"""Skills in the simulated cell: one test per skill, invariants, and resume at Insert."""

from __future__ import annotations

import json

import numpy as np
import py_trees
import pytest

from bt_assembly.cli import main
from bt_assembly.paths import resource
from bt_assembly.sim.scenario import default_scenario
from bt_assembly.skills.runner import Runner, action_ticks

Status = py_trees.common.Status
TREE = str(resource("trees", "assembly.yaml"))
GAINS = str(resource("controllers", "nominal.yaml"))
STRAIGHT = {"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}
TILTED = {"tilt_alpha_rad": 0.12, "tilt_beta_rad": 0.12, "friction_peg": 0.1,
          "friction_hole": 0.1}


def skill(runner: Runner, name: str) -> py_trees.behaviour.Behaviour:
    return next(s for s in runner.loaded.skills if s.name == name)


def tick_until(runner: Runner, pred, limit: int = 2000) -> None:  # type: ignore[no-untyped-def]
    for _ in range(limit):
        if pred():
            return
        runner.tick()
    raise AssertionError("condition not reached")


def test_straight_insertion_succeeds_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "--json", "--policy", "none", "--seed", "5"]
    for k, v in STRAIGHT.items():
        args += ["--set", f"{k}={v}"]
    code = main(args)
    rec = json.loads(capsys.readouterr().out)
    assert code == 0 and rec["success"] is True
    for key in ("sim_time_s", "policy_steps", "peak_force_n", "final_depth_m", "failure",
                "seed", "scenario", "skills", "resumed"):
        assert key in rec
    assert rec["failure"] is None and rec["seed"] == 5
    assert rec["final_depth_m"] >= 0.019
    assert [s["name"] for s in rec["skills"]] == ["Retreat", "Align", "Insert"]
    assert rec["skills"][0]["action_ticks"] == 0 and rec["resumed"] is False
    assert rec["peak_force_n"] < 40.0
    # The leaf timeline tiles the episode in the tree's order, one 40 Hz period at a time.
    leaves = rec["leaves"]
    names = [g["name"] for g in leaves]
    # an untilted peg makes a low first contact: Align engages without probing the tilt
    assert names == ["ApproachProbeSite", "TouchFixture", "LiftDirect", "CenterDirect",
                     "EngageDirect", "PushAlongBore"]
    assert leaves[0]["t_start_s"] == 0.0
    assert leaves[-1]["t_end_s"] == pytest.approx(rec["sim_time_s"], abs=1e-3)
    for g, h in zip(leaves, leaves[1:], strict=False):
        assert g["t_end_s"] == pytest.approx(h["t_start_s"], abs=1e-3)
    for g in leaves:
        assert abs(g["periods"] - 40.0 * (g["t_end_s"] - g["t_start_s"])) <= 1.0, g
    # The peak force is booked to the leaf whose period held it, at its 500 Hz tick.
    seg = next(g for g in leaves if g["name"] == rec["peak_force_leaf"])
    assert seg["t_start_s"] < rec["peak_force_at_s"] <= seg["t_end_s"] + 1e-6


def test_align_skill_localises_bore_under_tilt() -> None:
    sc = default_scenario().with_overrides(TILTED)
    r = Runner(TREE, sc, 11, GAINS)
    align = skill(r, "Align")
    tick_until(r, lambda: align.status == Status.SUCCESS or r.root.status == Status.FAILURE)
    assert align.status == Status.SUCCESS, r.failure_reason()
    cell = r.episode.cell  # type: ignore[union-attr]
    # the true tip is inside the bore: deeper than the chamfer, within the clearance band
    assert cell.insertion_depth() > 0.002
    assert cell.lateral_error() < 0.001
    alpha, beta = r.context.estimates.tilt
    ep = r.episode.params  # type: ignore[union-attr]
    assert abs(alpha - ep.alpha) < 0.03 and abs(beta - ep.beta) < 0.03


def test_insert_skill_reaches_depth_goal_under_tilt() -> None:
    sc = default_scenario().with_overrides(TILTED)
    r = Runner(TREE, sc, 11, GAINS)
    assert r.run() == Status.SUCCESS, r.failure_reason()
    assert r.success()
    ins = skill(r, "Insert")
    assert ins.status == Status.SUCCESS and action_ticks(ins) > 0
    assert r.episode.cell.insertion_depth() >= 0.019  # type: ignore[union-attr]


def test_invariant_violation_stops_safely(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # A skill that presses on the fixture top with the engage set-point (8 N) while its
    # invariant allows 2 N: the invariant must trip and stop the robot safely.
    tree = tmp_path / "press.yaml"
    tree.write_text(
        "conditions:\n"
        "  force_ok: {type: ForceBelowLimit, params: {limit_n: 2.0}}\n"
        "skills:\n"
        "  Press:\n"
        "    invariants: [{ref: force_ok}]\n"
        "    action:\n"
        "      type: Sequence\n"
        "      name: PressSteps\n"
        "      children:\n"
        "        - {type: Approach, name: OverTop, params: {height_m: 0.005, planned: false,\n"
        "                                                    offset_m: [0.0, 0.041]}}\n"
        "        - {type: Engage, name: Press, params: {timeout_s: 3.0}}\n"
        "root: {skill: Press}\n")
    sc = default_scenario().with_overrides(STRAIGHT)
    r = Runner(str(tree), sc, 3, GAINS)
    status = r.run()
    assert status == Status.FAILURE
    assert r.context.log.violations and "force_ok violated" in r.context.log.violations[0].message
    assert "limit 2.0" in r.context.log.violations[0].message
    # safe hold: after the violation the robot is (nearly) still
    cell = r.episode.cell  # type: ignore[union-attr]
    assert float(np.abs(cell.data.qvel[cell.arm_dof_adr]).max()) < 0.05


@pytest.mark.parametrize("restart", [False, True], ids=["halt", "new-process"])
def test_interrupted_insert_resumes_without_align(restart: bool) -> None:
    rng = np.random.default_rng(7 + restart)
    sc = default_scenario().with_overrides(TILTED)
    r = Runner(TREE, sc, 21, GAINS)
    ins = skill(r, "Insert")
    tick_until(r, lambda: action_ticks(ins) > 0)
    for _ in range(int(rng.integers(1, 8))):  # a random tick during Insert (about 14 long)
        r.tick()
    assert ins.status == Status.RUNNING
    r.interrupt()
    assert ins.status == Status.INVALID
    if restart:  # a new tree and context on the same cell state
        r = Runner(TREE, sc, 21, GAINS, episode=r.episode, resume_state=r.checkpoint())
    align_before = action_ticks(skill(r, "Align"))
    assert r.run() == Status.SUCCESS, r.failure_reason()
    assert action_ticks(skill(r, "Align")) == align_before  # Align's leaves ticked 0 times
    assert r.success()
    rec = r.record()
    assert rec["resumed"] is True


@pytest.mark.parametrize("seed", [31, 32, 33, 34, 35, 36])
def test_an_interrupt_anywhere_resumes_without_redoing_finished_skills(seed: int) -> None:
    """Interrupted at a random tick of the whole episode and held for a random time, the run
    goes on: a retreat brings the tip back where Align may start when Align was cut short,
    and no finished skill's action leaves tick again."""
    from bt_assembly.skills.interrupts import interrupted_episode, random_interrupt

    rng = np.random.default_rng(seed)
    tick, hold = random_interrupt(rng, max_tick=160)  # the paper's episode: ~160 ticks
    r = Runner(TREE, default_scenario(), seed, GAINS)
    res = interrupted_episode(r, tick, hold)
    assert res.success, (res, r.record()["leaves"])
    assert res.redone == ()


def test_an_interrupt_on_the_probing_site_retreats_then_aligns_again() -> None:
    from bt_assembly.skills.interrupts import interrupted_episode

    r = Runner(TREE, default_scenario(), 40, GAINS)
    probe = next(n for n in r.root.iterate() if n.name == "ProbeTilt")
    tick_until(r, lambda: probe.status == Status.RUNNING)
    res = interrupted_episode(r, 3, 10)  # three more ticks into the probe, then a pause
    assert res.running == "Align" and res.success, res
    names = [g["name"] for g in r.context.log.leaves]
    assert names.count("ApproachProbeSite") == 2
    i = names.index("LiftClear")
    assert names[i:i + 3] == ["LiftClear", "ReturnAboveHole", "ApproachProbeSite"]
