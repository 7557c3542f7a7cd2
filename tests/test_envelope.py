"""A consistent envelope (issue #34, item 5): every combination of declared scenario values
either builds an episode that starts inside all of its own invariants, or is refused at load
in one line. Whole scenarios are drawn from the declared ranges (hypothesis); no episode is
run: the start is built (``setup_episode``) and the tree's invariants are evaluated on it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bt_assembly.errors import ConfigError
from bt_assembly.paths import resource
from bt_assembly.sim.scenario import (
    SCENARIO_PARAMS,
    WORKSPACE_HEADROOM_M,
    default_scenario,
    scenario_from_mapping,
    start_contact_height,
)

TREE = "trees/assembly.yaml"
GAINS = str(resource("controllers", "nominal.yaml"))


# Sub-ranges (inside the declared bounds) that the load checks mostly accept: uniform draws
# from the whole declared ranges are refused 9 times in 10 (by the depth goal against the bore
# or the peg, and the hole's reach), so the accepted side gets its own draws from these.
ACCEPTED_SIDE = {"insert_depth_m": (0.002, 0.03), "hole_depth_m": (0.035, 0.08),
                 "peg_length_m": (0.095, 0.12), "noise_joint_pos_rad": (0.0, 0.001),
                 "hole_x_m": (-0.2, 0.1), "hole_y_m": (0.4, 0.6),
                 "fault_hole_shift_m": (0.0, 0.02), "detector_pos_err_m": (0.0, 0.005)}


@st.composite
def declared_values(draw: st.DrawFn, accepted_side: bool = False) -> dict:
    """One scenario mapping with every field drawn inside its declared bounds (a range as a
    number or an ordered pair); ``accepted_side``: a few fields from :data:`ACCEPTED_SIDE`."""
    out: dict = {}
    for p in SCENARIO_PARAMS:
        if p.name in ("name", "seed"):
            continue
        if p.kind == "str":
            if p.choices:
                out[p.name] = draw(st.sampled_from(p.choices))
            continue
        if p.kind == "int":
            out[p.name] = draw(st.integers(int(p.lo), int(p.hi if p.hi is not None else 10)))
            continue
        lo, hi = (ACCEPTED_SIDE[p.name] if accepted_side and p.name in ACCEPTED_SIDE
                  else (p.lo, p.hi))
        x = st.floats(float(lo), float(hi), allow_nan=False)
        if p.kind == "range":
            a, b = sorted((draw(x), draw(x)))
            out[p.name] = draw(st.sampled_from([a, [a, b]]))
        else:
            out[p.name] = draw(x)
    # the faults a suite sets one at a time stay off: they corrupt the readings on purpose
    for k in ("fault_wrench_dropout", "fault_wrench_spike_prob", "fault_grasp_loosen_n"):
        out[k] = 0.0
    out["fault_frozen_joint"] = -1
    out["fault_action"] = "none"
    return out


def _start_holds_every_invariant(sc, seed: int) -> None:
    from bt_assembly.sim.contact_force import peg_fixture_force
    from bt_assembly.skills.conditions import InWorkspace
    from bt_assembly.skills.envelope import _retreat_lift
    from bt_assembly.skills.guards import skills_in
    from bt_assembly.skills.runner import Runner

    r = Runner(TREE, sc, seed, GAINS)  # builds the start; no tick runs
    ep = r.episode
    assert ep is not None
    d, cell = ep.cell.data, ep.cell
    mask = np.zeros(cell.model.ngeom, dtype=np.bool_)
    mask[cell.hole_geoms] = True
    import mujoco

    mujoco.mj_forward(cell.model, d)
    touching = [i for i in range(d.ncon)
                if cell.peg_geom in (d.contact.geom1[i], d.contact.geom2[i])
                and (mask[d.contact.geom1[i]] or mask[d.contact.geom2[i]])
                and d.contact.dist[i] <= 0.0]
    assert not touching, "the peg starts on the fixture"
    assert peg_fixture_force(d.contact.geom1, d.contact.geom2, d.contact.efc_address,
                             d.contact.dim, d.contact.frame, d.efc_force, cell.peg_geom,
                             mask) == 0.0
    skills = skills_in(r.root)
    lift = max(_retreat_lift(s) for s in skills)
    obs = r.loop.observe()
    for skill in skills:
        for cond in skill.invariant.conditions:
            ok, why = cond.evaluate()
            assert ok, f"{skill.name}: {cond.name} fails at the start: {why}"
            if isinstance(cond, InWorkspace):  # and after the retreat's lift
                assert obs.pos[2] + lift <= cond.box(sc)["above_m"]


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(values=st.one_of(declared_values(), declared_values(accepted_side=True)),
       seed=st.integers(0, 2**31))
def test_every_declared_scenario_starts_inside_its_invariants_or_is_refused(
        values: dict, seed: int) -> None:
    from bt_assembly.skills.envelope import check_envelope
    from bt_assembly.skills.loader import load_tree

    try:
        sc = scenario_from_mapping(values, file="drawn.yaml")
        check_envelope(load_tree(TREE).root, sc, TREE)
    except ConfigError as exc:
        assert "\n" not in str(exc)  # refused at load, in one line
        return
    _start_holds_every_invariant(sc, seed)


def test_the_issues_high_far_start_now_runs_inside_the_box() -> None:
    # 80-100 mm above the entrance, 15-20 mm off the axis: the retreat lifts it 12 mm first,
    # which the fixed 100 mm ceiling stopped on its first ticks in 8 of 10 seeds
    from bt_assembly.skills.runner import Runner

    sc = default_scenario().with_overrides({"start_height_m": [0.08, 0.1],
                                            "start_offset_m": [0.015, 0.02]})
    for seed in (3, 4):
        r = Runner(TREE, sc, seed, GAINS)
        for _ in range(20):
            r.tick()
        assert not r.context.log.violations, r.context.log.violations


def test_an_explicit_ceiling_below_the_declared_start_is_refused_in_one_line(tmp_path) -> None:
    from bt_assembly.skills.envelope import check_envelope
    from bt_assembly.skills.loader import load_tree

    root = load_tree(TREE).root
    sc = default_scenario().with_overrides({"start_height_m": [0.08, 0.1]})
    check_envelope(root, sc, TREE)  # the derived ceiling: 125 mm
    from bt_assembly.skills.conditions import InWorkspace
    from bt_assembly.skills.guards import skills_in

    for s in skills_in(root):
        for c in s.invariant.conditions:
            if isinstance(c, InWorkspace):
                c.params["above_m"] = 0.1
    with pytest.raises(ConfigError, match=r"start_height_m: skill Retreat: invariant "
                       r"in_workspace allows the tip up to 100 mm .* reaches 113\.0 mm"):
        check_envelope(root, sc, TREE)
    # the box's derived ceiling moves with the declared start and its headroom
    c = next(c for s in skills_in(load_tree(TREE).root) for c in s.invariant.conditions
             if isinstance(c, InWorkspace))
    assert c.box(sc)["above_m"] == pytest.approx(0.1 + WORKSPACE_HEADROOM_M)
    assert c.box(default_scenario())["above_m"] == pytest.approx(0.1)


def test_a_start_that_may_touch_the_fixture_is_refused() -> None:
    v = dict(default_scenario().values)
    need = start_contact_height(v)
    assert need == pytest.approx(0.0295 / 2 * np.sin(0.15)
                                 + (0.004 + 0.0295 / np.sqrt(2) + 0.0008) * np.sin(0.15)
                                 + 0.001)
    default_scenario().with_overrides({"start_height_m": need + 1e-6})
    with pytest.raises(ConfigError, match=r"--set start_height_m: a start 7\.0 mm above the "
                       r"entrance may put the peg on the fixture"):
        default_scenario().with_overrides({"start_height_m": need - 1e-5})
