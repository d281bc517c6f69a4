"""agents.export: the exported forward pass equals SB3's deterministic predict to 1e-6.

Models are SB3's own, constructed on the qtoc envs (random initial weights are real
weights: the forward pass does not care how they were found), some with their output
layers scaled up so that the Box clipping and the VecNormalize clip are exercised, and one
trained for a few hundred steps under a real VecNormalize and exported from its files.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import A2C, DQN, PPO, SAC, TD3  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

import qtoc_envs  # noqa: E402,F401
from agents import export as ex  # noqa: E402

ENV = "qtoc/PMSMTorque-v0"
TOL = 1e-6


def _env(actuation: str):
    return gym.make(ENV, actuation=actuation)


def _observations(actuation: str, n: int = 120, seed: int = 0) -> np.ndarray:
    """Observations of random-action rollouts, plus wide random vectors (reach the clips)."""
    env = _env(actuation)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    while len(out) < n // 2:
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset(seed=seed + len(out))
    rng = np.random.default_rng(seed)
    wide = rng.normal(0.0, 3.0, size=(n - len(out), obs.size)).astype(np.float32)
    return np.vstack([np.array(out, dtype=np.float32), wide])


def _vec_normalize(actuation: str, seed: int = 0, clip_obs: float = 2.5) -> VecNormalize:
    """A VecNormalize with non-trivial frozen statistics (mean, var per element)."""
    env = _env(actuation)
    vn = VecNormalize(DummyVecEnv([lambda: _env(actuation)]), norm_obs=True, norm_reward=True, clip_obs=clip_obs,
                      epsilon=1e-6)
    rng = np.random.default_rng(seed)
    n = env.observation_space.shape[0]
    vn.obs_rms.mean = rng.normal(0.0, 0.5, n)
    vn.obs_rms.var = rng.uniform(0.05, 3.0, n)
    vn.training = False
    return vn


def _scale_output(module: torch.nn.Module, gain: float, shift: float = 0.3) -> None:
    """Multiply a Linear layer's weights by ``gain`` and shift its biases."""
    with torch.no_grad():
        module.weight.mul_(gain)
        module.bias.add_(shift)


def _spread_actions(policy, obs: np.ndarray, std: float = 1.5) -> None:
    """Scale an actor-critic's action layer so its pre-clip outputs have about ``std`` over ``obs``
    (SB3 initialises it with gain 0.01: every action would sit far inside the Box)."""
    with torch.no_grad():
        x = torch.as_tensor(obs)
        z = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x, policy.pi_features_extractor)))
    _scale_output(policy.action_net, std / float(z.std()))


def _make(algo: str, actuation: str, **kw):
    env = _env(actuation)
    cls = {"ppo": PPO, "a2c": A2C, "sac": SAC, "td3": TD3, "dqn": DQN}[algo]
    extra = {"buffer_size": 1000} if algo in ("sac", "td3", "dqn") else {}
    return cls("MlpPolicy", env, seed=3, device="cpu", **extra, **kw)


def _assert_equal(model, pol: ex.ExportedPolicy, obs: np.ndarray, vn: VecNormalize | None) -> None:
    for o in obs:
        ref, _ = model.predict(vn.normalize_obs(o) if vn is not None else o, deterministic=True)
        got, state = pol.predict(o, deterministic=True)
        assert state is None
        assert got.shape == ref.shape and got.dtype == ref.dtype
        if pol.n_actions is not None:
            assert int(got) == int(ref)
        else:
            np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)


CASES = [
    ("ppo", "continuous", {}), ("a2c", "continuous", {}), ("sac", "continuous", {}), ("td3", "continuous", {}),
    ("ppo", "finite", {}), ("a2c", "finite", {}), ("dqn", "finite", {}),
    ("ppo", "continuous", {"policy_kwargs": {"net_arch": [32, 16, 8], "activation_fn": torch.nn.ReLU}}),
    ("ppo", "continuous", {"use_sde": True, "policy_kwargs": {"squash_output": True}}),
    ("sac", "continuous", {"use_sde": True}),
    ("td3", "continuous", {"policy_kwargs": {"net_arch": [64, 64], "activation_fn": torch.nn.LeakyReLU}}),
    ("dqn", "finite", {"policy_kwargs": {"activation_fn": torch.nn.ELU}}),
]


@pytest.mark.parametrize("normalize", [False, True], ids=["raw", "vecnormalize"])
@pytest.mark.parametrize("algo,actuation,kw", CASES,
                         ids=[f"{a}-{act}-{i}" for i, (a, act, _) in enumerate(CASES)])
