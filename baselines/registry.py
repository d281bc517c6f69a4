"""Policy interface and registry: ``make``, ``available``, ``register``."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np


@dataclass(frozen=True)
class EnvModel:
    """What a policy may know about its env: the model, not the simulator's state.

    Attributes:
        env_id: the registered id. actuation, observation: the env's modes.
        params: the plant parameters (``qtoc_envs.physics.params``).
        h: sampling period [s]. v_dc: dc-link voltage [V]. u_max: actuation bound û [V]
            (or abstract û). delay: 0 or 1. constants: the task's limits (T_max, i_max, …).
        observation_names, reference_names, state_names: the env's names.
        obs_scale: the normalisation of each observation element.
        plant: the plant name (``qtoc_envs.physics.plants.PLANTS``).
        command: ``"voltage"`` or ``"torque"`` (the env's action: the inverter input or the
            inner torque/flux reference). command_ranges: per command channel (centre,
            half-width) in SI units, reference = centre + half-width · action.
    """

    env_id: str
    actuation: str
    observation: str
    params: Any
    h: float
    v_dc: float
    u_max: float
    delay: int
    constants: dict
    observation_names: tuple[str, ...]
    reference_names: tuple[str, ...]
    state_names: tuple[str, ...]
    obs_scale: np.ndarray
    plant: str
    is_abstract: bool
    command: str = "voltage"
    command_ranges: dict = field(default_factory=dict)

    @classmethod
    def of(cls, env) -> "EnvModel":
        core = env.unwrapped.core
        task = core.task
        return cls(task.id, core.actuation, core.observation, core.params, core.h, core.v_dc, core.u_max,
                   core.delay, dict(task.constants), core.observation_names, core.ref_names,
                   core.state_names, core.obs_scale.copy(), task.plant, task.is_abstract, core.command,
                   dict(core.command_ranges))

    def decode(self, obs: np.ndarray) -> dict[str, float]:
        """Observation → dict of SI floats keyed by observation name."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1) * self.obs_scale
        return {n: float(v) for n, v in zip(self.observation_names, o)}


class Policy:
    """Base class of reference policies. Subclasses implement :meth:`act`."""

    name = "policy"

    def __init__(self, env, **kwargs: Any) -> None:
        self.model = EnvModel.of(env)
        self.action_space = env.action_space
        if kwargs:
            raise TypeError(f"{type(self).__name__}: unknown keyword argument(s) {sorted(kwargs)}")

    def reset(self) -> None:
        """Forget the internal state (observers, integrators, the delayed action)."""

    def act(self, obs: np.ndarray):
        raise NotImplementedError

    def predict(self, observation: np.ndarray, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: ``(action, None)``."""
        return self.act(np.asarray(observation)), None


@dataclass(frozen=True)
class _Entry:
    factory: Callable[..., Policy]
    envs: tuple[str, ...] | None          # None: every env
    actuations: tuple[str, ...]
    observations: tuple[str, ...]
    description: str
    benchmark: bool = True                 # in the default benchmark set
    commands: tuple[str, ...] = ("voltage",)


_REGISTRY: dict[str, list[_Entry]] = {}


def register(name: str, factory: Callable[..., Policy], *, envs: tuple[str, ...] | None = None,
             actuations: tuple[str, ...] = ("finite", "continuous"),
             observations: tuple[str, ...] = ("full",), description: str = "",
             benchmark: bool = True, commands: tuple[str, ...] = ("voltage",)) -> None:
    """Register ``factory(env, **kwargs)`` under ``name`` for these envs/actuations/observations
    and env commands (``"voltage"``: the inverter input; ``"torque"``: an outer loop acting
    on the inner reference of ``command="torque"``).

    One name may have several entries (e.g. "sqtoc" on different envs). ``benchmark=False``
    keeps the entry out of the default benchmark set (``available(env, benchmark=True)``):
    for a policy that does not control the env's own task (e.g. one that tracks a
    reference of its constructor instead of the env's); it still runs when named.
    """
    _REGISTRY.setdefault(name, []).append(_Entry(factory, envs, tuple(actuations), tuple(observations),
                                                 description, bool(benchmark), tuple(commands)))


def _fits(entry: _Entry, env_id: str, actuation: str, observation: str, command: str) -> bool:
    return ((entry.envs is None or env_id in entry.envs) and actuation in entry.actuations
            and observation in entry.observations and command in entry.commands)


def _key(env) -> tuple[str, str, str, str]:
    core = env.unwrapped.core
    return core.task.id, core.actuation, core.observation, core.command


def available(env, *, benchmark: bool = False) -> list[str]:
    """Names of the policies that fit this env, its actuation and observation mode.

    ``benchmark=True``: only those in the default benchmark set (registered with
    ``benchmark=True``, i.e. controlling the env's own task and reference).
    """
    key = _key(env)
    return sorted(n for n, entries in _REGISTRY.items()
                  if any(_fits(e, *key) and (e.benchmark or not benchmark) for e in entries))


def describe(env) -> dict[str, str]:
    """Name → one-line description, for the fitting policies."""
    key = _key(env)
    return {n: next(e.description for e in entries if _fits(e, *key))
            for n, entries in sorted(_REGISTRY.items()) if any(_fits(e, *key) for e in entries)}


def make(name: str, env, **kwargs: Any) -> Policy:
    """A policy ``name`` for ``env`` (made with ``gym.make``, wrappers allowed).

    Raises:
        ValueError: the name does not fit this env/actuation/observation; the message lists
            the names that do.
    """
    key = _key(env)
    for entry in _REGISTRY.get(name, []):
        if _fits(entry, *key):
            return entry.factory(env, **kwargs)
    raise ValueError(f"policy {name!r} does not fit {key[0]} with actuation={key[1]!r}, "
                     f"observation={key[2]!r}, command={key[3]!r}; available: {available(env)}")
