"""The axis rotations: right-handed orthonormal matrices, within the documented 2.2e-16 of
MuJoCo's mju_axisAngle2Quat + mju_quat2Mat, and the tilt extraction as their inverse."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from bt_assembly.sim.rotations import rot_x, rot_y, rot_z, tilt_from_rotation


def mju_rotation(axis: int, a: float) -> np.ndarray:
    q, m = np.empty(4), np.empty(9)
    mujoco.mju_axisAngle2Quat(q, np.eye(3)[axis], a)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


@pytest.mark.parametrize("axis, rot", [(0, rot_x), (1, rot_y), (2, rot_z)])
def test_axis_rotations_match_mujoco_to_the_documented_bound(axis, rot) -> None:
    for a in np.random.default_rng(axis).uniform(-math.pi, math.pi, 2000):
        r = rot(float(a))
        assert r.shape == (3, 3)
        assert np.abs(r - mju_rotation(axis, float(a))).max() <= 2.3e-16
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(rot_z(0.3) @ [1.0, 0.0, 0.0], [math.cos(0.3), math.sin(0.3), 0.0],
                               atol=1e-16)


def test_tilt_from_rotation_inverts_the_tip_rotation() -> None:
    for alpha, beta in np.random.default_rng(3).uniform(-0.3, 0.3, (200, 2)):
        a, b = tilt_from_rotation(rot_y(float(beta)) @ rot_x(float(-alpha)))
        assert a == pytest.approx(alpha, abs=1e-14) and b == pytest.approx(beta, abs=1e-14)
