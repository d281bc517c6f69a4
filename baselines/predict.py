"""The controllers' predictive models: the thesis's Taylor/Euler discretisations (§2.4).

These are deliberately a *different* code path from the plant integrator
(``qtoc_envs.physics.plants``, RK4 with sub-steps): they share only the parameters and
the equations. A controller that predicted with the plant integrator would hide the
model error the thesis's controllers live with.

* PMSM currents, (3.12)–(3.13): forward Euler (N = 1 in (2.58)) of the current equation
  of (2.36), written through the corrected rotor-frame model (2.28) (thesis-notes §2.2.2,
  erratum 3): ``di⃗/dt = T(θ) di̊/dt + ω J i⃗`` with
  ``L_d di_d/dt = v_d − r_s i_d + ω L_q i_q``, ``L_q di_q/dt = v_q − r_s i_q − ω(L_d i_d + ψ_m)``.
  ω and θ are frozen over the step (3.13). The same function predicts the currents of
  the two-mass drive (10.2), whose electrics are the PMSM's with ω = ω_m, θ = θ_m.
* Speed, N = 2 (2.58): u reaches ω through dT_e/dt, so
  ``ω[n+1] = ω + h (p/J_m)(T_e[n] − T_l) + (h²/2)(p/J_m) dT_e/dt``; with
  dT_e/dt ≈ (T_e[n+1] − T_e[n])/h this is the trapezoid
  ``ω[n+1] = ω + h (p/J_m)((T_e[n] + T_e[n+1])/2 − T_l)``, the same form as the exact
  DI step (5.3) with τ_1 = J_m/p (7.13).
* Double integrator, (5.3): exact for u held over the period.

Angles and speeds are electrical (rad, rad/s).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from qtoc_envs.physics.inverter import VECTORS, project_to_hexagon

#: The seven distinct switching states of (2.5)/(3.14): v_7 gives the same voltage as v_0.
CANDIDATES = np.arange(7)


def candidate_voltages(v_dc: float) -> np.ndarray:
    """αβ voltages [V] of v_0 … v_6, shape (7, 2) (v_7 ≡ v_0)."""
    if not np.isfinite(v_dc) or v_dc <= 0:
        raise ValueError(f"v_dc: expected a positive dc-link voltage [V], got {v_dc!r}")
    return np.ascontiguousarray(v_dc * VECTORS[:7])


@njit(cache=True)
def pmsm_euler(i_a: float, i_b: float, omega: float, theta: float, v: np.ndarray,
               r_s: float, psi_m: float, L_d: float, L_q: float, h: float,
               theta_eval: float) -> np.ndarray:
    """Euler prediction (3.12)–(3.13) of the PMSM currents for each candidate voltage.

    Args:
        i_a, i_b: αβ current [A] at sample n. omega [rad/s el.], theta [rad el.]: frozen.
        v: (K, 2) αβ voltages [V] held over the period. r_s [Ω], psi_m [Wb], L_d, L_q [H].
        h: period [s]. theta_eval: angle [rad el.] at which the predicted current is
            rotated to dq (θ for the thesis's (3.16), θ + ωh to evaluate it where the
            rotor will be, thesis-notes §3.2 [NOTE]).

    Returns:
        (K, 4): i_α, i_β, i_d, i_q [A] at sample n + 1.
    """
    c = np.cos(theta)
    s = np.sin(theta)
    i_d = c * i_a + s * i_b
    i_q = -s * i_a + c * i_b
    ce = np.cos(theta_eval)
    se = np.sin(theta_eval)
    k = v.shape[0]
    out = np.empty((k, 4))
    for j in range(k):
        v_d = c * v[j, 0] + s * v[j, 1]
        v_q = -s * v[j, 0] + c * v[j, 1]
        did = (v_d - r_s * i_d + omega * L_q * i_q) / L_d
        diq = (v_q - r_s * i_q - omega * (L_d * i_d + psi_m)) / L_q
        na = i_a + h * (c * did - s * diq - omega * i_b)
        nb = i_b + h * (s * did + c * diq + omega * i_a)
        out[j, 0] = na
        out[j, 1] = nb
        out[j, 2] = ce * na + se * nb
        out[j, 3] = -se * na + ce * nb
    return out


def pmsm_currents_next(i_ab, omega: float, theta: float, v: np.ndarray, m, h: float,
                       advance_angle: bool = True) -> np.ndarray:
    """Predicted currents (3.12)–(3.13) for candidate voltages ``v`` (K, 2) [V].

    Args:
        i_ab: αβ current [A] (2,). omega [rad/s el.], theta [rad el.]. m: ``PMSMParams``
            (or the ``motor`` of ``TwoMassParams``). h: period [s].
        advance_angle: rotate the prediction to dq at θ + ωh (where the next sample is
            taken) instead of the thesis's θ (3.16); removes the small bias at speed
            (thesis-notes §3.2 [NOTE]).

    Returns:
        (K, 4): i_α, i_β, i_d, i_q [A] at n + 1.
    """
    v = np.ascontiguousarray(v, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"v: expected (K, 2) αβ voltages [V], got shape {v.shape}")
    th_e = theta + omega * h if advance_angle else theta
    return pmsm_euler(float(i_ab[0]), float(i_ab[1]), float(omega), float(theta), v,
                      m.r_s, m.psi_m, m.L_d, m.L_q, float(h), float(th_e))


@njit(cache=True)
def mtpa_residual(i_d, i_q, psi_m: float, L_d: float, L_q: float):
    """e_d of (4.4): i_d + ((L_d − L_q)/ψ_m)(i_d² − i_q²) [A]; zero on the MTPA curve (2.35)."""
    return i_d + (L_d - L_q) / psi_m * (i_d * i_d - i_q * i_q)


@njit(cache=True)
def pmsm_torque_errors(pred: np.ndarray, T_ref: float, p: float, psi_m: float, L_d: float,
                       L_q: float) -> np.ndarray:
    """e = g(x⁺) of (4.4) for predictions (K, ≥4) with i_d, i_q in columns 2, 3 → (K, 2).

    ``e_Te = (3/2)p(ψ_m i_q + (L_d − L_q) i_d i_q) − T_e*`` [N m] and the MTPA residual
    ``e_d = i_d + ((L_d − L_q)/ψ_m)(i_d² − i_q²)`` [A].
    """
    k = pred.shape[0]
    e = np.empty((k, 2))
    for j in range(k):
        i_d = pred[j, 2]
        i_q = pred[j, 3]
        e[j, 0] = 1.5 * p * (psi_m * i_q + (L_d - L_q) * i_d * i_q) - T_ref
        e[j, 1] = i_d + (L_d - L_q) / psi_m * (i_d * i_d - i_q * i_q)
    return e


@njit(cache=True)
def current_within(pred: np.ndarray, i_max: float) -> np.ndarray:
    """(K,) bool: the predicted αβ current (columns 0, 1) keeps |i⃗| ≤ î."""
    k = pred.shape[0]
    ok = np.empty(k, dtype=np.bool_)
    for j in range(k):
        ok[j] = pred[j, 0] * pred[j, 0] + pred[j, 1] * pred[j, 1] <= i_max * i_max
    return ok


def speed_next(omega: float, T_e: float, T_e_next, T_l: float, p: int, J_m: float, h: float):
    """ω[n+1] [rad/s el.] by the N = 2 Taylor step (2.58): the trapezoid in T_e (module doc)."""
    return omega + h * p / J_m * (0.5 * (T_e + np.asarray(T_e_next)) - T_l)


def di_next(x0, x1, u, d: float, tau0: float, tau1: float, h: float):
    """Exact DI step (5.3) with load (5.11): returns (x_0[n+1], x_1[n+1]).

    ``x_0⁺ = x_0 + (h/τ_0)u``, ``x_1⁺ = x_1 + (h/τ_1)(x_0 − d) + (h²/(2τ_0τ_1))u``.
    Broadcasts over arrays of u (the candidates).
    """
    u = np.asarray(u, dtype=np.float64)
    return x0 + h / tau0 * u, x1 + h / tau1 * (x0 - d) + h * h / (2.0 * tau0 * tau1) * u


def committed_voltage(action, actuation: str, v_dc: float) -> np.ndarray:
    """The αβ voltage [V] an already committed env action applies (for delay compensation §3.2.2).

    ``finite``: switching state 0–7; ``continuous``: normalised reference v*/(2v_dc/3),
    projected into the hexagon as the env does.
    """
    if actuation == "finite":
        return v_dc * VECTORS[int(action)]
    v = np.asarray(action, dtype=np.float64).reshape(1, 2) * (2.0 * v_dc / 3.0)
    if v[0, 0] * v[0, 0] + v[0, 1] * v[0, 1] <= v_dc * v_dc / 3.0:   # inside the inscribed circle
        return v[0]
    return project_to_hexagon(v, v_dc)[0]
