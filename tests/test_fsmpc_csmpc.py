"""The controller pieces: predictive models (§2.4), FS-MPC (Fig 3.4), CS-MPC (4.12)–(4.15),
the simple-integrator rule (4.11), the SQTOC geometry (5.19)–(5.25) and the DI minimum time.

Expected values come from independent constructions: the plant right-hand side and its
RK4 integrator, least-squares solves of an affine error map, closed-form trapezoid
profiles, the z-domain recursion of (5.25). Tolerances are stated where they are used.
"""
import math

import numpy as np
import pytest

from baselines import csmpc, fsmpc, predict, sqtoc
from qtoc_envs.physics.inverter import VECTORS, project_to_hexagon
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import PMSM_TABLE_2_1, DIParams, abstract_preset
from qtoc_envs.physics.plants import PLANTS

M = PMSM_TABLE_2_1
V_DC = 565.0
H = 46.088e-6
S3 = math.sqrt(3.0)


# ----------------------------------------------------------------------------- predictive models
def test_pmsm_euler_is_one_euler_step_of_the_plant_rhs():
    """(3.12)–(3.13): i⁺ = i + h f(i, v) with ω, θ frozen, f the plant's (2.36) (1e-9 relative)."""
    rng = np.random.default_rng(1)
    V = predict.candidate_voltages(V_DC)
    for _ in range(20):
        i_ab, w, th = rng.uniform(-8, 8, 2), rng.uniform(-900, 900), rng.uniform(-math.pi, math.pi)
        pred = predict.pmsm_currents_next(i_ab, w, th, V, M, H, advance_angle=False)
        x = np.tile([i_ab[0], i_ab[1], w, th], (7, 1))
        f = PLANTS["pmsm_held"].rhs(x, V, np.zeros(7), M.kernel())
        np.testing.assert_allclose(pred[:, :2], i_ab + H * f[:, :2], rtol=1e-9, atol=1e-12)
        c, s = math.cos(th), math.sin(th)
        np.testing.assert_allclose(pred[:, 2], c * pred[:, 0] + s * pred[:, 1], atol=1e-12)
        np.testing.assert_allclose(pred[:, 3], -s * pred[:, 0] + c * pred[:, 1], atol=1e-12)


def test_pmsm_euler_error_is_second_order_against_the_integrator():
    """Euler vs RK4 (32 sub-steps) over one period: error ≤ C h² — halving h quarters it (±20 %)."""
    x = np.array([[3.0, -4.0, 2 * math.pi * 100, 0.7]])
    v = np.array([[200.0, -150.0]])
    errs = []
    for h in (4 * H, 2 * H):
        exact = PLANTS["pmsm_held"].integrate(x, v, np.zeros(1), M.kernel(), h, 32)[0, :2]
        pred = predict.pmsm_currents_next(x[0, :2], x[0, 2], x[0, 3], v, M, h)[0, :2]
        errs.append(np.linalg.norm(pred - exact))
    assert 3.2 < errs[0] / errs[1] < 4.8


def test_speed_and_di_steps_are_the_exact_zoh_of_the_di():
    """speed_next (N = 2 Taylor) and di_next (5.3) against the DI plant's RK4 (exact for a
    constant input: the solution is a quadratic), 1e-10 relative."""
    p = abstract_preset("di", "finite")
    x = np.array([[2.0, 30.0]])
    for u in (-p.u_max, 0.0, p.u_max):
        exact = PLANTS["di"].integrate(x, np.array([[u]]), np.array([0.5]), p.kernel(), 30.725e-6, 1)[0]
        x0n, x1n = predict.di_next(2.0, 30.0, u, 0.5, p.tau0, p.tau1, 30.725e-6)
        np.testing.assert_allclose([x0n, x1n], exact, rtol=1e-10)
        w = predict.speed_next(30.0, 2.0, x0n, 0.5, 1, p.tau1, 30.725e-6)   # J_m/p = τ_1 with p = 1
        assert w == pytest.approx(exact[1], rel=1e-10)


