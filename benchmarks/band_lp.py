"""Certified band-to-band minimum times of the abstract models: LP feasibility at the env's h.

The question is the metric's own (``benchmarks.metrics``): the least sample index N such that
some input sequence u_0 … u_{n−1} with |u_k| ≤ û (the convex hull of the finite set
{−û, 0, +û}, so the bound holds for both actuations), with the model's state limits at every
sample k ≥ 1, keeps the controlled error inside the band at every sample k = N … n, n the
case's last sample (``t_target = N h``). The abstract systems are linear,
ẋ = A x + B u + E d (``baselines.stpm.linear_model``), discretised exactly by zero-order hold
(``baselines.stpm.zoh``) with the load d_k of each period as the affine term (a scheduled load
step switches it at the first sample t_k ≥ t_step, as the env does). For a given N the
constraints are linear in the states and inputs, so feasibility is one LP (HiGHS through
``scipy.optimize.linprog``), sparse in the stacked variables (x_0 … x_n, u_0 … u_{n−1}) with
the dynamics as equality rows; feasibility is monotone in N, so a bracket search from an
estimate and bisection find the least feasible N in a few solves.

Certification: the band and the limits are widened by ``RELAX`` (relative) before the
solve, so an LP that HiGHS's tolerances call marginally infeasible at the true minimum is
feasible: the result can only come out lower, never higher, than the exact discrete minimum.
The env integrates each period with RK4, which is exact for the integrator chains (DI, TI)
and differs from the matrix exponential of the two-mass oscillator by O((ω_c h)⁵) ≈ 1e-10
of the state, far inside ``RELAX``.

:func:`rest_time` is a second figure, not a lower bound: the least N at which the model can be
*at rest* (an equilibrium under u = 0 at the load of that period) with the controlled error
inside the band. It is at least the band bound and at most the exact arrival time.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from baselines.stpm import bisect_least, linear_model, zoh
from qtoc_envs import checks

#: Relative widening of the band and of the state limits in the LP (see the module docstring).
RELAX = 1e-6
#: Wall seconds HiGHS's simplex gets per LP before the interior-point method decides it instead:
#: on some infeasible LPs just below the minimum (e.g. the two-mass step at N = 162) the dual
#: simplex stalls for minutes where the interior-point method proves infeasibility in 0.2 s.
SIMPLEX_TIME_LIMIT = 20.0


@dataclass(frozen=True)
class LinearCase:
    """One case of a linear abstract model, in SI units of its states.

    Attributes:
        A, B, E: continuous-time matrices (n, n), (n,), (n,) of ẋ = A x + B u + E d.
        h: sampling period [s]; steps: the case's last sample index n (t_n = n h).
        u_max: input bound û. x_init: the state at t_0 (n,).
        loads: the load d_k of each period (steps,).
        lower, upper: state limits (n,) (±inf where there is none), held at samples k ≥ 1.
        index: the controlled state; reference, band: its reference and band half-width.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    h: float
    steps: int
    u_max: float
    x_init: np.ndarray
    loads: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    index: int
    reference: float
    band: float


def abstract_case(params, x_init, reference: float, band: float, *, h: float, steps: int,
                  load: float = 0.0, load_step: tuple[float, float] | None = None) -> LinearCase:
    """A :class:`LinearCase` of an abstract system's params (DIParams, TIParams,
    AbstractTwoMassParams), its limits |x_0| ≤ x̂_0 (and |x_1| ≤ x̂_1 for the TI); the
    controlled state is the chain's last one (x_1, x_2, x_3)."""
    if isinstance(steps, (bool, np.bool_)):
        raise TypeError(f"steps: expected an integer >= 1, got {steps!r}")
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps: expected a positive integer, got {steps!r}")
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h: expected a positive sampling period [s], got {h!r}")
    if not (math.isfinite(band) and band > 0):
        raise ValueError(f"band: expected a positive half-width, got {band!r}")
    checks.real("reference", reference)
    checks.real("load", load)
    checks.load_step("load_step", load_step)
    A, B, E = linear_model(params)
    n = A.shape[0]
    x = np.asarray(x_init, dtype=float).reshape(-1)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x_init: expected {n} finite numbers, got {x_init!r}")
    upper = np.full(n, np.inf)
    upper[0] = params.x0_max
    if hasattr(params, "x1_max"):
        upper[1] = params.x1_max
    t = np.arange(steps) * h
    loads = np.full(steps, float(load))
    if load_step is not None:
        loads = np.where(t >= load_step[0] - 1e-12, float(load_step[1]), loads)
    return LinearCase(A, B, E, float(h), int(steps), float(params.u_max), x, loads, -upper, upper,
                      n - 1, float(reference), float(band))


