"""Robustness of the conditions to sensor faults and grasp slip (the faults suite's findings):
a single F/T spike must not stop the robot, a real over-limit force must; a peg that slid
back into the hand must not count as inserted; ProbeTilt settles under 3x sensor noise."""

from __future__ import annotations

import mujoco
import numpy as np
import py_trees

from bt_assembly.paths import resource
from bt_assembly.sim.scenario import default_scenario
from bt_assembly.skills.conditions import ForceBelowLimit, Inserted
from bt_assembly.skills.runner import Runner

TREE = str(resource("trees", "assembly.yaml"))
GAINS = str(resource("controllers", "nominal.yaml"))
STRAIGHT = {"tilt_alpha_rad": 0.0, "tilt_beta_rad": 0.0, "start_offset_m": 0.0,
            "detector_pos_err_m": 0.0, "detector_yaw_err_rad": 0.0}
Status = py_trees.common.Status


def _condition(cls, runner: Runner, **params):  # type: ignore[no-untyped-def]
    node = cls("c", **params)
    node.setup(context=runner.context)
    return node


def test_force_limit_ignores_a_spike_but_not_a_sustained_force() -> None:
    r = Runner(TREE, default_scenario().with_overrides(STRAIGHT), 3, GAINS)
    ctx = r.context
    goal = ctx.loop.observe()
    node = _condition(ForceBelowLimit, r, limit_n=40.0)
    sensors = r.episode.sensors  # type: ignore[union-attr]

    def one_spike(w: np.ndarray) -> np.ndarray:  # one huge sample in the period, as a glitch
        if ctx.loop.ticks % 12 == 5:
            w[:3] += 500.0
        return w

    sensors.set_glitch(wrench=one_spike)
    ctx.run_period(goal.pos, goal.rot, ctx.gains.get("approach"))
    assert ctx.period.force_max > 400.0
    ok, msg = node.evaluate()
    assert ok, msg

    def sustained(w: np.ndarray) -> np.ndarray:  # over the limit for the whole period
        w[2] -= 60.0
        return w

    sensors.set_glitch(wrench=sustained)
    ctx.run_period(goal.pos, goal.rot, ctx.gains.get("approach"))
    ok, msg = node.evaluate()
    assert not ok and "limit 40.0" in msg and "median" in msg


def test_spiky_wrench_does_not_trip_force_ok() -> None:
    sc = default_scenario().with_overrides({**STRAIGHT, "fault_wrench_spike_n": 200.0,
                                            "fault_wrench_spike_prob": 0.02})
    r = Runner(TREE, sc, 3000, GAINS)
    r.run(max_ticks=240)
    assert r.context.loop.ticks > 800  # ran long enough to see about 16 spikes or more
    assert not any("force_ok" in v.message for v in r.context.log.violations), \
        [v.message for v in r.context.log.violations]


def test_peg_slid_into_the_hand_is_not_inserted() -> None:
    quiet = {"noise_joint_pos_rad": 0.0, "noise_joint_vel_rad_s": 0.0, "noise_force_n": 0.0,
             "noise_torque_nm": 0.0}
    r = Runner(TREE, default_scenario().with_overrides({**STRAIGHT, **quiet}), 3, GAINS)
    ctx = r.context
    cell = r.episode.cell  # type: ignore[union-attr]
    assert abs(ctx.estimates.axial_slip()) < 1e-4
    obs = ctx.loop.observe()
    goal = ctx.episode.params.insert_depth
    # pretend the kinematic tip is exactly at the depth goal
    shift = -float(obs.pos[2]) - goal
    ctx.loop.task_pos = ctx.loop.task_pos + ctx.loop.task_rot @ np.array([0.0, 0.0, -shift])
    obs = ctx.loop.observe()
    assert abs(-float(obs.pos[2]) - goal) < 1e-9
    node = _condition(Inserted, r)
    ok, msg = node.evaluate()
    assert ok, msg
    # slide the peg 3 mm back into the hand, along its axis (away from the tip)
    axis = cell.data.site_xpos[cell.peg_tip_site] - cell.data.xpos[cell.peg_body]
    axis /= np.linalg.norm(axis)
    cell.data.qpos[cell.peg_qpos_adr:cell.peg_qpos_adr + 3] -= 0.003 * axis
    mujoco.mj_kinematics(cell.model, cell.data)
    assert abs(ctx.estimates.axial_slip() - 0.003) < 1e-5
    assert abs(ctx.estimates.tip_depth(obs) - (goal - 0.003)) < 1e-5
    ok, msg = node.evaluate()
    assert not ok and "in-hand slip 3.00 mm" in msg, msg
    kin = _condition(Inserted, r, correct_slip=False)
    assert kin.evaluate()[0]  # the kinematic depth alone would be fooled


def test_probe_tilt_settles_under_three_times_the_sensor_noise() -> None:
    noise = {"noise_joint_pos_rad": 0.0003, "noise_joint_vel_rad_s": 0.003,
             "noise_force_n": 0.9, "noise_torque_nm": 0.03}
    r = Runner(TREE, default_scenario().with_overrides(noise), 2000, GAINS)
    probe = next(b for b in r.root.iterate() if b.name == "ProbeTilt")
    for _ in range(600):
        r.tick()
        if probe.status != Status.INVALID and probe.status != Status.RUNNING:
            break
    assert probe.status == Status.SUCCESS, probe.feedback_message
    alpha, beta = r.context.estimates.tilt  # type: ignore[misc]
    ep = r.episode.params  # type: ignore[union-attr]
    assert abs(alpha - ep.alpha) < 0.03 and abs(beta - ep.beta) < 0.03


def test_cli_run_applies_the_scenario_action_fault(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    import pytest

    from bt_assembly.cli import main

    tree = tmp_path / "hover.yaml"
    tree.write_text("root: {type: Approach, name: Hover, params: {residual: shared, "
                    "height_m: 0.012, timeout_s: 0.5, planned: false}}\n")
    args = ["run", "--json", "--policy", "none", "--tree", str(tree), "--seed", "3"]
    with pytest.warns(RuntimeWarning, match="non-finite policy action"):
        main(args + ["--set", "fault_action=nan"])
    rec = json.loads(capsys.readouterr().out)
    assert rec["nan_actions"] > 0
    assert rec["collisions"] == 0 and rec["grasp_loosened_at"] is None
    main(args)
    assert json.loads(capsys.readouterr().out)["nan_actions"] == 0

