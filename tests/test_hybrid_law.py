"""Unit tests of the pure hybrid force-motion law and the DLS IK (numpy only, no MuJoCo)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from bt_assembly.control.hybrid import (
    CommandLimits,
    HybridGains,
    hybrid_command,
    integrate_force_error,
    rotation_error,
    saturate,
)
from bt_assembly.control.ik import dls_matrix, dls_step
from bt_assembly.errors import ConfigError


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` about ``axis`` (independent of the code under test)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def test_pure_law_modules_do_not_import_mujoco():
    code = ("import sys; import bt_assembly.control.hybrid, bt_assembly.control.ik; "
            "sys.exit(1 if 'mujoco' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# -- HybridGains --------------------------------------------------------------------------
def test_derived_gains():
    kp_x = np.array([0.0, 1.0, 4.0, 25.0, 100.0, 400.0])
    kp_f = np.array([0.0, 0.001, 0.002, 0.1, 0.5, 1.0])
    g = HybridGains(kp_x=kp_x, kp_f=kp_f, sigma=0.0)
    np.testing.assert_allclose(g.kd_x, [0.0, 2.0, 4.0, 10.0, 20.0, 40.0])
    np.testing.assert_allclose(g.ki_f, 0.01 * kp_f)
    np.testing.assert_allclose(g.f_des, np.zeros(6))


def test_scalars_broadcast_and_arrays_are_frozen():
    g = HybridGains(kp_x=20, kp_f=0.002, sigma=1, f_des=-6)
    for arr, value in ((g.kp_x, 20.0), (g.kp_f, 0.002), (g.sigma, 1.0), (g.f_des, -6.0)):
        assert arr.shape == (6,)
        np.testing.assert_array_equal(arr, np.full(6, value))
        with pytest.raises(ValueError):
            arr[0] = 1.0


def test_derived_gains_cannot_be_set():
    with pytest.raises(TypeError):
        HybridGains(kp_x=20, kp_f=0.0, sigma=0.0, kd_x=5.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        HybridGains(kp_x=20, kp_f=0.0, sigma=0.0, ki_f=5.0)  # type: ignore[call-arg]


@pytest.mark.parametrize("field, value, shown, rng", [
    ("kp_x", 600.0, "600", "[0, 500]"),
    ("kp_x", -1.0, "-1", "[0, 500]"),
    ("kp_f", 12.0, "12", "[0, 10]"),
    ("sigma", 1.2, "1.2", "[0, 1]"),
    ("sigma", -0.5, "-0.5", "[0, 1]"),
    ("f_des", -150.0, "-150", "[-100, 100]"),
])
def test_gains_out_of_range_name_field_value_and_range(field, value, shown, rng):
    kwargs = {"kp_x": 20.0, "kp_f": 0.0, "sigma": 0.0, "f_des": 0.0}
    vec = np.full(6, kwargs[field])
    vec[3] = value
    kwargs[field] = vec
    with pytest.raises(ConfigError) as info:
        HybridGains(**kwargs)
    msg = str(info.value)
    assert info.value.field == field
    assert field in msg and shown in msg and rng in msg, msg
    assert "element 3" in msg, msg


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], np.zeros((2, 6)), [0, 0, np.nan, 0, 0, 0],
                                 [0, np.inf, 0, 0, 0, 0]])
def test_gains_reject_bad_shapes_and_non_finite(bad):
    with pytest.raises(ConfigError) as info:
        HybridGains(kp_x=20, kp_f=0.0, sigma=bad)
    assert info.value.field == "sigma"


# -- hybrid_command -----------------------------------------------------------------------
@pytest.fixture
def errors():
    rng = np.random.default_rng(7)
    return {k: rng.normal(size=6) for k in ("x_err", "xdot_err", "f_err", "f_int")}


def _call(e, kp_x, kp_f, sigma):
    return hybrid_command(e["x_err"], e["xdot_err"], e["f_err"], e["f_int"], np.asarray(kp_x),
                          np.asarray(kp_f), np.asarray(sigma, float) * np.ones(6))


def test_sigma_zero_is_pure_motion_pd(errors):
    kp_x = np.array([1.0, 4.0, 9.0, 16.0, 25.0, 100.0])
    kp_f = np.full(6, 0.3)
    u = _call(errors, kp_x, kp_f, 0.0)
    expected = kp_x * errors["x_err"] + 2.0 * np.sqrt(kp_x) * errors["xdot_err"]
    np.testing.assert_allclose(u, expected, rtol=1e-12)
    # Force errors have no effect at all.
    changed = dict(errors, f_err=errors["f_err"] + 100.0, f_int=-errors["f_int"])
    np.testing.assert_array_equal(_call(changed, kp_x, kp_f, 0.0), u)


def test_sigma_one_is_pure_force_pi(errors):
    kp_x = np.full(6, 25.0)
    kp_f = np.array([0.001, 0.002, 0.005, 0.1, 0.2, 1.0])
    u = _call(errors, kp_x, kp_f, 1.0)
    np.testing.assert_allclose(u, kp_f * errors["f_err"] + 0.01 * kp_f * errors["f_int"],
                               rtol=1e-12)
    changed = dict(errors, x_err=errors["x_err"] * 50.0, xdot_err=-errors["xdot_err"])
    np.testing.assert_array_equal(_call(changed, kp_x, kp_f, 1.0), u)


def test_sigma_half_blends_and_sigma_selects_per_axis(errors):
    kp_x = np.full(6, 16.0)
    kp_f = np.full(6, 0.01)
    motion = _call(errors, kp_x, kp_f, 0.0)
    force = _call(errors, kp_x, kp_f, 1.0)
    np.testing.assert_allclose(_call(errors, kp_x, kp_f, 0.5), 0.5 * (motion + force),
                               rtol=1e-12)
    sigma = np.array([0.0, 0.0, 1.0, 0.0, 0.25, 1.0])
    mixed = _call(errors, kp_x, kp_f, sigma)
    np.testing.assert_allclose(mixed, (1 - sigma) * motion + sigma * force, rtol=1e-12)
    assert mixed[0] == motion[0] and mixed[2] == force[2]


def test_command_signs_follow_the_conventions():
    zero = np.zeros(6)
    # Goal above the tip: move up; tip moving up: damping brakes it.
    u = hybrid_command(np.array([0, 0, 0.01, 0, 0, 0]), zero, zero, zero, np.full(6, 25.0),
                       np.zeros(6), np.zeros(6))
    assert u[2] > 0
    u = hybrid_command(zero, -np.array([0, 0, 0.1, 0, 0, 0]), zero, zero, np.full(6, 25.0),
                       np.zeros(6), np.zeros(6))
    assert u[2] < 0
    # Want -10 N (press down), reading 0: move down.
    f_err = np.array([0, 0, -10.0, 0, 0, 0]) - zero
    u = hybrid_command(zero, zero, f_err, zero, np.zeros(6), np.full(6, 0.002), np.ones(6))
    assert u[2] == pytest.approx(-0.02)


# -- integral -----------------------------------------------------------------------------
def test_integral_only_where_sigma_is_positive():
    f_err = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    sigma = np.array([0.0, 0.5, 1.0, 0.0, 1.0, 0.0])
    out = integrate_force_error(np.zeros(6), f_err, sigma, 0.002, 20.0)
    np.testing.assert_allclose(out, sigma * f_err * 0.002)
    assert out[0] == 0.0 and out[3] == 0.0 and out[5] == 0.0


def test_integral_anti_windup_clamps_and_recovers_at_once():
    sigma = np.ones(6)
    f_int = np.zeros(6)
    push = np.array([10.0, -10.0, 10.0, -10.0, 10.0, -10.0])
    for _ in range(10_000):  # 20 s of a 10 N error: unclamped it would reach 200 N s
        f_int = integrate_force_error(f_int, push, sigma, 0.002, 20.0)
    np.testing.assert_allclose(f_int, np.sign(push) * 20.0)
    # The error reverses: the integral leaves the clamp immediately (no stored windup).
    f_int = integrate_force_error(f_int, -push, sigma, 0.002, 20.0)
    np.testing.assert_allclose(f_int, np.sign(push) * (20.0 - 0.02))
    # A huge error in one step is also clamped.
    out = integrate_force_error(np.zeros(6), np.full(6, 1e9), sigma, 0.002, 5.0)
    np.testing.assert_allclose(out, np.full(6, 5.0))


# -- saturate -----------------------------------------------------------------------------
def test_saturate_scales_by_magnitude_and_keeps_direction():
    u = np.array([0.2, -0.2, 0.01, 3.0, -0.1, -3.0])
    before = u.copy()
    out = saturate(u, 0.05, 0.5)
    np.testing.assert_array_equal(u, before)  # input untouched
    assert np.linalg.norm(out[:3]) == pytest.approx(0.05)
    assert np.linalg.norm(out[3:]) == pytest.approx(0.5)
    # same direction (a per-axis clip would give [0.05, -0.05, 0.01]: bent to the diagonal)
    np.testing.assert_allclose(out[:3] / np.linalg.norm(out[:3]), u[:3] / np.linalg.norm(u[:3]))
    np.testing.assert_allclose(out[3:] / np.linalg.norm(out[3:]), u[3:] / np.linalg.norm(u[3:]))
    # below the limits nothing changes; linear and angular parts are limited separately
    small = np.array([0.01, 0.02, -0.03, 0.1, 0.0, -0.2])
    np.testing.assert_array_equal(saturate(small, 0.05, 0.5), small)
    out = saturate(np.array([0.01, 0, 0, 100.0, 0, 0]), 0.05, 0.5)
    np.testing.assert_allclose(out, [0.01, 0, 0, 0.5, 0, 0])
    out = saturate(np.array([100.0, 0, 0, 0.1, 0, 0]), 0.05, 0.5)
    np.testing.assert_allclose(out, [0.05, 0, 0, 0.1, 0, 0])


# -- rotation_error -----------------------------------------------------------------------
def test_rotation_error_identity_and_tiny():
    np.testing.assert_allclose(rotation_error(np.eye(3), np.eye(3)), np.zeros(3), atol=1e-15)
    r = rodrigues([0.0, 1.0, 0.0], 1e-9)
    np.testing.assert_allclose(rotation_error(r, np.eye(3)), [0.0, 1e-9, 0.0], atol=1e-15)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 2, -3]])
@pytest.mark.parametrize("angle", [1e-4, 0.1, 1.0, 2.5, math.pi - 1e-3])
def test_rotation_error_known_rotations(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    r_cur = rodrigues([0.3, -0.5, 0.8], 0.7)  # non-trivial current orientation
    r_goal = rodrigues(a, angle) @ r_cur  # goal = current rotated by angle about a (world)
    np.testing.assert_allclose(rotation_error(r_goal, r_cur), a * angle, atol=1e-9)
    np.testing.assert_allclose(rotation_error(r_cur, r_goal), -a * angle, atol=1e-9)


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 0, 1], [1, 1, 0], [1, -2, 0.5]])
@pytest.mark.parametrize("delta", [0.0, 1e-8, 1e-7])
def test_rotation_error_near_pi(axis, delta):
    """At pi the sign of the axis is arbitrary; the magnitude and the line are not."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    angle = math.pi - delta
    v = rotation_error(rodrigues(a, angle), np.eye(3))
    assert np.all(np.isfinite(v))
    assert np.linalg.norm(v) == pytest.approx(angle, abs=1e-6)
    assert abs(float(v @ a)) == pytest.approx(angle, abs=1e-6)