def implied_bounds(Ad: np.ndarray, Bd: np.ndarray, Ed: np.ndarray, loads: np.ndarray, bounds: np.ndarray,
                   n: int) -> np.ndarray:
    """``bounds`` ((m + 1)·n + m, 2) of the stacked LP variables (states ξ_0 … ξ_m, inputs
    v_0 … v_{m−1}) with every infinite state bound replaced by a finite one that every feasible
    point satisfies: interval propagation of ξ_{k+1} = Ad ξ_k + Bd v_k + Ed d_k from the box of
    ξ_k and v_k, intersected with the box itself, widened by 1e-9 relative for rounding. The LP
    with these bounds has the same feasible set."""
    out = np.array(bounds, dtype=float)
    m = len(loads)
    st = out[:(m + 1) * n].reshape(m + 1, n, 2)
    v = out[(m + 1) * n:]
    absA = np.abs(Ad)
    for k in range(m):
        c = 0.5 * (st[k, :, 0] + st[k, :, 1])
        r = 0.5 * (st[k, :, 1] - st[k, :, 0])
        vc, vr = 0.5 * (v[k, 0] + v[k, 1]), 0.5 * (v[k, 1] - v[k, 0])
        cn = Ad @ c + Bd * vc + Ed * loads[k]
        rn = absA @ r + np.abs(Bd) * vr
        rn = rn + 1e-9 * (np.abs(cn) + rn) + 1e-300
        st[k + 1, :, 0] = np.maximum(st[k + 1, :, 0], cn - rn)
        st[k + 1, :, 1] = np.minimum(st[k + 1, :, 1], cn + rn)
    return out


def certifies_infeasible(A: sp.spmatrix, b: np.ndarray, bounds: np.ndarray, y: np.ndarray) -> bool:
    """Whether ``y`` is a Farkas certificate that {A z = b, lo ≤ z ≤ hi} (``bounds`` (nz, 2),
    finite) has no solution: for every z in the box yᵀA z ≤ Σ_i max(c_i lo_i, c_i hi_i) with
    c = Aᵀy, so yᵀb above that maximum (by more than the rounding of the sums) rules every z
    out."""
    lo, hi = bounds[:, 0], bounds[:, 1]
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(np.isfinite(y))):
        return False
    c = A.T @ y
    top = np.maximum(c * lo, c * hi)
    gap = float(y @ b) - float(np.sum(top))
    scale = float(np.abs(y) @ np.abs(b)) + float(np.sum(np.abs(top)))
    return gap > 1e-9 * scale


def farkas_certificate(A: sp.spmatrix, b: np.ndarray, bounds: np.ndarray) -> np.ndarray | None:
    """A checked Farkas certificate y (:func:`certifies_infeasible`) that {A z = b, z in the
    finite box ``bounds``} is infeasible, or None: the dual of the phase-one LP min 1ᵀ(p + q),
    A z + p − q = b, z in the box, p, q ≥ 0, whose optimum (> 0 iff infeasible) equals
    yᵀb − max over the box of yᵀA z at its dual solution y, |y| ≤ 1."""
    nr, nz = A.shape
    I = sp.identity(nr, format="csc")
    A1 = sp.hstack([A, I, -I]).tocsc()
    cost = np.r_[np.zeros(nz), np.ones(2 * nr)]
    bnd = np.r_[bounds, np.tile([0.0, np.inf], (2 * nr, 1))]
    for method in ("highs-ipm", "highs"):
        res = linprog(cost, A_eq=A1, b_eq=b, bounds=bnd, method=method)
        if res.status == 0 and res.eqlin is not None:
            y = np.asarray(res.eqlin.marginals, dtype=float)
            for cand in (y, -y):        # whichever sign convention the solver's duals follow
                if certifies_infeasible(A, b, bounds, cand):
                    return cand
    return None


