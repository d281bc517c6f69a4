"""Abstract two-mass SQTOC (§10.3) with every thesis-notes §10.5 correction.

System (10.11): ẋ_0 = u/τ_0, ẋ_1 = −ω_c x_2 + k_u u, ẋ_2 = ω_c x_1 + k_d d, ẋ_3 = x_2/τ_3,
x = [T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s] (N m, —, rad/s el., N m), |x_0| ≤ x̂_0.
Steady state (10.14): x^ss = [σx_3* − (σ−1)d, −k_d d/ω_c, 0, x_3*].

Per sample (§10.3.2, as for the TI):

1. u_e = −sgn(x_3 − Γ_23(x_2)) û — (10.22) corrected (erratum 28) — with Γ_23 of (10.27)
   corrected (erratum 31: r_b = r⁺ for x_2 < 0, r⁻ for x_2 > 0; x_2 > x_2⁻; sqrt clamped),
   θ^± of (10.24) corrected (erratum 29: ω_c, x_0^ss), r^± of (10.26) corrected (erratum 30).
2. Expansion predictions x_e = S(h, x, u) (exact (10.18)) for u ∈ {u_e, 0, −u_e}, each
   clipped so that x_0 lands on its limit rather than beyond.
3. Rollback sign u_r from (10.29)–(10.31) corrected (erratum 32: centres −k_d d/ω_c, labels
   swapped); if u_r = u_e, expand.  Otherwise roll back with u_r on the circle centred at
   C = (−k_d d/ω_c, k_u u_r/ω_c) until it meets the contraction circle centred at
   (−k_d d/ω_c, −k_u u_r/ω_c) through x^ss (10.32)–(10.34); t_r = θ_r/ω_c, clipped by the
   time t_c at which x_0 reaches its opposite limit (10.35 corrected, erratum 33);
   x_r = S(t_r, x_e, u_r).
4. Compare x_r with Γ_23 in the x_2x_3 plane: same side as the state → expand; crossing
   with u_e but not with 0 (or 0 / −u_e) → the linear combination landing on Γ_23; all cross
   → roll back (u = u_r at the state, clipped).
5. Near steady state an LQR takes over: discrete LQR of the exact ZOH model of the
   controllable part z = (x_0 − x_0^ss, x_2, x_3 − x_3*) (x_1 follows from the invariant
   x_1 = k_1(x_0 − σx_3)), Q = diag(1/x̂_0², (T_f/(τ_3x̂_0))², 1/x̂_0²)·(1, 1, 25), R = 1/û²,
   T_f = 24 h; it acts inside the invariant ellipsoid zᵀPz ≤ c on which |Kz| ≤ 0.9û and x_0
   stays within its limits (our design; the thesis gives no values).

Finite actuation (u ∈ {−û, 0, +û}): the same logic with the x_0 limits replaced by the lattice
levels x_0 + j hû/τ_0 that finite steps reach inside ±x̂_0 (otherwise Γ assumes a hold at a
level the actuation cannot hold), and the candidate nearest the continuous value (ties to 0).
Inside the LQR ellipsoid (a larger one than for continuous actuation, :attr:`TwoMassModel.finite_lqr_scale`)
the continuous LQR value is sigma-delta modulated onto {−û, 0, +û}:
x_0^ss is in general not on the lattice, so the settled state dithers between the two lattice
levels around it (a switching rate, not a rest).

How close it comes to the STPM optimum, seed by seed, and how the finite-actuation pieces
were arrived at: docs/controller-notes.md ("Abstract two-mass SQTOC");
tests/test_two_mass_sqtoc.py asserts the figures as regression bounds.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from qtoc_envs.physics import exact_response, steady_state
from qtoc_envs.physics.params import AbstractTwoMassParams

from .abstract import AbstractPolicy
from .registry import own_tuning, register


#: The LQR ellipsoid's default cap by the x_0 margin (:attr:`TwoMassModel.lqr_cap`): on
#: zᵀPz ≤ 0.81·margin²/(P⁻¹)_00, x_0 stays within 0.9·margin of x_0^ss.
LQR_CAP = 0.81


@dataclass(frozen=True)
class TwoMassTuning:
    """The tuned constants of :class:`TwoMassModel` (our design: the thesis gives no values).
    How each value was chosen and what the neighbouring values gave: docs/controller-notes.md
    ("Abstract two-mass SQTOC: tuned constants")."""

    #: |x_3 − Γ_23(x_2)| below this share of one period's x_3 motion counts as on Γ, where the
    #: contraction law follows Γ instead of the sign logic.
    on_gamma: float = 0.05
    #: the LQR ellipsoid as a multiple of the one on which |Kz| ≤ 0.9û.
    lqr_scale: float = 4.0
    #: the ellipsoid's cap, zᵀPz ≤ lqr_cap·margin²/(P⁻¹)_00 (margin: x_0^ss to its nearer limit);
    #: larger caps give a saturating LQR (u and x_0 still clipped).
    lqr_cap: float = LQR_CAP
    #: finite actuation: the sigma-delta LQR's ellipsoid, zᵀPz ≤ min(scale·c_u, cap·margin²/(P⁻¹)_00),
    #: larger than the continuous one so that rounded bang-bang arcs that end off x^ss are caught.
    finite_lqr_scale: float = 16.0
    finite_lqr_cap: float = 4.0
    #: finite: while x_0 holds at a lattice limit, |x_3 − Γ_23| ≤ this [N m] (30 % of the 0.1 N m
    #: band floor) counts as on Γ, so the contraction law times the leave of the hold.
    finite_held_on_gamma: float = 0.03
    #: finite: inside finite_near_scale × the finite LQR ellipsoid, |x_3 − Γ_23| ≤ this [N m]
    #: counts as on Γ, so the contraction law finishes the terminal arc (no second cycle).
    finite_near_on_gamma: float = 0.06
    finite_near_scale: float = 3.0
    #: …only while the terminal arc still moves, |x_2| > this share of r (10.23).
    finite_near_moving: float = 0.001
    #: finite: a state entering the finite LQR ellipsoid with |x_2| > this share of r is left to
    #: the contraction until inside 1/finite_lqr_inner of the ellipsoid.
    finite_lqr_moving: float = 0.003
    finite_lqr_inner: float = 16.0
    #: finite: the final hold is left where (x_1, x_2) passes closest to the descent's start P*,
    #: if within this share of r (10.23) (:meth:`TwoMassModel.hold_exit`).
    finite_exit_window: float = 0.005


def _sgn(v: float) -> float:
    return (v > 0) - (v < 0)


class TwoMassModel:
    """Γ_23, the rollback geometry and the SQTOC decision for (10.11) at sampling period h."""

    def __init__(self, p: AbstractTwoMassParams, u_max: float, h: float, q_scale: float = 400.0,
                 tuning: TwoMassTuning | None = None) -> None:
        self.p, self.u_max, self.h = p, u_max, h
        self.x0_max = p.x0_max
        # plain floats for the decision's hot path (scalar math; tiny NumPy arrays cost µs each)
        self._w, self._ku, self._kd = float(p.omega_c), float(p.k_u), float(p.k_d)
        self._t0, self._t3, self._sig = float(p.tau0), float(p.tau3), float(p.sigma)
        #: the x_0 limits in use: [−x̂_0, x̂_0], or the lattice levels finite steps reach.
        self.lo, self.hi = -p.x0_max, p.x0_max
        self.r = p.k_u * u_max / p.omega_c                        # (10.23)
        self.q_scale = q_scale
        self.tuning = own_tuning(tuning, TwoMassTuning)
        for f in dataclasses.fields(self.tuning):      # plain attributes for the hot path
            setattr(self, f.name, float(getattr(self.tuning, f.name)))
        self.reset()
        self._lqr()

    def reset(self) -> None:
        """Forget the finite actuation's decision state (start of an episode)."""
        #: the sigma-delta modulator's carried quantisation error [V]
        self.sd_error = 0.0
        #: whether the sigma-delta LQR acted at the last decision
        self.in_lqr = False
        #: the sign of the descent under way (0: none), :meth:`hold_exit`
        self.descending = 0.0

    # ------------------------------------------------------------------ Γ_23 (10.24)–(10.28)
    def targets(self, x3_ref: float, d: float) -> dict:
        """Steady state (10.14) and the Γ corner points (10.24)–(10.26), corrected."""
        um, r = self.u_max, self.r
        s, w = self._sig, self._w
        x0ss, x1ss, _, _ = steady_state.PY.two_mass_steady_state(s, self._kd, w, x3_ref, d)
        th_p = w * self._t0 * (self.hi - x0ss) / um
        th_m = w * self._t0 * (x0ss - self.lo) / um
        x2p = r * (math.cos(th_p) - 1)
        x2m = -r * (math.cos(th_m) - 1)
        x1p = x1ss + r * math.sin(th_p)
        x1m = x1ss - r * math.sin(th_m)
        rp = math.hypot(x1p - x1ss, x2p)
        rm = math.hypot(x1m - x1ss, x2m)
        return {"x0ss": x0ss, "x1ss": x1ss, "x3": x3_ref, "d": d, "x2p": x2p, "x2m": x2m,
                "rp": rp, "rm": rm}

    def gamma23(self, x2: float, g: dict) -> float:
        """Γ_23(x_2) of (10.27) corrected."""
        r, s, wt = self.r, self._sig, self._t3 * self._w
        k = r / wt
        if x2 == 0.0:
            return g["x3"]
        if g["x2p"] <= x2 <= g["x2m"]:
            th = math.acos(max(-1.0, min(1.0, 1 - abs(x2) / r)))      # (10.28)
            return -math.copysign(k * (th - math.sin(th)), x2) + g["x3"]
        rb = g["rp"] if x2 < 0 else g["rm"]
        root = math.sqrt(max(rb * rb - x2 * x2, 0.0))
        # outer branch: x_0 held at its limit (x̂_0 for x_2 < 0, x̌_0 for x_2 > 0) on the u = 0 circle;
        # for symmetric limits this is −sgn(x_2)(x̂_0/σ − sqrt(r_b² − x_2²)/(τ_3ω_c)) + (σ−1)d/σ
        x0l, sgn = (self.lo, 1.0) if x2 > 0 else (self.hi, -1.0)
        return x0l / s + sgn * root / wt + (s - 1) * g["d"] / s

    def side(self, x, g: dict) -> float:
        return x[3] - self.gamma23(x[2], g)

    # ------------------------------------------------------------------ predictions
    def response(self, x, u: float, t: float, d: float) -> tuple[float, float, float, float]:
        """S(t, x, u): the exact response (10.16)–(10.20) for one scalar t, on plain floats
        (:func:`qtoc_envs.physics.exact_response.two_mass_response`)."""
        w = self._w
        return exact_response.PY.two_mass_response(x[0], x[1], x[2], x[3], u, t, math.cos(w * t), math.sin(w * t),
                                                   d, self._t0, self._t3, w, self._ku, self._kd)

    def step(self, x, u: float, d: float) -> tuple[float, float, float, float]:
        return self.response(x, u, self.h, d)

    def clip_u(self, x0: float, u: float) -> float:
        u = min(max(u, -self.u_max), self.u_max)
        nxt = x0 + self.h * u / self._t0
        if nxt > self.hi:
            u = (self.hi - x0) * self._t0 / self.h
        elif nxt < self.lo:
            u = (self.lo - x0) * self._t0 / self.h
        return min(max(u, -self.u_max), self.u_max)

    def rollback_sign(self, x: np.ndarray, g: dict) -> float:
        """(10.29)–(10.31) corrected (erratum 32)."""
        r, c1 = self.r, g["x1ss"]
        a = x[1] - c1
        in_p = a * a + (x[2] + r) ** 2 <= r * r
        in_m = a * a + (x[2] - r) ** 2 <= r * r
        if in_p and not in_m:
            return self.u_max
        if in_m and not in_p:
            return -self.u_max
        if a == 0.0 and x[2] == 0.0:
            return 0.0
        return self.u_max if a < 0 else -self.u_max

    def rollback(self, xe: np.ndarray, ur: float, g: dict) -> np.ndarray:
        """x_r: rotate with u_r around C until the contraction circle (10.32)–(10.34), clip (10.35)."""
        w = self._w
        c1 = g["x1ss"]
        cy = self._ku * ur / w                      # rollback centre (c1, cy)
        qy = -cy                                 # contraction centre (c1, qy), radius r
        px, py = xe[1] - c1, xe[2] - cy
        rr = math.hypot(px, py)
        phi0 = math.atan2(py, px)
        # points at angle φ on the rollback circle: (rr cos φ, rr sin φ + cy); contraction circle:
        # (rr cos φ)² + (rr sin φ + cy − qy)² = r²  →  rr² + D² + 2 rr D sin φ = r², D = cy − qy
        D = cy - qy
        tc = (self._t0 / self.u_max) * ((self.hi - xe[0]) if ur > 0 else (xe[0] - self.lo))    # (10.35)
        tc = max(tc, 0.0)
        tr = tc
        if rr > 0 and D != 0:
            sphi = (self.r ** 2 - rr * rr - D * D) / (2 * rr * D)
            if -1.0 <= sphi <= 1.0:
                a1 = math.asin(sphi)
                best = math.inf
                for phi in (a1, math.pi - a1):
                    dth = (phi - phi0) % (2 * math.pi)      # counter-clockwise from x_e
                    if dth > 1e-4:      # not the point of departure (x_e on both circles)
                        best = min(best, dth)
                tr = min(best / w, tc) if math.isfinite(best) else tc
        return self.response(xe, ur, tr, g["d"])

    # ------------------------------------------------------------------ LQR on z = (x0−x0ss, x2, x3−x3*)
    def _lqr(self) -> None:
        p, h = self.p, self.h
        Ac = np.array([[0, 0, 0], [p.omega_c * p.k1, 0, -p.omega_c * p.k1 * p.sigma], [0, 1 / p.tau3, 0]])
        Bc = np.array([1 / p.tau0, 0, 0])
        M = np.zeros((4, 4))
        M[:3, :3] = Ac
        M[:3, 3] = Bc
        Md = expm(M * h)
        A, B = Md[:3, :3], Md[:3, 3]
        Tf = 24 * h
        Q = self.q_scale * np.diag([1 / self.x0_max ** 2, (Tf / (p.tau3 * self.x0_max)) ** 2, 25 / self.x0_max ** 2])
        R = np.array([[1 / self.u_max ** 2]])
        P = solve_discrete_are(A, B[:, None], Q, R)
        self.K = np.linalg.solve(R + B[None, :] @ P @ B[:, None], B[None, :] @ P @ A)[0]
        self.P, self.A, self.B, self.R = P, A, B, R[0, 0]
        Pi = np.linalg.inv(P)
        self._c_u = (0.9 * self.u_max) ** 2 / float(self.K @ Pi @ self.K)
        self._pi00 = Pi[0, 0]
        self._Kt = tuple(float(v) for v in self.K)
        self._Pt = tuple(tuple(float(v) for v in row) for row in P)

    def lqr_action(self, x: tuple[float, ...], g: dict, scale: float | None = None,
                   cap: float | None = None) -> float | None:
        """−Kz where zᵀPz ≤ min(scale·c_u, cap·margin²/(P⁻¹)_00) (defaults :attr:`lqr_scale`,
        :attr:`lqr_cap`; margin: x_0^ss to its nearer limit), else None (plain floats)."""
        z0, z1, z2 = x[0] - g["x0ss"], x[2], x[3] - g["x3"]
        margin = min(self.hi - g["x0ss"], g["x0ss"] - self.lo)
        if margin <= 0:
            return None
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = self._Pt
        v = p00 * z0 * z0 + p11 * z1 * z1 + p22 * z2 * z2 + 2 * (p01 * z0 * z1 + p02 * z0 * z2 + p12 * z1 * z2)
        if v > min((self.lqr_scale if scale is None else scale) * self._c_u,
                   (self.lqr_cap if cap is None else cap) * margin * margin / self._pi00):
            return None
        k0, k1, k2 = self._Kt
        return -(k0 * z0 + k1 * z1 + k2 * z2)

    # ------------------------------------------------------------------ the decision
    def control(self, x, g: dict, lqr: bool = True, held_on_gamma: float = 0.0,
                near_on_gamma: float = 0.0) -> tuple[float, str]:
        """The SQTOC decision u [V] and its stage for state x and targets g (:meth:`targets`).

        lqr: allow the LQR hand-over. held_on_gamma [N m]: while x_0 holds at a limit (the
        expansion's u_e clips to 0), |x_3 − Γ_23| up to this counts as on Γ (finite actuation).
        near_on_gamma [N m]: the same near x^ss (:attr:`finite_near_scale`).
        """
        x = (float(x[0]), float(x[1]), float(x[2]), float(x[3]))
        if lqr:
            u = self.lqr_action(x, g)
            if u is not None:
                return self.clip_u(x[0], u), "lqr"
        F = self.side(x, g)
        tol = self.on_gamma * abs(x[2]) * self.h / self._t3
        if held_on_gamma > tol and abs(self.clip_u(x[0], -math.copysign(self.u_max, F))) < 0.01 * self.u_max:
            tol = held_on_gamma
        if near_on_gamma > tol and abs(F) <= near_on_gamma and abs(x[2]) > self.finite_near_moving * self.r \
                and self.lqr_action(
                x, g, self.finite_near_scale * self.finite_lqr_scale,
                self.finite_near_scale * self.finite_lqr_cap) is not None:
            tol = near_on_gamma
        if abs(F) <= tol:
            return self.contract(x, g), "contract"          # on Γ: follow it
        ue = -math.copysign(self.u_max, F)
        d = g["d"]
        cands = [self.clip_u(x[0], ue)]          # u_e now; 0 and −u_e only if the test needs them
        xe = self.step(x, cands[0], d)
        ur = self.rollback_sign(xe, g)
        if ur == ue or ur == 0.0:
            return cands[0], "expand"
        gs = [self.side(self.rollback(xe, ur, g), g)]
        if _sgn(gs[0]) == _sgn(F):
            return cands[0], "expand"
        cands += [self.clip_u(x[0], 0.0), self.clip_u(x[0], -ue)]
        for k in (1, 2):
            xe_k = self.step(x, cands[k], d)
            gs.append(self.side(self.rollback(xe_k, -ue, g), g))
            if _sgn(gs[k]) == _sgn(F) or gs[k] == 0.0:
                lam = gs[k] / (gs[k] - gs[k - 1])
                return cands[k] + lam * (cands[k - 1] - cands[k]), "switch"
        return self.contract(x, g, -ue), "contract"

    def contract(self, x: np.ndarray, g: dict, ur: float | None = None) -> float:
        """Rollback/contraction in the x_1x_2 plane (the TMS analogue of the TI's Γ_01 law).

        u_r (given: −u_e after an expansion decision; else (10.29)–(10.31) at the state); the u in [u_r, −u_r] (clipped to the x_0
        limit) whose one-step prediction lands on the contraction circle through x^ss
        (centre (−k_d d/ω_c, −k_u u_r/ω_c), radius r), found by bisection; u_r if none does.
        On that circle within one period of x^ss, the fraction of −u_r that ends there.
        """
        w, um, d = self._w, self.u_max, g["d"]
        if ur is None:
            ur = self.rollback_sign(x, g)
        if ur == 0.0:
            return 0.0
        s = -math.copysign(1.0, ur)
        c1, c2 = g["x1ss"], self._ku * s * um / w

        def phi(u):
            xe = self.step(x, u, d)
            return (xe[1] - c1) ** 2 + (xe[2] - c2) ** 2 - self.r ** 2

        u_a, u_b = self.clip_u(x[0], ur), self.clip_u(x[0], -ur)
        f_a, f_b = phi(u_a), phi(u_b)
        a, b = x[1] - c1, x[2] - c2
        if abs(a * a + b * b - self.r ** 2) <= 0.5 * abs(f_a - f_b):
            # on the contraction circle (to within what one period can correct), and on its
            # last arc: the turn still to go to x^ss = (c1, 0) (counter-clockwise) is the time
            # x_0 needs to reach x_0^ss with s·û.  Follow it, stopping at x^ss.
            t_go = ((math.atan2(-c2, 0.0) - math.atan2(b, a)) % (2 * math.pi)) / w
            t_x0 = s * (g["x0ss"] - x[0]) * self._t0 / um
            if abs(t_go - t_x0) <= 2 * self.h:
                return self.clip_u(x[0], s * um * min(t_go / self.h, 1.0))
        if f_a == 0.0 or f_a * f_b > 0:
            return u_a
        for _ in range(30):
            u_m = 0.5 * (u_a + u_b)
            f_m = phi(u_m)
            if f_m * f_a > 0:
                u_a, f_a = u_m, f_m
            else:
                u_b = u_m
        return 0.5 * (u_a + u_b)

    def lattice_limits(self, x0: float) -> tuple[float, float]:
        """Finite steps move x_0 by δ = hû/τ_0: the lattice levels x_0 + jδ nearest inside ±x̂_0."""
        dl = self.h * self.u_max / self._t0
        up = math.floor((self.x0_max - x0) / dl + 1e-9)
        down = math.floor((self.x0_max + x0) / dl + 1e-9)
        return x0 - (down + 1e-7) * dl, x0 + (up + 1e-7) * dl

    def hold_exit(self, x: tuple[float, ...], g: dict) -> int | None:
        """Finite actuation: the level index (0: −û, 2: +û) of the descent from a held lattice
        limit toward x_0^ss, or None (see :attr:`finite_exit_window`).

        The descent with u_s = sgn(x_0^ss − x_0)û rotates (x_1, x_2) counter-clockwise about
        C_s = (x_1^ss, k_u u_s/ω_c) for φ = ω_c τ_0|x_0^ss − x_0|/û; it ends at x^ss = C_0 =
        (x_1^ss, 0) when it starts at P* = C_s + R(−φ)(C_0 − C_s).  The hold (u = 0) rotates
        about C_0; the descent starts at its closest pass to P*, and once started runs until
        x_0 is within half a lattice step of x_0^ss.
        """
        um, dl = self.u_max, self.h * self.u_max / self._t0
        gap = g["x0ss"] - x[0]
        if self.descending:
            if self.descending * gap > 0.5 * dl:
                return 2 if self.descending > 0 else 0
            self.descending = 0.0
        held = min(abs(x[0] - self.hi), abs(x[0] - self.lo)) < 1e-6 * self.x0_max
        if not held or abs(gap) <= 0.5 * dl or self.in_lqr:
            return None
        s, w = math.copysign(1.0, gap), self._w
        cy = self._ku * s * um / w
        phi = w * abs(gap) * self._t0 / um
        px, py = g["x1ss"] - math.sin(phi) * cy, cy - math.cos(phi) * cy      # P*
        d_now = math.hypot(x[1] - px, x[2] - py)
        if d_now > self.finite_exit_window * self.r:
            return None
        nxt = self.response(x, 0.0, self.h, g["d"])
        if math.hypot(nxt[1] - px, nxt[2] - py) < d_now:
            return None                                  # closer still after one more hold step
        self.descending = s
        return 2 if s > 0 else 0

    def finite(self, x, g: dict) -> tuple[int, str]:
        x = (float(x[0]), float(x[1]), float(x[2]), float(x[3]))
        um, dl = self.u_max, self.h * self.u_max / self._t0
        self.lo, self.hi = self.lattice_limits(x[0])
        g = self.targets(g["x3"], g["d"])
        allowed = [k for k, u in enumerate((-um, 0.0, um))
                   if self.lo <= x[0] + self.h * u / self._t0 <= self.hi] or [1]
        exit_level = self.hold_exit(x, g)
        if exit_level is not None:
            return exit_level, "descend"
        u_lqr = self.lqr_action(x, g, self.finite_lqr_scale, self.finite_lqr_cap)
        if u_lqr is not None and not self.in_lqr and abs(x[2]) > self.finite_lqr_moving * self.r \
                and self.lqr_action(x, g, self.finite_lqr_scale / self.finite_lqr_inner,
                                    self.finite_lqr_cap / self.finite_lqr_inner) is None:
            u_lqr = None                    # a fast terminal arc: the contraction finishes it
        self.in_lqr = u_lqr is not None
        if u_lqr is not None:
            # first-order sigma-delta modulation of the continuous LQR value: the applied
            # levels average to it, so the mean x_0 reaches x_0^ss between two lattice levels
            want = u_lqr + self.sd_error
            k = 1 if abs(want) <= 0.5 * um else (2 if want > 0 else 0)
            if k not in allowed:
                k = 1
            self.sd_error = min(max(want - (k - 1) * um, -um), um)
            return k, "lqr"
        self.sd_error = 0.0
        u, stage = self.control(x, g, lqr=False, held_on_gamma=self.finite_held_on_gamma,
                                near_on_gamma=self.finite_near_on_gamma)
        k = 1 if abs(u) <= 0.5 * um else (2 if u > 0 else 0)
        return (k if k in allowed else 1), stage


