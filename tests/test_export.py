"""agents.export: the exported forward pass equals SB3's deterministic predict to 1e-6.

Models are SB3's own, constructed on the qtoc envs (random initial weights are real
weights: the forward pass does not care how they were found), some with their output
layers scaled up so that the Box clipping and the VecNormalize clip are exercised, and one
trained for a few hundred steps under a real VecNormalize and exported from its files.
"""
from __future__ import annotations

import dataclasses
import os
import shutil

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


def _unbounded(pol: ex.ExportedPolicy) -> ex.ExportedPolicy:
    """``pol`` without the observation space's bounds (a version-1 file's policy): the wide
    observations, outside the space, reach the clips through it."""
    return dataclasses.replace(pol, obs_low=None, obs_high=None)


def _assert_equal(model, pol: ex.ExportedPolicy, obs: np.ndarray, vn: VecNormalize | None) -> None:
    """Equal actions; an observation outside the space through :func:`_unbounded` (``pol`` refuses it)."""
    inside = 0
    for o in obs:
        ref, _ = model.predict(vn.normalize_obs(o) if vn is not None else o, deterministic=True)
        if pol.obs_low is None or np.all((pol.obs_low <= o) & (o <= pol.obs_high)):
            got, state = pol.predict(o, deterministic=True)
            inside += 1
        else:
            with pytest.raises(ValueError, match="inside the observation space"):
                pol.predict(o)
            got, state = _unbounded(pol).predict(o, deterministic=True)
        assert state is None
        assert got.shape == ref.shape and got.dtype == ref.dtype
        if pol.n_actions is not None:
            assert int(got) == int(ref)
        else:
            np.testing.assert_allclose(got, ref, rtol=0, atol=TOL)
    assert inside > 0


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
        acts = np.array([_unbounded(pol).predict(o)[0] for o in obs])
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
    np.testing.assert_array_equal(back.obs_low, pol.obs_low)
    np.testing.assert_array_equal(back.obs_high, pol.obs_high)
    for o in _observations(actuation, n=40):
        a, b = _unbounded(pol).predict(o)[0], _unbounded(back).predict(o)[0]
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


