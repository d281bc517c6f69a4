"""Triple-integrator SQTOC (§9.3) with the corrected formulas of thesis-notes §9.

The TI (9.1)/(9.6) in error coordinates e_0 = x_0 − d, e_1 = x_1, e_2 = x_2 − x_2*:
ė_0 = u/τ_0, ė_1 = e_0/τ_1, ė_2 = e_1/τ_2, |u| ≤ û, e_0 ∈ [x̌_0, x̂_0] = [−x̂_0 − d, x̂_0 − d]
((9.7)–(9.10)); the x_1 limit ω̂ is handled by the expansion reference (never active in the
abstract env's random resets, where |Δx_2| ≤ 2π).

Per sample (§9.3.2, thesis-notes §9 algorithm steps 1–7):

1. u_e = −sgn(e_2 − Γ_12(e_1)) û (9.16) with the corrected Γ_12 (9.15, erratum 24).
2. Three expansion predictions x_e = f(e, u) (exact ZOH (9.18)) for u ∈ {u_e, 0, −u_e},
   each clipped so that e_0 lands on its limit rather than beyond (thesis: "the exact value
   that steers x_0 towards its constraint").
3. Rollback from each x_e: u_r (9.19), t_r (9.21) with x̃_0 (9.22, erratum 25, bounds
   corrected) and x̃_1 (9.23); x_r = S(t_r, x_e, u_r) (9.14, erratum 23).
4. If x_r(u_e) stays on the side of Γ_12 where the state is, expand (apply u_e); if it
   crosses but x_r(0) does not, apply the linear combination λu_e that puts x_r on Γ_12;
   likewise between 0 and −u_e; if all cross, roll back / contract: the DI SQTOC toward
   e_1 = 0 ((5.19)–(5.21)), which steers the (e_0, e_1) state onto and along Γ_01.
5. If u_e = u_r (x_1 grows the x_2 error), apply u_e.
6. Near steady state an LQR takes over (design below).

LQR (the thesis tuned it empirically and gives no values; this is our design): the
discrete LQR of the exact ZOH model at the env's h with Q = diag(1/s_0², 1/s_1², 1/s_2²),
R = 1/û², s_0 = x̂_0, s_1 = x̂_0 T_f/τ_1, s_2 = x̂_0 T_f²/(τ_1τ_2), T_f = 24 h.  It acts
inside the ellipsoid eᵀPe ≤ c, with c chosen so that |Ke| ≤ 0.9 û and e_0 stays inside its
limits over the whole ellipsoid; the ellipsoid is invariant under the unconstrained LQR
(V = eᵀPe decreases), so once inside, the LQR never saturates and never hands back.

Finite actuation (u ∈ {−û, 0, +û}): e_0 moves on the lattice j·hû/τ_0 from e_0 = 0, so Γ_12
uses the last lattice levels inside the limits; the candidate nearest the continuous SQTOC
value u_c (ties to 0), i.e. ±û when |u_c| > û/2 (no LQR: rounding its small outputs would
limit-cycle).  Once |e_2| ≤ 1 mrad (2 % of the env's 0.05 rad band floor) the DI FS cost (5.15)
toward e_1 = 0 drives (e_0, e_1) deadbeat onto the lattice origin, where u = 0 holds the rest.
Measured against the STPM band time on the env's seeds 0–24: median 1.016, 23/25 within 3 %;
the other two (seeds 18: 1.045, 21: 1.047) are those where even the STPM with the lattice's
reachable x_0 limits exceeds 3 % (1.048, 1.054; with the optimistic relaxation 1.047, 1.051;
tests/test_ti_sqtoc.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from qtoc_envs.physics import exact_response, switching_curves

from .abstract import AbstractPolicy
from .registry import own_tuning, register
from .sqtoc import switching_curve_intersection


@dataclass(frozen=True)
class TITuning:
    """The tuned constants of the TI SQTOC (:class:`TIModel`; also the PMSMPosition SQTOC, which
    runs it). Our design: the thesis tuned its LQR empirically and gives no values."""

    #: Γ_12's smallest x_0 margin, a share of x̂_0: at |d| = x̂_0 one margin is zero and its arc's
    #: curvature 1/margin infinite; 1e-9 is the curve's limit to rounding (:meth:`TIModel.gamma12`).
    gamma_min_margin: float = 1e-9
    #: the LQR's state scales s_1 = x̂_0 T_f/τ_1, s_2 = x̂_0 T_f²/(τ_1τ_2) with T_f = this many
    #: samples: slow enough that the LQR does not saturate on the ellipsoid it is handed.
    lqr_horizon: float = 24.0
    #: the LQR ellipsoid keeps |Ke| ≤ this share of û, so the unconstrained LQR is what acts.
    lqr_input_share: float = 0.9
    #: …and e_0 within √(this) = 0.9 of its margin to the nearer limit over the whole ellipsoid.
    lqr_margin_cap: float = 0.81
    #: finite actuation: |e_2| below which the state at rest (e_0 = e_1 = 0 on the lattice) is left
    #: alone [units of x_2; rad for PMSMPosition]: 2 % of the env's 0.05 rad band floor.
    finite_rest_band: float = 1e-3


class TIModel:
    """Γ_12, the expansion/rollback predictions and the SQTOC decision for one TI.

    Args:
        tau0, tau1, tau2: time constants. u_max: û. x0_max: x̂_0. x1_max: x̂_1. h: sampling period [s].
        tuning: the tuned constants (default :class:`TITuning`).
    """

    def __init__(self, tau0: float, tau1: float, tau2: float, u_max: float, x0_max: float,
                 x1_max: float, h: float, tuning: TITuning | None = None) -> None:
        self.tau0, self.tau1, self.tau2 = tau0, tau1, tau2
        self.u_max, self.x0_max, self.x1_max, self.h = u_max, x0_max, x1_max, h
        self.tuning = own_tuning(tuning, TITuning)
        self.tau = switching_curves.PY.di_tau(tau0, tau1, u_max)
        self._lqr()

    # ------------------------------------------------------------------ Γ_12 (9.15) corrected
    def gamma12(self, e1: float, lo: float, hi: float) -> float:
        """Γ_12(e_1) (9.15, erratum 24; :func:`qtoc_envs.physics.switching_curves.gamma12`) with
        x_0⁺ = hi = x̂_0 − d, x_0⁻ = lo = −x̂_0 − d.

        At |d| = x̂_0 (the edge of the env's load range) one margin is zero and the arc on
        that side degenerates (its curvature is 1/margin); Γ_12 is then taken at the margin
        ``tuning.gamma_min_margin``·x̂_0, the limit of the curve as the margin goes to zero.
        """
        m = self.tuning.gamma_min_margin * self.x0_max
        return switching_curves.PY.gamma12(e1, self.tau0, self.tau1, self.tau2, self.u_max, min(lo, -m), max(hi, m))

    # ------------------------------------------------------------------ predictions
    def response(self, e, u: float, t: float) -> tuple[float, float, float]:
        """S(t, e, u) of (9.14) corrected (erratum 23) for one scalar t in error coordinates
        (no load): :func:`qtoc_envs.physics.exact_response.chain_response` on plain floats (the
        decision's hot path)."""
        return exact_response.PY.chain_response(float(e[0]), float(e[1]), float(e[2]), u, t, 0.0,
                                                self.tau0, self.tau1, self.tau2)

    def step(self, e, u: float) -> tuple[float, float, float]:
        """(9.18): one exact ZOH step in error coordinates."""
        return self.response(e, u, self.h)

    def clip_u(self, e0: float, u: float, lo: float, hi: float) -> float:
        """Largest |u| in the direction of u keeping e_0[n+1] within [lo, hi] (and |u| ≤ û)."""
        u = min(max(u, -self.u_max), self.u_max)
        nxt = e0 + self.h * u / self.tau0
        if nxt > hi:
            u = (hi - e0) * self.tau0 / self.h
        elif nxt < lo:
            u = (lo - e0) * self.tau0 / self.h
        return min(max(u, -self.u_max), self.u_max)

    def rollback(self, e, lo: float, hi: float) -> tuple[tuple[float, float, float], float]:
        """x_r and u_r from x_e = e: (9.19), (9.21)–(9.23) with the corrected (9.22)."""
        e0, e1 = e[0], e[1]
        um, tau = self.u_max, self.tau
        if e0 > hi or e0 < lo:
            ur = -math.copysign(um, e0)
        else:
            arg = e1 + math.copysign(tau * e0 * e0, e0)
            ur = -math.copysign(um, arg) if arg != 0 else -math.copysign(um, e0) if e0 != 0 else 0.0
        if ur == 0.0:
            return (float(e[0]), float(e[1]), float(e[2])), 0.0
        s = 1.0 if ur > 0 else -1.0
        x1t = e1 - s * tau * e0 * e0                                   # (9.23)
        x0t = min(max(s * math.sqrt(abs(x1t) / (2 * tau)), lo), hi)      # (9.22) corrected
        tr = max(s * (self.tau0 / um) * (x0t - e0), 0.0)                 # (9.21)
        return self.response(e, ur, tr), ur

    def side(self, e: np.ndarray, lo: float, hi: float) -> float:
        """F(e) = e_2 − Γ_12(e_1): the signed position relative to Γ_12."""
        return e[2] - self.gamma12(e[1], lo, hi)

    def di_contract(self, e0: float, e1: float, lo: float, hi: float, e1_ref: float = 0.0) -> float:
        """DI SQTOC toward e_1 = e1_ref ((5.19)–(5.21), :func:`baselines.sqtoc.switching_curve_intersection`):
        the u that puts the prediction on Γ_01 (the speed controller of §7.3 inside the TI law)."""
        h, t0, um = self.h, self.tau0, self.u_max
        x0s = switching_curve_intersection(e0, e1 - e1_ref, t0, self.tau1, h, um)
        step = h * um / t0
        x0s = min(max(x0s, e0 - step, lo), e0 + step, hi)
        # |u| ≤ û also when e_0 starts outside [lo, hi] (the lo/hi clip above would ask for more)
        return min(max((t0 / h) * (x0s - e0), -um), um)

    # ------------------------------------------------------------------ LQR
    def _lqr(self) -> None:
        h, t0, t1, t2 = self.h, self.tau0, self.tau1, self.tau2
        A = np.array([[1, 0, 0], [h / t1, 1, 0], [h * h / (2 * t1 * t2), h / t2, 1]])
        B = np.array([[h / t0], [h * h / (2 * t0 * t1)], [h ** 3 / (6 * t0 * t1 * t2)]])
        Tf = self.tuning.lqr_horizon * h
        s = np.array([self.x0_max, self.x0_max * Tf / t1, self.x0_max * Tf * Tf / (t1 * t2)])
        Q = np.diag(1 / s ** 2)
        R = np.array([[1 / self.u_max ** 2]])
        P = solve_discrete_are(A, B, Q, R)
        self.K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)[0]
        self._k = tuple(float(v) for v in self.K)
        self._p = tuple(float(v) for v in P.reshape(-1))
        self.P, self.A, self.B, self.R = P, A, B[:, 0], R[0, 0]
        Pi = np.linalg.inv(P)
        self._c_u = (self.tuning.lqr_input_share * self.u_max) ** 2 / float(self.K @ Pi @ self.K)
        self._pi00 = Pi[0, 0]

    def lqr_region(self, e: np.ndarray, lo: float, hi: float) -> bool:
        """eᵀPe ≤ c: |Ke| ≤ 0.9û and e_0 within [lo, hi] on the whole (invariant) ellipsoid (:class:`TITuning`)."""
        c = min(self._c_u, min(hi, -lo) ** 2 * self.tuning.lqr_margin_cap / self._pi00)
        p, a, b, d = self._p, e[0], e[1], e[2]
        v = (p[0] * a * a + p[4] * b * b + p[8] * d * d
             + 2 * (p[1] * a * b + p[2] * a * d + p[5] * b * d))
        return v <= c

    # ------------------------------------------------------------------ the decision
    def control(self, e: np.ndarray, lo: float, hi: float, lqr: bool = True) -> tuple[float, str]:
        """Continuous SQTOC actuation u ∈ [−û, û] and the stage that chose it.

        ``e`` is any 3-sequence; it is taken as plain floats (the decision is scalar math).
        """
        e = (float(e[0]), float(e[1]), float(e[2]))
        if lqr and self.lqr_region(e, lo, hi):
            k0, k1, k2 = self._k
            return self.clip_u(e[0], -(k0 * e[0] + k1 * e[1] + k2 * e[2]), lo, hi), "lqr"
        F = self.side(e, lo, hi)
        if F == 0.0:
            return self.di_contract(e[0], e[1], lo, hi), "contract"
        ue = -math.copysign(self.u_max, F)
        cands = [self.clip_u(e[0], ue, lo, hi)]   # u_e, then 0 and −u_e only when needed
        xr0, ur = self.rollback(self.step(e, cands[0]), lo, hi)
        if ur == ue or ur == 0.0:                 # step 6: x_1 grows the x_2 error
            return cands[0], "expand"
        g = [self.side(xr0, lo, hi)]
        if (g[0] > 0) == (F > 0) and g[0] != 0.0:
            # expansion: x_1 reference sgn(u_e)·x̂_1 — the DI law caps u where x_1 nears its limit
            s = 1.0 if ue > 0 else -1.0
            cap = self.di_contract(e[0], e[1], lo, hi, s * self.x1_max)
            return (min(cands[0], cap) if s > 0 else max(cands[0], cap)), "expand"
        for k, u in ((1, 0.0), (2, -ue)):
            cands.append(self.clip_u(e[0], u, lo, hi))
            xr, _ = self.rollback(self.step(e, cands[k]), lo, hi)
            g.append(self.side(xr, lo, hi))
            if (g[k] > 0) == (F > 0) or g[k] == 0.0:
                lam = g[k] / (g[k] - g[k - 1])     # linear combination that lands on Γ_12
                return cands[k] + lam * (cands[k - 1] - cands[k]), "switch"
        return self.di_contract(e[0], e[1], lo, hi), "contract"

    def lattice_limits(self, lo: float, hi: float) -> tuple[float, float]:
        """Finite actuation moves e_0 in steps δ = hû/τ_0 from e_0 = 0: the reachable limits."""
        dl = self.h * self.u_max / self.tau0
        return (math.ceil(lo / dl - 1e-9) - 1e-7) * dl, (math.floor(hi / dl + 1e-9) + 1e-7) * dl

    def finite(self, e: np.ndarray, lo: float, hi: float, e2_dead: float) -> tuple[int, str]:
        """Finite actuation: index 0, 1, 2 for −û, 0, +û (see the module docstring)."""
        e = (float(e[0]), float(e[1]), float(e[2]))
        um = self.u_max
        lo, hi = self.lattice_limits(lo, hi)
        dl = self.h * um / self.tau0
        eps1 = self.h * self.h * um / (2 * self.tau0 * self.tau1)
        if abs(e[0]) < 0.5 * dl and abs(e[1]) < 1.5 * eps1 and abs(e[2]) <= e2_dead:
            return 1, "rest"
        allowed = [k for k, u in enumerate((-um, 0.0, um))
                   if lo - 1e-6 * dl <= e[0] + self.h * u / self.tau0 <= hi + 1e-6 * dl] or [1]
        if abs(e[2]) <= e2_dead:
            # position settled: the DI FS cost (5.15) toward e_1 = 0 on the lattice (deadbeat
            # to e_0 = e_1 = 0, where the rest rule holds u = 0); ties go to u = 0
            costs = []
            for k in allowed:
                n0, n1, _ = self.step(e, (k - 1) * um)
                costs.append(abs(n1 + math.copysign(self.tau * n0 * n0, n0)) + (0.0 if k == 1 else 1e-12))
            return allowed[int(np.argmin(costs))], "settle"
        u, stage = self.control(e, lo, hi, lqr=False)
        k = 1 if abs(u) <= 0.5 * um else (2 if u > 0 else 0)
        if k not in allowed:
            k = 1
        return k, stage


class TISQTOC(AbstractPolicy):
    """SQTOC for ``qtoc/TripleIntegrator-v0`` (§9.3), continuous or finite actuation.

    Observes x_0, x_1, x_2, x_2*, d; acts with u/û (continuous) or the index of {−û, 0, +û}.
    ``tuning``: the tuned constants (default :class:`TITuning`).
    """

    name = "sqtoc"

    def __init__(self, env, tuning: TITuning | None = None) -> None:
        super().__init__(env)
        p, m = self.model.params, self.model
        self.ti = TIModel(p.tau0, p.tau1, p.tau2, m.u_max, p.x0_max, p.x1_max, m.h, tuning)
        self.last_stage = ""

    def error(self, obs) -> tuple[np.ndarray, float, float]:
        o = self.model.decode(obs)
        d = o["d"]
        e = np.array([o["x0"] - d, o["x1"], o["x2"] - o["x2_ref"]])
        return e, -self.ti.x0_max - d, self.ti.x0_max - d

    def state(self, obs):
        return self.error(obs)

    def advance(self, x, u: float):
        e, lo, hi = x
        return np.array(self.ti.step(e, u)), lo, hi

    def decide(self, x):
        e, lo, hi = x
        if self.model.actuation == "finite":
            k, self.last_stage = self.ti.finite(e, lo, hi, self.ti.tuning.finite_rest_band)
            return k
        u, self.last_stage = self.ti.control(e, lo, hi)
        return np.array([u / self.ti.u_max], dtype=np.float32)


register("sqtoc", TISQTOC, envs=("qtoc/TripleIntegrator-v0",),
         description="triple-integrator SQTOC (§9.3, corrected Γ_12) with LQR hand-over")
