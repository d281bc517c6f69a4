"""The model contract: ``gym.make(id, params=…)`` and ``baselines.make(name, env, model=…)``.

* ``params``: the plant runs on the given parameters — checked against ``solve_ivp`` of a dq
  model written here (not the plant's code) and against the abstract DI's closed form; the
  defaults are unchanged; bad values are errors naming ``params[field]``.
* ``model``: a controller's own parameter set (default: the env's, including its ``params``);
  every part of a measured-mode policy (the inner policy, the EKF) is built on it; a wrong
  model changes the closed loop, the env does not change.
"""
from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import baselines
import qtoc_envs
from benchmarks.episode import run_case
from benchmarks.scenarios import cases
from qtoc_envs.physics import params as P

PMSM_OVERRIDE = {"r_s": 2.9, "psi_m": 0.2, "L_d": 7.0e-3, "L_q": 13.5e-3, "J_m": 6.0e-3}


def _pmsm_dq(t, x, v_ab, t_l, m):
    """PMSM in the rotor frame, (2.28)–(2.31): x = (i_d, i_q, ω, θ), v_αβ and the load T_l [N m]
    held over the step."""
    i_d, i_q, w, th = x
    c, s = math.cos(th), math.sin(th)
    v_d = c * v_ab[0] + s * v_ab[1]
    v_q = -s * v_ab[0] + c * v_ab[1]
    t_e = 1.5 * m["p"] * (m["psi_m"] * i_q + (m["L_d"] - m["L_q"]) * i_d * i_q)
    return [(v_d - m["r_s"] * i_d + w * m["L_q"] * i_q) / m["L_d"],
            (v_q - m["r_s"] * i_q - w * (m["L_d"] * i_d + m["psi_m"])) / m["L_q"],
            m["p"] / m["J_m"] * (t_e - t_l), w]


def _to_dq(s):
    c, n = math.cos(s["theta"]), math.sin(s["theta"])
    return [c * s["i_alpha"] + n * s["i_beta"], -n * s["i_alpha"] + c * s["i_beta"], s["omega"], s["theta"]]


def _distance(a, b) -> float:
    """Largest error of (i_d, i_q) over 10 A, ω over 1000 rad/s and the wrapped θ over 10 rad."""
    d = np.abs(a - b)
    d[3] = abs(math.remainder(a[3] - b[3], 2 * math.pi))
    return float(np.max(d / np.array([10.0, 10.0, 1e3, 10.0])))


