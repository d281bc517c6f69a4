"""Full-model band-to-band minimum times by direct multiple shooting (CasADi + IPOPT).

The question is the metric's own (:mod:`benchmarks.metrics`): the least sample N after which
the env's plant, driven by admissible inputs, keeps every controlled error inside its band at
every sample N … n. Here the plant is the env's own discrete model: its compiled right-hand
side (:mod:`qtoc_envs.physics.plants`) evaluated symbolically (:func:`symbolic_rhs` runs the
same Python source with CasADi symbols; ``tests/test_collocation.py`` checks it against the
compiled one to 1e-9) and advanced by the env's own RK4 step with its sub-steps, one shooting
node per sample (or per block of samples with one held input, :class:`BandNLP`'s ``block``).
So the discretisation is the env's, ZOH inputs at its h; :func:`refinement` measures how far
the band time moves with twice the RK4 sub-steps in each hold interval and with the env at
h/2 (``python -m benchmarks.collocation --refine ENV …``).

Constraints per sample: the input set as linear inequalities G u ≤ g (the voltage hexagon,
corners 2v_dc/3: the convex hull of the eight switching states and the set the continuous
action reaches; |u| ≤ û for the abstract systems), every soft limit of the task
(``Task.limits``: the current circle, the position task's speed limit, the abstract state
limits; the trip level where a signal has no soft limit, e.g. the IM flux's 2 Wb) at samples
k ≥ 1, the band at samples N … m. Feasibility of a given N is asked as
the least band widening s ≥ 0 that makes the NLP feasible (minimised by IPOPT): N counts as
feasible when s ≤ ``band_lp.RELAX`` · band, the same widening as the band LP. Feasibility is
monotone in N, so a bracket search and bisection (:func:`benchmarks.band_lp.least_feasible`)
find the least N; the band pattern is a parameter of one NLP built once per case, and every
solve starts from a reference controller's trajectory (IPOPT with a monotone barrier from
μ = ``MU_INIT``).

Kinds. On a linear model with a convex input set the NLP is convex and IPOPT's answer is the
LP's (``tests/test_collocation.py``: the TI and two-mass band bounds within 0.5 %). On a drive
the NLP is not convex (rotation, saliency, the bilinear flux dynamics): a solve can miss a
feasible N, so the least N found is a **best-found upper estimate** of the minimum, never a
lower bound. For a drive the horizon is N + ``TAIL`` samples with the plant at rest at its end
(the rotation-invariant signals equal at the last two samples), and :func:`replay` makes the
estimate real: it drives the env's own compiled step (continuous actuation at the case's h)
with the found voltages and then with a reference controller that holds the band to the
case's end, and the estimate is that trajectory's measured t_target.
"""
from __future__ import annotations

import math
import time
import types
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from qtoc_envs.families import FAMILIES

from .band_lp import RELAX, least_feasible

#: Samples after N over which a drive's NLP asks for the band, ending at rest.
TAIL = 400
#: IPOPT iterations per solve; a solve that has not converged counts as infeasible unless its
#: last iterate meets every constraint (:meth:`BandNLP.meets`), so the least N found stays a
#: feasible one.
MAX_ITER = 150
#: IPOPT's first barrier parameter, decreased monotonically: the warm start is near a solution.
#: (The adaptive strategy drove μ to 1e-11 at once and then crept: the PMSMPosition step at
#: N = 1652 did not converge in 500 iterations, where this takes 26.)
MU_INIT = 1e-3


def _casadi():
    import casadi as ca
    try:
        ca.GlobalOptions.setNumpyMode(-1)    # numpy ufuncs on CasADi symbols: legacy, silent
    except AttributeError:
        pass
    return ca


def _pure(f):
    """The Python source of a numba dispatcher, with the dispatchers it calls replaced by theirs."""
    py = getattr(f, "py_func", f)
    g = dict(py.__globals__)
    for name in py.__code__.co_names:
        v = g.get(name)
        if hasattr(v, "py_func"):
            g[name] = _pure(v)
    return types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, py.__closure__)


def symbolic_rhs(plant, kernel):
    """CasADi function f(x, u, d) → dx/dt of ``plant`` (``qtoc_envs.physics.plants.Plant``)
    with kernel parameters ``kernel``: the plant's own ``rhs_row`` source run on symbols."""
    ca = _casadi()
    n, m = plant.n_state, plant.input_dim
    x, u, d = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("d")
    out = [0.0] * n
    _pure(plant.rhs_row)([x[j] for j in range(n)], [u[j] for j in range(m)], d, kernel, out)
    return ca.Function("rhs", [x, u, d], [ca.vertcat(*out)])


def step_function(plant, kernel, h: float, n_sub: int = 1):
    """CasADi function F(x, u, d) → the state after one period h [s]: the env's RK4 with
    ``n_sub`` sub-steps (``plants._make_batch``'s ``integrate_row``, one input segment)."""
    ca = _casadi()
    f = symbolic_rhs(plant, kernel)
    x, u, d = ca.SX.sym("x", plant.n_state), ca.SX.sym("u", plant.input_dim), ca.SX.sym("d")
    dt = h / n_sub
    xr = x
    for _ in range(n_sub):
        k1 = f(xr, u, d)
        k2 = f(xr + 0.5 * dt * k1, u, d)
        k3 = f(xr + 0.5 * dt * k2, u, d)
        k4 = f(xr + dt * k3, u, d)
        xr = xr + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("F", [x, u, d], [xr])


