"""qtoc_envs: Gymnasium environments for the drives of Fuentes (2015).

Importing the package registers the ids ``qtoc/PMSMTorque-v0`` … in Gymnasium.
"""
from __future__ import annotations

import gymnasium as gym

from .env import ENV_CLASSES, DriveEnv
from .physics.params import H_FINITE
from .tasks import TASKS, Task

__all__ = ["DriveEnv", "TASKS", "Task", "ENV_IDS", "register_envs"]

ENV_IDS = tuple(TASKS)


def register_envs() -> None:
    """Register every task id (idempotent)."""
    for env_id, cls in ENV_CLASSES.items():
        if env_id in gym.registry:
            continue
        task = TASKS[env_id]
        kwargs = {}
        vector = None
        try:
            from . import vector as _vector  # noqa: F401  (optional until the vector env lands)
            vector = f"qtoc_envs.vector:{cls.__name__[:-3]}VectorEnv"
        except ImportError:
            pass
        gym.register(id=env_id, entry_point=f"qtoc_envs.env:{cls.__name__}",
                     max_episode_steps=int(round(task.episode_time / H_FINITE)), kwargs=kwargs,
                     vector_entry_point=vector)


register_envs()
