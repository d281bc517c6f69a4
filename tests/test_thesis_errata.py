"""Corrections of docs/thesis-notes.md that no other test checks directly, and its §1 and §14 numbers.

Each check compares the corrected form with something it must agree with (a symmetric
inductance matrix mapped by the Clarke transform, the plant's right-hand side, the matrix
exponential of the ODE a closed form claims to solve, the circles of the two-mass rollback) and shows
that the printed form does not.
The numbers are the tables' parameters put through the thesis's formulas.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from qtoc_envs.physics import params as P
from qtoc_envs.physics.plants import PLANTS

PMSM = P.PMSM_TABLE_2_1
IM = P.IM_TABLE_2_2
TMS = P.TWO_MASS_TABLE_10_1
CLARKE = (2.0 / 3.0) * np.array([[1.0, -0.5, -0.5], [0.0, math.sqrt(3) / 2, -math.sqrt(3) / 2]])     # (2.2)
CLARKE_INV = np.array([[1.0, 0.0], [-0.5, math.sqrt(3) / 2], [-0.5, -math.sqrt(3) / 2]])          # (2.3)


def _rot(th: float) -> np.ndarray:
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])


def test_erratum_1_abc_saliency_block():
    """(2.15)–(2.20): the symmetric block (2/3)L_Δ cos(2θ − φ_i − φ_j) plus the symmetric-winding part
    (2.16)–(2.17) maps to L_Σ I + L_Δ [[cos 2θ, sin 2θ], [sin 2θ, −cos 2θ]] = T diag(L_d, L_q) Tᵀ (2.24);
    the printed circulant block is not symmetric."""
    L_sigma, L_delta = 0.5 * (PMSM.L_d + PMSM.L_q), 0.5 * (PMSM.L_d - PMSM.L_q)
    L_m = 4e-3                                       # any split L_Σ = L_l + (3/2) L_m (2.18)
    L_l = L_sigma - 1.5 * L_m
    phi = np.array([0.0, 2 * math.pi / 3, 4 * math.pi / 3])
    winding = (L_l + L_m) * np.eye(3) + (-L_m / 2) * (np.ones((3, 3)) - np.eye(3))
    for th in np.linspace(-3.0, 3.0, 13):
        sym = (2.0 / 3.0) * L_delta * np.cos(2 * th - phi[:, None] - phi[None, :])
        l_ab = CLARKE @ (winding + sym) @ CLARKE_INV                                 # (2.19)
        c2, s2 = math.cos(2 * th), math.sin(2 * th)
        expected = L_sigma * np.eye(2) + L_delta * np.array([[c2, s2], [s2, -c2]])
        np.testing.assert_allclose(l_ab, expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(expected, _rot(th) @ np.diag([PMSM.L_d, PMSM.L_q]) @ _rot(th).T, atol=1e-15)
        printed = np.array([[np.cos(2 * th + k * 2 * math.pi / 3) for k in (0, 1, 2)],
                            [np.cos(2 * th + k * 2 * math.pi / 3) for k in (2, 0, 1)],
                            [np.cos(2 * th + k * 2 * math.pi / 3) for k in (1, 2, 0)]])
        if abs(math.sin(2 * th)) > 0.1:
            assert np.abs(printed - printed.T).max() > 0.1


def _im_flux_frame_state(i_q: float, omega_r: float, theta_k: float):
    """A magnetised IM in the flux frame at |ψ| = 0.6 Wb, i_d = ψ/L_m, and its slip frequency (2.54)."""
    psi_d = 0.6
    i_d = psi_d / IM.L_m
    w_k = omega_r + IM.L_m * i_q / (IM.tau_r * psi_d)
    t = _rot(theta_k)
    x = np.concatenate([t @ [i_d, i_q], t @ [psi_d, 0.0], [omega_r, theta_k]])
    return x, i_d, psi_d, w_k, t


@pytest.mark.parametrize("i_q, omega_r", [(6.8, 2 * math.pi * 50), (-3.0, 2 * math.pi * 20), (9.0, -100.0)])
def test_erratum_7_im_steady_state_voltages(i_q, omega_r):
    """§8.1: with v_d = r_s i_d − σL_s ω_k i_q, v_q = r_σ i_q + σL_s ω_k i_d + k_r ω_r ψ_d the plant's (2.56)
    is in steady state in the flux frame (di⃗/dt = ω_k J i⃗, dψ⃗/dt = ω_k J ψ⃗); the printed v_q is not."""
    x, i_d, psi_d, w_k, t = _im_flux_frame_state(i_q, omega_r, 0.4)
    sls = IM.sigma * IM.L_s
    v_d = IM.r_s * i_d - sls * w_k * i_q
    v_q = IM.r_sigma * i_q + sls * w_k * i_d + IM.k_r * omega_r * psi_d
    assert math.isclose(v_q, IM.r_s * i_q + w_k * IM.L_s * i_d, rel_tol=1e-12)
    jrot = np.array([[0.0, -1.0], [1.0, 0.0]])

    def residual(vd, vq):
        dx = PLANTS["im_held"].rhs(x[None, :], (t @ [vd, vq])[None, :], np.zeros(1), IM.kernel())[0]
        return np.concatenate([dx[:2] - w_k * jrot @ x[:2], dx[2:4] - w_k * jrot @ x[2:4]])

    assert np.abs(residual(v_d, v_q)).max() < 1e-9 * abs(i_q / IM.tau_sigma)
    printed_v_q = IM.r_sigma - IM.k_r * omega_r * psi_d + w_k * i_d
    assert np.abs(residual(v_d, printed_v_q)).max() > 1.0


def test_errata_15_16_flux_step_closed_form():
    """(6.7)–(6.9) corrected: with p_{0,1} = ½(1/τ_r ∓ √(1/τ_r² + 4L_m²/(σL_rL_sτ_r²))) as decay rates, the
    closed forms solve the flux branch (6.1) at rest without its −i_d/τ_σ term (matrix exponential,
    1e-9 relative); the eigenvalues are +20.96 and −25.79 s⁻¹."""
    m = IM
    sls = m.sigma * m.L_s
    u = P.u_max(P.V_DC_DEFAULT, "finite")
    root = math.sqrt(1 / m.tau_r**2 + 4 * m.L_m**2 / (m.sigma * m.L_r * m.L_s * m.tau_r**2))
    p0, p1 = 0.5 * (1 / m.tau_r - root), 0.5 * (1 / m.tau_r + root)
    a = np.array([[0.0, m.k_r / (m.tau_r * sls)], [m.L_m / m.tau_r, -1 / m.tau_r]])
    np.testing.assert_allclose(sorted(np.linalg.eigvals(a).real), [-p1, -p0], rtol=1e-12)
    assert math.isclose(-p0, 20.96, abs_tol=5e-3) and math.isclose(-p1, -25.79, abs_tol=5e-3)
    big = np.zeros((3, 3))
    big[:2, :2], big[0, 2] = a, u / sls
    for t in (1e-4, 1e-3, 1e-2, 0.05):
        i_exact, psi_exact = expm(big * t)[:2, 2]
        psi = (1 / sls) * (m.L_m / m.tau_r) * u / (p1 - p0) * ((1 - math.exp(-p0 * t)) / p0
                                                             - (1 - math.exp(-p1 * t)) / p1)
        i_d = u * t / sls + (m.k_r * m.L_m / (sls**2 * m.tau_r**2)) * u / (p1 - p0) * (
            (p0 * t - 1 + math.exp(-p0 * t)) / p0**2 - (p1 * t - 1 + math.exp(-p1 * t)) / p1**2)
        assert math.isclose(psi, psi_exact, rel_tol=1e-9) and math.isclose(i_d, i_exact, rel_tol=1e-9)
    # the printed roots (the eigenvalues) used as decay rates grow the wrong mode
    t = 0.05
    psi_printed = (1 / sls) * (m.L_m / m.tau_r) * u / (p0 - p1) * ((1 - math.exp(p1 * t)) / -p1
                                                                 - (1 - math.exp(p0 * t)) / -p0)
    assert not math.isclose(psi_printed, expm(big * t)[1, 2], rel_tol=0.1)


def test_errata_18_22_resonances():
    """(7.8) with Table 2.1: ω = 2π·13.558 rad/s (printed 2π·11.389); (8.7) with Table 2.2 at 0.6 Wb:
    ω = 2π·11.618 rad/s (printed 2π·7.558)."""
    m = PMSM
    w_pmsm = math.sqrt(3 * m.p**2 * m.psi_m**2 / (2 * m.L_q * m.J_m))
    assert math.isclose(w_pmsm / (2 * math.pi), 13.558, abs_tol=5e-4)
    # the printed value would need J = 12.13e-3 kg m²
    assert math.isclose(3 * m.p**2 * m.psi_m**2 / (2 * m.L_q * (2 * math.pi * 11.389) ** 2), 12.13e-3, rel_tol=1e-3)
    i = IM
    w_im = math.sqrt(3 * i.p**2 * i.k_r * 0.6**2 / (2 * i.sigma * i.L_s * i.J_m) * i.L_s / i.L_m)
    assert math.isclose(w_im / (2 * math.pi), 11.618, abs_tol=5e-4)


def test_section_1_derived_constants():
    """§1.2 and §1.3: the IM and two-mass constants as the parameter classes compute them."""
    assert math.isclose(IM.k_r, 0.979064, abs_tol=5e-7)
    assert math.isclose(IM.sigma, 0.0414336, abs_tol=5e-8)
    assert math.isclose(IM.r_sigma, 4.00495, abs_tol=5e-6)
    assert math.isclose(IM.tau_sigma, 3.3603e-3, abs_tol=5e-8)
    assert math.isclose(IM.tau_r, 0.206879, abs_tol=5e-7)
    assert math.isclose(0.6 / IM.L_m, 1.8868, abs_tol=5e-5)
    assert math.isclose(TMS.omega_c, 330.762, abs_tol=5e-4)
    assert math.isclose(TMS.omega_c / (2 * math.pi), 52.642, abs_tol=5e-4)
    a = P.AbstractTwoMassParams.from_two_mass(TMS, P.T_MAX_TWO_MASS, "continuous")
    assert math.isclose(a.k1, 2.77794, abs_tol=5e-6) and math.isclose(a.sigma, 1.370391, abs_tol=5e-7)
    assert math.isclose(a.k_u, 254.519, abs_tol=5e-4) and math.isclose(a.k_d, 340.329, abs_tol=5e-4)
    assert math.isclose(a.tau0, 0.0109145, abs_tol=5e-8) and math.isclose(a.tau3, 0.0115094, abs_tol=5e-8)


def test_section_14_timing_ratios_and_voltages():
    """§14: the "233 times" and "about 50 times" ratios at v_dc = 565.7 V, the 9.58 N m current, û at 565 V,
    the FS torque increment, the back-emf at 2π·150 rad/s and the IM's steady-state voltage at 6 N m."""
    m = PMSM
    tau0 = 2 * m.L_q / (3 * m.p * m.psi_m)
    period = 2 * math.pi / math.sqrt(3 * m.p**2 * m.psi_m**2 / (2 * m.L_q * m.J_m))
    assert math.isclose(period / (tau0 * 9.58 / P.u_max(565.7, "finite")), 230.4, abs_tol=0.05)
    assert math.isclose((2 * math.pi / TMS.omega_c) / (tau0 * 10.24 / P.u_max(565.7, "continuous")), 50.0, abs_tol=0.05)
    i_n = np.linspace(9.0, 10.0, 100001)
    te = np.array([m.torque(*m.mtpa_currents(a)) for a in i_n])
    assert math.isclose(i_n[np.argmin(np.abs(te - 9.58))], 9.362, abs_tol=5e-4)
    assert math.isclose(P.u_max(565.0, "finite"), 326.2, abs_tol=0.05)
    assert math.isclose(P.u_max(565.0, "continuous"), 293.6, abs_tol=0.05)
    assert math.isclose(P.H_FINITE * P.u_max(565.0, "finite") / tau0, 0.918, abs_tol=5e-4)
    assert math.isclose(P.H_FINITE * P.u_max(565.7, "finite") / tau0, 0.919, abs_tol=5e-4)
    assert math.isclose(m.psi_m * 2 * math.pi * 150, 213.0, abs_tol=0.05)
    i_q = 6.0 / (1.5 * IM.p * IM.k_r * 0.6)
    _, i_d, psi_d, w_k, _ = _im_flux_frame_state(i_q, 2 * math.pi * 50, 0.0)
    sls = IM.sigma * IM.L_s
    v = math.hypot(IM.r_s * i_d - sls * w_k * i_q, IM.r_sigma * i_q + sls * w_k * i_d + IM.k_r * 2 * math.pi * 50 * psi_d)
    assert math.isclose(v, 221.7, abs_tol=0.05)


