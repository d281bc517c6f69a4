"""SQTOC for the double integrator (§5.2) and the simple-integrator rule (4.11).

One SQTOC decision (5.19)–(5.27) is the compiled :func:`qtoc_envs.control.sqtoc.sqtoc_step`
(its docstring states the law; the env's ``command="torque"`` IM flux loop uses it too);
:func:`sqtoc_di` returns it as :class:`SQTOCOut`. :func:`di_minimum_time` is the DI's
continuous-time minimum time, the benchmark's bound. For the drives ``x_0,ref`` is the torque
(or i_d) reference of the inner CS-MPC.
"""
from __future__ import annotations

import math
from typing import NamedTuple

# the compiled decision (5.19)–(5.27) lives with the env's inner loop (qtoc_envs.control.sqtoc)
from qtoc_envs.control.sqtoc import K_LINEAR, sqtoc_step, switching_curve_intersection  # noqa: F401


def simple_integrator_rule(x: float, tau: float, h: float, u_max: float) -> float:
    """The deadbeat-limited minimum-time rule (4.11) for ``x[n+1] = x[n] + (h/τ)u``.

    ``π(x) = −(τ/h)x`` if ``|x| ≤ (h/τ)û`` else ``−sgn(x)û`` (the printed condition's u is
    û, thesis-notes erratum 9).
    """
    if not (tau > 0 and h > 0 and u_max > 0):
        raise ValueError(f"tau, h, u_max: expected positive values, got {tau!r}, {h!r}, {u_max!r}")
    if abs(x) <= h / tau * u_max:
        return -tau / h * x
    return -math.copysign(u_max, x)


class SQTOCOut(NamedTuple):
    """x0_ref: the x_0 to reach at n + 1 (torque/current reference for drives). u: the DI input.
    linear: whether the linear law (5.24) was active."""

    x0_ref: float
    u: float
    linear: bool


def sqtoc_di(x0: float, x1: float, x1_ref: float, d: float, tau0: float, tau1: float, u_max: float,
             x0_max: float, h: float, k: float = K_LINEAR) -> SQTOCOut:
    """One SQTOC decision (5.19)–(5.27) for the DI with load d and reference x_1*.

    Args:
        x0, x1: the state (e.g. T_e [N m], ω_r [rad/s el.]). x1_ref: x_1*. d: the load
            (x_0 at steady state). tau0, tau1: the DI constants. u_max: û. x0_max: x̂_0.
        h: period [s]. k: the linear-law gain (5.24).

    Returns:
        :class:`SQTOCOut`.
    """
    return SQTOCOut(*sqtoc_step(float(x0), float(x1), float(x1_ref), float(d), float(tau0), float(tau1),
                                float(u_max), float(x0_max), float(h), float(k)))


def di_minimum_time(params, x0: tuple[float, float], target: tuple[float, float] | float,
                    d: float = 0.0) -> float:
    """Continuous-time minimum time [s] of the DI from ``x0`` to rest at ``target``.

    The DI of (5.11) with |u| ≤ û and |x_0| ≤ x̂_0 (``params``: ``DIParams``-like with
    tau0, tau1, u_max, x0_max). The target is x = (d, x_1*) (rest at x_1* under load d);
    ``target`` is x_1* or (x_0*, x_1*) with x_0* = d. Bang–bang with a possible arc on the
    x_0 limit: ramp at ±û to the switching curve (5.8) (or to the limit, hold, then reach
    it), then ramp back to e_0 = 0 along the curve.

    Raises:
        ValueError: if x_0 starts outside ±x̂_0, or a target x_0* differs from d.
    """
    if isinstance(target, (tuple, list)):
        if abs(target[0] - d) > 1e-12 * max(1.0, abs(d)):
            raise ValueError(f"target: x_0* = {target[0]!r} must equal the load d = {d!r} (rest)")
        x1_ref = float(target[1])
    else:
        x1_ref = float(target)
    tau0, tau1, u_max, x0_max = params.tau0, params.tau1, params.u_max, params.x0_max
    if abs(x0[0]) > x0_max * (1 + 1e-12):
        raise ValueError(f"x0: x_0 = {x0[0]!r} is outside the limit ±{x0_max!r}")
    if abs(d) >= x0_max:
        raise ValueError(f"d: |d| = {abs(d)!r} must be below x0_max = {x0_max!r}")
    tau = tau0 / (2.0 * tau1 * u_max)
    e0, e1 = x0[0] - d, x0[1] - x1_ref
    curve = -math.copysign(tau * e0 * e0, e0) if e0 != 0.0 else 0.0
    if e0 == 0.0 and e1 == 0.0:
        return 0.0
    if e1 > curve or (e1 == curve and e0 > 0.0):
        # first u = −û: mirror into the u = +û case; the limit becomes x̂_0 + d
        e0, e1, e_max = -e0, -e1, x0_max + d
    else:
        e_max = x0_max - d
    # u = +û from (e0, e1): e_1 − e1 = τ(e_0² − e0²); meets −τ e_s² at e_s² = (τ e0² − e1)/(2τ)
    e_s = math.sqrt(max((tau * e0 * e0 - e1) / (2.0 * tau), 0.0))
    if e_s <= e_max:
        return tau0 / u_max * ((e_s - e0) + e_s)
    e1_at_limit = e1 + tau * (e_max * e_max - e0 * e0)
    hold = tau1 * (-tau * e_max * e_max - e1_at_limit) / e_max
    return tau0 / u_max * ((e_max - e0) + e_max) + hold