class TwoMassSQTOC(AbstractPolicy):
    """SQTOC for ``qtoc/AbstractTwoMass-v0`` (§10.3), continuous or finite actuation.

    Observes x_0 … x_3, x_3*, d; acts with u/û (continuous) or the index of {−û, 0, +û}.
    """

    name = "sqtoc"

    def __init__(self, env) -> None:
        super().__init__(env)
        self.tm = TwoMassModel(self.model.params, self.model.u_max, self.model.h)
        self.last_stage = ""

    def reset(self) -> None:
        super().reset()
        self.tm.reset()

    def state(self, obs) -> tuple[np.ndarray, dict]:
        o = self.model.decode(obs)
        x = np.array([o["x0"], o["x1"], o["x2"], o["x3"]])
        return x, self.tm.targets(o["x3_ref"], o["d"])

    def advance(self, x, u: float):
        x, g = x
        return np.array(self.tm.step(x, u, g["d"])), g

    def decide(self, x):
        x, g = x
        if self.model.actuation == "finite":
            k, self.last_stage = self.tm.finite(x, g)
            return k
        u, self.last_stage = self.tm.control(x, g)
        return np.array([u / self.tm.u_max], dtype=np.float32)


register("sqtoc", TwoMassSQTOC, envs=("qtoc/AbstractTwoMass-v0",),
         description="abstract two-mass SQTOC (§10.3, corrected Γ_23 and rollback) with LQR hand-over")
