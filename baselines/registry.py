"""Policy interface and registry: ``make``, ``available``, ``register``.

Every policy's ``predict`` checks its observation in one place (:func:`check_observation`):
shape, a real numeric dtype, every element finite and inside the env's observation space.
A bad observation is a ValueError/TypeError before any of the policy's state (observers,
integrators, the delayed action) changes or any compiled code runs.
"""
from __future__ import annotations

import contextlib
import contextvars
from dataclasses import dataclass, fields
from typing import Any, Callable, Iterator

import numpy as np
from numba import njit

from qtoc_envs.checks import real
from qtoc_envs.control.inner import CASCADE_TASKS
from qtoc_envs.core import DriveCore, EnvDescription
from qtoc_envs.physics.params import with_overrides
from qtoc_envs.tasks import TASKS


def own_tuning(tuning, cls: type):
    """A controller's ``tuning=`` argument: ``cls()`` (its defaults) for None, else an instance
    of the frozen dataclass ``cls``; anything else a TypeError naming ``tuning``. Every field
    of a controller's tuning is a positive finite number (a bool, NaN or 0 a TypeError or
    ValueError naming ``tuning.<field>``)."""
    if tuning is None:
        return cls()
    if not isinstance(tuning, cls):
        raise TypeError(f"tuning: expected {cls.__name__}, got {type(tuning).__name__}")
    for f in fields(tuning):
        real(f"tuning.{f.name}", getattr(tuning, f.name), positive=True)
    return tuning


@dataclass(frozen=True)
class EnvModel(EnvDescription):
    """What a policy may know about its env: the model, not the simulator's state.

    The env's :class:`~qtoc_envs.core.EnvDescription` (``env.unwrapped.description``: the same
    fields, documented there), with two differences for the policy's arithmetic:

    * ``params`` is the controller's model: the env's own, or the ``model=`` of
      :func:`make` (:func:`model_parameters`);
    * ``obs_scale`` and ``obs_bound`` are float64 arrays, ``constants`` and ``command_ranges`` dicts.

    ``delay`` (0 or 1, the env's one-sample computation delay): with 1 the thesis controllers
    predict one sample ahead under the action they committed before (§3.2.2).
    """

    def __post_init__(self) -> None:
        object.__setattr__(self, "obs_scale", np.array(self.obs_scale, dtype=np.float64))
        object.__setattr__(self, "obs_bound", np.array(self.obs_bound, dtype=np.float64))
        object.__setattr__(self, "constants", dict(self.constants))
        object.__setattr__(self, "command_ranges", dict(self.command_ranges))

    @classmethod
    def of(cls, env) -> "EnvModel":
        """The model of a qtoc env made with ``gym.make`` (wrappers allowed); see :func:`env_core`.

        ``params`` are the env's own, or, while a policy is built by ``make(..., model=…)``,
        the controller's model (:func:`model_parameters`).
        """
        env_core(env)                                   # a qtoc env, not a vector env
        d = env.unwrapped.description
        own = _MODEL.get()
        if own is not None and not isinstance(own, type(d.params)):
            raise TypeError(f"model: expected {type(d.params).__name__} for {d.env_id}, got {type(own).__name__}")
        described = {f.name: getattr(d, f.name) for f in fields(EnvDescription)}
        return cls(**{**described, "params": d.params if own is None else own})

    def decode(self, obs: np.ndarray) -> dict[str, float]:
        """Observation → dict of SI floats keyed by observation name."""
        o = np.asarray(obs, dtype=np.float64).reshape(-1) * self.obs_scale
        return {n: float(v) for n, v in zip(self.observation_names, o)}


