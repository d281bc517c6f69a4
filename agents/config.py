"""Hyperparameters in rl-zoo3's YAML format: ``agents/hyperparams/<algo>.yml``, keyed by env id.

Each entry is what ``python -m rl_zoo3.train --gym-packages qtoc_envs --env ID -conf
agents/hyperparams/<algo>.yml`` reads, and :func:`training_config` turns it into the same
configuration for ``agents.train``: ``n_timesteps``, ``n_envs`` (default 1), ``policy``,
``normalize`` (``true``, or a dict / its Python string such as ``"dict(norm_obs=True,
norm_reward=False)"``; the algorithm's ``gamma`` is passed on, as rl-zoo3 does), ``env_kwargs``,
``policy_kwargs`` (a dict or its Python string, e.g. ``"dict(net_arch=[64, 64])"``),
``learning_rate``/``clip_range``/``clip_range_vf`` as a number or ``"lin_<initial>"`` (a linear
decay to 0), ``train_freq`` as a list, ``noise_type`` (``normal`` or ``ornstein-uhlenbeck``) with
``noise_std``, ``vec_env_wrapper`` (rl-zoo3's form: a ``module.Class`` name, a one-key dict
``{module.Class: kwargs}``, or a list of them; applied in order under ``VecNormalize``, e.g.
``agents.shaping.DITimeToGo``; only ``VecEnvWrapper`` subclasses); every other key goes to the
algorithm's constructor. The key ``default`` is used for ids without an entry (rl-zoo3 does the
same). rl-zoo3 keys that ``agents.train`` does not implement (gym wrappers, frame stacking,
callbacks) are refused by name.

Every value is checked before a model is built, a ``ValueError`` naming the key otherwise: the
counts, factors and coefficients by the tables below (:data:`POSITIVE_INTS`, :data:`UNIT_INTERVAL`,
...; integers may be written as integral floats, 128.0 or 1e6, and are converted), NaN and ±inf
anywhere, the policy (an MLP one), ``normalize``'s and ``policy_kwargs``' contents, the noise and
wrapper settings; with ``algo`` also the policy name and keys against that algorithm. In the files
YAML 1.1 reads ``1e-3`` as a string (rl-zoo3 reads the same files; write ``1.0e-3``); values given
on the command line (:func:`parse_overrides`) read it as a number.
"""
from __future__ import annotations

import copy
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

HP_DIR = Path(__file__).with_name("hyperparams")
UNSUPPORTED = ("env_wrapper", "frame_stack", "callback", "replay_buffer_class")
#: Constructor arguments agents.train sets itself (a hyperparameter of that name is refused, with the option).
RESERVED = {"env": "the env id", "seed": "--seed", "verbose": "--verbose", "device": "the CPU",
            "tensorboard_log": "--tensorboard", "_init_setup_model": "SB3", "action_noise": "noise_type and noise_std"}
SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
#: Most of any count (timesteps, envs, steps, epochs, ...): the bound of agents.train's own counts.
MAX_COUNT = 10 ** 12
#: Most replay-buffer transitions: ten times SB3's default 1e6; the buffer is allocated up front
#: (observations twice, actions, rewards: 1e7 transitions of a 6-element observation take 0.6 GB).
MAX_BUFFER_SIZE = 10 ** 7
#: Most passes over one rollout (``n_epochs``; the zoo uses 10–20): each is a full pass of
#: gradient steps, so 1e10 ran for ever with no word.
MAX_EPOCHS = 10 ** 4
#: Most units of one hidden layer (``policy_kwargs`` ``net_arch``): a square layer of 8192 is 0.25 GB.
MAX_UNITS = 8192
#: ``policy_kwargs`` ``log_std_init`` in [-20, 20]: σ = e^±20 (2e-9 … 5e8) already drowns or freezes
#: the Gaussian in float32; e^1e10 was inf and torch's "Expected parameter loc" after the first rollout.
LOG_STD_RANGE = (-20.0, 20.0)
#: The smallest default batch of the replay algorithms (DQN, QR-DQN): without a batch_size and an
#: algorithm, a replay buffer holds at least this many transitions.
MIN_REPLAY_BATCH = 32
#: Hyperparameters that must be positive integers (SB3 asserts on some, misbehaves on others); an
#: integral float (1e6 from YAML 1.2, 128.0) is converted to int.
POSITIVE_INTS = ("n_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "buffer_size",
                 "target_update_interval", "policy_delay", "n_critic_updates", "cg_max_steps",
                 "line_search_max_iter", "sub_sampling_factor", "n_delta", "n_top", "n_eval_episodes",
                 "stats_window_size")
