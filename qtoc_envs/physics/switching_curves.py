"""Switching curves of the abstract systems, one definition for every caller.

* :func:`di_tau`: τ = τ_0/(2τ_1û), the constant of the DI switching curve (5.8)
  x_1 − x_1* = −sgn(e_0) τ e_0² (also the stopping parabola of the bounds and the FS costs).
* :func:`gamma12`: Γ_12 of the triple integrator (9.15) as corrected in thesis-notes erratum 24,
  x_2 on the curve as a function of x_1 in error coordinates, with the x_0 limits
  x_0⁺ = hi = x̂_0 − d and x_0⁻ = lo = −x̂_0 − d. Between x_1⁺ = −τ(x_0⁺)² and
  x_1⁻ = τ(x_0⁻)² (τ = τ_0/(2τ_1û), the DI switching curve (5.8)) it is the unconstrained
  arc −κ e_1 √|e_1| with κ = √(2τ_1τ_0/û)/(3τ_2); beyond, the arc that holds x_0 on its limit.

Compiled (numba); Python callers (the TI and position SQTOC, the renderer) use the same
definition as plain Python through :data:`PY`, so they get the same operations in the same order.
Units follow the TI's states (for the PMSM position task (9.5): x_0 = T_e [N m], x_1 = ω_r
[rad/s el.], x_2 = θ_r [rad el.]).
"""
from __future__ import annotations

import math
from types import SimpleNamespace

from numba import njit


@njit(cache=True)
def di_tau(tau0: float, tau1: float, u_max: float) -> float:
    """τ = τ_0/(2τ_1û) of the DI switching curve (5.8) [units of x_1 per (unit of x_0)²]."""
    return tau0 / (2.0 * tau1 * u_max)


@njit(cache=True)
def gamma12(e1: float, tau0: float, tau1: float, tau2: float, u_max: float, lo: float, hi: float) -> float:
    """Γ_12(e_1) (9.15, erratum 24): the e_2 on the curve at e_1, for x_0 limits lo < 0 < hi.

    The arcs beyond the bend points have curvature 1/hi and 1/lo: callers with a limit at
    zero margin (a load at ±x̂_0) pass a small nonzero margin instead.
    """
    tau = di_tau(tau0, tau1, u_max)
    kappa = math.sqrt(2 * tau1 * tau0 / u_max) / (3 * tau2)
    c3 = tau * tau0 / (3 * tau2 * u_max)
    x1p, x1m = -tau * hi * hi, tau * lo * lo
    if e1 < x1p:
        k2, k1, x2p = tau1 / (2 * tau2 * hi), tau1 * tau * hi / tau2, c3 * hi ** 3
        return k2 * (e1 - x1p) ** 2 - k1 * (e1 - x1p) + x2p
    if e1 > x1m:
        k2, k1, x2m = tau1 / (2 * tau2 * lo), -tau1 * tau * lo / tau2, c3 * lo ** 3
        return k2 * (e1 - x1m) ** 2 - k1 * (e1 - x1m) + x2m
    return -kappa * e1 * math.sqrt(abs(e1))


#: The same function as plain Python (its ``py_func``) for callers outside compiled code.
PY = SimpleNamespace(di_tau=di_tau.py_func, gamma12=gamma12.py_func)
