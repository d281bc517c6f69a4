"""Two-level inverter: the switching-state table, Clarke/Park, SVM and centre-aligned PWM.

Every expected value below comes from thesis-notes §2.1 or from an independent construction
(hexagon edge normals, a least-squares solve), not from the module under test.
"""
import math

import numpy as np
import pytest

from qtoc_envs.physics import inverter as inv

S3 = math.sqrt(3.0)
V_DC = 565.0

#: thesis-notes §2.1 table: k -> ((s_a, s_b, s_c), α/v_dc, β/v_dc, angle [deg] or None).
TABLE = {
    0: ((0, 0, 0), 0.0, 0.0, None),
    7: ((1, 1, 1), 0.0, 0.0, None),
    1: ((1, 0, 0), 2 / 3, 0.0, 0.0),
    3: ((1, 1, 0), 1 / 3, S3 / 3, 60.0),
    2: ((0, 1, 0), -1 / 3, S3 / 3, 120.0),
    6: ((0, 1, 1), -2 / 3, 0.0, 180.0),
    4: ((0, 0, 1), -1 / 3, -S3 / 3, 240.0),
    5: ((1, 0, 1), 1 / 3, -S3 / 3, 300.0),
}

#: Inner normals of the hexagon's six edges (the edges sit between adjacent vertices at
#: 0°, 60°, …, so their normals point at 30°, 90°, …); the apothem is v_dc/√3.
EDGE_NORMALS = np.array([[math.cos(math.radians(30 + 60 * j)), math.sin(math.radians(30 + 60 * j))]
                         for j in range(6)])
APOTHEM = V_DC / S3


def hexagon_gauge(v):
    """max_j n_j·v / apothem: < 1 inside, = 1 on the boundary (independent of the module)."""
    return np.max(np.asarray(v) @ EDGE_NORMALS.T, axis=-1) / APOTHEM


@pytest.mark.parametrize("k", range(8))
def test_switching_state_table(k):
    (sa, sb, sc), alpha, beta, angle = TABLE[k]
    assert tuple(inv.SWITCH_STATES[k]) == (sa, sb, sc)
    assert k == sa + 2 * sb + 4 * sc                      # k is the binary s_c s_b s_a
    np.testing.assert_allclose(inv.VECTORS[k], [alpha, beta], atol=1e-15)
    np.testing.assert_allclose(inv.switching_voltage(np.array([k]), V_DC)[0], [V_DC * alpha, V_DC * beta],
                               atol=1e-12)
    if angle is not None:
        assert math.isclose(math.hypot(alpha, beta), 2 / 3, rel_tol=1e-14)
        assert math.isclose(math.degrees(math.atan2(beta, alpha)) % 360, angle, abs_tol=1e-12)


def test_hexagon_order_is_counter_clockwise():
    angles = [TABLE[k][3] for k in inv.HEXAGON_ORDER]
    assert angles == [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]


def test_clarke_round_trips():
    rng = np.random.default_rng(1)
    ab = rng.normal(size=(50, 2))
    np.testing.assert_allclose(inv.clarke(inv.inverse_clarke(ab)), ab, atol=1e-14)
    abc = rng.normal(size=(50, 3))
    abc -= abc.mean(axis=1, keepdims=True)                 # no zero sequence: the pseudo-inverse is exact
    np.testing.assert_allclose(inv.inverse_clarke(inv.clarke(abc)), abc, atol=1e-14)
    # amplitude invariance: a balanced three-phase set of amplitude A maps to |x| = A
    th = rng.uniform(-math.pi, math.pi, 50)
    bal = 3.0 * np.stack([np.cos(th), np.cos(th - 2 * math.pi / 3), np.cos(th + 2 * math.pi / 3)], axis=1)
    np.testing.assert_allclose(inv.clarke(bal), 3.0 * np.stack([np.cos(th), np.sin(th)], axis=1), atol=1e-13)


def test_park_round_trips_and_rotation():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(50, 2))
    th = rng.uniform(-10, 10, 50)
    np.testing.assert_allclose(inv.inverse_park(inv.park(x, th), th), x, atol=1e-13)
    np.testing.assert_allclose(inv.park(inv.inverse_park(x, th), th), x, atol=1e-13)
    # a vector at angle θ + φ is (|x| cos φ, |x| sin φ) in the frame at θ
    phi = rng.uniform(-math.pi, math.pi, 50)
    v = np.stack([np.cos(th + phi), np.sin(th + phi)], axis=1)
    np.testing.assert_allclose(inv.park(v, th), np.stack([np.cos(phi), np.sin(phi)], axis=1), atol=1e-13)