def test_pmsm_params_drive_the_plant():
    """200 random continuous voltages on PMSMSpeed with overridden r_s, ψ_m, L_d, L_q, J_m: the
    env's states equal solve_ivp of the dq model with those values (and not with Table 2.1's)."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", params=PMSM_OVERRIDE)
    assert {k: getattr(env.unwrapped.params, k) for k in PMSM_OVERRIDE} == PMSM_OVERRIDE
    m = {**dataclasses.asdict(P.PMSMParams()), **PMSM_OVERRIDE}
    default = dataclasses.asdict(P.PMSMParams())
    h = env.unwrapped.sampling_time
    _, info = env.reset(seed=3, options={"state": {"i_alpha": 1.0, "i_beta": -2.0, "omega": 150.0, "theta": 0.4}})
    x = np.array(_to_dq(info["state"]))
    x_default = x.copy()
    t_l = info["load"]["T_l"]
    rng = np.random.default_rng(0)
    worst = worst_default = 0.0
    for _ in range(200):
        _, _, term, trunc, info = env.step(rng.uniform(-0.3, 0.3, 2).astype(np.float32))
        v = (info["v_alpha"], info["v_beta"])
        x = solve_ivp(_pmsm_dq, (0, h), x, method="DOP853", rtol=1e-11, atol=1e-12, args=(v, t_l, m)).y[:, -1]
        x_default = solve_ivp(_pmsm_dq, (0, h), x_default, method="DOP853", rtol=1e-11, atol=1e-12,
                              args=(v, t_l, default)).y[:, -1]
        got = np.array(_to_dq(info["state"]))
        worst = max(worst, _distance(got, x))
        worst_default = max(worst_default, _distance(got, x_default))
        assert not (term or trunc)
    assert worst < 1e-7, worst
    assert worst_default > 1e-3, worst_default          # the override is what the plant runs on


def test_abstract_params_drive_the_plant():
    """DI with τ_0, τ_1 overridden: the closed form x_1(h) = x_1 + h(x_0 − d)/τ_1 + h²u/(2τ_0τ_1)."""
    base = P.abstract_preset("di", "continuous")
    over = {"tau0": 2.5 * base.tau0, "tau1": 0.5 * base.tau1}
    env = gym.make("qtoc/DoubleIntegrator-v0", actuation="continuous", params=over)
    _, info = env.reset(seed=0)
    x0, x1 = info["state"]["x0"], info["state"]["x1"]
    d = info["load"]["d"]
    _, _, _, _, info = env.step(np.array([0.4], dtype=np.float32))
    u, h = info["u"], env.unwrapped.sampling_time
    assert info["state"]["x0"] == pytest.approx(x0 + h * u / over["tau0"], rel=1e-12, abs=1e-12)
    assert info["state"]["x1"] == pytest.approx(x1 + h * (x0 - d) / over["tau1"]
                                                + h * h * u / (2 * over["tau0"] * over["tau1"]), rel=1e-10)


@pytest.mark.parametrize("env_id", qtoc_envs.ENV_IDS)
def test_defaults_unchanged_and_kernel_follows_params(env_id):
    env = gym.make(env_id)
    core = env.unwrapped.core
    assert core.substeps == 1
    same = gym.make(env_id, params={}).unwrapped.core
    assert same.params == core.params and same.kernel == core.kernel
    assert gym.make(env_id, params=core.params).unwrapped.core.params is core.params
    field = next(f.name for f in dataclasses.fields(core.params)
                 if f.name not in P.ENV_SETTINGS and isinstance(getattr(core.params, f.name), float))
    changed = gym.make(env_id, params={field: 1.1 * getattr(core.params, field)}).unwrapped.core
    assert getattr(changed.params, field) == 1.1 * getattr(core.params, field)
    assert changed.kernel == changed.params.kernel() != core.kernel


def test_vector_env_takes_params():
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=3, actuation="continuous", params=PMSM_OVERRIDE)
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", params=PMSM_OVERRIDE)
    vobs, _ = venv.reset(seed=5)
    obs, _ = env.reset(seed=5)
    np.testing.assert_array_equal(vobs[0], obs)
    a = np.full((3, 2), 0.05, dtype=np.float32)
    for _ in range(20):
        vobs, _, vterm, _, _ = venv.step(a)
        obs, _, term, _, _ = env.step(a[0])
        assert not (term or vterm[0])
        np.testing.assert_allclose(vobs[0], obs, rtol=0, atol=1e-6)


def test_two_mass_motor_is_a_nested_override():
    env = gym.make("qtoc/TwoMassTorsion-v0", params={"c": 200.0, "motor": {"L_q": 12e-3}})
    p = env.unwrapped.params
    assert p.c == 200.0 and p.motor.L_q == 12e-3 and p.motor.L_d == P.PMSMParams().L_d
    assert env.unwrapped.core.kernel.c == 200.0 and env.unwrapped.core.kernel.L_q == 12e-3


@pytest.mark.parametrize("params, error, text", [
    ({"L_q": 0.0}, ValueError, "params['L_q']: expected a positive value"),
    ({"L_x": 1.0}, ValueError, "params['L_x']: unknown parameter of PMSMParams; expected one of"),
    ({"v_dc": 400.0}, ValueError, "params['v_dc']: v_dc = 400.0 is set by the env's v_dc argument"),
    ({"i_max": 12.0}, ValueError, "params['i_max']: i_max = 12.0 is set by the task"),
    ({"L_q": "0.01"}, TypeError, "params['L_q']: expected a real number"),
    ({"L_q": math.nan}, ValueError, "params['L_q']: expected a finite number"),
    ({"p": 2.5}, TypeError, "params['p']: expected an integer"),
    ([("L_q", 0.01)], TypeError, "params: expected PMSMParams or a dict of its fields"),
    (P.IMParams(), TypeError, "params: expected PMSMParams (or a dict of its fields), got IMParams"),
    (P.PMSMParams(v_dc=400.0), ValueError, "params['v_dc']: v_dc = 400.0 is set by the env's v_dc"),
    ({"L_q": 1e-9}, ValueError, "params: the plant's fastest time constant"),
])
def test_bad_params_name_the_field(params, error, text):
    with pytest.raises(error) as exc:
        gym.make("qtoc/PMSMSpeed-v0", params=params)
    assert str(exc.value).startswith(text), str(exc.value)


def test_other_bad_params():
    with pytest.raises(ValueError, match=r"params\['L_m'\]: expected L_m < L_s"):
        gym.make("qtoc/IMSpeed-v0", params={"L_m": 0.4})
    with pytest.raises(ValueError, match=r"params\['motor'\]\['J_m'\]: the two-mass motor's inertia"):
        gym.make("qtoc/TwoMassTorsion-v0", params={"motor": {"J_m": 1e-3}})
    with pytest.raises(ValueError, match=r"params\['x0_max'\]: x0_max = 5.0 is set by the task"):
        gym.make("qtoc/DoubleIntegrator-v0", params={"x0_max": 5.0})
    with pytest.raises(ValueError, match=r"substeps: 1 sub-steps of h"):
        gym.make("qtoc/PMSMSpeed-v0", params={"L_q": 1e-6, "L_d": 1e-6}, substeps=1)


# ----------------------------------------------------------------------------- model=
def _step_case(env_id: str, actuation: str):
    return next(c for c in cases("thesis", [env_id]) if c.scenario == "step" and c.actuation == actuation)


def test_default_model_is_the_envs_params():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", params={"J_m": 7e-3})
    assert baselines.make("sqtoc", env).model.params is env.unwrapped.params
    own = baselines.make("sqtoc", env, model={"J_m": 9e-3})
    assert own.model.params.J_m == 9e-3 and env.unwrapped.params.J_m == 7e-3
    assert baselines.model_parameters(env, {"J_m": 9e-3}) == own.model.params


def test_measured_policy_is_built_on_its_model():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured",
                   params={"L_q": 12e-3})
    policy = baselines.make("sqtoc", env, model={"L_q": 13e-3})
    assert policy.model.params.L_q == 13e-3
    assert policy.inner.model.params.L_q == 13e-3                    # the full-mode policy inside
    assert policy.twin.unwrapped.params.L_q == 12e-3                 # its twin is the env's plant
    assert policy.ekf.kernel.L_q == 13e-3                             # its EKF
    plain = baselines.make("sqtoc", env)
    assert plain.inner.model.params.L_q == 12e-3


def test_model_mismatch_changes_the_closed_loop_only():
    """PMSMSpeed sqtoc: model=None and model=env.params give one trajectory; a 20 % inertia
    error another: it brakes late (the env's parameters stay the plant's)."""
    case = _step_case("qtoc/PMSMSpeed-v0", "continuous")
    exact = run_case(case, "sqtoc")
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    from benchmarks.episode import run_policy
    same = run_policy(case, baselines.make("sqtoc", env, model=env.unwrapped.params))
    wrong = run_policy(case, baselines.make("sqtoc", env, model={"J_m": 1.2 * env.unwrapped.params.J_m}))
    assert same["t_target"] == exact["t_target"] and same["overshoot_pct"] == exact["overshoot_pct"]
    assert wrong["overshoot_pct"] > 10 * exact["overshoot_pct"]     # 0.0122 % against 0.00063 %
    assert env.unwrapped.params.J_m == P.PMSMParams().J_m


def test_bad_models_name_the_argument():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    with pytest.raises(ValueError, match=r"model\['J_x'\]: unknown parameter of PMSMParams"):
        baselines.make("sqtoc", env, model={"J_x": 1.0})
    with pytest.raises(TypeError, match=r"model: expected PMSMParams \(or a dict of its fields\), got IMParams"):
        baselines.make("sqtoc", env, model=P.IMParams())
    with pytest.raises(ValueError, match=r"model\['v_dc'\]"):
        baselines.make("sqtoc", env, model={"v_dc": 400.0})
    with pytest.raises(ValueError, match=r"model\['J_m'\]: expected a positive value"):
        baselines.make("sqtoc", env, model={"J_m": -1.0})


# ----------------------------------------------------------------------------- robustness suite
def test_robustness_mismatches():
    from benchmarks import robustness as R
    assert R.mismatch_names(P.PMSMParams()) == ["r_s", "psi_m", "L_d", "L_q", "J_m"]
    assert R.mismatch_names(P.TwoMassParams()) == ["motor.r_s", "motor.psi_m", "motor.L_d", "motor.L_q",
                                                   "J_m", "J_l", "c"]
    two = R.scaled_model(P.TwoMassParams(), "motor.L_q", 1.2)
    assert two.motor.L_q == pytest.approx(1.2 * P.PMSMParams().L_q) and two.c == P.TwoMassParams().c
    im, base = R.scaled_model(P.IMParams(), "L_m", 1.2), P.IMParams()
    assert im.L_m == pytest.approx(1.2 * base.L_m)
    assert im.L_s - im.L_m == pytest.approx(base.L_s - base.L_m)          # the leakages held
    assert im.L_r - im.L_m == pytest.approx(base.L_r - base.L_m)
    assert R.mismatch_names(base) == ["r_s", "r_r", "L_ls", "L_lr", "L_m", "J_m"]
    leak = R.scaled_model(base, "L_ls", 0.8)
    assert leak.L_m == base.L_m and leak.L_r == base.L_r
    assert leak.L_s - leak.L_m == pytest.approx(0.8 * (base.L_s - base.L_m))


def test_robustness_rows_and_table():
    """One mismatch through the suite's own path: the plant keeps its parameters, the row carries
    the benchmark's metrics, and the table shows the ratio to the exact-model run."""
    from benchmarks import robustness as R
    case = _step_case("qtoc/TwoMassTorsion-v0", "continuous")
    rows = R.with_ratios([R.run_one((case, "sqtoc", "", 1.0)), R.run_one((case, "sqtoc", "c", 0.8))])
    exact = run_case(case, "sqtoc")
    assert rows[0]["t_target_ms"] == pytest.approx(1e3 * exact["t_target"]) and rows[0]["t_target_ratio"] == 1.0
    assert rows[1]["status"] == "ok" and rows[1]["t_target_ratio"] > 1.5       # 3.68 × measured
    table = R.markdown(rows, (0.8,))
    assert "| continuous | sqtoc | 5.208 ms | " in table and "c ×0.8" in table


