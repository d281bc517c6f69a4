"""Double-integrator controllers (ch. 5) on qtoc/DoubleIntegrator-v0.

* Backward induction (§3.3.1): the reached set is the lattice (5.7) and the values are the
  step counts — checked against a closed-form forward enumeration of every input sequence
  up to 7 steps, and against episodes in the env that land exactly on the origin in that
  many steps (the env's RK4 is exact for the DI, so the lattice holds to round-off, 1e-9).
* SQTOC (5.19)–(5.27): settles (|e_1| ≤ 1e-4·|step|, |e_0| ≤ 1 % of x̂_0) within 1 % of the
  continuous-time minimum time (:func:`qtoc_envs.physics.minimum_time.di_minimum_time`, itself checked
  against an optimiser in test_fsmpc_csmpc), and then does not chatter (|u| ≤ 1e-3 û).
* FS cost (5.15): after it settles the error stays inside (5.17)–(5.18),
  |e_0| ≤ (h/τ_0)û and |e_1| ≤ (h²/(τ_0τ_1))û, within 6 % of the minimum time (the
  finite set keeps x_0 on multiples of (h/τ_0)û, below x̂_0), also against a load with the
  corrected (5.13)/(5.14).
* Every controller runs the full "step" episode with |x_0| ≤ x̂_0 (1e-6 relative: the
  controllers see the float32 observation, SQTOC aims at x̂_0 exactly).
"""
import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401
from baselines.di import BackwardInductionTable
from qtoc_envs.physics.minimum_time import di_minimum_time

from conftest import rollout, settle_index

ENV = "qtoc/DoubleIntegrator-v0"
W_STEP = 2 * math.pi * 150


def episode(env, policy, options, n=None):
    """Run; returns (x (N+1, 2), u (N,), terminated) from the env's info."""
    r = rollout(env, policy, n, options=options)
    return r.states, np.array([info["u"] for info in r.infos]), r.terminated


@pytest.fixture(scope="module")
def finite_env():
    return gym.make(ENV, actuation="finite")


@pytest.fixture(scope="module")
def table(finite_env):
    p, h = finite_env.unwrapped.params, finite_env.unwrapped.sampling_time
    return BackwardInductionTable(p.tau0, p.tau1, finite_env.unwrapped.u_max, p.x0_max, h, 0.0, 3000)


# ----------------------------------------------------------------------------- backward induction
def test_reached_points_are_the_lattice_5_7(table, finite_env):
    """Every point with a value satisfies (5.7) with integer i (û restored, erratum 11), and every
    (5.7) point of the trusted box has a value."""
    p, h, u = finite_env.unwrapped.params, finite_env.unwrapped.sampling_time, finite_env.unwrapped.u_max
    tau = p.tau0 / (2 * p.tau1 * u)
    jj, kk = np.nonzero(table.value >= 0)
    e0 = (jj + table.j_lo) * table.q0
    e1 = (kk - table.k_max) * table.q1
    unit = h * h * u / (p.tau0 * p.tau1)
    for sign in (1.0, -1.0):
        i = -(e1 + sign * tau * e0 ** 2) / unit
        np.testing.assert_allclose(i, np.round(i), atol=1e-6)
    j = np.arange(table.j_lo, table.j_hi + 1)[:, None]
    k = np.arange(-table.k_max, table.k_max + 1)[None, :]
    on_lattice = ((j + k) % 2 == 0) & (np.abs(k) <= table.trusted_k)
    assert np.all(table.value[on_lattice] >= 0)
    assert np.all(table.value[(j + k) % 2 == 1] == -1)
    assert table.steps(0, 0) == 0


def test_values_equal_brute_force_step_counts(table):
    """For every input sequence s_1 … s_n (n ≤ 7) the start it brings to the origin is, by the
    forward map, j = −S_n, k = −2nj − Σ_m(2S_m + s_{m+1}); the least n per start (x_0 window
    respected) is the true step count. The table agrees on all of them, and has no other
    points with a value ≤ 7."""
    brute = {(0, 0): 0}
    for n in range(1, 8):
        for seq in itertools.product((-1, 0, 1), repeat=n):
            S = np.concatenate([[0], np.cumsum(seq)])
            j = -int(S[-1])
            k = -2 * n * j - int(sum(2 * S[m] + seq[m] for m in range(n)))
            if np.any(j + S < table.j_lo) or np.any(j + S > table.j_hi):
                continue
            brute[(j, k)] = min(brute.get((j, k), n), n)
    for (j, k), n in brute.items():
        assert table.steps(j, k) == n, (j, k)
    jj, kk = np.nonzero((table.value >= 0) & (table.value <= 7))
    assert {(int(a) + table.j_lo, int(b) - table.k_max) for a, b in zip(jj, kk)} == set(brute)


def test_optimal_bi_lands_on_the_origin_in_exactly_the_tabulated_steps(finite_env, table):
    """Episodes from lattice points (j + k even): the env state hits the origin exactly (1e-9 of the lattice
    spacing) after V(j, k) steps and stays there."""
    policy = baselines.make("optimal_bi", finite_env)
    for j, k in [(0, -600), (3, 251), (-7, -1201), (10, 2000), (-2, 0)]:
        n = table.steps(j, k)
        x, _, term = episode(finite_env, policy, {"state": {"x0": j * table.q0, "x1": k * table.q1},
                                                 "reference": {"x1": 0.0}, "load": {"d": 0.0}}, n + 20)
        assert not term
        hit = np.nonzero((np.abs(x[:, 0]) < 1e-9 * table.q0) & (np.abs(x[:, 1]) < 1e-6 * table.q1))[0]
        assert hit.size and hit[0] == n, (j, k, n)
        assert np.all(np.abs(x[n:]) < 1e-6 * table.q1)