def _references(rng, n, gauge_lo, gauge_hi):
    """n αβ references whose hexagon gauge lies in [gauge_lo, gauge_hi], every direction."""
    phi = rng.uniform(-math.pi, math.pi, n)
    phi[:12] = np.radians(np.arange(12) * 30.0)           # vertices and edge midpoints too
    unit = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    g = rng.uniform(gauge_lo, gauge_hi, n)
    return unit * (g / hexagon_gauge(unit))[:, None]


def test_svm_round_trip_inside_hexagon():
    rng = np.random.default_rng(3)
    v = _references(rng, 2000, 0.0, 1.0)
    v[12] = 0.0
    duty = inv.svm_duty_cycles(v, V_DC)
    assert duty.shape == (2000, 3)
    assert np.all(duty >= 0.0) and np.all(duty <= 1.0)
    np.testing.assert_allclose(inv.duty_voltage(duty, V_DC), v, atol=1e-9)
    # symmetric zero split: the duties are centred in [0, 1] (min + max = 1)
    np.testing.assert_allclose(duty.min(axis=1) + duty.max(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(inv.project_to_hexagon(v, V_DC), v, atol=1e-12)


def test_projection_outside_hexagon_along_the_ray():
    rng = np.random.default_rng(4)
    v = _references(rng, 2000, 1.0001, 5.0)
    p = inv.project_to_hexagon(v, V_DC)
    np.testing.assert_allclose(hexagon_gauge(p), 1.0, atol=1e-12)   # on the boundary
    cross = v[:, 0] * p[:, 1] - v[:, 1] * p[:, 0]
    np.testing.assert_allclose(cross / np.hypot(*v.T) ** 2, 0.0, atol=1e-12)   # same ray …
    assert np.all(np.sum(v * p, axis=1) > 0)                                    # … same direction
    # δ_a + δ_b = 1: the two bounding active vectors alone synthesise it (least squares, independent)
    order = np.array(inv.HEXAGON_ORDER)
    sector = np.floor((np.arctan2(p[:, 1], p[:, 0]) % (2 * math.pi)) / (math.pi / 3)).astype(int) % 6
    for j in range(0, 2000, 97):
        a = V_DC * np.stack([inv.VECTORS[order[sector[j]]], inv.VECTORS[order[(sector[j] + 1) % 6]]], axis=1)
        delta = np.linalg.solve(a, p[j])
        assert np.all(delta >= -1e-12)
        assert math.isclose(delta.sum(), 1.0, abs_tol=1e-12)
    duty = inv.svm_duty_cycles(v, V_DC)
    assert np.all(duty >= 0.0) and np.all(duty <= 1.0)
    np.testing.assert_allclose(inv.duty_voltage(duty, V_DC), p, atol=1e-9)
    # the largest and smallest duty span the whole period: no zero vector left
    np.testing.assert_allclose(duty.max(axis=1) - duty.min(axis=1), 1.0, atol=1e-9)


def test_pwm_segments_average_is_the_duty_voltage():
    rng = np.random.default_rng(5)
    duty = np.concatenate([rng.uniform(0, 1, (500, 3)),
                           inv.svm_duty_cycles(_references(rng, 500, 0.0, 1.5), V_DC),
                           np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.5, 0.5], [1.0, 0.0, 0.3]])])
    frac, volt = inv.pwm_segments(duty, V_DC)
    assert frac.shape == (duty.shape[0], 7) and volt.shape == (duty.shape[0], 7, 2)
    assert np.all(frac >= 0.0)
    np.testing.assert_allclose(frac.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.einsum("ns,nsk->nk", frac, volt), inv.duty_voltage(duty, V_DC), atol=1e-9)
    # centre-aligned: the pattern is symmetric about the middle of the period …
    np.testing.assert_allclose(frac, frac[:, ::-1], atol=1e-14)
    # … and every segment voltage is one of the eight switching-state voltages
    dist = np.linalg.norm(volt[:, :, None, :] - V_DC * inv.VECTORS[None, None], axis=-1).min(axis=-1)
    assert np.all(dist < 1e-9)
    # each period starts in v_0 (all phases off) when no duty is 1 (sampling at the carrier peak)
    inner = np.all(duty < 1.0, axis=1)
    np.testing.assert_allclose(volt[inner, 0], 0.0, atol=1e-12)
