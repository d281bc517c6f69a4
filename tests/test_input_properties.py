"""Property-based tests (hypothesis) of the envs' input contract, for every registered id, the
scalar env (``gym.make``) and the native vector env (``gym.make_vec``):

* every constructor kwarg set, reset (seed, options) and action either works or raises a
  ValueError/TypeError whose message starts with the name of the argument it rejects; never
  another exception type;
* no NaN or inf in an observation, reward or info after any accepted input;
* a reset that raises leaves the env exactly as it was (batch and generators);
* no hang: every example runs under a deadline (the bounded ``substeps`` and
  ``sampling_time`` keep a step short).

The inputs mix valid values with hostile ones (bools, strings, complex, None, arrays, NaN,
±inf, huge ints, values just beyond the limits). ``make test`` runs a fixed (derandomised) set
of a few thousand examples; ``pytest -m slow`` runs ten times as many, freshly random.
"""
from __future__ import annotations

import functools
import math
import warnings
from datetime import timedelta

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qtoc_envs

IDS = qtoc_envs.ENV_IDS
_COMMON = dict(deadline=timedelta(seconds=5), database=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture])     # _compiled: once is enough
FAST = settings(max_examples=200, derandomize=True, **_COMMON)
SLOW = settings(max_examples=2000, derandomize=False, **_COMMON)
FAST_VECTOR = settings(max_examples=100, derandomize=True, **_COMMON)
SLOW_VECTOR = settings(max_examples=1000, derandomize=False, **_COMMON)

# ----------------------------------------------------------------------------- strategies
#: Values that are not numbers although Python or NumPy would convert some of them.
NOT_A_NUMBER = st.one_of(st.booleans(), st.just(np.bool_(True)), st.sampled_from(["565", "fast", "", "nan"]),
                         st.complex_numbers(max_magnitude=1e3), st.none(), st.just(np.array([1.0])),
                         st.just(np.array(2.0)), st.lists(st.floats(-1, 1), max_size=2), st.just({}))
HOSTILE_NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                           st.integers(min_value=-2 ** 1200, max_value=2 ** 1200),
                           st.sampled_from([0, -1, 1e-300, -1e-300, 1e300, 2 ** 62, 2 ** 1100]))


def _number(valid: st.SearchStrategy) -> st.SearchStrategy:
    """Mostly ``valid`` (three in five), else a hostile number or a non-number."""
    return st.one_of(valid, valid, valid, HOSTILE_NUMBER, NOT_A_NUMBER)


def _name(valid: tuple[str, ...]) -> st.SearchStrategy:
    return st.one_of(st.sampled_from(valid), st.sampled_from(valid), st.sampled_from(valid),
                     st.text(max_size=4), NOT_A_NUMBER, st.integers(-2, 2))


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy:
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


KWARGS = st.fixed_dictionaries({}, optional={
    "actuation": _name(("finite", "continuous")),
    "observation": _name(("full", "measured")),
    "reward": _name(("tracking", "time")),
    "pwm": _name(("average", "switched")),
    "sampling_time": _number(_log_uniform(5e-7, 2e-3)),
    "v_dc": _number(_log_uniform(0.5, 2e4)),
    "delay": _number(st.integers(0, 1)),
    "load_torque": _number(st.floats(-12.0, 12.0)),
    "load_step": st.one_of(st.tuples(st.floats(0.0, 0.1), st.floats(-12.0, 12.0)),
                           st.tuples(_number(st.floats(0.0, 0.1)), _number(st.floats(-12.0, 12.0))),
                           st.tuples(st.floats(0.0, 0.1)), NOT_A_NUMBER),
    "friction": _number(st.floats(0.0, 3.0)),
    "current_noise": _number(st.floats(0.0, 12.0)),
    "substeps": _number(st.integers(1, 4)),
    "limit_penalty": _number(st.floats(0.0, 10.0)),
    "decision_interval": _number(st.integers(1, 6)),
    "episode_end": _name(("time_limit", "target")),
    "target_dwell": _number(_log_uniform(1e-7, 1e-2)),
    "episode_time": _number(_log_uniform(1e-6, 1e-2)),
    # names of every family (the others' are errors), factors valid or not, and no dict at all
    "params_range": st.one_of(
        st.dictionaries(st.sampled_from(("L_q", "J_m", "r_s", "L_m", "tau0", "c", "motor.L_q", "omega_c")),
                        st.tuples(_number(st.floats(0.5, 1.0)), _number(st.floats(1.0, 1.5))), max_size=2),
        st.dictionaries(st.text(max_size=3), st.tuples(st.floats(0.5, 1.5), st.floats(0.5, 1.5)), max_size=1),
        st.sampled_from([((0.8, 1.2),), {"L_q": 1.2}, {"J_m": (1.2, 0.8)}, {"J_m": [0.8, 1.2, 1.3]}]),
        NOT_A_NUMBER),
})
#: The vector env's own kwargs, beside the scalar env's: short episodes exercise truncation.
VECTOR_KWARGS = st.fixed_dictionaries({}, optional={
    "max_episode_steps": _number(st.integers(1, 30)),
    "autoreset_mode": _name(("next_step", "same_step")),
})
#: Mostly small sizes; the hostile ones are all rejected before anything is allocated.
NUM_ENVS = st.one_of(st.integers(1, 4), st.integers(1, 4), st.integers(1, 4),
                     st.sampled_from([0, -1, 2 ** 24 + 1, 2 ** 1100, True, 2.0, "2", np.array([2])]))
