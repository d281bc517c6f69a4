"""Benchmark suites: the cases every policy is run on.

* ``thesis``: every env's named thesis scenarios (``Task.scenarios``: the step of the
  thesis figure and, where the task has one, the load step), for each actuation.
* ``random``: N seeded cases per env (default 50): the env's own random reset
  (``Task.sample``) with seeds ``seed, seed + 1, …``; the same seeds for every policy
  and actuation.

Case duration. A thesis case runs for the task's episode time (``Task.episode_time``,
seconds, the same for both actuations: more steps at the finite-set h = 30.725 µs than at
the continuous h = 46.088 µs), except the load-step scenarios, which end
``LOAD_STEP_WINDOW`` after the load step: the drive starts at its target and the
interest is the dip and the recovery (the time-optimal recovery takes < 1 ms for the
PMSM, ≈ 5 ms for the IM speed DI). A random case runs ``RANDOM_DURATION_FACTOR`` times
the episode time; the episode times cover the slowest random start at the optimum (a PMSM
speed reversal ±2π·150 rad/s against a 2.4 N m load needs 0.75 s of its 0.8 s; an IM
reversal ±2π·50 against 1.5 N m 1.05 s of its 1.1 s). ``max_time`` caps
every case (used by the tests and for quick looks; it changes the results, so the runner
records it).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from qtoc_envs import checks
from qtoc_envs.tasks import TASKS

SUITES = ("thesis", "random")
ACTUATIONS = ("finite", "continuous")
#: Time a load-step case runs after the load step [s].
LOAD_STEP_WINDOW = 0.1
#: Random cases run this many episode times (see the module docstring).
RANDOM_DURATION_FACTOR = 1.0
DEFAULT_CASES = 50
#: Random cases per env and actuation at most (``n_random``; the leaderboard's test-seed range
#: ``TEST_SEED`` … ``TEST_SEED + MAX_CASES − 1``): a billion would only fill the memory.
MAX_CASES = 10_000


@dataclass(frozen=True)
class Case:
    """One starting case: env, actuation, scenario name or seed, and the duration [s]."""

    env_id: str
    actuation: str
    suite: str
    name: str                      # the scenario name ("step", "load_step") or "seed<k>"
    scenario: str | None           # the reset option, or None for a random reset
    seed: int
    duration: float

    def __post_init__(self) -> None:
        checks.real("duration", self.duration, positive=True)

    @property
    def key(self) -> str:
        return f"{self.env_id}|{self.actuation}|{self.name}"

    def reset_kwargs(self) -> dict:
        return {"seed": self.seed, "options": None if self.scenario is None else {"scenario": self.scenario}}

    def as_dict(self) -> dict:
        return asdict(self)


def resolve_env(name: str) -> str:
    """``PMSMSpeed``, ``PMSMSpeed-v0`` or ``qtoc/PMSMSpeed-v0`` → the registered id."""
    for env_id in TASKS:
        short = env_id.split("/")[1]
        if name in (env_id, short, short.split("-")[0]):
            return env_id
    raise ValueError(f"--env: unknown {name!r}; expected one of {[e.split('/')[1] for e in TASKS]}")


def _duration(task, scenario_name: str | None, max_time: float | None) -> float:
    d = task.episode_time if scenario_name is not None else RANDOM_DURATION_FACTOR * task.episode_time
    if scenario_name is not None:
        sc = task.scenarios[scenario_name]
        if sc.load_step is not None:
            d = min(d, sc.load_step[0] + LOAD_STEP_WINDOW)
    return d if max_time is None else min(d, max_time)


def cases(suite: str, envs: list[str] | None = None, actuations: list[str] | None = None,
          n_random: int = DEFAULT_CASES, seed: int = 0, max_time: float | None = None) -> list[Case]:
    """The cases of ``suite`` for the given env names (a list, all by default; :func:`resolve_env`)
    and actuations (a list of :data:`ACTUATIONS`, both by default): ``n_random`` (1 … :data:`MAX_CASES`) random
    cases from ``seed`` (a non-negative integer), each at most ``max_time`` [s] long.

    Raises:
        ValueError / TypeError: naming the argument (a single name for a list of them, an
            unknown name, a seed, count or time out of range).
    """
    if suite not in SUITES:
        raise ValueError(f"suite: expected one of {SUITES}, got {suite!r}")
    for arg, value, what in (("envs", envs, "env names"), ("actuations", actuations, "actuations")):
        if isinstance(value, str):
            raise TypeError(f"{arg}: expected a list of {what}, got str {value!r}")
    n_random = checks.integer("n_random", n_random, 1, MAX_CASES)
    seed = checks.integer("seed", seed, 0, 2 ** 63 - 1)
    if max_time is not None and not (checks.is_number(max_time) and math.isfinite(max_time)
                                     and max_time > 0):
        raise ValueError(f"max_time: expected a positive number of seconds, got {max_time!r}")
    env_ids = list(TASKS) if not envs else [resolve_env(e) for e in envs]
    acts = list(ACTUATIONS) if not actuations else list(actuations)
    for a in acts:
        if a not in ACTUATIONS:
            raise ValueError(f"actuation: expected one of {ACTUATIONS}, got {a!r}")
    out = []
    for env_id in env_ids:
        task = TASKS[env_id]
        for act in acts:
            if suite == "thesis":
                for name in task.scenarios:
                    out.append(Case(env_id, act, suite, name, name, seed, _duration(task, name, max_time)))
            else:
                for k in range(n_random):
                    out.append(Case(env_id, act, suite, f"seed{seed + k}", None, seed + k,
                                    _duration(task, None, max_time)))
    return out
