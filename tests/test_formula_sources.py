"""The shared formulas of ``qtoc_envs.physics`` against checks written independently here.

* DI minimum time (:mod:`qtoc_envs.physics.minimum_time`) to any target against the sampled
  LP minimum horizon (``baselines.stpm.discrete_minimum_time``: exact ZOH by ``expm``, HiGHS),
  and its explicit edge cases;
* the abstract two-mass exact response (:mod:`qtoc_envs.physics.exact_response`) against
  ``solve_ivp`` of (10.11) written here, and the steady state (10.14)
  (:mod:`qtoc_envs.physics.steady_state`) as an equilibrium of the plant's (10.11) on the
  invariant x_1 = k_1(x_0 − σx_3);
* Γ_12 (:mod:`qtoc_envs.physics.switching_curves`) against ``solve_ivp`` of the TI (9.1)
  backward from the target, with a load (unequal limits);
* the PMSM current equation the controllers' Euler prediction calls
  (``plants.pmsm_current_derivative`` through ``control.predict.pmsm_euler``) against the
  stationary-frame model (2.25) with the inductance matrix, and the Euler step's O(h²) error
  against ``solve_ivp``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from baselines import stpm
from qtoc_envs.control.predict import pmsm_euler
from qtoc_envs.physics import exact_response, steady_state, switching_curves
from qtoc_envs.physics.minimum_time import di_minimum_time, di_time, di_times
from qtoc_envs.physics.params import PMSM_TABLE_2_1, DIParams, abstract_preset
from qtoc_envs.physics.plants import PLANTS


# ----------------------------------------------------------------------------- DI minimum time
@pytest.mark.parametrize("start,target,d", [
    ((0.3, -1.0), (0.5, 0.4), 0.0),        # pass through a moving target
    ((-0.2, 2.0), (-0.6, -1.5), 0.1),      # with a load: unequal limits
    ((0.0, -6.0), (0.2, 0.0), -0.2),       # a coast on the x_0 limit
    ((0.9, 0.0), (0.0, 0.0), 0.0),         # to rest
    ((-1.0, 3.0), (1.0, 3.0), 0.0),        # from one limit to the other
])
def test_di_time_to_any_target_against_the_sampled_lp(start, target, d):
    """The continuous optimum is never above the sampled one and at most a sample or two below."""
    p, h = DIParams(1.0, 1.0, 1.0, 1.0), 0.02
    t_lp, _ = stpm.discrete_minimum_time(p, start, target, d, h=h)
    t = di_time(start[0] - d, start[1], target[0] - d, target[1], p.u_max / p.tau0, p.tau1,
                -p.x0_max - d, p.x0_max - d)
    assert t - 1e-9 <= t_lp <= t + 2 * h, (t, t_lp)
    assert di_times(start[0] - d, start[1], np.array([target[0] - d]), np.array([float(target[1])]),
                    1.0, 1.0, -1.0 - d, 1.0 - d)[0] == t


def test_di_time_edge_cases_are_explicit():
    p = DIParams(1.0, 1.0, 1.0, 1.0)
    assert di_time(0.0, 0.0, 1.5, 0.0, 1.0, 1.0, -1.0, 1.0) == math.inf           # target beyond the limit
    assert di_time(0.2, 0.1, 0.2, 0.1, 1.0, 1.0, -1.0, 1.0) == 0.0                # already there
    assert di_minimum_time(p, (1.0, -2.0), 0.0) == pytest.approx(1.5 + 1.0)  # on the limit: coast 1.5, ramp 1
    with pytest.raises(ValueError, match="x0"):
        di_minimum_time(p, (1.1, 0.0), 0.0)
    with pytest.raises(ValueError, match="d"):
        di_minimum_time(p, (0.0, 0.0), 0.0, d=1.0)
    with pytest.raises(ValueError, match="target"):
        di_minimum_time(p, (0.0, 0.0), (0.5, 1.0), d=0.0)
    with pytest.raises(ValueError, match="a, c"):
        di_times(0.0, 0.0, np.zeros(3), np.zeros(2), 1.0, 1.0, -1.0, 1.0)


# ----------------------------------------------------------------------------- abstract two-mass
def _tms_rhs(p, u, d):
    """(10.11): ẋ_0 = u/τ_0, ẋ_1 = −ω_c x_2 + k_u u, ẋ_2 = ω_c x_1 + k_d d, ẋ_3 = x_2/τ_3."""
    return lambda t, x: [u / p.tau0, -p.omega_c * x[2] + p.k_u * u, p.omega_c * x[1] + p.k_d * d, x[2] / p.tau3]


def test_two_mass_response_against_solve_ivp():
    p = abstract_preset("two_mass", "continuous")
    rng = np.random.default_rng(4)
    for _ in range(12):
        x = rng.normal(size=4) * [5.0, 1.0, 50.0, 5.0]
        u, d = rng.uniform(-1, 1) * p.u_max, rng.uniform(-2, 2)
        t = rng.uniform(0.0, 4.0) / p.omega_c * 2 * math.pi
        ref = solve_ivp(_tms_rhs(p, u, d), (0.0, t), x, rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]
        w = p.omega_c
        args = (x[0], x[1], x[2], x[3], u, t, math.cos(w * t), math.sin(w * t), d, p.tau0, p.tau3, w, p.k_u, p.k_d)
        got = exact_response.PY.two_mass_response(*args)
        scale = np.abs(ref) + np.abs(x) + 1.0
        assert np.all(np.abs(np.array(got) - ref) <= 1e-9 * scale), (got, ref)
        assert exact_response.two_mass_response(*args) == got          # compiled = plain Python
        # the STPM's array form at the same t: the same numbers
        assert np.array_equal(stpm.two_mass_response(x, u, np.array([t]), d, p)[0], np.array(got))


def test_two_mass_steady_state_is_an_equilibrium_on_the_invariant():
    """(10.14): the plant's (10.11) right-hand side vanishes there at u = 0, and x_1 = k_1(x_0 − σx_3)."""
    p = abstract_preset("two_mass", "continuous")
    rhs, kern = PLANTS["abstract_two_mass"].rhs_row, p.kernel()
    out = np.empty(4)
    for x3, d in ((7.0, 0.0), (-3.0, 1.5), (2.0, -2.4)):
        x = np.array(steady_state.two_mass_steady_state(p.sigma, p.k_d, p.omega_c, x3, d))
        assert tuple(x) == steady_state.PY.two_mass_steady_state(p.sigma, p.k_d, p.omega_c, x3, d)
        rhs(x, np.zeros(1), d, kern, out)
        assert np.allclose(out, 0.0, atol=1e-9 * (1 + abs(x).max()))
        assert x[3] == x3 and x[2] == 0.0
        assert x[1] == pytest.approx(p.k1 * (x[0] - p.sigma * x[3]), rel=1e-12, abs=1e-12)


