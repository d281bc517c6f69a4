"""Stable-Baselines3 ``VecEnv`` over the native vector env (SB3 takes no gymnasium VectorEnv).

    from qtoc_envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env("qtoc/PMSMSpeed-v0", n_envs=64, actuation="continuous")
    PPO("MlpPolicy", VecMonitor(venv)).learn(100_000)

SB3 semantics: ``reset()`` returns the observations only (seeds from ``seed()``, options from
``set_options()``, used once); ``step_wait`` resets finished sub-envs in the same step (the
native env runs with ``autoreset_mode="same_step"``), returns the new episode's first
observation, ``dones = terminated | truncated`` and, for those sub-envs,
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` (truncated and not
terminated); their ``infos[i]`` is the ending step's info (the reset's goes to
``reset_infos``), as in ``DummyVecEnv``. Rewards are float32, as in ``DummyVecEnv``. To keep a step cheap at large N,
``infos`` carry only those keys unless ``info_keys`` names scalar-info keys to copy per
sub-env (e.g. ``("in_band", "tripped")``; a dict entry such as ``"params"`` of ``params_range`` comes as a dict).
The sub-envs are one native env: ``get_attr`` gives each index its own value of a per-sub-env
attribute (:data:`PER_ENV_ATTRS`) and the shared value of any other; ``set_attr`` and
``env_method`` act on all sub-envs at once, so ``indices`` naming only some is a ValueError.
Requires stable-baselines3 (the ``rl`` extra).
"""
from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import DriveVectorEnv

#: The native vector env's attributes that hold one value per sub-env (``get_attr`` gives each
#: index its own).
PER_ENV_ATTRS = ("episode_params", "scheduled_load_steps")


class QtocSB3VecEnv(VecEnv):
    """SB3 view of a :class:`~qtoc_envs.vector.DriveVectorEnv` (made with ``autoreset_mode="same_step"``)."""

    def __init__(self, venv: DriveVectorEnv, info_keys: Sequence[str] = ()) -> None:
        if not isinstance(venv, DriveVectorEnv):
            raise ValueError(f"venv: expected a qtoc native vector env (gym.make_vec), got {type(venv).__name__}")
        if venv.metadata.get("autoreset_mode") != gym.vector.AutoresetMode.SAME_STEP:
            raise ValueError("venv: expected autoreset_mode='same_step' (SB3 resets in the same step)")
        self.venv = venv
        self.info_keys = _info_keys(info_keys, venv)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self):
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options else {}
        if any(o != options for o in self._options):
            raise ValueError("set_options: the native vector env takes one options dict for every sub-env")
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_infos = self._per_env(info, np.ones(self.num_envs, dtype=bool))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait: call step_async(actions) first")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos = self._per_env(info, ~dones)
        if dones.any():
            final = info["final_obs"]
            self._fill(infos, info["final_info"], dones)   # the ending step's info, as DummyVecEnv
            resets = self._per_env(info, dones)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = resets[i]
                infos[i]["terminal_observation"] = final[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        """The attribute of each sub-env of ``indices``: an attribute of one value per sub-env
        (:data:`PER_ENV_ATTRS`, e.g. ``episode_params``) gives each index its own; any other is the
        native env's one value, the same for every sub-env."""
        index = self._indices(indices)
        value = getattr(self.venv, attr_name)
        if attr_name in PER_ENV_ATTRS:
            return [value[i] for i in index]
        return [value for _ in index]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        if not self._all(self._indices(indices)):
            raise ValueError("set_attr: the sub-envs share one configuration; set it on all of them")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        """The native vector env's method called once, for all its sub-envs, its result given for
        each index; ``indices`` must name every sub-env (one native env: a method cannot run on
        some of them, e.g. ``reset`` of one would reset all)."""
        index = self._indices(indices)
        if not self._all(index):
            raise ValueError(f"indices: env_method({method_name!r}) runs on the native vector env, all "
                             f"{self.num_envs} sub-envs at once; got indices {index}: call it with indices=None")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in index]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    # ------------------------------------------------------------------ helpers
    def _indices(self, indices) -> list[int]:
        """``indices`` (None: every sub-env, an int, or integers; negative ones count from the end, as
        in ``DummyVecEnv``) as a list of indices in 0 … num_envs − 1."""
        n = self.num_envs
        if indices is None:
            return list(range(n))
        index = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
        for i in index:
            if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)) or not -n <= i < n:
                raise ValueError(f"indices: expected sub-env indices in -{n} … {n - 1}, got {i!r}")
        return [int(i) % n for i in index]

    def _all(self, index: list[int]) -> bool:
        return sorted(set(index)) == list(range(self.num_envs))

    def _per_env(self, info: dict, rows: np.ndarray) -> list[dict]:
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        self._fill(infos, info, rows)
        return infos

    def _fill(self, infos: list[dict], info: dict, rows: np.ndarray) -> None:
        for key in self.info_keys:
            if key not in info:
                continue
            values, mask = info[key], info["_" + key]
            for i in np.flatnonzero(mask & rows):
                infos[i][key] = _entry(values, i)


def _info_keys(info_keys: Sequence[str], venv: DriveVectorEnv) -> tuple[str, ...]:
    """``info_keys`` as a tuple of names the env's infos carry (``DriveVectorEnv.info_names``),
    or a TypeError/ValueError naming ``info_keys``."""
    if isinstance(info_keys, (str, bytes)) or not isinstance(info_keys, (tuple, list)):
        raise TypeError(f"info_keys: expected a tuple or list of info key names, got {type(info_keys).__name__} "
                        f"{info_keys!r}")
    allowed = venv.info_names()
    bad = [k for k in info_keys if not isinstance(k, str) or k not in allowed]
    if bad:
        raise ValueError(f"info_keys: {bad!r} not among this env's info keys {allowed}")
    return tuple(info_keys)


def _entry(values: Any, i: int) -> Any:
    """Sub-env i's value of a vector info entry: a plain scalar, or for a nested dict (e.g.
    ``"params"``, ``"state"``) a dict of its entries whose ``"_name"`` mask is set."""
    if isinstance(values, dict):
        return {k: _entry(v, i) for k, v in values.items() if not k.startswith("_") and values["_" + k][i]}
    v = values[i]
    return v.item() if isinstance(v, np.generic) else v


def make_sb3_vec_env(env_id: str, n_envs: int = 1, info_keys: Sequence[str] = (), **kwargs: Any) -> QtocSB3VecEnv:
    """``gym.make_vec(env_id, num_envs=n_envs, autoreset_mode="same_step", **kwargs)`` for SB3."""
    venv = gym.make_vec(env_id, num_envs=n_envs, autoreset_mode="same_step", **kwargs)
    return QtocSB3VecEnv(venv, info_keys=info_keys)
