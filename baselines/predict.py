"""The controllers' predictive models: the thesis's Taylor/Euler discretisations (§2.4).

These are deliberately a *different* code path from the plant integrator
(``qtoc_envs.physics.plants``, RK4 with sub-steps): they share only the parameters and
the equations. A controller that predicted with the plant integrator would hide the
model error the thesis's controllers live with.

* PMSM currents, (3.12)–(3.13): forward Euler (N = 1 in (2.58)) of the plant's own current
  equation of (2.36) (``qtoc_envs.physics.plants.pmsm_current_derivative``, the corrected
  rotor-frame model (2.28), thesis-notes §2.2.2, erratum 3). ω and θ are frozen over the
  step (3.13). The same function predicts the currents of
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

# the compiled predictions live with the env's inner loop (qtoc_envs.control.predict)
from qtoc_envs.control.predict import (candidate_voltages, current_within, mtpa_residual,  # noqa: F401
                                       pmsm_euler, pmsm_torque_errors)
from qtoc_envs.physics.inverter import VECTORS, project_to_hexagon

#: The seven distinct switching states of (2.5)/(3.14): v_7 gives the same voltage as v_0.
CANDIDATES = np.arange(7)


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
