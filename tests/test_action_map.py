import numpy as np
import pytest

from bt_assembly.config import parse_yaml
from bt_assembly.control.hybrid import HybridGains
from bt_assembly.errors import ConfigError, PolicyError
from bt_assembly.learn.action_map import (
    ACTION_DIM,
    ActionRanges,
    ResidualCommand,
    blend_with_nominal,
    map_action,
    ranges_from_mapping,
    unmap,
)


def test_defaults_are_the_documented_ranges():
    r = ActionRanges()
    assert (r.twist_lin, r.twist_rot) == (0.01, 0.05)
    assert (r.kp_x_lo, r.kp_x_hi) == (5.0, 60.0)
    assert (r.kp_f_lin_lo, r.kp_f_lin_hi) == (0.0005, 0.004)
    assert (r.kp_f_rot_lo, r.kp_f_rot_hi) == (0.005, 0.05)
    assert (r.sigma_lo, r.sigma_hi) == (0.0, 1.0)


def test_extremes_and_middle_map_to_range_ends_and_midpoints():
    lo = map_action(-np.ones(ACTION_DIM))
    hi = map_action(np.ones(ACTION_DIM))
    mid = map_action(np.zeros(ACTION_DIM))
    np.testing.assert_allclose(lo.residual_twist, [-0.01] * 3 + [-0.05] * 3)
    np.testing.assert_allclose(hi.residual_twist, [0.01] * 3 + [0.05] * 3)
    np.testing.assert_allclose(lo.kp_x, 5.0)
    np.testing.assert_allclose(hi.kp_x, 60.0)
    np.testing.assert_allclose(lo.kp_f, [0.0005] * 3 + [0.005] * 3)
    np.testing.assert_allclose(hi.kp_f, [0.004] * 3 + [0.05] * 3)
    np.testing.assert_allclose(lo.sigma, 0.0)
    np.testing.assert_allclose(hi.sigma, 1.0)
    np.testing.assert_allclose(mid.residual_twist, 0.0)
    np.testing.assert_allclose(mid.kp_x, 32.5)
    np.testing.assert_allclose(mid.kp_f, [0.00225] * 3 + [0.0275] * 3)
    np.testing.assert_allclose(mid.sigma, 0.5)


def test_component_order_is_twist_kpx_kpf_sigma():
    a = np.zeros(ACTION_DIM)
    a[0] = 1.0      # X_a x
    a[6 + 2] = 1.0  # Kp^X z
    a[12 + 4] = -1.0  # Kp^F ry
    a[18 + 5] = 1.0  # sigma rz
    c = map_action(a)
    assert c.residual_twist[0] == pytest.approx(0.01)
    assert c.kp_x[2] == pytest.approx(60.0) and c.kp_x[1] == pytest.approx(32.5)
    assert c.kp_f[4] == pytest.approx(0.005)
    assert c.sigma[5] == pytest.approx(1.0) and c.sigma[4] == pytest.approx(0.5)


def test_unmap_inverts_map_and_map_clips():
    rng = np.random.default_rng(7)
    ranges = ActionRanges(twist_lin=0.02, kp_x_lo=1.0, kp_x_hi=400.0)
    for _ in range(20):
        a = rng.uniform(-1.5, 1.5, ACTION_DIM)
        np.testing.assert_allclose(unmap(map_action(a, ranges), ranges), np.clip(a, -1, 1),
                                   atol=1e-12)


def test_mapped_gains_are_valid_hybrid_gains():
    rng = np.random.default_rng(3)
    for _ in range(20):
        c = map_action(rng.uniform(-1, 1, ACTION_DIM))
        HybridGains(kp_x=c.kp_x, kp_f=c.kp_f, sigma=c.sigma)  # raises if out of range