class _LP:
    """The sparse feasibility LP of one case over its first ``horizon`` periods.

    ``feasible(N)`` asks for the band at samples N … horizon (and, with ``rest``, an
    equilibrium at sample N). With ``horizon`` < the case's steps the LP is a relaxation of
    the case's own (fewer constraints), so its infeasibility still proves the case's.
    """

    def __init__(self, c: LinearCase) -> None:
        self.c = c
        Ad, Bd, Ed = zoh(c.A, c.B, c.E, c.h)
        n = c.A.shape[0]
        # per-state scales (states in their own units differ by orders of magnitude)
        ref = np.zeros(n)
        ref[c.index] = c.reference
        fin = np.where(np.isfinite(c.upper), c.upper, 0.0)
        s = np.maximum.reduce([np.abs(c.x_init), np.abs(ref), fin, np.full(n, c.band)])
        s = np.where(s > 0, s, 1.0)
        self.s = s
        self.Ads = Ad * (1 / s)[:, None] * s[None, :]
        self.Bds = Bd * c.u_max / s
        self.Eds = Ed / s
        self.solves = 0
        self.seconds = 0.0
        self.cpu_seconds = 0.0
        #: infeasibility verdicts of the interior-point fallback: how many got a checked Farkas
        #: certificate, and how many were proved by interval propagation alone (:func:`implied_bounds`)
        self.ipm_infeasible = 0
        self.certificates = 0
        self.interval_proofs = 0

    def system(self, N: int, horizon: int, rest: bool = False,
               rest_at_end: bool = False) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray] | None:
        """The LP of :meth:`feasible` as (A_eq, b_eq, bounds (nz, 2)) over the stacked scaled
        states ξ_0 … ξ_m and inputs v_0 … v_{m−1}, or None where the bounds alone contradict."""
        c, s, j, n = self.c, self.s, self.c.index, self.c.A.shape[0]
        m = int(min(max(horizon, N, 1), c.steps))
        if N == 0 and abs(c.x_init[j] - c.reference) > c.band * (1 + RELAX):
            return None
        # rows k = 0 … m−1: ξ_{k+1} − Ads ξ_k − Bds v_k = Eds d_k  (ξ = x/s, v = u/û)
        eye = sp.identity(m * n, format="csr")
        shift = sp.hstack([sp.csr_matrix((m * n, n)), eye])
        prev = sp.hstack([sp.kron(sp.identity(m), sp.csr_matrix(self.Ads)), sp.csr_matrix((m * n, n))])
        inp = sp.kron(sp.identity(m), sp.csr_matrix(self.Bds.reshape(-1, 1)))
        blocks = [sp.hstack([shift - prev, -inp])]
        b_eq = [(c.loads[:m, None] * self.Eds[None, :]).ravel()]
        U, sv, Vt = np.linalg.svd(c.A * s[None, :])
        r = int(np.sum(sv > 1e-12 * sv[0]))
        for at, on in ((N, rest), (m, rest_at_end)):
            if on:      # A x_at + E d_at = 0 (its independent rows): an equilibrium under u = 0
                eq = sp.lil_matrix((r, (m + 1) * n + m))
                eq[:, at * n:(at + 1) * n] = Vt[:r]
                blocks.append(eq.tocsr())
                b_eq.append((U[:, :r].T @ (-c.E * c.loads[min(at, c.steps - 1)])) / sv[:r])
        lo = np.tile(c.lower * (1 + RELAX) / s, (m + 1, 1))
        hi = np.tile(c.upper * (1 + RELAX) / s, (m + 1, 1))
        lo[0] = hi[0] = c.x_init / s
        w = c.band * (1 + RELAX)
        lo[N:, j] = np.maximum(lo[N:, j], (c.reference - w) / s[j])
        hi[N:, j] = np.minimum(hi[N:, j], (c.reference + w) / s[j])
        if np.any(lo > hi):
            return None
        bounds = np.concatenate([np.c_[lo.ravel(), hi.ravel()], np.tile([-1.0, 1.0], (m, 1))])
        return sp.vstack(blocks).tocsc(), np.concatenate(b_eq), bounds

    def feasible(self, N: int, horizon: int, rest: bool = False, rest_at_end: bool = False) -> bool:
        """Band at samples N … horizon; ``rest``: an equilibrium at N; ``rest_at_end``: an
        equilibrium at the horizon (u = 0 then holds the band for ever if the load stays).
        HiGHS's dual simplex decides; where it stalls (``SIMPLEX_TIME_LIMIT``) its interior-point
        method does, and an infeasible verdict of that one must come with a proof (else a
        RuntimeError): a Farkas certificate that :func:`certifies_infeasible` checks, or, where
        interval propagation of the dynamics (:func:`implied_bounds`) leaves some variable an empty
        interval, that propagation itself."""
        lp = self.system(N, horizon, rest, rest_at_end)
        if lp is None:
            return False
        A_eq, b, bounds = lp
        c, n, m = self.c, self.c.A.shape[0], (A_eq.shape[1] - self.c.A.shape[0]) // (self.c.A.shape[0] + 1)
        t0, c0 = time.perf_counter(), time.process_time()
        res = linprog(np.zeros(A_eq.shape[1]), A_eq=A_eq, b_eq=b, bounds=bounds, method="highs",
                      options={"time_limit": SIMPLEX_TIME_LIMIT})
        if res.status not in (0, 2):        # the simplex stalled: the interior-point method decides
            res = linprog(np.zeros(A_eq.shape[1]), A_eq=A_eq, b_eq=b, bounds=bounds, method="highs-ipm")
            if res.status == 2:             # … and its "infeasible" must come with a checked proof
                self.ipm_infeasible += 1
                box = implied_bounds(self.Ads, self.Bds, self.Eds, c.loads[:m], bounds, n)
                if np.any(box[:, 0] > box[:, 1]):
                    # the reachable interval of some state misses its box (the band out of reach by
                    # sample N): no point satisfies the dynamics, and the phase-one LP of a Farkas
                    # certificate has an empty box, so this is the proof
                    self.interval_proofs += 1
                else:
                    y = farkas_certificate(A_eq, b, box)
                    if y is None:
                        raise RuntimeError(f"band LP (N = {N}): the interior-point method calls it infeasible "
                                           "but no Farkas certificate checks out")
                    self.certificates += 1
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        self.solves += 1
        if res.status not in (0, 2):
            raise RuntimeError(f"band LP (N = {N}): HiGHS could not decide feasibility: {res.message}")
        return res.status == 0


