"""RL-ready formulations of the envs: ``decision_interval``, ``episode_end="target"``.

* ``decision_interval=K``: one step is K plant samples with the action held, rewards summed,
  an episode that ends inside the interval ends the step; the compiled kernel equals the NumPy
  reference; the vector env equals N scalar envs (N = 1, 8) through autoresets.
* ``episode_end="target"``: the episode terminates after the dwell in the band; with
  ``reward="time"`` the return of a thesis controller's step is 1 − t_target/h, t_target
  the benchmark's (``benchmarks.metrics``), and the episode lasts t_target/h + dwell − 1 samples.
* Bad kwargs raise ValueError (TypeError for a wrong type) naming the argument; gymnasium's and SB3's checkers pass.
"""
from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import baselines
import qtoc_envs  # noqa: F401
from benchmarks import episode as bench_episode
from benchmarks import scenarios
from benchmarks.metrics import settling_index
from qtoc_envs.core import DriveCore, default_sampling_time, default_target_dwell
from qtoc_envs.tasks import TASKS
from conftest import assert_same_step, run_actions, run_equivalence

IDS = tuple(TASKS)


def _batch_pair(core: DriveCore, n: int, seed: int):
    """Two equal batches of ``n`` random starts (compiled, NumPy reference) and the generator."""
    fast = core.new_batch(n)
    rng = np.random.default_rng(seed)
    core.reset_rows(fast, np.arange(n), [core.scenario_for(rng, None) for _ in range(n)])
    return fast, fast.copy(), rng


def _reset_both(core: DriveCore, fast, ref, rows: np.ndarray, rng) -> None:
    if len(rows):
        sc = [core.scenario_for(rng, None) for _ in rows]
        core.reset_rows(fast, rows, sc)
        core.reset_rows(ref, rows, sc)


# ----------------------------------------------------------------------------- kernel = NumPy
@pytest.mark.parametrize("env_id", IDS)
def test_kernel_matches_numpy_reference_with_interval_and_target(env_id):
    """K = 4 samples per step, the target end with a short dwell, a small sample budget: the
    compiled step equals DriveCore.step_numpy (rows, outputs, batch arrays) over 60 steps."""
    task = TASKS[env_id]
    for cfg in (dict(actuation="finite", reward="time"),
                dict(actuation="continuous", delay=1),
                dict(actuation="finite", reward="time", substeps=2)):
        core = DriveCore(task, decision_interval=4, episode_end="target", target_dwell=2e-4,
                         episode_time=150 * default_sampling_time(cfg["actuation"]), **cfg)
        assert core.max_episode_steps == 150
        n = 6
        fast, _, rng = _batch_pair(core, n, 2)
        fast.x[:3] *= 0.0          # three rows start at rest on a reference 0 (in band: the target)
        fast.ref[:3] = 0.0
        fast.dwell[:3] = 1
        ref = fast.copy()
        ar = np.random.default_rng(3)
        seen = {"reached": 0, "short": 0}
        for _ in range(60):
            if core.discrete_action:
                a = ar.integers(0, core.n_actions, size=(n, 1)).astype(float)
            else:
                a = ar.uniform(-1.0, 1.0, size=(n, core.action_dim))
            a[:3] = 0.0 if not core.discrete_action else (1.0 if task.is_abstract else 0.0)
            o1 = core.step(fast, a)
            assert_same_step(o1, core.step_numpy(ref, a), fast, ref, cfg)
            seen["reached"] += int(o1["reached"].sum())
            seen["short"] += int((o1["samples"] < 4).sum())
            _reset_both(core, fast, ref, np.flatnonzero(o1["terminated"] | (fast.steps >= core.max_episode_steps)),
                        rng)
        assert seen["reached"] > 0 and seen["short"] > 0, seen


# ----------------------------------------------------------------------------- vector = scalar
@pytest.mark.parametrize("env_id,kwargs", [
    ("qtoc/PMSMSpeed-v0", dict(actuation="finite", decision_interval=5)),
    ("qtoc/IMSpeed-v0", dict(actuation="continuous", decision_interval=3, reward="time")),
    ("qtoc/DoubleIntegrator-v0", dict(actuation="finite", decision_interval=5, episode_end="target")),
    ("qtoc/PMSMTorque-v0", dict(actuation="finite", decision_interval=3, episode_end="target",
                                target_dwell=1e-9, reward="time")),
    ("qtoc/PMSMTorque-v0", dict(actuation="continuous", episode_end="target", target_dwell=1e-9)),
])
def test_vector_matches_scalar_with_interval_and_target(env_id, kwargs):
    """N = 8 and N = 1 sub-envs = scalar envs, same seeds and actions, through autoresets
    (M = 12-sample episodes: with K = 5 the third step is cut to 2 samples by the budget)."""
    steps = 36 // kwargs.get("decision_interval", 1)
    run_equivalence(env_id, 8, steps, **kwargs)
    run_equivalence(env_id, 1, steps, **kwargs)
    run_equivalence(env_id, 8, steps, mode="same_step", **kwargs)


