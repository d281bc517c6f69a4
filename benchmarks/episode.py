"""Run one benchmark case with one policy, record the trajectory, compute its metrics.

The trajectory comes from what the env returns: the observation goes to the policy, the
state, references and the applied switching state / duty cycles / input level are read
from ``info`` after each step; the decision is timed around ``predict`` alone. The band
of each controlled quantity is the one the env set at reset (``info["band"]``, from
``DriveCore.reset_rows``); the start state and load come from the reset's ``info`` too.
The one private read is the scheduled load step (:func:`load_step`).
"""
from __future__ import annotations

import dataclasses
import io
import json
import math
import time
import traceback
from pathlib import Path

import gymnasium as gym
import numpy as np

import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs import checks

from . import bound_cache, bounds, policies
from .metrics import Channel, LimitTrace, Trajectory, compute
from .scenarios import Case

#: SI units of the signals, for the tables.
UNITS = {"T_e": "N m", "omega": "rad/s", "theta": "rad", "psi": "Wb", "T_s": "N m", "x0": "", "x1": "",
         "x2": "", "x3": ""}


def make_env(case: Case, observation: str = "full", **kwargs):
    """The case's env; ``kwargs``: interface kwargs a policy needs (``policies.env_kwargs``) and
    any other constructor arguments (``delay``, ``sampling_time``, ``v_dc`` …)."""
    return gym.make(case.env_id, actuation=case.actuation, observation=observation, **kwargs)


def load_step(env) -> tuple[float, float] | None:
    """The episode's scheduled load step (time [s], load after it) or None, after a reset
    (the env's ``scheduled_load_step``)."""
    return env.unwrapped.scheduled_load_step


def _start(env, case: Case) -> tuple[dict, dict, dict, float, tuple[float, float] | None]:
    """Reset ``env`` to the case; return (start signals, references, bands, load, load step)."""
    u = env.unwrapped
    _, info = u.reset(**case.reset_kwargs())
    core = u.core
    x = np.array([[info["state"][n] for n in core.state_names]])
    sig = {k: float(v[0]) for k, v in core.task.signals(x, core.params).items()}
    return sig, dict(info["reference"]), dict(info["band"]), float(info["load"][core.load_name]), load_step(env)


def case_bands(case: Case) -> dict[str, float]:
    """The band per reference name the env sets for ``case`` (``info["band"]`` at reset)."""
    env = make_env(case)
    try:
        return dict(env.unwrapped.reset(**case.reset_kwargs())[1]["band"])
    finally:
        env.close()


def case_steps(case: Case, h: float) -> int:
    """The case's number of periods at the sampling period ``h`` [s] (its last sample index)."""
    return max(1, int(math.floor(case.duration / h + 1e-9)))


def _check_case(case: object) -> None:
    if not isinstance(case, Case):
        raise TypeError(f"case: expected a benchmarks.scenarios.Case (from scenarios.cases), got "
                        f"{type(case).__name__} {checks.show(case)}")


#: The model kind of a case without ``t_min_model`` when its NLP was not asked for.
NOT_COMPUTED = "not computed (run --bounds model)"


def case_bound(case: Case, mode: str = "all") -> dict:
    """The case's time-optimal bounds (``benchmarks.bounds``) as a JSON-able dict.

    ``mode``: ``"model"`` (everything of ``"all"`` and the drives' full-model NLP,
    ``benchmarks.collocation``), ``"all"`` (closed forms and the solvers: STPM, band LP,
    PMSMTorque relaxation), ``"lp"`` (the same without the STPM: no exact-arrival time for the
    TI and two-mass tasks) or ``"analytic"`` (closed forms only).
    Read from and written to the on-disk cache (``benchmarks.bound_cache``): ``solve_s`` and
    ``solve_cpu_s`` are the wall and CPU seconds of the solve that made it. The full-model
    figure (``t_min_model`` and its ``model_kind``) is cached apart and merged in every mode
    where the cache has it; PMSMTorque's relaxation (< 1 CPU-s a case) is solved in every
    mode, the other drives' NLPs only in ``"model"``. A case without the figure says why in
    ``model_kind`` (:func:`model_absence`).
    """
    _check_case(case)
    checks.choice("mode", mode, bounds.MODES)
    base = "all" if mode == "model" else mode
    out, inputs = _base_bound(case, base)
    if out.get("t_min_model") is not None:      # PMSMTorque's relaxation (bounds.Bound.t_min_model)
        out.setdefault("model_kind", bounds.CERTIFIED)
    model_inputs = {**inputs, "mode": "model"}
    stem = bound_cache.key(model_inputs, bounds.VERSION)
    model = bound_cache.get(stem, model_inputs)
    if model is None and out.get("t_min_model") is None:
        if case.env_id == TORQUE_ID:
            model = _torque_model(case)
        elif mode == "model":
            from . import collocation

            model = collocation.model_bound(case)
        if model is not None:       # None: no full-model NLP for this case (nothing to cache)
            model = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in model.items()}
            bound_cache.put(stem, model_inputs, model)
    if model is not None and model.get("t_min_model") is not None:
        out.update(model)
    if out.get("t_min_model") is None:
        out["model_kind"] = model_absence(case, inputs, mode, model)
    if mode == "model":
        out["mode"] = "model"
    return out


