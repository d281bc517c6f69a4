"""Reduced-order extended Kalman filter of Appendix A (thesis-notes §11, (A.1)–(A.22)).

The drive's state is split into the measured stator currents y_2 = i⃗_s (treated as
noise-free, (A.8)) and the reduced state p of everything else, which is filtered:

==========  ===========================================  ======================
drive       p (A.6)/(A.7)                                units
==========  ===========================================  ======================
``pmsm``    ω, θ, T_l                                    rad/s, rad, N m
``im``      ψ_rα, ψ_rβ, ω, θ, T_l                        Wb, Wb, rad/s, rad, N m
``two_mass``ω_m, θ_m, T_s, ω_l, T_l                      rad/s, rad, N m, rad/s, N m
==========  ===========================================  ======================

Speeds and angles are **electrical** (rad/s, rad). T_l is a constant in the model
(A.1). The noisy measurement is y_1 = θ (the encoder angle, (A.5)).

Model (A.11)–(A.13). ``g`` is the Taylor discretisation (2.58) of the non-current states
with the measured current i⃗[n] and the applied voltage v⃗[n] held over the period; each
state's order N_i is the lowest derivative in which v⃗ appears: ω, ψ⃗ and ω_m: N = 2;
θ (A.4) and T_s: N = 3; ω_l: N = 4; T_l: N = 0 (A.1). The output is
``z[n] = c(p[n], u[n], y_2[n]) = [θ[n], i⃗[n+1]]`` (A.13), with i⃗[n+1] the forward-Euler
(N = 1) current prediction. The first derivatives come from the plant right-hand sides
(``qtoc_envs.physics.plants``, the one source of truth for the physics); the higher
derivatives are written out here. This is a different code path from the plant's RK4.

Filter per sample n (the thesis's costate form, which puts all the work that does not
need i⃗[n] before it is measured):

* correction (A.14): ``p̂[n|n] = q[n] + H_2[n−1] y_2[n]``;
* Jacobians (A.15)/(A.16) ``A = ∂g/∂p``, ``C = ∂c/∂p`` at p̂[n|n] by the **complex step**
  ``∂f/∂p_j = Im f(p + iε e_j)/ε`` (ε = 1e-20): exact to rounding, no step-size tuning;
* gain (A.17) ``H = A P Cᵀ (R + C P Cᵀ)⁻¹`` (predictor form), split H = [H_1 | H_2] (A.9);
* prediction (A.19) ``p̂[n+1|n] = g(p̂[n|n], u[n], y_2[n])`` — also the delay-compensation
  prediction of §3.2.2;
* costate (A.20) ``q[n+1] = p̂[n+1|n] + H_1 y_1[n] − H ẑ[n]``, ``ẑ[n] = c(p̂[n|n], …)``;
* covariance (A.21) ``P[n+1] = A P Aᵀ + Q − H C P Aᵀ`` (then symmetrised);
* state (A.22) ``x̂[n] = [y_2[n], p̂[n|n]]``.

Together these are the predictor-form EKF ``p̂[n+1|n+1] = g(p̂[n|n]) + H (z[n] − ẑ[n])``;
:func:`tests.test_ekf` checks the equivalence. The encoder angle of sample n therefore
enters the estimate of sample n+1, as in the thesis.

Tuning (Q, R and P_0 are not given in the thesis, which tuned them by trial; thesis-notes §11).
They are chosen here per drive as standard deviations (the ``tuning`` of :data:`OBSERVER_MODELS`):

* R: θ — the encoder's quantisation, step/√12 (the half-step bias of the floor quantiser
  is removed from the measurement by :class:`EncoderAngle`), times ``Tuning.angle_noise``
  (1 here; the TwoMassTorsion closed loops of :mod:`baselines.measured` use 15); i⃗[n+1] — √2·σ_i for the
  current noise σ_i (it enters through i⃗[n] and i⃗[n+1]; default σ_i = 0.05 A) plus
  0.02 A of Euler model error (the one-step Euler error at 2π·100 rad/s is ≈ 0.008 A,
  checked in tests/test_ekf.py).
* Q per sample: T_l a random walk of 0.05 N m (sets how fast T̂_l follows a load step:
  5 N m is found to 0.3 N m within ≈ 15–20 ms); ω (and ω_m, ω_l) 0.05 rad/s, the effect
  of a white unmodelled torque of ≈ 3 N m per sample (0.05/(h p/J_m), PMSM at 46 µs);
  T_s 0.05 N m; ψ⃗ 2e-5 Wb; θ 1e-6 rad (it follows ω exactly in the model). Larger speed noise (0.5) made T̂_l
  three times slower and the speed estimate noisier (0.5 rad/s rms against 0.1); these
  values were picked by simulation of the envs with σ_i = 0.05 A (the tests' scenarios).
* Two-mass drive: the load sits four integrators from the encoder and the shaft is
  undamped, so a fast T̂_l picks up shaft transients (closed loop with the T_s SQTOC,
  σ_Tl = 0.05 gave T̂_l errors of 2.8 N m during the 0 → 7 N m step); there σ_Tl = 0.01,
  σ_ωm = σ_ωl = 0.005 rad/s and T_s 0.005 N m. With T_s at 0.05 N m (as the PMSM's speed
  noise) T̂_s followed the encoder's quantisation and the T_s SQTOC on the EKF kept swinging
  by 0.4–1.0 N m (baselines/measured.py); at 0.005 it settles, and in the open-loop test of
  tests/test_ekf.py a 3 N m load step is found to 0.25 N m within 15 ms (was 2 N m).
* P_0: the squared expected initial errors, kept moderate — a P_0 at the trip speed
  (2π·250 rad/s) made the first current innovations swing ω̂ by ≈ 16 rad/s and T̂_l up to
  ≈ 10 N m within 20 samples on the position drive at rest. PMSM: 2π·10 rad/s, 2 N m (a
  true 314 rad/s error is still gone within 1 ms: the θ innovation grows by ωh per sample);
  IM: 2π·100 rad/s, 6 N m, flux 0.6 Wb; two-mass (its scenarios start at rest): 2π·10
  rad/s, T_s 1 N m, T_l 3 N m; θ one encoder step.

Figures (σ_i = 0.05 A, tests/test_ekf.py scenarios): PMSM from ω̂ = 0 at 2π·50 rad/s,
|ω̂ − ω| < 1.2 rad/s after 1 ms and < 0.4 rad/s in steady state; IM from ψ̂ = 0,
|ψ̂ − ψ| < 0.035 Wb after 30 ms and < 0.003 Wb after 100 ms. One update
(:meth:`ReducedOrderEKF.correct` + :meth:`~ReducedOrderEKF.predict`) takes ≈ 6 µs
(median on the 2-core dev machine, PMSM 5.5, IM 6.1, two-mass 6.4 µs;
``python -c "from baselines.ekf import time_updates; print(time_updates())"``), most of it
the Python → numba call overhead: each update is one compiled call per step, writing its
results in place.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from qtoc_envs import checks
from qtoc_envs.core import CURRENT_NOISE_MAX
from qtoc_envs.physics.formulas import to_dq
from qtoc_envs.physics.plants import im_rhs_row, pmsm_rhs_row, two_mass_rhs_row

_EPS = 1e-20          # complex-step size


# ----------------------------------------------------------------------------- models g, c (A.11)–(A.13)
@njit(cache=True)
def _plant_state(y2, pr):
    """The plant's state row [i⃗, p without T_l] and an empty derivative row of its dtype."""
    n = pr.shape[0] + 1
    x = np.empty(n, dtype=pr.dtype)
    x[0] = y2[0]
    x[1] = y2[1]
    x[2:] = pr[:-1]
    return x, np.empty(n, dtype=pr.dtype)


