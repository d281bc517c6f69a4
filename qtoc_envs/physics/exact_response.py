"""Exact responses of the abstract systems to a constant input, one definition for every caller.

* :func:`chain_response`: the DI/TI integrator chain (5.3)/(5.5) corrected (thesis-notes
  erratum 10) and (9.14) corrected (erratum 23), with the load d:
  e_0 = x_0 − d, x_0(t) = x_0 + ut/τ_0, x_1(t) = x_1 + e_0t/τ_1 + ut²/(2τ_0τ_1),
  x_2(t) = x_2 + x_1t/τ_2 + e_0t²/(2τ_1τ_2) + ut³/(6τ_0τ_1τ_2). Plain Python on floats (the TI
  SQTOC's hot path) or NumPy arrays of t (the STPM); no compiled caller.
* :func:`two_mass_response`: the abstract two-mass system (10.11) under a constant u and load
  d over a time t, (10.16)–(10.20): x_1 = A cos ω_ct + B sin ω_ct − k_d d/ω_c,
  x_2 = A sin ω_ct − B cos ω_ct + k_u u/ω_c with A = k_d d/ω_c + x_1(0), B = k_u u/ω_c − x_2(0);
  x_0 = x_0(0) + ut/τ_0, and x_3 the integral of x_2/τ_3 (so the result does not lean on the
  invariant x_1 = k_1(x_0 − σx_3)). Over one sampling period it is the exact zero-order-hold step.

The caller passes c = cos ω_ct and s = sin ω_ct, so that each keeps its own trigonometry (``math``
on floats in the SQTOC's hot path, NumPy over arrays of t in the STPM); the rest is the same
operations in the same order, compiled (numba) or as plain Python through :data:`PY` (which also
takes NumPy arrays). x = [T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s] (N m, —, rad/s el., N m) for the
drive's abstract model (10.12)–(10.13); t in seconds.
"""
from __future__ import annotations

from types import SimpleNamespace

from numba import njit


@njit(cache=True)
def two_mass_response(x0: float, x1: float, x2: float, x3: float, u: float, t: float, c: float, s: float,
                      d: float, tau0: float, tau3: float, omega_c: float, k_u: float, k_d: float):
    """(x_0, x_1, x_2, x_3) at t of (10.11) from (x0, x1, x2, x3) under constant u and d, with
    c = cos ω_ct, s = sin ω_ct: (10.16)–(10.20) (module docstring)."""
    w = omega_c
    a = k_d * d / w + x1
    b = k_u * u / w - x2
    return (x0 + u * t / tau0, a * c + b * s - k_d * d / w, a * s - b * c + k_u * u / w,
            x3 + (a * (1 - c) / w - b * s / w + k_u * u * t / w) / tau3)


def chain_response(x0, x1, x2, u, t, d: float, tau0: float, tau1: float, tau2: float | None):
    """(x_0, x_1, x_2) at t of the TI chain from (x0, x1, x2) under constant u and load d, or
    (x_0, x_1) of the DI when ``x2`` and ``tau2`` are None (module docstring); t a float or a
    NumPy array [s]."""
    e0 = x0 - d
    out = (x0 + u * t / tau0,
           x1 + e0 * t / tau1 + u * t * t / (2 * tau0 * tau1))
    if x2 is None:
        return out
    return out + (x2 + x1 * t / tau2 + e0 * t * t / (2 * tau1 * tau2) + u * t ** 3 / (6 * tau0 * tau1 * tau2),)


#: The same function as plain Python (its ``py_func``): floats or NumPy arrays of t, c, s.
PY = SimpleNamespace(chain_response=chain_response, two_mass_response=two_mass_response.py_func)