def test_committed_voltage_matches_the_env_inputs():
    assert np.allclose(predict.committed_voltage(3, "finite", V_DC), V_DC * VECTORS[3])
    a = np.array([0.9, 0.9])                                   # outside the hexagon: projected
    v = predict.committed_voltage(a, "continuous", V_DC)
    np.testing.assert_allclose(v, project_to_hexagon(a[None] * 2 * V_DC / 3, V_DC)[0])


def test_candidate_voltages_rejects_bad_v_dc():
    with pytest.raises(ValueError, match="v_dc"):
        predict.candidate_voltages(-1.0)


# ----------------------------------------------------------------------------- FS-MPC
def test_fs_mpc_select_minimises_and_respects_feasibility():
    cand = np.arange(5.0)[:, None]
    pred = lambda c: c[:, 0] - 2.7                              # noqa: E731
    cost = lambda e: e ** 2                                     # noqa: E731
    assert fsmpc.fs_mpc_select(pred, cost, cand) == 3
    assert fsmpc.fs_mpc_select(pred, cost, cand, lambda e: e < 0) == 2
    assert fsmpc.fs_mpc_select(pred, cost, cand, lambda e: e > 10) == 3   # none feasible: plain arg-min
    with pytest.raises(ValueError, match="cost"):
        fsmpc.fs_mpc_select(pred, lambda e: e[:2], cand)


def test_argmin_feasible_ties_go_to_the_first_candidate():
    assert fsmpc.argmin_feasible(np.array([1.0, 1.0, 2.0])) == 0
    assert fsmpc.argmin_feasible(np.array([1.0, 0.5, 0.5]), np.array([False, True, True])) == 1


# ----------------------------------------------------------------------------- CS-MPC
def _drive_like_map(rng):
    """A random error map like the drives': rotation, scale, a reflection and an anisotropy
    ≤ 1.5 (the PMSM's L_q/L_d is 1.32). Adjacent vertex images then stay < 90° apart, the
    regime in which (4.12) is meant to work."""
    a = rng.uniform(0, 2 * math.pi)
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    aniso = np.diag([1.0, rng.uniform(1 / 1.5, 1.5)]) @ np.diag([1.0, rng.choice([-1.0, 1.0])])
    return rng.uniform(0.005, 0.05) * rot @ aniso


def _affine_errors(e0, Mx):
    """e_k = e_0 + M v_k for the seven candidate voltages: the linear case (4.13) assumes."""
    V = predict.candidate_voltages(V_DC)
    return np.ascontiguousarray(e0 + V @ Mx.T), V


def _hexagon_gauge(v):
    """max over the six edge normals / apothem (< 1 inside, 1 on the boundary)."""
    normals = np.array([[math.cos(math.radians(30 + 60 * j)), math.sin(math.radians(30 + 60 * j))]
                        for j in range(6)])
    return float(np.max(normals @ v) / (V_DC / S3))


