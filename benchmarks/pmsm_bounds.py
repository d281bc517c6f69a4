"""PMSMTorque full-model bounds: the drive's own dq model at its held speed, the voltage
hexagon and the current circle, at the env's sampling period.

Model. With ω held, the rotor-frame currents obey (2.28) corrected,
L_d di_d/dt = v_d − r_s i_d + ω L_q i_q, L_q di_q/dt = v_q − r_s i_q − ω(L_d i_d + ψ_m), linear
in (i_d, i_q). The inverter holds v_αβ over a period while θ = θ_0 + ωt turns, so in the rotor
frame v_dq(τ) = R(−θ_k − ωτ) v_αβ,k; the augmented system [i_dq, w, 1] with ẇ = −ωJw is linear,
and its matrix exponential gives the exact step i_{k+1} = Φ i_k + Γ R(−θ_k) v_k + g. The
inputs v_k lie in the hexagon with corners at 2v_dc/3 (the convex hull of the eight switching
states, and the set the continuous action is projected into), |n_j·v| ≤ v_dc/√3 for the edge
normals n_j at 30°, 90°, 150°; the currents in the circle |i| ≤ i_max (the soft limit) at
every sample k ≥ 1 — for the lower bound, the soft limit widened by the admissibility tolerance
of the actuation (``TorqueCase.excess_pct``, ``benchmarks.admissibility``: 10 % finite, 2 %
continuous), so that it bounds every admissible run, not only those within i_max. The env integrates each period with RK4 (one sub-step), which differs
from the exponential by O((h/τ)⁵) ≈ 1e-10 of the current; band and limits are widened by
``band_lp.RELAX`` to absorb it.

The torque band S = {|i| ≤ i_max, |T_e(i) − T*| ≤ band}, T_e = 1.5p(ψ_m i_q + (L_d − L_q)i_d i_q)
(2.30), is not convex (saliency). Two bounds on the least N at which the currents can enter S
and stay in it to the end of the case:

* :func:`lower_bound` (certified): S replaced by a polygon containing its convex hull — the
  support value of S in each of ``DIRECTIONS`` directions, taken on its densely sampled
  boundary (circle arcs and the two torque level curves) plus the largest gap between
  samples — and the circle by a circumscribed polygon; an LP (HiGHS) per N, bisection.
* :func:`upper_estimate`: a feasible trajectory of the true constraints: sequential LPs with
  T_e linearised about the previous iterate inside a box trust region of half-width ρ, the
  band shrunk by the linearisation's exact worst error 1.5p|L_d − L_q|ρ², the circle by an
  inscribed polygon; started from the relaxation's solution. Every accepted N is a time the
  model can achieve (with hexagon inputs: for finite actuation an estimate, the eight states
  do not fill the hexagon).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.optimize import linprog

from qtoc_envs import checks
from qtoc_envs.physics.formulas import PY

from .band_lp import RELAX, least_feasible

#: Directions of the outer polygon of the band set's convex hull, and of the circle polygons.
DIRECTIONS = 96
#: Boundary samples per curve for the support values.
SAMPLES = 20001


@dataclass(frozen=True)
class TorqueCase:
    """One PMSMTorque case. ``m``: PMSMParams; ``omega`` [rad/s el.] held; ``theta0`` [rad el.];
    ``i0`` = (i_α, i_β) [A] at t_0; ``h`` [s]; ``steps`` the last sample index; ``T_ref`` and
    ``band`` [N m]; ``excess_pct``: the current-limit excess [% of i_max] an admissible run may
    have (``benchmarks.admissibility.tolerance``), which :func:`lower_bound` admits."""

    m: object
    omega: float
    theta0: float
    i0: tuple[float, float]
    h: float
    steps: int
    T_ref: float
    band: float
    excess_pct: float

    def __post_init__(self) -> None:
        for name in ("omega", "theta0", "T_ref"):
            checks.real(name, getattr(self, name))
        checks.real("h", self.h, positive=True)
        checks.real("band", self.band, positive=True)
        checks.integer("steps", self.steps, 1, 2 ** 31)
        i0 = self.i0
        if not (isinstance(i0, (tuple, list, np.ndarray)) and len(i0) == 2
                and all(checks.is_number(v) and math.isfinite(v) for v in i0)):
            raise ValueError(f"i0: expected (i_alpha, i_beta) [A], two finite numbers, got {checks.show(i0)}")
        if not (isinstance(self.excess_pct, (int, float)) and math.isfinite(self.excess_pct)
                and self.excess_pct >= 0):
            raise ValueError(f"excess_pct: expected a finite number >= 0 [% of i_max], got {self.excess_pct!r}")


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def dq_step(m, omega: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact step of the rotor-frame currents over h with v_αβ held: (Φ, Γ, g) such that
    i_dq,k+1 = Φ i_dq,k + Γ R(−θ_k) v_αβ,k + g."""
    A = np.array([[-m.r_s / m.L_d, omega * m.L_q / m.L_d], [-omega * m.L_d / m.L_q, -m.r_s / m.L_q]])
    M = np.zeros((5, 5))
    M[:2, :2] = A
    M[:2, 2:4] = np.diag([1 / m.L_d, 1 / m.L_q])
    M[1, 4] = -omega * m.psi_m / m.L_q
    M[2:4, 2:4] = np.array([[0.0, omega], [-omega, 0.0]])       # ẇ = −ωJ w
    E = expm(M * h)
    return E[:2, :2], E[:2, 2:4], E[:2, 4]


