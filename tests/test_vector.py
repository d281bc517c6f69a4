"""The native vector envs (qtoc_envs.vector), the compiled step kernel and the SB3 adapter.

* The compiled kernel (DriveCore.step) against the NumPy reference (DriveCore.step_numpy).
* Vector env at N = 1 and N = 8 against N scalar envs, same seeds and actions, through
  autoresets (short episodes), every id × both actuations, both autoreset modes.
* gym.make_vec uses the vector entry point and passes kwargs; bad arguments fail clearly.
* The SB3 VecEnv adapter: reset/step semantics, terminal_observation, a short PPO run.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import qtoc_envs
from qtoc_envs.core import DriveCore
from qtoc_envs.families import FAMILIES
from qtoc_envs.tasks import TASKS
from qtoc_envs.vector import VECTOR_ENV_CLASSES

from conftest import EQUIVALENCE_STEPS as M
from conftest import assert_same_step, random_actions, run_equivalence, scalar_env

IDS = tuple(TASKS)


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
@pytest.mark.parametrize("env_id", IDS)
def test_vector_matches_scalar_envs(env_id, actuation):
    venv = run_equivalence(env_id, 8, 3 * M, actuation=actuation)
    assert isinstance(venv, VECTOR_ENV_CLASSES[env_id])
    run_equivalence(env_id, 1, 2 * M, actuation=actuation)


@pytest.mark.parametrize("env_id", ["qtoc/PMSMSpeed-v0", "qtoc/IMSpeed-v0", "qtoc/DoubleIntegrator-v0"])
def test_vector_same_step_autoreset(env_id):
    venv = run_equivalence(env_id, 8, 3 * M, mode="same_step", actuation="continuous")
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


@pytest.mark.parametrize("kwargs", [
    dict(actuation="finite", observation="measured", current_noise=0.2, delay=1, friction=0.8),
    dict(actuation="continuous", pwm="switched", reward="time", load_step=(1e-4, 2.0)),
])
def test_vector_options_match_scalar(kwargs):
    run_equivalence("qtoc/PMSMSpeed-v0", 8, 3 * M, **kwargs)


# ----------------------------------------------------------------------------- the kernel
CONFIGS = [dict(actuation="finite"), dict(actuation="continuous"),
           dict(actuation="continuous", pwm="switched", delay=1),
           dict(actuation="finite", observation="measured", current_noise=0.1, delay=1, friction=0.8),
           dict(actuation="continuous", reward="time", substeps=2, load_step=(2e-4, 1.0))]


@pytest.mark.parametrize("env_id", IDS)
def test_kernel_matches_numpy_reference(env_id):
    """DriveCore.step (compiled) = DriveCore.step_numpy to 1e-12, rows and outputs, 200 steps."""
    task = TASKS[env_id]
    for cfg in CONFIGS:
        cfg = dict(cfg)
        if task.is_abstract and ("observation" in cfg or "pwm" in cfg):
            continue
        if not task.has_load or task.is_abstract:
            cfg.pop("friction", None)
            cfg.pop("load_step", None)
        core = DriveCore(task, **cfg)
        n = 6
        fast = core.new_batch(n)
        rng = np.random.default_rng(1)
        core.reset_rows(fast, np.arange(n), [core.scenario_for(rng, None) for _ in range(n)])
        ref = fast.copy()
        g1, g2, ar = np.random.default_rng(5), np.random.default_rng(5), np.random.default_rng(3)
        for _ in range(200):
            if core.actuation == "finite":
                a = ar.integers(0, core.n_actions, size=(n, 1)).astype(float)
            else:
                a = ar.uniform(-1.0, 1.0, size=(n, core.action_dim))
            assert_same_step(core.step(fast, a, g1), core.step_numpy(ref, a, g2), fast, ref, cfg)


def test_kernel_signals_match_signals_module():
    from qtoc_envs.physics.plants import PLANTS
    rng = np.random.default_rng(0)
    for env_id in ("qtoc/PMSMSpeed-v0", "qtoc/IMSpeed-v0", "qtoc/TwoMassTorsion-v0", "qtoc/TripleIntegrator-v0"):
        task = TASKS[env_id]
        core = DriveCore(task)
        n = PLANTS[task.plant].n_state
        family = FAMILIES[task.family]
        names = family.slots(n)
        x = rng.normal(size=(20, n)) * 10
        ref = task.signals(x, core.params)
        s = np.empty(16)
        for row in range(20):
            family.signal_row(x[row], core.kernel, s)
            for j, name in enumerate(names):
                if name != "theta_encoder":
                    assert s[j] == pytest.approx(ref[name][row], rel=1e-14, abs=1e-14), name
        assert set(ref) <= set(names)


def test_every_task_has_its_family_records():
    """Each task's family has a record (``qtoc_envs.families``); a family with a measured mode has an
    encoder, an observer record (``baselines.ekf``) and an EKF state that names θ where its record says."""
    import math

    from baselines.ekf import OBSERVER_MODELS
    for task in TASKS.values():
        family = FAMILIES[task.family]
        assert family.name == task.family
        if task.observe_measured:
            obs_model = OBSERVER_MODELS[task.family]
            assert obs_model.names[obs_model.theta_index] in ("theta", "theta_m")
            assert len(obs_model.tuning.q) == len(obs_model.names)
            core = DriveCore(task, observation="measured")
            motor = core.params if family.motor_field is None else getattr(core.params, family.motor_field)
            assert core.description().encoder_step == pytest.approx(2 * math.pi / (4 * family.encoder_lines) * motor.p)


def test_scalar_step_rejects_bad_actions():
    env = gym.make("qtoc/PMSMSpeed-v0")
    env.reset(seed=0)
    for bad in (8, -1, 2.5, True, "a", [1, 2]):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    env.reset(seed=0)
    for bad in (np.array([1.5, 0.0]), np.array([np.nan, 0.0]), np.zeros(3), 0.5):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)


# ----------------------------------------------------------------------------- construction
def test_make_vec_uses_entry_point_and_kwargs():
    venv = gym.make_vec("qtoc/IMSpeed-v0", num_envs=3, actuation="continuous", v_dc=400.0)
    assert type(venv).__name__ == "IMSpeedVectorEnv"
    assert venv.core.v_dc == 400.0 and venv.core.actuation == "continuous"
    assert venv.max_episode_steps == gym.spec("qtoc/IMSpeed-v0").max_episode_steps
    assert venv.action_space.shape == (3, 2)
    assert venv.observation_space.shape == (3, len(gym.make("qtoc/IMSpeed-v0").unwrapped.observation_names))
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(venv.action_space, gym.spaces.MultiDiscrete)


def test_vector_bad_arguments():
    cls = VECTOR_ENV_CLASSES["qtoc/PMSMSpeed-v0"]
    with pytest.raises(ValueError, match="num_envs"):
        cls(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        cls(num_envs=2, autoreset_mode="later")
    with pytest.raises(ValueError, match="max_episode_steps"):
        cls(num_envs=2, max_episode_steps=0)
    venv = cls(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(2, dtype=int))
    venv.reset(seed=1)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.array([0, 9]))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])


def test_vector_reset_mask_resets_only_those():
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=4)
    venv.reset(seed=3)
    for _ in range(5):
        venv.step(np.full(4, 3))
    before = venv.unwrapped._batch.x.copy()
    mask = np.array([True, False, True, False])
    _, info = venv.reset(options={"reset_mask": mask, "scenario": "step"})
    after = venv.unwrapped._batch.x
    np.testing.assert_array_equal(after[~mask], before[~mask])
    np.testing.assert_array_equal(after[mask], 0.0)
    np.testing.assert_array_equal(info["_state"], mask)


@pytest.mark.parametrize("env_id, actuation", [("qtoc/PMSMSpeed-v0", "continuous"), ("qtoc/PMSMTorque-v0", "finite"),
                                                ("qtoc/DoubleIntegrator-v0", "finite"),
                                                ("qtoc/AbstractTwoMass-v0", "continuous")])
def test_step_arrays_is_step_without_infos(env_id, actuation):
    """step_arrays: the observations, states, ends, trips and applied actions of step (its
    infos' values) until a sub-env's episode ends, and no autoreset after it; refused before a
    reset and while step() left an autoreset pending."""
    kw = {"actuation": actuation, "max_episode_steps": 40}
    a, b = gym.make_vec(env_id, num_envs=5, **kw), gym.make_vec(env_id, num_envs=5, **kw)
    with pytest.raises(RuntimeError, match="reset"):
        b.unwrapped.step_arrays(b.action_space.sample())
    a.reset(seed=11)
    b.reset(seed=11)
    rng = np.random.default_rng(3)
    ended = np.zeros(5, dtype=bool)
    names = a.unwrapped.state_names
    for k in range(40):
        actions = random_actions(a.single_action_space, rng, 5)
        obs, _, term, trunc, info = a.step(actions)
        obs2, x, arrays = b.unwrapped.step_arrays(actions)
        live = ~ended
        np.testing.assert_array_equal(obs2[live], obs[live])
        np.testing.assert_array_equal(x[live], np.stack([info["state"][n] for n in names], axis=1)[live])
        np.testing.assert_array_equal(arrays["terminated"][live], term[live])
        assert list(arrays["tripped"][live]) == list(info["tripped"][live])
        np.testing.assert_array_equal(arrays["numerical_blowup"][live], info["numerical_blowup"][live])
        assert set(arrays) - {"terminated", "tripped", "numerical_blowup"} == {
            key for key in ("switching_state", "action_index", "duty_cycles") if key in info}
        for key in set(arrays) - {"terminated", "tripped", "numerical_blowup"}:
            np.testing.assert_array_equal(arrays[key][live], info[key][live])
        ended |= term | trunc
        if ended.all():
            break
    assert b.unwrapped._batch.steps.max() == k + 1      # no sub-env was reset
    with pytest.raises(RuntimeError, match="autoreset"):
        a.unwrapped.step_arrays(actions)


# ----------------------------------------------------------------------------- SB3 adapter
def test_sb3_adapter_semantics():
    from stable_baselines3.common.env_checker import check_env  # noqa: F401  (SB3 importable)
    from qtoc_envs.sb3 import make_sb3_vec_env
    n = 4
    venv = make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=n, max_episode_steps=M, actuation="continuous",
                            info_keys=("in_band", "tripped"))
    envs = [scalar_env("qtoc/PMSMSpeed-v0", actuation="continuous") for _ in range(n)]
    venv.seed(11)
    obs = venv.reset()
    for i, env in enumerate(envs):
        np.testing.assert_array_equal(obs[i], env.reset(seed=11 + i)[0])
    rng = np.random.default_rng(2)
    ends = 0
    for _ in range(2 * M + 3):
        actions = random_actions(envs[0].action_space, rng, n)
        obs, rew, dones, infos = venv.step(actions)
        assert rew.dtype == np.float32 and dones.dtype == np.bool_ and len(infos) == n
        for i, env in enumerate(envs):
            o, r, term, trunc, info = env.step(actions[i])
            assert rew[i] == pytest.approx(r, rel=1e-6, abs=1e-6)
            assert dones[i] == (term or trunc)
            assert infos[i]["in_band"] == info["in_band"] and infos[i]["tripped"] == info["tripped"]
            if term or trunc:
                ends += 1
                np.testing.assert_allclose(infos[i]["terminal_observation"], o, atol=1e-6)
                assert infos[i]["TimeLimit.truncated"] == (trunc and not term)
                o, _ = env.reset()
            else:
                assert "terminal_observation" not in infos[i]
            np.testing.assert_allclose(obs[i], o, atol=1e-6)
    assert ends >= n
    assert venv.get_attr("sampling_time") == [venv.venv.sampling_time] * n
    # per-sub-env attributes: each index its own (they gave every index the whole tuple)
    assert venv.get_attr("episode_params", indices=[2, 0]) == [venv.venv.episode_params[2], venv.venv.episode_params[0]]
    assert venv.get_attr("scheduled_load_steps", 1) == [venv.venv.scheduled_load_steps[1]]
    # a method runs on the native env, all sub-envs at once: a subset is refused (reset of one reset all)
    with pytest.raises(ValueError, match=r"indices: env_method\('reset'\) runs on the native vector env, all"):
        venv.env_method("reset", indices=[0])
    assert len(venv.env_method("decode_observation", obs)) == n
    assert venv.get_attr("episode_params", indices=-1) == [venv.venv.episode_params[-1]]     # as DummyVecEnv
    for bad in (n, -n - 1, True, 0.5):
        with pytest.raises(ValueError, match=rf"indices: expected sub-env indices in -{n} … {n - 1}, got"):
            venv.get_attr("sampling_time", indices=[bad])
    with pytest.raises(ValueError, match="set_attr: the sub-envs share one configuration"):
        venv.set_attr("sampling_time", 1e-5, indices=[0, 0])
    with pytest.raises(ValueError, match="same_step"):
        from qtoc_envs.sb3 import QtocSB3VecEnv
        QtocSB3VecEnv(gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2))


@pytest.mark.parametrize("eid,kw", [("qtoc/PMSMSpeed-v0", {}), ("qtoc/PMSMSpeed-v0", {"actuation": "continuous"}),
                                    ("qtoc/DoubleIntegrator-v0", {"decision_interval": 3, "episode_end": "target"}),
                                    ("qtoc/IMFlux-v0", {"params_range": {"r_s": (0.9, 1.1)}, "command": "torque"})])
def test_info_names_are_the_keys_the_infos_carry(eid, kw):
    venv = gym.make_vec(eid, num_envs=2, **kw)
    _, info = venv.reset(seed=0)
    seen = {k for k in info if not k.startswith("_")}
    _, _, _, _, info = venv.step(venv.action_space.sample())
    seen |= {k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")}
    assert set(venv.unwrapped.info_names()) == seen and len(set(venv.unwrapped.info_names())) == len(seen)


def test_sb3_adapter_refuses_info_keys_the_env_does_not_carry():
    """An unknown key, or a string (iterated letter by letter), was taken and copied nothing."""
    from qtoc_envs.sb3 import make_sb3_vec_env
    with pytest.raises(ValueError, match=r"^info_keys: \['nope'\] not among this env's info keys \('state', "):
        make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=2, info_keys=("in_band", "nope"))
    with pytest.raises(TypeError, match="^info_keys: expected a tuple or list"):
        make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=2, info_keys="state")
    with pytest.raises(ValueError, match="^info_keys: "):
        make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=2, info_keys=("samples",))   # decision_interval 1: none
    venv = make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=2, info_keys=["switching_state"])
    venv.reset()
    _, _, _, infos = venv.step(np.array([3, 5]))
    assert [i["switching_state"] for i in infos] == [3, 5]


def test_sb3_ppo_trains_on_the_native_vector_env():
    """A few thousand PPO steps on 16 native sub-envs: runs, and the policy's return is finite."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor
    from qtoc_envs.sb3 import make_sb3_vec_env
    torch.set_num_threads(1)
    venv = VecMonitor(make_sb3_vec_env("qtoc/DoubleIntegrator-v0", n_envs=16, max_episode_steps=200,
                                       actuation="continuous"))
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=128, n_epochs=2, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[16, 16]))
    model.learn(total_timesteps=4096)
    assert model.num_timesteps >= 4096
    assert len(model.ep_info_buffer) > 0          # VecMonitor saw episodes end through the adapter
    mean, _ = evaluate_policy(model, venv, n_eval_episodes=4)
    assert np.isfinite(mean)


def test_parallel_kernel_matches_serial(monkeypatch):
    """kernels.PARALLEL_MIN_ROWS opts into the threaded kernel: same numbers as one thread."""
    from qtoc_envs import kernels
    runs = []
    for threshold in (None, 1):
        monkeypatch.setattr(kernels, "PARALLEL_MIN_ROWS", threshold)
        venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=64, max_episode_steps=M, actuation="continuous")
        venv.reset(seed=5)
        rng = np.random.default_rng(0)
        runs.append([venv.step(random_actions(venv.single_action_space, rng, 64))[:4] for _ in range(2 * M)])
    for serial, threaded in zip(*runs):
        for a, b in zip(serial, threaded):
            np.testing.assert_array_equal(a, b)
