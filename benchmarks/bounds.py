"""Time-optimal bounds per task: the denominator of the time-optimality ratio.

Per case (:class:`Bound`), each stored with its kind (:data:`KINDS`):

* ``t_min_band``: the least time after which the model can stay inside the same band as the
  policy's ``t_target`` to the end of the case (band to band, the metric's own definition:
  the band ``max(2 % of the step, floor)`` at the samples t_k = k h). The headline
  ``ratio = t_target / t_min_band``; it is the tightest *certified* lower bound where the case
  has one (``band_kind``).
* ``t_min``: the minimum time in which the abstract model reaches the target state
  *exactly*; ``ratio_exact = t_target / t_min``. A time-optimal policy scores ratio_exact < 1
  (the thesis compares this way: SQTOC 280.6 ms against a continuous-time minimum of
  281.1 ms, §5.2), which is why it is the secondary column.
* ``t_min_rest``: the least time at which the abstract model can be at rest inside the band
  (a second figure between the two, not a lower bound).
* ``t_min_model`` / ``t_min_model_upper`` (PMSMTorque): the full drive model's certified
  lower bound and a feasible time of it (:mod:`benchmarks.pmsm_bounds`). For the other drives
  ``t_min_model`` is the multiple-shooting NLP's best-found band time of the env's own plant,
  replayed in the env (:mod:`benchmarks.collocation`, an upper estimate, cached apart and merged
  by ``benchmarks.episode.case_bound``); ``model_kind`` says which.

Kinds: :data:`CERTIFIED` — no trajectory of the env's own model within its soft limits as
``benchmarks.admissibility`` reads them (every admissible run) and with inputs in the convex
hull of its actuation set meets the band earlier, so a ratio below 1 against it is a bug (the
tests assert it); :data:`ABSTRACT` — the same for the task's abstract
model, which the drive is not (hexagon corners beyond û, back-emf, the i_d = 0 approximation),
so a drive can come out a little below it; :data:`UPPER` — a feasible trajectory's time;
:data:`ESTIMATE` — neither.

Which bound each task uses
--------------------------
=========================  ======================================================================
``PMSMTorque-v0``          t_min_band: the dq model at the held speed with the voltage hexagon
                           and the current circle an admissible run may reach (the soft
                           limit widened by the tolerance), torque band relaxed to its convex hull
                           (certified; :mod:`benchmarks.pmsm_bounds`), with the sequential-LP
                           upper estimate beside it. Closed form kept as ``t_min_band_analytic``
                           and ``t_min``: simple integrator (4.7), τ_0 = 2L_q/(3pψ_m), |u| ≤ û,
                           t_min = |T* − T_0| τ_0/û, band (|T* − T_0| − band) τ_0/û (abstract
                           model: the hexagon corners reach 2v_dc/3 > û, so the drive beats it).
``PMSMSpeed-v0``           double integrator (7.13): x_0 = T_e, x_1 = ω_r, τ_0 = 2L_q/(3pψ_m),
                           τ_1 = J_m/p, x̂_0 = T̂_e = 9.58 N m, d = T_l (the load included).
``IMFlux-v0``              flux DI (6.14): x_0 = i_d, x_1 = |ψ_r|, τ_0 = σL_s, τ_1 = τ_r/L_m,
                           x̂_0 = î = 10 A, d = |ψ_r|*/L_m. The torque channel is not bounded
                           (it needs the flux first), so this is the flux channel's bound. The
                           DI fixes the flux-decay term at its target value (d = |ψ_r|*/L_m);
                           below the target the real flux decays less, so the drive beats this
                           figure (SQTOC: ratio ≈ 0.9): kind ``estimate``.
``IMSpeed-v0``             speed DI (8.8) at |ψ_r| = |ψ_r|*: τ_0 = 2σL_s/(3pk_r|ψ_r|*),
                           τ_1 = J_m/p, x̂_0 = 6 N m, d = T_l.
``DoubleIntegrator-v0``    the env's DI (5.11) itself: t_min_band the band LP at the env's h
                           (:mod:`benchmarks.band_lp`, certified), the analytic
                           :func:`di_band_time` beside it (continuous time, within a sample).
                           For every DI-type task t_min is ``di_time``; the drives'
                           t_min_band is :func:`di_band_time` (abstract model).
``PMSMPosition-v0``,       triple integrator (9.5)/(9.1) and abstract two-mass system
``TripleIntegrator-v0``,   (10.12)–(10.13)/(10.11): t_min_band the band LP at the env's h
``TwoMassTorsion-v0``,     (certified for the abstract envs, abstract-model bound for the
``AbstractTwoMass-v0``     drives); t_min ``baselines.stpm.solve`` (STPM, §3.3.2, an upper
                           estimate: COBYLA is local), whose trajectory's band time is kept as
                           the cross-check ``t_min_band_stpm``; "—" where the solvers find no
                           solution (the TI load step has no STPM one).
=========================  ======================================================================

Cost: the closed forms are instant; a band LP takes a few to ~15 sparse HiGHS solves of up
to ~10⁵ variables (seconds to a minute each on the 2-core machine), the PMSMTorque LPs ~1 s,
the STPM from a fraction of a second (rest to rest) to minutes (other starts). The runner's
``--bounds`` picks ``analytic``, ``lp`` (no STPM) or ``all``; results are cached on disk
(:mod:`benchmarks.bound_cache`; the thesis cases' cache ships with the repository).

û follows the actuation: (√3/3)v_dc (finite) or 0.9 of it (continuous), (6.4)/(6.5). The
drives are not their abstract models: back-emf, the i_d = 0 approximation and hexagon
corners beyond û (finite switching states reach 2v_dc/3) mean a drive can come out a
little under or over its bound.

Load steps: when a case starts at its target and the load jumps at t_s, the bound is
t_s + the minimum time from the state the load step leaves (x_0 − d_new, 0); zero for
``t_min_band`` when that state can stay inside the band (the band LP takes the load
schedule as its affine term directly). The ratio then compares the
recovery, (t_target − t_s)/(t_min − t_s), and is undefined ("—") when the optimum never
leaves the band (``t_min_band`` = 0).

Analytic DI minimum time: :func:`qtoc_envs.physics.minimum_time.di_time` (derived there,
checked against breadth-first search of the exactly discretised DI in ``tests/test_metrics.py``
and against the sampled LP in ``tests/test_formula_sources.py``). The stopping parabola from
e_0 is Δe_1 = sgn(e_0) τ e_0² with τ = τ_0/(2τ_1û) — the switching curve (5.8).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from qtoc_envs import checks
from qtoc_envs.physics import params as P
from qtoc_envs.physics import steady_state, switching_curves
from qtoc_envs.physics.minimum_time import di_time, di_times


#: Stored with each case's bound: a results folder whose bounds carry another version has
#: them recomputed (the finished policy rows are kept); the on-disk cache is per version too.
VERSION = 4

#: Kinds of bound (stored with each one and shown in the tables).
#: No trajectory of the env's own model within its soft limits (widened by the admissibility
#: tolerance, ``benchmarks.admissibility``: so every admissible run), with inputs in the convex
#: hull of its actuation set, meets the criterion earlier: a policy scoring below 1 is a bug.
CERTIFIED = "certified lower bound"
#: The certified bound of the task's abstract model: the drive is not that model (hexagon
#: corners beyond û, back-emf, current limits), so a drive can come out slightly below it.
ABSTRACT = "abstract-model bound"
#: A feasible trajectory's time: the minimum is at most this.
UPPER = "upper estimate"
#: Neither a lower bound nor a feasible time (e.g. IMFlux's flux DI, which fixes the flux
#: decay at its target value; the continuous-time DI band time, within a sample of the LP).
ESTIMATE = "estimate"
KINDS = (CERTIFIED, ABSTRACT, UPPER, ESTIMATE)


#: ``--bounds`` modes of the runner, cheapest first (a results folder's bounds of a cheaper mode
#: are recomputed): closed forms only, also the band LPs, also the STPM, also the full-model NLP.
MODES = ("analytic", "lp", "all", "model")
#: The least positive time a bound can be [s]: a thousandth of the shortest sampling period the
#: envs take (``qtoc_envs.checks.SAMPLING_TIME_RANGE``, 1 µs). The solvers give band times on the
#: sample grid or continuous times of a whole trajectory across the band's 98 % of the step; a
#: positive time below this (1e-30 s) is no solver's result, and would make the ratio absurd.
MIN_TIME_S = 1e-9
#: The fields of a bound dict (``benchmarks.episode.case_bound``: the bound cache's entries and
#: results.json's bounds) by what they hold. Times [s]: None (no such figure) or a finite time
#: that is 0 or at least :data:`MIN_TIME_S`.
TIME_FIELDS = ("t_min", "t_min_band", "t_offset", "t_min_rest", "t_min_band_stpm", "t_min_band_analytic",
               "t_min_model", "t_min_model_upper", "t_min_model_nlp", "t_min_model_start")
#: Solve times [s] and the NLP trajectory's worst limit excess [%]: None or finite, ≥ 0.
SECONDS_FIELDS = ("solve_s", "solve_cpu_s", "model_solve_s", "model_solve_cpu_s", "model_worst_excess_pct")
#: Counts, None or integers ≥ 0: LP/NLP solves, the NLP trajectory's limit violations, the bounds
#: version.
COUNT_FIELDS = ("lp_solves", "model_solves", "model_violations", "version")
#: Text or None: where the figures come from, the model figure's kind or why it is absent, the error
#: of a bound that raised.
TEXT_FIELDS = ("bound", "model_source", "model_kind", "error")
#: One of :data:`KINDS`.
KIND_FIELDS = ("band_kind", "t_min_kind")


def check_fields(name: str, value: object, what: str, required: tuple[str, ...]) -> dict:
    """``value`` if it is a dict holding the fields ``required``, else a TypeError/ValueError
    naming ``name`` and saying ``what`` was expected (a bound, a result row)."""
    if not isinstance(value, dict):
        raise TypeError(f"{name}: expected {what} (an object of its fields), got {type(value).__name__}")
    missing = [f for f in required if f not in value]
    if missing:
        raise ValueError(f"{name}: {what} lacks the fields {missing}")
    return value


def check_bound(name: str, bound: object, required: tuple[str, ...] = (), *, strict: bool = True) -> dict:
    """``bound`` if it is a bound dict of the fields above (``required`` among them, ``mode`` one
    of :data:`MODES`), else a ValueError/TypeError naming ``name`` and the field: a non-finite,
    negative or tiny positive time, a string where a number belongs, an unknown kind, or with
    ``strict`` an unknown field (a bound of another :data:`VERSION` may hold fields of its own)."""
    for field, v in check_fields(name, bound, "a bound", required).items():
        where = f"{name}.{field}"
        if field in TIME_FIELDS:
            if v is not None and checks.real(where, v, 0.0) != 0.0 and v < MIN_TIME_S:
                raise ValueError(f"{where}: expected 0 or a time of at least {MIN_TIME_S:g} s, got {v!r}")
        elif field in SECONDS_FIELDS:
            if v is not None:
                checks.real(where, v, 0.0)
        elif field in COUNT_FIELDS:
            if v is not None:
                checks.integer(where, v, 0, 2 ** 53)
        elif field in TEXT_FIELDS:
            if v is not None and not isinstance(v, str):
                raise TypeError(f"{where}: expected a text or null, got {type(v).__name__} {checks.show(v)}")
        elif field in KIND_FIELDS:
            checks.choice(where, v, KINDS)
        elif field == "mode":
            checks.choice(where, v, MODES)
        elif strict:
            raise ValueError(f"{where}: not a field of a bound (expected those of benchmarks.bounds.TIME_FIELDS, "
                             "SECONDS_FIELDS, COUNT_FIELDS, TEXT_FIELDS, KIND_FIELDS and mode)")
    return bound


@dataclass(frozen=True)
class Bound:
    """A case's time-optimal bounds [s], their kinds and where they came from.

    ``t_min_band`` is the headline ratio's denominator: the tightest certified lower bound of
    the band time where the case has one, else the best bound of kind ``band_kind``.
    """

    t_min: float | None
    t_min_band: float | None
    source: str
    #: Time before which the case sits at its target (the load-step time), else 0.
    t_offset: float = 0.0
    band_kind: str = ESTIMATE
    t_min_kind: str = ESTIMATE
    #: Least time at which the abstract model can be at rest inside the band (LP): a second
    #: figure, not a lower bound.
    t_min_rest: float | None = None
    #: The STPM exact-arrival trajectory's band time (cross-check of the LP; upper estimate).
    t_min_band_stpm: float | None = None
    #: The analytic continuous-time DI band time (cross-check of the LP).
    t_min_band_analytic: float | None = None
    #: Full drive model (PMSMTorque): certified lower bound and the nonlinear upper estimate.
    t_min_model: float | None = None
    t_min_model_upper: float | None = None
    #: Wall and CPU seconds of the solves, and the number of LP solves.
    solve_s: float = 0.0
    solve_cpu_s: float = 0.0
    lp_solves: int = 0


# ----------------------------------------------------------------------------- analytic DI
def di_viable(e0, e1, band: float, tau: float) -> np.ndarray:
    """True where the DI can stay inside |e_1| ≤ band for ever from (e_0, e_1)."""
    e0 = np.asarray(e0, dtype=float)
    e1 = np.asarray(e1, dtype=float)
    stop = e1 + np.sign(e0) * tau * e0 * e0
    return (np.abs(e1) <= band) & (np.abs(stop) <= band)


def di_band_time(p: float, q: float, band: float, *, k: float, tau1: float, lo: float, hi: float,
                 points: int = 801) -> float:
    """Minimum time [s] after which the DI can hold |e_1| ≤ band for ever (exact to the grid).

    The viable set V = {|e_1| ≤ b, |e_1 + sgn(e_0) τ e_0²| ≤ b} (τ the stopping constant) is
    bounded by the edges e_1 = −b (0 ≤ e_0 ≤ e*), e_1 = +b (−e* ≤ e_0 ≤ 0) and the
    stopping parabolas e_1 = ±b ∓ τ e_0²; the minimum over V of :func:`di_time` lies on
    that boundary, sampled at ``points`` points per piece.
    """
    tau = switching_curves.PY.di_tau(1.0, tau1, k)      # (5.8) in the units of k = û/τ_0
    if di_viable(p, q, band, tau):
        return 0.0
    reach = math.sqrt(2.0 * band / tau)
    up = np.linspace(0.0, min(hi, reach), points)
    dn = np.linspace(max(lo, -reach), 0.0, points)
    a = np.concatenate([up, up, dn, dn])
    c = np.concatenate([np.full(points, -band), band - tau * up * up,
                        np.full(points, band), -band + tau * dn * dn])
    return float(np.min(di_times(p, q, a, c, k, tau1, lo, hi)))


@dataclass(frozen=True)
class _DI:
    tau0: float
    tau1: float
    u_max: float
    x0_max: float

    def times(self, x0: float, x1: float, x1_ref: float, d: float, band: float | None) -> tuple[float, float | None]:
        k = self.u_max / self.tau0
        lo, hi = -self.x0_max - d, self.x0_max - d
        if not (lo - 1e-9 <= x0 - d <= hi + 1e-9):
            return math.nan, None
        p, q = x0 - d, x1 - x1_ref
        t = di_time(p, q, 0.0, 0.0, k, self.tau1, lo, hi)
        tb = None if band is None else di_band_time(p, q, band, k=k, tau1=self.tau1, lo=lo, hi=hi)
        return t, tb


def _di_of(pr) -> _DI:
    return _DI(pr.tau0, pr.tau1, pr.u_max, pr.x0_max)


# ----------------------------------------------------------------------------- per task
def _stpm():
    try:
        from baselines import stpm
    except Exception:           # noqa: BLE001 - the solver is another engineer's, optional here
        return None
    return stpm if hasattr(stpm, "solve") and hasattr(stpm.STPMResult, "band_time") else None


@lru_cache(maxsize=256)
def _stpm_solve(abstract, x: tuple, ref: float, d: float):
    """``stpm.solve`` once per process per (model, start, reference, load); None if infeasible."""
    stpm = _stpm()
    if stpm is None:
        return None
    try:
        res = stpm.solve(abstract, list(x), ref, d)
    except Exception:           # noqa: BLE001 - a failed solve is "no bound", not a crash
        return None
    return res if res.feasible and math.isfinite(res.time) else None


def _state_at(res, t: float) -> np.ndarray:
    """The optimal trajectory's state at time ``t`` [s] (exact propagation, segment by segment)."""
    pr = res.problem
    x = np.asarray(pr.x0, dtype=float)
    start = 0.0
    for u, dt in zip(res.sequence, res.durations):
        dt = max(float(dt), 0.0)
        if t <= start + dt:
            return pr.response(x, u * pr.u_max, np.array([t - start]))[-1]
        x = pr.response(x, u * pr.u_max, np.array([dt]))[-1]
        start += dt
    return x