TORQUE_ID = "qtoc/PMSMTorque-v0"


def _torque_model(case: Case) -> dict:
    """PMSMTorque's full-model figures (``bounds.pmsm_torque_model``: the relaxation, certified,
    and the upper estimate) of ``case`` with their wall/CPU seconds."""
    env = make_env(case)
    core = env.unwrapped.core
    sig, ref, bands, _, _ = _start(env, case)
    steps = case_steps(case, core.h)
    env.close()
    (name, T_ref), = ref.items()
    t0, c0 = time.perf_counter(), time.process_time()
    lo, up = bounds.pmsm_torque_model(core.params, sig, T_ref, bands[name], core.h, steps, case.actuation)
    return {"t_min_model": lo.time, "t_min_model_upper": up.time,
            "model_kind": None if lo.time is None else bounds.CERTIFIED,
            "model_source": "dq model, hexagon, current circle (relaxation)", "model_solves": lo.solves + up.solves,
            "model_solve_s": time.perf_counter() - t0, "model_solve_cpu_s": time.process_time() - c0}


def model_absence(case: Case, inputs: dict, mode: str, model: dict | None) -> str:
    """Why ``case`` has no ``t_min_model`` (the table's model kind): an abstract env (its band
    bound is its own model's), finite actuation or a load step (no full-model NLP), a solve
    that found nothing, or an NLP not asked for (:data:`NOT_COMPUTED`)."""
    from qtoc_envs.tasks import TASKS

    from .collocation import DRIVES

    if TASKS[case.env_id].is_abstract:
        return "none (abstract env)"
    if model is not None:
        return "none (no solution found)"
    if case.env_id.split("/")[-1] not in DRIVES:
        return "none"
    if case.actuation != "continuous":
        return "none (finite actuation)"
    if inputs.get("load_step") is not None:
        return "none (load step)"
    return NOT_COMPUTED


def _base_bound(case: Case, mode: str) -> tuple[dict, dict]:
    """(the bound dict of :func:`case_bound` without the full-model NLP, its cache inputs)."""
    env = make_env(case)
    core = env.unwrapped.core
    sig, ref, bands, load, step = _start(env, case)
    steps = case_steps(case, core.h)
    inputs = {"env": case.env_id, "actuation": case.actuation, "params": repr(core.params), "start": sig,
              "reference": ref, "bands": bands, "load": load, "load_step": step, "h": core.h, "steps": steps,
              "mode": mode}
    stem = bound_cache.key(inputs, bounds.VERSION)
    hit = bound_cache.get(stem, inputs)
    if hit is not None:
        env.close()
        return hit, inputs
    b = bounds.case_bound(case.env_id, core.params, case.actuation, sig, ref, load, step, bands,
                          solver=mode in ("all", "lp"), h=core.h, steps=steps, stpm=mode == "all")
    env.close()
    if b is None:
        out = {"t_min": None, "t_min_band": None, "bound": None, "t_offset": 0.0}
    else:
        out = dataclasses.asdict(b)
        out["bound"] = out.pop("source")
    out = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
    out.update(mode=mode, version=bounds.VERSION)
    bound_cache.put(stem, inputs, out)
    return out, inputs


def _physics_terms(core, sig: dict, params) -> tuple:
    """The MTPA residual's and the copper losses' terms of the episode's plant ``params``."""
    fam = core.task.family
    if fam in ("pmsm", "two_mass"):
        m = params if fam == "pmsm" else params.motor
        k = (m.L_d - m.L_q) / m.psi_m
        return (sig["i_d"], sig["i_q"], k), ((m.r_s, sig["i_mag"] ** 2),)
    if fam == "im":
        m = params
        i_ra = (sig["psi_alpha"] - m.L_m * sig["i_alpha"]) / m.L_r
        i_rb = (sig["psi_beta"] - m.L_m * sig["i_beta"]) / m.L_r
        return None, ((m.r_s, sig["i_mag"] ** 2), (m.r_r, i_ra ** 2 + i_rb ** 2))
    return None, ()