@njit(cache=True)
def _output(z, theta, y2, f, h):
    """c(·) of (A.13): [θ[n], i⃗[n+1]] with the forward-Euler current step i⃗ + h di⃗/dt."""
    z[0] = theta
    z[1] = y2[0] + h * f[0]
    z[2] = y2[1] + h * f[1]


@njit(cache=True)
def _pmsm_torque_rate(i_a, i_b, w, th, dia, dib, k):
    """dT_e/dt [N m/s] of (2.30) along the current derivative (dia, dib) [A/s]."""
    c = np.cos(th)
    s = np.sin(th)
    i_d, i_q = to_dq(c, s, i_a, i_b)
    did = c * dia + s * dib + w * i_q          # d/dt of T(θ)ᵀ i⃗
    diq = -s * dia + c * dib - w * i_d
    return 1.5 * k.p * (k.psi_m * diq + (k.L_d - k.L_q) * (did * i_q + i_d * diq))


@njit(cache=True)
def pmsm_model(X, y2, v, k, h, G, Z):
    """PMSM: p = [ω, θ, T_l]; writes g(p) (A.19) and c(p) = [θ, i⃗[n+1]] (A.13).

    Every model takes rows p = X[r] (complex: the complex-step points), the measured
    current y2 = i⃗[n] [A], the voltage v = v⃗[n] [V], the plant kernel k and h [s], and
    writes g into G[r] and c into Z[r].
    ω: N = 2, θ: N = 3 (A.4), T_l constant (A.1).
    """
    for r in range(X.shape[0]):
        pr, g, z = X[r], G[r], Z[r]
        x, f = _plant_state(y2, pr)
        pmsm_rhs_row(x, v, pr[2], k, f)
        wdd = k.p / k.J_m * _pmsm_torque_rate(y2[0], y2[1], pr[0], pr[1], f[0], f[1], k)
        g[0] = pr[0] + h * f[2] + 0.5 * h * h * wdd
        g[1] = pr[1] + h * pr[0] + 0.5 * h * h * f[2] + h * h * h / 6.0 * wdd
        g[2] = pr[2]
        _output(z, pr[1], y2, f, h)