# ----------------------------------------------------------------------------- interval semantics
@pytest.mark.parametrize("env_id,act", [("qtoc/PMSMSpeed-v0", "finite"), ("qtoc/IMFlux-v0", "continuous"),
                                        ("qtoc/TripleIntegrator-v0", "continuous")])
def test_decision_interval_holds_the_action_and_sums_the_rewards(env_id, act):
    k = 4
    fine = gym.make(env_id, actuation=act)
    coarse = gym.make(env_id, actuation=act, decision_interval=k)
    fine.reset(seed=3, options={"scenario": "step"})
    coarse.reset(seed=3, options={"scenario": "step"})
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = int(rng.integers(coarse.action_space.n)) if act == "finite" else rng.uniform(-1, 1, coarse.action_space.shape)
        steps = run_actions(fine, [a] * k)
        obs, rew, term, trunc, info = coarse.step(a)
        assert info["samples"] == k == len(steps)
        np.testing.assert_array_equal(obs, steps[-1][0])
        assert rew == pytest.approx(sum(s[1] for s in steps), rel=1e-12, abs=1e-12)
        assert info["time"] == pytest.approx(steps[-1][4]["time"], rel=1e-12)
        assert info["state"] == pytest.approx(steps[-1][4]["state"], rel=1e-12)
        assert not term and not trunc


def test_decision_interval_a_trip_inside_the_interval_ends_the_step():
    """|i| starts at 19.5 A (trip 20 A): the full voltage trips it after a few samples; the
    K = 50 step stops there, terminated, with the samples' rewards and the trip penalty."""
    opts = {"scenario": "step", "state": {"i_alpha": 19.5}}
    fine = gym.make("qtoc/PMSMSpeed-v0", actuation="finite")
    coarse = gym.make("qtoc/PMSMSpeed-v0", actuation="finite", decision_interval=50)
    fine.reset(seed=0, options=opts)
    coarse.reset(seed=0, options=opts)
    steps = run_actions(fine, [1] * 50)                          # v_1 along +α
    obs, rew, term, trunc, info = coarse.step(1)
    assert steps[-1][2] and len(steps) < 50
    assert term and not trunc and info["tripped"] == "i_mag" == steps[-1][4]["tripped"]
    assert info["samples"] == len(steps)
    assert rew == pytest.approx(sum(s[1] for s in steps), rel=1e-12)
    np.testing.assert_array_equal(obs, steps[-1][0])


def test_decision_interval_truncates_after_the_sample_budget():
    """The env truncates itself at its duration in samples, whatever K (651 for TwoMassTorsion):
    651 = 16·40 + 11; gym.make's max_episode_steps counts agent steps on top."""
    env = gym.make("qtoc/TwoMassTorsion-v0", actuation="continuous", decision_interval=40)
    env.reset(seed=0)
    zero = np.zeros(2, dtype=np.float32)
    n = 0
    while True:
        _, _, term, trunc, info = env.step(zero)
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == 17 and info["samples"] == 11
    assert env.unwrapped._batch.steps.item() == env.unwrapped.core.max_episode_steps == 651
    env = gym.make("qtoc/TwoMassTorsion-v0", actuation="continuous", decision_interval=40, max_episode_steps=5)
    env.reset(seed=0)
    trunc = [env.step(zero)[3] for _ in range(5)]
    assert trunc == [False] * 4 + [True] and env.unwrapped._batch.steps.item() == 200


# ----------------------------------------------------------------------------- target semantics
def test_target_end_terminates_after_the_dwell_and_counts_the_start():
    """At rest on the reference (in band at reset) the DI terminates after dwell − 1 steps
    with reward 0, info["target_reached"]; the dwell default is 10 % of the episode time."""
    env = gym.make("qtoc/DoubleIntegrator-v0", actuation="continuous", episode_end="target", reward="time")
    core = env.unwrapped.core
    assert core.target_dwell == pytest.approx(default_target_dwell(core.task)) == pytest.approx(0.08)
    assert core.dwell_samples == math.ceil(0.08 / core.h)
    env.reset(seed=0, options={"state": {"x0": 0.0, "x1": 1.0}, "reference": {"x1": 1.0}, "load": {"d": 0.0}})
    zero = np.zeros(1, dtype=np.float32)
    for k in range(1, core.dwell_samples):
        _, rew, term, trunc, info = env.step(zero)
        assert rew == 0.0 and term == (k == core.dwell_samples - 1) and not trunc
        assert info["target_reached"] == term
    assert term