def _save_trace(path: Path, t: np.ndarray, sig: dict, meta: dict) -> None:
    """The trace ``path`` (.npz), written atomically (``benchmarks.tables.atomic_write``)."""
    from .tables import atomic_write          # tables imports this module

    buf = io.BytesIO()
    np.savez_compressed(buf, t=t.astype(np.float32), meta=np.array(json.dumps(meta)),
                        **{f"s_{k}": np.asarray(v, dtype=np.float32) for k, v in sig.items()})
    atomic_write(path, buf.getvalue())


def trace_name(case: Case, spec: str) -> str:
    safe = lambda s: "".join(c if c.isalnum() or c in "-_." else "_" for c in s)   # noqa: E731
    return f"{safe(case.env_id.split('/')[1])}__{case.actuation}__{case.name}__{safe(spec)}.npz"


def run_case(case: Case, spec: str, observation: str = "full", trace_dir: str | None = None,
             env_kwargs: dict | None = None) -> dict:
    """Run ``spec`` on ``case``; a result row (``status`` "ok", "n/a" or "error").

    ``env_kwargs``: further arguments of the case's env (:func:`make_env`); the case
    still runs for ``case.duration`` seconds, at the env's own sampling period.

    KeyboardInterrupt propagates (an interrupted run keeps the cases already written).
    """
    _check_case(case)
    row = {"key": f"{case.key}|{spec}", "env": case.env_id, "actuation": case.actuation, "suite": case.suite,
           "case": case.name, "seed": case.seed, "policy": spec, "duration": case.duration}
    wall = time.perf_counter()
    try:
        env = make_env(case, observation, **{**policies.env_kwargs(spec), **(env_kwargs or {})})
        policy = policies.build(spec, env)
        if policy is None:
            row["status"] = "n/a"
            return row
        row.update(_episode(env, case, policy, spec, trace_dir))
        row["status"] = "ok"
        env.close()
    except Exception as exc:          # noqa: BLE001 - a failing policy is a result, not a crash
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=6)
    row["wall_s"] = time.perf_counter() - wall
    row["finished_at"] = time.time()
    return row


def batchable(cases: list[Case]) -> bool:
    """Whether :func:`run_cases` runs ``cases`` as one batch: at least two cases of one env,
    actuation and suite, of one duration and all random resets (no scenario: one reset option
    for all, and no traces, which only the thesis step writes)."""
    c0 = cases[0] if cases else None
    return len(cases) > 1 and all(
        c.scenario is None and (c.env_id, c.actuation, c.suite, c.duration) == (c0.env_id, c0.actuation, c0.suite,
                                                                                c0.duration) for c in cases)


def run_cases(cases: list[Case], spec: str, observation: str = "full", trace_dir: str | None = None,
              env_kwargs: dict | None = None) -> list[dict]:
    """The rows of :func:`run_case` for each of ``cases``, the same numbers; a :func:`batchable`
    list runs as one batch: the cases' plants in one vector env (``qtoc_envs.vector``, whose
    sub-env i reproduces the scalar env reset with the same seed), stepped by one compiled call
    per sample, each case with its own policy object whose ``predict`` is called, and timed,
    on that case's observation alone, as in the scalar episode. Rows whose policy raises are
    error rows, as in :func:`run_case`; anything the batch cannot reproduce (a step that
    raises, e.g. on an invalid action, an episode longer than the vector env's truncation)
    runs the cases one by one instead. ``wall_s`` of a batched row is the batch's wall time
    divided among its cases.

    KeyboardInterrupt propagates.
    """
    if not batchable(cases):
        return [run_case(c, spec, observation, trace_dir, env_kwargs) for c in cases]
    try:
        rows = _run_batch(cases, spec, observation, {**policies.env_kwargs(spec), **(env_kwargs or {})})
    except _Unbatchable:
        rows = None
    return rows if rows is not None else [run_case(c, spec, observation, trace_dir, env_kwargs) for c in cases]


class _Unbatchable(Exception):
    """The batch cannot reproduce the scalar episodes; :func:`run_cases` runs them one by one."""