@pytest.mark.parametrize("seed", range(8))
def test_cs_mpc_hits_a_target_inside_the_hexagon_exactly(seed):
    """For an affine error map, a target reachable inside the hexagon is hit: the result
    equals the least-squares solve of M v = −e_0 (1e-9 relative)."""
    rng = np.random.default_rng(seed)
    Mx = _drive_like_map(rng)
    r, a = rng.uniform(0, 0.99 * V_DC / S3), rng.uniform(0, 2 * math.pi)   # inside the inscribed circle
    e0 = -Mx @ (r * np.array([math.cos(a), math.sin(a)]))
    e, V = _affine_errors(e0, Mx)
    v = csmpc.cs_mpc_voltage(e, V, np.inf)
    np.testing.assert_allclose(v, np.linalg.solve(Mx, -e0), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_cs_mpc_goes_to_the_hexagon_boundary_along_the_ray(seed):
    """A target outside the hexagon: v* lies on the hexagon boundary (gauge 1) and its error
    e_0 + M v* on the ray from e_0 towards the origin (cross product 0), (4.15)."""
    rng = np.random.default_rng(100 + seed)
    Mx = _drive_like_map(rng)
    a = rng.uniform(0, 2 * math.pi)
    e0 = -Mx @ (3 * V_DC * np.array([math.cos(a), math.sin(a)]))
    e, V = _affine_errors(e0, Mx)
    v = csmpc.cs_mpc_voltage(e, V, np.inf)
    assert _hexagon_gauge(v) == pytest.approx(1.0, abs=1e-9)
    ev = e0 + Mx @ v
    assert abs(ev[0] * e0[1] - ev[1] * e0[0]) <= 1e-9 * np.dot(e0, e0)
    assert np.dot(ev, e0) > 0 and np.linalg.norm(ev) < np.linalg.norm(e0)


def test_cs_mpc_voltage_bound_keeps_the_direction():
    """|v*| ≤ v_max (û_CS of (6.5)) scales along the ray."""
    Mx = np.array([[0.01, 0.002], [-0.003, 0.012]])
    e0 = -Mx @ np.array([400.0, 100.0])
    e, V = _affine_errors(e0, Mx)
    free = csmpc.cs_mpc_voltage(e, V, np.inf)
    u_cs = 0.9 * V_DC / S3
    bounded = csmpc.cs_mpc_voltage(e, V, u_cs)
    assert np.linalg.norm(bounded) == pytest.approx(u_cs)
    np.testing.assert_allclose(bounded / np.linalg.norm(bounded), free / np.linalg.norm(free), atol=1e-12)


def test_cs_mpc_applies_v0_when_no_pair_qualifies():
    e = np.zeros((7, 2))
    assert csmpc.cs_mpc_duties(e) == (0, 0, 0.0, 0.0)
    np.testing.assert_array_equal(csmpc.cs_mpc_voltage(e, predict.candidate_voltages(V_DC), np.inf), [0, 0])


def test_cs_mpc_pairs_are_adjacent_in_the_hexagon():
    """Each pair of HEXAGON_PAIRS is 60° apart, counter-clockwise."""
    for a, b in csmpc.HEXAGON_PAIRS:
        ang = math.degrees(math.atan2(*VECTORS[b][::-1]) - math.atan2(*VECTORS[a][::-1])) % 360
        assert ang == pytest.approx(60.0)


def test_voltage_to_action_inverts_the_env_scaling():
    a = csmpc.voltage_to_action(np.array([100.0, -200.0]), V_DC)
    assert a.dtype == np.float32
    np.testing.assert_allclose(a * 2 * V_DC / 3, [100.0, -200.0], rtol=1e-6)


# ----------------------------------------------------------------------------- (4.11)
@pytest.mark.parametrize("x0", [-7.3, -0.2, 0.0, 0.05, 3.3, 12.0])
def test_simple_integrator_rule_is_minimum_time_without_chattering(x0):
    """x[n+1] = x + (h/τ)u under (4.11): x = 0 after exactly ⌈|x_0|/((h/τ)û)⌉ steps, then stays;
    the sign of x never flips (no overshoot)."""
    tau, h, u_max = 0.02, 1e-3, 5.0
    step = h / tau * u_max
    x, n_hit = x0, None
    for n in range(60):
        if x == 0.0 and n_hit is None:
            n_hit = n
        u = sqtoc.simple_integrator_rule(x, tau, h, u_max)
        assert abs(u) <= u_max + 1e-12
        x_next = x + h / tau * u
        assert x_next * x0 >= -1e-12
        x = 0.0 if abs(x_next) < 1e-12 else x_next
    assert n_hit == math.ceil(abs(x0) / step - 1e-12)
    with pytest.raises(ValueError, match="tau"):
        sqtoc.simple_integrator_rule(1.0, 0.0, h, u_max)


# ----------------------------------------------------------------------------- SQTOC geometry
P = abstract_preset("di", "continuous")


@pytest.mark.parametrize("e0,e1", [(0.0, -50.0), (3.0, 20.0), (-5.0, 100.0), (8.0, -300.0), (1.0, 0.0)])
def test_switching_curve_intersection_is_on_the_ray_and_the_curve(e0, e1):
    """(5.20): the point (e_0*, ray(e_0*)) of (5.19) satisfies e_1 = −sgn(e_0)τe_0² (1e-9 relative)."""
    h = H
    x0s = sqtoc.switching_curve_intersection(e0, e1, P.tau0, P.tau1, h, P.u_max)
    e1s = h / (2 * P.tau1) * x0s + (e1 + h / (2 * P.tau1) * e0)
    assert e1s == pytest.approx(-math.copysign(P.tau * x0s ** 2, x0s), rel=1e-9, abs=1e-9)


def test_sqtoc_linear_law_has_the_poles_of_5_25():
    """Inside (5.26)–(5.27) the closed loop is X_1/X_1* of (5.25): simulated on the exact DI,
    e_1[n] follows e_1[n+1] = (1−k)e_1[n] − k e_1[n−1] to 1e-9, so |z| = √k = 0.49495."""
    h, k = H, sqtoc.K_LINEAR
    x0, x1, ref = 0.0, 0.0, 0.5 * h * h / (P.tau0 * P.tau1) * P.u_max
    e = [x1 - ref]
    for _ in range(12):
        out = sqtoc.sqtoc_di(x0, x1, ref, 0.0, P.tau0, P.tau1, P.u_max, P.x0_max, h)
        assert out.linear
        x0, x1 = predict.di_next(x0, x1, out.u, 0.0, P.tau0, P.tau1, h)
        e.append(x1 - ref)
    z = [e[0], (1 - k) * e[0]]
    for _ in range(11):
        z.append((1 - k) * z[-1] - k * z[-2])
    np.testing.assert_allclose(e, z, rtol=1e-9, atol=1e-12 * abs(ref))
    assert abs(np.roots([1, k - 1, k])[0]) == pytest.approx(0.49495, abs=1e-5)


def test_sqtoc_respects_the_limits():
    out = sqtoc.sqtoc_di(9.5, -500.0, 0.0, 0.0, P.tau0, P.tau1, P.u_max, P.x0_max, H)
    assert out.x0_ref <= P.x0_max and abs(out.u) <= P.u_max
    out = sqtoc.sqtoc_di(0.0, -500.0, 0.0, 0.0, P.tau0, P.tau1, P.u_max, P.x0_max, H)
    assert out.u == pytest.approx(P.u_max) and not out.linear


# ----------------------------------------------------------------------------- DI minimum time
def test_di_minimum_time_rest_to_rest_closed_forms():
    """Rest to rest over X: 2√(Xτ_0τ_1/û) without reaching x̂_0, τ_0x̂_0/û + Xτ_1/x̂_0 with it."""
    p = DIParams(tau0=1.0, tau1=1.0, u_max=1.0, x0_max=1.0)
    assert di_minimum_time(p, (0.0, 0.0), 0.5) == pytest.approx(2 * math.sqrt(0.5))
    assert di_minimum_time(p, (0.0, 0.0), -0.5) == pytest.approx(2 * math.sqrt(0.5))
    assert di_minimum_time(p, (0.0, 0.0), 5.0) == pytest.approx(1.0 + 5.0)
    # with a load d the window is asymmetric: accelerating against d=0.5 uses x_0 − d ≤ 0.5
    assert di_minimum_time(p, (0.5, 0.0), (0.5, 5.0), d=0.5) == pytest.approx(0.5 + 5.0 / 0.5)
    # PMSM speed DI (7.13), û_CS: thesis-notes §5.2 gives 281.1 ms
    assert di_minimum_time(P, (0.0, 0.0), 2 * math.pi * 150) == pytest.approx(0.2811, abs=1e-4)


def _min_time_by_optimiser(p, s, target):
    """Independent minimum time: durations (t_1, t_2, t_3) of u = [σû, 0, −σû] minimised by SLSQP
    subject to arriving at (0, target) and |x_0| ≤ x̂_0 (x_0 is monotone in each segment, so
    the segment ends suffice), propagated by the exact ZOH (5.3); best over σ and restarts."""
    from scipy.optimize import minimize

    def final(t, sig):
        x0, x1 = s
        for dur, u in zip(t, (sig * p.u_max, 0.0, -sig * p.u_max)):
            x0, x1 = predict.di_next(x0, x1, u, 0.0, p.tau0, p.tau1, max(dur, 0.0))
        return x0, x1

    def after_first(t, sig):
        return predict.di_next(s[0], s[1], sig * p.u_max, 0.0, p.tau0, p.tau1, max(t[0], 0.0))[0]

    best = math.inf
    for sig in (1.0, -1.0):
        for guess in ([0.5, 0.5, 0.5], [1.0, 2.0, 1.0], [2.0, 0.1, 2.0], [0.2, 4.0, 1.5]):
            cons = [{"type": "eq", "fun": lambda t, sig=sig: np.subtract(final(t, sig), (0.0, target))},
                    {"type": "ineq", "fun": lambda t, sig=sig: p.x0_max - abs(after_first(t, sig))}]
            res = minimize(np.sum, guess, method="SLSQP", bounds=[(0, None)] * 3, constraints=cons,
                           options={"ftol": 1e-12, "maxiter": 500})
            if res.success and np.max(np.abs(np.subtract(final(res.x, sig), (0.0, target)))) < 1e-7:
                best = min(best, float(np.sum(res.x)))
    return best


def test_di_minimum_time_matches_a_numerical_optimiser():
    """di_minimum_time against :func:`_min_time_by_optimiser` from random states (1e-5 relative)."""
    p = DIParams(tau0=1.0, tau1=2.0, u_max=1.5, x0_max=1.0)
    rng = np.random.default_rng(3)
    for _ in range(6):
        s = (rng.uniform(-0.9, 0.9), rng.uniform(-3, 3))
        T = di_minimum_time(p, s, 0.0)
        assert T == pytest.approx(_min_time_by_optimiser(p, s, 0.0), rel=1e-5)


def test_di_minimum_time_rejects_bad_inputs():
    p = DIParams(tau0=1.0, tau1=1.0, u_max=1.0, x0_max=1.0)
    with pytest.raises(ValueError, match="x0"):
        di_minimum_time(p, (2.0, 0.0), 1.0)
    with pytest.raises(ValueError, match="target"):
        di_minimum_time(p, (0.0, 0.0), (0.3, 1.0))


def test_fused_fs_torque_step_equals_its_parts():
    """baselines.fsmpc.fs_torque_step = pmsm_euler → pmsm_torque_errors → fs_torque_choice."""
    from baselines.fsmpc import fs_torque_choice, fs_torque_step
    from baselines.predict import candidate_voltages, pmsm_euler, pmsm_torque_errors
    from qtoc_envs.physics.params import PMSMParams
    m, h = PMSMParams(), 30.725e-6
    v = candidate_voltages(m.v_dc)
    rng = np.random.default_rng(5)
    for _ in range(200):
        i_a, i_b = rng.uniform(-10, 10, 2)
        w, th, t_ref = rng.uniform(-600, 600), rng.uniform(-np.pi, np.pi), rng.uniform(-10.24, 10.24)
        i_lim, t_max = rng.choice([9.0, 10.5]), rng.choice([np.inf, 9.58])
        pred = pmsm_euler(i_a, i_b, w, th, v, m.r_s, m.psi_m, m.L_d, m.L_q, h, th + w * h)
        e = pmsm_torque_errors(pred, t_ref, float(m.p), m.psi_m, m.L_d, m.L_q)
        k = fs_torque_choice(pred, e, t_ref, 2.0, i_lim, t_max)
        k2, e_t = fs_torque_step(i_a, i_b, w, th, v, m.r_s, m.psi_m, m.L_d, m.L_q, float(m.p), h, th + w * h,
                                 t_ref, 2.0, i_lim, t_max)
        assert k2 == k and e_t == pytest.approx(e[k, 0], abs=1e-12)