def _two_mass_model():
    from baselines.two_mass import TwoMassModel

    p = P.abstract_preset("two_mass", "continuous")
    return p, TwoMassModel(p, p.u_max, P.H_CONTINUOUS)


@pytest.mark.parametrize("d", [0.0, 2.0, -1.5])
def test_erratum_32_rollback_circle_meets_the_contraction_circle(d):
    """(10.29)–(10.31) corrected: inside either disk R^± (centres at x_1 = −k_d d/ω_c) the chosen u_r rolls
    back on a circle around C = (−k_d d/ω_c, k_u u_r/ω_c) that meets the contraction circle (centre
    (−k_d d/ω_c, −k_u u_r/ω_c), radius r), i.e. r ≤ ‖x − C‖ ≤ 3r; the printed labels (−u_r) never do."""
    p, m = _two_mass_model()
    g = m.targets(3.0, d)
    c1, r = -p.k_d * d / p.omega_c, m.r
    assert g["x1ss"] == pytest.approx(c1)
    rng = np.random.default_rng(0)
    for _ in range(400):
        rad, ang = r * math.sqrt(rng.uniform(0.0, 0.98)), rng.uniform(0, 2 * math.pi)
        side = rng.choice([-1.0, 1.0])                      # R⁺: centre (c1, −r); R⁻: centre (c1, +r)
        x1, x2 = c1 + rad * math.cos(ang), side * r + rad * math.sin(ang)
        u_r = m.rollback_sign(np.array([0.0, x1, x2, 0.0]), g)
        assert u_r == pytest.approx(-side * p.u_max)
        for u, meets in ((u_r, True), (-u_r, False)):
            dist = math.hypot(x1 - c1, x2 - p.k_u * u / p.omega_c)
            assert (r * (1 - 1e-12) <= dist <= 3 * r) is meets