def _run_batch(cases: list[Case], spec: str, observation: str, kwargs: dict) -> list[dict]:
    wall = time.perf_counter()
    c0 = cases[0]
    n_cases = len(cases)
    try:
        env = make_env(c0, observation, **kwargs)
        made = [policies.build(spec, env) for _ in cases]
        env.close()
        vec = gym.make_vec(c0.env_id, num_envs=n_cases, vectorization_mode="vector_entry_point",
                           actuation=c0.actuation, observation=observation, **kwargs)
    except Exception as exc:          # noqa: BLE001 - run_case makes the same error (or n/a) rows
        raise _Unbatchable from exc
    if made[0] is None or len({id(p) for p in made}) < n_cases:
        raise _Unbatchable           # n/a, or one object for every case (a module:attr instance)
    u = vec.unwrapped
    core = u.core
    n = case_steps(c0, core.h)
    if n > core.max_episode_steps or n > (u.max_episode_steps or n) or core.decision_interval != 1:
        vec.close()
        raise _Unbatchable           # the vector env would truncate and reset mid-case
    obs, info = vec.reset(seed=[c.seed for c in cases], options=None)
    ref0 = {name: v.copy() for name, v in info["reference"].items() if not name.startswith("_")}
    band0 = {name: v.copy() for name, v in info["band"].items() if not name.startswith("_")}
    load0 = info["load"][core.load_name].copy()
    for p in made:
        policies.reset(p)
    names = core.state_names
    n_state = len(names)
    states = np.empty((n + 1, n_cases, n_state))
    for j, name in enumerate(names):
        states[0, :, j] = info["state"][name]
    key = core.applied_key
    applied = np.empty((n, n_cases, 3)) if key == "duty_cycles" else np.empty((n, n_cases))
    decision = np.empty((n, n_cases))
    actions = np.zeros((n_cases,) + u.single_action_space.shape)     # float64, as step_raw's buffer
    m = [n] * n_cases
    terminated = [False] * n_cases
    tripped: list[str | None] = [None] * n_cases
    errors: dict[int, dict] = {}
    active = list(range(n_cases))
    clock = time.perf_counter
    for k in range(n):
        for i in active:
            try:
                t0 = clock()
                action, _ = made[i].predict(obs[i], deterministic=True)
                decision[k, i] = clock() - t0
            except Exception as exc:          # noqa: BLE001 - as run_case: the case's error row
                errors[i] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=6)}
                continue
            actions[i] = action
        if errors:
            active = [i for i in active if i not in errors]
            if not active:
                break
        try:
            obs, states[k + 1], info = u.step_arrays(actions)
        except Exception as exc:          # noqa: BLE001 - e.g. an invalid action: run_case's own error rows
            vec.close()
            raise _Unbatchable from exc
        if key is not None:
            applied[k] = info[key]
        term = info["terminated"]
        if term.any():
            for i in np.flatnonzero(term):
                if i in active:
                    m[i] = k + 1
                    terminated[i] = True
                    tripped[i] = info["tripped"][i] or ("numerical_blowup" if info["numerical_blowup"][i] else None)
            active = [i for i in active if not terminated[i]]
            if not active:
                break
    every = decision_every(made[0])
    plants = u.episode_params
    loads = u.scheduled_load_steps
    rows = []
    for i, case in enumerate(cases):
        row = {"key": f"{case.key}|{spec}", "env": case.env_id, "actuation": case.actuation, "suite": case.suite,
               "case": case.name, "seed": case.seed, "policy": spec, "duration": case.duration}
        if i in errors:
            row["status"] = "error"
            row.update(errors[i])
        else:
            ref = {name: float(v[i]) for name, v in ref0.items()}
            band = {name: float(v[i]) for name, v in band0.items()}
            row.update(_episode_row(core, case, spec, None, states[:m[i] + 1, i], applied[:m[i], i],
                                    decision[:m[i], i], every, terminated[i], tripped[i], plants[i], ref, band,
                                    float(load0[i]), loads[i]))
            row["status"] = "ok"
        rows.append(row)
    vec.close()
    share = (time.perf_counter() - wall) / n_cases
    for row in rows:
        row["wall_s"] = share
        row["finished_at"] = time.time()
    return rows


def run_policy(case: Case, policy, observation: str = "full", env_kwargs: dict | None = None) -> dict:
    """The metrics of one episode of ``policy`` (an object with ``predict``) on ``case``: the
    row :func:`run_case` records, without the trace (``env_kwargs``: interface kwargs of the
    case's env, e.g. a learned agent's ``command``)."""
    _check_case(case)
    if not callable(getattr(policy, "predict", None)):
        raise TypeError(f"policy: expected an object with predict(obs, deterministic=True), got "
                        f"{type(policy).__name__}")
    env = make_env(case, observation, **(env_kwargs or {}))
    try:
        return _episode(env, case, policy, "policy", None)
    finally:
        env.close()