def test_export_equals_sb3_predict(algo, actuation, kw, normalize):
    model = _make(algo, actuation, **kw)
    p = model.policy
    vn = _vec_normalize(actuation) if normalize else None
    obs = _observations(actuation)
    # outputs of order 1: the clip of an unsquashed Box policy (PPO/A2C) is exercised, and the
    # squashed heads reach tanh's saturation; Discrete heads get well-separated argmaxes
    if hasattr(p, "action_net"):
        _spread_actions(p, vn.normalize_obs(obs) if vn is not None else obs)
    elif hasattr(p, "q_net"):
        _scale_output(p.q_net.q_net[-1], 10.0)
    pol = ex.export(model, vn)
    _assert_equal(model, pol, obs, vn)
    if actuation == "continuous" and pol.head == "clip":
        acts = np.array([pol.predict(o)[0] for o in obs])
        assert np.any(np.abs(acts) == 1.0) and np.any(np.abs(acts) < 1.0)     # both sides of the clip seen


def test_vecnormalize_clip_is_reached():
    """The wide observations do reach ±clip_obs, so the clip is compared, not skipped."""
    vn = _vec_normalize("continuous", clip_obs=2.5)
    z = vn.normalize_obs(_observations("continuous"))
    assert np.any(np.abs(z) == np.float32(2.5)) and np.any(np.abs(z) < 2.5)


def test_trained_model_files_round_trip(tmp_path):
    """PPO trained 512 steps under VecNormalize; saved, exported from the files, reloaded: equal."""
    venv = VecNormalize(DummyVecEnv([lambda: _env("continuous")] * 2), clip_obs=5.0)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=2, seed=1, device="cpu")
    model.learn(512)
    model.save(tmp_path / "model.zip")
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    assert np.any(venv.obs_rms.var != 1.0)                                   # statistics were learned
    path = ex.export_file(tmp_path / "model.zip", "ppo", tmp_path / "vecnormalize.pkl")
    assert path == tmp_path / "model_export.npz"
    pol = ex.load(path)
    assert pol.meta["algo"] == "PPO" and pol.meta["normalized"] and pol.clip_obs == 5.0
    reloaded = PPO.load(tmp_path / "model.zip", device="cpu")
    vn = ex.load_vec_normalize(tmp_path / "vecnormalize.pkl")
    _assert_equal(reloaded, pol, _observations("continuous", seed=5), vn)


@pytest.mark.parametrize("algo,actuation", [("sac", "continuous"), ("dqn", "finite")])
def test_save_load_keeps_the_decision(tmp_path, algo, actuation):
    model = _make(algo, actuation)
    vn = _vec_normalize(actuation)
    pol = ex.export(model, vn)
    back = ex.load(pol.save(tmp_path / "p.npz"))
    for o in _observations(actuation, n=40):
        a, b = pol.predict(o)[0], back.predict(o)[0]
        assert a.dtype == b.dtype and np.array_equal(a, b)


def test_tqc_actor_exports():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    model = sb3_contrib.TQC("MlpPolicy", _env("continuous"), buffer_size=1000, seed=0, device="cpu")
    vn = _vec_normalize("continuous")
    _assert_equal(model, ex.export(model, vn), _observations("continuous", n=60), vn)


def test_unsupported_layer_is_named():
    model = _make("ppo", "continuous", policy_kwargs={"activation_fn": torch.nn.SiLU})
    with pytest.raises(TypeError, match="SiLU"):
        ex.export(model)


def test_bad_observation_is_refused():
    pol = ex.export(_make("td3", "continuous"))
    with pytest.raises(ValueError, match="observation: expected a numeric array of shape"):
        pol.predict(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="deterministic"):
        pol.predict(np.zeros(pol.obs_shape, np.float32), deterministic=False)


def test_bad_arrays_are_refused(tmp_path):
    pol = ex.export(_make("dqn", "finite"))
    with pytest.raises(ValueError, match="layer 1"):
        ex.ExportedPolicy(weights=[pol.weights[0], pol.weights[0]], biases=pol.biases[:2],
                          activations=["relu", "relu"], activation_params=[(0, 0), (0, 0)], head="argmax",
                          obs_shape=pol.obs_shape, n_actions=8)
    with pytest.raises(ValueError, match="no exported policy"):
        ex.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(ValueError, match="not an exported policy"):
        ex.load(tmp_path / "other.npz")