def test_scheduled_load_step_is_public():
    env = gym.make("qtoc/PMSMSpeed-v0")
    env.reset(seed=0, options={"scenario": "load_step"})
    scenario = qtoc_envs.TASKS["qtoc/PMSMSpeed-v0"].scenarios["load_step"]
    assert env.unwrapped.scheduled_load_step == scenario.load_step
    env.reset(seed=0, options={"scenario": "step"})
    assert env.unwrapped.scheduled_load_step is None


@pytest.mark.parametrize("env_id", qtoc_envs.ENV_IDS)
def test_description_is_what_the_env_is(env_id):
    """``env.unwrapped.description``: frozen, equal to the env's public attributes and spaces, and
    what a policy's EnvModel holds (with the policy's own model where it has one)."""
    env = gym.make(env_id, actuation="continuous")
    u = env.unwrapped
    d = u.description
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.h = 1.0
    assert (d.params, d.h, d.u_max, d.v_dc, d.delay) == (u.params, u.sampling_time, u.u_max, u.v_dc, u.delay)
    assert d.observation_names == u.observation_names and d.state_names == u.state_names
    np.testing.assert_array_equal(np.array(d.obs_bound, dtype=np.float32), env.observation_space.high)
    assert gym.make_vec(env_id, num_envs=2, actuation="continuous").unwrapped.description == d
    name = next(n for n in baselines.available(env, benchmark=True) if n not in ("zero", "random"))
    model = baselines.make(name, env).model
    assert model.params is d.params and model.h == d.h and model.observation_names == d.observation_names
