"""Plant right-hand sides and the accurate integrator (thesis-notes §2.2, §2.3, §10).

Each plant's right-hand side is written **once**, as a compiled (numba) function of one
state row ``rhs_row(x, u, d, p, out)``: ``x`` the state, ``u`` the applied input (αβ
voltage [V] for drives, the scalar actuation for abstract systems), ``d`` the load
torque [N m] (or the abstract disturbance), ``p`` the plant's kernel ``NamedTuple``
(``qtoc_envs.physics.params``). :func:`rhs` evaluates it over a batch ``(N, n)``;
:func:`integrate` advances a batch over one sampling period with classical RK4 and
sub-steps, piecewise-constant input segments (one segment for switching states and the
average PWM model, seven for switched PWM).

The controllers' predictive models (``baselines``) are the thesis's Taylor/Euler
discretisations: a different, cheaper code path that shares only these right-hand sides
and the parameters.

State layouts (speeds and angles electrical, rad/s and rad):

=============  =========================================================
``pmsm``       i_α, i_β [A], ω [rad/s], θ [rad]                 (2.36)
``pmsm_held``  the same with dω/dt = 0 (speed held by a load machine)
``im``         i_α, i_β [A], ψ_rα, ψ_rβ [Wb], ω [rad/s], θ [rad] (2.56) + dθ/dt = ω (A.4)
``im_held``    the same with dω/dt = 0
``two_mass``   i_α, i_β [A], ω_m [rad/s], θ_m [rad], T_s [N m], ω_l [rad/s]   (10.2)
``di``         x_0, x_1                                            (5.11)
``ti``         x_0, x_1, x_2                                       (9.1)
``abstract_two_mass``  x_0, x_1, x_2, x_3                          (10.11)
=============  =========================================================
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numba import njit

from .formulas import PY
from .formulas import im_torque as _im_torque
from .formulas import pmsm_torque as _pmsm_torque
from .formulas import to_alphabeta, to_dq


# ----------------------------------------------------------------------------- PMSM
@njit(cache=True, inline="always")
def pmsm_current_derivative(c, s, i_a, i_b, w, v_a, v_b, r_s, psi_m, L_d, L_q):
    """di⃗/dt of (2.36) via the corrected rotor-frame model (2.28) (thesis-notes §2.2.4, erratum 3).

    L_d di_d/dt = v_d − r_s i_d + ω L_q i_q,  L_q di_q/dt = v_q − r_s i_q − ω (L_d i_d + ψ_m),
    then di⃗/dt = T(θ) di̊/dt + ω J i⃗, with c = cos θ, s = sin θ, αβ currents i_a, i_b [A] and
    voltages v_a, v_b [V], ω [rad/s el.]. Returns (di_α/dt, di_β/dt [A/s], i_d, i_q [A]).
    The plants below and the controllers' Euler prediction (``qtoc_envs.control.predict``) call it.
    """
    i_d, i_q = to_dq(c, s, i_a, i_b)
    v_d, v_q = to_dq(c, s, v_a, v_b)
    did = (v_d - r_s * i_d + w * L_q * i_q) / L_d
    diq = (v_q - r_s * i_q - w * (L_d * i_d + psi_m)) / L_q
    da, db = to_alphabeta(c, s, did, diq)
    return da - w * i_b, db + w * i_a, i_d, i_q


@njit(cache=True, inline="always")
def _pmsm_current_derivative(i_a, i_b, w, th, v_a, v_b, p, r_s, psi_m, L_d, L_q):
    """:func:`pmsm_current_derivative` at the angle θ = ``th``, with T_e (2.30): (di_α/dt, di_β/dt, T_e)."""
    dia, dib, i_d, i_q = pmsm_current_derivative(np.cos(th), np.sin(th), i_a, i_b, w, v_a, v_b, r_s, psi_m, L_d, L_q)
    return dia, dib, _pmsm_torque(p, psi_m, L_d, L_q, i_d, i_q)


@njit(cache=True, inline="always")
def pmsm_rhs_row(x, u, d, p, out):
    """(2.36): PMSM in αβ with saliency; T_e (2.30), dω/dt = (p/J_m)(T_e − T_l) (2.31)."""
    dia, dib, te = _pmsm_current_derivative(x[0], x[1], x[2], x[3], u[0], u[1],
                                            p.p, p.r_s, p.psi_m, p.L_d, p.L_q)
    out[0] = dia
    out[1] = dib
    out[2] = p.p / p.J_m * (te - d)
    out[3] = x[2]


@njit(cache=True, inline="always")
def pmsm_held_rhs_row(x, u, d, p, out):
    """(2.36) with the speed held constant by the load machine (the torque-control tests)."""
    dia, dib, _ = _pmsm_current_derivative(x[0], x[1], x[2], x[3], u[0], u[1],
                                           p.p, p.r_s, p.psi_m, p.L_d, p.L_q)
    out[0] = dia
    out[1] = dib
    out[2] = 0.0
    out[3] = x[2]


# ----------------------------------------------------------------------------- IM
@njit(cache=True, inline="always")
def _im_electrical(x, u, p, out):
    """(2.56): τ_σ di⃗/dt = v⃗/r_σ − i⃗ − (k_r/(r_σ τ_r))(Jωτ_r − I)ψ⃗,
    τ_r dψ⃗/dt = Jωτ_r ψ⃗ − ψ⃗ + L_m i⃗.  Returns T_e = (3/2) p k_r (ψ⃗ × i⃗) (2.57)."""
    i_a, i_b, f_a, f_b, w = x[0], x[1], x[2], x[3], x[4]
    wt = w * p.tau_r
    # (Jωτ_r − I)ψ⃗ = [−ωτ_r ψ_β − ψ_α, ωτ_r ψ_α − ψ_β]
    m_a = -wt * f_b - f_a
    m_b = wt * f_a - f_b
    g = p.k_r / (p.r_sigma * p.tau_r)
    out[0] = (u[0] / p.r_sigma - i_a - g * m_a) / p.tau_sigma
    out[1] = (u[1] / p.r_sigma - i_b - g * m_b) / p.tau_sigma
    out[2] = (m_a + p.L_m * i_a) / p.tau_r
    out[3] = (m_b + p.L_m * i_b) / p.tau_r
    return _im_torque(p.p, p.k_r, f_a, f_b, i_a, i_b)


@njit(cache=True, inline="always")
def im_rhs_row(x, u, d, p, out):
    """(2.56) with dω/dt = (p/J_m)(T_e − T_l) (2.50) and dθ/dt = ω (A.4)."""
    te = _im_electrical(x, u, p, out)
    out[4] = p.p / p.J_m * (te - d)
    out[5] = x[4]


@njit(cache=True, inline="always")
def im_held_rhs_row(x, u, d, p, out):
    """(2.56) with the speed held constant by the load machine (the flux/torque tests)."""
    _im_electrical(x, u, p, out)
    out[4] = 0.0
    out[5] = x[4]


# ----------------------------------------------------------------------------- two-mass drive
@njit(cache=True, inline="always")
def two_mass_rhs_row(x, u, d, p, out):
    """(10.2) with the corrected T_s = +(c/p)(θ_r − θ_l) (10.3, erratum 26):
    dω_m/dt = (p/J_m)(T_e − T_s), dθ_m/dt = ω_m, dT_s/dt = (c/p)(ω_m − ω_l),
    dω_l/dt = (p/J_l)(T_s − T_l)."""
    dia, dib, te = _pmsm_current_derivative(x[0], x[1], x[2], x[3], u[0], u[1],
                                            p.p, p.r_s, p.psi_m, p.L_d, p.L_q)
    out[0] = dia
    out[1] = dib
    out[2] = p.p / p.J_m * (te - x[4])
    out[3] = x[2]
    out[4] = p.c / p.p * (x[2] - x[5])
    out[5] = p.p / p.J_l * (x[4] - d)


# ----------------------------------------------------------------------------- abstract systems
@njit(cache=True, inline="always")
def di_rhs_row(x, u, d, p, out):
    """(5.11): ẋ_0 = u/τ_0, ẋ_1 = (x_0 − d)/τ_1."""
    out[0] = u[0] / p.tau0
    out[1] = (x[0] - d) / p.tau1


@njit(cache=True, inline="always")
def ti_rhs_row(x, u, d, p, out):
    """(9.1)/(9.6): ẋ_0 = u/τ_0, ẋ_1 = (x_0 − d)/τ_1, ẋ_2 = x_1/τ_2."""
    out[0] = u[0] / p.tau0
    out[1] = (x[0] - d) / p.tau1
    out[2] = x[1] / p.tau2


@njit(cache=True, inline="always")
def abstract_two_mass_rhs_row(x, u, d, p, out):
    """(10.11): ẋ_0 = u/τ_0, ẋ_1 = −ω_c x_2 + k_u u, ẋ_2 = ω_c x_1 + k_d d, ẋ_3 = x_2/τ_3."""
    out[0] = u[0] / p.tau0
    out[1] = -p.omega_c * x[2] + p.k_u * u[0]
    out[2] = p.omega_c * x[1] + p.k_d * d
    out[3] = x[2] / p.tau3


# ----------------------------------------------------------------------------- batch helpers
def _make_batch(rhs_row):
    @njit(cache=False)
    def batch_rhs(x, u, d, p):
        out = np.empty_like(x)
        for k in range(x.shape[0]):
            rhs_row(x[k], u[k], d[k], p, out[k])
        return out

    @njit(cache=False, inline="always")
    def integrate_row(xr, u_seg, frac, dr, p, h, n_sub, k1, k2, k3, k4, tmp):
        """Advance one state row ``xr`` in place by h: RK4, ``n_sub`` sub-steps per input
        segment (``u_seg`` (S, m), ``frac`` (S,) shares of h); k1…tmp are (n,) scratch."""
        n = xr.shape[0]
        for s in range(u_seg.shape[0]):
            dt = frac[s] * h / n_sub
            if dt <= 0.0:
                continue
            ur = u_seg[s]
            for _ in range(n_sub):
                rhs_row(xr, ur, dr, p, k1)
                for j in range(n):
                    tmp[j] = xr[j] + 0.5 * dt * k1[j]
                rhs_row(tmp, ur, dr, p, k2)
                for j in range(n):
                    tmp[j] = xr[j] + 0.5 * dt * k2[j]
                rhs_row(tmp, ur, dr, p, k3)
                for j in range(n):
                    tmp[j] = xr[j] + dt * k3[j]
                rhs_row(tmp, ur, dr, p, k4)
                for j in range(n):
                    xr[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])

    @njit(cache=False)
    def integrate(x, u_seg, frac, d, p, h, n_sub):
        """Advance every row by h: RK4, ``n_sub`` sub-steps per input segment."""
        n = x.shape[1]
        out = x.copy()
        k1 = np.empty(n)
        k2 = np.empty(n)
        k3 = np.empty(n)
        k4 = np.empty(n)
        tmp = np.empty(n)
        for r in range(x.shape[0]):
            integrate_row(out[r], u_seg[r], frac[r], d[r], p, h, n_sub, k1, k2, k3, k4, tmp)
        return out

    return batch_rhs, integrate, integrate_row


@dataclass(frozen=True)
class Plant:
    """A plant: its state names, input width and compiled right-hand side."""

    name: str
    state_names: tuple[str, ...]
    input_dim: int
    rhs_row: Callable
    batch_rhs: Callable
    integrate_kernel: Callable
    #: compiled per-row RK4 step (the one integrator; the fused env kernels call it)
    integrate_row: Callable

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    def rhs(self, x: np.ndarray, u: np.ndarray, d: np.ndarray, p) -> np.ndarray:
        """dx/dt for a batch: x (N, n), u (N, m), d (N,) → (N, n)."""
        return self.batch_rhs(np.ascontiguousarray(x, dtype=np.float64),
                              np.ascontiguousarray(u, dtype=np.float64),
                              np.ascontiguousarray(d, dtype=np.float64), p)

    def integrate(self, x: np.ndarray, u: np.ndarray, d: np.ndarray, p, h: float,
                  n_sub: int = 1, fractions: np.ndarray | None = None) -> np.ndarray:
        """State after one period h [s].

        Args:
            x: (N, n) state. u: (N, m) input held over the period, or (N, S, m) segments.
            d: (N,) load. p: kernel. h: period [s]. n_sub: RK4 sub-steps per segment.
            fractions: (N, S) segment durations as shares of h (with 3-D ``u``).
        """
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 2:
            u = u[:, None, :]
            fractions = np.ones((u.shape[0], 1))
        return self.integrate_kernel(np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(u),
                                     np.ascontiguousarray(fractions, dtype=np.float64),
                                     np.ascontiguousarray(d, dtype=np.float64), p, float(h), int(n_sub))


def _plant(name: str, states: tuple[str, ...], m: int, rhs_row) -> Plant:
    batch, integ, integ_row = _make_batch(rhs_row)
    return Plant(name, states, m, rhs_row, batch, integ, integ_row)


PMSM_STATES = ("i_alpha", "i_beta", "omega", "theta")
IM_STATES = ("i_alpha", "i_beta", "psi_alpha", "psi_beta", "omega", "theta")
TWO_MASS_STATES = ("i_alpha", "i_beta", "omega_m", "theta_m", "T_s", "omega_l")

PLANTS: dict[str, Plant] = {
    "pmsm": _plant("pmsm", PMSM_STATES, 2, pmsm_rhs_row),
    "pmsm_held": _plant("pmsm_held", PMSM_STATES, 2, pmsm_held_rhs_row),
    "im": _plant("im", IM_STATES, 2, im_rhs_row),
    "im_held": _plant("im_held", IM_STATES, 2, im_held_rhs_row),
    "two_mass": _plant("two_mass", TWO_MASS_STATES, 2, two_mass_rhs_row),
    "di": _plant("di", ("x0", "x1"), 1, di_rhs_row),
    "ti": _plant("ti", ("x0", "x1", "x2"), 1, ti_rhs_row),
    "abstract_two_mass": _plant("abstract_two_mass", ("x0", "x1", "x2", "x3"), 1,
                                abstract_two_mass_rhs_row),
}


# ----------------------------------------------------------------------------- derived signals
def pmsm_dq_currents(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """i_d, i_q [A] of PMSM/two-mass states (N, ≥4): T(θ)ᵀ i⃗."""
    return PY.to_dq(np.cos(x[:, 3]), np.sin(x[:, 3]), x[:, 0], x[:, 1])


def pmsm_torque(x: np.ndarray, m) -> np.ndarray:
    """T_e (2.30) [N m] of PMSM/two-mass states; ``m`` has p, psi_m, L_d, L_q."""
    i_d, i_q = pmsm_dq_currents(x)
    return PY.pmsm_torque(m.p, m.psi_m, m.L_d, m.L_q, i_d, i_q)


def im_torque(x: np.ndarray, m) -> np.ndarray:
    """T_e (2.57) [N m] of IM states: (3/2) p k_r (ψ⃗_r × i⃗_s)."""
    return PY.im_torque(m.p, m.L_m / m.L_r, x[:, 2], x[:, 3], x[:, 0], x[:, 1])