def env_core(env) -> DriveCore:
    """The :class:`~qtoc_envs.core.DriveCore` of one qtoc env (``gym.make("qtoc/…")``, wrappers allowed).

    Raises:
        TypeError: ``env`` is not a Gymnasium env (e.g. None).
        ValueError: a vector env, an env that is not one of the qtoc ids, or one wrapped in a
            wrapper that changes its observation or action space (``RescaleAction``,
            ``NormalizeObservation``, …).
    """
    ids = sorted(TASKS)
    if env is None or not hasattr(env, "unwrapped"):
        raise TypeError(f"env: expected a qtoc environment made with gym.make (one of {ids}), "
                        f"got {type(env).__name__} {env!r:.80}")
    base = env.unwrapped
    if hasattr(env, "num_envs") or hasattr(base, "num_envs"):
        raise ValueError(f"env: a vector env (num_envs={getattr(env, 'num_envs', getattr(base, 'num_envs', '?'))}); "
                         "reference policies act on one episode's observation: make the policy for "
                         "gym.make(id) with the same arguments")
    core = getattr(base, "core", None)
    if not isinstance(core, DriveCore):
        spec = getattr(env, "spec", None)
        name = getattr(spec, "id", None) or type(base).__name__
        raise ValueError(f"env: {name} is not a qtoc environment; expected one of {ids}")
    for what in ("observation_space", "action_space"):
        if getattr(env, what) != getattr(base, what):
            raise ValueError(f"env: a wrapper changes the {what} ({getattr(env, what)} over the env's "
                             f"{getattr(base, what)}); reference policies act on the qtoc env's own spaces: "
                             "make the policy for the env without it")
    return core


@njit(cache=True)
def _inside(o, bound) -> bool:
    """Whether every |o[j]| ≤ bound[j] (False for NaN and ±inf); o and bound of one length."""
    for j in range(o.shape[0]):
        if not abs(o[j]) <= bound[j]:
            return False
    return True


def check_observation(observation, model: EnvModel) -> np.ndarray:
    """``observation`` as an array the policy may act on, or a ValueError/TypeError saying what is wrong.

    Accepted: a real numeric array (or sequence) of the env's observation shape whose every
    element is finite and inside the observation space (|element| ≤ ``model.obs_bound``) —
    what the env's ``reset`` and ``step`` return. float32/float64 arrays are passed on as
    they are; other real dtypes as float64 (:func:`check_observation_within`).

    Raises:
        TypeError: not a real numeric array (bool, complex, strings, objects).
        ValueError: another shape, or an element that is NaN, ±inf or outside the bound.
    """
    return check_observation_within(observation, model.obs_bound, model.observation_names)


def check_observation_within(observation, bound: np.ndarray, names) -> np.ndarray:
    """``observation`` checked against a symmetric box: a real numeric array of ``bound``'s
    shape with every element finite and |element| ≤ ``bound[j]``; float32/float64 arrays are
    returned as they are, other real dtypes as float64. ``names`` name the elements in the
    error (one per element of ``bound``). The one observation check of the reference
    policies (:func:`check_observation`) and of the learned agents
    (``agents.run_folder.RunPolicy``).

    Raises:
        TypeError: not a real numeric array (bool, complex, strings, objects).
        ValueError: another shape, or an element that is NaN, ±inf or outside the bound.
    """
    try:
        o = np.asarray(observation)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"observation: expected a real numeric array of shape {bound.shape}, got "
                        f"{type(observation).__name__} ({exc})") from None
    kind = o.dtype.kind
    if kind not in "fiu":
        raise TypeError(f"observation: expected a real numeric array (the env's float32 observation), "
                        f"got dtype {o.dtype}")
    if o.shape != bound.shape:
        raise ValueError(f"observation: expected shape {bound.shape} ({', '.join(names)}), "
                         f"got shape {o.shape}")
    if o.dtype != np.float32 and o.dtype != np.float64:
        o = o.astype(np.float64)
    if not _inside(o, bound):
        raise outside_observation_space(o, -bound, bound, names)
    return o


