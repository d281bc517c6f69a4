"""The envs' and policies' Python API at its edges: copies and pickles, SB3's ``predict``
arguments, settings the reference policies do not cover, attributes a user may set."""
from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from conftest import episode_returns


def _episode(policy, env, n: int, seed: int = 0) -> np.ndarray:
    obs, _ = env.reset(seed=seed, options={"scenario": "step"})
    out = []
    for _ in range(n):
        action, _ = policy.predict(obs)
        obs, *_ = env.step(action)
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize("env_id,kwargs,name", [
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous", "params_range": {"J_m": (0.5, 2.0)}}, "sqtoc"),
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous", "observation": "measured"}, "sqtoc"),
    ("qtoc/IMFlux-v0", {"observation": "measured"}, "fs_mpc"),
    ("qtoc/AbstractTwoMass-v0", {"actuation": "continuous", "delay": 1}, "sqtoc"),
])
def test_policies_and_descriptions_copy_and_pickle(env_id, kwargs, name):
    """A policy (and the env's description, with its read-only mappings) deep-copies and
    pickles; a copy taken mid-episode goes on exactly as the original and shares no state."""
    env = gym.make(env_id, **kwargs)
    d = env.unwrapped.description
    assert pickle.loads(pickle.dumps(d)) == d
    assert copy.deepcopy(d) == d
    policy = baselines.make(name, env)
    _episode(policy, env, 30)
    twins = [copy.deepcopy(policy), pickle.loads(pickle.dumps(policy))]
    assert type(twins[1].model.params_range) is type(d.params_range)
    runs = [_episode(p, gym.make(env_id, **kwargs), 40, seed=1) for p in [policy, *twins]]
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])


@pytest.mark.parametrize("env_id,kwargs,name", [
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous", "observation": "measured"}, "sqtoc"),
    ("qtoc/PMSMTorque-v0", {"actuation": "continuous"}, "foc"),
    ("qtoc/AbstractTwoMass-v0", {"actuation": "continuous", "delay": 1}, "sqtoc"),
])
def test_episode_start_resets_the_policy(env_id, kwargs, name):
    """SB3's ``episode_start=True`` (``evaluate_policy`` passes it on each episode's first
    observation) starts a new episode: a policy driven through two episodes without
    ``reset()`` acts in the second as a fresh one."""
    env = gym.make(env_id, **kwargs)
    used = baselines.make(name, env)
    _episode(used, env, 50)
    obs, _ = env.reset(seed=1, options={"scenario": "step"})
    first = used.predict(obs, episode_start=np.ones((1,), dtype=bool))[0]
    fresh = baselines.make(name, env)
    np.testing.assert_array_equal(first, fresh.predict(obs)[0])
    nxt = env.step(first)[0]
    np.testing.assert_array_equal(used.predict(nxt, episode_start=np.zeros((1,), dtype=bool))[0],
                                  fresh.predict(nxt, episode_start=False)[0])


@pytest.mark.parametrize("env_id,kwargs,name", [
    ("qtoc/PMSMTorque-v0", {"actuation": "finite"}, "fs_mpc"),
    ("qtoc/AbstractTwoMass-v0", {"actuation": "continuous", "delay": 1}, "sqtoc"),
])
def test_sb3_evaluate_policy_runs_a_reference_policy(env_id, kwargs, name):
    """SB3's ``evaluate_policy`` passes a ``DummyVecEnv``'s batch of one observation, shape (1, n),
    and steps the actions it gets back: a reference policy refused that shape ("another shape is
    a ValueError"), though it is documented to answer ``predict`` like an SB3 model. A batch of one
    now gives the action with its leading axis, and the episodes' returns are those of a plain
    loop over the env with the same seeds; a batch of several is refused by name."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(gym.make(env_id, **kwargs))])
    venv.seed(3)
    returns, lengths = evaluate_policy(baselines.make(name, venv.envs[0]), venv, n_eval_episodes=2,
                                       return_episode_rewards=True)
    env = gym.make(env_id, **kwargs)
    policy = baselines.make(name, env)
    expected = episode_returns(env, policy, 2, seed=3)
    assert list(zip(returns, lengths)) == [(pytest.approx(t, rel=1e-6), n) for t, n in expected]
    obs = env.reset(seed=0)[0]
    action = policy.predict(obs[None])[0]
    assert action.shape == (1,) + env.action_space.shape and env.action_space.contains(action[0])
    with pytest.raises(ValueError, match=r"got a batch of 2: a policy acts on one episode, make one policy per sub-env"):
        policy.predict(np.stack([obs, obs]))


def test_bad_predict_arguments_name_themselves():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured")
    policy = baselines.make("sqtoc", env)
    obs, _ = env.reset(seed=0)
    for kwargs, error, text in [
        ({"state": np.zeros(3)}, ValueError, "state: expected None"),
        ({"episode_start": "yes"}, TypeError, "episode_start: expected None, a bool"),
        ({"episode_start": np.array([1])}, TypeError, "episode_start"),
        ({"episode_start": np.ones(2, dtype=bool)}, ValueError, "episode_start: expected one element"),
        ({"deterministic": "no"}, TypeError, "deterministic: expected a bool"),
    ]:
        with pytest.raises(error, match=text):
            policy.predict(obs, **kwargs)
    policy.predict(obs, state=None, episode_start=np.True_, deterministic=np.False_)


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_random_policy_seed_is_checked_as_a_reset_seed(actuation):
    """``baselines.make("random", env, seed=...)``: a bad seed was Gymnasium's own
    ``gymnasium.error.Error`` ("Seed must be a python integer") without the argument's name,
    ``seed=True`` was taken as 1 and NumPy's integers, which the envs' reset takes, were
    refused. Now the seed is checked as the envs' (``qtoc_envs.checks.seed``)."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation=actuation)
    obs, _ = env.reset(seed=0)
    for seed, error in [(-1, ValueError), (True, TypeError), (1.5, TypeError), ("3", TypeError),
                        (np.array([1, 2]), TypeError)]:
        with pytest.raises(error, match=r"^seed: expected None or a non-negative integer"):
            baselines.make("random", env, seed=seed)
    for seed in (np.int64(3), 2 ** 70):
        twins = [baselines.make("random", env, seed=s) for s in (seed, int(seed))]
        np.testing.assert_array_equal(*[[p.predict(obs)[0] for _ in range(5)] for p in twins])
    baselines.make("random", env, seed=None).predict(obs)