def test_target_end_leaving_the_band_restarts_the_dwell():
    """In band, out, in again: a 5-sample dwell completes only after 5 consecutive in-band
    samples (the start sample counts) of the second stay (PMSMTorque from rest, finite: v_0
    holds T_e = 0, v_2 raises it by ≈ 0.92 N m per sample, v_5 lowers it)."""
    env = gym.make("qtoc/PMSMTorque-v0", actuation="finite", episode_end="target",
                   target_dwell=5 * 30.725e-6 - 1e-12)
    assert env.unwrapped.core.dwell_samples == 5
    _, info = env.reset(seed=0, options={"scenario": "step", "state": {}, "reference": {"T_e": 0.0}})
    inside, reached = [info["in_band"]], []
    for a in [0, 0, 2, 2, 2, 5, 5, 5, 0, 0, 0, 0, 0, 0]:
        _, _, term, _, info = env.step(a)
        inside.append(info["in_band"])
        reached.append(info["target_reached"])
        assert term == reached[-1]
        if term:
            break
    expected = [all(inside[max(0, k - 4):k + 1]) and k >= 4 for k in range(1, len(inside))]
    assert reached == expected and reached[-1] and not all(inside)


CASES = [("PMSMSpeed", "continuous", "sqtoc"), ("PMSMTorque", "finite", "fs_mpc"),
         ("PMSMTorque", "continuous", "cs_mpc"), ("TwoMassTorsion", "continuous", "sqtoc"),
         ("TripleIntegrator", "finite", "sqtoc")]


@pytest.mark.parametrize("name,act,policy", CASES)
def test_time_reward_return_is_the_benchmarks_time_to_target(name, act, policy):
    """A thesis controller on the thesis step: with episode_end="target" and reward="time"
    the episode return is −(the samples outside the band before t_target) = 1 − t_target/h for
    these steps, which enter the band once; t_target from the benchmark's own run of the case
    (benchmarks.episode.run_case, benchmarks.metrics). The episode lasts t_target/h + D − 1
    samples (D the dwell: the start sample counts, the sample at t_target is the first of D)."""
    case = next(c for c in scenarios.cases("thesis", envs=[name], actuations=[act]) if c.scenario == "step")
    row = bench_episode.run_case(case, policy)
    assert row["status"] == "ok" and row["settled"], row
    env = gym.make(case.env_id, actuation=act, episode_end="target", reward="time", limit_penalty=0.0)
    core = env.unwrapped.core
    pol = baselines.make(policy, env)
    obs, info = env.reset(**case.reset_kwargs())
    inside = [info["in_band"]]
    ret, n, term = 0.0, 0, False
    while not term:
        obs, rew, term, trunc, info = env.step(pol.predict(obs)[0])
        ret += rew
        n += 1
        inside.append(info["in_band"])
        assert not trunc
    assert info["target_reached"] and info["tripped"] is None
    k_target = round(row["t_target"] / core.h)
    assert abs(k_target * core.h - row["t_target"]) < 1e-9
    assert settling_index(np.array(inside)) == k_target            # the same samples as the benchmark's
    assert n == k_target + core.dwell_samples - 1
    assert ret == -(np.count_nonzero(~np.array(inside[1:k_target])))
    assert ret == 1 - k_target


# ----------------------------------------------------------------------------- bad input, checkers
@pytest.mark.parametrize("kwargs,error,match", [
    (dict(decision_interval=0), ValueError, r"decision_interval: expected an integer in \[1, 100000\]"),
    (dict(decision_interval=100_001), ValueError, r"decision_interval: expected an integer in \[1, 100000\]"),
    (dict(decision_interval=2.5), TypeError, r"decision_interval: expected an integer in \[1, 100000\]"),
    (dict(decision_interval=True), TypeError, r"decision_interval: expected an integer in \[1, 100000\]"),
    (dict(episode_end="settled"), ValueError, r"episode_end: expected one of \('time_limit', 'target'\)"),
    (dict(target_dwell=1e-3), ValueError, "target_dwell: only applies with episode_end='target'"),
    (dict(episode_end="target", target_dwell=-1.0), ValueError, "target_dwell: expected a positive number"),
    (dict(episode_end="target", target_dwell=1e300), ValueError, "target_dwell: expected a number ≤"),
])
def test_bad_kwargs_name_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("qtoc/PMSMSpeed-v0", **kwargs)
    with pytest.raises(error, match=match):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, **kwargs)


