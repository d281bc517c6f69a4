"""The multiple-shooting NLP of benchmarks.collocation: its symbolic plant is the env's compiled
one, and on the abstract linear models (convex) it reproduces the certified band LP."""
import math

import numpy as np
import pytest
import gymnasium as gym

import baselines
from benchmarks import band_lp, collocation
from qtoc_envs.physics import params as P
from qtoc_envs.physics.plants import PLANTS
from qtoc_envs.tasks import TASKS


def _plant_tasks():
    seen = {}
    for task in TASKS.values():
        seen.setdefault(task.plant, task)
    return sorted(seen.items())


@pytest.mark.parametrize("plant_name,task", _plant_tasks(), ids=lambda v: v if isinstance(v, str) else "")
def test_symbolic_rhs_and_step_equal_the_compiled_plant(plant_name, task):
    """Random states, inputs and loads: the CasADi right-hand side, RK4 step (2 sub-steps) and
    signals equal the compiled plant's (``Plant.rhs``, ``Plant.integrate``, ``Task.signals``)
    to 1e-9 relative."""
    plant = PLANTS[plant_name]
    params = task.make_params("continuous", 565.0)
    kernel = params.kernel()
    rng = np.random.default_rng(7)
    n, m = plant.n_state, plant.input_dim
    x = rng.normal(size=(20, n)) * np.r_[8.0, 8.0, 300.0, 3.0, 5.0, 300.0][:n]
    u = rng.normal(size=(20, m)) * (200.0 if m == 2 else 1.0)
    d = rng.normal(size=20)
    f = collocation.symbolic_rhs(plant, kernel)
    F = collocation.step_function(plant, kernel, 40e-6, 2)
    ref = plant.rhs(x, u, d, kernel)
    step = plant.integrate(x, u, d, kernel, 40e-6, 2)
    names = tuple(task.signals(x, params))
    y = collocation.signal_function(task, params, names, n)
    sig = task.signals(x, params)
    for k in range(20):
        got = np.asarray(f(x[k], u[k], d[k])).ravel()
        np.testing.assert_allclose(got, ref[k], rtol=1e-9, atol=1e-9 * np.max(np.abs(ref[k])))
        got = np.asarray(F(x[k], u[k], d[k])).ravel()
        np.testing.assert_allclose(got, step[k], rtol=1e-9, atol=1e-9 * np.max(np.abs(step[k])))
        got = np.asarray(y(x[k])).ravel()
        np.testing.assert_allclose(got, [sig[j][k] for j in names], rtol=1e-9, atol=1e-12)


def _shooting_and_lp(env_id, actuation, reset_kwargs, steps, sampling_time=None):
    kw = {} if sampling_time is None else {"sampling_time": sampling_time}
    env = gym.make(env_id, actuation=actuation, **kw)
    c = collocation.from_env(env, reset_kwargs, steps)
    core = env.unwrapped.core
    (name, ref, band), = c.bands
    lc = band_lp.abstract_case(core.params, c.x_init, ref, band, h=core.h, steps=steps, load=float(c.loads[0]))
    X, U = collocation.trajectory(env, reset_kwargs, baselines.make("sqtoc", env), steps)
    nlp = collocation.least_band_sample(c, (X, U), None, step=4)
    lp = band_lp.band_time(lc, None if nlp.time is None else nlp.time + 4 * core.h, guess_step=4)
    env.close()
    return lp, nlp


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_shooting_reproduces_the_band_lp_on_the_two_mass_step(actuation):
    """AbstractTwoMass thesis step 0 → 7 N m over the whole 20 ms: the NLP's least band sample
    is the certified LP's (5.008 ms finite h, 5.024 ms continuous h) within 0.5 %."""
    steps = 651 if actuation == "finite" else 434
    lp, nlp = _shooting_and_lp("qtoc/AbstractTwoMass-v0", actuation, {"seed": 0, "options": {"scenario": "step"}},
                               steps)
    assert lp.exact and nlp.samples is not None
    assert abs(nlp.time - lp.time) <= 0.005 * lp.time, (nlp.samples, lp.samples)


def test_shooting_reproduces_the_band_lp_on_a_ti_move():
    """TI move 0 → 0.5 (band 0.05) at h = 4 finite periods over 60 ms: the NLP's least band
    sample is the LP's within 0.5 %."""
    h = 4 * P.H_FINITE
    rk = {"seed": 0, "options": {"state": {"x0": 0.0, "x1": 0.0, "x2": 0.0}, "reference": {"x2": 0.5},
                                 "load": {"d": 0.0}}}
    lp, nlp = _shooting_and_lp("qtoc/TripleIntegrator-v0", "continuous", rk, int(0.06 / h), h)
    assert lp.exact and nlp.samples is not None
    assert abs(nlp.time - lp.time) <= 0.005 * lp.time, (nlp.samples, lp.samples)


def test_bad_steps_names_the_argument():
    env = gym.make("qtoc/TripleIntegrator-v0")
    with pytest.raises(ValueError, match="steps"):
        collocation.from_env(env, {"seed": 0}, 0)