#: Integer hyperparameters with their least value (-1: SB3's "as many as steps" / "once per rollout").
INTS_FROM = {"learning_starts": 0, "sde_sample_freq": -1}
#: Hyperparameters that must lie in (0, 1] (discount and GAE factors, the soft-update rate).
UNIT_INTERVAL = ("gamma", "gae_lambda", "tau")
#: Hyperparameters that must lie in [0, 1] (exploration shares and rates).
CLOSED_UNIT_INTERVAL = ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps")
#: Hyperparameters that must be positive and finite (None allowed where SB3 reads it as "off").
POSITIVE_REALS = ("max_grad_norm", "cg_damping", "delta_std", "rms_prop_eps", "target_kl")
OPTIONAL = ("target_kl", "clip_range_vf")
#: Hyperparameters that must be finite and >= 0.
NON_NEGATIVE_REALS = ("vf_coef", "target_policy_noise", "target_noise_clip")
#: Hyperparameters in the open interval (0, 1).
OPEN_UNIT_INTERVAL = ("line_search_shrinking_factor",)
BOOLS = ("use_sde", "normalize_advantage", "use_rms_prop", "optimize_memory_usage", "use_sde_at_warmup",
         "zero_policy")
#: VecNormalize's arguments (``normalize``) and their checks.
NORMALIZE_BOOLS = ("training", "norm_obs", "norm_reward")
NORMALIZE_POSITIVE = ("clip_obs", "clip_reward", "epsilon")
#: ``policy_kwargs`` checked here (others go to the policy, whose constructor names an unknown one).
POLICY_BOOLS = ("ortho_init", "squash_output", "full_std", "use_expln", "share_features_extractor",
                "normalize_images", "enable_critic_lstm", "shared_lstm")
POLICY_INTS = ("n_critics", "n_quantiles", "lstm_hidden_size", "n_lstm_layers")
#: The policies of a 1-D Box observation (every qtoc env's); CNN and dict policies do not fit.
POLICIES = ("MlpPolicy", "MlpLstmPolicy", "LinearPolicy")


class LinearSchedule:
    """``initial · progress_remaining`` (rl-zoo3's ``lin_<initial>``)."""

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}"


@dataclass
class TrainingConfig:
    """One env × algorithm configuration, ready for the model constructor."""

    n_timesteps: int
    n_envs: int
    policy: str
    normalize: dict[str, Any] | None          # VecNormalize kwargs, or None
    env_kwargs: dict[str, Any]
    model_kwargs: dict[str, Any]
    raw: dict[str, Any] = field(default_factory=dict)   # the YAML entry as written, with overrides
    #: VecEnv wrappers (class, kwargs), applied in order under VecNormalize
    vec_env_wrappers: list[tuple[Callable, dict[str, Any]]] = field(default_factory=list)