@njit(cache=True)
def im_model(X, y2, v, k, h, G, Z):
    """IM: p = [ψ_α, ψ_β, ω, θ, T_l]; ψ⃗ and ω: N = 2, θ: N = 3, T_l constant.

    ψ̈ = ω̇Jψ⃗ + ωJψ̇ − ψ̇/τ_r + (L_m/τ_r) di⃗/dt (from (2.56)); ω̈ = (p/J_m) dT_e/dt with
    dT_e/dt = (3/2) p k_r (ψ̇ × i⃗ + ψ⃗ × di⃗/dt) (2.57).
    """
    for r in range(X.shape[0]):
        pr, g, z = X[r], G[r], Z[r]
        x, f = _plant_state(y2, pr)
        im_rhs_row(x, v, pr[4], k, f)
        w = pr[2]
        wd = f[4]
        fa_dd = -wd * pr[1] - w * f[3] - f[2] / k.tau_r + k.L_m / k.tau_r * f[0]
        fb_dd = wd * pr[0] + w * f[2] - f[3] / k.tau_r + k.L_m / k.tau_r * f[1]
        te_d = 1.5 * k.p * k.k_r * (f[2] * y2[1] - f[3] * y2[0] + pr[0] * f[1] - pr[1] * f[0])
        wdd = k.p / k.J_m * te_d
        hh = 0.5 * h * h
        g[0] = pr[0] + h * f[2] + hh * fa_dd
        g[1] = pr[1] + h * f[3] + hh * fb_dd
        g[2] = w + h * wd + hh * wdd
        g[3] = pr[3] + h * w + hh * wd + h * h * h / 6.0 * wdd
        g[4] = pr[4]
        _output(z, pr[3], y2, f, h)


@njit(cache=True)
def two_mass_model(X, y2, v, k, h, G, Z):
    """Two-mass drive: p = [ω_m, θ_m, T_s, ω_l, T_l] (10.2) with the corrected (10.3).

    Orders (2.58): ω_m N = 2, θ_m N = 3, T_s N = 3, ω_l N = 4, T_l constant.
    """
    for r in range(X.shape[0]):
        pr, g, z = X[r], G[r], Z[r]
        x, f = _plant_state(y2, pr)
        two_mass_rhs_row(x, v, pr[4], k, f)
        am = k.p / k.J_m
        al = k.p / k.J_l
        cs = k.c / k.p
        te_d = _pmsm_torque_rate(y2[0], y2[1], pr[0], pr[1], f[0], f[1], k)
        wm_dd = am * (te_d - f[4])
        ts_dd = cs * (f[2] - f[5])
        wl_dd = al * f[4]
        ts_ddd = cs * (wm_dd - wl_dd)
        wl_ddd = al * ts_dd
        wl_dddd = al * ts_ddd
        h2 = h * h / 2.0
        h3 = h * h * h / 6.0
        g[0] = pr[0] + h * f[2] + h2 * wm_dd
        g[1] = pr[1] + h * pr[0] + h2 * f[2] + h3 * wm_dd
        g[2] = pr[2] + h * f[4] + h2 * ts_dd + h3 * ts_ddd
        g[3] = pr[3] + h * f[5] + h2 * wl_dd + h3 * wl_ddd + h * h * h * h / 24.0 * wl_dddd
        g[4] = pr[4]
        _output(z, pr[1], y2, f, h)