def torque(m, i_d, i_q):
    """T_e (2.30) [N m]."""
    i_d, i_q = np.asarray(i_d, dtype=float), np.asarray(i_q, dtype=float)
    return PY.pmsm_torque(m.p, m.psi_m, m.L_d, m.L_q, i_d, i_q)


def band_polygon(m, T_lo: float, T_hi: float, i_max: float, directions: int = DIRECTIONS,
                 samples: int = SAMPLES) -> tuple[np.ndarray, np.ndarray] | None:
    """(C, b): a polygon C i ≤ b that contains the convex hull of S = {|i| ≤ i_max,
    T_lo ≤ T_e(i) ≤ T_hi}; None if S is empty. The support value in each direction is the
    maximum over S's sampled boundary plus the largest distance between neighbouring samples."""
    phi = np.linspace(0.0, 2 * math.pi, samples)
    circ = np.c_[i_max * np.cos(phi), i_max * np.sin(phi)]
    t_c = torque(m, circ[:, 0], circ[:, 1])
    pts = [circ[(t_c >= T_lo) & (t_c <= T_hi)]]
    gap = 2 * i_max * math.sin(math.pi / (samples - 1))
    i_d = np.linspace(-i_max, i_max, samples)
    den = PY.pmsm_torque_constant(m.p, m.psi_m, m.L_d, m.L_q, i_d)
    if np.any(den <= 0):
        raise ValueError("band_polygon: ψ_m + (L_d − L_q) i_d changes sign inside the current circle")
    for T_c in (T_lo, T_hi):
        curve = np.c_[i_d, T_c / den]
        inside = np.hypot(curve[:, 0], curve[:, 1]) <= i_max
        if inside.any():
            pts.append(curve[inside])
            gap = max(gap, float(np.max(np.hypot(*np.diff(curve, axis=0).T))))
    pts = np.concatenate(pts)
    if pts.size == 0:
        return None
    ang = 2 * math.pi * np.arange(directions) / directions
    C = np.c_[np.cos(ang), np.sin(ang)]
    return C, np.max(pts @ C.T, axis=0) + gap