def least_feasible(feasible: Callable[[int], bool], n: int, guess: int | None = None,
                   step: int = 1) -> int | None:
    """Least N in [0, n] with ``feasible(N)`` (monotone: feasible at N ⇒ at N + 1), or None.

    A bracket search from ``guess`` (steps ``step``, 2·step, 4·step, … away from it) and then
    bisection: about 2 log2(|N − guess| / step) + log2(step) solves.
    """
    g = n // 4 if guess is None else min(max(int(guess), 0), n)
    step = max(int(step), 1)
    if feasible(g):
        hi, lo = g, None
        while lo is None:
            cand = hi - step
            if cand < 0:
                if g == 0 or feasible(0):
                    return 0
                lo = 0
                break
            if feasible(cand):
                hi, step = cand, 2 * step
            else:
                lo = cand
    else:
        lo, hi = g, None
        while hi is None:
            cand = min(lo + step, n)
            if feasible(cand):
                hi = cand
            elif cand == n:
                return None
            else:
                lo, step = cand, 2 * step
    return bisect_least(feasible, lo, hi)


@dataclass(frozen=True)
class LPResult:
    """Least sample N (None: not reachable within the case) and N·h [s]; ``exact``: N is also
    feasible over the case's whole horizon (so it is the minimum, not only a lower bound);
    the LP solves and their wall/CPU seconds."""

    samples: int | None
    time: float | None
    exact: bool
    solves: int
    seconds: float
    cpu_seconds: float


#: Periods after N over which the band is asked during the search (the case's own horizon
#: is checked once at the end; see :func:`band_time`).
TAIL = 600


def _search(c: LinearCase, guess: float | None, guess_step: int, rest: bool, tail: int) -> LPResult:
    lp = _LP(c)
    g = None if guess is None or not math.isfinite(guess) else int(math.ceil(guess / c.h - 1e-9))
    while True:
        N = least_feasible(lambda k: lp.feasible(k, k + tail, rest), c.steps, g, guess_step)
        if N is None:
            return LPResult(None, None, False, lp.solves, lp.seconds, lp.cpu_seconds)
        # N − 1 is infeasible over a relaxation: N is a lower bound; exact if N holds to the end,
        # shown by a trajectory at rest at the end of the tail (then u = 0 holds it, the load
        # being constant from there) or else over the whole horizon
        end = N + tail
        if end >= c.steps or (np.all(c.loads[end:] == c.loads[end]) and lp.feasible(N, end, rest, True)) \
                or lp.feasible(N, c.steps, rest):
            return LPResult(N, N * c.h, True, lp.solves, lp.seconds, lp.cpu_seconds)
        tail, g, guess_step = 4 * tail, N, 1


def band_time(c: LinearCase, guess: float | None = None, *, guess_step: int = 1, tail: int = TAIL) -> LPResult:
    """Certified minimum band time [s] of ``c``: the least N·h after which some admissible
    input keeps the controlled error in the band at every sample to the case's end.

    The search asks for the band over ``tail`` periods after N (a relaxation: each
    infeasible answer holds for the case too), then checks the result over the case's whole
    horizon, quadrupling ``tail`` until it holds. ``guess``: an estimate [s] to start the
    bracket search from (analytic DI band time, STPM band time); ``guess_step``: the first
    bracket step [samples].
    """
    return _search(c, guess, guess_step, False, tail)


def rest_time(c: LinearCase, guess: float | None = None, *, guess_step: int = 1, tail: int = TAIL) -> LPResult:
    """Least N·h [s] at which the model can be at rest (A x_N + E d_N = 0) inside the band and
    stay inside it to the case's end: a second figure, **not** a lower bound of t_target."""
    return _search(c, guess, guess_step, True, tail)