@njit(cache=True)
def _complex_step_points(p):
    """Row 0: p; row j+1: p + iε e_j (the complex-step points of (A.15)/(A.16))."""
    n = p.shape[0]
    X = np.empty((n + 1, n), dtype=np.complex128)
    for r in range(n + 1):
        for j in range(n):
            X[r, j] = p[j]
    for j in range(n):
        X[j + 1, j] += 1j * _EPS
    return X, np.empty((n + 1, n), dtype=np.complex128), np.empty((n + 1, 3), dtype=np.complex128)


@njit(cache=True)
def _inverse3(S, out) -> bool:
    """out = S⁻¹ of a 3×3 matrix by its adjugate; False (out untouched) if det S is 0 or not finite."""
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]
    c02 = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    det = S[0, 0] * c00 + S[1, 0] * c01 + S[2, 0] * c02
    if det == 0.0 or not math.isfinite(det):
        return False
    out[0, 0], out[0, 1], out[0, 2] = c00 / det, c01 / det, c02 / det
    out[1, 0] = (S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]) / det
    out[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) / det
    out[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) / det
    out[2, 0] = (S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]) / det
    out[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) / det
    out[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) / det
    return True


@njit(cache=True)
def _matmul(X, Y):
    """X @ Y by loops: for the filter's n × 3 and n × n (n ≤ 5) products a BLAS call costs
    more than the arithmetic."""
    out = np.empty((X.shape[0], Y.shape[1]))
    for i in range(X.shape[0]):
        for k in range(Y.shape[1]):
            s = 0.0
            for j in range(X.shape[1]):
                s += X[i, j] * Y[j, k]
            out[i, k] = s
    return out


@njit(cache=True)
def _gain_update(G, Z, y1, P, Q, R, p_pred, q, H2) -> bool:
    """From the model at the complex-step points: A (A.15), C (A.16), then (A.17), (A.20), (A.21).

    Writes p̂[n+1|n] (A.19) into ``p_pred``, q[n+1] into ``q``, H_2[n] into ``H2`` and
    P[n+1] into ``P``, in place. Returns False, writing nothing, when R + C P Cᵀ is not
    invertible (a non-finite P). P is symmetric (P_0 is, and every update is
    symmetrised), so C P Aᵀ = (A P Cᵀ)ᵀ.
    """
    n = G.shape[1]
    A = np.empty((n, n))
    C = np.empty((3, n))
    for i in range(n):
        for j in range(n):
            A[i, j] = G[j + 1, i].imag / _EPS
    for i in range(3):
        for j in range(n):
            C[i, j] = Z[j + 1, i].imag / _EPS
    PCt = _matmul(P, C.T)                               # P Cᵀ
    Si = np.empty((3, 3))
    if not _inverse3(R + _matmul(C, PCt), Si):          # (R + C P Cᵀ)⁻¹
        return False
    APCt = _matmul(A, PCt)                              # A P Cᵀ
    H = _matmul(APCt, Si)                               # (A.17)
    Pn = _matmul(_matmul(A, P), A.T) + Q - _matmul(H, APCt.T)   # (A.21), C P Aᵀ = (A P Cᵀ)ᵀ
    for i in range(n):
        g0 = G[0, i].real
        p_pred[i] = g0                                  # (A.19)
        q[i] = g0 + H[i, 0] * y1 - (H[i, 0] * Z[0, 0].real + H[i, 1] * Z[0, 1].real
                                    + H[i, 2] * Z[0, 2].real)        # (A.20)
        H2[i, 0] = H[i, 1]
        H2[i, 1] = H[i, 2]
        for k in range(n):
            P[i, k] = 0.5 * (Pn[i, k] + Pn[k, i])
    return True