# ----------------------------------------------------------------------------- Γ_12
def test_gamma12_against_backward_integration_with_a_load():
    """Γ^± (9.15, corrected): the TI (9.1) run backward from the target with ∓û until e_0 meets its
    limit, then with u = 0; every point lies on Γ_12 (the limits hi = x̂_0 − d, lo = −x̂_0 − d)."""
    p = abstract_preset("ti", "continuous")
    for d in (0.0, 1.3, -2.0):
        lo, hi = -p.x0_max - d, p.x0_max - d
        for lim, u in ((hi, -p.u_max), (lo, p.u_max)):
            f = lambda t, e, u=u: [u / p.tau0, e[0] / p.tau1, e[1] / p.tau2]   # noqa: E731 (error coordinates)
            t1 = abs(lim) * p.tau0 / p.u_max
            arc = solve_ivp(f, (0.0, -t1), [0.0, 0.0, 0.0], rtol=1e-12, atol=1e-14, dense_output=True)
            hold = solve_ivp(lambda t, e: [0.0, e[0] / p.tau1, e[1] / p.tau2], (0.0, -0.05), arc.y[:, -1],
                             rtol=1e-12, atol=1e-14, dense_output=True)
            pts = np.hstack([arc.sol(np.linspace(0, -t1, 9)[1:]), hold.sol(np.linspace(0, -0.05, 9)[1:])])
            for e in pts.T:
                g = switching_curves.PY.gamma12(e[1], p.tau0, p.tau1, p.tau2, p.u_max, lo, hi)
                assert e[2] == pytest.approx(g, abs=1e-8 * max(1.0, abs(e[2])))
                assert switching_curves.gamma12(e[1], p.tau0, p.tau1, p.tau2, p.u_max, lo, hi) == pytest.approx(
                    g, rel=1e-14, abs=1e-300)


# ----------------------------------------------------------------------------- PMSM current equation
def _pmsm_alphabeta_derivative(i, v, w, th, m):
    """(2.25) with the symmetric inductance matrix: L(θ) di/dt = v − r_s i − ω (∂L/∂θ) i − ω ψ_m (−sin θ, cos θ)."""
    l0, l2 = 0.5 * (m.L_d + m.L_q), 0.5 * (m.L_d - m.L_q)
    c2, s2 = math.cos(2 * th), math.sin(2 * th)
    L = np.array([[l0 + l2 * c2, l2 * s2], [l2 * s2, l0 - l2 * c2]])
    dL = np.array([[-2 * l2 * s2, 2 * l2 * c2], [2 * l2 * c2, 2 * l2 * s2]])
    rhs = np.asarray(v) - m.r_s * np.asarray(i) - w * dL @ i - w * m.psi_m * np.array([-math.sin(th), math.cos(th)])
    return np.linalg.solve(L, rhs)


def test_pmsm_prediction_is_an_euler_step_of_the_stationary_frame_model():
    m = PMSM_TABLE_2_1
    rng = np.random.default_rng(5)
    for _ in range(10):
        i = rng.uniform(-8, 8, 2)
        w, th = rng.uniform(-1000, 1000), rng.uniform(-math.pi, math.pi)
        v = rng.uniform(-300, 300, (3, 2))
        h = 30e-6
        pred = pmsm_euler(i[0], i[1], w, th, np.ascontiguousarray(v), m.r_s, m.psi_m, m.L_d, m.L_q, h, th)
        for k in range(3):
            want = _pmsm_alphabeta_derivative(i, v[k], w, th, m)
            assert np.allclose((pred[k, :2] - i) / h, want, rtol=1e-8, atol=1e-6 * np.abs(want).max())
        # the step's error against the model integrated with the rotor turning: O(h²)
        errs = []
        for hh in (h, h / 2):
            ex = solve_ivp(lambda t, x: _pmsm_alphabeta_derivative(x, v[0], w, th + w * t, m), (0.0, hh), i,
                           rtol=1e-12, atol=1e-12).y[:, -1]
            pr = pmsm_euler(i[0], i[1], w, th, np.ascontiguousarray(v[:1]), m.r_s, m.psi_m, m.L_d, m.L_q, hh, th)
            errs.append(np.abs(pr[0, :2] - ex).max())
        assert errs[1] <= 0.3 * errs[0] + 1e-12, errs