def test_rotation_error_round_trips_random_rotation_vectors():
    rng = np.random.default_rng(3)
    for _ in range(200):
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, math.pi - 1e-3)
        a = axis / np.linalg.norm(axis)
        np.testing.assert_allclose(rotation_error(rodrigues(a, angle), np.eye(3)), a * angle,
                                   atol=1e-8)


# -- DLS IK -------------------------------------------------------------------------------
def test_dls_solves_a_well_conditioned_square_system():
    rng = np.random.default_rng(11)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    jac = q @ np.diag([2.0, 1.5, 1.2, 1.0, 0.8, 0.5])  # singular values 0.5..2
    dx = rng.normal(size=6) * 1e-3
    dq = dls_step(jac, dx, damping=1e-4)
    np.testing.assert_allclose(jac @ dq, dx, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(dq, np.linalg.solve(jac, dx), rtol=1e-6, atol=1e-12)
    # Zero damping is the exact inverse.
    np.testing.assert_allclose(dls_matrix(jac, 0.0), np.linalg.inv(jac), rtol=1e-10, atol=1e-12)


def test_dls_redundant_gives_minimum_norm_solution():
    rng = np.random.default_rng(12)
    jac = rng.normal(size=(6, 8))
    dx = rng.normal(size=6) * 1e-3
    dq = dls_step(jac, dx, damping=1e-5)
    np.testing.assert_allclose(jac @ dq, dx, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(dq, np.linalg.pinv(jac) @ dx, rtol=1e-5, atol=1e-12)
    assert dls_matrix(jac).shape == (8, 6)


@pytest.mark.parametrize("eps", [1e-3, 1e-6, 1e-9, 0.0])
def test_dls_stays_bounded_near_a_singularity(eps):
    rng = np.random.default_rng(13)
    u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    v, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    sv = np.array([1.0, 1.0, 0.8, 0.6, 0.5, eps])
    jac = u @ np.diag(sv) @ v.T
    lam = 0.01
    dx = u[:, 5] * 1e-3  # exactly along the lost direction: the worst case
    dq = dls_step(jac, dx, damping=lam)
    assert np.all(np.isfinite(dq))
    # |dq| = s / (s^2 + lam^2) |dx| <= |dx| / (2 lam)
    expected = eps / (eps * eps + lam * lam) * 1e-3
    assert np.linalg.norm(dq) == pytest.approx(expected, rel=1e-6, abs=1e-15)
    assert np.linalg.norm(dq) <= 1e-3 / (2 * lam) + 1e-15
    # Well-conditioned directions are still followed closely.
    dx_ok = u[:, 0] * 1e-3
    np.testing.assert_allclose(jac @ dls_step(jac, dx_ok, damping=lam), dx_ok, rtol=2e-4)


def test_dls_rejects_negative_damping():
    with pytest.raises(ValueError, match="damping"):
        dls_matrix(np.eye(6), -1.0)


# -- CommandLimits ------------------------------------------------------------------------
def test_command_limits_defaults_are_valid():
    lim = CommandLimits()
    assert (lim.v_max, lim.w_max, lim.int_limit) == (0.05, 0.5, 20.0)
    assert 0 < lim.max_pose_lead <= 0.05 and 0 < lim.max_rot_lead <= 0.5


@pytest.mark.parametrize("field, value", [
    ("v_max", 0.0), ("v_max", 1.5), ("v_max", -0.1),
    ("w_max", 0.0), ("w_max", 6.0),
    ("int_limit", 0.0), ("int_limit", -5.0), ("int_limit", 1e5),
    ("max_pose_lead", 0.0), ("max_pose_lead", 0.15),
    ("max_rot_lead", 0.0), ("max_rot_lead", 1.0),
    ("v_max", "fast"), ("w_max", None), ("int_limit", float("nan")),
])
def test_command_limits_reject_out_of_range(field, value):
    with pytest.raises(ConfigError) as info:
        CommandLimits(**{field: value})
    assert info.value.field == field
    assert field in str(info.value) and repr(value) in str(info.value)