def vec_env_wrappers(value: Any) -> list[tuple[Callable, dict[str, Any]]]:
    """rl-zoo3's ``vec_env_wrapper`` value → [(class, kwargs)] (see the module docstring).

    Each name must be a ``VecEnvWrapper`` subclass (``stable_baselines3.common.vec_env``) whose
    constructor takes the kwargs; nothing named is called here.

    Raises:
        ValueError: another form, no such class, a class or function that is no VecEnvWrapper
            (``os.path``, ``os.system``), or kwargs it does not take; the message names the key.
    """
    import importlib
    import inspect

    from stable_baselines3.common.vec_env import VecEnvWrapper

    where = "hyperparameters: vec_env_wrapper"
    out = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
        elif isinstance(item, str):
            name, kwargs = item, {}
        else:
            raise ValueError(f"{where}: expected 'module.Class' or {{'module.Class': kwargs}}, got {item!r}")
        if not isinstance(name, str):
            raise ValueError(f"{where}: expected a 'module.Class' name, got {name!r}")
        if kwargs is not None and not isinstance(kwargs, dict):
            raise ValueError(f"{where}: {name}: expected its kwargs as a dict, got {kwargs!r}")
        module, _, cls = name.rpartition(".")
        try:
            wrapper = getattr(importlib.import_module(module), cls) if module else None
        except (ImportError, AttributeError, ValueError):
            wrapper = None
        if wrapper is None:
            raise ValueError(f"{where}: no class {name!r}")
        if not (isinstance(wrapper, type) and issubclass(wrapper, VecEnvWrapper)):
            raise ValueError(f"{where}: {name!r} is no VecEnvWrapper subclass (stable_baselines3.common.vec_env), "
                             f"got {type(wrapper).__name__} {wrapper!r}")
        kwargs = dict(kwargs or {})
        try:
            inspect.signature(wrapper).bind(None, **kwargs)
        except TypeError as exc:
            raise ValueError(f"{where}: {name}: {exc}") from None
        _finite(kwargs, f"vec_env_wrapper: {name}")
        out.append((wrapper, kwargs))
    return out