def decision_every(policy) -> int:
    """K of a policy that decides on samples 0, K, 2K, … and holds the action in between (its
    ``decision_interval`` attribute, as ``agents.run_folder.RunPolicy`` has); 1 otherwise."""
    k = getattr(policy, "decision_interval", 1)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"policy.decision_interval: expected a positive integer, got {k!r}")
    return int(k)


def _episode(env, case: Case, policy, spec: str, trace_dir: str | None) -> dict:
    u = env.unwrapped
    core = u.core
    obs, info = u.reset(**case.reset_kwargs())
    policies.reset(policy)
    band = dict(info["band"])
    ref = dict(info["reference"])
    load0 = float(info["load"][core.load_name])
    scheduled = load_step(env)
    n = case_steps(case, core.h)
    n_state = len(core.state_names)
    states = np.empty((n + 1, n_state))
    states[0] = np.fromiter(info["state"].values(), float, n_state)
    key = core.applied_key
    applied = np.empty((n, 3)) if key == "duty_cycles" else np.empty(n)
    decision = np.empty(n)
    clock = time.perf_counter
    m = n
    terminated = False
    tripped = None
    step = u.step
    for k in range(n):
        t0 = clock()
        action, _ = policy.predict(obs, deterministic=True)
        decision[k] = clock() - t0
        obs, _, term, _, info = step(action)
        states[k + 1] = np.fromiter(info["state"].values(), float, n_state)
        if key is not None:
            applied[k] = info[key]
        if term:
            m = k + 1
            terminated = True
            tripped = info.get("tripped") or ("numerical_blowup" if info.get("numerical_blowup") else None)
            break
    return _episode_row(core, case, spec, trace_dir, states[:m + 1], applied[:m], decision[:m],
                        decision_every(policy), terminated, tripped, u.episode_params, ref, band, load0, scheduled)


def _episode_row(core, case: Case, spec: str, trace_dir: str | None, states: np.ndarray, applied: np.ndarray,
                 decision: np.ndarray, every: int, terminated: bool, tripped: str | None, plant, ref: dict,
                 band: dict, load0: float, scheduled: tuple[float, float] | None) -> dict:
    """The row of one recorded episode: ``states`` (m + 1, n_state) from the start, ``applied``
    (m,) or (m, 3) (``core.applied_key``), ``decision`` (m,) [s] the time of every ``predict``
    call (those on samples 0, K, 2K, … decide: ``every`` = K), ``plant`` the episode's
    parameters, ``ref``/``band``/``load0``/``scheduled`` from its reset."""
    task = core.task
    m = states.shape[0] - 1
    t = np.arange(m + 1) * core.h
    sig = task.signals(states, plant)
    channels = tuple(Channel(name, sig[c.signal], ref[name], band[name]) for name, c in task.controlled.items())
    limits = tuple(LimitTrace(lim.signal, sig[lim.signal], lim.soft) for lim in task.limits if lim.soft is not None)
    mtpa, copper = _physics_terms(core, sig, plant)
    key = core.applied_key
    levels = (applied - 1.0) * core.u_max if key == "action_index" else None
    tr = Trajectory(t, core.h, channels, limits,
                    switching=applied.astype(np.int64) if key == "switching_state" else None,
                    duty=applied if key == "duty_cycles" else None, levels=levels, mtpa=mtpa, copper=copper,
                    decision_s=decision[::every], decision_period=every * core.h,
                    load_step_time=None if scheduled is None else scheduled[0],
                    terminated=terminated)
    met = compute(tr)
    out = {"h": core.h, "steps": m, "tripped": tripped, "primary": next(iter(task.controlled))}
    for k in ("t_target", "t_rise", "settled", "terminated", "overshoot_pct", "f_sw", "violations",
              "worst_excess_pct", "mtpa_rms", "copper_w", "copper_j", "decision_us_median", "decision_us_p99",
              "rtf"):
        out[k] = met[k]
    for name, c in met["channels"].items():
        for field in ("band", "step", "overshoot_pct", "rms", "ripple", "load_dip"):
            out[f"{name}.{field}"] = c[field]
    for name, lim in met["limits"].items():
        out[f"viol.{name}"] = lim["count"]
        out[f"excess.{name}"] = lim["worst_excess"]
    if trace_dir is not None and case.scenario == "step":
        meta = {"env": case.env_id, "actuation": case.actuation, "policy": spec, "reference": ref,
                "band": band, "load": load0, "t_target": met["t_target"]}
        _save_trace(Path(trace_dir) / trace_name(case, spec), t, sig, meta)
    return out
