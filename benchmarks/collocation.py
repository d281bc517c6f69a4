"""Full-model band-to-band minimum times by direct multiple shooting (CasADi + IPOPT).

The question is the metric's own (:mod:`benchmarks.metrics`): the least sample N after which
the env's plant, driven by admissible inputs, keeps every controlled error inside its band at
every sample N … n. Here the plant is the env's own discrete model: its compiled right-hand
side (:mod:`qtoc_envs.physics.plants`) evaluated symbolically (:func:`symbolic_rhs` runs the
same Python source with CasADi symbols; ``tests/test_collocation.py`` checks it against the
compiled one to 1e-9) and advanced by the env's own RK4 step with its sub-steps, one shooting
node per sample. So the discretisation is the env's and there is no mesh error to refine.

Constraints per sample: the input set as linear inequalities G u ≤ g (the voltage hexagon,
corners 2v_dc/3: the convex hull of the eight switching states and the set the continuous
action reaches; |u| ≤ û for the abstract systems), every soft limit of the task
(``Task.limits``: the current circle, the position task's speed limit, the abstract state
limits) at samples k ≥ 1, the band at samples N … m. Feasibility of a given N is asked as
the least band widening s ≥ 0 that makes the NLP feasible (minimised by IPOPT): N counts as
feasible when s ≤ ``band_lp.RELAX`` · band, the same widening as the band LP. Feasibility is
monotone in N, so a bracket search and bisection (:func:`benchmarks.band_lp.least_feasible`)
find the least N; the band pattern is a parameter of one NLP built once per case, each solve
warm-started from the nearest solved N (the first from a reference controller's trajectory).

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
#: IPOPT iterations per solve; a solve that has not converged counts as infeasible (so the
#: least N found stays a feasible one).
MAX_ITER = 500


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
        G, g: input set G u ≤ g (rows × input_dim). limits: (signal, bound) soft limits |y| ≤
        bound at samples k ≥ 1. bands: (signal, reference, half-width) per controlled channel.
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
    #: IPOPT's multipliers (constraints, variables): the next solve's warm start
    multipliers: tuple | None = None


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

    def __post_init__(self) -> None:
        ca = _casadi()
        c, m = self.case, self.horizon
        n, nu = c.plant.n_state, c.plant.input_dim
        F = step_function(c.plant, c.kernel, c.h, c.n_sub).map(m)
        sx, su = self.x_scale, self.u_scale
        Xs = ca.MX.sym("X", n, m)
        Us = ca.MX.sym("U", nu, m)
        s = ca.MX.sym("s")
        w = ca.MX.sym("w", 1, m)           # 1 where sample k = 1 … m must be in the band
        X = ca.horzcat(ca.DM(c.x_init), Xs * ca.DM(sx))
        U = Us * ca.DM(su)
        D = ca.DM(c.loads[:m]).T
        g, lbg, ubg = [], [], []
        dyn = (X[:, 1:] - F(X[:, :m], U, D)) / ca.DM(sx)
        g.append(ca.vec(dyn))
        lbg.append(np.zeros(n * m))
        ubg.append(np.zeros(n * m))
        GU = ca.mtimes(ca.DM(c.G), U)
        g.append(ca.vec(GU / ca.DM(np.abs(c.g))))
        lbg.append(np.full(GU.numel(), -np.inf))
        ubg.append(np.tile(c.g / np.abs(c.g), m))
        names = tuple(dict.fromkeys([k for k, _ in c.limits] + [k for k, _, _ in c.bands] + list(c.rest)
                                    + (["i_alpha", "i_beta"] if any(k == "i_mag" for k, _ in c.limits) else [])))
        ys = signal_function(c.task, c.params, names, n).map(m + 1)(X)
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
                "ipopt.max_iter": MAX_ITER, "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes", "expand": True}
        self.solver = ca.nlpsol("band", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx = np.concatenate([np.full(n * m + nu * m, -np.inf), [0.0]])
        self.ubx = np.concatenate([np.full(n * m + nu * m, np.inf), [np.inf]])

    def _signal_scale(self, k: str) -> float:
        for name, bound in self.case.limits:
            if name == k:
                return bound
        for name, ref, band in self.case.bands:
            if name == k:
                return max(abs(ref), band)
        return 1.0

    def solve(self, N: int, init: tuple[np.ndarray, np.ndarray], multipliers: tuple | None = None) -> Solution:
        """Least band widening with the band at samples N … horizon, from ``init`` = (states
        (n, m + 1), inputs (nu, m)) and, if given, a previous solve's ``multipliers``."""
        m = self.horizon
        w = (np.arange(1, m + 1) >= N).astype(float)
        X0, U0 = init
        z0 = np.concatenate([(X0[:, 1:] / self.x_scale[:, None]).ravel(order="F"),
                             (U0 / self.u_scale[:, None]).ravel(order="F"), [0.0]])
        kw = {} if multipliers is None else {"lam_g0": multipliers[0], "lam_x0": multipliers[1]}
        t0, c0 = time.perf_counter(), time.process_time()
        r = self.solver(x0=z0, p=w, lbg=self.lbg, ubg=self.ubg, lbx=self.lbx, ubx=self.ubx, **kw)
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        self.solves += 1
        stats = self.solver.stats()
        status = stats["return_status"]
        z = np.asarray(r["x"]).ravel()
        c = self.case
        n, nu = c.plant.n_state, c.plant.input_dim
        Xs = z[:n * m].reshape((n, m), order="F") * self.x_scale[:, None]
        Us = z[n * m:n * m + nu * m].reshape((nu, m), order="F") * self.u_scale[:, None]
        states = np.c_[c.x_init, Xs]
        ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        sol = Solution(float(z[-1]) if ok else math.inf, states, Us, status, int(stats.get("iter_count", 0)),
                       (np.asarray(r["lam_g"]).ravel(), np.asarray(r["lam_x"]).ravel()))
        self.solutions[N] = sol
        if self.log is not None:
            self.log(f"N = {N}: slack {sol.slack:.3g}, {status}, {sol.iterations} iterations, "
                     f"{time.process_time() - c0:.1f} CPU-s")
        return sol

    def feasible(self, N: int, init: tuple[np.ndarray, np.ndarray]) -> bool:
        """Whether N is feasible (slack ≤ ``RELAX``), warm-started from the nearest N solved."""
        lam = None
        good = {k: v for k, v in self.solutions.items() if math.isfinite(v.slack)}
        if good:
            near = min(good, key=lambda k: (abs(k - N), -k))
            init, lam = (good[near].states, good[near].inputs), good[near].multipliers
        return self.solve(N, init, lam).slack <= RELAX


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
                      horizon: int | None = None, step: int = 1,
                      log: Callable[[str], None] | None = None) -> ShootingResult:
    """The least N at which the NLP of ``c`` over ``horizon`` samples (default: the case's)
    holds the band from N to the horizon; ``init`` (states (n, ≥ horizon + 1), inputs
    (nu, ≥ horizon)): the first warm start; ``guess``, ``step``: the bracket's start and step;
    ``log``: called with one line per solve."""
    m = c.steps if horizon is None else int(horizon)
    X0, U0 = np.asarray(init[0])[:, :m + 1], np.asarray(init[1])[:, :m]
    x_scale = np.maximum(np.max(np.abs(X0), axis=1), 1e-3)
    u_scale = np.maximum(np.max(np.abs(c.g)) / np.max(np.abs(c.G)), 1e-12) * np.ones(c.plant.input_dim)
    nlp = BandNLP(c, m, x_scale, u_scale, log=log)
    feasible: Callable[[int], bool] = lambda N: nlp.feasible(N, (X0, U0))   # noqa: E731
    N = least_feasible(feasible, m, guess, step)
    if N is None:
        return ShootingResult(None, None, None, nlp.solves, nlp.seconds, nlp.cpu_seconds)
    sol = nlp.solutions.get(N) or nlp.solve(N, (X0, U0))
    return ShootingResult(N, N * c.h, sol, nlp.solves, nlp.seconds, nlp.cpu_seconds)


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
    limits = tuple((lim.signal, float(lim.soft)) for lim in task.limits if lim.soft is not None)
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


