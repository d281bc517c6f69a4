"""SQTOC for the double integrator (§5.2) and the simple-integrator rule (4.11).

One SQTOC decision (5.19)–(5.27) is the compiled :func:`qtoc_envs.control.sqtoc.sqtoc_step`
(its docstring states the law; the env's ``command="torque"`` IM flux loop uses it too);
:func:`sqtoc_di` returns it as :class:`SQTOCOut`. The DI's continuous-time minimum time, the
benchmark's bound, is :func:`qtoc_envs.physics.minimum_time.di_minimum_time`. For the drives
``x_0,ref`` is the torque (or i_d) reference of the inner CS-MPC.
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
