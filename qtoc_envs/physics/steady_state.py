"""Steady states: the drives' stator voltage at an operating point, the abstract two-mass state.

At constant dq currents (d/dt = 0 in the rotor or flux frame) the stator voltage is a
straight line in the frame's electrical speed ω_k [rad/s]:

    v_d = a_0 + a_1 ω_k,    v_q = b_0 + b_1 ω_k,    |v⃗| = √(v_d² + v_q²)  [V]

* PMSM, (2.28) with di̊/dt = 0 and the MTPA currents (2.35) of the torque T (2.30):
  ``v_d = r_s i_d − ω L_q i_q``, ``v_q = r_s i_q + ω (L_d i_d + ψ_m)``, ω_k = ω_r.
* Induction motor, flux frame (8.4) with ψ_d constant, i_d = ψ_d/L_m (2.53), i_q from
  T = (3pk_r/2) ψ_d i_q (2.55) and the slip of (2.54), ω_k = ω_r + L_m i_q/(τ_r ψ_d):
  ``v_d = r_s i_d − σL_s ω_k i_q``, ``v_q = r_s i_q + ω_k L_s i_d``.

A reference needs ``|v⃗| ≤ û`` to be held; :func:`top_speed` solves the quadratic
|v⃗(ω_k)|² = û² for the highest speed û reaches at that torque (and flux).
The abstract two-mass system (10.11) at rest in its controlled output x_3 = x_3* under the
load d is :func:`two_mass_steady_state`, (10.14): x^ss = [σx_3* − (σ−1)d, −k_d d/ω_c, 0, x_3*]
(the whole drive accelerating uniformly, x_2 = ω_m − ω_l = 0); compiled, and as plain Python in
:data:`PY` for the SQTOC, the STPM, the task's start states and the bounds.

Speeds electrical (rad/s), SI units.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

from numba import njit

from . import formulas
from .params import IMParams, PMSMParams


@dataclass(frozen=True)
class VoltageLine:
    """``v⃗(ω_k) = (a0 + a1 ω_k, b0 + b1 ω_k)`` [V] and ``ω_r = ω_k − slip`` [rad/s el.]."""

    a0: float
    a1: float
    b0: float
    b1: float
    slip: float = 0.0

    def voltage(self, omega: float) -> float:
        """|v⃗| [V] at the rotor speed ω [rad/s el.]."""
        w = omega + self.slip
        return math.hypot(self.a0 + self.a1 * w, self.b0 + self.b1 * w)


def pmsm_mtpa_for_torque(m: PMSMParams, torque: float) -> tuple[float, float]:
    """MTPA dq currents [A] (4.2)–(4.3) that give ``torque`` [N m] by (2.30) (bisection on
    the current magnitude; the MTPA torque rises with it)."""
    t = abs(float(torque))
    if t == 0.0:
        return 0.0, 0.0
    hi = max(m.i_max, 1.0)
    while m.torque(*m.mtpa_currents(hi)) < t:
        hi *= 2.0
    lo = 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if m.torque(*m.mtpa_currents(mid)) < t:
            lo = mid
        else:
            hi = mid
    i_d, i_q = m.mtpa_currents(hi)
    return i_d, math.copysign(i_q, torque)


def pmsm_line(m: PMSMParams, torque: float) -> VoltageLine:
    """The PMSM's steady-state voltage line at ``torque`` [N m] (module docstring)."""
    i_d, i_q = pmsm_mtpa_for_torque(m, torque)
    return VoltageLine(m.r_s * i_d, -m.L_q * i_q, m.r_s * i_q, m.L_d * i_d + m.psi_m)


def im_line(m: IMParams, psi: float, torque: float) -> VoltageLine:
    """The induction motor's steady-state voltage line at rotor flux ``psi`` [Wb] and
    ``torque`` [N m] (module docstring)."""
    if not psi > 0:
        raise ValueError(f"psi: expected a positive rotor flux [Wb], got {psi!r}")
    i_d = psi / m.L_m
    i_q = torque / formulas.PY.im_torque_constant(m.p, m.k_r, psi)
    slip = m.L_m * i_q / (m.tau_r * psi)
    return VoltageLine(m.r_s * i_d, -m.sigma * m.L_s * i_q, m.r_s * i_q, m.L_s * i_d, slip)


def top_speed(line: VoltageLine, u_max: float) -> float:
    """Highest rotor speed ω ≥ 0 [rad/s el.] at which ``|v⃗| ≤ u_max`` [V] holds on ``line``;
    −inf when no speed ≥ 0 is reachable with it (the resistive drop alone exceeds û)."""
    a = line.a1 ** 2 + line.b1 ** 2
    b = 2.0 * (line.a0 * line.a1 + line.b0 * line.b1)
    c = line.a0 ** 2 + line.b0 ** 2 - u_max ** 2
    disc = b * b - 4.0 * a * c
    if a == 0.0 or disc < 0.0:
        return -math.inf
    w = (-b + math.sqrt(disc)) / (2.0 * a) - line.slip
    return w if w >= 0.0 else -math.inf


@njit(cache=True)
def two_mass_steady_state(sigma: float, k_d: float, omega_c: float, x3: float, d: float):
    """(x_0, x_1, x_2, x_3) of (10.14) at the reference x_3 and load d (module docstring):
    σ = ``sigma``, k_d, ω_c of (10.11)–(10.13)."""
    return sigma * x3 - (sigma - 1) * d, -k_d * d / omega_c, 0.0, x3


#: The compiled formulas as plain Python (their ``py_func``) for callers outside compiled code.
PY = SimpleNamespace(two_mass_steady_state=two_mass_steady_state.py_func)
