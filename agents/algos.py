"""The learning algorithms ``agents.train`` and the run-folder loader know, by rl-zoo3's names.

stable-baselines3 (the ``rl`` extra): ``a2c``, ``ddpg``, ``dqn``, ``ppo``, ``sac``, ``td3``;
sb3-contrib (the ``zoo`` extra): ``ars``, ``crossq``, ``qrdqn``, ``tqc``, ``trpo`` and
``ppo_lstm`` (RecurrentPPO; ``recurrentppo`` is accepted as its alias). Each entry names the
action spaces the algorithm takes, so a mismatch is reported before any model is built.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

from gymnasium import spaces


@dataclass(frozen=True)
class Algo:
    """One algorithm: its module and class, and the action-space types it takes."""

    name: str
    module: str
    cls_name: str
    action_spaces: tuple[type[spaces.Space], ...]
    recurrent: bool = False

    def cls(self):
        """The algorithm class (imports its package; an ImportError names the extra to install)."""
        try:
            mod = importlib.import_module(self.module)
        except ImportError as exc:
            extra = "zoo" if self.module == "sb3_contrib" else "rl"
            raise ImportError(f"algo {self.name!r} needs {self.module} (pip install -e '.[{extra}]'): {exc}") from exc
        return getattr(mod, self.cls_name)

    def takes(self, action_space: spaces.Space) -> bool:
        return isinstance(action_space, self.action_spaces)


_BOTH = (spaces.Box, spaces.Discrete)
ALGOS: dict[str, Algo] = {a.name: a for a in (
    Algo("a2c", "stable_baselines3", "A2C", _BOTH),
    Algo("ddpg", "stable_baselines3", "DDPG", (spaces.Box,)),
    Algo("dqn", "stable_baselines3", "DQN", (spaces.Discrete,)),
    Algo("ppo", "stable_baselines3", "PPO", _BOTH),
    Algo("sac", "stable_baselines3", "SAC", (spaces.Box,)),
    Algo("td3", "stable_baselines3", "TD3", (spaces.Box,)),
    Algo("ars", "sb3_contrib", "ARS", _BOTH),
    Algo("crossq", "sb3_contrib", "CrossQ", (spaces.Box,)),
    Algo("qrdqn", "sb3_contrib", "QRDQN", (spaces.Discrete,)),
    Algo("tqc", "sb3_contrib", "TQC", (spaces.Box,)),
    Algo("trpo", "sb3_contrib", "TRPO", _BOTH),
    Algo("ppo_lstm", "sb3_contrib", "RecurrentPPO", _BOTH, recurrent=True),
)}
ALIASES = {"recurrentppo": "ppo_lstm", "recurrent_ppo": "ppo_lstm"}


def get_algo(name: str) -> Algo:
    """The :class:`Algo` named ``name`` (case-insensitive, aliases allowed).

    Raises:
        ValueError: an unknown name (the message lists the names).
    """
    if not isinstance(name, str):
        raise TypeError(f"algo: expected a name (str), got {type(name).__name__}")
    key = ALIASES.get(name.lower(), name.lower())
    if key not in ALGOS:
        raise ValueError(f"algo: unknown {name!r}; expected one of {sorted(ALGOS)} (alias: recurrentppo = ppo_lstm)")
    return ALGOS[key]


def check_action_space(algo: Algo, action_space: spaces.Space, where: str) -> None:
    """Raise a ValueError naming the algorithm, the space and the algorithms that take it."""
    if algo.takes(action_space):
        return
    fitting = sorted(a.name for a in ALGOS.values() if a.takes(action_space))
    other = "finite" if isinstance(action_space, spaces.Box) else "continuous"
    wanted = "/".join(s.__name__ for s in algo.action_spaces)
    raise ValueError(f"algo {algo.name!r} takes {wanted} action spaces; {where} has {action_space}: use "
                     f"env kwarg actuation={other!r} or one of the algos that take it, {fitting}")
