"""Plant accuracy against solve_ivp, power balance of every drive, and analytic checks.

The reference right-hand sides here are written independently of ``plants.py``:

* PMSM in the stationary frame (2.25) with the symmetric inductance matrix of the corrected
  (2.20): ``L_s(θ) di/dt = v − r_s i − ω (∂L_s/∂θ) i − ω J ψ⃗_m`` (the plant rotates to dq
  and uses the corrected (2.28) instead); T_e = (3/2) p (ψ⃗_s × i⃗).
* IM from the flux-linkage equations (2.39)–(2.42) (the plant uses the reduced form (2.56));
  T_e = (3/2) p L_m (i⃗_r × i⃗_s) (2.47).
* Abstract systems as the linear systems (5.11), (9.1), (10.11).

Relative error of a run: per state component, max |x_plant − x_ref| over the run divided by
max |x_ref| of that component over the run (a component identically zero is compared in
absolute terms).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from qtoc_envs.physics import inverter as inv
from qtoc_envs.physics import params as P
from qtoc_envs.physics.plants import PLANTS
from qtoc_envs.signals import im_signals, pmsm_signals

V_DC = 565.0
TOL = 1e-6            # required relative error over 1,000 steps
N_STEPS = 1000


# ----------------------------------------------------------------------------- reference models
def _pmsm_electrical(ia, ib, w, th, va, vb, m):
    """(2.25) solved for di⃗/dt, and T_e = (3/2)p(ψ⃗_s × i⃗); m has r_s, psi_m, L_d, L_q, p."""
    ls, ld = 0.5 * (m.L_d + m.L_q), 0.5 * (m.L_d - m.L_q)
    c2, s2 = math.cos(2 * th), math.sin(2 * th)
    l00, l01, l11 = ls + ld * c2, ld * s2, ls - ld * c2
    g00, g01, g11 = -2 * ld * s2, 2 * ld * c2, 2 * ld * s2            # ∂L_s/∂θ
    ra = va - m.r_s * ia - w * (g00 * ia + g01 * ib) + w * m.psi_m * math.sin(th)
    rb = vb - m.r_s * ib - w * (g01 * ia + g11 * ib) - w * m.psi_m * math.cos(th)
    det = l00 * l11 - l01 * l01
    dia = (l11 * ra - l01 * rb) / det
    dib = (-l01 * ra + l00 * rb) / det
    psa = l00 * ia + l01 * ib + m.psi_m * math.cos(th)
    psb = l01 * ia + l11 * ib + m.psi_m * math.sin(th)
    return dia, dib, 1.5 * m.p * (psa * ib - psb * ia)


def ref_pmsm(held):
    def f(t, x, u, d, m):
        dia, dib, te = _pmsm_electrical(x[0], x[1], x[2], x[3], u[0], u[1], m)
        return [dia, dib, 0.0 if held else m.p / m.J_m * (te - d), x[2]]
    return f


def _im_electrical(x, u, m):
    """(2.39)–(2.42): dψ⃗_s/dt = v − r_s i_s, dψ⃗_r/dt = −r_r i⃗_r + Jωψ⃗_r; di⃗_s/dt from
    ψ⃗_s = σL_s i⃗_s + k_r ψ⃗_r. Returns (di_s, dψ_r, T_e = (3/2)pL_m(i⃗_r × i⃗_s))."""
    ia, ib, fa, fb, w = x[0], x[1], x[2], x[3], x[4]
    ira, irb = (fa - m.L_m * ia) / m.L_r, (fb - m.L_m * ib) / m.L_r
    dfsa, dfsb = u[0] - m.r_s * ia, u[1] - m.r_s * ib
    dfra, dfrb = -m.r_r * ira - w * fb, -m.r_r * irb + w * fa
    sls = m.L_s - m.L_m ** 2 / m.L_r
    kr = m.L_m / m.L_r
    dia, dib = (dfsa - kr * dfra) / sls, (dfsb - kr * dfrb) / sls
    return (dia, dib), (dfra, dfrb), 1.5 * m.p * m.L_m * (ira * ib - irb * ia)


def ref_im(held):
    def f(t, x, u, d, m):
        (dia, dib), (dfa, dfb), te = _im_electrical(x, u, m)
        return [dia, dib, dfa, dfb, 0.0 if held else m.p / m.J_m * (te - d), x[4]]
    return f


def ref_two_mass(t, x, u, d, tm):
    m = tm.motor
    dia, dib, te = _pmsm_electrical(x[0], x[1], x[2], x[3], u[0], u[1], m)
    return [dia, dib, m.p / tm.J_m * (te - x[4]), x[2], tm.c / m.p * (x[2] - x[5]), m.p / tm.J_l * (x[4] - d)]


def _linear_abstract(system, p):
    """(A, b, e) of ẋ = A x + b u + e d for the abstract systems."""
    if system == "di":
        return np.array([[0, 0], [1 / p.tau1, 0]]), np.array([1 / p.tau0, 0]), np.array([0, -1 / p.tau1])
    if system == "ti":
        a = np.array([[0, 0, 0], [1 / p.tau1, 0, 0], [0, 1 / p.tau2, 0]])
        return a, np.array([1 / p.tau0, 0, 0]), np.array([0, -1 / p.tau1, 0])
    a = np.array([[0, 0, 0, 0], [0, 0, -p.omega_c, 0], [0, p.omega_c, 0, 0], [0, 0, 1 / p.tau3, 0]])
    return a, np.array([1 / p.tau0, p.k_u, 0, 0]), np.array([0, 0, p.k_d, 0])


def ref_linear(system):
    def f(t, x, u, d, p):
        a, b, e = _linear_abstract(system, p)
        return a @ x + b * u[0] + e * d
    return f


# ----------------------------------------------------------------------------- cases
def _drive_inputs(rng, kind, n):
    """Per step: list of (fractions (S,), voltages (S, 2)) for n steps of random actions."""
    if kind == "finite":
        k = rng.integers(0, 8, n)
        return [(np.ones(1), V_DC * inv.VECTORS[k[j]][None]) for j in range(n)]
    v_ref = rng.uniform(-1, 1, (n, 2)) * (2 * V_DC / 3)
    duty = inv.svm_duty_cycles(v_ref, V_DC)
    if kind == "average":
        return [(np.ones(1), inv.duty_voltage(duty[j:j + 1], V_DC)) for j in range(n)]
    frac, volt = inv.pwm_segments(duty, V_DC)
    return [(frac[j], volt[j]) for j in range(n)]


def _abstract_inputs(rng, u_max, kind, n):
    u = (rng.integers(0, 3, n) - 1.0) * u_max if kind == "finite" else rng.uniform(-1, 1, n) * u_max
    return [(np.ones(1), np.array([[u[j]]])) for j in range(n)]


PMSM_M = P.PMSMParams(v_dc=V_DC)
IM_M = P.IMParams(v_dc=V_DC)
TM_M = P.TwoMassParams(motor=P.PMSMParams(v_dc=V_DC))

#: plant -> (reference rhs, model, x0, load, h, atol scale per component)
CASES = {
    "pmsm": (ref_pmsm(False), PMSM_M, [1.0, -2.0, 2 * math.pi * 40, 0.5], 2.0, P.H_FINITE, [10, 10, 1e3, 10]),
    "pmsm_held": (ref_pmsm(True), PMSM_M, [0.5, 1.0, 2 * math.pi * 120, -1.0], 0.0, P.H_FINITE,
                  [10, 10, 1e3, 10]),
    "im": (ref_im(False), IM_M, [1.9, 0.3, 0.6, 0.05, 2 * math.pi * 20, 0.2], 1.0, P.H_FINITE,
           [10, 10, 1, 1, 1e3, 10]),
    "im_held": (ref_im(True), IM_M, [1.9, 0.0, 0.6, 0.0, 2 * math.pi * 50, 0.0], 0.0, P.H_FINITE,
                [10, 10, 1, 1, 1e3, 10]),
    "two_mass": (ref_two_mass, TM_M, [0.0, 3.0, 2 * math.pi * 10, 0.1, 2.0, 2 * math.pi * 9], 1.5, P.H_FINITE,
                 [10, 10, 1e3, 10, 10, 1e3]),
}
ABSTRACT = {"di": "di", "ti": "ti", "abstract_two_mass": "two_mass"}
DRIVE_KINDS = {"pmsm": ("finite", "average", "switched"), "im": ("finite", "average", "switched"),
               "pmsm_held": ("finite", "average"), "im_held": ("finite", "average"),
               "two_mass": ("finite", "average", "switched")}


def _model_for(plant, actuation):
    """(reference rhs, model/params, kernel, x0, load, h, atol scale)."""
    if plant in CASES:
        f, m, x0, d, h, scale = CASES[plant]
        return f, m, m.kernel(), np.array(x0, float), d, (P.H_FINITE if actuation == "finite" else P.H_CONTINUOUS), \
            np.array(scale, float)
    system = ABSTRACT[plant]
    p = P.abstract_preset(system, "finite" if actuation == "finite" else "continuous", V_DC)
    x0 = {"di": lambda: [1.0, 50.0], "ti": lambda: [1.0, 50.0, -3.0],
          "two_mass": lambda: [1.0, p.k1 * (1.0 - p.sigma * 0.5), 20.0, 0.5]}[system]()
    scale = {"di": [10, 1e3], "ti": [10, 1e3, 10], "two_mass": [10, 100, 1e3, 10]}[system]
    return ref_linear(system), p, p.kernel(), np.array(x0, float), 0.7, \
        (P.H_FINITE if actuation == "finite" else P.H_CONTINUOUS), np.array(scale, float)


def run_against_solve_ivp(plant: str, kind: str, n_steps: int = N_STEPS, substeps: int = 1, seed: int = 0):
    """Integrate n_steps of random actions with the plant and with solve_ivp; the relative error
    per state component (see the module docstring)."""
    f, m, kern, x0, d, h, scale = _model_for(plant, kind)
    rng = np.random.default_rng(seed)
    if plant in CASES:
        steps = _drive_inputs(rng, kind, n_steps)
    else:
        steps = _abstract_inputs(rng, m.u_max, kind, n_steps)
    obj = PLANTS[plant]
    x_p = x0[None].copy()
    x_r = x0.copy()
    xs_p, xs_r = [x0.copy()], [x0.copy()]
    dd = np.array([d])
    for frac, volt in steps:
        x_p = obj.integrate(x_p, volt[None], dd, kern, h, substeps, frac[None])
        for fr, v in zip(frac, volt):
            if fr <= 0.0:
                continue
            sol = solve_ivp(f, (0.0, fr * h), x_r, method="DOP853", rtol=1e-10, atol=1e-13 * scale,
                            args=(v, d, m))
            x_r = sol.y[:, -1]
        xs_p.append(x_p[0].copy())
        xs_r.append(x_r.copy())
    xs_p, xs_r = np.array(xs_p), np.array(xs_r)
    err = np.max(np.abs(xs_p - xs_r), axis=0)
    size = np.max(np.abs(xs_r), axis=0)
    return np.where(size > 0, err / np.where(size > 0, size, 1.0), err)


PLANT_KINDS = [(pl, k) for pl, kinds in DRIVE_KINDS.items() for k in kinds] + \
              [(pl, k) for pl in ABSTRACT for k in ("finite", "continuous")]


def test_every_plant_is_covered():
    assert {pl for pl, _ in PLANT_KINDS} == set(PLANTS)


@pytest.mark.parametrize("plant,kind", PLANT_KINDS)
def test_plant_matches_solve_ivp(plant, kind):
    rel = run_against_solve_ivp(plant, kind)
    assert np.all(np.isfinite(rel))
    assert rel.max() < TOL, dict(zip(PLANTS[plant].state_names, rel))


# ----------------------------------------------------------------------------- power balance
def _ls(m, th):
    ls, ld = 0.5 * (m.L_d + m.L_q), 0.5 * (m.L_d - m.L_q)
    c2, s2 = np.cos(2 * th), np.sin(2 * th)
    return np.array([[ls + ld * c2, ld * s2], [ld * s2, ls - ld * c2]])


def test_inductance_matrix_and_its_derivative():
    """L_s(θ) = T diag(L_d, L_q) Tᵀ (2.24) and ∂L_s/∂θ (thesis-notes §2.2.1), against a finite difference."""
    m = PMSM_M
    for th in np.linspace(-3, 3, 7):
        t = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        np.testing.assert_allclose(_ls(m, th), t @ np.diag([m.L_d, m.L_q]) @ t.T, atol=1e-15)
        ld = 0.5 * (m.L_d - m.L_q)
        dl = 2 * ld * np.array([[-math.sin(2 * th), math.cos(2 * th)], [math.cos(2 * th), math.sin(2 * th)]])
        fd = (_ls(m, th + 1e-6) - _ls(m, th - 1e-6)) / 2e-6
        np.testing.assert_allclose(dl, fd, atol=1e-11)


def _random_drive_points(rng, n, family):
    if family == "im":
        x = np.column_stack([rng.uniform(-15, 15, (n, 2)), rng.uniform(-1, 1, (n, 2)),
                             rng.uniform(-600, 600, n), rng.uniform(-4, 4, n)])
    elif family == "two_mass":
        x = np.column_stack([rng.uniform(-15, 15, (n, 2)), rng.uniform(-1500, 1500, n), rng.uniform(-4, 4, n),
                             rng.uniform(-20, 20, n), rng.uniform(-1500, 1500, n)])
    else:
        x = np.column_stack([rng.uniform(-15, 15, (n, 2)), rng.uniform(-1500, 1500, n), rng.uniform(-4, 4, n)])
    u = V_DC * inv.VECTORS[rng.integers(0, 8, n)] + rng.uniform(-50, 50, (n, 2))
    d = rng.uniform(-5, 5, n)
    return x, u, d


def power_balance_residual(plant: str, n: int = 2000, seed: int = 0) -> float:
    """max |P_in − (P_cu + dW/dt + P_out + dE/dt)| / max |P_in| over random states and inputs.

    P_in = (3/2) v⃗·i⃗. P_out: the mechanical power that leaves the drive, T_l ω_l/p (free
    mechanics) or T_e ω/p (held speed, absorbed by the load machine). E: kinetic energy of
    the masses, ½J(ω/p)², plus the shaft's ½ T_s²/c (two-mass). Every time derivative is
    the chain rule with the plant's right-hand side.
    """
    rng = np.random.default_rng(seed)
    family = "im" if plant.startswith("im") else ("two_mass" if plant == "two_mass" else "pmsm")
    x, u, d = _random_drive_points(rng, n, family)
    obj = PLANTS[plant]
    if family == "two_mass":
        m, kern = TM_M.motor, TM_M.kernel()
    else:
        m = IM_M if family == "im" else PMSM_M
        kern = m.kernel()
    dx = obj.rhs(x, u, d, kern)
    ia, ib = x[:, 0], x[:, 1]
    p_in = 1.5 * (u[:, 0] * ia + u[:, 1] * ib)
    if family == "im":
        ira, irb = (x[:, 2] - m.L_m * ia) / m.L_r, (x[:, 3] - m.L_m * ib) / m.L_r
        dira, dirb = (dx[:, 2] - m.L_m * dx[:, 0]) / m.L_r, (dx[:, 3] - m.L_m * dx[:, 1]) / m.L_r
        psa, psb = m.L_s * ia + m.L_m * ira, m.L_s * ib + m.L_m * irb
        p_cu = 1.5 * (m.r_s * (ia ** 2 + ib ** 2) + m.r_r * (ira ** 2 + irb ** 2))
        # W = (3/4)(ψ⃗_s·i⃗_s + ψ⃗_r·i⃗_r), so dW/dt = (3/2)(ψ⃗_s·di⃗_s/dt + ψ⃗_r·di⃗_r/dt) (L symmetric)
        dw = 1.5 * (psa * dx[:, 0] + psb * dx[:, 1] + x[:, 2] * dira + x[:, 3] * dirb)
        te = im_signals(x, m)["T_e"]
        omega = x[:, 4]
    else:
        th, omega = x[:, 3], x[:, 2]
        p_cu = 1.5 * m.r_s * (ia ** 2 + ib ** 2)
        ls = np.stack([_ls(m, t) for t in th])
        ld = 0.5 * (m.L_d - m.L_q)
        dls = 2 * ld * np.stack([np.array([[-np.sin(2 * t), np.cos(2 * t)], [np.cos(2 * t), np.sin(2 * t)]])
                                 for t in th])
        i = x[:, :2]
        # W = (3/4) iᵀ L_s(θ) i: dW/dt = (3/2) iᵀ L_s di/dt + (3/4) ω iᵀ (∂L_s/∂θ) i
        dw = 1.5 * np.einsum("ni,nij,nj->n", i, ls, dx[:, :2]) + 0.75 * omega * np.einsum("ni,nij,nj->n", i, dls, i)
        te = pmsm_signals(x, m)["T_e"]
    if plant.endswith("held"):
        rest = te * omega / m.p
    elif family == "two_mass":
        ts, wl = x[:, 4], x[:, 5]
        de = (TM_M.J_m * omega * dx[:, 2] + TM_M.J_l * wl * dx[:, 5]) / m.p ** 2 + ts * dx[:, 4] / TM_M.c
        rest = de + d * wl / m.p
    else:
        rest = m.J_m * omega * dx[:, -2] / m.p ** 2 + d * omega / m.p
    resid = p_in - (p_cu + dw + rest)
    return float(np.max(np.abs(resid)) / np.max(np.abs(p_in)))


@pytest.mark.parametrize("plant", ["pmsm", "pmsm_held", "im", "im_held", "two_mass"])
def test_power_balance(plant):
    assert power_balance_residual(plant) < 1e-12


# ----------------------------------------------------------------------------- analytic checks
@pytest.mark.parametrize("system", ["di", "ti"])
def test_integrators_are_exact(system):
    """DI/TI over one period equal the exact discretisations (5.3) and (9.18) (with d)."""
    rng = np.random.default_rng(7)
    p = P.abstract_preset(system, "finite", V_DC)
    n = 200
    x = rng.normal(size=(n, 2 if system == "di" else 3)) * [5.0, 300.0, 3.0][: 2 if system == "di" else 3]
    u = rng.uniform(-1, 1, (n, 1)) * p.u_max
    d = rng.uniform(-3, 3, n)
    h = P.H_FINITE * rng.uniform(0.5, 4.0)
    got = PLANTS[system].integrate(x, u, d, p.kernel(), h, 1)
    e0 = x[:, 0] - d
    want0 = x[:, 0] + h / p.tau0 * u[:, 0]
    want1 = x[:, 1] + h / p.tau1 * e0 + h * h / (2 * p.tau1 * p.tau0) * u[:, 0]
    np.testing.assert_allclose(got[:, 0], want0, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(got[:, 1], want1, rtol=1e-13, atol=1e-10)
    if system == "ti":
        want2 = (x[:, 2] + h / p.tau2 * x[:, 1] + h * h / (2 * p.tau2 * p.tau1) * e0
                 + h ** 3 / (6 * p.tau2 * p.tau1 * p.tau0) * u[:, 0])
        np.testing.assert_allclose(got[:, 2], want2, rtol=1e-13, atol=1e-12)


def test_abstract_two_mass_matches_zoh_and_keeps_its_invariant():
    """(10.11) over 500 periods equals the exact zero-order-hold solution (matrix exponential),
    and x_1 = k_1 (x_0 − σ x_3) holds along the way (thesis-notes §10.2)."""
    p = P.abstract_preset("two_mass", "continuous", V_DC)
    a, b, e = _linear_abstract("two_mass", p)
    h = P.H_CONTINUOUS
    big = np.zeros((6, 6))
    big[:4, :4], big[:4, 4], big[:4, 5] = a, b, e
    phi = expm(big * h)
    rng = np.random.default_rng(8)
    x = np.array([[2.0, p.k1 * (2.0 - p.sigma * 1.0), 0.0, 1.0]])
    xe = x[0].copy()
    d = 0.4
    for u in rng.uniform(-1, 1, 500) * p.u_max:
        x = PLANTS["abstract_two_mass"].integrate(x, np.array([[u]]), np.array([d]), p.kernel(), h, 1)
        xe = phi[:4, :4] @ xe + phi[:4, 4] * u + phi[:4, 5] * d
    np.testing.assert_allclose(x[0], xe, rtol=1e-7, atol=1e-7 * np.abs(xe).max())   # RK4 phase error
    assert abs(x[0, 1] - p.k1 * (x[0, 0] - p.sigma * x[0, 3])) < 1e-9 * abs(x[0, 1]) + 1e-9


def test_im_flux_step_from_rest():
    """IM at rest, ψ = 0, v = (û, 0): along α the flux branch (6.1) is the linear system
    i_d' = û/(σL_s) − i_d/τ_σ + k_r ψ_d/(τ_r σL_s), ψ_d' = (L_m i_d − ψ_d)/τ_r. The plant
    matches its exact solution (matrix exponential) and the Taylor terms (6.10)–(6.11).

    The corrected closed form (6.7)–(6.9) of thesis-notes §6 drops the −i_d/τ_σ term (its decay
    rates are those of r_σ = 0), so it is not a model of the plant and is not used here.
    """
    m = IM_M
    u_hat = P.u_max(V_DC, "finite")
    sls = m.sigma * m.L_s
    a = np.array([[-1 / m.tau_sigma, m.k_r / (m.tau_r * sls)], [m.L_m / m.tau_r, -1 / m.tau_r]])
    big = np.zeros((3, 3))
    big[:2, :2], big[0, 2] = a, u_hat / sls
    x = np.zeros((1, 6))
    h = P.H_FINITE
    for n in range(1, 201):
        x = PLANTS["im_held"].integrate(x, np.array([[u_hat, 0.0]]), np.zeros(1), m.kernel(), h, 1)
        if n in (1, 10, 200):
            exact = expm(big * n * h)[:2, 2]
            np.testing.assert_allclose([x[0, 0], x[0, 2]], exact, rtol=1e-7)   # RK4 truncation
            np.testing.assert_allclose(x[0, [1, 3]], 0.0, atol=1e-15)
        if n == 1:
            t = h                                                # (6.10), (6.11): leading terms
            assert math.isclose(x[0, 0], u_hat * t / sls, rel_tol=2 * t / m.tau_sigma)
            assert math.isclose(x[0, 2], m.L_m / (sls * m.tau_r) * u_hat * t * t / 2, rel_tol=2 * t / m.tau_sigma)


def test_pmsm_torque_and_mtpa_numbers():
    """(2.30) and MTPA (4.2)–(4.3): 10.2413 N m at |i| = 10 A (thesis-notes §14), the brute-force
    maximum of the plant's torque on the current circle, and the MTPA condition (2.35)."""
    m = PMSM_M
    i_d, i_q = m.mtpa_currents(10.0)
    assert math.isclose(i_d, -1.1624, abs_tol=5e-5) and math.isclose(i_q, 9.9322, abs_tol=5e-5)
    assert math.isclose(m.max_torque, 10.2413, abs_tol=5e-5)
    assert abs(i_d + (m.L_d - m.L_q) / m.psi_m * (i_d ** 2 - i_q ** 2)) < 1e-12       # (2.35)
    assert math.isclose(m.torque(0.0, 10.0), 10.170, abs_tol=5e-4)                     # i_d = 0 row of §14
    # the plant-side torque (αβ state at a random rotor angle) over the whole circle
    phi = np.linspace(0, 2 * math.pi, 200001)
    th = 0.7
    idq = 10.0 * np.stack([np.cos(phi), np.sin(phi)], axis=1)
    iab = inv.inverse_park(idq, np.full(phi.size, th))
    x = np.column_stack([iab, np.zeros(phi.size), np.full(phi.size, th)])
    te = pmsm_signals(x, m)["T_e"]
    k = int(np.argmax(te))
    assert math.isclose(te[k], 10.2413, abs_tol=5e-5)
    np.testing.assert_allclose(idq[k], [i_d, i_q], atol=1e-3)
    # the plant's dω/dt carries the same torque: (p/J_m)(T_e − T_l)
    dx = PLANTS["pmsm"].rhs(x[k:k + 1], np.zeros((1, 2)), np.array([1.0]), m.kernel())
    assert math.isclose(dx[0, 2], m.p / m.J_m * (te[k] - 1.0), rel_tol=1e-13)


def test_pmsm_short_circuit_free_rotation_energy():
    """Zero voltage, free shaft, no load: stored (magnetic + kinetic) energy only decreases,
    and its loss over the run equals the integrated copper losses (trapezoid, fine steps)."""
    m = PMSM_M
    x = np.array([[0.0, 0.0, 2 * math.pi * 50, 0.0]])
    h = 2e-6

    def stored(xx):
        i = xx[0, :2]
        return 0.75 * i @ _ls(m, xx[0, 3]) @ i + 0.5 * m.J_m * (xx[0, 2] / m.p) ** 2

    e0 = stored(x)
    loss = 0.0
    pc = 0.0
    for _ in range(5000):
        x = PLANTS["pmsm"].integrate(x, np.zeros((1, 2)), np.zeros(1), m.kernel(), h, 1)
        pc_new = 1.5 * m.r_s * float(x[0, 0] ** 2 + x[0, 1] ** 2)
        loss += 0.5 * h * (pc + pc_new)
        pc = pc_new
    assert stored(x) < e0
    assert math.isclose(e0 - stored(x), loss, rel_tol=1e-6)