def test_value_function_against_the_continuous_minimum_time(table, finite_env):
    """V·h is never below the continuous-time minimum time and exceeds it by less than the time
    the lattice's x_0 steps cost (the x̂_0 window floor(x̂_0/q_0)·q_0 vs x̂_0)."""
    p = finite_env.unwrapped.params
    h = finite_env.unwrapped.sampling_time
    x0_lat = table.j_hi * table.q0
    lattice_di = type(p)(p.tau0, p.tau1, finite_env.unwrapped.u_max, x0_lat)
    rng = np.random.default_rng(0)
    for _ in range(200):
        j = int(rng.integers(table.j_lo, table.j_hi + 1))
        k = int(rng.integers(-table.trusted_k // 2, table.trusted_k // 2)) * 2 + j % 2
        V = table.steps(j, k)
        T = di_minimum_time(lattice_di, (j * table.q0, k * table.q1), 0.0)
        assert T - 1e-12 <= V * h <= T + 3 * h


# ----------------------------------------------------------------------------- episodes
@pytest.mark.parametrize("actuation,name", [("finite", "optimal_bi"), ("finite", "fs_cost"),
                                            ("continuous", "sqtoc")])
def test_step_episode_respects_the_x0_limit(actuation, name):
    env = gym.make(ENV, actuation=actuation)
    x, u, term = episode(env, baselines.make(name, env), {"scenario": "step"})
    p = env.unwrapped.params
    assert not term and len(u) == env.unwrapped.core.max_episode_steps
    assert np.max(np.abs(x[:, 0])) <= p.x0_max * (1 + 1e-6)   # float32 observation: 6e-8 relative
    assert np.max(np.abs(u)) <= env.unwrapped.u_max * (1 + 1e-9)


def test_sqtoc_settles_within_one_percent_of_the_minimum_time_without_chattering():
    env = gym.make(ENV, actuation="continuous")
    x, u, _ = episode(env, baselines.make("sqtoc", env), {"scenario": "step"})
    p, h = env.unwrapped.params, env.unwrapped.sampling_time
    t_min = di_minimum_time(p, (0.0, 0.0), W_STEP)
    k = settle_index((np.abs(x[:, 1] - W_STEP) > 1e-4 * W_STEP) | (np.abs(x[:, 0]) > 0.01 * p.x0_max))
    assert k is not None
    assert 0.995 <= k * h / t_min <= 1.01
    tail = u[k + int(5e-3 / h):]
    assert np.max(np.abs(tail)) <= 1e-3 * env.unwrapped.u_max


def _fs_settle(x, p, u_max, h, x1_ref, d):
    """Index after which |e_0| ≤ (h/τ_0)û and |e_1| ≤ (h²/(τ_0τ_1))û hold to the end (5.17)–(5.18)."""
    return settle_index((np.abs(x[:, 0] - d) > h / p.tau0 * u_max)
                        | (np.abs(x[:, 1] - x1_ref) > h * h / (p.tau0 * p.tau1) * u_max))


def test_fs_cost_steady_error_within_5_17_5_18(finite_env):
    p, h, u_max = finite_env.unwrapped.params, finite_env.unwrapped.sampling_time, finite_env.unwrapped.u_max
    x, _, _ = episode(finite_env, baselines.make("fs_cost", finite_env), {"scenario": "step"})
    k = _fs_settle(x, p, u_max, h, W_STEP, 0.0)
    assert k is not None
    assert k * h <= 1.06 * di_minimum_time(p, (0.0, 0.0), W_STEP)


def test_fs_cost_with_load_uses_the_corrected_limits(finite_env):
    """Decelerating 2π·150 → 0 against d = 2 (so x_0 − d reaches −x̂_0 − d): with the corrected
    (5.13)/(5.14) the FS controller settles within 6 % of the minimum time (the printed ones
    are about 50 % slower, thesis-notes §5.1)."""
    p, h, u_max = finite_env.unwrapped.params, finite_env.unwrapped.sampling_time, finite_env.unwrapped.u_max
    d = 2.0
    x, _, term = episode(finite_env, baselines.make("fs_cost", finite_env),
                         {"state": {"x0": d, "x1": W_STEP}, "reference": {"x1": 0.0}, "load": {"d": d}},
                         int(0.3 / h))
    assert not term
    k = _fs_settle(x, p, u_max, h, 0.0, d)
    assert k is not None
    assert k * h <= 1.06 * di_minimum_time(p, (d, W_STEP), (d, 0.0), d=d)


def test_make_rejects_a_name_that_does_not_fit(finite_env):
    with pytest.raises(ValueError, match="available") as err:
        baselines.make("sqtoc", finite_env)
    for name in ("optimal_bi", "fs_cost"):
        assert name in str(err.value)
    assert {"optimal_bi", "fs_cost"} <= set(baselines.available(finite_env))