def _literal(node: Any, where: str) -> Any:
    """The value of one node of a ``dict(...)`` string: ``dict`` calls with keywords, dicts, lists,
    tuples, numbers, strings, True/False/None and torch classes by name (``nn.ReLU``, ``th.nn.Tanh``,
    ``th.optim.Adam``); nothing is called but ``dict``."""
    import ast

    import torch

    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) \
            and isinstance(node.operand, ast.Constant) and isinstance(node.operand.value, (int, float)):
        return -node.operand.value if isinstance(node.op, ast.USub) else node.operand.value
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_literal(e, where) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict) and None not in node.keys:
        return {_literal(k, where): _literal(v, where) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict" and not node.args \
            and all(k.arg is not None for k in node.keywords):
        return {k.arg: _literal(k.value, where) for k in node.keywords}
    text = ast.unparse(node)
    if isinstance(node, ast.Attribute):
        parts = []
        while isinstance(node, ast.Attribute):
            parts.insert(0, node.attr)
            node = node.value
        if isinstance(node, ast.Name) and node.id in ("nn", "th", "torch"):
            obj = torch.nn if node.id == "nn" else torch
            for part in parts:
                obj = None if part.startswith("_") else getattr(obj, part, None)
            if isinstance(obj, type) and obj.__module__.split(".")[0] == "torch":
                return obj
    raise ValueError(f"{text}: only dict(...), lists, numbers, strings and torch classes (nn.ReLU) "
                     "are read")


def _python_dict(value: Any, where: str) -> dict[str, Any]:
    """A dict, or its Python string (rl-zoo3's ``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``),
    read by :func:`_literal` (rl-zoo3 evals it: here nothing but ``dict`` is called)."""
    import ast

    if isinstance(value, dict):
        return dict(value)
    if isinstance(value, str):
        try:
            out = _literal(ast.parse(value.strip(), mode="eval").body, where)
        except (SyntaxError, ValueError) as exc:
            raise ValueError(f"{where}: cannot read {value!r} as a dict ({type(exc).__name__}: {exc})") from None
        if isinstance(out, dict):
            return out
    raise ValueError(f"{where}: expected a dict or a string like \"dict(key=value)\", got {value!r}")


def read_entry(algo: str, env_id: str, path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The YAML entry for ``env_id`` (or ``default``) and the key used.

    Raises:
        ValueError: the file cannot be read, is not YAML (a mapping that names a key twice
            included), is not a mapping of entries, has neither key (the message lists its keys)
            or its entry is not a mapping; each names the file.
    """
    import yaml

    path = Path(path) if path is not None else HP_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"hyperparameters: no file {path} (files: {sorted(p.name for p in HP_DIR.glob('*.yml'))})")
    try:
        data = yaml.load(path.read_text(), Loader=_no_repeated_keys(yaml.SafeLoader))  # noqa: S506 - a SafeLoader
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"hyperparameters: cannot read {path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"hyperparameters: {path} is not valid YAML: {_yaml_error(exc)}") from None
    data = data if data is not None else {}
    if not isinstance(data, dict):
        raise ValueError(f"hyperparameters: {path}: expected a mapping of env ids to entries, got "
                         f"{type(data).__name__}")
    for key in (env_id, "default"):
        if key in data:
            entry = data[key]
            if entry is not None and not isinstance(entry, dict):
                raise ValueError(f"hyperparameters: {path}: entry {key!r}: expected a mapping of hyperparameters, "
                                 f"got {type(entry).__name__} {entry!r}")
            return copy.deepcopy(entry) or {}, key
    raise ValueError(f"hyperparameters: {path} has no entry {env_id!r} and no 'default'; it has {sorted(data)}")


def _yaml_error(exc: Exception) -> str:
    """A YAML error on one line: the problem and where."""
    mark = getattr(exc, "problem_mark", None)
    what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{what} (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else what


def _no_repeated_keys(loader: type) -> type:
    """The YAML loader class ``loader`` refusing a mapping that names a key twice (PyYAML keeps the
    last value without a word): a ``ConstructorError`` at the second."""
    import yaml

    class Loader(loader):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value if isinstance(node, yaml.MappingNode) else ():
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    repeated = key in seen
                except TypeError:           # an unhashable key: the mapping's own error
                    continue
                if repeated:
                    raise yaml.constructor.ConstructorError(None, None, f"found the key {key!r} twice",
                                                            key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep)

    return Loader


def _override_loader():
    """A YAML SafeLoader that also reads 1e-3, 3e-4, 1e6 (YAML 1.2 floats without a dot) as numbers:
    YAML 1.1 reads them as strings; a mapping naming a key twice is an error (:func:`_no_repeated_keys`)."""
    import re

    import yaml

    class Loader(_no_repeated_keys(yaml.SafeLoader)):
        pass

    Loader.add_implicit_resolver("tag:yaml.org,2002:float",
                                 re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
                                 list("-+0123456789"))
    return Loader


def parse_overrides(items: list[str] | None, name: str | None = None) -> dict[str, Any]:
    """``key=value`` strings → dict, values read as YAML (numbers, lists, dicts, strings); numbers
    in scientific notation (``3e-4``, ``1e6``) are numbers, as in YAML 1.2. ``name``: the option
    they came from (``--hp``), which the messages start with.

    Raises:
        ValueError: an item without ``=``, an empty key, a key given twice, or a value that is not YAML.
    """
    import yaml

    where = f"{name}: " if name else ""
    loader = _override_loader()
    out: dict[str, Any] = {}
    for item in items or []:
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"{where}expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        if not key.strip():
            raise ValueError(f"{where}expected key=value, got {item!r} (no key)")
        if key.strip() in out:
            raise ValueError(f"{where}{key.strip()} given twice ({item!r}); give each key once")
        try:
            out[key.strip()] = yaml.load(value, Loader=loader)  # noqa: S506 - a SafeLoader
        except yaml.YAMLError as exc:
            raise ValueError(f"{where}{key.strip()}: cannot read {value!r} as a YAML value: {_yaml_error(exc)}") \
                from None
    return out


def _hint(v: Any) -> str:
    """YAML 1.1 reads 1e-3 as a string: say so when a string looks like a number."""
    if isinstance(v, str):
        try:
            float(v)
        except ValueError:
            return ""
        return " (a string: YAML 1.1 reads 1e-3 as one; write 1.0e-3 or 0.001)"
    return ""


def _count(key: str, v: Any, lo: int = 1, hi: int = MAX_COUNT) -> int:
    """``v`` as an int in [lo, hi]: an int or an integral float (for ``n_timesteps`` also the string
    YAML 1.1 makes of 1e6), not a bool."""
    n = math.nan
    if not isinstance(v, bool) and (isinstance(v, numbers.Real) or (isinstance(v, str) and key == "n_timesteps")):
        try:
            n = float(v)
        except (TypeError, ValueError, OverflowError):
            pass
    if not (math.isfinite(n) and n == int(n) and lo <= n <= hi):
        what = "a positive integer" if lo == 1 else f"an integer >= {lo}"
        if hi < MAX_COUNT or (math.isfinite(n) and n > hi):
            what += f" <= {hi}"
        raise ValueError(f"hyperparameters: {key}: expected {what}, got {v!r}{_hint(v)}")
    return int(n)


def _real(key: str, v: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
          hi_open: bool = False) -> float:
    """``v`` as a finite float in the interval, else a ValueError naming ``key``."""
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v < hi if hi_open else v <= hi
    if not ok:
        if lo is not None and hi is not None:
            span = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
        elif lo == 0:
            span = "a positive finite number" if lo_open else "a finite number >= 0"
        else:
            span = f"a finite number {'>' if lo_open else '>='} {lo:g}"
        raise ValueError(f"hyperparameters: {key}: expected {span}, got {v!r}{_hint(v)}")
    return float(v)


def _finite(value: Any, where: str) -> None:
    """No NaN or ±inf anywhere in ``value`` (numbers, nested lists and dicts); a ValueError naming the place."""
    if isinstance(value, dict):
        for k, v in value.items():
            _finite(v, f"{where}: {k}")
    elif isinstance(value, (list, tuple)):
        for j, v in enumerate(value):
            _finite(v, f"{where}[{j}]")
    elif isinstance(value, numbers.Real) and not isinstance(value, bool) and not math.isfinite(value):
        raise ValueError(f"hyperparameters: {where}: expected a finite number, got {value!r}")


def _schedule(key: str, v: Any) -> Any:
    """``learning_rate``/``clip_range``/``clip_range_vf``: a positive number, ``lin_<initial>`` with a
    positive initial value (→ :class:`LinearSchedule`), a callable (Python callers), or for
    ``clip_range_vf`` None."""
    if v is None and key in OPTIONAL or callable(v):
        return v
    if isinstance(v, str):
        kind, _, initial = v.partition("_")
        try:
            x = float(initial) if kind == "lin" else math.nan
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"hyperparameters: {key}: expected a positive number or 'lin_<initial>' with a positive "
                             f"finite initial value, got {v!r}{_hint(v)}")
        return LinearSchedule(x)
    return _real(key, v, 0, lo_open=True)


def _check_numbers(hp: dict[str, Any]) -> dict[str, Any]:
    """The numeric hyperparameters checked by the tables (:data:`POSITIVE_INTS`, :data:`INTS_FROM`,
    :data:`UNIT_INTERVAL`, :data:`CLOSED_UNIT_INTERVAL`, :data:`OPEN_UNIT_INTERVAL`,
    :data:`POSITIVE_REALS`, :data:`NON_NEGATIVE_REALS`, :data:`BOOLS`), the schedules,
    ``ent_coef``, ``gradient_steps`` and ``train_freq``; NaN and ±inf refused anywhere (but in
    ``env_kwargs``, the env's own). Returns the values to use: integers as int (also written
    1e6: a float, or for ``n_timesteps`` the string YAML makes of it), schedules as
    :class:`LinearSchedule`, ``train_freq`` as a tuple.

    Raises:
        ValueError: a value of another type or out of range; the message names the key.
    """
    out: dict[str, Any] = {}
    for key, value in hp.items():
        if key != "env_kwargs" and not isinstance(value, str):
            _finite(value, key)
    for key in POSITIVE_INTS:
        if key in hp:
            out[key] = _count(key, hp[key], 1, {"buffer_size": MAX_BUFFER_SIZE, "n_epochs": MAX_EPOCHS}.get(key, MAX_COUNT))
    for key, lo in INTS_FROM.items():
        if key in hp:
            out[key] = _count(key, hp[key], lo)
    if "gradient_steps" in hp:
        g = hp["gradient_steps"]
        out["gradient_steps"] = -1 if g == -1 and not isinstance(g, bool) else _count("gradient_steps", g)
    for keys, lo, hi, lo_open, hi_open in ((UNIT_INTERVAL, 0, 1, True, False), (CLOSED_UNIT_INTERVAL, 0, 1, False, False),
                                           (OPEN_UNIT_INTERVAL, 0, 1, True, True),
                                           (POSITIVE_REALS, 0, None, True, False),
                                           (NON_NEGATIVE_REALS, 0, None, False, False)):
        for key in keys:
            if key in hp and not (hp[key] is None and key in OPTIONAL):
                _real(key, hp[key], lo, hi, lo_open=lo_open, hi_open=hi_open)
    for key in BOOLS:
        if key in hp and not isinstance(hp[key], bool):
            raise ValueError(f"hyperparameters: {key}: expected true or false, got {hp[key]!r}")
    for key in SCHEDULES:
        if key in hp:
            out[key] = _schedule(key, hp[key])
    if "ent_coef" in hp:
        v = hp["ent_coef"]
        if isinstance(v, str):
            kind, _, initial = v.partition("_")
            try:
                ok = kind == "auto" and (not initial or float(initial) > 0 and math.isfinite(float(initial)))
            except ValueError:
                ok = False
            if not ok:
                raise ValueError(f"hyperparameters: ent_coef: expected a number >= 0, 'auto' or 'auto_<initial>' "
                                 f"(SAC, TQC, CrossQ), got {v!r}{_hint(v)}")
        else:
            _real("ent_coef", v, 0)
    if "train_freq" in hp:
        v = hp["train_freq"]
        if isinstance(v, (list, tuple)):
            if len(v) != 2 or v[1] not in ("step", "episode"):
                raise ValueError(f"hyperparameters: train_freq: expected a positive integer or [n, 'step' | "
                                 f"'episode'], got {v!r}")
            out["train_freq"] = (_count("train_freq", v[0]), v[1])
        else:
            out["train_freq"] = _count("train_freq", v)
    if "buffer_size" in hp:
        least = max(out.get("batch_size", MIN_REPLAY_BATCH), out.get("n_envs", 1))
        if out["buffer_size"] < least:
            raise ValueError(f"hyperparameters: buffer_size: expected at least {least} (one batch, one transition "
                             f"per env), got {hp['buffer_size']!r}")
    return out


def _check_normalize(norm: dict[str, Any]) -> None:
    """VecNormalize's kwargs: the known names, bools, positive finite clips and epsilon, gamma in (0, 1]."""
    unknown = sorted(set(norm) - set(NORMALIZE_BOOLS) - set(NORMALIZE_POSITIVE) - {"gamma", "norm_obs_keys"})
    if unknown:
        raise ValueError(f"hyperparameters: normalize: unknown {unknown}; VecNormalize takes "
                         f"{sorted(NORMALIZE_BOOLS + NORMALIZE_POSITIVE + ('gamma', 'norm_obs_keys'))}")
    for key in NORMALIZE_BOOLS:
        if key in norm and not isinstance(norm[key], bool):
            raise ValueError(f"hyperparameters: normalize: {key}: expected true or false, got {norm[key]!r}")
    for key in NORMALIZE_POSITIVE:
        if key in norm:
            _real(f"normalize: {key}", norm[key], 0, lo_open=True)
    if "gamma" in norm:
        _real("normalize: gamma", norm["gamma"], 0, 1, lo_open=True)


def _check_policy_kwargs(pk: dict[str, Any]) -> None:
    """``net_arch`` (a list of layer widths in 1 … :data:`MAX_UNITS`, or a dict of such lists keyed
    pi / vf / qf), ``activation_fn`` and ``optimizer_class`` (torch classes), ``log_std_init`` in
    :data:`LOG_STD_RANGE`, the flags of :data:`POLICY_BOOLS` and counts of :data:`POLICY_INTS`."""
    import torch

    where = "policy_kwargs"
    _finite(pk, where)
    if "net_arch" in pk:
        arch = pk["net_arch"]

        def widths(v: Any, name: str) -> None:
            if not isinstance(v, list) or not all(isinstance(u, int) and not isinstance(u, bool) and
                                                  1 <= u <= MAX_UNITS for u in v):
                raise ValueError(f"hyperparameters: {where}: {name}: expected a list of layer widths (integers in "
                                 f"1 … {MAX_UNITS}), got {v!r}")

        if isinstance(arch, dict):
            bad = sorted(set(arch) - {"pi", "vf", "qf"})
            if bad:
                raise ValueError(f"hyperparameters: {where}: net_arch: unknown {bad}; expected the keys pi, vf, qf")
            for k, v in arch.items():
                widths(v, f"net_arch[{k!r}]")
        else:
            widths(arch, "net_arch")
    for key, base in (("activation_fn", torch.nn.Module), ("optimizer_class", torch.optim.Optimizer)):
        if key in pk and not (isinstance(pk[key], type) and issubclass(pk[key], base)):
            raise ValueError(f"hyperparameters: {where}: {key}: expected a {base.__module__}.{base.__name__} "
                             f"class (e.g. nn.Tanh), got {pk[key]!r}")
    if "log_std_init" in pk:
        _real(f"{where}: log_std_init", pk["log_std_init"], *LOG_STD_RANGE)
    for key in POLICY_BOOLS:
        if key in pk and not isinstance(pk[key], bool):
            raise ValueError(f"hyperparameters: {where}: {key}: expected True or False, got {pk[key]!r}")
    for key in POLICY_INTS:
        if key in pk:
            _count(f"{where}: {key}", pk[key])
    if "optimizer_kwargs" in pk and not isinstance(pk["optimizer_kwargs"], dict):
        raise ValueError(f"hyperparameters: {where}: optimizer_kwargs: expected a dict, got {pk['optimizer_kwargs']!r}")


def _check_algo(algo: str, policy: str, model_kwargs: dict[str, Any], n_envs: int) -> None:
    """What only the algorithm tells: its policy names, its constructor's hyperparameters, its
    default batch for a replay buffer, PPO's batch_size > 1 and 'auto' ent_coef only where it is read."""
    import inspect

    from .algos import get_algo

    spec = get_algo(algo)
    cls = spec.cls()
    if policy not in cls.policy_aliases:
        raise ValueError(f"hyperparameters: policy: {spec.name} takes {sorted(set(cls.policy_aliases) & set(POLICIES))} "
                         f"here, got {policy!r}")
    params = inspect.signature(cls.__init__).parameters
    unknown = sorted(k for k in model_kwargs if k not in params)
    if unknown:
        raise ValueError(f"hyperparameters: {spec.name} takes no {unknown} (rl-zoo3 keys of other algorithms?)")
    default = lambda k: params[k].default if k in params else None   # noqa: E731
    batch = model_kwargs.get("batch_size", default("batch_size"))
    if "buffer_size" in model_kwargs and isinstance(batch, int) and model_kwargs["buffer_size"] < batch:
        raise ValueError(f"hyperparameters: buffer_size: expected at least {spec.name}'s batch_size {batch}, got "
                         f"{model_kwargs['buffer_size']!r}")
    if model_kwargs.get("normalize_advantage", default("normalize_advantage")) is True:
        if batch == 1:
            raise ValueError(f"hyperparameters: batch_size: {spec.name} normalises advantages over a batch: expected "
                             "at least 2, got 1")
        if model_kwargs.get("n_steps", default("n_steps")) * n_envs == 1:
            raise ValueError(f"hyperparameters: n_steps: {spec.name} needs n_steps × n_envs > 1, got 1 × 1")
    if isinstance(model_kwargs.get("ent_coef"), str) and not isinstance(default("ent_coef"), str):
        raise ValueError(f"hyperparameters: ent_coef: {spec.name} takes a number >= 0, got "
                         f"{model_kwargs['ent_coef']!r}")


def training_config(entry: dict[str, Any], action_dim: int | None = None, algo: str | None = None) -> TrainingConfig:
    """rl-zoo3's preprocessing of one entry (see the module docstring), every value checked.

    ``action_dim``: the Box action dimension, for ``noise_type``. ``algo`` (a name of
    ``agents.algos``): also check the policy name and the keys against that algorithm
    (``_check_algo``).

    Raises:
        ValueError: an entry that is not a dict, a key agents.train does not implement or sets
            itself, a value of another type or out of range; the message names the key.
    """
    if not isinstance(entry, dict):
        raise ValueError(f"hyperparameters: expected a mapping of hyperparameters, got {type(entry).__name__} {entry!r}")
    hp = copy.deepcopy(entry)
    raw = copy.deepcopy(entry)
    bad = [k for k in UNSUPPORTED if k in hp]
    if bad:
        raise ValueError(f"hyperparameters: agents.train does not implement {bad}; remove them or use rl_zoo3.train")
    reserved = [k for k in RESERVED if k in hp]
    if reserved:
        raise ValueError(f"hyperparameters: {reserved[0]}: set by agents.train ({RESERVED[reserved[0]]}), not a "
                         "hyperparameter")
    if "n_timesteps" not in hp:
        raise ValueError("hyperparameters: the entry needs n_timesteps (or pass --timesteps)")
    hp.update(_check_numbers(hp))
    n_timesteps = hp.pop("n_timesteps")
    n_envs = hp.pop("n_envs", 1)
    policy = hp.pop("policy", "MlpPolicy")
    if not isinstance(policy, str) or policy not in POLICIES:
        raise ValueError(f"hyperparameters: policy: expected one of {list(POLICIES)} (qtoc observations are 1-D "
                         f"Boxes), got {policy!r}")
    env_kwargs = hp.pop("env_kwargs", None)
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"hyperparameters: env_kwargs: expected a mapping of env keyword arguments, got {env_kwargs!r}")
    env_kwargs = dict(env_kwargs or {})
    normalize = hp.pop("normalize", False)
    norm: dict[str, Any] | None
    if isinstance(normalize, bool):
        norm = {} if normalize else None
    else:
        norm = _python_dict(normalize, "hyperparameters: normalize")
        _check_normalize(norm)
    if norm is not None and "gamma" in hp:
        norm["gamma"] = hp["gamma"]
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = _python_dict(hp["policy_kwargs"], "hyperparameters: policy_kwargs")
        _check_policy_kwargs(hp["policy_kwargs"])
    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", None)
    if noise_type is not None or noise_std is not None:
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if noise_type is None:
            raise ValueError(f"hyperparameters: noise_std: given ({noise_std!r}) without noise_type; expected "
                             f"noise_type one of {sorted(kinds)} with it")
        if not isinstance(noise_type, str) or noise_type.strip() not in kinds:
            raise ValueError(f"hyperparameters: noise_type: expected 'normal' or 'ornstein-uhlenbeck', got {noise_type!r}")
        if noise_std is None:
            raise ValueError(f"hyperparameters: noise_std: noise_type {noise_type!r} needs noise_std, a positive number")
        std = _real("noise_std", noise_std, 0, lo_open=True)
        if action_dim is None:
            raise ValueError("hyperparameters: noise_type needs a Box action space")
        hp["action_noise"] = kinds[noise_type.strip()](mean=np.zeros(action_dim), sigma=std * np.ones(action_dim))
    wrappers = vec_env_wrappers(hp.pop("vec_env_wrapper")) if "vec_env_wrapper" in hp else []
    if algo is not None:
        _check_algo(algo, policy, hp, n_envs)
    return TrainingConfig(n_timesteps, n_envs, policy, norm, env_kwargs, hp, raw, wrappers)
