"""The multiple-shooting NLP of benchmarks.collocation: its symbolic plant is the env's compiled
one, and on the abstract linear models (convex) it reproduces the certified band LP."""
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