def outside_observation_space(o: np.ndarray, low: np.ndarray, high: np.ndarray, names) -> ValueError:
    """The ValueError of an observation check that found, in the 1-D ``o``, elements that are
    NaN, ±inf or outside ``[low[j], high[j]]``: it names each of them, its value and its bound
    (``|·| ≤ b`` where ``low[j] == -high[j]``, else ``low ≤ · ≤ high``). The one wording of
    :func:`check_observation_within` and of ``agents.export.ExportedPolicy.predict``.
    """
    bad = [j for j in range(o.shape[0]) if not (np.isfinite(float(o[j])) and low[j] <= float(o[j]) <= high[j])]
    return ValueError("observation: expected finite elements inside the observation space; "
                      + ", ".join(f"{names[j]} = {float(o[j])!r} ({_interval(low[j], high[j])})" for j in bad))


def _interval(low: float, high: float) -> str:
    return f"|·| ≤ {high:g}" if low == -high else f"{low:g} ≤ · ≤ {high:g}"


def unbatched(observation: Any, shape: tuple[int, ...]) -> tuple[Any, bool]:
    """``(observation, False)``, or for a vector env's batch of one observation (an array of shape
    ``(1, *shape)``, what SB3's ``predict`` takes from a ``DummyVecEnv``, e.g. in
    ``evaluate_policy``) ``(its one observation, True)``: the answer then carries the leading
    axis again (:func:`batched`). One predict contract for the reference policies, the learned
    agents' ``agents.run_folder.RunPolicy`` and the exports (``agents.export``).

    Raises:
        ValueError: a batch of several observations of ``shape`` (a policy acts on one episode).
    """
    if getattr(observation, "ndim", None) != len(shape) + 1:           # one observation (the fast path)
        return observation, False
    got = getattr(observation, "shape", None)
    if not isinstance(got, tuple) or got[1:] != tuple(shape):
        return observation, False
    if got[0] != 1:
        raise ValueError(f"observation: expected one observation of shape {tuple(shape)} (or a batch of one, "
                         f"{(1,) + tuple(shape)}), got a batch of {got[0]}: a policy acts on one episode, make "
                         "one policy per sub-env")
    return observation[0], True


def batched(action: Any, batch: bool) -> Any:
    """``action``, with a leading axis of one where the observation was a batch of one (:func:`unbatched`)."""
    return np.asarray(action)[None] if batch else action


def check_predict_arguments(state: Any, episode_start: Any, deterministic: Any) -> bool:
    """The SB3 ``predict`` arguments of a policy of one episode, checked: whether
    ``episode_start`` says a new episode starts with this observation.

    ``state`` must be None (the policies keep their state themselves; SB3 passes None to a
    policy without recurrent state), ``episode_start`` None, a bool or a bool array of one
    element (SB3's ``np.ones((1,), dtype=bool)``), ``deterministic`` a bool.

    Raises:
        TypeError: ``episode_start`` or ``deterministic`` of another type.
        ValueError: ``state`` not None, or ``episode_start`` an array of another size.
    """
    if state is not None:
        raise ValueError(f"state: expected None (the policy keeps its own state between calls), "
                         f"got {type(state).__name__}")
    if not isinstance(deterministic, (bool, np.bool_)):
        raise TypeError(f"deterministic: expected a bool, got {type(deterministic).__name__} {deterministic!r:.40}")
    if episode_start is None or isinstance(episode_start, (bool, np.bool_)):
        return bool(episode_start)
    if not isinstance(episode_start, np.ndarray) or episode_start.dtype != np.bool_:
        raise TypeError(f"episode_start: expected None, a bool or a bool array of one element, got "
                        f"{type(episode_start).__name__} {episode_start!r:.40}")
    if episode_start.size != 1:
        raise ValueError(f"episode_start: expected one element (a policy acts on one episode), got shape "
                         f"{episode_start.shape}")
    return bool(episode_start.reshape(()))