@njit(cache=True)
def _correct(q, H2, i_a, i_b, out) -> bool:
    """(A.14) into ``out``: q + H_2 [i_α, i_β]; returns whether every element is finite."""
    ok = True
    for j in range(q.shape[0]):
        out[j] = q[j] + (H2[j, 0] * i_a + H2[j, 1] * i_b)
        ok = ok and math.isfinite(out[j])
    return ok


# One compiled step per drive: passing the model as a function argument would cost ~8 µs
# of dispatch per call and defeat numba's cache. Each writes its results in place
# (returning arrays would cost a boxing each) and returns _gain_update's flag.
@njit(cache=True)
def _predict_pmsm(p, y1, y2, v, P, Q, R, k, h, p_pred, q, H2):
    X, G, Z = _complex_step_points(p)
    pmsm_model(X, y2, v, k, h, G, Z)
    return _gain_update(G, Z, y1, P, Q, R, p_pred, q, H2)


@njit(cache=True)
def _predict_im(p, y1, y2, v, P, Q, R, k, h, p_pred, q, H2):
    X, G, Z = _complex_step_points(p)
    im_model(X, y2, v, k, h, G, Z)
    return _gain_update(G, Z, y1, P, Q, R, p_pred, q, H2)


@njit(cache=True)
def _predict_two_mass(p, y1, y2, v, P, Q, R, k, h, p_pred, q, H2):
    X, G, Z = _complex_step_points(p)
    two_mass_model(X, y2, v, k, h, G, Z)
    return _gain_update(G, Z, y1, P, Q, R, p_pred, q, H2)


def linearise(drive: str, p: np.ndarray, y2, v, kernel, h: float):
    """g(p), c(p) and the Jacobians A = ∂g/∂p (A.15), C = ∂c/∂p (A.16) by the complex step.

    For tests and analysis; the filter computes the same inside its compiled step.

    Raises:
        ValueError: an unknown drive, or p, y2, v not of the drive's lengths (p: its ``names``; 2, 2).
    """
    if drive not in OBSERVER_MODELS:
        raise ValueError(f"drive: expected one of {tuple(OBSERVER_MODELS)}, got {drive!r}")
    p = np.asarray(p, dtype=np.float64)
    y2, v = np.asarray(y2, dtype=np.float64), np.asarray(v, dtype=np.float64)
    for name, a, n in (("p", p, len(OBSERVER_MODELS[drive].names)), ("y2", y2, 2), ("v", v, 2)):
        if a.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},) for drive {drive!r}, got {a.shape}")
    X, G, Z = _complex_step_points(p)
    OBSERVER_MODELS[drive].model(X, y2, v, kernel, h, G, Z)
    return G[0].real.copy(), Z[0].real.copy(), G[1:].imag.T / _EPS, Z[1:].imag.T / _EPS


# ----------------------------------------------------------------------------- tuning
@dataclass(frozen=True)
class Tuning:
    """Q, R and P_0 as standard deviations (per sample for Q), in the units of p.

    Attributes:
        q: process-noise std per sample of each element of p.
        current_error: model/Euler error of the predicted i⃗[n+1] [A] (added to √2·σ_i in R).
        p0: expected initial error of each element of p (P_0 = diag(p0²)).
        angle_noise: the std of the encoder angle's error in R as a multiple of the
            quantisation's step/√12 (1: the quantisation as white noise; the two-mass drive's
            is larger, see the module docstring).
    """

    q: tuple[float, ...]
    current_error: float
    p0: tuple[float, ...]
    angle_noise: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.angle_noise, (int, float)) and math.isfinite(self.angle_noise)
                and self.angle_noise > 0):
            raise ValueError(f"angle_noise: expected a positive finite multiple of step/√12, got {self.angle_noise!r}")


# ----------------------------------------------------------------------------- one record per drive family
@dataclass(frozen=True)
class ObserverModel:
    """The reduced-order EKF's model of one drive family (``qtoc_envs.families``; App. A)."""

    #: the reduced state p (A.6)/(A.7).
    names: tuple[str, ...]
    #: the index of θ in p.
    theta_index: int
    #: g(p), c(p) (A.11)–(A.13), compiled, over complex-step points.
    model: Callable
    #: the compiled prediction and gain step (A.15)–(A.21).
    predict: Callable
    #: the default Q/R/P_0, chosen by simulation (the module docstring and tests/test_ekf.py).
    tuning: Tuning


