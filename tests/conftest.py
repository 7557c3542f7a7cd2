"""Shared test setup.

``MENAGERIE_ROOT`` defaults to ``<repo>/../shared/menagerie`` (set before anything imports the
cell), so the MuJoCo tests run offline. MuJoCo is imported lazily inside the fixtures: the pure
control-law tests (``test_hybrid_law.py``) must run without it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
os.environ.setdefault("MENAGERIE_ROOT", str((REPO_ROOT.parent / "shared" / "menagerie").resolve()))

# The peg straight in the grasp, the hole level and exactly where the detector says, the robot
# starting straight above it.
ZERO_TILT = {
    "tilt_alpha_rad": 0.0,
    "tilt_beta_rad": 0.0,
    "start_offset_m": 0.0,
    "detector_pos_err_m": 0.0,
    "detector_yaw_err_rad": 0.0,
}
NO_NOISE = {
    "noise_joint_pos_rad": 0.0,
    "noise_joint_vel_rad_s": 0.0,
    "noise_force_n": 0.0,
    "noise_torque_nm": 0.0,
}
# The hole moved this far (random direction) from where the detector reports it: the robot
# starts above the fixture's flat top instead of the bore. The top is flat for
# bore half-width + chamfer (0.016 m) < |x| or |y| < 0.066 m; a peg centre at radius 0.047 m
# keeps the whole 29.5 mm peg face on it in every direction (max(|x|, |y|) in [0.033, 0.047]).
# The start height is lowered to 5 mm so the descent is short.
OVER_FIXTURE_TOP = {"fault_hole_shift_m": 0.047, "start_height_m": 0.005}


@pytest.fixture(scope="session")
def zero_tilt_scenario():
    """The paper's scenario with zero tilts, offset and detector error (noise left on)."""
    from bt_assembly.sim.scenario import default_scenario

    return default_scenario().with_overrides(ZERO_TILT)


@pytest.fixture(scope="session")
def quiet_scenario(zero_tilt_scenario):
    """:func:`zero_tilt_scenario` without sensor noise."""
    return zero_tilt_scenario.with_overrides(NO_NOISE)


@pytest.fixture(scope="session")
def top_scenario(zero_tilt_scenario):
    """:func:`zero_tilt_scenario` starting 5 mm above the fixture's flat top, away from the
    bore (see ``OVER_FIXTURE_TOP``)."""
    return zero_tilt_scenario.with_overrides(OVER_FIXTURE_TOP)


@pytest.fixture(scope="session")
def quiet_top_scenario(quiet_scenario):
    """:func:`top_scenario` without sensor noise."""
    return quiet_scenario.with_overrides(OVER_FIXTURE_TOP)


@pytest.fixture(scope="session")
def warm_cell():
    """One compiled cell with a settled grasp, reused by every episode (setup_episode resets
    its state, materials and hole pose)."""
    from bt_assembly.sim.cell import make_cell

    return make_cell()


@pytest.fixture
def start_episode(warm_cell):
    """``start_episode(scenario, seed=0, limits=None) -> (episode, loop)``: an episode on the
    warm cell and a reset :class:`ControlLoop` whose task frame is the detected hole."""
    from bt_assembly.control.loop import ControlLoop
    from bt_assembly.sim.episode import setup_episode

    def _start(scenario, seed: int = 0, limits=None):
        ep = setup_episode(scenario, np.random.default_rng(seed), cell=warm_cell)
        loop = ControlLoop(ep.plant, limits)
        loop.set_task_frame(ep.detected_pos, ep.detected_rot)
        loop.reset()
        return ep, loop

    return _start


def _peg_hole_contacts(cell) -> tuple[np.ndarray, float, int]:
    """Peg-hole contacts of the true state: the total force the peg applies to the hole
    fixture (world frame, [N], normal and friction), the smallest contact distance [m]
    (negative = penetration; ``inf`` without contact) and the number of contacts."""
    import mujoco

    m, d = cell.model, cell.data
    hole = set(int(g) for g in cell.hole_geoms)
    total = np.zeros(3)
    dist = np.inf
    n = 0
    f6 = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        g1, g2 = int(con.geom1), int(con.geom2)
        # mj_contactForce gives the force geom1 applies to geom2 in the contact frame.
        if g1 == cell.peg_geom and g2 in hole:
            sign = 1.0
        elif g2 == cell.peg_geom and g1 in hole:
            sign = -1.0
        else:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        total += sign * (con.frame.reshape(3, 3).T @ f6[:3])
        dist = min(dist, float(con.dist))
        n += 1
    return total, dist, n


@pytest.fixture(scope="session")
def peg_hole_contacts():
    """The function ``peg_hole_contacts(cell) -> (force_on_hole_world, min_dist, count)``."""
    return _peg_hole_contacts


@pytest.fixture(scope="session")
def true_tcp_in_task():
    """``true_tcp_in_task(episode) -> (pos, rot)``: the nominal tip (``tcp`` site) from the
    true state, in the detected hole frame (the task frame)."""

    def _pose(ep):
        c = ep.cell
        rt = ep.detected_rot.T
        pos = rt @ (c.data.site_xpos[c.tcp_site] - ep.detected_pos)
        rot = rt @ c.data.site_xmat[c.tcp_site].reshape(3, 3)
        return pos, rot

    return _pose