class Policy:
    """Base class of reference policies. Subclasses implement :meth:`act`.

    :meth:`predict` checks the observation (:func:`check_observation`) and hands it to
    :meth:`act`; ``act`` itself takes an observation that is known to be good.
    """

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

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, None]:
        """SB3-style: ``(action, None)`` for one observation of the env.

        As SB3's ``predict``, it also takes the observation of a vector env of one sub-env
        (shape ``(1, n)``, what SB3's ``evaluate_policy`` passes on a ``DummyVecEnv``) and then
        returns the action with that leading axis (shape ``(1,)`` or ``(1, 2)``); a policy acts on
        one episode, so a batch of several observations is a ValueError (:func:`unbatched`).
        ``episode_start`` true (as ``evaluate_policy`` passes it on an episode's first
        observation) forgets the policy's state first, as :meth:`reset`. ``deterministic`` is
        accepted for SB3's signature: the thesis controllers are deterministic, and ``random``
        samples its seeded generator either way (:func:`check_predict_arguments`).

        Raises:
            ValueError, TypeError: a bad observation (:func:`check_observation`) or argument;
                the policy's state is as it was before the call.
        """
        observation, batch = unbatched(observation, self.model.obs_bound.shape)
        obs = check_observation(observation, self.model)
        if check_predict_arguments(state, episode_start, deterministic):
            self.reset()
        action = self.act(obs)
        return (batched(action, True) if batch else action), None


@dataclass(frozen=True)
class _Entry:
    factory: Callable[..., Policy]
    envs: tuple[str, ...] | None          # None: every env
    actuations: tuple[str, ...]
    observations: tuple[str, ...]
    description: str
    benchmark: bool = True                 # in the default benchmark set
    commands: tuple[str, ...] = ("voltage",)
    any_interval: bool = False             # fits envs with decision_interval K > 1 too


_REGISTRY: dict[str, list[_Entry]] = {}


def register(name: str, factory: Callable[..., Policy], *, envs: tuple[str, ...] | None = None,
             actuations: tuple[str, ...] = ("finite", "continuous"),
             observations: tuple[str, ...] = ("full",), description: str = "",
             benchmark: bool = True, commands: tuple[str, ...] = ("voltage",),
             any_decision_interval: bool = False) -> None:
    """Register ``factory(env, **kwargs)`` under ``name`` for these envs/actuations/observations
    and env commands (``"voltage"``: the inverter input; ``"torque"``: an outer loop acting
    on the inner reference of ``command="torque"``).

    One name may have several entries (e.g. "sqtoc" on different envs). ``benchmark=False``
    keeps the entry out of the default benchmark set (``available(env, benchmark=True)``):
    for a policy that does not control the env's own task (e.g. one that tracks a
    reference of its constructor instead of the env's); it still runs when named.
    ``any_decision_interval=True``: the policy also fits envs with ``decision_interval`` K > 1
    (one action held for K samples); without it only K = 1, for controllers that decide at
    every sample (the thesis's: their predictions, observers and delay compensation step one
    sample per decision).
    """
    _REGISTRY.setdefault(name, []).append(_Entry(factory, envs, tuple(actuations), tuple(observations),
                                                 description, bool(benchmark), tuple(commands),
                                                 bool(any_decision_interval)))


def _fits(entry: _Entry, env_id: str, actuation: str, observation: str, command: str,
          decision_interval: int = 1) -> bool:
    return ((entry.envs is None or env_id in entry.envs) and actuation in entry.actuations
            and observation in entry.observations and command in entry.commands
            and (decision_interval == 1 or entry.any_interval))


def _key(env) -> tuple[str, str, str, str, int]:
    core = env_core(env)
    return core.task.id, core.actuation, core.observation, core.command, core.decision_interval


def available(env, *, benchmark: bool = False) -> list[str]:
    """Names of the policies that fit this env, its actuation and observation mode.

    ``benchmark=True``: only those in the default benchmark set (registered with
    ``benchmark=True``, i.e. controlling the env's own task and reference).
    """
    key = _key(env)
    return sorted(n for n, entries in _REGISTRY.items()
                  if any(_fits(e, *key) and (e.benchmark or not benchmark) for e in entries))