SEED = st.one_of(st.none(), st.integers(0, 2 ** 64), st.integers(0, 2 ** 64), st.integers(-3, -1), NOT_A_NUMBER)
MAGNITUDE = st.sampled_from([1e-3, 1.0, 10.0, 100.0, 1e3, 1e4])
#: Reset-option keys whose name a reset error may lead with.
OPTION_NAMES = ("seed", "options", "scenario", "state", "reference", "load")


@st.composite
def _values(draw, names: tuple[str, ...]) -> dict:
    picked = draw(st.lists(st.one_of(st.sampled_from(names), st.text(max_size=3)), max_size=3, unique=True))
    return {k: draw(_number(MAGNITUDE.flatmap(lambda m: st.floats(-m, m)))) for k in picked}


@st.composite
def _options(draw, env) -> dict | None:
    core = env.unwrapped.core
    choice = draw(st.integers(0, 6))
    if choice == 0:
        return None
    if choice == 1:
        return draw(NOT_A_NUMBER)
    out = {}
    if draw(st.booleans()):
        out["scenario"] = draw(_name(tuple(core.task.scenarios)))
    if draw(st.booleans()):
        out["state"] = draw(st.one_of(_values(core.state_names), _values(core.state_names), NOT_A_NUMBER))
    if draw(st.booleans()):
        out["reference"] = draw(_values(core.ref_names))
    if draw(st.booleans()):
        out["load"] = draw(_values((core.load_name, "step_time", "step_to")))
    if draw(st.integers(0, 9)) == 0:
        out[draw(st.text(max_size=3))] = 1.0
    return out


def _action(core, n: int | None) -> st.SearchStrategy:
    """Actions for ``n`` sub-envs (None: the scalar env): mostly valid, else hostile."""
    shape = (core.action_dim,) if n is None else (n, core.action_dim)
    if core.actuation == "finite":
        k = core.n_actions
        valid = st.integers(0, k - 1) if n is None else st.lists(st.integers(0, k - 1), min_size=n, max_size=n).map(np.array)
        wrong = st.one_of(st.integers(-2 ** 1100, 2 ** 1100), st.sampled_from([k, -1, 2 ** 63, 2 ** 64]),
                          st.floats(allow_nan=True, allow_infinity=True),
                          st.just(np.zeros(2 if n is None else n + 1, dtype=np.int64)),
                          st.just(np.zeros((1,) if n is None else (n, 1), dtype=np.int64)))
    else:
        size = int(np.prod(shape))
        valid = st.lists(st.floats(-1.0, 1.0), min_size=size, max_size=size).map(lambda v: np.array(v).reshape(shape))
        wrong = st.one_of(
            st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=size, max_size=size)
            .map(lambda v: np.array(v).reshape(shape)),
            st.just(np.zeros(size + 1)), st.just(np.zeros((1,) + shape)), st.just(np.zeros(shape[::-1] + (1,))),
            st.just(np.zeros(shape, dtype=np.bool_)),
            st.just(np.zeros(shape, dtype=np.complex128)), st.just(np.full(shape, "0.1")),
            st.just(np.ma.masked_array(np.zeros(shape), mask=np.ones(shape, dtype=bool))),
            st.integers(-2 ** 1100, 2 ** 1100))
    return st.one_of(valid, valid, valid, valid, wrong, NOT_A_NUMBER)


# ----------------------------------------------------------------------------- checks
def _names_one_of(err: Exception, names) -> bool:
    """The message leads with one of ``names`` (``name:``, ``name[...]`` or ``a/name/b:``)."""
    head = str(err).split(":")[0]
    return any(head == n or head.startswith(n + "[") or head.startswith(n + " ") or n in head.split("/")
               or head.startswith(n + " + ") for n in names)


def _finite(value, where: str) -> None:
    """No NaN or inf anywhere in an obs, reward or (nested) info."""
    if isinstance(value, dict):
        for k, v in value.items():
            _finite(v, f"{where}[{k!r}]")
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            assert np.all(np.isfinite(value)), f"{where}: {value!r}"
        elif value.dtype == object:
            for v in value:
                _finite(v, where)
    elif isinstance(value, (float, np.floating)):
        assert math.isfinite(value), f"{where}: {value!r}"