@pytest.mark.parametrize("env_id,env_kwargs,name,kwargs,error,text", [
    ("qtoc/PMSMTorque-v0", {}, "fs_mpc", {"advance_angle": "False"}, TypeError, "advance_angle: expected a bool"),
    ("qtoc/PMSMPosition-v0", {}, "sqtoc", {"advance_angle": None}, TypeError, "advance_angle: expected a bool"),
    ("qtoc/PMSMSpeed-v0", {"observation": "measured"}, "fs_mpc", {"advance_angle": 0}, TypeError,
     "advance_angle: expected a bool"),
    ("qtoc/TwoMassTorsion-v0", {}, "sqtoc", {"sigma_delta": "no"}, TypeError, "sigma_delta: expected a bool"),
    ("qtoc/IMFlux-v0", {}, "fs_mpc", {"flux_observer": "yes"}, TypeError, "flux_observer: expected None or a bool"),
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous"}, "sqtoc", {"k": float("nan")}, ValueError,
     "k: expected a finite number"),
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous"}, "sqtoc", {"k": "0.3"}, TypeError, "k: expected a real number"),
    ("qtoc/DoubleIntegrator-v0", {"actuation": "continuous"}, "sqtoc", {"k": -0.2}, ValueError,
     "k: expected a positive number"),
])
def test_policy_keyword_arguments_are_checked(env_id, env_kwargs, name, kwargs, error, text):
    """The controllers' switches and gains went unchecked: ``advance_angle="False"`` (a YAML or
    command-line string) was True, ``sigma_delta="no"`` and ``flux_observer="yes"`` likewise,
    ``k=nan`` ran the SQTOC speed loop on a NaN linear-law gain without a word and ``k="0.3"``
    was converted. Now a switch is a bool (NumPy's too) and k a positive finite number."""
    env = gym.make(env_id, **env_kwargs)
    with pytest.raises(error, match=f"^{text}"):
        baselines.make(name, env, **kwargs)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    switch = next(iter(kwargs))
    if switch != "k":
        plain, numpy = (baselines.make(name, env, **{switch: v}) for v in (False, np.False_))
        assert plain.predict(obs)[0] == numpy.predict(obs)[0]


@pytest.mark.parametrize("env_id,kwargs", [
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous", "observation": "measured"}),
    ("qtoc/DoubleIntegrator-v0", {"actuation": "continuous"}),
    ("qtoc/PMSMSpeed-v0", {"actuation": "continuous", "command": "torque"}),
])
def test_controllers_that_decide_every_sample_refuse_a_decision_interval(env_id, kwargs):
    """The reproduction: sqtoc on PMSMSpeed with decision_interval=2 was built and ended its
    step at 475 rad/s of 942 (its observers and predictions step one sample per decision).
    With K > 1 only the policies that hold for any K fit; the error names the argument."""
    one = gym.make(env_id, **kwargs)
    k5 = gym.make(env_id, decision_interval=5, **kwargs)
    assert "sqtoc" in baselines.available(one)
    assert baselines.available(k5) == ["random", "zero"]
    with pytest.raises(ValueError, match=r"^env: decision_interval=5: policy 'sqtoc' decides at every sample"):
        baselines.make("sqtoc", k5)
    with pytest.raises(ValueError, match=r"^name: policy 'nosuch' does not fit"):
        baselines.make("nosuch", k5)
    obs, _ = k5.reset(seed=0)
    for name in ("zero", "random"):
        k5.step(baselines.make(name, k5).predict(obs)[0])


