"""SQTOC for the double integrator (§5.2), compiled: one decision of (5.19)–(5.27).

The DI with load and reference (5.11)–(5.12): ``ẋ_0 = u/τ_0``, ``ẋ_1 = (x_0 − d)/τ_1``,
errors ``e_0 = x_0 − d``, ``e_1 = x_1 − x_1*``; |u| ≤ û, |x_0| ≤ x̂_0. In error
coordinates it is the unloaded DI, whose switching curve is ``e_1 = −sgn(e_0) τ e_0²``
with ``τ = τ_0/(2τ_1û)`` (5.8).

SQTOC, each sample (thesis-notes §5.2):

1. ``c = e_1 + (h/(2τ_1)) e_0``; the ray (5.19) of reachable predictions meets the
   switching curve at ``e_0*`` (5.20).
2. ``e_0** = clip(e_0*, e_0 ∓ (h/τ_0)û)`` (5.21).
3. Inside the region (5.26)–(5.27), ``|e_0| ≤ (h/τ_0)û`` and ``|e_1| ≤ (h²/(τ_0τ_1))û``,
   the linear law (5.22)–(5.24) takes over: ``e_0** = −k (2τ_1/h) e_1`` with k = 0.24498
   (ζ = 1/√2 for (5.25)).
4. ``x_0,ref = e_0** + d``, clipped to ±x̂_0 (the torque/current limit, thesis-notes §5.2
   [NOTE]); ``u* = (τ_0/h)(x_0,ref − x_0)``, clipped to ±û.

For the drives ``x_0,ref`` is the torque (or i_d) reference of the inner CS-MPC. Shared by
``baselines.sqtoc`` and the IM flux loop of ``command="torque"`` (:mod:`qtoc_envs.control.inner`).
"""
from __future__ import annotations

import math

from numba import njit

#: The linear-law gain of (5.24): poles |z| = √k, ζ = 0.70710 (thesis-notes §5.2).
K_LINEAR = 0.24498


@njit(cache=True)
def switching_curve_intersection(e0: float, e1: float, tau0: float, tau1: float, h: float,
                                 u_max: float) -> float:
    """e_0* of (5.20): where the ray (5.19) from (e_0, e_1) meets the switching curve (5.8)."""
    c = e1 + h / (2.0 * tau1) * e0
    a = h * u_max / (2.0 * tau0)
    g = 8.0 * tau0 * tau1 / (h * h * u_max)
    if c >= 0.0:
        return a * (1.0 - math.sqrt(1.0 + g * c))
    return a * (-1.0 + math.sqrt(1.0 - g * c))


@njit(cache=True)
def sqtoc_step(x0: float, x1: float, x1_ref: float, d: float, tau0: float, tau1: float, u_max: float,
               x0_max: float, h: float, k: float) -> tuple[float, float, bool]:
    """One SQTOC decision (5.19)–(5.27) for the DI with load d and reference x_1*.

    Args:
        x0, x1: the state (e.g. T_e [N m], ω_r [rad/s el.]). x1_ref: x_1*. d: the load
            (x_0 at steady state). tau0, tau1: the DI constants. u_max: û. x0_max: x̂_0.
        h: period [s]. k: the linear-law gain (5.24), :data:`K_LINEAR`.

    Returns:
        (x_0,ref, u, linear): the x_0 to reach at n + 1, the DI input, whether the linear
        law (5.24) was active.
    """
    e0 = x0 - d
    e1 = x1 - x1_ref
    step = h / tau0 * u_max
    linear = abs(e0) <= step and abs(e1) <= h * h / (tau0 * tau1) * u_max
    if linear:
        e0_ref = -k * 2.0 * tau1 / h * e1
    else:
        e0_ref = switching_curve_intersection(e0, e1, tau0, tau1, h, u_max)
    e0_ref = min(max(e0_ref, e0 - step), e0 + step)
    x0_ref = min(max(e0_ref + d, -x0_max), x0_max)
    u = min(max(tau0 / h * (x0_ref - x0), -u_max), u_max)
    return x0_ref, u, linear
