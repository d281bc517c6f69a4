"""qtoc_envs: Gymnasium environments for the drives of Fuentes (2015).

Importing the package registers the ids ``qtoc/PMSMTorque-v0`` … in Gymnasium.
"""
from __future__ import annotations

import gymnasium as gym

from .env import ENV_CLASSES, DriveEnv
from . import checks, core as _core
from .tasks import TASKS, Task

__all__ = ["DriveEnv", "TASKS", "Task", "ENV_IDS", "register_envs", "episode_steps"]

ENV_IDS = tuple(TASKS)


def episode_steps(env_id: str, actuation: str = "finite", sampling_time: float | None = None) -> int:
    """Plant samples of one episode of ``env_id`` at ``sampling_time`` [s] (default: the
    actuation's h): the task's episode time (the README's table: its samples at 30.725 µs) at
    that h, where the env and the vector env truncate themselves
    (``env.unwrapped.core.max_episode_steps``)."""
    if env_id not in TASKS:
        raise ValueError(f"env_id: unknown {env_id!r}; expected one of {ENV_IDS}")
    if actuation not in _core.ACTUATIONS:
        raise ValueError(f"actuation: expected one of {_core.ACTUATIONS}, got {actuation!r}")
    h = _core.default_sampling_time(actuation) if sampling_time is None else \
        checks.real("sampling_time", sampling_time, *checks.SAMPLING_TIME_RANGE)
    return _core.episode_steps(TASKS[env_id], actuation, h)


def register_envs() -> None:
    """Register every task id (idempotent)."""
    for env_id, cls in ENV_CLASSES.items():
        if env_id in gym.registry:
            continue
        kwargs = {}
        vector = None
        try:
            from . import vector as _vector  # noqa: F401  (optional until the vector env lands)
            vector = f"qtoc_envs.vector:{cls.__name__[:-3]}VectorEnv"
        except ImportError:
            pass
        # no TimeLimit: the env ends its episodes at their duration itself, at any sampling_time
        # and decision_interval; max_episode_steps given to gym.make/make_vec adds Gymnasium's
        # agent-step limit on top
        gym.register(id=env_id, entry_point=f"qtoc_envs.env:{cls.__name__}",
                     max_episode_steps=None, kwargs=kwargs, vector_entry_point=vector)


register_envs()