# ----------------------------------------------------------------------------- bad input (issue #12)
@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A PPO model trained 256 steps under VecNormalize, saved as agents.train does (model.zip,
    vecnormalize.pkl), a good export of it, and an A2C / SAC model saved beside."""
    d = tmp_path_factory.mktemp("saved")
    venv = VecNormalize(DummyVecEnv([lambda: _env("continuous")] * 2))
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=1, device="cpu")
    model.learn(256)
    model.save(d / "model.zip")
    venv.save(str(d / "vecnormalize.pkl"))
    (d / "other").mkdir()
    _make("a2c", "continuous").save(d / "other" / "a2c.zip")
    _make("sac", "continuous").save(d / "other" / "sac.zip")
    good = ex.export_file(d / "model.zip", "ppo", d / "vecnormalize.pkl", d / "good.npz")
    return d, good


@pytest.mark.parametrize("argv,message", [
    (["{d}/nonexist.zip", "--algo", "PPO"], "model: no file"),
    (["{d}", "--algo", "PPO"], "is a folder; expected a saved model .zip"),
    (["{d}/model.zip", "--algo", "foo"], "algo: unknown 'foo'"),
    (["{d}/model.zip", "--algo", "SAC", "--no-vecnormalize"], "was saved by ppo, not sac"),
    (["{d}/model.zip", "--algo", "A2C", "--no-vecnormalize"], "was saved by ppo, not a2c"),
    (["{d}/model.zip", "--algo", "RecurrentPPO", "--no-vecnormalize"], "was saved by ppo, not ppo_lstm"),
    (["{d}/other/a2c.zip", "--algo", "ppo"], "was saved by a2c, not ppo"),
    (["{d}/other/sac.zip", "--algo", "tqc"], "was saved by sac, not tqc"),
    (["{d}/vecnormalize.pkl", "--algo", "ppo"], "cannot read"),
    (["{d}/model.zip", "--algo", "ppo"], "vecnormalize: {d}/model.zip has normalisation statistics beside it"),
    (["{d}/model.zip", "--algo", "ppo", "--vecnormalize", "{d}/nope.pkl"], "vecnormalize: no file"),
    (["{d}/model.zip", "--algo", "ppo", "--vecnormalize", "{d}/good.npz"], "cannot read {d}/good.npz as a pickled"),
    (["{d}/model.zip", "--algo", "ppo", "--vecnormalize", "{d}/vecnormalize.pkl", "--out", "/nonexistent/x.npz"],
     "out: no folder '/nonexistent'"),
    (["{d}/model.zip", "--algo", "ppo", "--vecnormalize", "{d}/vecnormalize.pkl", "--out", "{d}/folder.npz"],
     "out: '{d}/folder.npz' is a folder"),
    (["{d}/model.zip", "--algo", "ppo", "--vecnormalize", "{d}/vecnormalize.pkl", "--out", "{d}/x.txt"],
     "out: expected a file name ending in .npz"),
])
def test_export_command_line_errors_are_usage_errors(saved, capsys, argv, message):
    """Each was a traceback (FileNotFoundError for nonexist.zip.zip, IsADirectoryError, UnpicklingError,
    AttributeError for SAC on a PPO zip, the module's ValueError for --algo foo) or, for A2C on a PPO
    zip and a normalised model without its statistics, a file written without a word."""
    d, _ = saved
    (d / "folder.npz").mkdir(exist_ok=True)
    before = sorted(p.name for p in d.rglob("*"))
    assert ex.main([a.replace("{d}", str(d)) for a in argv]) == 2
    assert message.replace("{d}", str(d)) in capsys.readouterr().err
    assert sorted(p.name for p in d.rglob("*")) == before          # nothing written, no temporary left


def test_export_command_line_writes_with_or_without_statistics(saved, tmp_path):
    d, good = saved
    assert ex.main([str(d / "model.zip"), "--algo", "PPO", "--vecnormalize", str(d / "vecnormalize.pkl"),
                    "--out", str(tmp_path / "n.npz")]) == 0
    assert ex.main([str(d / "model.zip"), "--algo", "ppo", "--no-vecnormalize", "--out", str(tmp_path / "r.npz")]) == 0
    assert ex.load(tmp_path / "n.npz").meta["normalized"] and not ex.load(tmp_path / "r.npz").meta["normalized"]
    assert ex.model_algos(d / "model.zip") == ["ppo"]
    assert ex.model_algos(d / "other" / "a2c.zip") == ["a2c"]
    with pytest.raises(SystemExit):                                  # both: argparse's usage error
        ex.main([str(d / "model.zip"), "--algo", "ppo", "--no-vecnormalize", "--vecnormalize", "x.pkl"])


def test_export_command_line_ctrl_c_while_writing_is_exit_130_and_leaves_nothing(saved, tmp_path, capsys,
                                                                                monkeypatch):
    """Ctrl-C in the write was a KeyboardInterrupt traceback."""
    import os

    d, _ = saved

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    assert ex.main([str(d / "model.zip"), "--algo", "ppo", "--no-vecnormalize", "--out", str(tmp_path / "n.npz")]) == 130
    assert capsys.readouterr().err == "\ninterrupted\n" and list(tmp_path.iterdir()) == []


def _rewrite(good, target, header=None, **arrays):
    """``good`` with header fields replaced (None: removed) and arrays replaced (None: removed)."""
    import json

    a = dict(np.load(good))
    h = json.loads(str(a["header"]))
    for k, v in (header if isinstance(header, dict) else {}).items():
        h.pop(k) if v is None else h.__setitem__(k, v)
    for k, v in arrays.items():
        a.pop(k) if v is None else a.__setitem__(k, v)
    a["header"] = np.array(json.dumps(h) if not isinstance(header, str) else header)
    np.savez(target, **a)
    return target


@pytest.mark.parametrize("change,message", [
    ("cut", "cannot read it as an exported policy (.npz): BadZipFile"),
    ("empty", "cannot read it as an exported policy (.npz): EOFError"),
    ("npy", "not an .npz archive"),
    ({"header": {"layers": None}}, "header: missing ['layers']"),
    ({"header": {"layers": 99}}, "layers = 99, the arrays do not fit it: missing"),
    ({"header": {"layers": "2"}}, "layers: expected a positive integer"),
    ({"header": {"format": True}}, "format True, this code reads 1 or 2"),
    ({"header": {"format": 3}}, "format 3, this code reads 1 or 2"),
    ({"header": {"epsilon": "abc"}}, "epsilon: expected a real number"),
    ({"header": {"obs_shape": 3}}, "obs_shape: expected a 1-D shape"),
    ({"header": {"extra": 1}}, "header: unknown fields ['extra']"),
    ({"header": "[1]"}, "header: expected a JSON object"),
    ({"header": "{nope"}, "header: not JSON"),
    ({"header": {"epsilon": 0}, "obs_var": np.zeros(6)}, "var + epsilon > 0"),
    ({"obs_mean": np.full(6, np.nan)}, "statistics must be finite"),
    ({"obs_var": None}, "give both"),
    ({"w0": np.full((64, 6), np.inf)}, "layer 0: weights or biases are not finite"),
    ({"low": np.ones(2), "high": np.zeros(2)}, "expected low <= high"),
    ({"high": np.array([1.0, np.inf])}, "infinite bounds"),
    ({"stray": np.zeros(1)}, "unexpected ['stray']"),
    ({"obs_low": None}, "missing ['obs_low']"),
    ({"header": {"format": 1}}, "unexpected ['obs_high', 'obs_low']"),
    ({"obs_low": np.zeros(5)}, "obs_low: expected shape (6,) (obs_shape), got (5,)"),
    ({"obs_high": np.ones((6, 1))}, "obs_high: expected shape (6,)"),
    ({"obs_high": np.ones(6, np.float32)}, "obs_high: expected a float64 array (the observation space's bounds), "
                                           "got float32"),
    ({"obs_low": np.array(["a"] * 6)}, "obs_low: expected a float64 array"),
    ({"obs_low": np.array([-1.0, np.nan, -1, -1, -1, -1])}, "obs_low: expected numbers or ±inf, got NaN at [1]"),
    ({"obs_low": np.full(6, -1.0), "obs_high": np.array([1.0, 1, 1, -2, 1, 1])},
     "obs_low, obs_high: expected obs_low <= obs_high element by element, got [3] -1.0 > -2.0"),
])
def test_a_bad_export_file_is_a_value_error_naming_it(saved, tmp_path, change, message):
    """These were BadZipFile, EOFError, KeyError, AttributeError, a bare JSONDecodeError or float error,
    or loaded and then divided by zero or answered NaN in predict."""
    _, good = saved
    f = tmp_path / "bad.npz"
    if change == "cut":
        f.write_bytes(good.read_bytes()[:700])
    elif change == "empty":
        f.write_bytes(b"")
    elif change == "npy":
        np.save(tmp_path / "a.npy", np.zeros(3))
        (tmp_path / "a.npy").rename(f)
    else:
        change = dict(change)
        _rewrite(good, f, change.pop("header", None), **change)
    with pytest.raises(ValueError) as err:
        ex.load(f)
    assert str(f) in str(err.value) and message in str(err.value)


def test_the_export_never_answers_nan(saved):
    """An unnormalised export answered NaN for np.full(6, 1e39) (float32 overflow) and 1e300."""
    _, good = saved
    pol = ex.load(good)
    raw = ex.ExportedPolicy(weights=pol.weights, biases=pol.biases, activations=pol.activations,
                            activation_params=pol.activation_params, head=pol.head, obs_shape=pol.obs_shape,
                            low=pol.low, high=pol.high)
    for v in (1e39, 1e300, -1e300):
        with pytest.raises(ValueError, match="observation: .*beyond float32's range"):
            raw.predict(np.full(6, v))
    assert np.all(np.isfinite(raw.predict(np.full(6, 1e30))[0]))
    unbounded = dataclasses.replace(pol, obs_low=None, obs_high=None)          # a version-1 file's policy
    assert np.all(np.isfinite(unbounded.predict(np.full(6, 1e300))[0]))      # normalised: clipped to ±clip_obs
    with pytest.raises(ValueError, match="inside the observation space"):
        pol.predict(np.full(6, 1e300))
    huge = ex.ExportedPolicy(weights=[np.asarray(w, np.float64) * 1e150 for w in pol.weights], biases=pol.biases,
                             activations=["identity"] * len(pol.weights), activation_params=pol.activation_params,
                             head=pol.head, obs_shape=pol.obs_shape, low=pol.low, high=pol.high)
    with pytest.raises(ValueError, match="observation: the network's output overflows"):
        huge.predict(np.full(6, 1e30))
    dqn = ex.export(_make("dqn", "finite"))             # argmax of NaN was action 0 without a word
    over = ex.ExportedPolicy(**{**{k: getattr(dqn, k) for k in ("biases", "activation_params", "head", "obs_shape",
                                                                  "n_actions")},
                                "weights": [np.asarray(w, np.float64) * 1e200 for w in dqn.weights],
                                "activations": ["identity"] * len(dqn.weights)})
    with pytest.raises(ValueError, match="overflows"):
        over.predict(np.full(6, 1e30))


@pytest.mark.parametrize("kw,error,message", [
    ({"obs_shape": 3}, TypeError, "obs_shape: expected a 1-D shape"),
    ({"obs_shape": (0,)}, ValueError, "obs_shape: expected a 1-D observation"),
    ({"weights": 5}, TypeError, "weights: expected a list"),
    ({"epsilon": "abc"}, TypeError, "epsilon: expected a real number"),
    ({"clip_obs": 0.0}, ValueError, "clip_obs: expected a positive number"),
    ({"low": np.array(["a", "b"])}, TypeError, "low: expected an array of real numbers"),
    ({"meta": 5}, TypeError, "meta: expected a dict"),
    ({"activation_params": [(0.0, np.nan)] * 3}, ValueError, "activation_params: expected one finite pair"),
])
def test_exported_policy_arguments_are_named(saved, kw, error, message):
    pol = ex.load(saved[1])
    base = {k: getattr(pol, k) for k in ("weights", "biases", "activations", "activation_params", "head",
                                         "obs_shape", "low", "high")}
    with pytest.raises(error, match=message):
        ex.ExportedPolicy(**{**base, **kw})


def test_save_to_a_bad_path_leaves_no_temporary(saved, tmp_path, monkeypatch):
    """ExportedPolicy.save(<folder>) was an IsADirectoryError that left a .npz.tmp beside it."""
    pol = ex.load(saved[1])
    (tmp_path / "f.npz").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        pol.save(tmp_path / "f.npz")
    with pytest.raises(ValueError, match="no folder"):
        pol.save(tmp_path / "no" / "p.npz")

    def fail(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(ValueError, match="path: cannot write .*No space left"):
        pol.save(tmp_path / "p.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.npz"]


def test_the_command_lines_write_failure_names_out(saved, tmp_path, monkeypatch, capsys):
    """``python -m agents.export ... --out X`` that could not be written said ``path: cannot write``
    (``save``'s own word), not the option the user gave."""
    d = saved[0]

    def fail(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    assert ex.main([str(d / "model.zip"), "--algo", "ppo", "--no-vecnormalize", "--out", str(tmp_path / "x.npz")]) == 2
    assert f"out: cannot write '{tmp_path / 'x.npz'}': No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- the observation space's bounds
def _names(n):
    return [f"observation[{j}]" for j in range(n)]


@pytest.mark.parametrize("normalize", [False, True], ids=["raw", "vecnormalize"])
def test_an_export_refuses_an_element_outside_the_observation_space(normalize, tmp_path):
    """With and without VecNormalize (whose clip hid 1e39 as ±clip_obs), saved and loaded: the
    bounds themselves are accepted, an element past one, NaN or ±inf is refused naming its
    index, value and bound in the words of baselines.registry.check_observation_within."""
    from baselines.registry import check_observation_within

    model = _make("ppo", "continuous")
    space = model.observation_space
    pol = ex.export(model, _vec_normalize("continuous") if normalize else None)
    back = ex.load(pol.save(tmp_path / "p.npz"))
    assert pol.format_version == back.format_version == ex.FORMAT_VERSION == 2
    for p in (pol, back):
        assert p.obs_low.dtype == p.obs_high.dtype == np.float64
        np.testing.assert_array_equal(p.obs_low, space.low.astype(np.float64))
        np.testing.assert_array_equal(p.obs_high, space.high.astype(np.float64))
        for edge in (space.low, space.high, space.low.astype(np.float64), np.zeros(6)):
            assert np.all(np.isfinite(p.predict(edge)[0]))
        for v in (np.nextafter(np.float32(space.high[3]), np.float32(np.inf)), 1e39, -1e39, np.nan, np.inf, -np.inf):
            obs = np.zeros(6, np.float32 if abs(v) < 1e38 or not np.isfinite(v) else np.float64)
            obs[3] = v
            with pytest.raises(ValueError) as err:
                p.predict(obs)
            with pytest.raises(ValueError) as same:
                check_observation_within(obs, space.high.astype(np.float64), _names(6))
            assert str(err.value) == str(same.value)
            assert str(err.value).startswith("observation: expected finite elements inside the observation space; "
                                             f"observation[3] = {float(obs[3])!r} (|·| ≤ {space.high[3]:g})")


def test_asymmetric_and_infinite_bounds_are_checked_as_the_space_has_them(tmp_path):
    pol = ex.export(_make("td3", "continuous"), _vec_normalize("continuous"))
    low, high = np.array([-np.inf, 0.0, -1, -1, -1, -1]), np.array([np.inf, 0.5, 1, 1, 1, 1])
    box = ex.load(dataclasses.replace(pol, obs_low=low, obs_high=high).save(tmp_path / "b.npz"))
    np.testing.assert_array_equal(box.obs_low, low)
    assert np.all(np.isfinite(box.predict(np.array([1e300, 0.5, 0, 0, 0, 0]))[0]))
    with pytest.raises(ValueError, match=r"observation\[1\] = -0\.25 \(0 ≤ · ≤ 0\.5\)$"):
        box.predict(np.array([0, -0.25, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match=r"; observation\[0\] = inf \(\|·\| ≤ inf\)$"):
        box.predict(np.array([np.inf, 0, 0, 0, 0, 0]))
    raw = dataclasses.replace(box, obs_mean=None, obs_var=None)              # within the Box, beyond float32
    with pytest.raises(ValueError, match=r"\[0\] = 1e\+300 beyond float32's range"):
        raw.predict(np.array([1e300, 0, 0, 0, 0, 0]))


@pytest.mark.parametrize("kw,error,message", [
    ({"obs_high": None}, ValueError, "obs_low, obs_high: give both .* got obs_low alone"),
    ({"obs_low": np.zeros(6), "obs_high": np.ones(5)}, ValueError, r"obs_high: expected shape \(6,\)"),
    ({"obs_low": np.array(["a"] * 6), "obs_high": np.ones(6)}, TypeError, "obs_low: expected an array of real"),
    ({"obs_low": np.zeros(6), "obs_high": np.full(6, np.nan)}, ValueError, "obs_high: expected numbers or ±inf"),
    ({"obs_low": np.ones(6), "obs_high": np.zeros(6)}, ValueError, "expected obs_low <= obs_high"),
])
def test_bad_observation_bounds_are_named(saved, kw, error, message):
    pol = ex.load(saved[1])
    with pytest.raises(error, match=message):
        dataclasses.replace(pol, **kw)


def test_a_version_1_file_loads_and_decides_as_before(tmp_path):
    """A version-1 export (a zoo file without its bounds, as version 1 holds it) decides as the
    network does: only NaN, ±inf and (without statistics) float32's range are refused, a finite
    element far outside the space is clipped by the normalisation; saved again it stays version 1.
    exported_run reuses it while it fits the model, and a re-made export is version 2, deciding
    the same."""
    import json

    from agents import zoo
    from agents.run_folder import load_run

    src = zoo.ZOO / "DoubleIntegrator" / "ppo" / "seed0"
    folder = tmp_path / "seed0"
    shutil.copytree(src, folder)
    shipped = folder / "best_model_export.npz"
    assert ex.load(shipped).format_version == 2                         # the zoo's files have their bounds
    dataclasses.replace(ex.load(shipped), obs_low=None, obs_high=None).save(shipped)
    assert json.loads(str(np.load(shipped)["header"]))["format"] == 1
    v1 = ex.load(shipped)
    assert v1.format_version == 1 and v1.obs_low is None and v1.obs_mean is not None
    n = v1.obs_shape[0]
    big = np.zeros(n)
    big[2] = 1e39
    assert np.all(np.isfinite(v1.predict(big)[0]))                       # clipped, as before
    for bad in (np.nan, np.inf, -np.inf):                                # inf is not clipped
        with pytest.raises(ValueError, match=rf"^observation: expected finite elements, got \[2\] = {bad!r}"):
            v1.predict(np.where(np.arange(n) == 2, bad, 0.0))
    again = ex.load(v1.save(tmp_path / "v1.npz"))
    assert json.loads(str(np.load(tmp_path / "v1.npz")["header"]))["format"] == 1 and "obs_low" not in np.load(
        tmp_path / "v1.npz").files
    run = load_run(folder)
    cached = ex.exported_run(run, save=False).model.policy
    assert cached.format_version == 1
    shipped.unlink()
    remade = ex.exported_run(load_run(folder)).model.policy
    assert remade.format_version == 2 and ex.load(shipped).format_version == 2
    np.testing.assert_array_equal(remade.obs_high, run.observation_space.high.astype(np.float64))
    with pytest.raises(ValueError, match=r"observation\[2\] = 1e\+39"):
        remade.predict(big)
    env = gym.make(run.env_id, **run.env_kwargs)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        a = v1.predict(obs)[0]
        for p in (again, cached, remade):
            np.testing.assert_array_equal(p.predict(obs)[0], a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            obs, _ = env.reset()


def test_every_zoo_export_holds_its_observation_bounds():
    """The shipped exports are format 2, their bounds the observation space of the env their
    run was trained on (so a zoo export used alone refuses what is outside it)."""
    import json

    from agents import zoo

    files = sorted(zoo.ZOO.glob("*/*/seed*/best_model_export.npz"))
    assert len(files) == 54
    for f in files:
        pol = ex.load(f)
        config = json.loads((f.parent / "config.json").read_text())
        space = gym.make(config["env_id"], **config["env_kwargs"]).observation_space
        assert pol.format_version == 2, f
        np.testing.assert_array_equal(pol.obs_low, space.low.astype(np.float64).reshape(pol.obs_shape), err_msg=str(f))
        np.testing.assert_array_equal(pol.obs_high, space.high.astype(np.float64).reshape(pol.obs_shape), err_msg=str(f))
