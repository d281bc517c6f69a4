"""The Gymnasium suite: every id × actuation × observation mode, and each documented behaviour.

Long episodes: the zero-policy run goes the whole registered episode (up to 19,528 steps) for
every configuration; nothing here is shortened.
"""
from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import baselines
import qtoc_envs
from qtoc_envs.physics import params as P
from qtoc_envs.physics.plants import PLANTS

from conftest import run_actions

DRIVES = ("qtoc/PMSMTorque-v0", "qtoc/PMSMSpeed-v0", "qtoc/PMSMPosition-v0", "qtoc/IMFlux-v0",
          "qtoc/IMSpeed-v0", "qtoc/TwoMassTorsion-v0")
ABSTRACT = ("qtoc/DoubleIntegrator-v0", "qtoc/TripleIntegrator-v0", "qtoc/AbstractTwoMass-v0")
CONFIGS = [(eid, act, obs) for eid in qtoc_envs.ENV_IDS for act in ("finite", "continuous")
           for obs in (("full", "measured") if eid in DRIVES else ("full",))]
TWO_PI = 2 * math.pi


def _ids(c):
    return "-".join((c[0].split("/")[1].split("-")[0],) + c[1:])


def test_registry_is_the_issue_table():
    assert set(qtoc_envs.ENV_IDS) == set(DRIVES) | set(ABSTRACT)
    assert len(CONFIGS) == 6 * 2 * 2 + 3 * 2