def block_function(plant, kernel, h: float, n_sub: int, K: int):
    """CasADi function B(x, u, d) → the states (n, K) after each of K periods h [s] with the
    input u held and the loads d (K,): K steps of :func:`step_function`."""
    ca = _casadi()
    F = step_function(plant, kernel, h, n_sub)
    x, u, d = ca.SX.sym("x", plant.n_state), ca.SX.sym("u", plant.input_dim), ca.SX.sym("d", K)
    out, xr = [], x
    for j in range(K):
        xr = F(xr, u, d[j])
        out.append(xr)
    return ca.Function("B", [x, u, d], [ca.horzcat(*out)])


def simulate(c: "ShootingCase", inputs: np.ndarray) -> np.ndarray:
    """States (n, m + 1) of the case's plant from ``c.x_init`` under ``inputs`` (nu, m): the
    env's RK4 step, one period per input."""
    F = step_function(c.plant, c.kernel, c.h, c.n_sub)
    m = inputs.shape[1]
    X = np.zeros((c.plant.n_state, m + 1))
    X[:, 0] = c.x_init
    for k in range(m):
        X[:, k + 1] = np.asarray(F(X[:, k], inputs[:, k], c.loads[k])).ravel()
    return X


def signal_function(task, params, names: tuple[str, ...], n_state: int):
    """CasADi function y(x) → the task's signals ``names`` of one state (``Task.signals``)."""
    ca = _casadi()
    x = ca.SX.sym("x", 1, n_state)
    sig = task.signals(x, params)
    return ca.Function("y", [x.T], [ca.vertcat(*[sig[k] for k in names])])


@dataclass(frozen=True)
class ShootingCase:
    """One case of an env's own plant.

    Attributes:
        task: the env's ``Task``; params: its plant parameters; kernel: ``params.kernel()``;
        plant: the ``Plant``; h [s], n_sub: the env's period and RK4 sub-steps; steps: the
        case's last sample index n. x_init: the state at t_0 (SI). loads: d_k per period.
        G, g: input set G u ≤ g (rows × input_dim). limits: (signal, bound) limits |y| ≤
        bound at samples k ≥ 1 (the soft limit, or the trip level of a signal without one). bands: (signal, reference, half-width) per controlled channel.
        rest: signals to be constant over the last period of the horizon (empty: none).
    """

    task: object
    params: object
    kernel: object
    plant: object
    h: float
    n_sub: int
    steps: int
    x_init: np.ndarray
    loads: np.ndarray
    G: np.ndarray
    g: np.ndarray
    limits: tuple[tuple[str, float], ...]
    bands: tuple[tuple[str, float, float], ...]
    rest: tuple[str, ...] = ()


@dataclass
class Solution:
    """A feasibility solve: the least band widening ``slack`` [band units], the states
    (n_state, m + 1) and inputs (input_dim, m) it found, and IPOPT's return status."""

    slack: float
    states: np.ndarray
    inputs: np.ndarray
    status: str
    iterations: int = 0


