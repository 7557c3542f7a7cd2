"""experiments/speed_frontier/speed_frontier.py: its variant trees are the shipped trees with
exactly the speeds it names changed, and a tree that no longer holds an edited node is an error."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]


def frontier() -> ModuleType:
    path = ROOT / "experiments" / "speed_frontier" / "speed_frontier.py"
    spec = importlib.util.spec_from_file_location("speed_frontier", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["speed_frontier"] = mod
    spec.loader.exec_module(mod)
    return mod


def leaf_params(tree: Path) -> dict[str, dict]:
    from bt_assembly.skills.actions import ControlAction
    from bt_assembly.skills.loader import load_tree

    root = load_tree(str(tree)).root
    return {n.name: dict(n.params) for n in root.iterate() if isinstance(n, ControlAction)}


def test_every_variant_builds_from_the_shipped_trees_and_loads(tmp_path: Path) -> None:
    sf = frontier()
    for name, edits in sf.VARIANTS.items():
        tree = sf.build_tree(tmp_path / name, edits)
        assert leaf_params(tree), name


def test_all_x3_changes_the_contact_speeds_and_the_probe_limits_only(tmp_path: Path) -> None:
    sf = frontier()
    shipped = leaf_params(ROOT / "trees" / "assembly.yaml")
    fast = leaf_params(sf.build_tree(tmp_path / "x3", sf.VARIANTS["all_x3"]))
    assert shipped.keys() == fast.keys()
    changed = {name: {k for k in fast[name] if fast[name][k] != shipped[name][k]}
               for name in shipped}
    assert changed["TouchFixture"] == {"speed_m_s"}
    touch = shipped["TouchFixture"]["speed_m_s"]
    assert fast["TouchFixture"]["speed_m_s"] == pytest.approx(3 * touch)
    assert changed["EngageEntrance"] == {"max_pose_lead_m"}
    assert fast["EngageEntrance"]["max_pose_lead_m"] == pytest.approx(0.003)
    assert changed["PushAlongBore"] == {"blend_rate", "max_pose_lead_m"}
    probe = fast["ProbeTilt"]
    assert changed["ProbeTilt"] == {"max_rot_lead_rad", "landing_speed_m_s", "landing_ramp_s",
                                    "landing_flat_m", "settle_periods"}
    assert (probe["max_rot_lead_rad"], probe["landing_speed_m_s"], probe["settle_periods"]) == \
        (0.16, 0.0, 3)
    # free-space moves and centring keep their settings
    for name in ("ApproachProbeSite", "Lift", "CenterOverEntrance"):
        assert changed[name] == set(), name


def test_an_edit_that_no_longer_matches_its_nodes_is_an_error(tmp_path: Path) -> None:
    sf = frontier()
    stale = sf.Edit("align.yaml", r"max_rot_lead_rad: 0\.04\b", "max_rot_lead_rad: 0.1", 4,
                    "the probes' lead")
    # the four probes share one parameter set: the lead is written once
    with pytest.raises(SystemExit, match=r"align\.yaml: the probes' lead: .* matched 1 times, "
                                         r"expected 4"):
        sf.build_tree(tmp_path / "stale", (stale,))


def test_the_gain_variant_puts_each_leaf_on_its_own_set_scaled_as_the_residual_may(
        tmp_path: Path) -> None:
    import yaml

    from bt_assembly.control.gains import load_gains
    from bt_assembly.skills import registry

    sf = frontier()
    registry.load_builtin_types()
    for leaf, (gain_set, _, _) in sf.LEAF_GAINS.items():
        assert registry.get(leaf).DEFAULT_GAINS == gain_set, leaf
    fast = leaf_params(sf.build_tree(tmp_path / "g", sf.VARIANTS["all_x3_gains_x4"]))
    assert fast["EngageEntrance"]["gains"] == "engage_x4"
    assert fast["PushAlongBore"]["gains"] == "insert_x4"
    assert fast["ProbeTilt"]["gains"] == "probe_x4"
    assert fast["ApproachProbeSite"]["gains"] == ""  # free space keeps the leaf's default

    path = sf.write_gains(tmp_path)
    shipped = yaml.safe_load((ROOT / "controllers" / "nominal.yaml").read_text())
    written = yaml.safe_load(path.read_text())
    for name, g in shipped["gains"].items():
        assert written["gains"][name] == g, name  # the nominal's sets are the shipped ones
    engage, probe = written["gains"]["engage_x4"], written["gains"]["probe_x4"]
    assert engage["kp_x"] == 4 * shipped["gains"]["engage"]["kp_x"]
    assert engage["kp_f"] == pytest.approx([4 * k for k in shipped["gains"]["engage"]["kp_f"]])
    assert engage["sigma"] == shipped["gains"]["engage"]["sigma"]
    assert probe["kp_f"][3:5] == [10.0, 10.0]  # 8 x 4, clipped at the gain bound as a residual's
    load_gains(str(path))  # a valid gain file

    from bt_assembly.suites.suite import load_suite

    suite = sf.write_suite(tmp_path, path)
    loaded = load_suite(str(suite))
    assert Path(loaded.gains) == path and "paper" in loaded.names()