def test_optimal_bi_refuses_a_table_beyond_its_size_bound():
    """The reproduction: optimal_bi at sampling_time=1e-6 ran out of memory (MemoryError) and
    with a model τ_0 × 10 took 12.4 GB; its table grows as 1/h³. Now a ValueError names the
    setting before anything is allocated, at construction (no table fits) or at the decision
    (this error's table does not)."""
    from baselines.di import MAX_TABLE_CELLS

    env = gym.make("qtoc/DoubleIntegrator-v0", sampling_time=1e-6)
    with pytest.raises(ValueError, match=r"^sampling_time, v_dc or model: optimal_bi's backward-induction table"):
        baselines.make("optimal_bi", env)
    env = gym.make("qtoc/DoubleIntegrator-v0")
    tau0 = env.unwrapped.params.tau0
    policy = baselines.make("optimal_bi", env, model={"tau0": 10 * tau0})
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    with pytest.raises(ValueError, match=r"^observation: \|x_1 − x_1\*\| = 942.5: .*> MAX_TABLE_CELLS"):
        policy.predict(obs)
    assert policy.table is None
    policy = baselines.make("optimal_bi", env)
    policy.predict(obs)
    assert policy.table.value.size < MAX_TABLE_CELLS


def test_wrappers_that_change_the_spaces_are_refused():
    """The reproduction: over RescaleAction(env, −2, 2) sqtoc was built, took the wrapper's
    action space and its unscaled actions were halved (649 of 942 rad/s after 8000 steps);
    over NormalizeObservation it failed mid-episode. Wrappers that keep the spaces are fine."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    for wrapped, what in [(gym.wrappers.RescaleAction(env, np.float32(-2), np.float32(2)), "action_space"),
                          (gym.wrappers.NormalizeObservation(env), "observation_space")]:
        with pytest.raises(ValueError, match=f"^env: a wrapper changes the {what}"):
            baselines.make("sqtoc", wrapped)
    kept = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.TimeLimit(env, 50))
    obs, _ = kept.reset(seed=0)
    kept.step(baselines.make("sqtoc", kept).predict(obs)[0])


@pytest.mark.parametrize("make", [lambda: gym.make("qtoc/PMSMSpeed-v0").unwrapped,
                                  lambda: gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2,
                                                       vectorization_mode="vector_entry_point")])
def test_the_settings_an_env_reports_are_read_only(make):
    """The reproduction: env.unwrapped.sampling_time = 1e-5 (or v_dc, delay) was taken and read
    back while the plant went on at its own h and v_dc; now it is an AttributeError naming it."""
    env = make()
    before = (env.sampling_time, env.v_dc, env.delay, env.params, env.observation_names)
    for name, value in [("sampling_time", 1e-5), ("v_dc", 100.0), ("delay", 1), ("u_max", 1.0),
                        ("params", None), ("observation_names", ()), ("state_names", ()), ("reference_names", ())]:
        with pytest.raises(AttributeError, match=f"^{name}: read-only, fixed when the env is built"):
            setattr(env, name, value)
    assert (env.sampling_time, env.v_dc, env.delay, env.params, env.observation_names) == before
    assert env.sampling_time == env.core.h and env.reference_names == env.core.ref_names


def test_a_step_before_the_first_reset_is_an_error_in_the_scalar_env_too():
    """env.unwrapped.step(0) before any reset returned a zero observation and reward 0 (the
    vector env raised); gym.make's OrderEnforcing said so only above the env."""
    env = gym.make("qtoc/PMSMTorque-v0").unwrapped
    with pytest.raises(RuntimeError, match=r"^step: call reset\(\) before the first step"):
        env.step(0)
    with pytest.raises(ValueError):
        env.reset(options={"scenario": "nosuch"})
    with pytest.raises(RuntimeError, match="^step: call reset"):
        env.step(0)                     # a reset that raised started nothing
    env.reset(seed=0)
    env.step(0)


def test_autoreset_modes_by_either_name_and_disabled_refused():
    from gymnasium.vector import AutoresetMode

    for name, mode in [("next_step", AutoresetMode.NEXT_STEP), ("NextStep", AutoresetMode.NEXT_STEP),
                       ("same_step", AutoresetMode.SAME_STEP), ("SameStep", AutoresetMode.SAME_STEP),
                       (AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP)]:
        venv = gym.make_vec("qtoc/PMSMTorque-v0", num_envs=2, vectorization_mode="vector_entry_point",
                            autoreset_mode=name)
        assert venv.metadata["autoreset_mode"] == mode
    for bad in (AutoresetMode.DISABLED, "disabled", "Disabled"):
        with pytest.raises(ValueError, match="^autoreset_mode: expected one of"):
            gym.make_vec("qtoc/PMSMTorque-v0", num_envs=2, vectorization_mode="vector_entry_point",
                         autoreset_mode=bad)
