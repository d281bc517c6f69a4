"""Field-oriented control pieces (§3.1): a discrete PI with anti-windup, pole-placement
tuning, the PMSM's MTPA references (4.2)–(4.3) and its dq current loops with decoupling.

The PI pieces are plant-agnostic (the IM controllers reuse them). The PMSM current loop:

* references from a current magnitude i_n by MTPA (4.2)–(4.3) (``PMSMParams.mtpa_currents``);
  for a torque reference, i_n is the magnitude whose MTPA torque (2.30) is T_e*
  (:class:`MTPATable`);
* PI on i_d and i_q, tuned by pole–zero cancellation of ``(1/r_s)/(L s/r_s + 1)`` (3.1)–(3.2)
  to a first-order loop of bandwidth ω_c: ``K_p = L ω_c``, ``K_i = r_s ω_c``;
* decoupling feed-forward ``v_d += −ω L_q i_q``, ``v_q += ω(L_d i_d + ψ_m)`` (§3.1, the
  signs of the corrected (2.28));
* the dq voltage limited to |v| ≤ û (circle of the SVM schemes, (6.5)), the PIs' integrators
  clamped while the limit is active (anti-windup). With the pole–zero cancelling tuning
  the integrator, held during a voltage-limited step, then builds the resistive drop with
  the plant time constant L/r_s (≈ 5 ms): the last percent of a large step comes slowly,
  as in any such FOC.

Angles and speeds are electrical (rad, rad/s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class PI:
    """Discrete PI ``u = ff + K_p e + I`` with conditional-integration anti-windup.

    The integrator advances by ``K_i h e`` except while the output is limited and the
    error would drive it further into the limit (clamping), so it never winds up.

    Args:
        kp: proportional gain. ki: integral gain [1/s × kp's units]. h: period [s].
        limit: symmetric output bound used by :meth:`step` (inf: none).
    """

    def __init__(self, kp: float, ki: float, h: float, limit: float = math.inf) -> None:
        for name, value in (("kp", kp), ("ki", ki), ("h", h)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name}: expected a non-negative finite number, got {value!r}")
        if not h > 0:
            raise ValueError(f"h: expected a positive period [s], got {h!r}")
        if not limit > 0:
            raise ValueError(f"limit: expected a positive bound, got {limit!r}")
        self.kp, self.ki, self.h, self.limit = float(kp), float(ki), float(h), float(limit)
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def output(self, error: float, ff: float = 0.0) -> float:
        """The unlimited output for ``error`` (does not advance the integrator)."""
        return ff + self.kp * error + self.integral

    def update(self, error: float, applied: float, ff: float = 0.0) -> None:
        """Advance the integrator, given the output actually applied (after any limit)."""
        excess = self.output(error, ff) - applied
        if excess == 0.0 or excess * error < 0.0:
            self.integral += self.ki * self.h * error

    def step(self, error: float, ff: float = 0.0) -> float:
        """Output clipped to ±limit, integrator advanced with anti-windup."""
        u = min(max(self.output(error, ff), -self.limit), self.limit)
        self.update(error, u, ff)
        return u


def pi_pole_placement(J: float, omega_n: float, zeta: float) -> tuple[float, float]:
    """PI gains for the plant ``G(s) = 1/(J s)`` with closed-loop poles ``s = ω_n(−ξ ± j√(1−ξ²))``.

    Characteristic polynomial ``J s² + K_p s + K_i``: ``K_p = 2ξω_n J``, ``K_i = ω_n² J``
    (the outer speed loop of Figs 4.8 and 6.5: ω_n = 2π·10 rad/s, ξ = 1/√2).
    """
    if not (J > 0 and omega_n > 0 and zeta > 0):
        raise ValueError(f"J, omega_n, zeta: expected positive values, got {J!r}, {omega_n!r}, {zeta!r}")
    return 2.0 * zeta * omega_n * J, omega_n * omega_n * J


@dataclass(frozen=True)
class SpeedPITuning:
    """The tuned constants of a PI speed loop over a torque controller (the PMSM's Fig 4.8, the
    IM's Fig 6.5; the thesis gives no values): the poles of 1/((J_m/p) s), :func:`pi_pole_placement`."""

    #: natural frequency [rad/s]: 2π·10, well below the inner torque loop's few-sample response.
    omega_n: float = 2 * math.pi * 10
    #: damping: 1/√2, the maximally flat (Butterworth) second-order closed loop.
    zeta: float = 1 / math.sqrt(2)


def pi_current_gains(L: float, r: float, bandwidth: float) -> tuple[float, float]:
    """Pole–zero cancelling PI for ``(1/r)/(L s/r + 1)``: ``K_p = L ω_c``, ``K_i = r ω_c``."""
    if not (L > 0 and r > 0 and bandwidth > 0):
        raise ValueError(f"L, r, bandwidth: expected positive values, got {L!r}, {r!r}, {bandwidth!r}")
    return L * bandwidth, r * bandwidth


def limit_vector(v_d: float, v_q: float, v_max: float) -> tuple[float, float]:
    """Scale (v_d, v_q) onto the circle |v| ≤ v_max along its direction."""
    mag = math.hypot(v_d, v_q)
    if mag > v_max:
        return v_d * v_max / mag, v_q * v_max / mag
    return v_d, v_q


class MTPATable:
    """T_e* → MTPA dq current references, inverting the torque (2.30) along (4.2)–(4.3).

    The MTPA torque is monotonic in i_n; the table interpolates i_n(T_e) over
    [0, i_max·overload] and beyond that extrapolates by the last slope.
    """

    def __init__(self, m, i_max: float, n: int = 2001) -> None:
        self.m = m
        i_n = np.linspace(0.0, 1.5 * i_max, n)
        torque = np.array([m.torque(*m.mtpa_currents(i)) for i in i_n])
        if np.any(np.diff(torque) <= 0):
            raise ValueError("m: the MTPA torque is not increasing in the current magnitude")
        self._i_n, self._torque = i_n, torque

    def currents(self, T_ref: float) -> tuple[float, float]:
        """(i_d*, i_q*) [A] for a torque reference [N m] (odd in T_ref: i_d* even, i_q* odd)."""
        i_n = float(np.interp(abs(T_ref), self._torque, self._i_n))
        return self.m.mtpa_currents(math.copysign(i_n, T_ref))


class PMSMCurrentLoops:
    """dq current PIs with decoupling feed-forward and a circular voltage limit (§3.1).

    Args:
        m: ``PMSMParams``. h: period [s]. v_max: |v| bound [V] (û_CS). bandwidth: loop
            bandwidth ω_c [rad/s].
    """

    def __init__(self, m, h: float, v_max: float, bandwidth: float) -> None:
        self.m, self.v_max = m, float(v_max)
        self.pi_d = PI(*pi_current_gains(m.L_d, m.r_s, bandwidth), h)
        self.pi_q = PI(*pi_current_gains(m.L_q, m.r_s, bandwidth), h)

    def reset(self) -> None:
        self.pi_d.reset()
        self.pi_q.reset()

    def voltage(self, i_d: float, i_q: float, i_d_ref: float, i_q_ref: float, omega: float) -> tuple[float, float]:
        """(v_d, v_q) [V] for measured and reference dq currents [A] at speed ω [rad/s el.]."""
        m = self.m
        e_d, e_q = i_d_ref - i_d, i_q_ref - i_q
        ff_d = -omega * m.L_q * i_q
        ff_q = omega * (m.L_d * i_d + m.psi_m)
        v_d, v_q = limit_vector(self.pi_d.output(e_d, ff_d), self.pi_q.output(e_q, ff_q), self.v_max)
        self.pi_d.update(e_d, v_d, ff_d)
        self.pi_q.update(e_q, v_q, ff_q)
        return v_d, v_q