def _same(a, b) -> bool:
    """Bitwise equality of nested obs/info structures."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


def _actions(env, n, seed):
    env.action_space.seed(seed)
    return [env.action_space.sample() for _ in range(n)]


# ----------------------------------------------------------------------------- per configuration
@pytest.mark.parametrize("config", CONFIGS, ids=_ids)
def test_gymnasium_and_sb3_checkers(config):
    eid, act, obs = config
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym.make(eid, actuation=act, observation=obs).unwrapped, skip_render_check=False)
        sb3_check_env(gym.make(eid, actuation=act, observation=obs), warn=True)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("config", CONFIGS, ids=_ids)
def test_seeded_runs_are_bitwise_reproducible_and_in_bounds(config):
    eid, act, obs = config
    kw = dict(actuation=act, observation=obs)
    if obs == "measured":
        kw["current_noise"] = 0.05          # the noise is seeded too
    runs = []
    for _ in range(2):
        env = gym.make(eid, **kw)
        first = env.reset(seed=123)
        runs.append((first, run_actions(env, _actions(env, 300, seed=7))))
    (o1, i1), steps1 = runs[0]
    (o2, i2), steps2 = runs[1]
    assert _same(o1, o2) and _same(i1, i2)
    assert len(steps1) == len(steps2) > 0
    for s1, s2 in zip(steps1, steps2):
        assert all(_same(x, y) for x, y in zip(s1, s2))
    space = env.observation_space
    for o in [o1] + [s[0] for s in steps1]:
        assert o.dtype == np.float32 and np.all(np.isfinite(o)) and space.contains(o)
    # a different seed gives a different start (the random step case is seeded, not fixed)
    env = gym.make(eid, **kw)
    assert not _same(env.reset(seed=124)[1]["reference"], i1["reference"]) or \
        not _same(env.reset(seed=124)[1]["state"], i1["state"])


@pytest.mark.parametrize("seed", [np.int64(5), np.uint32(5), np.int8(5)], ids=repr)
def test_numpy_integer_seeds_seed_the_scalar_env_as_the_vector_env(seed):
    """``reset(seed=np.int64(5))`` (a seed drawn with NumPy) was Gymnasium's own
    ``gymnasium.error.Error`` ("Seed must be a python integer") in the scalar env, while the
    vector env and ``qtoc_envs.checks.seed`` take NumPy integers; now it is seed 5 in both."""
    env = gym.make("qtoc/PMSMSpeed-v0", observation="measured", current_noise=0.05)
    assert _same(env.reset(seed=seed), gym.make("qtoc/PMSMSpeed-v0", observation="measured",
                                                current_noise=0.05).reset(seed=5))
    assert env.unwrapped.np_random_seed == 5 and type(env.unwrapped.np_random_seed) is int
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=1, observation="measured", current_noise=0.05)
    np.testing.assert_array_equal(venv.reset(seed=seed)[0][0], env.reset(seed=seed)[0])
    with pytest.raises(ValueError, match=r"^seed: expected None or a non-negative integer"):
        env.reset(seed=np.int64(-1))


@pytest.mark.parametrize("config", CONFIGS, ids=_ids)
def test_env_pickles(config):
    eid, act, obs = config
    env = gym.make(eid, actuation=act, observation=obs, **({"current_noise": 0.05} if obs == "measured" else {}))
    env.reset(seed=5)
    run_actions(env, _actions(env, 20, seed=1))
    clone = pickle.loads(pickle.dumps(env))
    actions = _actions(env, 50, seed=2)
    a, b = run_actions(env, actions), run_actions(clone, actions)
    assert len(a) == len(b) and all(_same(x, y) for s, t in zip(a, b) for x, y in zip(s, t))
    assert _same(pickle.loads(pickle.dumps(env)).reset(seed=9), env.reset(seed=9))


@pytest.mark.parametrize("config", CONFIGS, ids=_ids)
def test_zero_policy_runs_to_truncation(config):
    """The thesis step case with zero voltage: no trip, the whole registered episode, every
    observation finite and inside the declared Box."""
    eid, act, obs = config
    env = gym.make(eid, actuation=act, observation=obs)
    policy = baselines.make("zero", env)
    o, _ = env.reset(seed=0, options={"scenario": "step"})
    seen = [o]
    terminated = truncated = False
    n = 0
    while not (terminated or truncated):
        o, r, terminated, truncated, info = env.step(policy.act(o))
        seen.append(o)
        n += 1
        assert math.isfinite(r)
    assert truncated and not terminated, info
    assert n == env.unwrapped.core.max_episode_steps
    seen = np.array(seen)
    assert seen.dtype == np.float32 and np.all(np.isfinite(seen))
    assert np.all(seen >= env.observation_space.low) and np.all(seen <= env.observation_space.high)


# ----------------------------------------------------------------------------- info, observations
STATE_NAMES = {
    "pmsm": ("i_alpha", "i_beta", "omega", "theta"),
    "im": ("i_alpha", "i_beta", "psi_alpha", "psi_beta", "omega", "theta"),
    "two_mass": ("i_alpha", "i_beta", "omega_m", "theta_m", "T_s", "omega_l"),
}


@pytest.mark.parametrize("eid", qtoc_envs.ENV_IDS)
@pytest.mark.parametrize("act", ["finite", "continuous"])
def test_info_contents(eid, act):
    env = gym.make(eid, actuation=act)
    core = env.unwrapped.core
    obs, info = env.reset(seed=3)
    family = core.task.family
    names = STATE_NAMES.get(family, tuple(f"x{j}" for j in range(core.plant.n_state)))
    assert tuple(info["state"]) == names
    assert tuple(info["reference"]) == tuple(core.task.controlled)
    assert tuple(info["load"]) == (("d",) if family == "abstract" else ("T_l",))
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    for part in ("state", "reference", "load"):
        assert all(type(v) is float and math.isfinite(v) for v in info[part].values())
    assert isinstance(info["numerical_blowup"], bool) and info["numerical_blowup"] is False
    assert info["tripped"] is None or isinstance(info["tripped"], str)
    if family == "abstract":
        assert isinstance(info["u"], float)
    else:
        assert isinstance(info["v_alpha"], float) and isinstance(info["v_beta"], float)
        if act == "finite":
            k = info["switching_state"]
            np.testing.assert_allclose([info["v_alpha"], info["v_beta"]], 565.0 * np.array(
                [[0, 0], [2 / 3, 0], [-1 / 3, 3 ** 0.5 / 3], [1 / 3, 3 ** 0.5 / 3], [-1 / 3, -3 ** 0.5 / 3],
                 [1 / 3, -3 ** 0.5 / 3], [-2 / 3, 0], [0, 0]])[k], atol=1e-9)
        else:
            d = info["duty_cycles"]
            assert d.shape == (3,) and np.all((d >= 0) & (d <= 1))
            v = 565.0 * (2 / 3) * np.array([d[0] - 0.5 * d[1] - 0.5 * d[2], 3 ** 0.5 / 2 * (d[1] - d[2])])
            np.testing.assert_allclose([info["v_alpha"], info["v_beta"]], v, atol=1e-9)
    # the full observation is the state/reference/load divided by the documented scales
    dec = env.unwrapped.decode_observation(obs)
    for name, value in dec.items():
        if name in info["state"]:
            assert math.isclose(value, info["state"][name], rel_tol=1e-6, abs_tol=1e-6 * core.obs_scale.max())
        if name.endswith("_ref"):
            assert math.isclose(value, info["reference"][name[:-4]], rel_tol=1e-6, abs_tol=1e-9)
        if name in ("T_l", "d"):
            assert math.isclose(value, info["load"][name], rel_tol=1e-6, abs_tol=1e-9)


@pytest.mark.parametrize("eid", DRIVES)
def test_measured_observation_is_currents_encoder_and_references(eid):
    env = gym.make(eid, observation="measured")
    core = env.unwrapped.core
    names = env.unwrapped.observation_names
    assert names[:2] == ("i_alpha", "i_beta")
    assert not any(n.startswith(("omega", "psi_alpha", "psi_beta", "T_l", "T_s")) and not n.endswith("_ref")
                   for n in names)
    lines = 1024 if eid.startswith("qtoc/IM") else 5000
    p = env.unwrapped.params.motor.p if "TwoMass" in eid else env.unwrapped.params.p
    step = TWO_PI / (4 * lines) * p                         # quadrature encoder, electrical rad
    obs, info = env.reset(seed=1, options={"scenario": "step"})
    for a in _actions(env, 40, seed=3):
        obs, r, term, trunc, info = env.step(a)
        theta = info["state"]["theta_m" if "TwoMass" in eid else "theta"]
        q = math.floor(theta / step) * step
        dec = env.unwrapped.decode_observation(obs)
        assert math.isclose(dec["cos_theta"], math.cos(q), abs_tol=1e-6)
        assert math.isclose(dec["sin_theta"], math.sin(q), abs_tol=1e-6)
        assert math.isclose(dec["i_alpha"], info["state"]["i_alpha"], rel_tol=1e-6, abs_tol=1e-5)
        if "theta" in dec:
            assert math.isclose(dec["theta"], q, rel_tol=1e-6, abs_tol=1e-6)
        if term:
            break
    noisy = gym.make(eid, observation="measured", current_noise=0.5)
    obs, info = noisy.reset(seed=1, options={"scenario": "step"})
    obs, *_ , info = noisy.step(0)
    assert abs(noisy.unwrapped.decode_observation(obs)["i_alpha"] - info["state"]["i_alpha"]) > 1e-4


# ----------------------------------------------------------------------------- delay, loads
@pytest.mark.parametrize("eid,act", [("qtoc/PMSMSpeed-v0", "finite"), ("qtoc/IMFlux-v0", "continuous"),
                                     ("qtoc/DoubleIntegrator-v0", "finite"),
                                     ("qtoc/AbstractTwoMass-v0", "continuous")])
def test_delay_applies_the_previous_action(eid, act):
    delayed, direct = gym.make(eid, actuation=act, delay=1), gym.make(eid, actuation=act)
    delayed.reset(seed=4)
    direct.reset(seed=4)
    zero = baselines.make("zero", direct).act(None)
    actions = _actions(direct, 60, seed=5)
    previous = zero
    for a in actions:
        _, _, t1, _, i1 = delayed.step(a)
        _, _, t2, _, i2 = direct.step(previous)
        assert _same(i1["state"], i2["state"])
        if act == "finite":
            key = "action_index" if eid in ABSTRACT else "switching_state"
            assert i1[key] == int(previous)
        previous = a
        if t1:
            break


def _integrate(eid, x, d, steps=1, u=None):
    core = gym.make(eid).unwrapped.core
    m = 1 if core.task.is_abstract else 2
    u = np.zeros((1, m)) if u is None else u
    x = np.array([x], float)
    for _ in range(steps):
        x = PLANTS[core.task.plant].integrate(x, u, np.array([d]), core.kernel, core.h, core.substeps)
    return x[0]


def test_constant_load_acts_on_the_speed():
    env = gym.make("qtoc/PMSMSpeed-v0", load_torque=2.0)
    obs, info = env.reset(seed=0, options={"scenario": "step"})
    assert info["load"]["T_l"] == 2.0
    assert math.isclose(env.unwrapped.decode_observation(obs)["T_l"], 2.0, rel_tol=1e-6)
    x0 = [info["state"][n] for n in STATE_NAMES["pmsm"]]
    for _ in range(20):
        obs, r, term, trunc, info = env.step(0)
    np.testing.assert_array_equal([info["state"][n] for n in STATE_NAMES["pmsm"]],
                                  _integrate("qtoc/PMSMSpeed-v0", x0, 2.0, steps=20))
    assert info["state"]["omega"] < 0                      # the load drives it backwards
    # the options' load adds to the constant load_torque
    _, info = env.reset(seed=0, options={"scenario": "step", "load": {"T_l": 1.0}})
    assert info["load"]["T_l"] == 3.0


def test_load_step_happens_at_its_time():
    env = gym.make("qtoc/PMSMSpeed-v0", load_step=(1e-3, 4.0))
    env.reset(seed=0, options={"scenario": "step"})
    seen = []
    for _ in range(60):
        _, _, _, _, info = env.step(0)
        seen.append((info["time"], info["load"]["T_l"]))
    for t, load in seen:
        assert load == (4.0 if t >= 1e-3 - 1e-12 else 0.0)
    assert {load for _, load in seen} == {0.0, 4.0}
    # the thesis load impact as a named scenario (Fig 3.5's load): 0 → 5 N m at 5 ms
    env = gym.make("qtoc/PMSMSpeed-v0")
    _, info = env.reset(options={"scenario": "load_step"})
    assert info["load"]["T_l"] == 0.0
    for _ in range(int(5.2e-3 / P.H_FINITE)):
        _, _, _, _, info = env.step(0)
    assert info["load"]["T_l"] == 5.0
    # and through reset options
    _, info = env.reset(options={"scenario": "step", "load": {"T_l": 0.5, "step_time": 0.0, "step_to": 2.0}})
    _, _, _, _, info = env.step(0)
    assert info["load"]["T_l"] == 2.0
    # a constant load_torque offsets both sides of the step
    env = gym.make("qtoc/PMSMSpeed-v0", load_torque=1.0, load_step=(0.0, 3.0))
    _, info = env.reset(options={"scenario": "step"})
    assert info["load"]["T_l"] == 4.0


@pytest.mark.parametrize("eid,speed", [("qtoc/PMSMSpeed-v0", "omega"), ("qtoc/IMSpeed-v0", "omega"),
                                       ("qtoc/TwoMassTorsion-v0", "omega_l")])
def test_friction_opposes_the_speed(eid, speed):
    env = gym.make(eid, friction=0.8)
    for w, sign in ((100.0, 1.0), (-100.0, -1.0), (0.0, 0.0)):
        state = {speed: w}
        if speed == "omega_l":
            state["omega_m"] = w
        _, info = env.reset(options={"state": state, "load": {"T_l": 0.0}})
        x0 = [info["state"][n] for n in env.unwrapped.state_names]
        _, _, _, _, info = env.step(0)
        assert info["load"][env.unwrapped.core.load_name] == 0.8 * sign
        np.testing.assert_array_equal([info["state"][n] for n in env.unwrapped.state_names],
                                      _integrate(eid, x0, 0.8 * sign))
        if sign:                                           # no current yet: friction alone brakes
            assert abs(info["state"][speed]) < abs(w)


def test_abstract_disturbance():
    env = gym.make("qtoc/DoubleIntegrator-v0", load_torque=1.5)
    _, info = env.reset(options={"scenario": "step"})
    assert info["load"]["d"] == 1.5
    _, _, _, _, info = env.step(1)                          # u = 0: ẋ_1 = (x_0 − d)/τ_1
    p = env.unwrapped.params
    assert math.isclose(info["state"]["x1"], -1.5 * P.H_FINITE / p.tau1, rel_tol=1e-12)


def test_speed_held_envs_take_no_load():
    for eid in ("qtoc/PMSMTorque-v0", "qtoc/IMFlux-v0"):
        with pytest.raises(ValueError, match="load"):
            gym.make(eid, load_torque=1.0)


# ----------------------------------------------------------------------------- resets
def test_reset_options_state_reference_load():
    env = gym.make("qtoc/IMSpeed-v0")
    state = {"i_alpha": 1.0, "i_beta": -0.5, "psi_alpha": 0.5, "psi_beta": 0.1, "omega": 20.0, "theta": 0.3}
    _, info = env.reset(seed=0, options={"state": state, "reference": {"omega": 50.0}, "load": {"T_l": 1.0}})
    assert info["state"] == state
    assert info["reference"]["omega"] == 50.0
    assert info["load"]["T_l"] == 1.0
    # names not given start at zero
    _, info = env.reset(seed=0, options={"state": {"omega": 5.0}})
    assert info["state"] == dict.fromkeys(state, 0.0) | {"omega": 5.0}
    # the abstract two-mass fills x_1 from its invariant x_1 = k_1 (x_0 − σ x_3)
    env = gym.make("qtoc/AbstractTwoMass-v0")
    p = env.unwrapped.params
    _, info = env.reset(options={"state": {"x0": 2.0, "x3": 1.0}})
    assert math.isclose(info["state"]["x1"], p.k1 * (2.0 - p.sigma * 1.0), rel_tol=1e-12)


#: The issue's thesis step cases: id -> (state subset, reference).
STEP_CASES = {
    "qtoc/PMSMTorque-v0": ({"i_alpha": 0.0, "i_beta": 0.0, "omega": TWO_PI * 30}, {"T_e": P.T_MAX_PMSM_TORQUE}),
    "qtoc/PMSMSpeed-v0": ({"omega": 0.0, "i_alpha": 0.0}, {"omega": TWO_PI * 150}),
    "qtoc/PMSMPosition-v0": ({"theta": -3.0, "omega": 0.0}, {"theta": 3.0}),
    "qtoc/IMFlux-v0": ({"psi_alpha": 0.0, "psi_beta": 0.0, "omega": 0.0}, {"psi": 0.6, "T_e": 0.0}),
    "qtoc/IMSpeed-v0": ({"psi_alpha": 0.6, "psi_beta": 0.0, "i_alpha": 0.6 / 318e-3, "omega": 0.0},
                        {"omega": TWO_PI * 50, "psi": 0.6}),
    "qtoc/TwoMassTorsion-v0": ({"T_s": 0.0, "omega_m": 0.0, "omega_l": 0.0}, {"T_s": 7.0}),
    "qtoc/DoubleIntegrator-v0": ({"x0": 0.0, "x1": 0.0}, {"x1": TWO_PI * 150}),
    "qtoc/TripleIntegrator-v0": ({"x0": 0.0, "x1": 0.0, "x2": -3.0}, {"x2": 3.0}),
    "qtoc/AbstractTwoMass-v0": ({"x0": 0.0, "x1": 0.0, "x2": 0.0, "x3": 0.0}, {"x3": 7.0}),
}


@pytest.mark.parametrize("eid", qtoc_envs.ENV_IDS)
def test_step_scenario_is_the_thesis_case(eid):
    env = gym.make(eid)
    _, info = env.reset(seed=0, options={"scenario": "step"})
    state, ref = STEP_CASES[eid]
    for k, v in state.items():
        assert math.isclose(info["state"][k], v, abs_tol=1e-12), k
    assert info["reference"] == pytest.approx(ref, abs=1e-12)
    assert all(v == 0.0 for v in info["load"].values())
    assert "step" in env.unwrapped.core.task.scenarios
    # seeded random starts come from the documented distribution and differ between seeds
    starts = {tuple(env.reset(seed=s)[1]["reference"].values()) for s in range(5)}
    assert len(starts) == 5


def test_im_speed_step_starts_magnetised_in_steady_state():
    """'after magnetisation': |ψ_r| = 0.6 Wb with i_d = ψ/L_m, so dψ/dt = 0 (2.53)."""
    env = gym.make("qtoc/IMSpeed-v0")
    _, info = env.reset(options={"scenario": "step"})
    x = np.array([[info["state"][n] for n in STATE_NAMES["im"]]])
    dx = PLANTS["im"].rhs(x, np.zeros((1, 2)), np.zeros(1), env.unwrapped.core.kernel)
    assert abs(dx[0, 2]) < 1e-12 and abs(dx[0, 3]) < 1e-12


# ----------------------------------------------------------------------------- rewards
def test_time_reward_is_minus_one_until_in_band():
    env = gym.make("qtoc/DoubleIntegrator-v0", reward="time")
    _, info = env.reset(options={"state": {"x0": 0.0, "x1": 100.0}, "reference": {"x1": 100.0}})
    assert info["in_band"]
    for _ in range(10):                                     # held at the target with u = 0
        _, r, term, _, info = env.step(1)
        assert r == 0.0 and info["in_band"] and not term
    _, info = env.reset(options={"state": {"x0": 0.0, "x1": 0.0}, "reference": {"x1": 100.0}})
    assert not info["in_band"]
    _, r, _, _, info = env.step(1)
    assert r == -1.0
    # beyond the operating limit |x_0| ≤ 9.58 the limit penalty is added
    _, info = env.reset(options={"state": {"x0": 12.0, "x1": 0.0}, "reference": {"x1": 100.0}})
    _, r, _, _, info = env.step(1)
    assert math.isclose(r, -1.0 - (12.0 / P.T_MAX_PMSM_SPEED - 1.0), rel_tol=1e-9)


def test_time_reward_band_is_reached_and_held_on_a_drive():
    """PMSM torque with the band: the reward is 0 exactly on the steps whose info says in_band."""
    env = gym.make("qtoc/PMSMTorque-v0", reward="time", actuation="continuous")
    env.reset(seed=0, options={"scenario": "step"})
    for a in _actions(env, 90, seed=0):
        _, r, term, _, info = env.step(a)
        assert (r == 0.0) == (info["in_band"] and info["state"]["i_alpha"] ** 2 + info["state"]["i_beta"] ** 2 <= 100)
        if term:
            break


def test_tracking_reward_is_the_normalised_error():
    env = gym.make("qtoc/DoubleIntegrator-v0")
    env.reset(options={"state": {"x0": 0.0, "x1": 0.0}, "reference": {"x1": 100.0}})
    _, r, _, _, info = env.step(1)
    assert math.isclose(r, -abs(info["state"]["x1"] - 100.0) / (TWO_PI * 150), rel_tol=1e-12)
    env = gym.make("qtoc/IMFlux-v0")                       # two controlled quantities: the mean
    env.reset(options={"scenario": "step"})
    _, r, _, _, info = env.step(0)
    assert math.isclose(r, -0.5 * (abs(math.hypot(info["state"]["psi_alpha"], info["state"]["psi_beta"]) - 0.6)
                                   / 0.6 + 0.0), rel_tol=1e-9)


def test_trip_terminates_with_the_remaining_steps_as_penalty():
    env = gym.make("qtoc/PMSMSpeed-v0")
    env.reset(options={"state": {"omega": TWO_PI * 150}})
    k = 0
    while True:                                             # short circuit at speed: |i| goes past 20 A
        _, r, term, trunc, info = env.step(0)
        k += 1
        if term or trunc:
            break
    assert term and info["tripped"] == "i_mag" and not info["numerical_blowup"]
    assert r < -(env.unwrapped.core.max_episode_steps - k) + 1e-9


# ----------------------------------------------------------------------------- render
@pytest.mark.parametrize("eid", qtoc_envs.ENV_IDS)
def test_render_rgb_array(eid):
    env = gym.make(eid, render_mode="rgb_array", actuation="continuous")
    env.reset(seed=0, options={"scenario": "step"})
    for a in _actions(env, 30, seed=0):
        if env.step(a)[2]:
            break
    img = env.render()
    assert isinstance(img, np.ndarray) and img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 50      # not blank
    plain = gym.make(eid)
    plain.reset(seed=0)
    assert plain.render() is None                          # no render mode: nothing drawn


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("L_d", [10e-3, 5e-3, 15e-3])      # surface-mounted (L_d = L_q), as Table 2.1, L_d > L_q
def test_render_draws_the_mtpa_curve_of_the_plant(L_d):
    """The PMSMTorque phase plane's MTPA curve is the plant's (``PMSMParams.mtpa_currents``). With
    L_d = L_q it was i_q = |i_d|·∞ (0·∞ a RuntimeWarning, nothing drawn) though the MTPA of a
    surface-mounted machine is the i_q axis."""
    from matplotlib.figure import Figure
    from qtoc_envs.render import _phase_plane

    env = gym.make("qtoc/PMSMTorque-v0", render_mode="rgb_array", params={"L_d": L_d, "L_q": 10e-3})
    env.reset(seed=0, options={"scenario": "step"})
    env.step(0)
    ax = Figure().add_subplot()
    _phase_plane(ax, env.unwrapped, env.unwrapped._history)
    curves = [line for line in ax.lines if line.get_label() == "MTPA (2.35)"]
    assert len(curves) == 1
    m = env.unwrapped.params
    i_d, i_q = curves[0].get_xdata(), curves[0].get_ydata()
    assert len(i_d) > 100 and np.isfinite(i_d).all() and np.isfinite(i_q).all()
    for n in (3.0, 10.0):
        mtpa = m.mtpa_currents(n)
        k = np.argmin(np.abs(np.hypot(i_d, i_q) - n))
        np.testing.assert_allclose((i_d[k], i_q[k]), mtpa, atol=0.1)
    assert env.render().shape[2] == 3


def test_render_draws_the_curves_of_the_episodes_plant():
    """With ``params_range`` the phase plane's curves were the nominal plant's while the
    trajectory was the drawn one's: an L_q drawn at 0.5 × the nominal still showed the nominal
    MTPA curve. Now the curves are the episode's plant's (``env.unwrapped.episode_params``)."""
    from matplotlib.figure import Figure
    from qtoc_envs.render import _phase_plane

    env = gym.make("qtoc/PMSMTorque-v0", render_mode="rgb_array", params_range={"L_q": (0.5, 0.6)})
    env.reset(seed=0, options={"scenario": "step"})
    env.step(0)
    ax = Figure().add_subplot()
    _phase_plane(ax, env.unwrapped, env.unwrapped._history)
    curve = next(line for line in ax.lines if line.get_label() == "MTPA (2.35)")
    i_d, i_q = curve.get_xdata(), curve.get_ydata()
    k = np.argmin(np.abs(np.hypot(i_d, i_q) - 10.0))
    drawn = env.unwrapped.episode_params
    assert drawn != env.unwrapped.params
    np.testing.assert_allclose((i_d[k], i_q[k]), drawn.mtpa_currents(10.0), atol=0.1)
    assert abs(i_d[k] - env.unwrapped.params.mtpa_currents(10.0)[0]) > 0.3


# ----------------------------------------------------------------------------- env step = plant integrator
@pytest.mark.parametrize("eid", ["qtoc/PMSMSpeed-v0", "qtoc/IMSpeed-v0", "qtoc/TwoMassTorsion-v0"])
@pytest.mark.parametrize("mode", ["finite", "average", "switched"])
def test_env_step_is_the_plant_integrator(eid, mode):
    """One env step = the plant's RK4 over the period with the inputs of the action: the
    switching-state voltage, the SVM period average, or the seven centre-aligned PWM segments
    (the state, hence the observed current, is the value at the carrier peak, Fig 4.7)."""
    from qtoc_envs.physics import inverter as inv
    kw = {} if mode == "finite" else {"actuation": "continuous", "pwm": mode}
    env = gym.make(eid, **kw)
    core = env.unwrapped.core
    _, info = env.reset(seed=2)
    for a in _actions(env, 30, seed=4):
        x0 = np.array([[info["state"][n] for n in core.state_names]])
        d = np.array([info["load"]["T_l"]])
        _, _, term, _, info = env.step(a)
        if mode == "finite":
            u, frac = 565.0 * inv.VECTORS[[int(a)]], None
        else:
            duty = inv.svm_duty_cycles(np.asarray(a, float)[None] * 2 * 565.0 / 3, 565.0)
            np.testing.assert_allclose(info["duty_cycles"], duty[0], atol=1e-12)
            if mode == "average":
                u, frac = inv.duty_voltage(duty, 565.0), None
            else:
                frac, u = inv.pwm_segments(duty, 565.0)
        want = PLANTS[core.task.plant].integrate(x0, u, d, core.kernel, core.h, 1, frac)[0]
        got = np.array([info["state"][n] for n in core.state_names])
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11)
        if term:
            break