@pytest.mark.parametrize("env_id,kwargs", [
    ("qtoc/PMSMSpeed-v0", dict(actuation="finite", decision_interval=10, episode_end="target", reward="time")),
    ("qtoc/DoubleIntegrator-v0", dict(actuation="continuous", decision_interval=4, episode_end="target")),
    ("qtoc/PMSMSpeed-v0", dict(actuation="finite", command="torque")),
    ("qtoc/IMSpeed-v0", dict(actuation="continuous", command="torque", decision_interval=5, episode_end="target")),
])
def test_checkers_pass_for_the_new_modes(env_id, kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(gym.make(env_id, **kwargs).unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, **kwargs), warn=True)
    assert [str(w.message) for w in caught] == []


# ----------------------------------------------------------------------------- command="torque"
CASCADE = [("qtoc/PMSMSpeed-v0", "continuous"), ("qtoc/PMSMPosition-v0", "finite"),
           ("qtoc/IMFlux-v0", "continuous"), ("qtoc/IMSpeed-v0", "finite"), ("qtoc/TwoMassTorsion-v0", "finite")]


@pytest.mark.parametrize("env_id,act", CASCADE)
def test_torque_command_kernel_matches_numpy_reference(env_id, act):
    """The inner loop inside the compiled kernel = DriveCore.step_numpy calling the same row
    function from Python, with K = 3 and the target end."""
    core = DriveCore(TASKS[env_id], actuation=act, command="torque", decision_interval=3, episode_end="target",
                     target_dwell=1e-4)
    n = 4
    fast, ref, rng = _batch_pair(core, n, 4)
    ar = np.random.default_rng(5)
    for _ in range(40):
        a = ar.uniform(-1.0, 1.0, size=(n, core.action_dim))
        assert_same_step(core.step(fast, a), core.step_numpy(ref, a), fast, ref, env_id)
        _reset_both(core, fast, ref, np.flatnonzero(fast.steps >= 60), rng)


@pytest.mark.parametrize("env_id,act", CASCADE)
def test_torque_command_vector_matches_scalar(env_id, act):
    kwargs = dict(actuation=act, command="torque", decision_interval=2)
    run_equivalence(env_id, 8, 18, **kwargs)
    run_equivalence(env_id, 1, 18, **kwargs)


REPRO = [("PMSMSpeed", "continuous", {}), ("PMSMPosition", "continuous", {}), ("PMSMPosition", "finite", {}),
         ("TwoMassTorsion", "continuous", {}), ("TwoMassTorsion", "finite", {"sigma_delta": False}),
         ("IMFlux", "continuous", {}), ("IMSpeed", "continuous", {})]


def _trajectory(env, policy, n):
    obs, info = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    states, inside = [list(info["state"].values())], [info["in_band"]]
    for _ in range(n):
        obs, _, term, trunc, info = env.step(policy.predict(obs)[0])
        states.append(list(info["state"].values()))
        inside.append(info["in_band"])
        assert not (term or trunc)
    return np.array(states), np.array(inside)


@pytest.mark.parametrize("name,act,kw", REPRO)
def test_sqtoc_outer_law_on_the_torque_command_reproduces_the_sqtoc_policy(name, act, kw):
    """The thesis step: the cascade env driven by the SQTOC outer law (baselines.cascade) and the
    voltage env driven by the ``sqtoc`` policy (the same outer law, its own inner loop) give the
    same samples: bitwise for finite actuation (the FS-MPC choice is the same), and for
    continuous actuation the same trajectory up to the float32 rounding of the observation the
    voltage-mode policy reads (the controlled quantity within 5 % of its band, the same
    time-to-target within one sample)."""
    case = next(c for c in scenarios.cases("thesis", envs=[name], actuations=[act]) if c.scenario == "step")
    volt = gym.make(case.env_id, actuation=act)
    torque = gym.make(case.env_id, actuation=act, command="torque")
    n = min(int(1.3 * bench_episode.run_case(case, "sqtoc")["t_target"] / volt.unwrapped.core.h),
            volt.unwrapped.core.max_episode_steps)
    xa, ia = _trajectory(volt, baselines.make("sqtoc", volt, **kw), n)
    xb, ib = _trajectory(torque, baselines.make("sqtoc", torque), n)
    core = volt.unwrapped.core
    if act == "finite":
        np.testing.assert_array_equal(xa, xb)
        return
    for ref_name, c in core.task.controlled.items():
        ya = core.task.signals(xa, core.params)[c.signal]
        yb = core.task.signals(xb, core.params)[c.signal]
        band = volt.unwrapped._band[ref_name]
        assert np.max(np.abs(ya - yb)) < 0.05 * band, ref_name
    assert abs(settling_index(ia) - settling_index(ib)) <= 1


def test_torque_command_spaces_and_scaling():
    env = gym.make("qtoc/IMSpeed-v0", actuation="finite", command="torque")
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.unwrapped.core.command_ranges == {"T_e": (0.0, 6.0), "psi": (0.6, 0.55)}
    assert gym.make("qtoc/TwoMassTorsion-v0", command="torque").unwrapped.core.command_ranges == {"T_e": (0.0, 10.24)}
    assert baselines.available(gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", command="torque")) == \
        ["random", "sqtoc", "zero"]


@pytest.mark.parametrize("env_id,kwargs,match", [
    ("qtoc/PMSMSpeed-v0", dict(command="current"), r"command: expected one of \('voltage', 'torque'\)"),
    ("qtoc/PMSMTorque-v0", dict(command="torque"), r"command: 'torque' needs an outer-loop task, one of \("),
    ("qtoc/DoubleIntegrator-v0", dict(command="torque"), r"command: 'torque' needs an outer-loop task"),
    ("qtoc/PMSMSpeed-v0", dict(command="torque", delay=1), "delay: command='torque'"),
])
def test_bad_command_names_the_argument(env_id, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make_vec(env_id, num_envs=2, **kwargs)


# ----------------------------------------------------------------------------- shaping
def test_shaping_kernel_matches_numpy_and_vector_matches_scalar():
    core = DriveCore(TASKS["qtoc/PMSMSpeed-v0"], actuation="continuous", decision_interval=3, shaping_gamma=0.97,
                     shaping_weight=2.0, episode_end="target", target_dwell=1e-4)
    n = 5
    fast, ref, _ = _batch_pair(core, n, 6)
    ar = np.random.default_rng(1)
    for _ in range(30):
        a = ar.uniform(-1.0, 1.0, size=(n, 2))
        assert_same_step(core.step(fast, a), core.step_numpy(ref, a), fast, ref, "shaping")
        assert np.allclose(fast.potential, ref.potential, rtol=1e-12, atol=1e-12)
    for kwargs in (dict(actuation="finite", shaping_gamma=0.9), dict(actuation="finite", shaping_gamma=1.0,
                                                                     episode_end="target", target_dwell=1e-9)):
        run_equivalence("qtoc/PMSMTorque-v0", 8, 30, **kwargs)


def test_shaping_telescopes_to_minus_the_start_potential():
    """γ = 1: a terminated episode's shaped return = its plain return − Φ(s_0), Φ(s_0) =
    −w·|ω* − ω(0)|/scale (the DI SQTOC on the target end: the shaping changes no decision)."""
    returns = {}
    for kw in ({}, dict(shaping_gamma=1.0, shaping_weight=3.0)):
        env = gym.make("qtoc/DoubleIntegrator-v0", actuation="continuous", episode_end="target", reward="time", **kw)
        pol = baselines.make("sqtoc", env)
        obs, _ = env.reset(seed=0, options={"scenario": "step"})
        ret, term = 0.0, False
        while not term:
            obs, rew, term, trunc, info = env.step(pol.predict(obs)[0])
            ret += rew
            assert not trunc
        returns[bool(kw)] = ret
    phi0 = -3.0 * (2 * math.pi * 150) / TASKS["qtoc/DoubleIntegrator-v0"].controlled["x1"].scale
    assert returns[True] == pytest.approx(returns[False] - phi0, abs=1e-9)


@pytest.mark.parametrize("kwargs,match", [
    (dict(shaping_gamma=1.5), r"shaping_gamma: expected the agent's discount in \(0, 1\]"),
    (dict(shaping_gamma=0.0), "shaping_gamma: expected a positive number"),
    (dict(shaping_weight=2.0), "shaping_weight: only applies with shaping_gamma"),
    (dict(shaping_gamma=0.99, shaping_weight=-1.0), "shaping_weight: expected a number ≥ 0"),
])
def test_bad_shaping_names_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("qtoc/PMSMSpeed-v0", **kwargs)
