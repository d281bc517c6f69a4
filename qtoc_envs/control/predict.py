"""The controllers' predictive models, compiled: the thesis's Euler discretisations (§2.4).

Shared by the thesis controllers (``baselines``) and the inner torque loop of the envs'
``command="torque"`` mode (:mod:`qtoc_envs.control.inner`). They are deliberately a *different*
code path from the plant integrator (``qtoc_envs.physics.plants``, RK4 with sub-steps): they
share only the parameters and the equations; a controller that predicted with the plant
integrator would hide the model error the thesis's controllers live with.

* PMSM currents, (3.12)–(3.13): forward Euler (N = 1 in (2.58)) of the plant's own current
  equation of (2.36) (``qtoc_envs.physics.plants.pmsm_current_derivative``: the corrected
  rotor-frame model (2.28), thesis-notes §2.2.2, erratum 3), ``i⃗[n+1] = i⃗ + h di⃗/dt``.
  ω and θ are frozen over the step (3.13). The same function predicts the currents of
  the two-mass drive (10.2), whose electrics are the PMSM's with ω = ω_m, θ = θ_m.
* Induction motor, (2.56): one Euler step of the plant's own right-hand side row
  (``qtoc_envs.physics.plants``) at v⃗ = 0 (the *free* prediction); f is affine in v⃗ with
  ∂(di⃗/dt)/∂v⃗ = I/(σL_s), so ``i⃗[n+1](v⃗) = i⃗_free + (h/(σL_s)) v⃗``; the predicted currents
  are rotated into the frame of the predicted flux ψ⃗[n+1] (B.3)–(B.4).

Angles and speeds are electrical (rad, rad/s).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..physics.formulas import pmsm_torque, to_dq
from ..physics.inverter import VECTORS
from ..physics.plants import im_held_rhs_row, im_rhs_row, pmsm_current_derivative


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
    ce = np.cos(theta_eval)
    se = np.sin(theta_eval)
    k = v.shape[0]
    out = np.empty((k, 4))
    for j in range(k):
        dia, dib, _, _ = pmsm_current_derivative(c, s, i_a, i_b, omega, v[j, 0], v[j, 1], r_s, psi_m, L_d, L_q)
        na = i_a + h * dia
        nb = i_b + h * dib
        out[j, 0] = na
        out[j, 1] = nb
        out[j, 2], out[j, 3] = to_dq(ce, se, na, nb)
    return out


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
        e[j, 0] = pmsm_torque(p, psi_m, L_d, L_q, i_d, i_q) - T_ref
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


@njit(cache=True)
def im_candidate_currents(ia0: float, ib0: float, psi_alpha: float, psi_beta: float,
                          v: np.ndarray, b: float) -> np.ndarray:
    """Predicted currents of candidate voltages v (K, 2) [V] from the free prediction (ia0, ib0)
    and the gain b = h/(σL_s), rotated into the frame of the predicted flux ψ⃗[n+1] (B.3)–(B.4).

    Returns:
        (K, 4): i_α, i_β, i_d, i_q [A] at n + 1.
    """
    th = np.arctan2(psi_beta, psi_alpha)
    c = np.cos(th)
    s = np.sin(th)
    k = v.shape[0]
    out = np.empty((k, 4))
    for j in range(k):
        ia = ia0 + b * v[j, 0]
        ib = ib0 + b * v[j, 1]
        out[j, 0] = ia
        out[j, 1] = ib
        out[j, 2], out[j, 3] = to_dq(c, s, ia, ib)
    return out


@njit(cache=True)
def _state_row(ia: float, ib: float, fa: float, fb: float, w: float) -> np.ndarray:
    x = np.zeros(6)
    x[0], x[1], x[2], x[3], x[4] = ia, ib, fa, fb, w
    return x


@njit(cache=True)
def _from_free(x: np.ndarray, f: np.ndarray, h: float, v: np.ndarray, b: float):
    fa1 = x[2] + h * f[2]
    fb1 = x[3] + h * f[3]
    return (im_candidate_currents(x[0] + h * f[0], x[1] + h * f[1], fa1, fb1, v, b),
            np.hypot(fa1, fb1), x[4] + h * f[4])


@njit(cache=True)
def _candidates_im(ia, ib, fa, fb, w, T_l, p, h, v, b):
    x, f = _state_row(ia, ib, fa, fb, w), np.empty(6)
    im_rhs_row(x, np.zeros(2), T_l, p, f)
    return _from_free(x, f, h, v, b)


@njit(cache=True)
def _candidates_im_held(ia, ib, fa, fb, w, T_l, p, h, v, b):
    x, f = _state_row(ia, ib, fa, fb, w), np.empty(6)
    im_held_rhs_row(x, np.zeros(2), T_l, p, f)
    return _from_free(x, f, h, v, b)


IM_CANDIDATES = {"im": _candidates_im, "im_held": _candidates_im_held}