def test_two_mass_torsion_model_bound_is_replayed_in_the_env():
    """TwoMassTorsion continuous thesis step, ``case_bound(case, "model")``: the NLP's band
    time is an upper estimate made real by the replay (its measured t_target is at most N·h:
    the env's own step holds the band from N on), no later than the SQTOC warm start, with no
    soft-limit violation; the headline table shows it with its kind."""
    from benchmarks.bounds import UPPER
    from benchmarks.episode import case_bound
    from benchmarks.scenarios import cases
    from benchmarks.tables import headline, joined

    (case,) = [c for c in cases("thesis", ["TwoMassTorsion"], ["continuous"]) if c.name == "step"]
    b = case_bound(case, "model")
    assert b["model_kind"] == UPPER and b["mode"] == "model"
    assert b["t_min_model"] <= b["t_min_model_nlp"] + 1e-12
    assert b["t_min_model"] <= b["t_min_model_start"]
    assert b["model_violations"] == 0
    assert case_bound(case, "all")["t_min_model"] == b["t_min_model"]        # the cached entry, merged
    rows = {f"{case.key}|p": {"env": case.env_id, "actuation": case.actuation, "case": "step", "policy": "p",
                              "status": "ok", "t_target": 1.1 * b["t_min_band"], "primary": "T_s"}}
    head = headline(joined(rows, {case.key: b}))
    assert "| t_min model [ms] | model kind |" in head[0] and f"| {b['t_min_model'] * 1e3:.4g} | upper estimate |" in head[2]


@pytest.mark.slow
def test_doubling_the_rk4_substeps_moves_the_two_mass_band_time_less_than_half_a_percent():
    """Mesh refinement inside each hold interval: the TwoMassTorsion continuous thesis step's
    NLP band time with twice the env's RK4 sub-steps per period is within 0.5 % of the one with
    the env's own (the issue's criterion; ``python -m benchmarks.collocation --refine``)."""
    from benchmarks.scenarios import cases

    (case,) = [c for c in cases("thesis", ["TwoMassTorsion"], ["continuous"]) if c.name == "step"]
    base = collocation.solve_drive(case)
    fine = collocation.solve_drive(case, substep_factor=2)
    assert base.result.time is not None and fine.result.time is not None
    assert abs(fine.result.time / base.result.time - 1) < 0.005, (base.result.samples, fine.result.samples)


@pytest.mark.slow
def test_the_base_solution_is_a_witness_for_twice_the_substeps():
    """The mesh study as ``python -m benchmarks.collocation --refine TwoMassTorsion --variants
    substeps`` runs it: the base's band sample N_c (109), resampled, meets the NLP with twice the
    RK4 sub-steps without a solve, and N_c − ⌈0.005 N_c⌉ is infeasible there: the sub-step
    refinement moves the best-found band time by less than 0.5 %."""
    rows = collocation.refinement("TwoMassTorsion", ("substeps",))
    assert [r["variant"] for r in rows] == [collocation.REFINEMENTS[v][0] for v in ("base", "substeps")]
    base, fine = rows
    g = base["samples"]
    assert fine["checks"][0] == {"N": g, "feasible": True, "status": "start meets the band", "iterations": 0}
    assert [(k["N"], k["feasible"]) for k in fine["checks"]] == [(g, True), (g - math.ceil(0.005 * g), False)]
    assert fine["time"] == base["time"]


def test_bad_refinement_arguments_name_the_argument():
    with pytest.raises(ValueError, match="start"):
        collocation.refinement("TwoMassTorsion", ("substeps",), start="sqtoc")
    with pytest.raises(ValueError, match="variants"):
        collocation.refinement("TwoMassTorsion", ("quarter",))


def test_bad_substep_factor_names_the_argument():
    from benchmarks.scenarios import cases

    (case,) = [c for c in cases("thesis", ["TwoMassTorsion"], ["continuous"]) if c.name == "step"]
    with pytest.raises(ValueError, match="substep_factor"):
        collocation.solve_drive(case, substep_factor=0)


def test_every_case_says_its_model_kind_or_why_it_has_none():
    """The model column is never a silent blank: in the random suite's default mode
    (``analytic``) PMSMTorque's relaxation is solved (certified, ≤ the upper estimate beside it);
    a continuous drive case without an NLP says ``not computed (run --bounds model)``, a finite
    one ``none (finite actuation)``, an abstract env ``none (abstract env)``, a load step
    ``none (load step)``."""
    from benchmarks.bounds import CERTIFIED
    from benchmarks.episode import NOT_COMPUTED, case_bound
    from benchmarks.scenarios import cases

    for act in ("finite", "continuous"):
        (torque,) = cases("random", ["PMSMTorque"], [act], n_random=1)
        b = case_bound(torque, "analytic")
        assert b["model_kind"] == CERTIFIED and 0 < b["t_min_model"] <= b["t_min_model_upper"]
    (speed_c,) = cases("random", ["PMSMSpeed"], ["continuous"], n_random=1)
    (speed_f,) = cases("random", ["PMSMSpeed"], ["finite"], n_random=1)
    (di,) = cases("random", ["DoubleIntegrator"], ["continuous"], n_random=1)
    (load,) = [c for c in cases("thesis", ["PMSMSpeed"], ["continuous"]) if c.name == "load_step"]
    assert case_bound(speed_c, "analytic")["model_kind"] == NOT_COMPUTED
    assert case_bound(speed_f, "analytic")["model_kind"] == "none (finite actuation)"
    assert case_bound(di, "analytic")["model_kind"] == "none (abstract env)"
    assert case_bound(load, "analytic")["model_kind"] == "none (load step)"
    for b in (case_bound(speed_c, "analytic"), case_bound(di, "analytic")):
        assert b.get("t_min_model") is None
