"""Formulas the plants, the predictive models, the observers, the bounds and the renderer share.

One definition each, compiled (numba) so that the fused step kernel and the controllers' row
functions inline them; Python code (floats, NumPy arrays, CasADi symbols) calls the same
definitions as plain Python through :data:`PY` (the same operations in the same order, so every
caller gets bit-identical results):

* :func:`to_dq`, :func:`to_alphabeta`: the rotation between the stationary αβ frame and a
  frame at angle θ (the rotor frame for a PMSM, the flux frame for an IM), given cos θ, sin θ:
  x_dq = T(θ)ᵀ x_αβ and x_αβ = T(θ) x_dq (2.24).
* :func:`pmsm_torque`: the PMSM torque (2.30) from dq currents.
* :func:`im_torque`: the IM torque (2.57), (3/2) p k_r (ψ⃗_r × i⃗_s), from αβ rotor flux and
  stator currents.
* :func:`pmsm_torque_constant`, :func:`im_torque_constant`: torque per ampere of i_q.

The fused step kernel's cache is rebuilt when this file changes (``kernels._DEPENDENCIES``); other
compiled functions that inline these are cached per their own file by numba, so after editing a
formula here clear the ``__pycache__`` folders (``make clean`` or ``find . -name '*.nbi' -delete``).

Angles are electrical [rad]; currents [A], flux linkages [Wb], inductances [H], torque [N m].
"""
from __future__ import annotations

from types import SimpleNamespace

from numba import njit


@njit(cache=True, inline="always")
def to_dq(c, s, x_alpha, x_beta):
    """(x_d, x_q) = T(θ)ᵀ (x_α, x_β) with c = cos θ, s = sin θ."""
    return c * x_alpha + s * x_beta, -s * x_alpha + c * x_beta


@njit(cache=True, inline="always")
def to_alphabeta(c, s, x_d, x_q):
    """(x_α, x_β) = T(θ) (x_d, x_q) with c = cos θ, s = sin θ."""
    return c * x_d - s * x_q, s * x_d + c * x_q


@njit(cache=True, inline="always")
def pmsm_torque(p, psi_m, L_d, L_q, i_d, i_q):
    """T_e = (3/2) p (ψ_m i_q + (L_d − L_q) i_d i_q) (2.30) [N m]."""
    return 1.5 * p * (psi_m * i_q + (L_d - L_q) * i_d * i_q)


@njit(cache=True, inline="always")
def im_torque(p, k_r, psi_alpha, psi_beta, i_alpha, i_beta):
    """T_e = (3/2) p k_r (ψ_rα i_β − ψ_rβ i_α) (2.57) [N m], k_r = L_m/L_r."""
    return 1.5 * p * k_r * (psi_alpha * i_beta - psi_beta * i_alpha)


@njit(cache=True, inline="always")
def pmsm_torque_constant(p, psi_m, L_d, L_q, i_d):
    """∂T_e/∂i_q at i_d: (3/2) p (ψ_m + (L_d − L_q) i_d) (2.30) [N m/A]."""
    return 1.5 * p * (psi_m + (L_d - L_q) * i_d)


@njit(cache=True, inline="always")
def im_torque_constant(p, k_r, psi_d):
    """T_e per A of i_q in the rotor-flux frame: (3/2) p k_r ψ_d (2.55) [N m/A]."""
    return 1.5 * p * k_r * psi_d


#: The same functions as plain Python (their ``py_func``), for callers outside compiled code:
#: Python floats (no dispatch cost), NumPy arrays and symbolic arguments (CasADi, the collocation
#: bounds), e.g. ``PY.pmsm_torque(m.p, m.psi_m, m.L_d, m.L_q, i_d, i_q)``.
PY = SimpleNamespace(to_dq=to_dq.py_func, to_alphabeta=to_alphabeta.py_func, pmsm_torque=pmsm_torque.py_func,
                     im_torque=im_torque.py_func, pmsm_torque_constant=pmsm_torque_constant.py_func,
                     im_torque_constant=im_torque_constant.py_func)