def stpm_band_time(res, index: int, reference: float, band: float) -> float:
    """Band time [s] of an STPM optimal trajectory: ``res.band_time`` (the sample after the last
    one outside ``|x_index − reference| ≤ band``), refined by bisection between that sample
    and the one before (exact propagation) to ~1e-12 of the trajectory's length."""
    coarse = float(res.band_time(index, reference, band))
    if not 0.0 < coarse < math.inf:
        return coarse
    i = int(np.searchsorted(res.t, coarse))
    lo, hi = float(res.t[i - 1]), coarse
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        if abs(_state_at(res, mid)[index] - reference) > band:
            lo = mid
        else:
            hi = mid
    return hi


def _stpm_times(abstract, x: list[float], ref: float, d: float, band: float | None) -> tuple[float | None, float | None]:
    res = _stpm_solve(abstract, tuple(float(v) for v in x), float(ref), float(d))
    if res is None:
        return None, None
    # the controlled state is the chain's last one: x_2 (TI), x_3 (two-mass)
    return float(res.time), (None if band is None else stpm_band_time(res, len(x) - 1, ref, band))


def _abstract_start(task_id: str, params, actuation: str, sig: dict, ref: dict):
    """(kind, abstract params, start state, reference, reference name, source[, fixed load term])."""
    name = task_id.split("/")[-1]
    if name == "PMSMSpeed-v0":
        di = P.DIParams.from_pmsm_speed(params, P.T_MAX_PMSM_SPEED, actuation)
        return "di", di, [sig["T_e"], sig["omega"]], ref["omega"], "omega", "DI (7.13)"
    if name == "IMSpeed-v0":
        di = P.DIParams.from_im_speed(params, ref.get("psi", 0.6), P.T_MAX_IM, actuation)
        return "di", di, [sig["T_e"], sig["omega"]], ref["omega"], "omega", "DI (8.8)"
    if name == "IMFlux-v0":
        di = P.DIParams.from_im_flux(params, actuation)
        psi = sig["psi"]
        i_d = (sig["i_alpha"] * sig["psi_alpha"] + sig["i_beta"] * sig["psi_beta"]) / psi if psi > 0 else 0.0
        # the flux DI's "load" is the steady-state i_d* = |ψ_r|*/L_m (6.6)
        return "di_flux", di, [i_d, psi], ref["psi"], "psi", "flux DI (6.14)", ref["psi"] / params.L_m
    if name == "DoubleIntegrator-v0":
        return "di", params, [sig["x0"], sig["x1"]], ref["x1"], "x1", "DI (5.11)"
    if name == "PMSMTorque-v0":
        tau0 = 2 * params.L_q / (3 * params.p * params.psi_m)
        return "si", (tau0, P.u_max(params.v_dc, actuation)), [sig["T_e"]], ref["T_e"], "T_e", "SI (4.7)"
    if name == "TripleIntegrator-v0":
        return "stpm", params, [sig["x0"], sig["x1"], sig["x2"]], ref["x2"], "x2", "STPM TI (9.1)"
    if name == "PMSMPosition-v0":
        ti = P.TIParams.from_pmsm_position(params, P.T_MAX_PMSM_SPEED, P.OMEGA_MAX_POSITION, actuation)
        return "stpm", ti, [sig["T_e"], sig["omega"], sig["theta"]], ref["theta"], "theta", "STPM TI (9.5)"
    if name == "AbstractTwoMass-v0":
        return ("stpm", params, [sig["x0"], sig["x1"], sig["x2"], sig["x3"]], ref["x3"], "x3",
                "STPM TMS (10.11)")
    if name == "TwoMassTorsion-v0":
        tms = P.AbstractTwoMassParams.from_two_mass(params, P.T_MAX_TWO_MASS, actuation)
        x = [sig["T_e"], tms.k1 * (sig["T_e"] - tms.sigma * sig["T_s"]), sig["omega_m"] - sig["omega_l"], sig["T_s"]]
        return "stpm", tms, x, ref["T_s"], "T_s", "STPM TMS (10.12)"
    return None