def _snapshot(env) -> tuple:
    """Batch arrays and generator states of a scalar or vector env."""
    u = env.unwrapped
    batch = tuple(v.copy() for v in u._batch.__dict__.values())
    gens = [u._np_random] + list(getattr(u, "_rngs", []))
    return batch, [None if g is None else (id(g), g.bit_generator.state) for g in gens]


def _same_snapshot(a: tuple, b: tuple) -> bool:
    return all(x.tobytes() == y.tobytes() for x, y in zip(a[0], b[0])) and a[1] == b[1]


def _make(eid: str, kwargs: dict, n: int | None):
    """The env, or None when the kwargs are rejected (checked to name one of them)."""
    try:
        if n is None:
            # gymnasium 1.4's PassiveEnvChecker breaks on a step after a failed first reset
            # (it keeps no data of that reset): the env's own contract is tested without it
            return gym.make(eid, disable_env_checker=True, **kwargs)
        return gym.make_vec(eid, num_envs=n, **kwargs)
    except (ValueError, TypeError) as err:
        assert _names_one_of(err, tuple(kwargs) + ("num_envs",)), f"{kwargs}: {err}"
        return None


def _reset(env, seed, options) -> bool:
    before = _snapshot(env)
    try:
        obs, info = env.reset(seed=seed, options=options)
    except (ValueError, TypeError) as err:
        assert _names_one_of(err, OPTION_NAMES), f"seed={seed!r}, options={options!r}: {err}"
        assert _same_snapshot(before, _snapshot(env)), f"the failed reset changed the env: {err}"
        return False
    _finite(obs, "obs")
    _finite(info, "info")
    return True


def _contract(eid: str, kwargs: dict, data, n: int | None) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # the env checker's and the v_dc range notes
        env = _make(eid, kwargs, n)
        if env is None:
            return
        if not _reset(env, data.draw(SEED, label="seed"), data.draw(_options(env), label="options")):
            assert _reset(env, 0, None)
        core = env.unwrapped.core
        for _ in range(data.draw(st.integers(1, 12), label="steps")):
            action = data.draw(_action(core, n), label="action")
            before = _snapshot(env)
            try:
                obs, reward, terminated, truncated, info = env.step(action)
            except ValueError as err:
                assert str(err).startswith("action"), f"{action!r}: {err}"
                assert _same_snapshot(before, _snapshot(env)), "a rejected action changed the env"
                continue
            assert np.shape(action) == env.action_space.shape, f"accepted {action!r} of another shape"
            assert env.observation_space.contains(obs)
            _finite(obs, "obs")
            _finite(np.asarray(reward, dtype=np.float64), "reward")
            _finite(info, "info")
            if n is None and (terminated or truncated):
                assert _reset(env, None, None)
            if data.draw(st.integers(0, 7), label="reset now") == 0:
                _reset(env, data.draw(SEED, label="seed"), data.draw(_options(env), label="options"))


# ----------------------------------------------------------------------------- the tests
@functools.cache
def _warm(eid: str) -> None:
    """Build, reset and step ``eid`` in every actuation and observation mode, scalar and vector,
    so that the compiled kernels are there (or loaded from numba's cache) before the first
    example: compiling them in a fresh checkout takes 10–30 s, which the deadline is not for."""
    observations = ("full",) if qtoc_envs.TASKS[eid].is_abstract else ("full", "measured")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for actuation in ("finite", "continuous"):
            for observation in observations:
                for env in (gym.make(eid, actuation=actuation, observation=observation),
                            gym.make_vec(eid, num_envs=2, actuation=actuation, observation=observation)):
                    env.reset(seed=0)
                    env.step(env.action_space.sample())
                    env.close()


@pytest.fixture(autouse=True)
def _compiled(eid):
    """Every test here is parametrised by ``eid``: its kernels are compiled before hypothesis
    times the first example."""
    _warm(eid)


@pytest.mark.parametrize("eid", IDS)
@FAST
@given(kwargs=KWARGS, data=st.data())
def test_scalar_env_contract(eid, kwargs, data):
    _contract(eid, kwargs, data, None)


@pytest.mark.parametrize("eid", IDS)
@FAST_VECTOR
@given(kwargs=KWARGS, vector_kwargs=VECTOR_KWARGS, n=NUM_ENVS, data=st.data())
def test_vector_env_contract(eid, kwargs, vector_kwargs, n, data):
    _contract(eid, {**kwargs, **vector_kwargs}, data, n)


@pytest.mark.slow
@pytest.mark.parametrize("eid", IDS)
@SLOW
@given(kwargs=KWARGS, data=st.data())
def test_scalar_env_contract_long(eid, kwargs, data):
    _contract(eid, kwargs, data, None)


@pytest.mark.slow
@pytest.mark.parametrize("eid", IDS)
@SLOW_VECTOR
@given(kwargs=KWARGS, vector_kwargs=VECTOR_KWARGS, n=NUM_ENVS, data=st.data())
def test_vector_env_contract_long(eid, kwargs, vector_kwargs, n, data):
    _contract(eid, {**kwargs, **vector_kwargs}, data, n)
