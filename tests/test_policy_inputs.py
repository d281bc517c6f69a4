"""Every reference policy against bad environments and bad observations (issue 12: B10–B12).

The contract: ``predict`` on an observation either returns a valid action of the env's
action space (never NaN) or raises ValueError/TypeError saying what was wrong; never
another exception, never a crash of the process; a rejected observation leaves the
policy's state (observers, EKF, integrators, the delayed action) as it was.
Property-based over every id × actuation × observation mode × policy name in
``baselines.available``; more examples under the ``slow`` marker.
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from baselines.measured import MeasuredAdapter, _assemble
from qtoc_envs.tasks import TASKS
from conftest import episode_returns


CONFIGS = baselines.registry.combinations()
_ENVS: dict = {}


def _env(env_id: str, act: str, mode: str, command: str):
    key = (env_id, act, mode, command)
    if key not in _ENVS:
        _ENVS[key] = gym.make(env_id, actuation=act, observation=mode, command=command)
    return _ENVS[key]


def _id(config) -> str:
    env_id, act, mode, command, name = config
    return f"{env_id.split('/')[1]}-{act}-{mode}-{command}-{name}"


def test_combinations_are_what_available_lists_on_each_env():
    made = set()
    for env_id in sorted(TASKS):
        for act in ("finite", "continuous"):
            for mode in (("full",) if TASKS[env_id].is_abstract else ("full", "measured")):
                for command in ("voltage", "torque"):
                    try:
                        env = gym.make(env_id, actuation=act, observation=mode, command=command)
                    except ValueError:               # no inner loop to command on this env
                        continue
                    made.update((env_id, act, mode, command, name) for name in baselines.available(env))
                    env.close()
    assert made == set(CONFIGS) and len(CONFIGS) == len(made)


def _reset_observations(env, n: int = 4) -> list[np.ndarray]:
    return [env.reset(seed=s)[0] for s in range(n)]


def _is_good(obs, bound: np.ndarray) -> bool:
    """The contract's valid observation, written independently of the policies' check: one
    observation of the env's shape, or a vector env's batch of one (an array of shape (1, n))."""
    if isinstance(obs, (str, bytes)) or obs is None:
        return False
    try:
        a = np.asarray(obs)
    except (TypeError, ValueError):
        return False
    if isinstance(obs, np.ndarray) and a.shape == (1,) + bound.shape:
        a = a[0]
    if a.dtype.kind not in "fiu" or a.shape != bound.shape:
        return False
    v = a.astype(np.float64)
    return bool(np.all(np.isfinite(v)) and np.all(np.abs(v) <= bound))


def _assert_valid_action(env, action, batch: bool = False) -> None:
    """``action`` is one of ``env``'s (with ``batch``: a batch of one, SB3's answer to a batch of
    one observation)."""
    space = env.action_space
    if batch:
        assert isinstance(action, np.ndarray) and action.shape == (1,) + space.shape, action
        action = action[0]
    if isinstance(space, gym.spaces.Discrete) and isinstance(action, np.ndarray):
        # SB3's predict (and the export) answer one observation with a 0-d integer array
        assert action.shape == () and action.dtype.kind in "iu", (action.dtype, action.shape)
        action = action[()]
    if isinstance(space, gym.spaces.Discrete):
        assert isinstance(action, (int, np.integer)) and not isinstance(action, (bool, np.bool_)), action
        assert space.contains(action), action
    else:
        a = np.asarray(action)
        assert a.dtype == np.float32 and a.shape == space.shape, (a.dtype, a.shape)
        assert not np.any(np.isnan(a)) and space.contains(a), a


# ----------------------------------------------------------------------------- strategies
def _observations(bound: np.ndarray, resets: list[np.ndarray], uniform: bool):
    """Valid observations (inside the box, or the env's own), one bad element, any floats,
    wrong shapes and wrong dtypes."""
    n = bound.shape[0]
    valid = [st.sampled_from(resets)]
    if uniform:
        valid.append(st.tuples(*(st.floats(-float(b), float(b), width=32) for b in bound))
                     .map(lambda t: np.array(t, dtype=np.float32)))
    inside = st.one_of(*valid)
    special = st.sampled_from([math.nan, -math.nan, math.inf, -math.inf, 1e30, -1e300, 2.5, -3.0])

    def put(args):
        o, j, v = args
        o = np.array(o, dtype=np.float64)
        o[j] = v
        return o

    return st.one_of(
        inside, inside,
        inside.map(lambda o: o.astype(np.float64)),
        inside.map(lambda o: np.round(o).astype(np.int64)),
        st.tuples(inside, st.integers(0, n - 1), special).map(put),
        arrays(np.float64, n, elements=st.floats(allow_nan=True, allow_infinity=True)),
        st.integers(0, 2 * n).filter(lambda k: k != n).flatmap(lambda k: arrays(np.float32, k,
                                                                                elements=st.floats(-1, 1, width=32))),
        inside.map(lambda o: np.asarray(o).reshape(1, n)),
        inside.map(lambda o: np.stack([o, o])),
        inside.map(lambda o: np.append(o, 0.0)),
        inside.map(lambda o: np.asarray(o).astype(np.complex128)),
        inside.map(lambda o: np.asarray(o) != 0),
        inside.map(lambda o: np.asarray(o).astype(str)),
        st.sampled_from([None, "obs", 0.0, [None] * n, {"i_alpha": 0.0}, object()]),
    )


def _contract(config, max_examples: int, derandomize: bool) -> None:
    env_id, act, mode, command, name = config
    env = _env(env_id, act, mode, command)
    # optimal_bi builds its backward-induction table per (error, load): up to seconds and
    # ~0.7 GB for errors far from the env's own; the default run feeds it the env's observations
    _check_contract(env, baselines.make(name, env), max_examples, derandomize,
                    uniform=name != "optimal_bi" or not derandomize)


def _check_contract(env, policy, max_examples: int, derandomize: bool, uniform: bool = True) -> None:
    bound = env.unwrapped.core.obs_bound.astype(np.float64)
    resets = _reset_observations(env)

    @settings(max_examples=max_examples, deadline=None, derandomize=derandomize, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(st.lists(_observations(bound, resets, uniform), min_size=1, max_size=3))
    def check(sequence):
        policy.reset()
        for obs in sequence:
            good = _is_good(obs, bound)
            try:
                action, state = policy.predict(obs, deterministic=True)
            except (ValueError, TypeError) as exc:
                msg = str(exc)
                if good:     # a valid observation may still name an unusable reference
                    assert msg.startswith("reference:"), msg
                else:
                    assert msg.startswith("observation:"), msg
                continue
            assert good, f"accepted a bad observation {obs!r}"
            assert state is None
            _assert_valid_action(env, action, batch=np.ndim(obs) == 2)

    check()


@pytest.mark.parametrize("config", CONFIGS, ids=_id)
def test_every_policy_answers_any_observation_with_an_action_or_a_clear_error(config):
    _contract(config, max_examples=30, derandomize=True)


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS, ids=_id)
def test_every_policy_observation_contract_many_examples(config):
    _contract(config, max_examples=600, derandomize=False)


# ----------------------------------------------------------------------------- state untouched
_BAD = (lambda o: np.where(np.arange(o.size) == 0, np.nan, o),
        lambda o: np.where(np.arange(o.size) == o.size - 1, np.inf, o),
        lambda o: np.append(o, 0.0),
        lambda o: o[:-1],
        lambda o: o.astype(np.complex128))


def _assert_rejections_change_nothing(env, clean, probed) -> None:
    """Plays 40 samples with ``clean`` and ``probed`` side by side, sending ``probed`` the bad
    variants of every 7th observation first: each is rejected and the actions stay equal."""
    obs, _ = env.reset(seed=3)
    for n in range(40):
        if n % 7 == 3:
            for bad in _BAD:
                with pytest.raises((ValueError, TypeError), match="^observation:"):
                    probed.predict(bad(obs))
        a, _ = clean.predict(obs)
        b, _ = probed.predict(obs)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f"step {n}")
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break


@pytest.mark.parametrize("config", CONFIGS, ids=_id)
def test_a_rejected_observation_leaves_the_policy_as_it_was(config):
    """After rejected NaN / inf / wrong-length / complex samples, continuing with good samples
    gives the same actions as never having sent them (EKF, observers, integrators, delay)."""
    env_id, act, mode, command, name = config
    env = gym.make(env_id, actuation=act, observation=mode, command=command)
    clean, probed = baselines.make(name, env), baselines.make(name, env)
    _assert_rejections_change_nothing(env, clean, probed)


# ----------------------------------------------------------------------------- the reproductions
def test_b10_measured_policy_rejects_a_longer_observation_before_compiled_code():
    env = gym.make("qtoc/PMSMPosition-v0", observation="measured")
    p = baselines.make("sqtoc", env)
    o, _ = env.reset(seed=0)
    for _ in range(20):                         # aborted the process (free(): invalid pointer)
        with pytest.raises(ValueError, match=r"observation: expected shape \(6,\).*got shape \(7,\)"):
            p.predict(np.append(o, 0.))
    action, _ = p.predict(o)                    # and the policy still works
    assert env.action_space.contains(action)


@pytest.mark.parametrize("config", [c for c in CONFIGS if c[2] == "measured"], ids=_id)
def test_b10_every_measured_policy_checks_the_length(config):
    env = _env(*config[:4])
    p = baselines.make(config[4], env)
    o, _ = env.reset(seed=0)
    for wrong in (np.append(o, 0.0), np.append(o, o), o[:-1], o[:0]):
        with pytest.raises(ValueError, match="^observation: expected shape"):
            p.predict(wrong)
    if isinstance(p, MeasuredAdapter):
        with pytest.raises(ValueError, match="^observation: expected shape"):
            p.full_observation(np.append(o, 0.0))


def test_b10_the_compiled_assembly_guards_its_buffers():
    env = gym.make("qtoc/PMSMPosition-v0", observation="measured")
    p = baselines.make("sqtoc", env)
    o, _ = env.reset(seed=0)
    full = p.full_observation(o)                 # the buffers as the adapter sizes them
    args = dict(meas_scale=p._meas_scale, i_a=0.0, i_b=0.0, p=p.ekf.p_hat, theta_x=p._theta_x, pool=p._pool,
                take=p._take, scale=p._scale, bound=p._bound, out=np.empty_like(full))
    good = np.asarray(o, dtype=np.float32)
    _assemble(good, *args.values())
    for bad in (np.append(good, np.float32(0)), good[:-1]):
        with pytest.raises(ValueError, match="_assemble"):
            _assemble(bad, *args.values())
    short_out = dict(args, out=np.empty(full.shape[0] - 1, dtype=np.float32))
    with pytest.raises(ValueError, match="_assemble"):
        _assemble(good, *short_out.values())


def test_b11_non_qtoc_none_and_vector_envs_are_clear_errors():
    cartpole = gym.make("CartPole-v1")
    for call in (lambda: baselines.make("sqtoc", cartpole), lambda: baselines.available(cartpole)):
        with pytest.raises(ValueError, match=r"^env: CartPole-v1 is not a qtoc environment; expected one of .*"
                                             r"qtoc/PMSMSpeed-v0"):
            call()
    for call in (lambda: baselines.make("sqtoc", None), lambda: baselines.available(None)):
        with pytest.raises(TypeError, match=r"^env: expected a qtoc environment made with gym.make .*got NoneType"):
            call()
    vec = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, actuation="continuous")
    for call in (lambda: baselines.make("sqtoc", vec), lambda: baselines.available(vec)):
        with pytest.raises(ValueError, match=r"^env: a vector env \(num_envs=2\).*gym.make\(id\)"):
            call()
    vec.close()
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    with pytest.raises(TypeError, match=r"^name: expected a policy name \(str\), got int 3; available: .*'sqtoc'"):
        baselines.make(3, env)
    with pytest.raises(ValueError, match=r"^name: policy 'nope' does not fit .*available: .*'sqtoc'"):
        baselines.make("nope", env)


# the policies the issue found answering NaN/inf with an action (B12)
B12_CASES = [("qtoc/TripleIntegrator-v0", "continuous", "sqtoc"), ("qtoc/TripleIntegrator-v0", "finite", "sqtoc"),
             ("qtoc/PMSMTorque-v0", "continuous", "foc"), ("qtoc/DoubleIntegrator-v0", "continuous", "sqtoc"),
             ("qtoc/AbstractTwoMass-v0", "continuous", "sqtoc"), ("qtoc/PMSMTorque-v0", "finite", "fs_mpc"),
             ("qtoc/PMSMSpeed-v0", "continuous", "sqtoc"), ("qtoc/TwoMassTorsion-v0", "finite", "sqtoc")]


@pytest.mark.parametrize("env_id,act,name", B12_CASES)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_b12_nan_and_inf_observations_are_value_errors_naming_the_element(env_id, act, name, value):
    env = gym.make(env_id, actuation=act)
    p = baselines.make(name, env)
    o, _ = env.reset(seed=0)
    bad = o.copy()
    bad[0] = value
    first = env.unwrapped.observation_names[0]
    with pytest.raises(ValueError, match=rf"^observation: expected finite elements .*{first} = "):
        p.predict(bad)


def test_observation_outside_the_box_is_rejected_and_inside_accepted_in_any_real_dtype():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    p = baselines.make("sqtoc", env)
    o, _ = env.reset(seed=0)
    bound = env.observation_space.high
    for dtype in (np.float32, np.float64, np.float16):
        p.reset()
        assert env.action_space.contains(p.predict(o.astype(dtype))[0])
    assert env.action_space.contains(p.predict(o.tolist())[0])          # a plain list
    over = o.copy()
    over[4] = np.nextafter(bound[4], np.float32(np.inf))
    with pytest.raises(ValueError, match=r"omega = .*\(\|·\| ≤ 1\)"):
        p.predict(over)
    with pytest.raises(TypeError, match="^observation: expected a real numeric array .*got dtype bool"):
        p.predict(o > 0)
    with pytest.raises(TypeError, match="^observation: expected a real numeric array"):
        p.predict(["a"] * o.size)


def test_triple_integrator_sqtoc_at_the_load_limit_and_outside_the_x0_window():
    """Found by the property test: d = ±x̂_0 (the env's load bound) divided by zero in Γ_12,
    and x_0 outside its window asked for |u| > û."""
    env = gym.make("qtoc/TripleIntegrator-v0", actuation="continuous")
    p = baselines.make("sqtoc", env)
    for o in ([0, 0, 1, 0, 1], [0, 0, 1, 0, -1], [-1, 0, 0, -1, 1], [0.8, -0.47, -0.6, -0.46, -0.31],
              [1, -1, -1, 1, 0]):
        p.reset()
        _assert_valid_action(env, p.predict(np.array(o, dtype=np.float32))[0])
    env = gym.make("qtoc/PMSMPosition-v0", actuation="continuous")
    p = baselines.make("sqtoc", env)
    _assert_valid_action(env, p.predict(np.array([-2, 0, -1, 0, 0, 0, -1, 1], dtype=np.float32))[0])


# ----------------------------------------------------------------------------- learned agents
def _zoo_specs() -> list[str]:
    """Seed 0 of every zoo entry, on SB3's predict (the run folder) and on its export."""
    from pathlib import Path

    zoo = Path(__file__).resolve().parents[1] / "agents" / "zoo"
    folders = sorted(str(p.parent) for p in zoo.glob("*/*/seed0/config.json"))
    return [spec for f in folders for spec in (f, "export:" + f)]


AGENT_SPECS = _zoo_specs()


def _agent(spec: str):
    """(env, policy) of a zoo run spec, the env built as the benchmark builds the case's."""
    from benchmarks import policies

    run = policies._run(spec)
    env = gym.make(run.env_id, actuation=run.env_kwargs.get("actuation", "finite"), **policies.env_kwargs(spec))
    return env, policies.build(spec, env)


def _agent_id(spec: str) -> str:
    parts = spec.removeprefix("export:").split("/")
    return "-".join(parts[-3:-1]) + ("-export" if spec.startswith("export:") else "-sb3")


def test_the_zoo_specs_cover_every_entry_on_both_paths():
    assert len(AGENT_SPECS) == 2 * 18 and len({_agent_id(s) for s in AGENT_SPECS}) == len(AGENT_SPECS)


@pytest.mark.parametrize("spec", AGENT_SPECS, ids=_agent_id)
def test_every_learned_agent_answers_any_observation_with_an_action_or_a_clear_error(spec):
    """The reference policies' contract for the zoo's agents, on both decision paths: the
    observation is checked at every call, the decided and the held ones alike."""
    env, policy = _agent(spec)
    _check_contract(env, policy, max_examples=30, derandomize=True)


@pytest.mark.parametrize("spec", [s for s in AGENT_SPECS if "/DoubleIntegrator/ppo/" in s or "/PMSMSpeed/ppo_finite/" in s],
                         ids=_agent_id)
def test_sb3_evaluate_policy_runs_a_learned_agent_as_a_plain_loop(spec):
    """A learned agent through its run policy (SB3's predict, or its export, holding its action
    for the run's decision interval) in SB3's ``evaluate_policy`` (a ``DummyVecEnv``'s batch of
    one observation): the episodes' returns and lengths are those of a plain loop with the same
    seeds (before, a batch of one was refused as a shape error)."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    env, policy = _agent(spec)
    venv = DummyVecEnv([lambda: Monitor(env)])
    venv.seed(5)
    got = evaluate_policy(policy, venv, n_eval_episodes=2, return_episode_rewards=True)
    expected = episode_returns(*_agent(spec), 2, seed=5)
    assert list(zip(*got)) == [(pytest.approx(t, rel=1e-6), n) for t, n in expected]


@pytest.mark.parametrize("spec", [s for s in AGENT_SPECS if "/DoubleIntegrator/ppo/" in s or "/PMSMSpeed/ppo_finite/" in s],
                         ids=_agent_id)
def test_a_rejected_observation_leaves_a_learned_agent_as_it_was(spec):
    """Rejected samples do not count towards the decision interval K (5 and 10 here): the
    probed agent decides on the same samples as a clean one."""
    from benchmarks import policies

    env, clean = _agent(spec)
    probed = policies.build(spec, env)
    assert clean.decision_interval > 1
    _assert_rejections_change_nothing(env, clean, probed)


def test_a_learned_agent_checks_the_held_samples_too():
    """The reproduction: a DoubleIntegrator agent (K = 5) took a shorter observation and a NaN
    one between its decisions (and answered NaN with torch's distribution error on a decision)."""
    for spec in ("agents/zoo/DoubleIntegrator/ppo/seed0", "export:agents/zoo/DoubleIntegrator/ppo/seed0"):
        env, policy = _agent(spec)
        obs, _ = env.reset(seed=0)
        policy.predict(obs)
        with pytest.raises(ValueError, match=r"^observation: expected shape \(4,\) \(x0, x1, x1_ref, d\)"):
            policy.predict(obs[:-1])
        with pytest.raises(ValueError, match=r"^observation: expected finite elements .*= nan"):
            policy.predict(obs * np.nan)
        policy.reset()
        with pytest.raises(ValueError, match=r"^observation: expected finite elements .*= inf"):
            policy.predict(obs * np.inf)


def test_the_exported_forward_pass_rejects_non_finite_observations():
    from agents.export import exported_run
    from agents.run_folder import load_run

    model = exported_run(load_run("agents/zoo/DoubleIntegrator/ppo/seed0"), save=False).model
    obs = np.zeros(model.observation_space.shape, np.float32)
    model.predict(obs)
    # the zoo's exports hold their observation bounds (format 2): refused in the words of every observation check
    with pytest.raises(ValueError, match=r"^observation: expected finite elements inside the observation space; "
                                         r"observation\[2\] = nan"):
        model.predict(np.where(np.arange(obs.size) == 2, np.nan, obs))


def test_a_run_without_a_symmetric_box_observation_is_refused():
    from pathlib import Path

    from agents.run_folder import Run, RunPolicy

    class Model:
        observation_space = gym.spaces.Box(0.0, 1.0, (3,))

    with pytest.raises(ValueError, match="symmetric about 0"):
        RunPolicy(Run(Path("."), "agents", Path("m.zip"), Model(), None, "qtoc/PMSMTorque-v0", {}, "ppo"))
    Model.observation_space = gym.spaces.Discrete(3)
    with pytest.raises(ValueError, match="1-D Box"):
        RunPolicy(Run(Path("."), "agents", Path("m.zip"), Model(), None, "qtoc/PMSMTorque-v0", {}, "ppo"))


def test_a_learned_agent_takes_sb3s_predict_arguments():
    """``episode_start`` true restarts a K = 5 agent's decision interval (it decides on that
    sample, as a fresh one); bad ``state``/``episode_start``/``deterministic`` name themselves."""
    for spec in ("agents/zoo/DoubleIntegrator/ppo/seed0", "export:agents/zoo/DoubleIntegrator/ppo/seed0"):
        env, used = _agent(spec)
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs = env.step(used.predict(obs)[0])[0]
        _, fresh = _agent(spec)
        np.testing.assert_array_equal(used.predict(obs, episode_start=np.ones((1,), dtype=bool))[0],
                                      fresh.predict(obs)[0])
        assert used._k == fresh._k == 1
        with pytest.raises(ValueError, match="^state: expected None"):
            used.predict(obs, state=(np.zeros(2),))
        with pytest.raises(TypeError, match="^episode_start: expected None, a bool"):
            used.predict(obs, episode_start=[True])
        with pytest.raises(TypeError, match="^deterministic: expected a bool"):
            used.predict(obs, deterministic=None)
        assert used._k == 1