def combinations() -> list[tuple[str, str, str, str, str]]:
    """Every (env id, actuation, observation mode, command, policy name) that :func:`make`
    accepts on envs with ``decision_interval=1``, sorted; the same names as :func:`available`
    on each such env, without making envs."""
    out = set()
    for env_id, task in TASKS.items():
        for actuation in ("finite", "continuous"):
            for observation in (("full",) if task.is_abstract else ("full", "measured")):
                for command in ("voltage", "torque") if env_id in CASCADE_TASKS else ("voltage",):
                    out.update((env_id, actuation, observation, command, n) for n, entries in _REGISTRY.items()
                               if any(_fits(e, env_id, actuation, observation, command) for e in entries))
    return sorted(out)


def describe(env) -> dict[str, str]:
    """Name → one-line description, for the fitting policies."""
    key = _key(env)
    return {n: next(e.description for e in entries if _fits(e, *key))
            for n, entries in sorted(_REGISTRY.items()) if any(_fits(e, *key) for e in entries)}


#: The controller's own model while :func:`make` builds a policy with ``model=`` (None: the env's).
_MODEL: contextvars.ContextVar[Any] = contextvars.ContextVar("qtoc_policy_model", default=None)


def model_parameters(env, model: Any = None) -> Any:
    """The parameter set a controller built with ``model`` uses on ``env``: the env's own
    parameters (``env.unwrapped.params``, including its ``params=`` overrides) when ``model`` is
    None, else ``model`` — a parameter dataclass of the env's family or a dict of overrides of
    the env's parameters (:func:`qtoc_envs.physics.params.with_overrides`, errors naming
    ``model[field]``). The env's settings (``v_dc``, ``i_max``, ``u_max``, limits) cannot differ."""
    return with_overrides(env_core(env).params, model, name="model")


@contextlib.contextmanager
def _building_with(params: Any) -> Iterator[None]:
    token = _MODEL.set(params)
    try:
        yield
    finally:
        _MODEL.reset(token)


def make(name: str, env, *, model: Any = None, **kwargs: Any) -> Policy:
    """A policy ``name`` for ``env`` (made with ``gym.make``, wrappers allowed).

    ``model``: the controller's own plant parameters (default None: the env's, so a controller
    knows the plant exactly): a parameter dataclass or a dict of overrides of the env's
    parameters, e.g. ``model={"J_m": 1.2 * env.unwrapped.params.J_m}`` for a controller that
    believes the inertia 20 % larger than it is (:func:`model_parameters`). Every part of the
    policy — inner loops, observers, EKFs, predictive models — is built on it
    (:attr:`EnvModel.params`); the env's settings (h, û, v_dc, limits) stay the env's.

    Raises:
        TypeError: ``name`` is not a str, or ``env`` not a Gymnasium env (:func:`env_core`), or
            ``model`` of the wrong type.
        ValueError: the name does not fit this env/actuation/observation (the message lists
            the names that do), ``env`` is a vector env or not a qtoc env, or ``model`` names an
            unknown parameter or a non-physical value.
    """
    key = _key(env)
    if not isinstance(name, str):
        raise TypeError(f"name: expected a policy name (str), got {type(name).__name__} {name!r:.80}; "
                        f"available: {available(env)}")
    params = None if model is None else model_parameters(env, model)
    for entry in _REGISTRY.get(name, []):
        if _fits(entry, *key):
            if params is None:
                return entry.factory(env, **kwargs)
            with _building_with(params):
                return entry.factory(env, **kwargs)
    if key[4] != 1 and any(_fits(e, *key[:4]) for e in _REGISTRY.get(name, [])):
        raise ValueError(f"env: decision_interval={key[4]}: policy {name!r} decides at every sample (its "
                         "predictions, observers and delay compensation step one sample per decision); make it "
                         f"for the env with decision_interval=1; available here: {available(env)}")
    raise ValueError(f"name: policy {name!r} does not fit {key[0]} with actuation={key[1]!r}, "
                     f"observation={key[2]!r}, command={key[3]!r}; available: {available(env)}")