OBSERVER_MODELS: dict[str, ObserverModel] = {
    "pmsm": ObserverModel(("omega", "theta", "T_l"), 1, pmsm_model, _predict_pmsm,
                          Tuning(q=(0.05, 1e-6, 0.05), current_error=0.02, p0=(2 * math.pi * 10, 1e-3, 2.0))),
    "im": ObserverModel(("psi_alpha", "psi_beta", "omega", "theta", "T_l"), 3, im_model, _predict_im,
                        Tuning(q=(2e-5, 2e-5, 0.05, 1e-6, 0.05), current_error=0.02,
                               p0=(0.6, 0.6, 2 * math.pi * 100, 2e-3, 6.0))),
    "two_mass": ObserverModel(("omega_m", "theta_m", "T_s", "omega_l", "T_l"), 1, two_mass_model, _predict_two_mass,
                              Tuning(q=(0.005, 1e-6, 0.005, 0.005, 0.01), current_error=0.02,
                                     p0=(2 * math.pi * 10, 1e-3, 1.0, 2 * math.pi * 10, 3.0))),
}


# ----------------------------------------------------------------------------- angle from the encoder
class EncoderAngle:
    """Unwrapped electrical angle [rad] from successive cos/sin of the quantised angle.

    The env's encoder floors θ to multiples of ``step`` (quadrature, electrical rad), so
    the measurement lies in (θ − step, θ]: half a step is added to remove that bias.
    Successive samples are unwrapped (the angle moves far less than π per sample).
    """

    def __init__(self, step: float) -> None:
        if not step > 0:
            raise ValueError(f"step: expected a positive encoder step [rad], got {step!r}")
        self.step = float(step)
        self._last: float | None = None

    def reset(self) -> None:
        self._last = None

    def __call__(self, cos_theta: float, sin_theta: float, absolute: float | None = None) -> float:
        """The unwrapped angle; ``absolute`` (the encoder count as an angle) overrides unwrapping."""
        if absolute is not None:
            q = float(absolute)
        else:
            a = math.atan2(sin_theta, cos_theta)
            if self._last is None:
                q = a
            else:
                q = self._last + math.remainder(a - self._last, 2.0 * math.pi)
        self._last = q
        return q + 0.5 * self.step