def test_command_arrays_are_read_only():
    c = map_action(np.zeros(ACTION_DIM))
    with pytest.raises(ValueError):
        c.kp_x[0] = 1.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_gives_none(bad):
    a = np.zeros(ACTION_DIM)
    a[13] = bad
    assert map_action(a) is None


def test_wrong_action_shape_raises():
    with pytest.raises(PolicyError, match=r"shape \(24,\), got \(23,\)"):
        map_action(np.zeros(23))


def test_fixed_component_when_lo_equals_hi():
    r = ActionRanges(sigma_lo=1.0, sigma_hi=1.0)
    c = map_action(np.full(ACTION_DIM, -0.3), r)
    np.testing.assert_allclose(c.sigma, 1.0)
    np.testing.assert_allclose(unmap(c, r)[18:], 0.0)


@pytest.mark.parametrize("kwargs, field", [
    ({"kp_x_lo": 70.0}, "kp_x"),           # lo > hi (default hi 60)
    ({"kp_x_hi": 600.0}, "kp_x"),          # above HybridGains' 500
    ({"kp_f_rot_hi": 1.5}, "kp_f_rot"),    # above HybridGains' 1
    ({"sigma_hi": 1.5}, "sigma"),
    ({"twist_lin": 0.0}, "twist_lin"),
    ({"twist_rot": float("nan")}, "twist_rot"),
])
def test_invalid_ranges_raise_config_error(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        ActionRanges(**kwargs)
    assert exc.value.field == field


def test_ranges_from_yaml_mapping_with_line_numbers():
    doc = parse_yaml("twist_lin: 0.02\nkp_x: [10, 100]\nsigma: [0, 0.5]\n", file="env.yaml")
    r = ranges_from_mapping(doc, file="env.yaml")
    assert (r.twist_lin, r.kp_x_lo, r.kp_x_hi, r.sigma_hi) == (0.02, 10.0, 100.0, 0.5)
    bad = parse_yaml("twist_lin: 0.02\nkp_xx: [10, 100]\n", file="env.yaml")
    with pytest.raises(ConfigError, match=r"env\.yaml:2: .*kp_xx.*did you mean 'kp_x'"):
        ranges_from_mapping(bad, file="env.yaml")


def test_blend_replace_uses_policy_gains():
    c = map_action(np.linspace(-1, 1, ACTION_DIM))
    g = blend_with_nominal(np.full(6, 100.0), np.full(6, 0.01), np.zeros(6), c, "replace")
    np.testing.assert_array_equal(g.kp_x, c.kp_x)
    np.testing.assert_array_equal(g.kp_f, c.kp_f)
    np.testing.assert_array_equal(g.sigma, c.sigma)
    np.testing.assert_array_equal(g.residual_twist, c.residual_twist)


def test_blend_twist_only_keeps_nominal_gains_and_none_falls_back():
    c = map_action(np.linspace(-1, 1, ACTION_DIM))
    g = blend_with_nominal(100.0, 0.01, [0, 0, 1, 0, 0, 0], c, "twist_only")
    np.testing.assert_array_equal(g.kp_x, np.full(6, 100.0))
    np.testing.assert_array_equal(g.sigma, [0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(g.residual_twist, c.residual_twist)
    for mode in ("replace", "twist_only"):
        n = blend_with_nominal(100.0, 0.01, 0.0, None, mode)
        np.testing.assert_array_equal(n.kp_x, np.full(6, 100.0))
        np.testing.assert_array_equal(n.kp_f, np.full(6, 0.01))
        np.testing.assert_array_equal(n.residual_twist, np.zeros(6))


def test_blend_rejects_unknown_mode_and_bad_shapes():
    c = ResidualCommand(*(np.zeros(6) for _ in range(4)))
    with pytest.raises(ConfigError, match="'replace'"):
        blend_with_nominal(1.0, 0.01, 0.0, c, "add")
    with pytest.raises(ConfigError, match="nominal_kp_f"):
        blend_with_nominal(1.0, np.zeros(5), 0.0, c)