def _times(kind: str, abstract, x: list[float], ref_value: float, d: float,
           band: float | None, solver: bool = True) -> tuple[float | None, float | None]:
    if kind == "si":
        tau0, u_max = abstract
        dist = abs(ref_value - x[0])
        t = dist * tau0 / u_max
        return t, (None if band is None else max(0.0, dist - band) * tau0 / u_max)
    if kind in ("di", "di_flux"):
        t, tb = _di_of(abstract).times(x[0], x[1], ref_value, d, band)
        return (None if math.isnan(t) else t), tb
    return _stpm_times(abstract, x, ref_value, d, band) if solver else (None, None)


#: The abstract envs: their model is the env's own, so their LP band bound is certified.
OWN_MODEL = ("DoubleIntegrator-v0", "TripleIntegrator-v0", "AbstractTwoMass-v0")
_KINDS = {"si": (ABSTRACT, ABSTRACT), "di": (ABSTRACT, ABSTRACT), "di_flux": (ESTIMATE, ESTIMATE),
          "stpm": (UPPER, UPPER)}


def case_bound(task_id: str, params, actuation: str, start: dict[str, float], reference: dict[str, float],
               load: float, load_step: tuple[float, float] | None, bands: dict[str, float],
               solver: bool = True, *, h: float | None = None, steps: int | None = None,
               stpm: bool = True) -> Bound | None:
    """The time-optimal bounds of one case, or None where the task has none (yet).

    Args:
        task_id: the env id. params: the env's plant parameters (``core.params``).
        actuation: ``"finite"`` or ``"continuous"`` (sets û).
        start: the plant signals at t = 0 (``Task.signals`` of the start state, SI floats).
        reference: the references (SI). load: the load (or abstract d) over the first period.
        load_step: (time [s], new load) or None. bands: band half-width per reference name.
        solver: use the solvers (STPM, band LP) for the tasks without an analytic bound
            (seconds to minutes per case); False gives the closed forms only.
        h, steps: the env's sampling period [s] and the case's last sample index; the band
            LP (:mod:`benchmarks.band_lp`) needs them.
        stpm: with ``solver``, also the STPM (exact arrival, minutes on some random starts);
            False: the LPs only (no ``t_min`` for the TI and two-mass tasks).

    Raises:
        ValueError / TypeError: naming the argument: a start signal, reference or load that is not
            a finite number, a band that is not a positive one, a load step not (time, load).
    """
    _check_case(start, reference, load, load_step, bands)
    spec = _abstract_start(task_id, params, actuation, start, reference)
    if spec is None:
        return None
    kind, abstract, x, ref_value, ref_name, source = spec[:6]
    name = task_id.split("/")[-1]
    band = bands.get(ref_name)
    d0 = spec[6] if len(spec) > 6 else load
    t_kind, b_kind = _KINDS[kind]
    if name == "DoubleIntegrator-v0":
        t_kind, b_kind = CERTIFIED, ESTIMATE        # continuous time: the LP is the sampled one
    base = _base_bound(kind, abstract, x, ref_value, d0, load_step, band, solver and stpm)
    if base is None:
        return None
    t_min, t_band, t_offset = base
    extra: dict = {"t_min_kind": t_kind, "band_kind": b_kind}
    if name == "PMSMTorque-v0" and solver and band is not None and h is not None and steps is not None:
        return _pmsm_torque_bound(params, start, ref_value, band, h, steps, actuation, t_min, t_band, source,
                                  extra)
    use_lp = solver and band is not None and h is not None and steps is not None and (
        kind == "stpm" or name == "DoubleIntegrator-v0")
    if not use_lp:
        if t_min is None:
            return None
        return Bound(t_min, t_band, source + (" after the load step" if t_offset else ""), t_offset, **extra)
    from . import band_lp

    case = band_lp.abstract_case(abstract, x, ref_value, band, h=h, steps=steps, load=d0, load_step=load_step)
    if kind == "stpm":
        extra["t_min_band_stpm"] = t_band
        guess_step = 1 if t_band is None else max(1, int(0.004 * t_band / h))
    else:
        extra["t_min_band_analytic"] = t_band
        guess_step = 1
    lp = band_lp.band_time(case, t_band, guess_step=guess_step)
    solves, wall, cpu = lp.solves, lp.seconds, lp.cpu_seconds
    if lp.time is not None and kind == "stpm":
        rest = band_lp.rest_time(case, lp.time, guess_step=max(1, lp.samples // 64))
        solves, wall, cpu = solves + rest.solves, wall + rest.seconds, cpu + rest.cpu_seconds
        extra["t_min_rest"] = rest.time
    elif lp.time is not None:           # the DI at rest in the band: analytic
        extra["t_min_rest"] = _di_rest_time(abstract, x, ref_value, d0, band)
    if lp.time is None:
        return None if t_min is None else Bound(t_min, t_band, source, t_offset, **extra)
    extra["band_kind"] = CERTIFIED if name in OWN_MODEL else ABSTRACT
    src = source + ", band: LP at h" + (" after the load step" if t_offset else "")
    return Bound(t_min, lp.time, src, t_offset, solve_s=wall, solve_cpu_s=cpu,
                 lp_solves=solves, **extra)


def _check_case(start: dict, reference: dict, load: float, load_step, bands: dict) -> None:
    """The numbers of :func:`case_bound`'s case: finite, the bands positive (else ValueError/TypeError)."""
    for arg, values in (("start", start), ("reference", reference), ("bands", bands)):
        if not isinstance(values, dict):
            raise TypeError(f"{arg}: expected a dict of numbers by name, got {type(values).__name__}")
        for name, v in values.items():
            checks.real(f"{arg}[{name!r}]", v, positive=arg == "bands")
    checks.real("load", load)
    checks.load_step("load_step", load_step)


def pmsm_torque_model(m, start: dict, T_ref: float, band: float, h: float, steps: int, actuation: str,
                      guess: float | None = None) -> tuple:
    """PMSMTorque's full dq model at the held speed (:mod:`benchmarks.pmsm_bounds`): the convex
    relaxation's result (certified lower bound of the admissible runs: the current circle widened
    by the admissibility tolerance of ``actuation``) and the nonlinear upper estimate started from
    it, for the plant ``m`` from the signals ``start`` to T* ``T_ref`` [N m] within ``band``
    over ``steps`` periods h [s]; ``guess``: a band time [s] to start the search from."""
    from . import pmsm_bounds
    from .admissibility import tolerance

    c = pmsm_bounds.TorqueCase(m, start["omega"], start["theta"], (start["i_alpha"], start["i_beta"]), h, steps,
                               T_ref, band, tolerance(actuation, "qtoc/PMSMTorque-v0"))
    lo = pmsm_bounds.lower_bound(c, None if guess is None else int(guess / h))
    # the upper estimate keeps |i| ≤ i_max, so it starts from the relaxation within i_max itself
    if c.excess_pct == 0:
        return lo, pmsm_bounds.upper_estimate(c, lo)
    within = pmsm_bounds.lower_bound(replace(c, excess_pct=0.0), lo.samples)
    up = pmsm_bounds.upper_estimate(c, within)
    return lo, replace(up, solves=up.solves + within.solves, seconds=up.seconds + within.seconds)


def _pmsm_torque_bound(m, start: dict, T_ref: float, band: float, h: float, steps: int, actuation: str,
                       t_min: float, t_band: float, source: str, extra: dict) -> Bound:
    """PMSMTorque: the full-model relaxation (certified, the headline) and its nonlinear upper
    estimate (:func:`pmsm_torque_model`); the simple-integrator band time stays as the
    closed-form figure."""
    lo, up = pmsm_torque_model(m, start, T_ref, band, h, steps, actuation, t_band)
    extra = dict(extra, t_min_band_analytic=t_band, t_min_model=lo.time, t_min_model_upper=up.time)
    wall, solves = lo.seconds + up.seconds, lo.solves + up.solves
    if lo.time is None:
        return Bound(t_min, t_band, source, solve_s=wall, lp_solves=solves, **extra)
    extra["band_kind"] = CERTIFIED
    return Bound(t_min, lo.time, source + ", band: dq model, hexagon, current circle (relaxation)",
                 solve_s=wall, lp_solves=solves, **extra)


def _base_bound(kind: str, abstract, x: list[float], ref_value: float, d0: float,
                load_step: tuple[float, float] | None, band: float | None,
                solver: bool) -> tuple[float | None, float | None, float] | None:
    """(t_min, t_min_band, t_offset) of the closed forms and the STPM; None: no bound at all."""
    t0, tb0 = _times(kind, abstract, x, ref_value, d0, band, solver)
    if load_step is None or kind in ("si", "di_flux"):
        return t0, tb0, 0.0
    t_s, new_load = load_step
    if t0 is None or t0 > 1e-9:
        return None if kind != "stpm" else (None, None, t_s)
    x_after = _steady(abstract, ref_value, d0) if kind == "stpm" else [d0, ref_value]
    t1, tb1 = _times(kind, abstract, x_after, ref_value, new_load, band, solver)
    if t1 is None:
        return None if kind != "stpm" else (None, None, t_s)
    tb = None if tb1 is None else (0.0 if tb1 == 0.0 and (tb0 or 0.0) == 0.0 else t_s + tb1)
    return t_s + t1, tb, t_s


def _di_rest_time(abstract, x: list[float], ref_value: float, d: float, band: float) -> float:
    """Least continuous time at which the DI rests (e_0 = 0) with |e_1| ≤ band."""
    di = _di_of(abstract)
    k = di.u_max / di.tau0
    p, q = x[0] - d, x[1] - ref_value
    if abs(p) < 1e-12 and abs(q) <= band:
        return 0.0
    t = di_times(p, q, np.zeros(2), np.array([-band, band]), k, di.tau1, -di.x0_max - d, di.x0_max - d)
    return float(np.min(t))


def _steady(abstract, ref_value: float, d: float) -> list[float]:
    if isinstance(abstract, P.TIParams):
        return [d, 0.0, ref_value]
    return list(steady_state.PY.two_mass_steady_state(abstract.sigma, abstract.k_d, abstract.omega_c, ref_value, d))


def ratio(t_target: float, bound: float | None, offset: float = 0.0,
          band_bound: float | None = None) -> float:
    """(t_target − offset) / (bound − offset): the time-optimality ratio of one case.

    ``offset`` is the load-step time of a case that starts at its target (the recovery is
    compared, not the idle time before the step). NaN when either time is missing, the
    bound is not after the offset, or ``band_bound`` is 0 (the optimum never leaves the
    band, so there is nothing to compare).
    """
    if bound is None or t_target is None or not math.isfinite(t_target) or not bound - offset > 0:
        return math.nan
    if band_bound is not None and band_bound == 0.0:
        return math.nan
    return max(t_target - offset, 0.0) / (bound - offset)