def circle_polygon(i_max: float, directions: int = DIRECTIONS, inner: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Circumscribed (outer) or inscribed (``inner``) regular polygon of |i| ≤ i_max."""
    ang = 2 * math.pi * np.arange(directions) / directions
    r = i_max * (math.cos(math.pi / directions) if inner else 1.0)
    return np.c_[np.cos(ang), np.sin(ang)], np.full(directions, r)


def hexagon(v_dc: float) -> tuple[np.ndarray, np.ndarray]:
    """The inverter hexagon (corners 2v_dc/3 at 0°, 60°, …) as H v ≤ c."""
    ang = math.pi / 6 + np.arange(6) * math.pi / 3
    return np.c_[np.cos(ang), np.sin(ang)], np.full(6, v_dc / math.sqrt(3))


class _TorqueLP:
    """The LP in the stacked variables (i_dq,1 … i_dq,n, v_0 … v_{n−1}) of one case."""

    def __init__(self, c: TorqueCase) -> None:
        self.c = c
        m = c.m
        Phi, Gam, g = dq_step(m, c.omega, c.h)
        n = c.steps
        self.n = n
        nv = 4 * n
        th = c.theta0 + c.omega * c.h * np.arange(n)
        i0 = _rot(-c.theta0) @ np.asarray(c.i0, dtype=float)
        A_eq = np.zeros((2 * n, nv))
        b_eq = np.zeros(2 * n)
        for k in range(n):
            A_eq[2 * k:2 * k + 2, 2 * k:2 * k + 2] = np.eye(2)
            if k > 0:
                A_eq[2 * k:2 * k + 2, 2 * (k - 1):2 * k] = -Phi
            A_eq[2 * k:2 * k + 2, 2 * n + 2 * k:2 * n + 2 * k + 2] = -Gam @ _rot(-th[k])
            b_eq[2 * k:2 * k + 2] = g + (Phi @ i0 if k == 0 else 0.0)
        self.A_eq, self.b_eq = A_eq, b_eq
        H, hc = hexagon(m.v_dc)
        rows = np.zeros((6 * n, nv))
        for k in range(n):
            rows[6 * k:6 * k + 6, 2 * n + 2 * k:2 * n + 2 * k + 2] = H
        self.hex = (rows, np.tile(hc * (1 + RELAX), n))
        self.solves, self.seconds = 0, 0.0

    def _per_sample(self, C: np.ndarray, b: np.ndarray, ks) -> tuple[np.ndarray, np.ndarray]:
        ks = list(ks)
        rows = np.zeros((len(ks) * len(b), 4 * self.n))
        for j, k in enumerate(ks):           # sample k ≥ 1 is variable block k − 1
            rows[j * len(b):(j + 1) * len(b), 2 * (k - 1):2 * k] = C
        return rows, np.tile(b, len(ks))

    def solve(self, extra: list[tuple[np.ndarray, np.ndarray]]):
        A = np.vstack([self.hex[0]] + [e[0] for e in extra])
        b = np.concatenate([self.hex[1]] + [e[1] for e in extra])
        t0 = time.perf_counter()
        res = linprog(np.zeros(4 * self.n), A_ub=A, b_ub=b, A_eq=self.A_eq, b_eq=self.b_eq,
                      bounds=[(None, None)] * (4 * self.n), method="highs")
        self.seconds += time.perf_counter() - t0
        self.solves += 1
        if res.status not in (0, 2):
            raise RuntimeError(f"PMSM torque LP: HiGHS could not decide feasibility: {res.message}")
        if res.status != 0:
            return None
        return res.x[:2 * self.n].reshape(self.n, 2), res.x[2 * self.n:].reshape(self.n, 2)


@dataclass(frozen=True)
class TorqueBound:
    """Least sample N and N·h [s] (None: not reachable), LP solves, wall seconds; ``currents``:
    the i_dq trajectory (samples 1 … n) of the solution at N (for :func:`upper_estimate`),
    ``voltages``: its v_αβ per period (replayable in the continuous env)."""

    samples: int | None
    time: float | None
    solves: int
    seconds: float
    currents: np.ndarray | None = None
    voltages: np.ndarray | None = None


def _band_edges(c: TorqueCase) -> tuple[float, float]:
    w = c.band * (1 + RELAX)
    return c.T_ref - w, c.T_ref + w


def lower_bound(c: TorqueCase, guess: int | None = None) -> TorqueBound:
    """Certified least N·h at which the currents can enter the torque band and hold it to
    the end of the case with |i| ≤ i_max·(1 + ``c.excess_pct``/100) (the convex relaxation of
    the module docstring)."""
    lp = _TorqueLP(c)
    m = c.m
    i_max = m.i_max * (1 + c.excess_pct / 100) * (1 + RELAX)
    T_lo, T_hi = _band_edges(c)
    poly = band_polygon(m, T_lo, T_hi, i_max)
    i0 = _rot(-c.theta0) @ np.asarray(c.i0, dtype=float)
    in0 = abs(float(torque(m, i0[0], i0[1])) - c.T_ref) <= c.band
    if poly is None:
        return TorqueBound(None, None, 0, 0.0)
    circle = lp._per_sample(*circle_polygon(i_max), range(1, c.steps + 1))
    sol: dict[int, tuple] = {}

    def feasible(N: int) -> bool:
        if N == 0 and not in0:
            return False
        x = lp.solve([circle, lp._per_sample(*poly, range(max(N, 1), c.steps + 1))])
        if x is not None:
            sol[N] = x
        return x is not None

    N = least_feasible(feasible, c.steps, guess, 1)
    if N is None:
        return TorqueBound(None, None, lp.solves, lp.seconds)
    if N not in sol:
        feasible(N)
    cur, volt = sol[N]
    return TorqueBound(N, N * c.h, lp.solves, lp.seconds, cur, volt)


def upper_estimate(c: TorqueCase, start: TorqueBound, *, radii: tuple[float, ...] = (1.0, 0.5, 0.25),
                   max_extra: int | None = None) -> TorqueBound:
    """Least N found (from ``start.samples`` upwards) at which a sequential LP of the module
    docstring finds currents inside the true band S from N to the end: a time the model
    reaches. Each LP linearises T_e about the last trajectory found (first the relaxation's)
    inside a box of half-width ρ ∈ ``radii`` [A], with |i| ≤ i_max itself (a time a run within
    the soft limit reaches, so no less than the least time of the admissible runs)."""
    if start.samples is None or start.currents is None:
        return TorqueBound(None, None, 0, 0.0)
    lp = _TorqueLP(c)
    m = c.m
    k_sal = 1.5 * m.p * abs(m.L_d - m.L_q)
    circle = lp._per_sample(*circle_polygon(m.i_max, inner=True), range(1, c.steps + 1))
    ref = start.currents.copy()
    last = c.steps if max_extra is None else min(c.steps, start.samples + max_extra)
    for N in range(max(start.samples, 1), last + 1):
        for rho in radii:
            rows, rhs = [], []
            shrink = k_sal * rho * rho
            for k in range(N, c.steps + 1):
                d0, q0 = ref[k - 1]
                lin0 = float(torque(m, d0, q0))
                grad = 1.5 * m.p * np.array([(m.L_d - m.L_q) * q0, m.psi_m + (m.L_d - m.L_q) * d0])
                r = np.zeros((6, 4 * c.steps))
                j = slice(2 * (k - 1), 2 * k)
                r[0, j], r[1, j] = grad, -grad
                r[2, j], r[3, j] = np.eye(2)
                r[4, j], r[5, j] = -np.eye(2)
                off = lin0 - grad @ ref[k - 1]
                rows.append(r)
                rhs.append([c.T_ref + c.band - shrink - off, -(c.T_ref - c.band + shrink - off),
                            d0 + rho, q0 + rho, rho - d0, rho - q0])
            x = lp.solve([circle, (np.vstack(rows), np.concatenate(rhs))])
            if x is not None:
                cur, volt = x
                T = torque(m, cur[N - 1:, 0], cur[N - 1:, 1])
                assert np.all(np.abs(T - c.T_ref) <= c.band * (1 + 1e-9))     # by construction
                return TorqueBound(N, N * c.h, lp.solves, lp.seconds, cur, volt)
    return TorqueBound(None, None, lp.solves, lp.seconds)