#: The drives with a full-model NLP estimate, and the continuous reference controller whose
#: trajectory warm-starts the NLP and which holds the band after the replayed voltages.
DRIVES = {"PMSMSpeed-v0": "sqtoc", "PMSMPosition-v0": "sqtoc", "TwoMassTorsion-v0": "sqtoc",
          "IMFlux-v0": "sqtoc", "IMSpeed-v0": "sqtoc"}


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


def replay(case, inputs: np.ndarray, hold_name: str) -> dict:
    """Metrics row (``benchmarks.episode.run_policy``) of the continuous env of ``case`` driven
    by ``inputs`` (2, m) [V] and then by the registered policy ``hold_name``."""
    import gymnasium as gym

    import baselines
    from .episode import run_policy

    env = gym.make(case.env_id, actuation="continuous")
    try:
        hold = baselines.make(hold_name, env)
        v_dc = env.unwrapped.core.v_dc
    finally:
        env.close()
    return run_policy(case, ReplayThenHold(inputs, v_dc, hold))


def model_bound(case, guess: float | None = None, *, tail: int = TAIL,
                log: Callable[[str], None] | None = None) -> dict | None:
    """The full-model upper estimate of a continuous-actuation drive case (None: not a drive
    of :data:`DRIVES`, another actuation, or a load-step case).

    Returns ``t_min_model`` [s]: the t_target measured by :func:`replay` of the NLP's least
    band sample found (``t_min_model_nlp`` = N·h), kind ``upper estimate``; the warm start's
    own t_target (``t_min_model_start``), the replay's soft-limit violations, the solves and
    their wall/CPU seconds. ``guess``: a band time [s] to start the bracket from (the
    abstract model's)."""
    import gymnasium as gym

    import baselines
    from .bounds import UPPER
    from .episode import case_steps, load_step, run_policy

    name = case.env_id.split("/")[-1]
    if name not in DRIVES or case.actuation != "continuous":
        return None
    env = gym.make(case.env_id, actuation="continuous")
    try:
        env.unwrapped.reset(**case.reset_kwargs())
        if load_step(env) is not None:
            return None
        steps = case_steps(case, env.unwrapped.core.h)
        h = env.unwrapped.core.h
        start = run_policy(case, baselines.make(DRIVES[name], env))
        t_ws = start["t_target"]
        if t_ws is None or not math.isfinite(t_ws):
            return None
        n_ws = int(round(t_ws / h))
        horizon = min(steps, n_ws + tail)
        c = from_env(env, case.reset_kwargs(), horizon, rest=horizon < steps)
        X, U = trajectory(env, case.reset_kwargs(), baselines.make(DRIVES[name], env), horizon)
    finally:
        env.close()
    g = n_ws if guess is None or not math.isfinite(guess) else min(n_ws, int(math.ceil(guess / h)))
    g = min(max(g, 1), horizon - 1)
    res = least_band_sample(c, (X, U), g, step=max(1, int(0.002 * g)), log=log)
    out = {"t_min_model_start": t_ws, "model_solves": res.solves, "model_solve_s": res.seconds,
           "model_solve_cpu_s": res.cpu_seconds, "model_source": f"multiple shooting, {DRIVES[name]} warm start"}
    if res.samples is None:
        return {**out, "t_min_model": None, "model_kind": None, "t_min_model_nlp": None}
    row = replay(case, res.solution.inputs, DRIVES[name])
    t = row["t_target"]
    ok = t is not None and math.isfinite(t) and not row.get("tripped")
    return {**out, "t_min_model": t if ok else None, "model_kind": UPPER if ok else None,
            "t_min_model_nlp": res.time, "model_violations": row.get("violations"),
            "model_worst_excess_pct": row.get("worst_excess_pct")}
