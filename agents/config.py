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
``agents.shaping.DITimeToGo``); every other key goes to the algorithm's constructor. The key
``default`` is used for ids without an entry (rl-zoo3 does the same). rl-zoo3 keys that
``agents.train`` does not implement (gym wrappers, frame stacking, callbacks) are refused by name.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

HP_DIR = Path(__file__).with_name("hyperparams")
UNSUPPORTED = ("env_wrapper", "frame_stack", "callback", "replay_buffer_class")
SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")
#: Hyperparameters that must be positive integers (SB3 asserts on some, misbehaves on others).
POSITIVE_INTS = ("n_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "buffer_size")
#: Hyperparameters that must lie in (0, 1] (discount and GAE factors, the soft-update rate).
UNIT_INTERVAL = ("gamma", "gae_lambda", "tau")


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
    """rl-zoo3's ``vec_env_wrapper`` value → [(class, kwargs)] (see the module docstring)."""
    import importlib

    out = []
    for item in value if isinstance(value, list) else [value]:
        if isinstance(item, dict) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
        elif isinstance(item, str):
            name, kwargs = item, {}
        else:
            raise ValueError(f"hyperparameters: vec_env_wrapper: expected 'module.Class' or {{'module.Class': kwargs}}, "
                             f"got {item!r}")
        module, _, cls = str(name).rpartition(".")
        try:
            wrapper = getattr(importlib.import_module(module), cls) if module else None
        except (ImportError, AttributeError):
            wrapper = None
        if wrapper is None:
            raise ValueError(f"hyperparameters: vec_env_wrapper: no class {name!r}")
        out.append((wrapper, dict(kwargs or {})))
    return out


def _python_dict(value: Any, where: str) -> dict[str, Any]:
    if isinstance(value, dict):
        return dict(value)
    if isinstance(value, str):
        import torch.nn as nn

        try:
            out = eval(value, {"__builtins__": {}}, {"dict": dict, "nn": nn, "th": __import__("torch")})  # noqa: S307
        except Exception as exc:     # noqa: BLE001 - report the string that failed
            raise ValueError(f"{where}: cannot read {value!r} as a dict ({type(exc).__name__}: {exc})") from None
        if isinstance(out, dict):
            return out
    raise ValueError(f"{where}: expected a dict or a string like \"dict(key=value)\", got {value!r}")


def read_entry(algo: str, env_id: str, path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The YAML entry for ``env_id`` (or ``default``) and the key used.

    Raises:
        ValueError: the file has neither (the message lists its keys).
    """
    import yaml

    path = Path(path) if path is not None else HP_DIR / f"{algo}.yml"
    if not path.is_file():
        raise ValueError(f"hyperparameters: no file {path} (files: {sorted(p.name for p in HP_DIR.glob('*.yml'))})")
    data = yaml.safe_load(path.read_text()) or {}
    for key in (env_id, "default"):
        if key in data:
            return copy.deepcopy(data[key]) or {}, key
    raise ValueError(f"hyperparameters: {path} has no entry {env_id!r} and no 'default'; it has {sorted(data)}")


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``key=value`` strings → dict, values read as YAML (numbers, lists, dicts, strings)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if not isinstance(item, str) or "=" not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def _check_numbers(hp: dict[str, Any]) -> None:
    """The counts of :data:`POSITIVE_INTS` positive integers (also written 1e6: a float, or for
    ``n_timesteps`` the string YAML makes of it) and the factors of :data:`UNIT_INTERVAL` in (0, 1]; a ValueError
    naming the key."""
    import math

    for key in POSITIVE_INTS:
        if key in hp:
            v = hp[key]
            n = math.nan
            # YAML reads 1e6 as the string "1e6"; training_config converts it for n_timesteps only
            if not isinstance(v, bool) and (not isinstance(v, str) or key == "n_timesteps"):
                try:
                    n = float(v)
                except (TypeError, ValueError):
                    pass
            if not (n >= 1 and n == int(n)):
                raise ValueError(f"hyperparameters: {key}: expected a positive integer, got {v!r}")
    for key in UNIT_INTERVAL:
        if key in hp:
            v = hp[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= 1:
                raise ValueError(f"hyperparameters: {key}: expected a number in (0, 1], got {v!r}")


def training_config(entry: dict[str, Any], action_dim: int | None = None) -> TrainingConfig:
    """rl-zoo3's preprocessing of one entry (see the module docstring).

    ``action_dim``: the Box action dimension, for ``noise_type``.
    """
    hp = copy.deepcopy(entry)
    raw = copy.deepcopy(entry)
    bad = [k for k in UNSUPPORTED if k in hp]
    if bad:
        raise ValueError(f"hyperparameters: agents.train does not implement {bad}; remove them or use rl_zoo3.train")
    if "n_timesteps" not in hp:
        raise ValueError("hyperparameters: the entry needs n_timesteps (or pass --timesteps)")
    _check_numbers(hp)
    n_timesteps = int(float(hp.pop("n_timesteps")))
    n_envs = int(hp.pop("n_envs", 1))
    policy = hp.pop("policy", "MlpPolicy")
    env_kwargs = dict(hp.pop("env_kwargs", None) or {})
    normalize = hp.pop("normalize", False)
    norm: dict[str, Any] | None
    if isinstance(normalize, bool):
        norm = {} if normalize else None
    else:
        norm = _python_dict(normalize, "normalize")
    if norm is not None and "gamma" in hp:
        norm["gamma"] = hp["gamma"]
    for key in SCHEDULES:
        v = hp.get(key)
        if isinstance(v, str):
            kind, _, initial = v.partition("_")
            if kind != "lin":
                raise ValueError(f"hyperparameters: {key}: expected a number or 'lin_<initial>', got {v!r}")
            hp[key] = LinearSchedule(float(initial))
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = _python_dict(hp["policy_kwargs"], "policy_kwargs")
    noise_type = hp.pop("noise_type", None)
    noise_std = hp.pop("noise_std", None)
    if noise_type is not None:
        import numpy as np
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        if action_dim is None:
            raise ValueError("hyperparameters: noise_type needs a Box action space")
        cls = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(noise_type.strip())
        if cls is None:
            raise ValueError(f"hyperparameters: noise_type: expected 'normal' or 'ornstein-uhlenbeck', got {noise_type!r}")
        hp["action_noise"] = cls(mean=np.zeros(action_dim), sigma=float(noise_std) * np.ones(action_dim))
    wrappers = vec_env_wrappers(hp.pop("vec_env_wrapper")) if "vec_env_wrapper" in hp else []
    return TrainingConfig(n_timesteps, n_envs, policy, norm, env_kwargs, hp, raw, wrappers)
