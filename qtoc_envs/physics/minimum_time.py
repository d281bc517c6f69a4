"""The double integrator's continuous-time minimum time, one definition for every caller.

The constrained DI (5.11) in error coordinates e_0 = x_0 − d, e_1 = x_1 − x_1*:
ė_0 = u/τ_0, ė_1 = e_0/τ_1, |u| ≤ û, e_0 ∈ [lo, hi] (lo = −x̂_0 − d < 0 < hi = x̂_0 − d).
With k = û/τ_0 and K = kτ_1, an arc at u = ±û from e_0 = v_1 to v_2 moves e_1 by
±(v_2² − v_1²)/(2K) and takes |v_2 − v_1|/k; a coast at e_0 = V for T moves it by VT/τ_1.
The optimum from (p, q) to (a, c) is "+û then −û" with the peak
v_m = √(K(c − q) + (p² + a²)/2) ≥ max(p, a), time (2v_m − p − a)/k, or its mirror
"−û then +û" with v_m = −√(K(q − c) + (p² + a²)/2) ≤ min(p, a); where the peak lies beyond
hi (lo) the middle becomes a coast on the limit for τ_1(c − q − (2hi² − p² − a²)/(2K))/hi
(and mirrored). The shortest valid candidate wins (Pontryagin: bang–bang with at most one
switch, or bang–coast–bang on the state constraint). To rest at the target, (a, c) = (0, 0),
the switching arc is the curve (5.8), e_1 = −sgn(e_0) τ e_0², τ = τ_0/(2τ_1û).

* :func:`di_time`: from (p, q) to any (a, c), compiled; ``inf`` for a target outside the
  limits or where no candidate is valid; :func:`di_times` the same over arrays of targets.
* :func:`di_minimum_time`: to rest at x = (d, x_1*) from a DI state, the edge cases explicit
  (a start outside ±x̂_0 or a load at the limit is a ``ValueError``, not ``inf``).

Callers: the benchmark's bounds (``benchmarks.bounds``), the STPM's initial guesses
(``baselines.stpm``), the time-to-go shaping (``agents.shaping``) and the controller tests.
Times in seconds; e_0 in the units of x_0, e_1 in those of x_1.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def di_time(p: float, q: float, a: float, c: float, k: float, tau1: float, lo: float, hi: float) -> float:
    """Minimum time [s] of the constrained DI from (e_0, e_1) = (p, q) to (a, c).

    ``k = û/τ_0`` is the slope of e_0, ``tau1`` the integrator constant τ_1, ``[lo, hi]`` the
    e_0 limits (lo < 0 < hi). Returns ``inf`` for a target outside the limits and where no
    candidate is valid; a candidate may overrun a limit or go back by 1e-12·max(1, |lo|, |hi|).
    A start outside the limits is not refused here (the first arc then leads back into them):
    :func:`di_minimum_time` refuses it, the bounds give no bound for it.
    """
    K = k * tau1
    eps = 1e-12 * max(1.0, abs(hi), abs(lo))
    if a > hi + eps or a < lo - eps:
        return math.inf
    best = math.inf
    for sign in (1.0, -1.0):
        # sign = +1: "+û then −û" (peak above); sign = −1: its mirror
        s2 = sign * K * (c - q) + 0.5 * (p * p + a * a)
        if s2 < -eps:
            continue
        root = math.sqrt(max(s2, 0.0))
        limit = hi if sign > 0 else lo
        ext = max(p, a) if sign > 0 else min(p, a)
        for r in (root, -root):
            peak = sign * r                       # the extreme e_0 of the move
            if sign * (peak - ext) < -eps:
                continue
            if sign * (peak - limit) <= eps:
                t = sign * (2 * peak - p - a) / k
            else:
                dist = (c - q) - sign * (2 * limit * limit - p * p - a * a) / (2 * K)
                coast = tau1 * dist / limit
                if not coast >= -eps:
                    continue
                t = sign * (2 * limit - p - a) / k + coast
            if t < best:
                best = t
    return best if best >= 0.0 else 0.0


@njit(cache=True)
def di_times(p: float, q: float, a: np.ndarray, c: np.ndarray, k: float, tau1: float, lo: float,
             hi: float) -> np.ndarray:
    """:func:`di_time` from (p, q) to each target (a[i], c[i]); ``a``, ``c`` 1-D of one length."""
    if a.shape[0] != c.shape[0]:
        raise ValueError("a, c: expected target arrays of one length")
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = di_time(p, q, a[i], c[i], k, tau1, lo, hi)
    return out


def di_minimum_time(params, x0: tuple[float, float], target: tuple[float, float] | float,
                    d: float = 0.0) -> float:
    """Continuous-time minimum time [s] of the DI from ``x0`` to rest at ``target``.

    The DI of (5.11) with |u| ≤ û and |x_0| ≤ x̂_0 (``params``: ``DIParams``-like with
    tau0, tau1, u_max, x0_max). The target is x = (d, x_1*) (rest at x_1* under load d);
    ``target`` is x_1* or (x_0*, x_1*) with x_0* = d. :func:`di_time` to (e_0, e_1) = (0, 0).

    Raises:
        ValueError: if x_0 starts outside ±x̂_0 (beyond a relative 1e-12), |d| ≥ x̂_0 (no rest
            inside the limits), or a target x_0* differs from d.
    """
    if isinstance(target, (tuple, list)):
        if abs(target[0] - d) > 1e-12 * max(1.0, abs(d)):
            raise ValueError(f"target: x_0* = {target[0]!r} must equal the load d = {d!r} (rest)")
        x1_ref = float(target[1])
    else:
        x1_ref = float(target)
    if abs(x0[0]) > params.x0_max * (1 + 1e-12):
        raise ValueError(f"x0: x_0 = {x0[0]!r} is outside the limit ±{params.x0_max!r}")
    if abs(d) >= params.x0_max:
        raise ValueError(f"d: |d| = {abs(d)!r} must be below x0_max = {params.x0_max!r}")
    lo, hi = -params.x0_max - d, params.x0_max - d
    return di_time(float(x0[0]) - d, float(x0[1]) - x1_ref, 0.0, 0.0, params.u_max / params.tau0, params.tau1, lo, hi)
