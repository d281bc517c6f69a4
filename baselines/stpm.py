"""Time-optimal reference solver: the switching-time parametrisation (STPM, §3.3.2).

For an abstract system — double integrator (5.11), triple integrator (9.1)/(9.6) or the
abstract two-mass system (10.11), with a constant load/disturbance ``d`` — the
minimum-time bang-bang input from an initial state to a target is found by fixing an
actuation sequence ``u_1 … u_m`` (±û and the u = 0 segments that active state
constraints need, thesis-notes §3.3.2 [NOTE]) and minimising the sum of the segment durations
with scipy's COBYLA (3.30)–(3.37).  Propagation is exact: piecewise polynomials for the
integrator chains ((5.3)/(9.14) corrected, erratum 23) and the closed-form oscillator
response (10.16)–(10.20) for the two-mass system, with x_3 integrated directly.

COBYLA is local and can return infeasible iterates (thesis-notes §3.3.2): every run is checked
(``success``, ``maxcv``) and the result is re-simulated densely against the limits and the
target ball; several sequences and initial guesses are tried, and the shortest feasible
result wins.  For rest-to-rest moves of the integrator chains the initial guess is the
analytic S-curve (:func:`ti_rest_to_rest`), which is already optimal.

:func:`discrete_minimum_time` is an independent second solver for the cross-checks: the
smallest horizon N for which a sampled input u_k ∈ [−û, û] (exact ZOH discretisation by
the matrix exponential) reaches the target, found by linear-programming feasibility
(``scipy.optimize.linprog``) and bisection on N.

Units follow the systems' parameters (for the thesis presets: x_0 = T_e [N m], x_1 = ω_r
[rad/s el.], x_2 = θ_r [rad el.] for the TI; x = [T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s]
for the two-mass system); times in seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np
from scipy.linalg import expm
from scipy.optimize import linprog, minimize

from qtoc_envs.physics import exact_response
from qtoc_envs.physics import steady_state as physics_steady_state
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import AbstractTwoMassParams, DIParams, TIParams, abstract_preset

SYSTEMS = ("di", "ti", "two_mass")


# ----------------------------------------------------------------------------- exact step responses
def chain_response(x: np.ndarray, u: float, t, d: float, p) -> np.ndarray:
    """Exact response of the DI/TI chain to a constant ``u`` over times ``t`` (scalar or array):
    :func:`qtoc_envs.physics.exact_response.chain_response`, (5.3)/(5.5) and (9.14) corrected
    (errata 10 and 23), with the load d. Returns shape (n,) for scalar t, (len(t), n) otherwise.
    """
    t = np.asarray(t, dtype=np.float64)
    ti = len(x) == 3
    out = exact_response.PY.chain_response(x[0], x[1], x[2] if ti else None, u, t, d, p.tau0, p.tau1,
                                           p.tau2 if ti else None)
    return np.stack(out, axis=-1)


def two_mass_response(x: np.ndarray, u: float, t, d: float, p: AbstractTwoMassParams) -> np.ndarray:
    """Exact response of (10.11) to a constant ``u`` over times ``t`` (scalar or array):
    :func:`qtoc_envs.physics.exact_response.two_mass_response`, (10.16)–(10.20).
    Returns shape (4,) for scalar t, (len(t), 4) otherwise."""
    t = np.asarray(t, dtype=np.float64)
    w = p.omega_c
    out = exact_response.PY.two_mass_response(x[0], x[1], x[2], x[3], u, t, np.cos(w * t), np.sin(w * t), d,
                                              p.tau0, p.tau3, w, p.k_u, p.k_d)
    return np.stack(out, axis=-1)


# ----------------------------------------------------------------------------- problem description
@dataclass(frozen=True)
class Problem:
    """A minimum-time problem: system, its parameters, load ``d``, start ``x0`` and target state."""

    system: str
    params: object
    d: float
    x0: tuple
    target: tuple
    #: (lo, hi) of x_0 when not the parameters' symmetric ±x̂_0 (e.g. the lattice levels a
    #: finite actuation can hold).
    limits: tuple | None = None

    @property
    def n(self) -> int:
        return len(self.x0)

    def response(self, x, u, t):
        if self.system == "two_mass":
            return two_mass_response(np.asarray(x), u, t, self.d, self.params)
        return chain_response(np.asarray(x), u, t, self.d, self.params)

    @property
    def u_max(self) -> float:
        return self.params.u_max

    @property
    def x0_limits(self) -> tuple[float, float]:
        if self.limits is not None:
            return self.limits
        return -self.params.x0_max, self.params.x0_max

    @property
    def x1_max(self) -> float | None:
        return self.params.x1_max if self.system == "ti" else None

    @property
    def target_states(self) -> tuple[int, ...]:
        """Indices constrained at the end (two-mass: x_1 follows from the invariant)."""
        return (0, 2, 3) if self.system == "two_mass" else tuple(range(self.n))


def _system_of(system) -> tuple[str, object]:
    if isinstance(system, str):
        if system not in SYSTEMS:
            raise ValueError(f"system: expected one of {SYSTEMS} or a params object, got {system!r}")
        return system, abstract_preset(system, "continuous")
    if isinstance(system, TIParams):
        return "ti", system
    if isinstance(system, DIParams):
        return "di", system
    if isinstance(system, AbstractTwoMassParams):
        return "two_mass", system
    raise ValueError(f"system: expected one of {SYSTEMS} or DIParams/TIParams/AbstractTwoMassParams, "
                     f"got {type(system).__name__}")


def steady_state(system: str, params, reference: float, d: float = 0.0) -> np.ndarray:
    """Steady state for a reference of the controlled state: DI (d, x_1*), TI (d, 0, x_2*),
    two-mass (10.14) x^ss = [σx_3* − (σ−1)d, −k_d d/ω_c, 0, x_3*]."""
    if system == "di":
        return np.array([d, reference])
    if system == "ti":
        return np.array([d, 0.0, reference])
    return np.array(physics_steady_state.PY.two_mass_steady_state(params.sigma, params.k_d, params.omega_c, reference, d))


def make_problem(system, x0, target, d: float = 0.0, x0_limits: tuple[float, float] | None = None) -> Problem:
    """Build a :class:`Problem`; ``target`` is the controlled state's reference (float) or a full
    state; ``x0_limits`` (lo, hi) replaces ±x̂_0 (within it, lo < hi)."""
    name, p = _system_of(system)
    n = {"di": 2, "ti": 3, "two_mass": 4}[name]
    x = np.asarray(x0, dtype=np.float64).reshape(-1)
    if x.size != n or not np.all(np.isfinite(x)):
        raise ValueError(f"x0: expected {n} finite numbers for {name}, got {x0!r}")
    if not math.isfinite(float(d)):
        raise ValueError(f"d: expected a finite number, got {d!r}")
    tgt = np.asarray(target, dtype=np.float64).reshape(-1)
    if tgt.size == 1:
        tgt = steady_state(name, p, float(tgt[0]), float(d))
    if tgt.size != n or not np.all(np.isfinite(tgt)):
        raise ValueError(f"target: expected a float or {n} finite numbers, got {target!r}")
    if name == "two_mass":      # complete x_1 from the invariant x_1 = k_1(x_0 − σx_3)
        x = x.copy()
        x[1] = p.k1 * (x[0] - p.sigma * x[3])
    if x0_limits is not None:
        lo, hi = (float(v) for v in x0_limits)
        if not (math.isfinite(lo) and math.isfinite(hi) and -p.x0_max <= lo < hi <= p.x0_max):
            raise ValueError(f"x0_limits: expected finite (lo, hi) with -{p.x0_max} <= lo < hi <= {p.x0_max}, "
                             f"got {x0_limits!r}")
        x0_limits = (lo, hi)
    return Problem(name, p, float(d), tuple(x), tuple(tgt), x0_limits)


# ----------------------------------------------------------------------------- results
@dataclass
class STPMResult:
    """Result of :func:`solve`.

    Attributes:
        time: minimum time [s] (``inf`` if no feasible solution was found).
        sequence: actuation per segment (in units of û: −1, 0, +1).
        durations: segment durations [s]; switching_times: their cumulative sums.
        t, x: sampled trajectory (times (M,), states (M, n)).
        feasible: the dense re-simulation met the limits and the target ball.
        maxcv: COBYLA's constraint violation of the returned run; runs: runs tried.
    """

    time: float
    sequence: tuple
    durations: np.ndarray
    t: np.ndarray
    x: np.ndarray
    feasible: bool
    maxcv: float
    runs: int = 0
    problem: Problem | None = field(default=None, repr=False)

    @property
    def switching_times(self) -> np.ndarray:
        return np.cumsum(self.durations)

    def band_time(self, index: int, reference: float, band: float) -> float:
        """Time-to-target of the optimal trajectory for a band: :func:`settle_time` of state
        ``index`` about ``reference`` (the trajectory rests at the target afterwards)."""
        return settle_time(self.t, self.x[:, index] - reference, band)


def settle_time(t: np.ndarray, err: np.ndarray, band: float) -> float:
    """First time after which |err| stays within ``band``: t at the sample after the last
    one outside (0 if none is; ``inf`` if the last sample is outside)."""
    out = np.nonzero(np.abs(np.asarray(err)) > band)[0]
    if len(out) == 0:
        return 0.0
    if out[-1] + 1 >= len(t):
        return math.inf
    return float(t[out[-1] + 1])


# ----------------------------------------------------------------------------- scaling and guesses
def _scales(pr: Problem, T: float) -> np.ndarray:
    """Per-state scales for the constraint normalisation (a trajectory of length T)."""
    p = pr.params
    x0s = p.x0_max
    if pr.system == "two_mass":
        return np.array([x0s, p.k1 * x0s, p.tau3 * x0s / T, x0s])
    s = [x0s, x0s * T / p.tau1]
    if pr.system == "ti":
        s.append(x0s * T * T / (p.tau1 * p.tau2))
    return np.array(s)


def _phase(v: float, lim: float, a: float, tau1: float) -> tuple[float, float]:
    """Fastest x_1 change by ``v`` with x_0 rising at rate ``a`` and |e_0| ≤ lim: (ramp, hold)."""
    if v * tau1 * a <= lim * lim:
        return math.sqrt(v * tau1 * a) / a, 0.0
    return lim / a, v * tau1 / lim - lim / a


def ti_rest_to_rest(p: TIParams, distance: float, d: float = 0.0) -> tuple[float, list[float], int]:
    """Analytic rest-to-rest S-curve of the TI (x_0 = d, x_1 = 0 at both ends).

    Moves x_2 by ``distance`` with |x_0| ≤ x̂_0 (so e_0 ∈ [−x̂_0 − d, x̂_0 − d]) and
    |x_1| ≤ x̂_1: ramp, hold, ramp (acceleration), cruise, ramp, hold, ramp (deceleration).
    Returns (time, the seven durations for the sequence s·[+,0,−,0,−,0,+], s).
    """
    s = 1 if distance >= 0 else -1
    a = p.u_max / p.tau0
    lim_acc = p.x0_max - s * d
    lim_dec = p.x0_max + s * d
    target = abs(distance) * p.tau2

    def plan(v):
        r1, h1 = _phase(v, lim_acc, a, p.tau1)
        r2, h2 = _phase(v, lim_dec, a, p.tau1)
        return r1, h1, r2, h2, v * (2 * r1 + h1 + 2 * r2 + h2) / 2

    if target == 0:
        return 0.0, [0.0] * 7, s
    if lim_acc <= 0 or lim_dec <= 0:
        raise ValueError(f"d: |d| = {abs(d)} leaves no torque margin below x̂_0 = {p.x0_max}")
    vmax = p.x1_max
    r1, h1, r2, h2, dist = plan(vmax)
    cruise = 0.0
    if dist < target:
        cruise = (target - dist) / vmax
    else:
        lo, hi = 0.0, vmax
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if plan(mid)[4] < target:
                lo = mid
            else:
                hi = mid
        r1, h1, r2, h2, _ = plan(hi)
    durs = [r1, h1, r1, cruise, r2, h2, r2]
    return float(sum(durs)), durs, s


def _templates(pr: Problem) -> list[tuple[tuple, list[float], bool]]:
    """Candidates (sequence, initial durations, structured) for COBYLA; structured guesses
    (analytic or root-solved for the expected switching structure) come first."""
    x, tgt = np.asarray(pr.x0), np.asarray(pr.target)
    out: list[tuple[tuple, list[float]]] = []
    p = pr.params
    if pr.system == "ti":
        dist = tgt[2] - x[2]
        at_rest = abs(x[0] - pr.d) < 1e-12 * p.x0_max and x[1] == 0 and abs(tgt[0] - pr.d) < 1e-12 \
            and tgt[1] == 0
        T, durs, s = ti_rest_to_rest(p, dist if dist != 0 else 1e-9, pr.d)
        seq = tuple(s * np.array([1, 0, -1, 0, -1, 0, 1]))
        out.append((seq, durs, at_rest))
        if not at_rest:
            for sg in (1, -1):
                base = tuple(sg * np.array([1, 0, -1, 0, -1, 0, 1]))
                for scale in (0.5, 1.0, 2.0):
                    out.append((base, [max(T, 1e-4) * scale / 7] * 7, False))
                    out.append(((-sg,) + base, [max(T, 1e-4) * scale / 8] * 8, False))
        return out
    if pr.system == "di":
        T = di_minimum_time(p, x, tgt[1], pr.d)
        for sg in (1, -1):
            out.append(((sg, 0, -sg), [T / 3] * 3, False))
            out.append(((sg, 0, -sg), [T / 6, T / 2, T / 3], False))
        return out
    out += _two_mass_guesses(pr)
    # generic fallbacks: a time scale from the torque ramp and the step
    dx3 = abs(tgt[3] - x[3]) + abs(tgt[0] - x[0]) / p.sigma
    T0 = p.tau0 * p.x0_max / p.u_max
    for sg in (1, -1):
        base = tuple(sg * np.array([1, 0, -1, 0, 1, 0, -1]))
        for k in (0.5, 2.0):
            T = T0 * (1 + k * dx3 / p.x0_max) * 2
            out.append((base, [T * w for w in (0.15, 0.3, 0.2, 0.05, 0.15, 0.1, 0.05)], False))
    return out


def _two_mass_guesses(pr: Problem) -> list[tuple[tuple, list[float], bool]]:
    """Structured guesses for the two-mass system, by a small root solve on the terminal conditions.

    Saturated (thesis Fig 10.3: expansion, rollback, contraction): s·[+, 0, −, 0, +] with the
    ramps fixed by the x_0 levels (to s·x̂_0, to −s·x̂_0, to x_0*) and the two holds solving
    x_2(T) = 0, x_3(T) = x_3*.  Unsaturated: s·[+, −, +] with three ramps solving x_0, x_2, x_3.
    """
    from scipy.optimize import least_squares

    p = pr.params
    x, tgt = np.asarray(pr.x0), np.asarray(pr.target)
    a = p.u_max / p.tau0
    s = 1.0 if tgt[3] >= x[3] else -1.0
    T0 = p.tau0 * p.x0_max / p.u_max
    sc = np.array([p.x0_max, 1.0, p.tau3 * p.x0_max / T0, p.x0_max])
    out = []

    def resid(seq, durs):
        xf = _ends(pr, seq, durs)[-1]
        return np.array([(xf[j] - tgt[j]) / sc[j] for j in pr.target_states])

    r1 = abs(s * p.x0_max - x[0]) / a
    r2 = 2 * p.x0_max / a
    r3 = abs(tgt[0] + s * p.x0_max) / a
    seq5 = tuple(int(v) for v in s * np.array([1, 0, -1, 0, 1]))
    for h0 in ((4 * T0, T0), (T0, T0 / 4), (10 * T0, 2 * T0)):
        sol = least_squares(lambda hh: resid(seq5, [r1, hh[0], r2, hh[1], r3])[1:], np.array(h0),
                            bounds=([0, 0], [np.inf, np.inf]), x_scale=T0)
        if sol.cost < 1e-10:
            out.append((seq5, [r1, sol.x[0], r2, sol.x[1], r3], True))
            break
    seq3 = tuple(int(v) for v in s * np.array([1, -1, 1]))
    for g in ((T0, T0, T0), (0.3 * T0, 0.4 * T0, 0.2 * T0)):
        sol = least_squares(lambda tt: resid(seq3, tt), np.array(g), bounds=([0] * 3, [np.inf] * 3),
                            x_scale=T0)
        if sol.cost < 1e-10:
            out.append((seq3, list(sol.x), True))
            break
    return out


# ----------------------------------------------------------------------------- one COBYLA run
def _ends(pr: Problem, seq, durs) -> list[np.ndarray]:
    x = np.asarray(pr.x0)
    ends = [x]
    for u, dt in zip(seq, durs):
        x = pr.response(x, u * pr.u_max, max(dt, 0.0))
        ends.append(x)
    return ends


def _constraints(pr: Problem, seq, durs, scales, tol) -> np.ndarray:
    """COBYLA constraints (≥ 0): the target ball (two per constrained state) and, per segment,
    the worst margin of the path limits at its end (x_0 is linear within a segment) and,
    for the TI, of |x_1| ≤ x̂_1 at its end and at its interior extremum (where e_0 = 0)."""
    ends = _ends(pr, seq, durs)
    lo, hi = pr.x0_limits
    c = []
    xf, tgt = ends[-1], np.asarray(pr.target)
    for j in pr.target_states:
        err = (xf[j] - tgt[j]) / scales[j]
        c += [tol - err, tol + err]
    x1m = pr.x1_max
    for k, (u, dt) in enumerate(zip(seq, durs)):
        xe = ends[k + 1]
        margin = min(hi - xe[0], xe[0] - lo) / scales[0]
        if x1m is not None:
            margin = min(margin, (x1m - abs(xe[1])) / scales[1])
            if u != 0:          # interior extremum of x_1 where e_0 crosses zero
                tz = -(ends[k][0] - pr.d) * pr.params.tau0 / (u * pr.u_max)
                if 0 < tz < max(dt, 0.0):
                    v = pr.response(ends[k], u * pr.u_max, tz)[1]
                    margin = min(margin, (x1m - abs(v)) / scales[1])
        c.append(margin)
    return np.array(c)


def _dense(pr: Problem, seq, durs, per_segment: int = 60) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(pr.x0)
    ts, xs = [np.array([0.0])], [x[None, :]]
    t0 = 0.0
    for u, dt in zip(seq, durs):
        dt = max(dt, 0.0)
        if dt > 0:
            tau = np.linspace(0.0, dt, per_segment + 1)[1:]
            traj = pr.response(x, u * pr.u_max, tau)
            ts.append(t0 + tau)
            xs.append(traj)
            x = traj[-1]
            t0 += dt
    return np.concatenate(ts), np.concatenate(xs)


def _check(pr: Problem, seq, durs, scales, tol, slack: float = 1e-6) -> bool:
    t, x = _dense(pr, seq, durs)
    lo, hi = pr.x0_limits
    m = slack * scales[0]
    if np.any(x[:, 0] > hi + m) or np.any(x[:, 0] < lo - m):
        return False
    if pr.x1_max is not None and np.any(np.abs(x[:, 1]) > pr.x1_max + slack * scales[1]):
        return False
    tgt = np.asarray(pr.target)
    err = np.abs(x[-1] - tgt) / scales
    return bool(np.all(err[list(pr.target_states)] <= tol + slack))


def _run(pr: Problem, seq, guess, tol, maxiter, rhobeg: float = 0.05):
    T = max(sum(guess), 1e-9)
    scales = _scales(pr, T)
    cons = {"type": "ineq", "fun": lambda z: _constraints(pr, seq, z * T, scales, tol)}
    res = minimize(lambda z: float(np.sum(z)), np.asarray(guess) / T, method="COBYLA",
                   constraints=[cons], bounds=[(0.0, None)] * len(seq),
                   options={"rhobeg": rhobeg, "maxiter": maxiter, "tol": 1e-9})
    durs = np.maximum(res.x, 0.0) * T
    maxcv = float(getattr(res, "maxcv", 0.0) or 0.0)
    ok = bool(res.success or maxcv < 1e-8) and maxcv < 1e-6 and _check(pr, seq, durs, scales, tol)
    return durs, ok, maxcv


def solve(system, x0, target, d: float = 0.0, *, tol: float = 1e-5, maxiter: int = 4000,
          max_runs: int | None = None, x0_limits: tuple[float, float] | None = None) -> STPMResult:
    """Minimum-time bang-bang solution from ``x0`` to ``target`` (STPM + COBYLA, §3.3.2).

    Args:
        system: ``"di"``, ``"ti"``, ``"two_mass"`` (the continuous-actuation presets) or a
            DIParams/TIParams/AbstractTwoMassParams with its limits.
        x0: initial state. target: the controlled state's reference (x_1*, x_2* or x_3*,
            giving the steady state for load ``d``) or a full target state.
        d: constant load/disturbance. tol: half-width of the target ball per state, in the
            solver's state scales (x̂_0 for x_0; the state change a trajectory of the
            solution's length makes at x̂_0 for the others).
        x0_limits: (lo, hi) of x_0 instead of ±x̂_0, e.g. the lattice levels a finite actuation
            can hold (the solver's guesses and scales still use x̂_0).
    """
    pr = make_problem(system, x0, target, d, x0_limits)
    if np.allclose(pr.x0, pr.target, rtol=0, atol=1e-12):
        t = np.array([0.0])
        return STPMResult(0.0, (), np.zeros(0), t, np.asarray(pr.x0)[None, :], True, 0.0, 0, pr)
    lo, hi = pr.x0_limits
    if not lo <= pr.x0[0] <= hi:
        raise ValueError(f"x0: x_0 = {pr.x0[0]} is outside its limits [{lo}, {hi}]")
    best = None
    runs = 0
    found_structured = False
    for seq, guess, structured in _templates(pr)[:max_runs]:
        if found_structured and not structured:
            break       # a structured guess converged: the generic restarts are not needed
        runs += 1
        durs, ok, maxcv = _run(pr, seq, guess, tol, maxiter, 2e-3 if structured else 0.05)
        if ok and (best is None or durs.sum() < best[1].sum()):
            best = (seq, durs, maxcv)
        found_structured = found_structured or (ok and structured)
    if best is None:
        return STPMResult(math.inf, (), np.zeros(0), np.zeros(0), np.zeros((0, pr.n)), False, math.nan, runs, pr)
    seq, durs, maxcv = best
    t, x = _dense(pr, seq, durs)
    return STPMResult(float(durs.sum()), tuple(int(s) for s in seq), durs, t, x, True, maxcv, runs, pr)


@lru_cache(maxsize=4096)
def _cached_time(system, x0: tuple, target: tuple, d: float) -> float:
    return solve(system, x0, target, d).time


def minimum_time(system, x0, target, d: float = 0.0) -> float:
    """Minimum time [s] from ``x0`` to ``target`` (see :func:`solve`); cached.

    ``system``: ``"di"``, ``"ti"``, ``"two_mass"`` (continuous-actuation presets) or a params
    object (e.g. ``env.unwrapped.core.params`` of an abstract env, whose û follows its actuation).
    Returns ``inf`` if no feasible solution was found.
    """
    key_sys = system if isinstance(system, str) else system      # frozen dataclasses are hashable
    x0t = tuple(float(v) for v in np.asarray(x0, dtype=np.float64).reshape(-1))
    tg = tuple(float(v) for v in np.asarray(target, dtype=np.float64).reshape(-1))
    return _cached_time(key_sys, x0t, tg, float(d))


# ----------------------------------------------------------------------------- LP cross-check
def linear_model(params) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time matrices (A, B, E) of an abstract system, ẋ = A x + B u + E d.

    ``params``: DIParams (5.11), TIParams (9.1) or AbstractTwoMassParams (10.11).
    """
    system, p = _system_of(params)
    if system == "two_mass":
        A = np.array([[0, 0, 0, 0], [0, 0, -p.omega_c, 0], [0, p.omega_c, 0, 0], [0, 0, 1 / p.tau3, 0.0]])
        B = np.array([1 / p.tau0, p.k_u, 0, 0])
        E = np.array([0, 0, p.k_d, 0.0])
        return A, B, E
    n = 2 if system == "di" else 3
    A = np.zeros((n, n))
    A[1, 0] = 1 / p.tau1
    B = np.zeros(n)
    B[0] = 1 / p.tau0
    E = np.zeros(n)
    E[1] = -1 / p.tau1
    if n == 3:
        A[2, 1] = 1 / p.tau2
    return A, B, E


def zoh(A: np.ndarray, B: np.ndarray, E: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``h`` [s] (matrix exponential of the augmented
    system): x_{k+1} = Ad x_k + Bd u_k + Ed d_k for u, d constant over the period."""
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A
    M[:n, n] = B
    M[:n, n + 1] = E
    Md = expm(M * h)
    return Md[:n, :n], Md[:n, n], Md[:n, n + 1]


def discrete_minimum_time(system, x0, target, d: float = 0.0, *, h: float, tol: float = 1e-5,
                          n_max: int = 20000) -> tuple[float, int]:
    """Independent bound: smallest N with a sampled u_k ∈ [−û, û] (exact ZOH by ``expm``)
    that meets the target ball after N steps and the x_0 (and TI x_1) limits at every sample.

    Returns (N·h, N).  Feasibility by ``scipy.optimize.linprog`` (HiGHS), bisection on N.
    ``tol`` is in the same state scales as :func:`solve`.
    """
    pr = make_problem(system, x0, target, d)
    Ad, Bd, Ed = zoh(*linear_model(pr.params), h)
    n = pr.n
    um = pr.u_max
    x_init, tgt = np.asarray(pr.x0), np.asarray(pr.target)
    lo, hi = pr.x0_limits

    def feasible(N: int) -> bool:
        scales = _scales(pr, N * h)
        # x_k = Ad^k x0 + Σ_{j<k} Ad^{k−1−j}(Bd u_j + Ed d); rows for k = 1..N
        free = np.zeros((N, n))
        G = np.zeros((N, n, N))
        powers = [np.eye(n)]
        for _ in range(N):
            powers.append(Ad @ powers[-1])
        AB = np.array([P @ Bd for P in powers[:N]])          # Ad^i Bd
        xf = x_init.copy()
        for k in range(N):
            xf = Ad @ xf + Ed * pr.d
            free[k] = xf
            for j in range(k + 1):
                G[k, :, j] = AB[k - j]
        G *= um                                               # variables v_j = u_j/û ∈ [−1, 1]
        rows, rhs = [], []
        for j in pr.target_states:
            band = tol * scales[j]
            rows += [G[-1, j], -G[-1, j]]
            rhs += [tgt[j] + band - free[-1, j], -(tgt[j] - band - free[-1, j])]
        rows += list(G[:, 0, :]) + list(-G[:, 0, :])
        rhs += list(hi - free[:, 0]) + list(free[:, 0] - lo)
        if pr.x1_max is not None:
            rows += list(G[:, 1, :]) + list(-G[:, 1, :])
            rhs += list(pr.x1_max - free[:, 1]) + list(pr.x1_max + free[:, 1])
        res = linprog(np.zeros(N), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=[(-1, 1)] * N,
                      method="highs")
        return res.status == 0

    N_hi = 4
    while not feasible(N_hi):
        N_hi *= 2
        if N_hi > n_max:
            raise ValueError(f"target not reachable within {n_max} steps of h = {h}")
    N_hi = bisect_least(feasible, N_hi // 2 if N_hi > 4 else 0, N_hi)
    return N_hi * h, N_hi


def bisect_least(feasible: Callable[[int], bool], lo: int, hi: int) -> int:
    """Bisection for the least feasible horizon in (lo, hi], given ``feasible(hi)`` and a
    monotone ``feasible`` (feasible at N implies feasible at every larger N)."""
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi
