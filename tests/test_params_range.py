"""Parameter randomisation: ``gym.make(id, params_range={name: (low, high)})``.

Each reset draws every named parameter as its nominal value (the env's ``params``) × a factor
~ U(low, high) from the env's own generator, before the start case; the episode's plant runs on
the draw, ``info["params"]`` reports it, ``env.unwrapped.episode_params`` is its dataclass. Checked
here: reproducibility under ``reset(seed=…)``, the draws' range and spread, the plant of a draw
against ``gym.make(id, params=<that draw>)`` step for step (scalar and vector, bit for bit), the
compiled step against the NumPy reference with per-row parameters, vector sub-envs against scalar
envs seeded alike (through autoresets), the controllers' default model (nominal) and bad inputs.
"""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from conftest import EQUIVALENCE_STEPS, assert_same_step, random_actions, run_equivalence

import baselines
import qtoc_envs
from qtoc_envs.core import DriveCore
from qtoc_envs.physics import params as P
from qtoc_envs.tasks import TASKS

#: One range per family (the two-mass motor's electrics by their nested names).
RANGES = {
    "qtoc/PMSMSpeed-v0": {"L_q": (0.8, 1.2), "J_m": (0.5, 2.0), "psi_m": (0.9, 1.1)},
    "qtoc/PMSMTorque-v0": {"r_s": (0.7, 1.3), "L_d": (0.8, 1.2)},
    "qtoc/IMSpeed-v0": {"r_r": (0.8, 1.2), "L_m": (0.95, 1.0), "J_m": (0.8, 1.2)},
    "qtoc/IMFlux-v0": {"r_s": (0.8, 1.2), "L_s": (1.0, 1.02)},
    "qtoc/TwoMassTorsion-v0": {"motor.L_q": (0.8, 1.2), "c": (0.7, 1.3), "J_l": (0.8, 1.2)},
    "qtoc/DoubleIntegrator-v0": {"tau0": (0.8, 1.2), "tau1": (0.5, 1.5)},
    "qtoc/AbstractTwoMass-v0": {"omega_c": (0.9, 1.1), "k_d": (0.8, 1.2)},
}


def _factors(info: dict, base, names) -> np.ndarray:
    return np.array([info["params"][n] / P._nominal(base, n) for n in names])


def _actions(env, n: int, seed: int = 3) -> list:
    rng = np.random.default_rng(seed)
    return list(random_actions(env.action_space, rng, n))


@pytest.mark.parametrize("env_id", ["qtoc/PMSMSpeed-v0", "qtoc/TwoMassTorsion-v0", "qtoc/IMSpeed-v0"])
def test_draws_reproducible_in_range_and_spread(env_id):
    """reset(seed=s) repeats the draws (and the episodes' next draws); every value lies in its
    range; successive resets draw different values; info carries them on reset and every step."""
    spec = RANGES[env_id]
    a = gym.make(env_id, params_range=spec)
    b = gym.make(env_id, params_range=spec)
    base = a.unwrapped.params
    names = a.unwrapped.core.params_range.names
    assert set(names) == set(spec)
    draws = []
    for k in range(40):
        ia = a.reset(seed=k)[1] if k % 10 == 0 else a.reset()[1]
        ib = b.reset(seed=k)[1] if k % 10 == 0 else b.reset()[1]
        assert ia["params"] == ib["params"]
        assert all(isinstance(v, float) for v in ia["params"].values())
        f = _factors(ia, base, names)
        lo, hi = np.array([spec[n][0] for n in names]), np.array([spec[n][1] for n in names])
        assert np.all(f >= lo - 1e-15) and np.all(f <= hi + 1e-15)
        draws.append(f)
        ep = a.unwrapped.episode_params
        for n in names:
            head, _, tail = n.partition(".")
            assert (getattr(getattr(ep, head), tail) if tail else getattr(ep, head)) == ia["params"][n]
    draws = np.array(draws)
    assert len(np.unique(draws[:, 0])) == len(draws)              # every reset draws anew
    assert np.all(draws.max(axis=0) - draws.min(axis=0) > 0.5 * (hi - lo))   # and covers the range
    info = a.reset(seed=0)[1]
    for action in _actions(a, 3):
        _, reward, *_, step_info = a.step(action)
        assert step_info["params"] == info["params"] and np.isfinite(reward)
    assert a.unwrapped.params == base                               # the nominal set stays


@pytest.mark.parametrize("env_id, kwargs", [
    ("qtoc/PMSMSpeed-v0", dict(actuation="continuous")),
    ("qtoc/PMSMTorque-v0", dict(actuation="finite")),
    ("qtoc/IMSpeed-v0", dict(actuation="finite", observation="measured")),
    ("qtoc/IMFlux-v0", dict(actuation="continuous", command="torque")),
    ("qtoc/TwoMassTorsion-v0", dict(actuation="continuous", pwm="switched", delay=1)),
    ("qtoc/DoubleIntegrator-v0", dict(actuation="continuous")),
    ("qtoc/AbstractTwoMass-v0", dict(actuation="finite")),
    ("qtoc/PMSMSpeed-v0", dict(actuation="finite", command="torque")),
])
def test_drawn_plant_equals_params_of_the_draw(env_id, kwargs):
    """The episode's plant is gym.make(id, params=<the draw>): the same observations, rewards and
    infos bit for bit over 60 steps of random actions, from the thesis step and from a random
    start given as reset options (with command="torque" the inner loop runs on the draw too)."""
    env = gym.make(env_id, params_range=RANGES[env_id], **kwargs)
    for seed, options in ((0, {"scenario": "step"}), (1, None)):
        obs, info = env.reset(seed=seed, options=options)
        plain = gym.make(env_id, params=env.unwrapped.episode_params, **kwargs)
        assert plain.unwrapped.core.substeps == env.unwrapped.core.substeps
        same = {"state": info["state"], "reference": info["reference"]}
        if plain.unwrapped.task.has_load:
            same["load"] = {plain.unwrapped.core.load_name: info["load"][plain.unwrapped.core.load_name]}
        obs2, info2 = plain.reset(seed=seed, options=same if options is None else options)
        np.testing.assert_array_equal(obs, obs2)
        assert info2["state"] == info["state"]
        for action in _actions(env, 60, seed):
            o1, r1, t1, u1, i1 = env.step(action)
            o2, r2, t2, u2, i2 = plain.step(action)
            np.testing.assert_array_equal(o1, o2)
            assert (r1, t1, u1) == (r2, t2, u2) and np.isfinite(r1) and np.all(np.isfinite(o1))
            assert i1.pop("params") == info["params"]
            assert i1.keys() == i2.keys() and i1["state"] == i2["state"]
            if t1 or u1:
                break


def test_vector_sub_env_plant_equals_params_of_its_draw():
    """Sub-env i of the vector env runs gym.make(id, params=<its draw>) bit for bit."""
    env_id, spec = "qtoc/TwoMassTorsion-v0", RANGES["qtoc/TwoMassTorsion-v0"]
    venv = gym.make_vec(env_id, num_envs=3, actuation="continuous", params_range=spec)
    vobs, vinfo = venv.reset(seed=4, options={"scenario": "step"})
    drawn = venv.unwrapped.episode_params
    assert len(set(drawn)) == 3
    plains = [gym.make(env_id, actuation="continuous", params=p) for p in drawn]
    for i, env in enumerate(plains):
        np.testing.assert_array_equal(env.reset(options={"scenario": "step"})[0], vobs[i])
        for n in spec:
            head, _, tail = n.partition(".")
            assert vinfo["params"][n][i] == (getattr(getattr(drawn[i], head), tail) if tail
                                             else getattr(drawn[i], head))
    for actions in _actions(venv.unwrapped, 50):
        vobs, vrew, *_ = venv.step(actions)
        for i, env in enumerate(plains):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_array_equal(o, vobs[i])
            assert r == vrew[i]


@pytest.mark.parametrize("env_id, kwargs", [
    ("qtoc/PMSMSpeed-v0", dict(actuation="continuous")),
    ("qtoc/IMSpeed-v0", dict(actuation="finite", observation="measured", current_noise=0.1)),
    ("qtoc/TwoMassTorsion-v0", dict(actuation="finite")),
    ("qtoc/AbstractTwoMass-v0", dict(actuation="continuous")),
])
@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_vector_matches_scalar_envs_seeded_alike(env_id, kwargs, mode):
    """Sub-env i reset with seed s + i draws what gym.make(id) reset with seed s + i draws, and
    keeps doing so through its autoresets (each draws from the sub-env's own generator):
    observations, rewards and infos (``params`` included) agree (conftest.run_equivalence)."""
    venv = run_equivalence(env_id, 3, 4 * EQUIVALENCE_STEPS, mode, params_range=RANGES[env_id], **kwargs)
    drawn = venv.unwrapped.episode_params
    assert len(set(drawn)) == 3


@pytest.mark.parametrize("env_id, kwargs", [
    ("qtoc/PMSMSpeed-v0", dict(actuation="continuous", delay=1)),
    ("qtoc/IMSpeed-v0", dict(actuation="finite", decision_interval=3)),
    ("qtoc/TwoMassTorsion-v0", dict(actuation="continuous", pwm="switched")),
    ("qtoc/IMFlux-v0", dict(actuation="finite", command="torque")),
    ("qtoc/DoubleIntegrator-v0", dict(actuation="finite")),
])
def test_kernel_matches_numpy_reference_per_row(env_id, kwargs):
    """With per-row parameters the compiled step equals DriveCore.step_numpy to 1e-12 (rows,
    outputs, batch), 100 steps of 5 rows each on its own draw, with mid-run resets of some rows."""
    core = DriveCore(TASKS[env_id], params_range=RANGES[env_id], **kwargs)
    n = 5
    fast = core.new_batch(n)
    rng = np.random.default_rng(1)
    starts = [core.episode_start(rng, None) for _ in range(n)]
    core.reset_rows(fast, np.arange(n), [s for s, _ in starts], [d for _, d in starts])
    assert len({p for p in fast.params}) == n
    ref = fast.copy()
    ar = np.random.default_rng(3)
    for k in range(100):
        if core.discrete_action:
            a = ar.integers(0, core.n_actions, size=(n, 1)).astype(float)
        else:
            a = ar.uniform(-1.0, 1.0, size=(n, core.action_dim))
        assert_same_step(core.step(fast, a), core.step_numpy(ref, a), fast, ref, env_id)
        np.testing.assert_array_equal(fast.kernel, ref.kernel)
        if k % 30 == 29:
            rows = np.array([0, 3])
            starts = [core.episode_start(rng, None) for _ in rows]
            for batch in (fast, ref):
                core.reset_rows(batch, rows, [s for s, _ in starts], [d for _, d in starts])


def test_controllers_default_to_the_nominal_model():
    """baselines.make(name, env) builds on the nominal parameters (the mismatch experiment);
    model=env.unwrapped.episode_params gives a controller that knows the draw."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", params_range={"J_m": (1.5, 2.0)})
    env.reset(seed=0)
    nominal = baselines.make("sqtoc", env)
    assert nominal.model.params == env.unwrapped.params == P.PMSMParams()
    assert env.unwrapped.description.params == env.unwrapped.params
    assert dict(env.unwrapped.description.params_range) == {"J_m": (1.5, 2.0)}
    matched = baselines.make("sqtoc", env, model=env.unwrapped.episode_params)
    assert matched.model.params == env.unwrapped.episode_params != nominal.model.params
    assert not gym.make("qtoc/PMSMSpeed-v0").unwrapped.description.params_range


def test_substeps_follow_the_fastest_corner():
    """The default RK4 sub-steps follow the fastest time constant over the box's corners: the same
    number as gym.make(id, params=<that corner>); an explicit one too coarse for it is refused."""
    spec = {"r_s": (1.0, 150.0), "L_d": (0.5, 1.0)}
    core = gym.make("qtoc/PMSMTorque-v0", params_range=spec).unwrapped.core
    with pytest.warns(UserWarning, match="v_dc"):           # r_s 150 × too large for û to hold T̂_e
        corner = gym.make("qtoc/PMSMTorque-v0", params={"r_s": 150 * 2.2, "L_d": 0.5 * 8.4e-3}).unwrapped.core
    assert core.substeps == corner.substeps == 37
    with pytest.raises(ValueError, match="substeps"):
        gym.make("qtoc/PMSMTorque-v0", params_range=spec, substeps=1)


def test_no_range_is_the_plain_env():
    """params_range=None or {} is the env without randomisation: no info key, the shared kernel."""
    for spec in (None, {}):
        env = gym.make("qtoc/PMSMSpeed-v0", params_range=spec)
        obs, info = env.reset(seed=0)
        assert "params" not in info and env.unwrapped.core.params_range is None
        plain = gym.make("qtoc/PMSMSpeed-v0")
        np.testing.assert_array_equal(obs, plain.reset(seed=0)[0])


def test_params_and_range_compose():
    """The factors apply to the env's params=, not the thesis preset."""
    env = gym.make("qtoc/PMSMSpeed-v0", params={"L_q": 20e-3}, params_range={"L_q": (0.5, 0.5)})
    assert env.reset(seed=0)[1]["params"] == {"L_q": 10e-3}


def test_sb3_adapter_carries_params():
    pytest.importorskip("stable_baselines3")
    from qtoc_envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=2, info_keys=("params",),
                            params_range={"L_q": (0.8, 1.2)})
    venv.seed(0)
    venv.reset()
    assert [set(i["params"]) for i in venv.reset_infos] == [{"L_q"}, {"L_q"}]
    _, _, _, infos = venv.step(np.zeros(2, dtype=np.int64))
    assert [i["params"] for i in infos] == [{"L_q": p.L_q} for p in venv.venv.episode_params]


@pytest.mark.parametrize("env_id, spec, error, match", [
    ("qtoc/PMSMSpeed-v0", [("L_q", (0.8, 1.2))], TypeError, r"^params_range: expected a dict"),
    ("qtoc/PMSMSpeed-v0", {"L_x": (0.8, 1.2)}, ValueError, r"params_range\['L_x'\]: unknown .*'L_q'"),
    ("qtoc/PMSMSpeed-v0", {"v_dc": (0.8, 1.2)}, ValueError, r"params_range\['v_dc'\]: an env setting"),
    ("qtoc/PMSMSpeed-v0", {"i_max": (0.8, 1.2)}, ValueError, r"params_range\['i_max'\]: an env setting"),
    ("qtoc/DoubleIntegrator-v0", {"x0_max": (0.8, 1.2)}, ValueError, r"params_range\['x0_max'\]: an env setting"),
    ("qtoc/PMSMSpeed-v0", {"p": (1, 2)}, ValueError, r"params_range\['p'\]: the integer pole-pair"),
    ("qtoc/PMSMSpeed-v0", {"L_q": 1.2}, TypeError, r"params_range\['L_q'\]: expected \(low, high\)"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (0.8, 1.0, 1.2)}, TypeError, r"params_range\['L_q'\]: expected \(low, high\)"),
    ("qtoc/PMSMSpeed-v0", {"L_q": ("0.8", 1.2)}, TypeError, r"params_range\['L_q'\]\[0\]: expected a real"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (True, 1.2)}, TypeError, r"params_range\['L_q'\]\[0\]: expected a real"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (1.2, 0.8)}, ValueError, r"params_range\['L_q'\]: expected low ≤ high"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (0.0, 1.2)}, ValueError, r"params_range\['L_q'\]\[0\]: expected a positive"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (-1.0, 1.2)}, ValueError, r"params_range\['L_q'\]\[0\]: expected a positive"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (0.8, float("inf"))}, ValueError, r"params_range\['L_q'\]\[1\]: expected a finite"),
    ("qtoc/PMSMSpeed-v0", {"L_q": (float("nan"), 1.2)}, ValueError, r"params_range\['L_q'\]\[0\]: expected a finite"),
    ("qtoc/PMSMSpeed-v0", {1: (0.8, 1.2)}, TypeError, r"params_range: expected parameter names"),
    ("qtoc/IMSpeed-v0", {"L_m": (1.0, 1.03)}, ValueError, r"params_range\['L_m'\]: expected L_m < L_s .*corner L_m × 1.03"),
    ("qtoc/IMSpeed-v0", {"L_m": (1.0, 1.01), "L_r": (0.98, 1.0)}, ValueError,
     r"params_range\['L_m'\]: expected L_m < L_r .*corner L_r × 0.98, L_m × 1.01"),
    ("qtoc/TwoMassTorsion-v0", {"L_q": (0.8, 1.2)}, ValueError, r"params_range\['L_q'\]: unknown .*'motor.L_q'"),
    ("qtoc/TwoMassTorsion-v0", {"motor.J_m": (0.8, 1.2)}, ValueError, r"motor's inertia is params_range\['J_m'\]"),
    ("qtoc/TwoMassTorsion-v0", {"motor.v_dc": (0.8, 1.2)}, ValueError, r"params_range\['motor.v_dc'\]: an env setting"),
    ("qtoc/PMSMTorque-v0", {"r_s": (1.0, 1e5)}, ValueError, r"^params_range: the plant's fastest time constant"),
])
def test_bad_params_range(env_id, spec, error, match):
    with pytest.raises(error, match=match):
        gym.make(env_id, params_range=spec)
    with pytest.raises(error, match=match):
        gym.make_vec(env_id, num_envs=2, params_range=spec)


def test_a_list_pair_is_a_range():
    """A list of two (YAML/JSON configurations have no tuples) is the same range as the tuple."""
    a = gym.make("qtoc/PMSMSpeed-v0", params_range={"L_q": [0.8, 1.2]}).reset(seed=3)[1]
    b = gym.make("qtoc/PMSMSpeed-v0", params_range={"L_q": (0.8, 1.2)}).reset(seed=3)[1]
    assert a["params"] == b["params"]


def test_draw_order_is_the_dataclass_order():
    """The draw does not depend on the order of the dict's keys."""
    a = gym.make("qtoc/PMSMSpeed-v0", params_range={"L_q": (0.8, 1.2), "r_s": (0.5, 1.5)})
    b = gym.make("qtoc/PMSMSpeed-v0", params_range={"r_s": (0.5, 1.5), "L_q": (0.8, 1.2)})
    assert a.reset(seed=9)[1]["params"] == b.reset(seed=9)[1]["params"]
    assert a.unwrapped.core.params_range.names == ("r_s", "L_q")
    assert dataclasses.is_dataclass(a.unwrapped.episode_params)


def _two_mass_step(seed: int):
    from benchmarks.scenarios import cases
    case = next(c for c in cases("thesis", ["qtoc/TwoMassTorsion-v0"]) if c.scenario == "step"
                and c.actuation == "continuous")
    return dataclasses.replace(case, seed=seed)


def test_benchmark_episode_metrics_use_the_episode_plant():
    """benchmarks.episode on a randomised env: the episode's signals (and the copper losses) are
    those of its draw, the same row as the env made with params=<the draw>."""
    from benchmarks.episode import run_policy
    spec = {"motor.r_s": (1.5, 2.0), "c": (0.7, 0.9)}
    case = _two_mass_step(2)
    env = gym.make(case.env_id, actuation=case.actuation, params_range=spec)
    env.reset(**case.reset_kwargs())
    draw = env.unwrapped.episode_params
    policy = baselines.make("sqtoc", env)
    drawn = run_policy(case, policy, env_kwargs={"params_range": spec})
    fixed = run_policy(case, policy, env_kwargs={"params": draw})
    nominal = run_policy(case, policy)
    keys = [k for k in fixed if not k.startswith("decision") and k not in ("rtf",)]
    assert {k: drawn[k] for k in keys} == {k: fixed[k] for k in keys}
    assert drawn["copper_j"] != nominal["copper_j"]


def test_robustness_over_drawn_plants():
    """benchmarks.robustness --params-range: per draw a nominal-model and a matched-model run on
    the same drawn plant (the matched run is the run on gym.make(params=<draw>) with that model),
    and the table summarises them."""
    from benchmarks import robustness as R
    from benchmarks.episode import run_policy
    spec = {"J_m": (0.8, 1.2), "c": (0.8, 1.2)}
    jobs = R.draw_jobs(["qtoc/TwoMassTorsion-v0"], spec, 2)
    assert len(jobs) == 2 * 2 * 2 and {j[3] for j in jobs} == {"nominal", "matched"}
    case = _two_mass_step(1)
    rows = [R.run_draw((case, "sqtoc", spec, m)) for m in ("nominal", "matched")]
    env = gym.make(case.env_id, actuation=case.actuation, params_range=spec)
    env.reset(**case.reset_kwargs())
    draw = env.unwrapped.episode_params
    assert rows[0]["params"] == rows[1]["params"] == f"J_m={draw.J_m:.6g} c={draw.c:.6g}"
    plain = gym.make(case.env_id, actuation=case.actuation, params=draw)
    for row, model in zip(rows, (env.unwrapped.params, draw)):        # the nominal model, the draw
        r = run_policy(case, baselines.make("sqtoc", plain, model=model), env_kwargs={"params": draw})
        assert row["status"] == "ok" and row["t_target_ms"] == 1e3 * r["t_target"]
    table = R.draws_markdown(rows, spec)
    assert "J_m × [0.8, 1.2], c × [0.8, 1.2]" in table and "| TwoMassTorsion-v0 | continuous | sqtoc | 1 |" in table
    assert R.parse_range(["J_m=0.8,1.2"]) == {"J_m": (0.8, 1.2)}
    with pytest.raises(ValueError, match="NAME=LOW,HIGH"):
        R.parse_range(["J_m=0.8"])


def test_a_model_trained_on_drawn_plants_fits_the_nominal_cases():
    """agents: params_range is the training distribution; the benchmark's cases evaluate on the
    nominal plant, so it is no plant mismatch (params= still is)."""
    from agents.envs import evaluation_kwargs, plant_mismatches
    interface, plant = evaluation_kwargs({"actuation": "continuous", "params_range": {"J_m": (0.8, 1.2)}})
    assert interface == {"actuation": "continuous"} and plant == {} and plant_mismatches(plant) == []
    _, plant = evaluation_kwargs({"params": {"J_m": 0.01}, "params_range": {"J_m": (0.8, 1.2)}})
    assert plant_mismatches(plant) == ["params={'J_m': 0.01} (the case uses None)"]


def test_vector_reset_mask_draws_only_the_reset_sub_envs():
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=3, params_range={"L_q": (0.5, 1.5)})
    venv.reset(seed=0)
    before = venv.unwrapped.episode_params
    _, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    after = venv.unwrapped.episode_params
    assert (before[0], before[2]) == (after[0], after[2]) and before[1] != after[1]
    assert info["_params"].tolist() == [False, True, False] and info["params"]["L_q"][1] == after[1].L_q


def test_the_start_case_is_drawn_on_the_draw():
    """The parameters are drawn before the start case, which uses them: the IM's random start is
    magnetised to 0.6 Wb on the drawn L_m (i_α = 0.6 Wb / L_m)."""
    env = gym.make("qtoc/IMSpeed-v0", params_range={"L_m": (0.9, 1.0)})
    for seed in range(3):
        info = env.reset(seed=seed)[1]
        assert info["state"]["i_alpha"] == 0.6 / info["params"]["L_m"] != 0.6 / env.unwrapped.params.L_m


@pytest.mark.parametrize("scenario", ["step", "load_step"])
def test_the_named_magnetised_starts_are_on_the_episodes_plant(scenario):
    """IMSpeed's "step" and "load_step" start "after magnetisation to 0.6 Wb": their state was
    fixed on Table 2.2 (i_α = 0.6 Wb / 0.318 H = 1.887 A) whatever the plant, so with
    ``params={"L_m": 0.25}`` or a drawn L_m the rotor flux left 0.6 Wb from the first sample
    (towards L_m i_α = 0.47 Wb) instead of being held. Now they are magnetised on the
    episode's L_m, as the random starts are; on the thesis plant nothing changes."""
    def start(**kwargs):
        env = gym.make("qtoc/IMSpeed-v0", **kwargs)
        info = env.reset(seed=1, options={"scenario": scenario})[1]
        return env, info

    _, thesis = start()
    assert thesis["state"]["i_alpha"] == 0.6 / qtoc_envs.physics.params.IM_TABLE_2_2.L_m
    env, info = start(params={"L_m": 0.25})
    assert info["state"]["i_alpha"] == 0.6 / 0.25 and info["state"]["psi_alpha"] == 0.6
    env, info = start(params_range={"L_m": (0.8, 0.9)})
    assert info["state"]["i_alpha"] == 0.6 / info["params"]["L_m"]
