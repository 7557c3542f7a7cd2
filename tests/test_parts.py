"""Part geometry: the declared shapes, their refusals at load, the bore each shape builds, and
the physics honesty checks (the contact geometry at the clearance, the walls' penetration under
load, the fit over whole episodes)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from bt_assembly.errors import ConfigError
from bt_assembly.sim.bore import ROUND_BORE_BOXES, bore_half_widths, support_depth
from bt_assembly.sim.cell import make_cell
from bt_assembly.sim.cell_spec import Geometry
from bt_assembly.sim.fit_check import allowed_excess, watch_fit
from bt_assembly.sim.part_rules import fitting_yaw
from bt_assembly.sim.scenario import default_scenario, load_scenario, scenario_from_mapping

PLATE = {"peg_length_m": 0.05, "grasp_depth_m": 0.015, "hole_type": "through",
         "hole_depth_m": 0.00899, "hole_chamfer_m": 0.0, "insert_depth_m": 0.015}
ROUND8 = {**PLATE, "peg_shape": "round", "peg_side_m": 0.008, "peg_chamfer_m": 0.0008,
          "hole_clearance_m": 0.00005, "peg_mass_kg": 0.02}
KEY16 = {**PLATE, "peg_shape": "rectangular", "peg_width_m": 0.016, "peg_depth_m": 0.01,
         "hole_clearance_m": 0.00011, "hole_clearance_width_m": 0.00012,
         "peg_chamfer_m": 0.0016, "peg_mass_kg": 0.063}


def _geometry(values: dict[str, object]) -> Geometry:
    sc = default_scenario().with_overrides(values)
    return Geometry.of(sc.sample(np.random.default_rng(0)))


# -- refusals at load -----------------------------------------------------------------------
@pytest.mark.parametrize(("values", "field", "words"), [
    ({**ROUND8, "grasp_depth_m": 0.042, "peg_length_m": 0.035, "insert_depth_m": 0.005},
     "grasp_depth_m", "deeper than the 35 mm peg"),
    ({"peg_side_m": 0.088}, "peg_side_m", "wider than the ur5e gripper's 85 mm stroke"),
    ({**KEY16, "peg_depth_m": 0.09, "peg_width_m": 0.1}, "peg_depth_m", "85 mm stroke"),
    ({**KEY16, "peg_width_m": 0.0}, "peg_width_m", "at least 4 mm"),
    ({**ROUND8, "peg_width_m": 0.01}, "peg_width_m", "is for a rectangular peg"),
    ({**ROUND8, "peg_chamfer_m": 0.003}, "peg_chamfer_m", "as an end face"),
    ({**ROUND8, "insert_depth_m": 0.03, "peg_length_m": 0.1}, "insert_depth_m",
     "below the support"),
])
def test_geometry_that_cannot_be_built_is_refused_in_one_line(
        tmp_path: Path, values: dict[str, object], field: str, words: str) -> None:
    path = tmp_path / "part.yaml"
    path.write_text("".join(f"{k}: {v}\n" for k, v in values.items()))
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and field in msg and words in msg, msg


def test_out_of_range_part_value_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "small.yaml"
    path.write_text("peg_shape: round\npeg_side_m: 0.003\n")
    with pytest.raises(ConfigError, match=r"small.yaml:2: peg_side_m: 0.003 is out of range"):
        load_scenario(path)
    with pytest.raises(ConfigError, match="peg_shape"):
        scenario_from_mapping({"peg_shape": "hexagon"})


def test_default_scenario_declares_the_paper_square_peg() -> None:
    g = _geometry({})
    assert g == Geometry()  # the model-shaping values of the paper's peg, unchanged
    cell = make_cell(g)
    assert len(cell.peg_geoms) == 1 and cell.model.geom_type[cell.peg_geom] == int(
        mujoco.mjtGeom.mjGEOM_BOX)


def test_symmetric_yaw_turns_the_tool_the_least() -> None:
    assert fitting_yaw("square", 0.3) == 0.3
    assert fitting_yaw("square", 1.2) == pytest.approx(1.2 - math.pi / 2)
    assert fitting_yaw("rectangular", 1.2) == 1.2
    assert fitting_yaw("rectangular", 2.0) == pytest.approx(2.0 - math.pi)
    assert fitting_yaw("round", 2.0) == 0.0


# -- the bore per shape: contact geometry at the clearance ----------------------------------
def _pin_in_bore(cell, offset_xy: np.ndarray, depth: float = 0.004) -> list[float]:
    """Puts the free peg upright in the bore (tip ``depth`` below the entrance, axis at
    ``offset_xy`` in the fixture frame), runs collision detection and returns the distances
    [m] of the peg-fixture contacts."""
    m, d = cell.model, cell.data
    mujoco.mj_resetData(m, d)
    cell.set_hole_pose(0.0, 0.5, 0.0, 0.0)
    mujoco.mj_kinematics(m, d)
    p_h, _ = cell.hole_pose()
    half = cell.geometry.peg_length / 2
    a = cell.peg_qpos_adr
    d.qpos[a:a + 3] = [p_h[0] + offset_xy[0], p_h[1] + offset_xy[1], p_h[2] - depth + half]
    d.qpos[a + 3:a + 7] = [0.0, 1.0, 0.0, 0.0]  # peg z (towards the tip) pointing down
    mujoco.mj_forward(m, d)
    peg, hole = set(cell.peg_geoms.tolist()), set(cell.hole_geoms.tolist())
    return [float(d.contact.dist[i]) for i in range(d.ncon)
            if {int(d.contact.geom1[i]), int(d.contact.geom2[i])} & peg
            and {int(d.contact.geom1[i]), int(d.contact.geom2[i])} & hole]


@pytest.mark.parametrize(("values", "directions"), [
    (ROUND8, [0.0, math.pi / ROUND_BORE_BOXES, 1.0]),
    ({**ROUND8, "peg_side_m": 0.004, "peg_chamfer_m": 0.0004}, [0.0, 2.5]),
    ({**ROUND8, "peg_side_m": 0.016, "peg_chamfer_m": 0.0016, "hole_clearance_m": 0.00025},
     [0.0, 0.7]),
    (KEY16, [0.0, math.pi / 2]),
    ({}, [0.0, math.pi / 2]),
])
def test_contact_at_clearance_plus_delta_none_at_minus_delta(
        values: dict[str, object], directions: list[float]) -> None:
    """The bore leaves exactly the declared clearance: a pin offset by its room plus
    delta touches a wall, penetrating by about delta; offset by its room less delta, it
    touches nothing (delta = 10 um, a fifth of ATB1's smallest clearance)."""
    g = _geometry(values)
    cell = make_cell(g)
    delta = 1e-5
    for phi in directions:
        u = np.array([math.cos(phi), math.sin(phi)])
        if g.shape == "round":
            th = 2 * math.pi * np.arange(ROUND_BORE_BOXES) / ROUND_BORE_BOXES
            room = g.clearance / float(np.max(np.cos(th - phi)))
        else:  # along x or y of the fixture
            bx, by = bore_half_widths(g)
            hx, hy = (g.peg_depth / 2, g.peg_width / 2) if g.shape == "rectangular" else (
                g.peg_side / 2, g.peg_side / 2)
            room = (bx - hx) if abs(u[0]) > 0.5 else (by - hy)
        inside = _pin_in_bore(cell, u * (room - delta))
        assert all(dist > 0 for dist in inside), (phi, inside)
        touching = _pin_in_bore(cell, u * (room + delta))
        assert touching and min(touching) == pytest.approx(-delta, abs=0.3 * delta), (phi,
                                                                                     touching)


def test_through_hole_has_a_support_under_the_plate() -> None:
    g = _geometry(ROUND8)
    assert g.through and support_depth(g) == pytest.approx(0.00899 + 0.02)
    cell = make_cell(g)
    # no floor in the plate: a pin 12 mm deep is clear of everything but the support's top
    assert _pin_in_bore(cell, np.zeros(2), depth=0.012) == []
    assert min(_pin_in_bore(cell, np.zeros(2), depth=support_depth(g) + 1e-4)) < 0


# -- the fit over whole episodes -------------------------------------------------------------
@pytest.mark.parametrize("row", ["round_12_fifth", "key_16x10"])
def test_pin_axis_stays_within_its_clearance_over_a_whole_episode(row: str) -> None:
    """Over a whole episode of the nominal skill (checked after every policy period), the
    pin's axis never leaves its clearance by more than the declared tolerance (half the
    clearance): the 12 mm pin at 0.2x ATB1's clearance (20 um) and the 16 x 10 mm key.
    ``bench/fit_limit.py`` runs every row (the 4 mm parts break it: docs/parts.md)."""
    from bt_assembly.paths import resource
    from bt_assembly.skills.runner import Runner
    from bt_assembly.suites.suite import load_suite

    sc = load_suite(Path(__file__).resolve().parents[1] / "suites" / "nist_atb1.yaml").get(row)
    runner = Runner(str(resource("trees", "assembly.yaml")), sc.scenario(), sc.seeds.first(1)[0],
                    str(resource("controllers", "nominal.yaml")))
    seen = watch_fit(runner)
    runner.run()
    assert seen, "the pin never entered the bore"
    assert max(seen) <= allowed_excess(runner.context.episode.cell), max(seen)
