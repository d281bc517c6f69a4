"""agents.config: every hyperparameter works or is a ValueError naming its key (issue #12).

The reproductions are the tester's: each was an AssertionError or library traceback, a message
without the key, or a value taken without a word. The shipped files and the zoo's configurations
must still pass.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from agents.algos import ALGOS  # noqa: E402
from agents.config import HP_DIR, parse_overrides, read_entry, training_config  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _config(*items: str, algo: str | None = None, action_dim: int = 2):
    return training_config({"n_timesteps": 10, **parse_overrides(list(items))}, action_dim, algo=algo)


def test_the_shipped_files_and_the_zoo_pass():
    files = sorted(HP_DIR.glob("*.yml"))
    assert files
    for f in files:
        algo = "ppo" if f.stem == "ppo_finite" else f.stem
        for key, entry in yaml.safe_load(f.read_text()).items():
            training_config(entry, 2, algo=algo)
            training_config(entry, 2)
    configs = sorted((ROOT / "agents" / "zoo").glob("*/*/seed*/config.json"))
    assert configs
    for c in configs:
        cfg = json.loads(c.read_text())
        training_config(cfg["hyperparams"], 2, algo=cfg["algo"])


@pytest.mark.parametrize("item,message", [
    ("clip_range_vf=.nan", "clip_range_vf: expected a finite number, got nan"),
    ("learning_rate=.inf", "learning_rate: expected a finite number, got inf"),
    ("policy_kwargs={net_arch: [64, .nan]}", "policy_kwargs: net_arch[1]: expected a finite number"),
    ("train_freq=0", "train_freq: expected a positive integer, got 0"),
    ("train_freq=[1, eon]", "train_freq: expected a positive integer or [n, 'step' | 'episode']"),
    ("policy=CnnPolicy", "policy: expected one of ['MlpPolicy', 'MlpLstmPolicy', 'LinearPolicy']"),
    ("policy=5", "policy: expected one of"),
    ("noise_type=5", "noise_type: expected 'normal' or 'ornstein-uhlenbeck', got 5"),
    ("noise_type=normal", "noise_std: noise_type 'normal' needs noise_std"),
    ("noise_std=0.1", "noise_std: given (0.1) without noise_type"),
    ("ent_coef=abc", "ent_coef: expected a number >= 0, 'auto' or 'auto_<initial>'"),
    ("ent_coef=-0.1", "ent_coef: expected a finite number >= 0"),
    ("env_kwargs=5", "env_kwargs: expected a mapping"),
    ("policy_kwargs=dict(net_arch='x')", "policy_kwargs: net_arch: expected a list of layer widths"),
    ("policy_kwargs=dict(net_arch=[0])", "policy_kwargs: net_arch: expected a list of layer widths"),
    ("policy_kwargs=dict(net_arch=dict(pi=[64], foo=[1]))", "net_arch: unknown ['foo']"),
    ("policy_kwargs=dict(activation_fn=5)", "policy_kwargs: activation_fn: expected a torch.nn.modules.module.Module"),
    ("policy_kwargs=dict(log_std_init=1e10)", "policy_kwargs: log_std_init: expected a number in [-20, 20]"),
    ("policy_kwargs=dict(ortho_init=1)", "policy_kwargs: ortho_init: expected True or False"),
    ("learning_rate=lin_abc", "learning_rate: expected a positive number or 'lin_<initial>'"),
    ("learning_rate=lin_0", "learning_rate: expected a positive number or 'lin_<initial>'"),
    ("learning_rate=0", "learning_rate: expected a positive finite number, got 0"),
    ("vec_env_wrapper=os.path", "vec_env_wrapper: 'os.path' is no VecEnvWrapper subclass"),
    ("vec_env_wrapper=os.system", "vec_env_wrapper: 'os.system' is no VecEnvWrapper subclass"),
    ("vec_env_wrapper={agents.shaping.DITimeToGo: {nope: 1}}", "DITimeToGo: got an unexpected keyword argument 'nope'"),
    ("vec_env_wrapper={agents.shaping.DITimeToGo: 5}", "DITimeToGo: expected its kwargs as a dict"),
    ("clip_range=-0.2", "clip_range: expected a positive finite number, got -0.2"),
    ("max_grad_norm=-1", "max_grad_norm: expected a positive finite number, got -1"),
    ("target_kl=-1", "target_kl: expected a positive finite number, got -1"),
    ("vf_coef=-1", "vf_coef: expected a finite number >= 0"),
    ("learning_starts=-1", "learning_starts: expected an integer >= 0, got -1"),
    ("gradient_steps=0", "gradient_steps: expected a positive integer, got 0"),
    ("exploration_fraction=5", "exploration_fraction: expected a number in [0, 1], got 5"),
    ("buffer_size=1", "buffer_size: expected at least 32"),
    ("buffer_size=1e9", "buffer_size: expected a positive integer <= 10000000"),
    ("n_epochs=1e10", "n_epochs: expected a positive integer <= 10000"),
    ("n_timesteps=1e300", "n_timesteps: expected a positive integer <= 1000000000000"),
    ("n_steps=2.5", "n_steps: expected a positive integer, got 2.5"),
    ("use_sde=1", "use_sde: expected true or false"),
    ("normalize=dict(epsilon=0)", "normalize: epsilon: expected a positive finite number, got 0"),
    ("normalize=dict(clip_obs=-1)", "normalize: clip_obs: expected a positive finite number"),
    ("normalize=dict(norm_obs=1)", "normalize: norm_obs: expected true or false"),
    ("normalize=dict(foo=1)", "normalize: unknown ['foo']"),
    ("seed=3", "seed: set by agents.train (--seed)"),
    ("action_noise=x", "action_noise: set by agents.train (noise_type and noise_std)"),
])
def test_a_bad_hyperparameter_is_named(item, message):
    with pytest.raises(ValueError) as err:
        _config(item)
    assert str(err.value).startswith("hyperparameters: ") and message in str(err.value)


@pytest.mark.parametrize("item,algo,message", [
    ("policy=MlpLstmPolicy", "ppo", "policy: ppo takes ['MlpPolicy'] here"),
    ("ent_coef=auto", "ppo", "ent_coef: ppo takes a number >= 0"),
    ("foo=1", "ppo", "ppo takes no ['foo']"),
    ("clip_range=0.2", "sac", "sac takes no ['clip_range']"),
    ("buffer_size=100", "sac", "buffer_size: expected at least sac's batch_size 256"),
    ("batch_size=1", "ppo", "batch_size: ppo normalises advantages over a batch"),
])
def test_the_algorithm_checks_its_own_keys(item, algo, message):
    with pytest.raises(ValueError, match="hyperparameters: ") as err:
        _config(item, algo=algo)
    assert message in str(err.value)


def test_integral_floats_and_scientific_notation_are_numbers():
    """--hp learning_rate=3e-4 and buffer_size=1e6 were refused (YAML 1.1 reads them as strings),
    n_steps=128.0 was "'float' object cannot be interpreted as an integer" from SB3."""
    assert parse_overrides(["learning_rate=3e-4", "buffer_size=1e6", "x=-1.5E+3", "v_dc=1e300", "n=12", "s=abc",
                            "t=1e3x"]) == {"learning_rate": 3e-4, "buffer_size": 1e6, "x": -1500.0, "v_dc": 1e300,
                                           "n": 12, "s": "abc", "t": "1e3x"}
    tc = _config("learning_rate=3e-4", "buffer_size=1e6", "n_steps=128.0", "batch_size=64.0", "ent_coef=1e-3",
                 "n_timesteps=2e3", "train_freq=[4.0, step]", algo="sac")
    assert tc.model_kwargs["learning_rate"] == 3e-4 and tc.n_timesteps == 2000
    for key in ("buffer_size", "n_steps", "batch_size"):
        assert type(tc.model_kwargs[key]) is int
    assert tc.model_kwargs["train_freq"] == (4, "step")
    # in a file YAML 1.1 still makes a string of it: refused with the reason (rl-zoo3 reads the same files)
    with pytest.raises(ValueError, match=r"learning_rate: .*got '1e-3' \(a string: YAML 1.1"):
        training_config({"n_timesteps": 10, "learning_rate": "1e-3"})
    with pytest.raises(ValueError, match=r"ent_coef: .*got '1e-3' \(a string"):
        training_config({"n_timesteps": 10, "ent_coef": "1e-3"})
    with pytest.raises(ValueError, match="key=value"):
        parse_overrides(["=3"])
    with pytest.raises(ValueError, match=r"x: cannot read '\[1' as a YAML value"):
        parse_overrides(["x=[1"])


@pytest.mark.parametrize("text,message", [
    ("default: [1, 2\n", "is not valid YAML: expected ',' or ']'"),
    ("default: [1, 2]\n", "entry 'default': expected a mapping of hyperparameters, got list"),
    ("default: 5\n", "entry 'default': expected a mapping of hyperparameters, got int"),
    ("- 1\n- 2\n", "expected a mapping of env ids to entries, got list"),
])
def test_a_broken_conf_file_is_named(tmp_path, text, message):
    """--conf with broken YAML was a yaml.parser.ParserError, an entry that is a list or an int an
    AttributeError ('update') in agents.train."""
    f = tmp_path / "hp.yml"
    f.write_text(text)
    with pytest.raises(ValueError) as err:
        read_entry("ppo", "qtoc/PMSMTorque-v0", f)
    assert str(f) in str(err.value) and message in str(err.value)


def test_the_good_forms_still_work():
    tc = _config("vec_env_wrapper=[{agents.shaping.DITimeToGo: {gamma: 1.0}}]", "normalize=dict(norm_obs=True)",
                 "gamma=0.9", "target_kl=null", "clip_range_vf=null", "clip_range=lin_0.2", "gradient_steps=-1",
                 "policy_kwargs=dict(net_arch=dict(pi=[32], vf=[32]), activation_fn=nn.ReLU)")
    assert tc.normalize == {"norm_obs": True, "gamma": 0.9} and len(tc.vec_env_wrappers) == 1
    assert repr(tc.model_kwargs["clip_range"]) == "lin_0.2" and tc.model_kwargs["target_kl"] is None
    tc = _config("noise_type=normal", "noise_std=0.1", "ent_coef=auto_0.1", "train_freq=[1, episode]", algo="sac")
    assert tc.model_kwargs["action_noise"] is not None and tc.model_kwargs["ent_coef"] == "auto_0.1"
    for name in ALGOS:
        entry, _ = read_entry(name, "qtoc/NoSuch-v0")
        training_config(entry, 2, algo=name)


@pytest.mark.parametrize("text", ["dict(x=th.os.system('true'))", "dict(x=th.os.__class__)", "__import__('os')",
                                  "dict(**{'a': 1})", "dict(net_arch=[64,"])
def test_a_python_dict_string_calls_nothing(text):
    """policy_kwargs and normalize strings were eval'ed with torch in reach: th.os.system(...) ran."""
    with pytest.raises(ValueError, match="hyperparameters: policy_kwargs: cannot read"):
        training_config({"n_timesteps": 10, "policy_kwargs": text})
    assert training_config({"n_timesteps": 10, "policy_kwargs": "dict(activation_fn=th.nn.Tanh, net_arch=[8], "
                                                                "optimizer_kwargs=dict(eps=1e-5))"}).model_kwargs