# ----------------------------------------------------------------------------- the filter
class ReducedOrderEKF:
    """The reduced-order EKF of Appendix A for one drive.

    Usage per sample n: ``p_hat = ekf.correct(theta, i_ab)`` (A.14) gives p̂[n|n]; decide
    u[n]; then ``ekf.predict(v_ab)`` ((A.15)–(A.21)) with the voltage [V] applied over
    the period [n, n+1]. :attr:`p_pred` is (A.19)'s p̂[n+1|n] after :meth:`predict`.

    Args:
        drive: ``"pmsm"``, ``"im"`` or ``"two_mass"``.
        kernel: the plant kernel (``params.kernel()``; for the two-mass drive
            ``TwoMassParams.kernel()``).
        h: sampling period [s].
        encoder_step: encoder resolution [electrical rad] (R of θ = (angle_noise · step)²/12).
        current_noise: std σ_i [A] of the current measurement noise assumed in R, in
            [0, 10 A] as the env's ``current_noise``.
        tuning: Q/R/P_0 (default the drive's ``OBSERVER_MODELS[drive].tuning``).
    """

    def __init__(self, drive: str, kernel, h: float, *, encoder_step: float, current_noise: float = 0.05,
                 tuning: Tuning | None = None) -> None:
        if drive not in OBSERVER_MODELS:
            raise ValueError(f"drive: expected one of {tuple(OBSERVER_MODELS)}, got {drive!r}")
        record = OBSERVER_MODELS[drive]
        if not (isinstance(h, (int, float)) and h > 0 and math.isfinite(h)):
            raise ValueError(f"h: expected a positive sampling period [s], got {h!r}")
        if not (encoder_step > 0):
            raise ValueError(f"encoder_step: expected a positive angle [rad], got {encoder_step!r}")
        current_noise = checks.real("current_noise", current_noise, 0.0, CURRENT_NOISE_MAX)
        self.drive = drive
        self.names = record.names
        self.kernel = kernel
        self.h = float(h)
        self.tuning = record.tuning if tuning is None else tuning
        n = len(self.names)
        if len(self.tuning.q) != n or len(self.tuning.p0) != n:
            raise ValueError(f"tuning: expected q and p0 of length {n} for {drive} ({self.names})")
        self._predict = record.predict
        self.Q = np.diag(np.square(np.asarray(self.tuning.q, dtype=np.float64)))
        r_i = 2.0 * current_noise**2 + self.tuning.current_error**2
        self.R = np.diag([(self.tuning.angle_noise * encoder_step)**2 / 12.0, r_i, r_i])
        self.P0 = np.diag(np.square(np.asarray(self.tuning.p0, dtype=np.float64)))
        self._theta = record.theta_index
        self.reset(np.zeros(n))

    def reset(self, p0: np.ndarray) -> None:
        """Start from the prior p̂[0|0] = ``p0`` with P = P_0 and H_2[−1] = 0."""
        p0 = np.asarray(p0, dtype=np.float64).reshape(-1)
        if p0.shape != (len(self.names),) or not np.all(np.isfinite(p0)):
            raise ValueError(f"p0: expected {len(self.names)} finite values {self.names}, got {p0!r}")
        self.q = p0.copy()
        self.H2 = np.zeros((len(self.names), 2))
        self.P = self.P0.copy()
        self.p_hat = p0.copy()
        self.p_pred = p0.copy()
        #: whether the last :meth:`correct` gave a finite p̂[n|n] (False: the filter diverged)
        self.finite = True
        self._y1 = float(p0[self._theta])
        self._y2 = np.zeros(2)

    def correct(self, theta: float, i_ab) -> np.ndarray:
        """(A.14): p̂[n|n] = q[n] + H_2[n−1] y_2[n] from the measured currents [A].

        ``theta`` (the unwrapped, de-biased encoder angle [rad]) is kept for (A.20).
        Returns a new array; :attr:`finite` says whether all of it is finite.
        """
        i_a, i_b = i_ab
        self._y1 = float(theta)
        self._y2 = y2 = np.array((float(i_a), float(i_b)))
        self.p_hat = np.empty(self.q.shape[0])
        self.finite = _correct(self.q, self.H2, y2[0], y2[1], self.p_hat)
        return self.p_hat

    def predict(self, v_ab) -> np.ndarray:
        """(A.15)–(A.21) with the voltage v⃗[n] [V] applied over the coming period; returns p̂[n+1|n].

        q, H_2 and P are updated in place; p̂[n+1|n] is a new array.
        """
        v = np.asarray(v_ab, dtype=np.float64).reshape(2)
        self.p_pred = np.empty(self.q.shape[0])
        if not self._predict(self.p_hat, self._y1, self._y2, v, self.P, self.Q, self.R, self.kernel, self.h,
                             self.p_pred, self.q, self.H2):
            # R + C P Cᵀ not invertible (a non-finite P): mark the filter diverged; the next
            # correction returns NaN, which the caller answers with reset()
            self.p_pred[:] = np.nan
            self.q = self.p_pred.copy()
        return self.p_pred

    def estimate(self) -> dict[str, float]:
        """(A.22): x̂[n] = [y_2[n], p̂[n|n]] as a dict (i_alpha, i_beta and :attr:`names`)."""
        out = {"i_alpha": float(self._y2[0]), "i_beta": float(self._y2[1])}
        out.update({n: float(v) for n, v in zip(self.names, self.p_hat)})
        return out


def time_updates(n: int = 20000) -> dict[str, float]:
    """Median wall time [µs] of one update (correct + predict) per drive, Table 2.1/2.2/10.1."""
    import time

    from qtoc_envs.physics.params import H_CONTINUOUS, IMParams, PMSMParams, TwoMassParams

    out = {}
    for drive, par in (("pmsm", PMSMParams()), ("im", IMParams()), ("two_mass", TwoMassParams())):
        ekf = ReducedOrderEKF(drive, par.kernel(), H_CONTINUOUS, encoder_step=1e-3)
        p0 = np.zeros(len(ekf.names))
        ekf.reset(p0)
        times = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            ekf.correct(1e-3 * k, (1.0, 0.5))
            ekf.predict((10.0, 3.0))
            times[k] = time.perf_counter() - t0
        out[drive] = 1e6 * float(np.median(times[100:]))
    return out