@dataclass
class BandNLP:
    """The parametric NLP of one case over ``horizon`` samples (built once, solved per N)."""

    case: ShootingCase
    horizon: int
    x_scale: np.ndarray
    u_scale: np.ndarray
    solver: object = None
    lbg: np.ndarray = None
    ubg: np.ndarray = None
    lbx: np.ndarray = None
    ubx: np.ndarray = None
    solves: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    solutions: dict = field(default_factory=dict)
    #: a callable taking one progress line per solve, or None
    log: Callable[[str], None] | None = None
    #: samples per input block (the input is held for K samples; a shooting node per block)
    block: int = 1
    #: IPOPT iterations per solve
    max_iter: int = MAX_ITER
    #: further CasADi/IPOPT options (``"ipopt.NAME": value``), over the defaults
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        ca = _casadi()
        c, m, K = self.case, self.horizon, self.block
        if not (isinstance(K, int) and K >= 1 and m % K == 0):
            raise ValueError(f"block: expected a positive integer dividing the horizon {m}, got {K!r}")
        n, nu, mb = c.plant.n_state, c.plant.input_dim, m // K
        sx, su = self.x_scale, self.u_scale
        Xs = ca.MX.sym("X", n, mb)          # the states at the block ends (samples K, 2K, …, m)
        Us = ca.MX.sym("U", nu, mb)         # one input per block, held for its K samples
        s = ca.MX.sym("s")
        w = ca.MX.sym("w", 1, m)           # 1 where sample k = 1 … m must be in the band
        X = ca.horzcat(ca.DM(c.x_init), Xs * ca.DM(sx))
        U = Us * ca.DM(su)
        D = ca.DM(c.loads[:m].reshape((mb, K)).T)          # (K, mb): the loads of each block's samples
        B = block_function(c.plant, c.kernel, c.h, c.n_sub, K).map(mb)(X[:, :mb], U, D)   # (n, m): samples 1 … m
        dyn = (X[:, 1:] - B[:, K - 1::K]) / ca.DM(sx)
        S = X[:, 1:] if K == 1 else B       # every sample's state: a node (K = 1) or inside a block
        g, lbg, ubg = [], [], []
        g.append(ca.vec(dyn))
        lbg.append(np.zeros(n * mb))
        ubg.append(np.zeros(n * mb))
        GU = ca.mtimes(ca.DM(c.G), U)
        g.append(ca.vec(GU / ca.DM(np.abs(c.g))))
        lbg.append(np.full(GU.numel(), -np.inf))
        ubg.append(np.tile(c.g / np.abs(c.g), mb))
        names = tuple(dict.fromkeys([k for k, _ in c.limits] + [k for k, _, _ in c.bands] + list(c.rest)
                                    + (["i_alpha", "i_beta"] if any(k == "i_mag" for k, _ in c.limits) else [])))
        ys = ca.horzcat(ca.DM.zeros(len(names), 1), signal_function(c.task, c.params, names, n).map(m)(S))
        idx = {k: j for j, k in enumerate(names)}
        for k, bound in c.limits:
            if k == "i_mag":        # the circle, smooth at i = 0
                y2 = (ys[idx["i_alpha"], 1:] ** 2 + ys[idx["i_beta"], 1:] ** 2) / bound ** 2
            else:
                y2 = (ys[idx[k], 1:] / bound) ** 2
            g.append(ca.vec(y2))
            lbg.append(np.full(m, -np.inf))
            ubg.append(np.ones(m))
        for k, ref, band in c.bands:
            e = (ys[idx[k], 1:] - ref) / band
            g.append(ca.vec(w * e - s))
            lbg.append(np.full(m, -np.inf))
            ubg.append(np.ones(m))
            g.append(ca.vec(w * e + s))
            lbg.append(np.full(m, -1.0))
            ubg.append(np.full(m, np.inf))
        for k in c.rest:
            g.append((ys[idx[k], m] - ys[idx[k], m - 1]) / self._signal_scale(k))
            lbg.append(np.zeros(1))
            ubg.append(np.zeros(1))
        z = ca.vertcat(ca.vec(Xs), ca.vec(Us), s)
        nlp = {"x": z, "p": ca.vec(w), "f": s, "g": ca.vertcat(*g)}
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-9, "ipopt.constr_viol_tol": 1e-9,
                "ipopt.max_iter": self.max_iter, "ipopt.mu_strategy": "monotone", "ipopt.mu_init": MU_INIT,
                "ipopt.sb": "yes", "expand": True, **self.options}
        self.solver = ca.nlpsol("band", "ipopt", nlp, opts)
        self.constraints = ca.Function("g", [z, ca.vec(w)], [nlp["g"]])
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx = np.concatenate([np.full(n * mb + nu * mb, -np.inf), [0.0]])
        self.ubx = np.concatenate([np.full(n * mb + nu * mb, np.inf), [np.inf]])

    def meets(self, z: np.ndarray, w: np.ndarray, tol: float = 1e-8) -> bool:
        """Whether the scaled point ``z`` (states, inputs, slack) with the band pattern ``w``
        satisfies every constraint of the NLP to ``tol`` (rows scaled to order one) with its
        slack ≤ ``RELAX``: a feasible point, whatever IPOPT said about it."""
        gv = np.asarray(self.constraints(z, w)).ravel()
        return bool(z[-1] <= RELAX and np.all(gv >= self.lbg - tol) and np.all(gv <= self.ubg + tol))

    def start_slack(self, N: int, states: np.ndarray) -> float:
        """The band widening [band units] that makes ``states`` (n, ≥ m + 1) meet the band at
        samples N … m, plus 1e-3: the slack's starting value, inside its bound s ≥ 0."""
        c = self.case
        y = np.asarray(signal_function(c.task, c.params, tuple(k for k, _, _ in c.bands), c.plant.n_state)
                       .map(self.horizon)(states[:, 1:self.horizon + 1]))
        e = max((float(np.max(np.abs(y[j, N - 1:] - ref))) / band for j, (_, ref, band) in enumerate(c.bands)),
                default=0.0)
        return max(e - 1.0, 0.0) + 1e-3

    def _signal_scale(self, k: str) -> float:
        for name, bound in self.case.limits:
            if name == k:
                return bound
        for name, ref, band in self.case.bands:
            if name == k:
                return max(abs(ref), band)
        return 1.0

    def _start(self, N: int, init: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(the scaled starting point z0 of ``init`` = (states (n, m + 1), inputs (nu, m)), the
        band pattern w of N)."""
        m, K = self.horizon, self.block
        mb = m // K
        w = (np.arange(1, m + 1) >= N).astype(float)
        X0, U0 = init
        Ub0 = np.asarray(U0)[:, :m].reshape((-1, mb, K)).mean(axis=2)
        z0 = np.concatenate([(X0[:, K:m + 1:K] / self.x_scale[:, None]).ravel(order="F"),
                             (Ub0 / self.u_scale[:, None]).ravel(order="F"), [self.start_slack(N, X0)]])
        return z0, w

    def start_meets(self, N: int, init: tuple[np.ndarray, np.ndarray]) -> bool:
        """Whether ``init`` itself (states, inputs) holds the band from N and meets every
        constraint (:meth:`meets`, no band widening): N is then feasible without a solve."""
        z0, w = self._start(N, init)
        return self.meets(np.r_[z0[:-1], 0.0], w)

    def solve(self, N: int, init: tuple[np.ndarray, np.ndarray]) -> Solution:
        """Least band widening with the band at samples N … horizon, from ``init`` = (states
        (n, m + 1), inputs (nu, m))."""
        m, K = self.horizon, self.block
        mb = m // K
        X0, U0 = init
        z0, w = self._start(N, init)
        c = self.case
        zs = np.r_[z0[:-1], 0.0]
        if self.meets(zs, w):       # the start itself holds the band from N: feasible, no solve
            sol = Solution(0.0, np.asarray(X0)[:, :m + 1], np.asarray(U0)[:, :m], "start meets the band")
            self.solutions[N] = sol
            if self.log is not None:
                self.log(f"N = {N}: the start meets the band")
            return sol
        t0, c0 = time.perf_counter(), time.process_time()
        r = self.solver(x0=z0, p=w, lbg=self.lbg, ubg=self.ubg, lbx=self.lbx, ubx=self.ubx)
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        self.solves += 1
        stats = self.solver.stats()
        status = stats["return_status"]
        z = np.asarray(r["x"]).ravel()
        n, nu = c.plant.n_state, c.plant.input_dim
        Ub = z[n * mb:n * mb + nu * mb].reshape((nu, mb), order="F") * self.u_scale[:, None]
        Us = np.repeat(Ub, K, axis=1)
        if K == 1:
            states = np.c_[c.x_init, z[:n * m].reshape((n, m), order="F") * self.x_scale[:, None]]
        else:           # every sample's state: the block ends are variables, the samples between them not
            states = simulate(c, Us)
        ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        if not ok and self.meets(z, w):     # stopped early at a feasible iterate: that is an answer
            ok, status = True, status + " (iterate feasible)"
        sol = Solution(float(z[-1]) if ok else math.inf, states, Us, status, int(stats.get("iter_count", 0)))
        self.solutions[N] = sol
        if self.log is not None:
            self.log(f"N = {N}: slack {sol.slack:.3g}, {status}, {sol.iterations} iterations, "
                     f"{time.process_time() - c0:.1f} CPU-s")
        return sol

    def feasible(self, N: int, init: tuple[np.ndarray, np.ndarray]) -> bool:
        """Whether N is feasible (slack ≤ ``RELAX``), started from ``init`` (the reference
        controller's trajectory: inside its band and limits with a margin, where a solved N's
        trajectory sits on its constraints, and the PMSMPosition step at N = 1652 started from
        the N = 1655 solution did not converge in 80 CPU-s, where it takes 26 iterations from
        the SQTOC trajectory)."""
        return self.solve(N, init).slack <= RELAX


@dataclass(frozen=True)
class ShootingResult:
    """Least N found (None: none within the horizon) and N·h [s]; its solution; solves and
    their wall/CPU seconds."""

    samples: int | None
    time: float | None
    solution: Solution | None
    solves: int
    seconds: float
    cpu_seconds: float


def least_band_sample(c: ShootingCase, init: tuple[np.ndarray, np.ndarray], guess: int | None, *,
                      horizon: int | None = None, step: int = 1, block: int = 1, resolution: int = 1,
                      max_iter: int = MAX_ITER, options: dict | None = None,
                      log: Callable[[str], None] | None = None) -> ShootingResult:
    """The least N at which the NLP of ``c`` over ``horizon`` samples (default: the case's)
    holds the band from N to the horizon; ``init`` (states (n, ≥ horizon + 1), inputs
    (nu, ≥ horizon)): the first warm start; ``guess``, ``step``: the bracket's start and step;
    ``block``: samples per held input (:class:`BandNLP`; it must divide the horizon);
    ``resolution``: search N on multiples of it only (the N returned is feasible and
    N − resolution was not); ``max_iter``: IPOPT's iterations per solve; ``options``: further
    IPOPT options (:class:`BandNLP`); ``log``: called with one line per solve."""
    m = c.steps if horizon is None else int(horizon)
    r = int(resolution)
    if r < 1:
        raise ValueError(f"resolution: expected a positive integer, got {resolution!r}")
    X0, U0 = np.asarray(init[0])[:, :m + 1], np.asarray(init[1])[:, :m]
    x_scale = np.maximum(np.max(np.abs(X0), axis=1), 1e-3)
    u_scale = np.maximum(np.max(np.abs(c.g)) / np.max(np.abs(c.G)), 1e-12) * np.ones(c.plant.input_dim)
    nlp = BandNLP(c, m, x_scale, u_scale, log=log, block=block, max_iter=max_iter, options=dict(options or {}))
    feasible: Callable[[int], bool] = lambda j: nlp.feasible(min(r * j, m), (X0, U0))   # noqa: E731
    j = least_feasible(feasible, -(-m // r), None if guess is None else -(-int(guess) // r), max(1, step // r))
    if j is None:
        return ShootingResult(None, None, None, nlp.solves, nlp.seconds, nlp.cpu_seconds)
    N = min(r * j, m)
    sol = nlp.solutions.get(N) or nlp.solve(N, (X0, U0))
    return ShootingResult(N, N * c.h, sol, nlp.solves, nlp.seconds, nlp.cpu_seconds)


def check_band_samples(c: ShootingCase, init: tuple[np.ndarray, np.ndarray], points: tuple[int, ...], *,
                       witness: tuple[np.ndarray, np.ndarray] | None = None, block: int = 1,
                       max_iter: int = MAX_ITER, options: dict | None = None,
                       log: Callable[[str], None] | None = None) -> tuple[ShootingResult, list[dict]]:
    """Feasibility of the NLP of ``c`` (over the case's samples) at the band samples ``points``
    only, not a search: each N counts as feasible when ``witness`` (states, inputs) itself meets
    it (no solve) or a solve from ``init`` (a reference controller's trajectory) does. Returns
    the :class:`ShootingResult` of the least feasible point (None: none) and one record per
    point (``N``, ``feasible``, ``status``, ``iterations``)."""
    m = c.steps
    X0, U0 = np.asarray(init[0])[:, :m + 1], np.asarray(init[1])[:, :m]
    x_scale = np.maximum(np.max(np.abs(X0), axis=1), 1e-3)
    u_scale = np.maximum(np.max(np.abs(c.g)) / np.max(np.abs(c.G)), 1e-12) * np.ones(c.plant.input_dim)
    nlp = BandNLP(c, m, x_scale, u_scale, log=log, block=block, max_iter=max_iter, options=dict(options or {}))
    records, best = [], None
    for N in sorted(set(int(p) for p in points), reverse=True):
        if witness is not None and nlp.start_meets(N, witness):
            sol = nlp.solve(N, witness)
        else:
            sol = nlp.solve(N, (X0, U0))
        ok = sol.slack <= RELAX
        records.append({"N": N, "feasible": ok, "status": sol.status, "iterations": sol.iterations})
        if ok:
            best = (N, sol)
    res = ShootingResult(None, None, None, nlp.solves, nlp.seconds, nlp.cpu_seconds) if best is None else \
        ShootingResult(best[0], best[0] * c.h, best[1], nlp.solves, nlp.seconds, nlp.cpu_seconds)
    return res, records


def from_env(env, reset_kwargs: dict, steps: int, *, rest: bool = False) -> ShootingCase:
    """The :class:`ShootingCase` of ``env`` (a qtoc env, wrappers allowed) reset with
    ``reset_kwargs`` over ``steps`` periods; ``rest``: ask for an equilibrium at the end of
    the horizon (the family record's ``rest_signals`` and the controlled signals constant)."""
    from .episode import load_step

    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps: expected a positive integer, got {steps!r}")
    u = env.unwrapped
    _, info = u.reset(**reset_kwargs)
    core = u.core
    task = core.task
    x = np.array([info["state"][k] for k in core.state_names], dtype=float)
    t = np.arange(steps) * core.h
    loads = np.full(steps, float(info["load"][core.load_name]))
    ls = load_step(env)
    if ls is not None:
        loads = np.where(t >= ls[0] - 1e-12, ls[1], loads)
    if getattr(core, "friction", 0.0):
        raise ValueError("env: the full-model NLP takes no friction (a non-smooth load)")
    if task.is_abstract:
        G, g = np.array([[1.0], [-1.0]]), np.full(2, core.u_max)
    else:
        from .pmsm_bounds import hexagon
        G, g = hexagon(core.v_dc)
    # the soft limit where the task has one, else the trip level (beyond it the episode ends)
    limits = tuple((lim.signal, float(lim.trip if lim.soft is None else lim.soft)) for lim in task.limits)
    bands = tuple((c.signal, float(info["reference"][name]), float(info["band"][name]))
                  for name, c in task.controlled.items())
    rest_names: tuple[str, ...] = ()
    if rest:
        fam = FAMILIES[task.family].rest_signals or tuple(core.state_names)
        rest_names = tuple(dict.fromkeys(list(fam) + [b[0] for b in bands]))
    return ShootingCase(task, core.params, core.kernel, core.plant, float(core.h), int(core.substeps), int(steps),
                        x, loads, np.asarray(G, float), np.asarray(g, float), limits, bands, rest_names)


def trajectory(env, reset_kwargs: dict, policy, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """States (n, steps + 1) and applied period-average inputs (input_dim, steps) of ``policy``
    (``predict``) on ``env`` reset with ``reset_kwargs``: a warm start. A run that ends early
    (a trip) is continued with its last state and zero input."""
    u = env.unwrapped
    obs, info = u.reset(**reset_kwargs)
    core = u.core
    if hasattr(policy, "reset"):
        policy.reset()
    n, m = core.plant.n_state, core.plant.input_dim
    X = np.zeros((n, steps + 1))
    U = np.zeros((m, steps))
    X[:, 0] = [info["state"][k] for k in core.state_names]
    for k in range(steps):
        a, _ = policy.predict(obs, deterministic=True)
        obs, _, term, _, info = u.step(a)
        X[:, k + 1] = [info["state"][j] for j in core.state_names]
        if core.task.is_abstract:
            U[0, k] = (float(np.asarray(a).reshape(-1)[0]) - (1.0 if core.actuation == "finite" else 0.0)) \
                * core.u_max
        else:
            U[:, k] = info["v_alpha"], info["v_beta"]
        if term:
            X[:, k + 1:] = X[:, k + 1:k + 2]
            break
    return X, U


@dataclass(frozen=True)
class DriveSetup:
    """How a drive's full-model NLP is set up: the continuous reference controller whose
    trajectory warm-starts it and which holds the band after the replayed voltages, that
    controller's keyword arguments (a function of the env reset to the case), the NLP's input
    ``block`` and search ``resolution`` (:func:`least_band_sample`), the bracket's first
    step as a fraction of the warm start's band sample, and IPOPT's iterations and options."""

    policy: str = "sqtoc"
    policy_kwargs: Callable[[object, dict], dict] = lambda env, info: {}   # noqa: E731
    block: int = 1
    resolution: int = 1
    first_step: float = 0.002
    #: IPOPT iterations per solve and further IPOPT options (:class:`BandNLP`)
    max_iter: int = MAX_ITER
    options: dict = field(default_factory=dict)


def im_circle_torque(env, info: dict) -> dict:
    """``{"T_max": T}``: the torque the current circle allows at the case's flux reference,
    T = (3pk_r/2)|ψ_r|*·√(î² − (|ψ_r|*/L_m)²) (2.55) [N m] with i_d = |ψ_r|*/L_m at rest: the
    IM speed SQTOC's torque limit for a warm start that uses the drive's current, not the task's
    configured 6 N m."""
    from qtoc_envs.physics.formulas import PY

    core = env.unwrapped.core
    m, i_max, psi = core.params, float(core.task.constants["i_max"]), float(info["reference"]["psi"])
    i_d = psi / m.L_m
    return {"T_max": PY.im_torque_constant(m.p, m.k_r, psi) * math.sqrt(max(i_max ** 2 - i_d ** 2, 0.0))}


#: The drives with a full-model NLP estimate and their setup. IMSpeed: the thesis SQTOC's
#: 6 N m is a configured limit far inside the current circle (8.65 N m at 0.6 Wb), so its
#: warm start is the SQTOC with the circle's torque, and its horizon (≈ 6000 samples of a
#: six-state plant) is shot in blocks of 4 samples with one held input each: a restriction of
#: the input set, so the N found is still a feasible upper estimate (and it is replayed); its
#: solves use IPOPT's adaptive barrier (the monotone one from μ = 1e-3 did not converge at the
#: warm start's own N in 150 iterations, the adaptive one takes 20) and up to 300 iterations.
DRIVES = {"PMSMSpeed-v0": DriveSetup(), "PMSMPosition-v0": DriveSetup(), "TwoMassTorsion-v0": DriveSetup(),
          "IMFlux-v0": DriveSetup(), "IMSpeed-v0": DriveSetup(policy_kwargs=im_circle_torque, block=4, resolution=4,
                                   first_step=0.01, max_iter=300, options={"ipopt.mu_strategy": "adaptive"})}


class ReplayThenHold:
    """A policy of the continuous env: the voltages ``inputs`` (2, m) [V] for the first m
    periods (as the normalised action v/(2v_dc/3)), then ``hold`` (a policy) from the
    observation it then sees. Used to verify a found trajectory in the env's own step."""

    def __init__(self, inputs: np.ndarray, v_dc: float, hold) -> None:
        self.actions = np.asarray(inputs, dtype=float).T / (2.0 * v_dc / 3.0)
        self.hold = hold
        self.k = 0

    def reset(self) -> None:
        self.k = 0

    def predict(self, obs, deterministic: bool = True):
        k = self.k
        self.k += 1
        if k < len(self.actions):
            return self.actions[k].astype(np.float32), None
        if k == len(self.actions) and hasattr(self.hold, "reset"):
            self.hold.reset()
        return self.hold.predict(obs, deterministic=deterministic)


def replay(case, inputs: np.ndarray, hold_name: str, hold_kwargs: dict | None = None) -> dict:
    """Metrics row (``benchmarks.episode.run_policy``) of the continuous env of ``case`` driven
    by ``inputs`` (2, m) [V] and then by the registered policy ``hold_name`` (built with
    ``hold_kwargs``)."""
    import gymnasium as gym

    import baselines
    from .episode import run_policy

    env = gym.make(case.env_id, actuation="continuous")
    try:
        hold = baselines.make(hold_name, env, **(hold_kwargs or {}))
        v_dc = env.unwrapped.core.v_dc
    finally:
        env.close()
    return run_policy(case, ReplayThenHold(inputs, v_dc, hold))


@dataclass(frozen=True)
class DriveSolve:
    """One drive case's NLP search (:func:`solve_drive`): the setup, the warm-start controller's
    keyword arguments and t_target [s], the sampling period h [s] and the search's result."""

    setup: DriveSetup
    policy_kwargs: dict
    t_start: float
    h: float
    result: ShootingResult
    #: the points asked for instead of a search (``coarse``: :func:`check_band_samples`), else empty
    checks: list = field(default_factory=list)


def solve_drive(case, *, env_kwargs: dict | None = None, substep_factor: int = 1, tail: int = TAIL,
                coarse: DriveSolve | None = None, tolerance: float = 0.005, max_iter: int | None = None,
                log: Callable[[str], None] | None = None) -> DriveSolve | None:
    """The least band sample the NLP finds for a continuous-actuation drive case of
    :data:`DRIVES` (None: another env or actuation, a load-step case, or a warm start that never
    settles). The warm start is the drive's reference controller (:class:`DriveSetup`); the
    search starts at its band sample (feasible: that trajectory is one) and brackets downwards,
    each solve started from that trajectory. ``env_kwargs``: constructor arguments of
    the env (e.g. ``sampling_time``); ``substep_factor``: the NLP integrates each period with
    that many times the env's RK4 sub-steps (a refinement study: the env itself keeps its own);
    ``tail``: samples of the horizon after the warm start's band sample; ``coarse``: a solve of
    the same case at a period h_c that is a whole multiple r of this env's h (r = 1: the
    sub-step refinement): then the horizon is r times the coarse one (the same seconds) and,
    instead of a search, :func:`check_band_samples` asks only for r·N_c and
    r·N_c − ⌈``tolerance``·r·N_c⌉ (N_c the coarse band sample), with the coarse solution
    resampled (each coarse input held over its r periods: the same zero-order-hold signal,
    simulated by this NLP's own step) as the witness and the controller's trajectory as the
    start; ``max_iter``: IPOPT's iterations per solve (default: the setup's); ``log``: called
    with one line per solve."""
    import dataclasses as dc

    import gymnasium as gym

    import baselines
    from .episode import case_steps, load_step, run_policy

    name = case.env_id.split("/")[-1]
    if name not in DRIVES or case.actuation != "continuous":
        return None
    if not (isinstance(substep_factor, int) and substep_factor >= 1):
        raise ValueError(f"substep_factor: expected a positive integer, got {substep_factor!r}")
    setup = DRIVES[name]
    env = gym.make(case.env_id, actuation="continuous", **(env_kwargs or {}))
    try:
        _, info = env.unwrapped.reset(**case.reset_kwargs())
        if load_step(env) is not None:
            return None
        h = env.unwrapped.core.h
        steps = case_steps(case, h)
        kwargs = setup.policy_kwargs(env, info)
        start = run_policy(case, baselines.make(setup.policy, env, **kwargs), env_kwargs=env_kwargs)
        t_ws = start["t_target"]
        if t_ws is None or not math.isfinite(t_ws):
            return None
        n_ws = int(round(t_ws / h))
        K = setup.block
        if coarse is None:
            horizon = min(K * -(-(n_ws + tail) // K), K * (steps // K))
        else:
            r = coarse_ratio(coarse, h)
            if coarse.result.solution is None:
                raise ValueError("coarse: expected a solve that found a band sample, got one without a solution")
            horizon = min(K * (r * coarse.result.solution.inputs.shape[1] // K), K * (steps // K))
        c = from_env(env, case.reset_kwargs(), horizon, rest=horizon < steps)
        c = dc.replace(c, n_sub=c.n_sub * substep_factor)
        X, U = trajectory(env, case.reset_kwargs(), baselines.make(setup.policy, env, **kwargs), horizon)
    finally:
        env.close()
    iters = setup.max_iter if max_iter is None else int(max_iter)
    if coarse is None:
        g = min(max(n_ws, 1), horizon - 1)
        res = least_band_sample(c, (X, U), g, step=max(1, int(setup.first_step * g)), block=K,
                                resolution=setup.resolution, max_iter=iters, options=setup.options, log=log)
        return DriveSolve(setup, kwargs, t_ws, h, res)
    Uw = np.repeat(coarse.result.solution.inputs, r, axis=1)[:, :horizon]
    g = r * coarse.result.samples
    points = (g, g - math.ceil(tolerance * g))
    res, checks = check_band_samples(c, (X, U), points, witness=(simulate(c, Uw), Uw), block=K, max_iter=iters,
                                     options=setup.options, log=log)
    return DriveSolve(setup, kwargs, t_ws, h, res, checks)


def coarse_ratio(coarse: DriveSolve, h: float) -> int:
    """The whole number r = h_c/h of periods h [s] in the period h_c of ``coarse`` (ValueError
    when h_c is not a whole multiple of h to 1e-9)."""
    r = round(coarse.h / h)
    if r < 1 or abs(coarse.h - r * h) > 1e-9 * coarse.h:
        raise ValueError(f"coarse: expected a solve at a whole multiple of h = {h!r} s, got h = {coarse.h!r} s")
    return int(r)


def model_bound(case, *, tail: int = TAIL, log: Callable[[str], None] | None = None) -> dict | None:
    """The full-model upper estimate of a continuous-actuation drive case (None: not a drive
    of :data:`DRIVES`, another actuation, or a load-step case): :func:`solve_drive`, then
    :func:`replay`.

    Returns ``t_min_model`` [s]: the t_target measured by :func:`replay` of the NLP's least
    band sample found (``t_min_model_nlp`` = N·h), kind ``upper estimate``; the warm start's
    own t_target (``t_min_model_start``), the replay's soft-limit violations, the solves and
    their wall/CPU seconds."""
    from .bounds import UPPER

    d = solve_drive(case, tail=tail, log=log)
    if d is None:
        return None
    res, setup, kwargs = d.result, d.setup, d.policy_kwargs
    source = f"multiple shooting, {setup.policy} warm start" + (
        f" ({', '.join(f'{k} = {v:.4g}' for k, v in kwargs.items())})" if kwargs else "") + (
        f", inputs held {setup.block} samples" if setup.block > 1 else "")
    out = {"t_min_model_start": d.t_start, "model_solves": res.solves, "model_solve_s": res.seconds,
           "model_solve_cpu_s": res.cpu_seconds, "model_source": source}
    if res.samples is None:
        return {**out, "t_min_model": None, "model_kind": None, "t_min_model_nlp": None}
    row = replay(case, res.solution.inputs, setup.policy, kwargs)
    t = row["t_target"]
    ok = t is not None and math.isfinite(t) and not row.get("tripped")
    return {**out, "t_min_model": t if ok else None, "model_kind": UPPER if ok else None,
            "t_min_model_nlp": res.time, "model_violations": row.get("violations"),
            "model_worst_excess_pct": row.get("worst_excess_pct")}


#: The variants of :func:`refinement`: (label, env at h/2, RK4 sub-step factor).
REFINEMENTS = {"base": ("h, RK4 sub-steps as the env", False, 1), "substeps": ("h, 2 × the RK4 sub-steps", False, 2),
               "half": ("h/2 (the env at sampling_time = h/2)", True, 1)}


#: How :func:`refinement` asks the refined NLPs.
REFINEMENT_STARTS = ("coarse", "controller")


def refinement(env_name: str, variants: tuple[str, ...] = tuple(REFINEMENTS), *, start: str = "coarse",
               tolerance: float = 0.005, max_iter: int | None = None,
               log: Callable[[str], None] | None = None) -> list[dict]:
    """The mesh study of one drive's continuous thesis step: the NLP's band time at the env's h
    with its RK4 sub-steps (``"base"``), with twice the sub-steps in each hold interval
    (``"substeps"``), and of the env at h/2 with its own sub-steps (``"half"``), each with the
    solves' CPU seconds (``time`` None: no feasible N found).

    ``start``: ``"coarse"`` (the default) solves the base first (its search, as
    :func:`model_bound`) and then asks each refined NLP only whether the base's band time and
    the time ``tolerance`` earlier are feasible (:func:`solve_drive`'s ``coarse``: the base
    solution resampled as the witness, the refined model's own controller trajectory as the
    start; ``checks`` in the row); ``"controller"`` runs the full search on every variant from
    its own controller trajectory. ``max_iter``: IPOPT's iterations per solve of the refined
    NLPs (default: the drive's setup)."""
    from .scenarios import cases

    bad = [v for v in variants if v not in REFINEMENTS]
    if bad:
        raise ValueError(f"variants: expected names of {tuple(REFINEMENTS)}, got {bad}")
    if start not in REFINEMENT_STARTS:
        raise ValueError(f"start: expected one of {REFINEMENT_STARTS}, got {start!r}")
    if start == "coarse" and "base" not in variants:
        variants = ("base", *variants)
    variants = tuple(sorted(variants, key=lambda v: v != "base"))
    (case,) = [c for c in cases("thesis", [env_name], ["continuous"]) if c.name == "step"]
    rows = []
    import gymnasium as gym

    e = gym.make(case.env_id, actuation="continuous")
    h = e.unwrapped.core.h
    e.close()
    base = None
    for v in variants:
        label, half, f = REFINEMENTS[v]
        env_kwargs = {"sampling_time": h / 2} if half else None
        coarse = base if start == "coarse" and v != "base" else None
        if coarse is not None and coarse.result.solution is None:
            raise RuntimeError(f"{env_name}: the base NLP found no band sample to check the refined ones at")
        # the same horizon in seconds: the tail in samples doubles at h/2
        d = solve_drive(case, env_kwargs=env_kwargs, substep_factor=f, tail=TAIL * (2 if half else 1),
                        coarse=coarse, tolerance=tolerance, max_iter=None if v == "base" else max_iter, log=log)
        if v == "base":
            base = d
        r = d.result
        rows.append({"env": env_name, "variant": label, "h": d.h, "samples": r.samples, "time": r.time,
                     "solves": r.solves, "cpu_s": r.cpu_seconds, "checks": d.checks})
    return rows


def main(argv: list[str] | None = None) -> None:
    """``python -m benchmarks.collocation --refine ENV …``: the mesh study (:func:`refinement`)
    as a markdown table."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m benchmarks.collocation", description=main.__doc__)
    ap.add_argument("--refine", nargs="+", required=True, metavar="ENV",
                    help="drives whose continuous thesis step to study (e.g. TwoMassTorsion IMFlux PMSMPosition)")
    ap.add_argument("--variants", nargs="+", choices=tuple(REFINEMENTS), default=list(REFINEMENTS),
                    help="which NLPs: the env's own (base), twice the RK4 sub-steps (substeps), the env at h/2 (half)")
    ap.add_argument("--start", choices=REFINEMENT_STARTS, default="coarse",
                    help="coarse (the default): solve the base, then ask each refined NLP only at the base's band "
                         "time and 0.5 %% earlier; controller: the full search on every variant")
    ap.add_argument("--max-iter", type=int, default=None, help="IPOPT iterations per solve of the refined NLPs")
    ap.add_argument("--verbose", action="store_true", help="one line per NLP solve")
    args = ap.parse_args(argv)
    print("| env | NLP model | h [µs] | N | band time [ms] | change against h [%] | N asked (feasible?) | solves | "
          "CPU-s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.refine:
        rows = refinement(name, tuple(args.variants), start=args.start, max_iter=args.max_iter,
                          log=print if args.verbose else None)
        base = rows[0]["time"]
        for r in rows:
            ch = "—" if r is rows[0] or base is None or r["time"] is None else f"{100 * (r['time'] / base - 1):+.3f}"
            t = "—" if r["time"] is None else f"{r['time'] * 1e3:.4f}"
            asked = ", ".join(f"{k['N']} ({'yes' if k['feasible'] else 'no: ' + k['status']})" for k in r["checks"])
            print(f"| {name} | {r['variant']} | {r['h'] * 1e6:.4f} | {r['samples']} | {t} | {ch} | {asked or 'search'} | "
                  f"{r['solves']} | {r['cpu_s']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