def test_erratum_33_rollback_time_is_clipped_where_x0_meets_its_limit():
    """(10.35) corrected: rolling back with u_r = −u_e, x_0 reaches −sgn(u_e) x̂_0 after
    t_c = (τ_0/û)(x̂_0 + sgn(u_e) x_0); the rollback ends there. The printed t_c, the time to the limit
    moving with u_e, would carry x_0 to x̂_0 + 2|x_0| beyond it."""
    p, m = _two_mass_model()
    g = m.targets(3.0, 0.0)
    for x0, u_r in ((3.0, p.u_max), (-4.0, -p.u_max)):
        u_e = -u_r
        xe = np.array([x0, p.k1 * (x0 - p.sigma * 0.0), 0.9 * m.r * np.sign(u_r), 0.0])   # far from Γ: clipped
        x_r = m.rollback(xe, u_r, g)
        assert x_r[0] == pytest.approx(-np.sign(u_e) * p.x0_max, abs=1e-9)
        t_c = p.tau0 / p.u_max * (p.x0_max + np.sign(u_e) * x0)
        assert x0 + u_r * t_c / p.tau0 == pytest.approx(-np.sign(u_e) * p.x0_max)
        t_printed = p.tau0 / u_e * (np.sign(u_e) * p.x0_max - x0)
        assert abs(x0 + u_r * t_printed / p.tau0) == pytest.approx(p.x0_max + 2 * abs(x0))
