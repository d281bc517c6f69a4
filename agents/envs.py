"""Env ids and env keyword arguments as the training and evaluation tools check them.

The accepted keyword arguments are those of :class:`qtoc_envs.core.DriveCore` (the scalar and
the vector env pass them through), read from its signature, so a new env kwarg needs no change
here. For evaluation they fall into three groups (:func:`evaluation_kwargs`):

* **episode and reward** (:data:`EPISODE_KWARGS`): how the training episode is scored and ended;
  they change neither what the policy sees nor how the plant responds, so a benchmark case
  (which records its own fixed-length episode and its own metrics) ignores them;
* **training distribution** (:data:`TRAINING_KWARGS`): ``params_range`` draws the training
  plants around the nominal parameters (``params``, the case's own when not given); a case
  evaluates the policy on the nominal plant, so it ignores them too;
* **interface** (:data:`INTERFACE_KWARGS`): what the action and observation are; ``actuation``
  and ``observation`` must be the case's, ``command`` builds the case's env, and
  ``decision_interval`` K is applied by the policy holding each action for K samples;
* **plant and scenario** (everything else: ``sampling_time``, ``v_dc``, ``load_torque`` …): a
  case fixes them, so a model trained with other values does not fit it.
"""
from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym

from benchmarks.scenarios import resolve_env
from qtoc_envs.core import DriveCore

#: Kwargs that change only the reward and the episode's end during training.
EPISODE_KWARGS = ("reward", "limit_penalty", "episode_end", "target_dwell", "shaping_gamma",
                  "shaping_weight", "max_episode_steps", "episode_time")
#: Kwargs that set the distribution of training plants around the nominal one (dropped for evaluation).
TRAINING_KWARGS = ("params_range",)
#: Kwargs that set the action/observation interface.
INTERFACE_KWARGS = ("actuation", "observation", "command", "decision_interval")
_NOT_KWARGS = ("self", "task")


def resolve_env_id(name: str) -> str:
    """``PMSMTorque``, ``PMSMTorque-v0`` or ``qtoc/PMSMTorque-v0`` → the registered id (a ValueError
    listing the ids otherwise; ``benchmarks.scenarios.resolve_env``)."""
    if not isinstance(name, str):
        raise TypeError(f"env_id: expected a str, got {type(name).__name__}")
    return resolve_env(name)


def kwarg_defaults() -> dict[str, Any]:
    """Every accepted env kwarg with its default: DriveCore's signature, and ``max_episode_steps``
    (None), the agent-step limit ``gym.make`` and ``gym.make_vec`` take beside them."""
    sig = inspect.signature(DriveCore.__init__)
    return {**{n: p.default for n, p in sig.parameters.items()
               if n not in _NOT_KWARGS and p.kind is p.KEYWORD_ONLY}, "max_episode_steps": None}


def check_env_kwargs(env_kwargs: dict[str, Any], where: str = "env_kwargs") -> dict[str, Any]:
    """``env_kwargs`` as a dict if every name is an env kwarg; else a ValueError listing them."""
    if env_kwargs is None:
        return {}
    if not isinstance(env_kwargs, dict):
        raise TypeError(f"{where}: expected a dict of env keyword arguments, got {type(env_kwargs).__name__}")
    known = kwarg_defaults()
    unknown = sorted(k for k in env_kwargs if k not in known)
    if unknown:
        raise ValueError(f"{where}: the env takes no {unknown}; it takes {sorted(known)}")
    return dict(env_kwargs)


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """``gym.make`` of a qtoc env with checked kwargs."""
    return gym.make(resolve_env_id(env_id), **check_env_kwargs(env_kwargs))


def evaluation_kwargs(env_kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a run's env kwargs into (interface kwargs, plant/scenario kwargs) for evaluation.

    The episode/reward kwargs and the training distribution are dropped (see the module docstring).
    """
    interface, plant = {}, {}
    for k, v in check_env_kwargs(env_kwargs).items():
        if k in EPISODE_KWARGS or k in TRAINING_KWARGS:
            continue
        (interface if k in INTERFACE_KWARGS else plant)[k] = v
    return interface, plant


def plant_mismatches(plant_kwargs: dict[str, Any]) -> list[str]:
    """The plant/scenario kwargs that differ from the env defaults a benchmark case uses."""
    defaults = kwarg_defaults()
    return [f"{k}={v!r} (the case uses {defaults[k]!r})" for k, v in sorted(plant_kwargs.items())
            if not _same(v, defaults[k])]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b
