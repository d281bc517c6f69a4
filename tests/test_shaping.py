"""agents.shaping.DITimeToGo: the double integrator's analytic time-to-go as a shaping potential."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.config import training_config  # noqa: E402
from agents.shaping import DITimeToGo  # noqa: E402
from benchmarks.bounds import _DI  # noqa: E402
from qtoc_envs.sb3 import make_sb3_vec_env  # noqa: E402

DI = "qtoc/DoubleIntegrator-v0"
KW = {"actuation": "continuous", "reward": "time", "episode_end": "target", "decision_interval": 5}


def _pair(n: int = 3):
    raw = make_sb3_vec_env(DI, n_envs=n, **KW)
    shaped = DITimeToGo(make_sb3_vec_env(DI, n_envs=n, **KW), gamma=1.0, weight=1.0)
    return raw, shaped


def test_the_potential_is_the_benchmarks_di_minimum_time():
    _, v = _pair(4)
    obs = v.reset()
    t = v.time_to_go(obs)
    x0, x1, ref, d = (obs[:, v._cols].astype(np.float64) * v._scales).T
    for i in range(4):
        want, _ = _DI(1.0, v.tau1, v.k, v.x0_max).times(x0[i], x1[i], ref[i], d[i], None)  # k = û/τ_0
        assert t[i] == pytest.approx(want, rel=1e-12)
    assert np.allclose(v.potential(obs), -t / v.h)
    at_target = obs.copy()
    at_target[:, 1] = at_target[:, 2]            # x_1 = x_1*
    at_target[:, 0] = at_target[:, 3] * v._scales[3] / v._scales[0]   # x_0 = d
    assert np.allclose(v.time_to_go(at_target), 0.0, atol=1e-12)


def test_beyond_the_soft_limit_costs_more_than_at_it():
    _, v = _pair(1)
    obs = v.reset()
    obs[0, 3] = 0.0                              # d = 0
    obs[0, 1], obs[0, 2] = 0.0, 0.5              # far below the reference
    at = obs.copy()
    at[0, 0] = v.x0_max / v._scales[0]
    over = obs.copy()
    over[0, 0] = 1.2 * v.x0_max / v._scales[0]
    assert v.time_to_go(over)[0] > v.time_to_go(at)[0]


def test_shaped_rewards_are_the_env_rewards_plus_the_potential_difference():
    raw, v = _pair(3)
    raw.seed(7)
    v.seed(7)
    o_raw, o = raw.reset(), v.reset()
    assert np.array_equal(o_raw, o)
    phi = v.potential(o)
    rng = np.random.default_rng(0)
    for _ in range(300):
        a = rng.uniform(-1, 1, size=(3, 1)).astype(np.float32)
        o_raw, r_raw, d_raw, infos = raw.step(a)
        o, r, d, _ = v.step(a)
        assert np.array_equal(o_raw, o) and np.array_equal(d_raw, d)
        after = v.potential(o)
        for i in np.flatnonzero(d):
            trunc = infos[i].get("TimeLimit.truncated", False)
            after[i] = v.potential(infos[i]["terminal_observation"][None])[0] if trunc else 0.0
        assert np.allclose(r, r_raw + after - phi, rtol=1e-9, atol=1e-6)
        phi = v.potential(o)


def test_the_wrapper_from_a_hyperparameter_entry_and_bad_values():
    tc = training_config({"n_timesteps": 10, "vec_env_wrapper": [{"agents.shaping.DITimeToGo": {"gamma": 1.0}}]})
    assert tc.vec_env_wrappers == [(DITimeToGo, {"gamma": 1.0})]
    with pytest.raises(ValueError, match="no class"):
        training_config({"n_timesteps": 10, "vec_env_wrapper": "agents.shaping.Nope"})
    venv = make_sb3_vec_env(DI, n_envs=1, **KW)
    with pytest.raises(ValueError, match="gamma"):
        DITimeToGo(venv, gamma=1.5)
    with pytest.raises(ValueError, match="weight"):
        DITimeToGo(venv, weight=-1.0)
    with pytest.raises(ValueError, match="observation"):
        DITimeToGo(make_sb3_vec_env("qtoc/PMSMTorque-v0", n_envs=1, actuation="continuous"))
