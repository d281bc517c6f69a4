"""The batched engine behind every environment: one object, N plants.

:class:`DriveCore` holds a task's configuration (actuation, observation mode, reward,
sampling period, loads) and advances a :class:`Batch` of N episodes with one set of
array operations. The scalar env is the batch of one; the vector env the batch of N.
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from .physics import inverter as inv
from . import checks, kernels
from .families import FAMILIES
from .physics.params import (H_CONTINUOUS, H_FINITE, V_DC_DEFAULT, ParamsRange, params_range as make_params_range,
                             stack, u_max, with_overrides)
from .physics.plants import PLANTS
from .physics.steady_state import top_speed
from .control import inner as inner_loop
from .tasks import I_MAX, Scenario, Task

ACTUATIONS = ("finite", "continuous")
OBSERVATIONS = ("full", "measured")
REWARDS = ("tracking", "time")
PWM_MODES = ("average", "switched")
RESET_OPTION_KEYS = ("state", "reference", "load", "scenario")
#: Longest RK4 sub-step of the default ``substeps`` [s].
MAX_SUBSTEP = 50e-6
#: The default sub-step is also at most the plant's fastest time constant / 15 (RK4's local
#: error then stays below 1e-8 of the state; at the thesis parameters 50 µs is the tighter rule).
SUBSTEPS_PER_TIME_CONSTANT = 15
#: An explicit ``substeps`` must keep the sub-step within 2 × the fastest time constant (RK4 is
#: stable to 2.78 on the negative real axis and 2.83 on the imaginary one).
RK4_STABLE_STEP = 2.0
#: Largest ``current_noise`` std [A]: the current limit î; noise beyond it drowns the measurement.
CURRENT_NOISE_MAX = I_MAX
EPISODE_ENDS = ("time_limit", "target")
#: Default ``target_dwell`` of ``episode_end="target"``: this share of the task's episode time.
TARGET_DWELL_SHARE = 0.1


def default_target_dwell(task: Task) -> float:
    """The default dwell [s] of ``episode_end="target"``: 10 % of the task's episode time (the
    episode covers the slowest transient of the random starts at the time-optimal bound)."""
    return TARGET_DWELL_SHARE * task.episode_time


@dataclass(frozen=True)
class EnvDescription:
    """What an env is, for the policies, observers, bounds and benchmarks built on it: read it
    as ``env.unwrapped.description`` (frozen; no simulator state).

    Attributes:
        env_id: the registered id. actuation, observation, command: the env's modes.
        params: the plant's parameter dataclass (``qtoc_envs.physics.params``; ``params=``).
        h: sampling period [s]. v_dc: dc-link voltage [V]. u_max: actuation bound û [V] (abstract: û).
        delay: the one-sample computation delay (0 or 1, §3.2.2). decision_interval: samples per action.
        plant, family: the plant (``PLANTS``) and drive family names. is_abstract: an abstract system.
        state_names, reference_names, observation_names: the env's names.
        obs_scale, obs_bound: per observation element, its scale (element = signal / scale) and the
            space's bound (|element| ≤ bound).
        constants: the task's limits and reference range (T_max, i_max, …).
        limits: (signal, soft limit or None, trip limit) per limited signal [SI].
        encoder_step: the quadrature encoder's resolution [electrical rad] (measured mode), else None.
        command_ranges: per command channel of ``command="torque"``, (centre, half-width) in SI units.
        load_torque, friction: the constant load [N m] (abstract: d) and the Coulomb friction [N m].
        params_range: the relative ranges ``params_range=`` draws the plant's parameters from per
            episode (name → (low, high) factors on ``params``; empty without randomisation).
    """

    env_id: str
    actuation: str
    observation: str
    command: str
    params: Any
    h: float
    v_dc: float
    u_max: float
    delay: int
    decision_interval: int
    plant: str
    family: str
    is_abstract: bool
    state_names: tuple[str, ...]
    reference_names: tuple[str, ...]
    observation_names: tuple[str, ...]
    obs_scale: tuple[float, ...]
    obs_bound: tuple[float, ...]
    constants: Mapping[str, float]
    limits: tuple[tuple[str, float | None, float], ...]
    encoder_step: float | None
    command_ranges: Mapping[str, tuple[float, float]]
    load_torque: float
    friction: float
    params_range: Mapping[str, tuple[float, float]]

    def __getstate__(self) -> tuple[dict[str, Any], tuple[str, ...]]:
        # read-only mappings (MappingProxyType) do not pickle: copied as dicts, re-wrapped on load
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        proxied = tuple(k for k, v in state.items() if isinstance(v, MappingProxyType))
        return {k: dict(v) if k in proxied else v for k, v in state.items()}, proxied

    def __setstate__(self, saved: tuple[dict[str, Any], tuple[str, ...]]) -> None:
        state, proxied = saved
        for k, v in state.items():
            object.__setattr__(self, k, MappingProxyType(v) if k in proxied else v)


@dataclass
class Batch:
    """Per-episode arrays of a batch of N: the physical state and the episode's set-up."""

    x: np.ndarray            # (N, n) plant state, SI
    ref: np.ndarray          # (N, r) references, SI
    load: np.ndarray         # (N,) base load torque [N m] (or abstract d)
    step_time: np.ndarray    # (N,) time of the load step [s] (inf: none)
    step_to: np.ndarray      # (N,) load after the step
    band: np.ndarray         # (N, r) target band half-width per controlled quantity
    t: np.ndarray            # (N,) time [s]
    steps: np.ndarray        # (N,) steps taken
    pending: np.ndarray      # (N, a) action waiting for the one-sample delay
    dwell: np.ndarray        # (N,) consecutive samples with every error in its band (episode_end="target")
    potential: np.ndarray    # (N,) the shaping potential Φ of the current state (weighted)
    params: np.ndarray       # (N,) object: the episode's parameter dataclass (``params_range``: its draw)
    kernel: np.ndarray       # (N, k) the episode's plant kernel tuple (``params_range``; else k = 0)
    inner: np.ndarray        # (N, q) the episode's inner-loop parameters (``params_range`` and
                             # ``command="torque"``; else q = 0)
    drawn: np.ndarray        # (N, d) the drawn values of the ``params_range`` names (else d = 0)

    def copy(self) -> "Batch":
        return Batch(**{k: v.copy() for k, v in self.__dict__.items()})


def default_sampling_time(actuation: str) -> float:
    """The default period h [s] of an actuation: 30.725 µs finite, 46.088 µs continuous."""
    return H_FINITE if actuation == "finite" else H_CONTINUOUS


def registered_steps(task: Task) -> int:
    """The samples of the task's episode at h = 30.725 µs (its episode time; the README's table)."""
    return int(round(task.episode_time / H_FINITE))


def episode_steps(task: Task, actuation: str, h: float) -> int:
    """Samples of an episode at period ``h`` [s] that lasts as long as :func:`registered_steps` at
    the actuation's default period (so the default period gives exactly that number)."""
    n = registered_steps(task)
    h0 = default_sampling_time(actuation)
    return n if h == h0 else max(1, int(round(n * h0 / h)))


class _UniformEnds:
    """A stand-in for the generator ``Task.sample`` draws from (its draws are ``rng.random()``,
    mapped to U(lo, hi)): the k-th draw is ``ends[k]``, 0 or 1 (0 past the end), so the sample
    is one corner of the box of its uniform draws; ``calls`` counts the draws."""

    def __init__(self, ends: tuple[float, ...]) -> None:
        self.ends, self.calls = ends, 0

    def random(self) -> float:
        value = self.ends[self.calls] if self.calls < len(self.ends) else 0.0
        self.calls += 1
        return value


class DriveCore:
    """Configuration and batched dynamics of one task.

    Args (all keyword, the env's ``gym.make`` arguments):
        actuation: ``"finite"`` (switching states, or {−û, 0, +û} for abstract systems) or
            ``"continuous"`` (normalised αβ voltage reference, or u/û).
        observation: ``"full"`` or ``"measured"`` (drives only).
        reward: ``"tracking"`` or ``"time"``.
        sampling_time: period h [s] in ``checks.SAMPLING_TIME_RANGE`` (1 µs … 1 ms); default
            30.725 µs (finite) or 46.088 µs (continuous).
        v_dc: dc-link voltage [V] in ``checks.V_DC_RANGE`` (1 V … 10 kV).
        pwm: ``"average"`` (period-average voltage) or ``"switched"`` (centre-aligned PWM
            segments) for continuous drive actuation.
        delay: 0, or 1 for the one-sample computation delay (§3.2.2).
        load_torque: constant load torque T_l [N m] (abstract: disturbance d) added to the
            episode's sampled or scenario load.
        load_step: ``(time [s], torque [N m])``: the load jumps to this value (plus
            ``load_torque``, which offsets every load of the episode).
        friction: Coulomb friction torque magnitude [N m] acting against the speed
            (≈ 0.8 N m in the thesis experiments).
        current_noise: std of Gaussian noise on observed currents [A], at most
            ``CURRENT_NOISE_MAX`` (measured mode).
        substeps: RK4 sub-steps per period (per PWM segment when switched), at most
            ``checks.MAX_SUBSTEPS`` = 1000; default the larger of ⌈h / 50 µs⌉ and
            ⌈15 h / τ⌉ with τ the plant's fastest time constant (``params.fastest_time_constant``),
            i.e. 1 at the default periods and parameters, where one RK4 step already matches
            solve_ivp to < 1e-8 over 1,000 random steps (tests/test_physics.py). An explicit value
            must keep the sub-step ≤ 2τ (RK4's stability), else a ValueError.
        limit_penalty: weight of the limit-excess penalty in the reward.
        episode_time: the episode's duration [s]: the env truncates itself after
            ``max_episode_steps`` = max(1, round(episode_time / h)) plant samples, whatever
            ``decision_interval`` (the trip penalty counts the samples left to it). Default
            (None) the task's: :func:`episode_steps`, :func:`registered_steps` samples at the
            actuation's default h, so another ``sampling_time`` keeps the duration.
        decision_interval: K ≥ 1, plant samples per agent step (the action is held for K
            samples, the rewards of the samples add up; a row stops early when its episode ends).
        episode_end: ``"time_limit"`` (trips terminate, otherwise truncation) or ``"target"``
            (also terminate once every controlled error has stayed in its band for the dwell).
        target_dwell: the dwell [s] of ``episode_end="target"``; default
            :func:`default_target_dwell`; rounded up to whole samples (at least one).
        shaping_gamma: None (default: no shaping) or the agent's discount γ ∈ (0, 1] of the
            potential-based shaping term γΦ(s′) − Φ(s) added to each step's reward (Ng et al.
            1999), Φ = −``shaping_weight``·mean |error|/scale, Φ = 0 at termination.
        shaping_weight: the weight of Φ (default 1.0; only with ``shaping_gamma``).
        params: the plant's parameters: None (the thesis preset, ``Task.make_params``), the
            parameter dataclass of the env's family (``qtoc_envs.physics.params``) or a dict of
            overrides of its fields (SI units, electrical rad; the two-mass ``motor`` a dict of its
            own), validated by :func:`~qtoc_envs.physics.params.with_overrides`. ``v_dc``,
            ``i_max``, ``u_max`` and the abstract limits are the env's settings and task, not
            parameters. Controllers built on the env (``baselines.make``) take these parameters
            as their model unless given a ``model`` of their own.
        command: ``"voltage"`` (the action is the inverter input) or ``"torque"`` (outer-loop
            tasks, :data:`qtoc_envs.control.inner.CASCADE_TASKS`: the action is the inner
            torque (and flux) reference, tracked at every sample by the thesis's inner loop,
            :mod:`qtoc_envs.control.inner`).
        params_range: None (default) or ``{name: (low, high)}``: every reset draws each named
            parameter as its ``params`` value × a factor ~ U(low, high) from the env's generator,
            before the episode's start case (:meth:`draw_params`;
            :func:`~qtoc_envs.physics.params.params_range` validates it, names as
            :func:`~qtoc_envs.physics.params.range_names`, ``"motor.L_q"`` for the two-mass
            motor). The episode's plant (and the inner loop of ``command="torque"``) runs on the
            draw; ``params``, the description and the controllers' default model stay nominal.
            The default ``substeps`` follow the fastest time constant over the ranges' corners.

    A value of the wrong type is a TypeError, one out of range a ValueError, each naming the
    argument (:mod:`qtoc_envs.checks`); ``load_torque``, ``load_step`` and ``friction`` are also
    checked against the load observation's bound here (the full observation's, in either
    observation mode), not only at each reset.
    """

    def __init__(self, task: Task, *, actuation: str = "finite", observation: str = "full",
                 reward: str = "tracking", sampling_time: float | None = None, v_dc: float = 565.0,
                 pwm: str = "average", delay: int = 0, load_torque: float = 0.0,
                 load_step: tuple[float, float] | None = None, friction: float = 0.0,
                 current_noise: float = 0.0, substeps: int | None = None, limit_penalty: float = 1.0,
                 episode_time: float | None = None, decision_interval: int = 1,
                 episode_end: str = "time_limit", target_dwell: float | None = None,
                 command: str = "voltage", shaping_gamma: float | None = None,
                 shaping_weight: float | None = None, params: Any = None, params_range: Any = None) -> None:
        self.task = task
        self.actuation = checks.choice("actuation", actuation, ACTUATIONS)
        self.observation = checks.choice("observation", observation, OBSERVATIONS)
        if task.is_abstract and observation == "measured":
            raise ValueError("observation: 'measured' is for the drive envs; abstract systems are 'full' only")
        self.reward_kind = checks.choice("reward", reward, REWARDS)
        self.pwm = checks.choice("pwm", pwm, PWM_MODES)
        if self.pwm == "switched" and (actuation != "continuous" or task.is_abstract):
            raise ValueError("pwm: 'switched' needs actuation='continuous' on a drive env")
        self.delay = checks.integer("delay", delay, 0, 1)
        default_h = default_sampling_time(actuation)
        self.h = default_h if sampling_time is None else checks.real("sampling_time", sampling_time,
                                                                     *checks.SAMPLING_TIME_RANGE)
        self.v_dc = checks.real("v_dc", v_dc, *checks.V_DC_RANGE)
        self.load_torque = checks.real("load_torque", load_torque)
        if load_step is not None:
            if not isinstance(load_step, (tuple, list)) or len(load_step) != 2:
                raise TypeError(f"load_step: expected (time [s], torque [N m]), got {checks.show(load_step)}")
            load_step = (checks.real("load_step time", load_step[0], 0.0), checks.real("load_step torque", load_step[1]))
        self.load_step = load_step
        self.friction = checks.real("friction", friction, 0.0)
        self.current_noise = checks.real("current_noise", current_noise, 0.0, CURRENT_NOISE_MAX)
        if self.current_noise > 0 and observation != "measured":
            raise ValueError("current_noise: only applies with observation='measured'")
        if not task.has_load and (self.load_torque or load_step or self.friction):
            raise ValueError(f"load_torque/load_step/friction: {task.id} holds its speed and takes no load")
        if self.friction and task.is_abstract:
            raise ValueError("friction: abstract systems take a constant disturbance (load_torque) only")
        self.params = with_overrides(task.make_params(self.actuation, self.v_dc), params)
        self.params_range: ParamsRange | None = make_params_range(self.params, params_range)
        tau = self._fastest_time_constant()
        if substeps is None:
            substeps = max(1, math.ceil(self.h / MAX_SUBSTEP - 1e-9),
                           math.ceil(SUBSTEPS_PER_TIME_CONSTANT * self.h / tau - 1e-9))
            if substeps > checks.MAX_SUBSTEPS:
                which = "params_range" if self.params_range else "params"
                raise ValueError(f"{which}: the plant's fastest time constant {tau:.3g} s needs {substeps} RK4 "
                                 f"sub-steps of h = {self.h:g} s, more than {checks.MAX_SUBSTEPS}; expected a "
                                 f"slower plant or a shorter sampling_time")
        self.substeps = checks.integer("substeps", substeps, 1, checks.MAX_SUBSTEPS)
        if self.h / self.substeps > RK4_STABLE_STEP * tau:
            raise ValueError(f"substeps: {self.substeps} sub-steps of h = {self.h:g} s are "
                             f"{self.h / self.substeps:.3g} s, beyond RK4's stable step {RK4_STABLE_STEP:g} × the "
                             f"plant's fastest time constant {tau:.3g} s; expected substeps ≥ "
                             f"{math.ceil(self.h / (RK4_STABLE_STEP * tau))}")
        self.limit_penalty = checks.real("limit_penalty", limit_penalty, 0.0)
        #: The episode's duration in plant samples (``episode_time``).
        self.max_episode_steps = episode_steps(task, self.actuation, self.h)
        if episode_time is not None:
            t = checks.real("episode_time", episode_time, positive=True,
                            hi=checks.MAX_EPISODE_STEPS * self.h)
            self.max_episode_steps = max(1, int(round(t / self.h)))

        self.decision_interval = checks.integer("decision_interval", decision_interval, 1,
                                                checks.MAX_DECISION_INTERVAL)
        self.episode_end = checks.choice("episode_end", episode_end, EPISODE_ENDS)
        if target_dwell is not None and self.episode_end != "target":
            raise ValueError("target_dwell: only applies with episode_end='target'")
        self.target_dwell = (default_target_dwell(task) if target_dwell is None
                             else checks.real("target_dwell", target_dwell, positive=True,
                                              hi=self.max_episode_steps * self.h))
        #: the dwell in samples (0 without a target end)
        self.dwell_samples = (max(1, math.ceil(self.target_dwell / self.h - 1e-9))
                              if self.episode_end == "target" else 0)
        self.command = checks.choice("command", command, inner_loop.COMMANDS)
        if shaping_gamma is not None:
            shaping_gamma = checks.real("shaping_gamma", shaping_gamma, positive=True)
            if shaping_gamma > 1.0:
                raise ValueError(f"shaping_gamma: expected the agent's discount in (0, 1], got {shaping_gamma!r}")
        elif shaping_weight is not None:
            raise ValueError("shaping_weight: only applies with shaping_gamma (the agent's discount)")
        self.shaping_gamma = shaping_gamma
        self.shaping_weight = 1.0 if shaping_weight is None else checks.real("shaping_weight", shaping_weight, 0.0)
        self.inner_name: str | None = None
        self.inner_params = np.zeros(1)
        self.command_names: tuple[str, ...] = ()
        self.command_ranges: dict[str, tuple[float, float]] = {}
        if self.command == "torque":
            if task.id not in inner_loop.CASCADE_TASKS:
                raise ValueError(f"command: 'torque' needs an outer-loop task, one of {inner_loop.CASCADE_TASKS}; "
                                 f"{task.id} has no inner torque loop to command (use command='voltage')")
            if self.delay:
                raise ValueError("delay: command='torque' runs the inner loop on the sample it acts on; "
                                 "expected delay=0")
            self.inner_name, self.inner_params = inner_loop.inner_loop(task, self.params, self.actuation,
                                                                      self.h, self.v_dc)
            self.command_names = inner_loop.command_names(task)
            self.command_ranges = inner_loop.command_ranges(task)
        self.kernel = self.params.kernel()
        self.plant = PLANTS[task.plant]
        self.state_names = self.plant.state_names
        self.ref_names = tuple(task.controlled)
        self.u_max = u_max(self.v_dc, self.actuation)
        #: Bound [N m] (abstract: of d) of the load, the full observation's load element's in
        #: either observation mode; None for the tasks that take no load.
        self._load_limit = next((o.bound * o.scale for o in task.observe_full if o.source == "load"), None)
        self.load_name = "d" if task.is_abstract else "T_l"
        self._check_constant_loads()
        self._warn_voltage()
        spec = task.observe_full if observation == "full" else task.observe_measured
        self.obs_spec = spec
        self.observation_names = tuple(o.name for o in spec)
        self.obs_scale = np.array([o.scale for o in spec])
        self.obs_bound = np.array([o.bound for o in spec], dtype=np.float32)
        self._ref_index = {n: j for j, n in enumerate(self.ref_names)}
        self.band_floors = self._band_floors(default_h)
        self._limit_soft = [(lim.signal, lim.soft) for lim in task.limits if lim.soft is not None]
        self._limits = [(lim.signal, lim.trip) for lim in task.limits]
        if task.is_abstract:
            self.input_dim = 1
            self.n_actions = 3
        else:
            self.input_dim = 2
            self.n_actions = 8
        #: the agent's action: Discrete(n_actions) (finite voltage command), else a Box of action_dim
        self.discrete_action = self.actuation == "finite" and self.command == "voltage"
        self.action_dim = (1 if self.discrete_action else
                           len(self.command_names) if self.command == "torque" else self.input_dim)
        #: the shape of one action (the scalar env's): () for a switching state, (action_dim,) for a Box
        self._one_action = () if self.discrete_action else (self.action_dim,)
        family = FAMILIES[task.family]
        self._friction_index = (self.state_names.index(family.friction_speed_state) if self.friction else None)
        if self.observation == "measured":
            self._encoder_step = family.encoder_step(self.params)
        self._fused = kernels.StepKernel(self)
        self._check_random_starts()

    def _fastest_time_constant(self) -> float:
        """The plant's fastest time constant τ [s]; with ``params_range`` the least over the corners
        of its box (each plant's τ is monotone in each parameter, so no draw is faster; every draw
        is checked again, :meth:`draw_params`)."""
        if self.params_range is None:
            return self.params.fastest_time_constant
        return min(p.fastest_time_constant for _, p in self.params_range.corners())

    def draw_params(self, rng: np.random.Generator) -> tuple[Any, tuple[float, ...]]:
        """The parameters of a new episode and the drawn values of the ``params_range`` names:
        ``(params, ())`` without a range; else one draw from ``rng``
        (:meth:`~qtoc_envs.physics.params.ParamsRange.draw`), made before the start case."""
        if self.params_range is None:
            return self.params, ()
        params, values = self.params_range.draw(rng)
        tau = params.fastest_time_constant
        if self.h / self.substeps > RK4_STABLE_STEP * tau:
            raise ValueError(f"params_range: the draw {values} has the time constant {tau:.3g} s, beyond RK4's "
                             f"stable step with {self.substeps} sub-steps of h = {self.h:g} s")
        return params, tuple(values.values())

    @property
    def applied_key(self) -> str | None:
        """The step infos' key of the applied plant input: ``"switching_state"`` (finite drive),
        ``"action_index"`` (finite abstract system: the level index of {−û, 0, +û}),
        ``"duty_cycles"`` (continuous drive), None (continuous abstract system: the action is u)."""
        if self.actuation == "finite":
            return "action_index" if self.task.is_abstract else "switching_state"
        return None if self.task.is_abstract else "duty_cycles"

    def signals(self, batch: Batch) -> dict[str, np.ndarray]:
        """The task's signals of ``batch``'s rows, each on its episode's parameters."""
        return self.task.signals(batch.x, self.signal_params(batch.params))

    def signal_params(self, rows: np.ndarray) -> Any:
        """The parameters ``Task.signals`` takes for rows whose parameter dataclasses are ``rows``:
        the env's ``params``, or with ``params_range`` the rows' sets as arrays
        (:func:`~qtoc_envs.physics.params.stack`)."""
        return self.params if self.params_range is None else stack(rows)

    def _warn_voltage(self) -> None:
        """UserWarning when û cannot hold the reference range's most demanding steady point
        (``Task.steady_point``, the steady-state voltage of ``qtoc_envs.physics.steady_state``)."""
        if self.task.steady_point is None:
            return
        extra = abs(self.load_torque) + self.friction + (abs(self.load_step[1]) if self.load_step else 0.0)
        point = self.task.steady_point(self.params, extra)
        need = point.line.voltage(point.omega)
        if need <= self.u_max:
            return
        reach = top_speed(point.line, self.u_max)
        reaches = (f"û reaches ω = {reach:.0f} rad/s there" if math.isfinite(reach)
                   else "û holds no speed ≥ 0 there")
        warnings.warn(f"v_dc = {self.v_dc:g} V: the reference range of {self.task.id} is beyond what û = "
                      f"{self.u_max:.1f} V ({self.actuation}) can reach in steady state: {point.what} needs "
                      f"|v| = {need:.1f} V at ω = {point.omega:.0f} rad/s; {reaches}, and controllers plateau "
                      f"short of such references (v_dc ≥ {self.v_dc * need / self.u_max:.0f} V holds it)",
                      UserWarning, stacklevel=3)

    def _band_floors(self, default_h: float) -> dict[str, float]:
        """Band floor per reference name [SI]: the task's, scaled by (h/h_default)·(v_dc/565 V)
        where it is a per-sample step (``Controlled.per_sample``; the default h and v_dc give the
        task's value exactly)."""
        scale = (self.h / default_h) * (self.v_dc / V_DC_DEFAULT)
        return {n: c.band_floor * scale if c.per_sample else c.band_floor
                for n, c in ((n, self.task.controlled[n]) for n in self.ref_names)}

    def _check_constant_loads(self) -> None:
        """``load_torque``, ``load_step`` and ``friction`` within the load observation's bound (the
        full observation's, with either observation), the
        check every reset makes (:meth:`_validate_rows`), for every draw of the random starts
        (whose loads reach ±``Task.random_load``, offset by ``load_torque``): the default reset
        then works for every seed. A named scenario's own load is checked when it is reset."""
        limit = self._load_limit
        if limit is None:
            return
        given = [n for n, v in (("load_torque", self.load_torque), ("friction", self.friction)) if v] or ["load_torque"]
        drawn = self.task.random_load
        base = abs(self.load_torque) + self.friction + drawn
        if base > limit:
            what = f" + the random starts' largest |{self.load_name}| {drawn:.6g}" if drawn else ""
            raise ValueError(f"{' + '.join(given)}: |load_torque| + friction{what} = {base:.6g} exceeds the load "
                             f"observation's bound ±{limit:.6g}")
        if self.load_step is not None:
            after = abs(self.load_step[1] + self.load_torque) + self.friction
            if after > limit:
                raise ValueError(f"load_step: |torque + load_torque| + friction = {after:.6g} exceeds the load "
                                 f"observation's bound ±{limit:.6g}")

    def _check_random_starts(self) -> None:
        """Every random start (``Task.sample``: a reset without a scenario or state) passes the
        reset's checks (:meth:`reset_rows`: states within the trip limits) on ``params``, or with
        ``params_range`` (whose draws are the only plants simulated) on every corner of its box,
        so the default reset works for every seed: the starts
        depend on the plant (the abstract two-mass system's steady state x_0 = σ x_3, the induction
        motor magnetised to its flux), and each start's signals are largest at a corner of the box
        of its uniform draws, so those corners are reset on a scratch batch."""
        if self.params_range is None:
            sets = [("params", [(self.params, ())])]
        else:
            sets = [("params_range", [(params, tuple(values.values())) for params, values in
                                      (self.params_range.apply(c) for c, _ in self.params_range.corners())])]
        counter = _UniformEnds(())
        self.task.sample(counter, self.params)
        ends = list(itertools.product((0.0, 1.0), repeat=counter.calls))
        for name, draws in sets:
            starts = [(self.task.sample(_UniformEnds(e), params), (params, drawn))
                      for params, drawn in draws for e in ends]
            try:
                self.reset_rows(self.new_batch(len(starts)), np.arange(len(starts)),
                                [sc for sc, _ in starts], [draw for _, draw in starts])
            except ValueError as exc:
                raise ValueError(f"{name}: some random starts of {self.task.id} on these parameters (the default "
                                 f"reset: {self.task.random_description}) fail the reset's check of the start "
                                 f"({str(exc).partition(': ')[2]}), so the default reset would fail on some seeds; "
                                 f"expected parameters on which every random start is within the limits") from None

    # ------------------------------------------------------------------ batches and resets
    def new_batch(self, n: int) -> Batch:
        r = len(self.ref_names)
        return Batch(x=np.zeros((n, self.plant.n_state)), ref=np.zeros((n, r)), load=np.zeros(n),
                     step_time=np.full(n, np.inf), step_to=np.zeros(n), band=np.ones((n, r)),
                     t=np.zeros(n), steps=np.zeros(n, dtype=np.int64),
                     pending=self._zero_action(n), dwell=np.zeros(n, dtype=np.int64), potential=np.zeros(n),
                     params=np.full(n, self.params, dtype=object), **self._row_parameters(n, self.params, ()))

    def _row_parameters(self, n: int, params: Any, drawn: tuple[float, ...]) -> dict[str, np.ndarray]:
        """The ``kernel``, ``inner`` and ``drawn`` arrays of n rows of ``params`` (width 0 without
        ``params_range``, where the compiled step takes the env's own kernel tuple)."""
        if self.params_range is None:
            return {"kernel": np.zeros((n, 0)), "inner": np.zeros((n, 0)), "drawn": np.zeros((n, 0))}
        inner = (inner_loop.inner_loop(self.task, params, self.actuation, self.h, self.v_dc)[1]
                 if self.command == "torque" else np.zeros(0))
        if not drawn:                             # a new batch: the nominal values
            drawn = tuple(self.params_range.apply([1.0] * len(self.params_range.names))[1].values())
        return {"kernel": np.tile(np.array(params.kernel(), dtype=np.float64), (n, 1)),
                "inner": np.tile(inner, (n, 1)), "drawn": np.tile(np.array(drawn, dtype=np.float64), (n, 1))}

    def _zero_action(self, n: int) -> np.ndarray:
        if self.actuation == "finite":
            return np.full((n, 1), 0 if not self.task.is_abstract else 1, dtype=np.float64)
        return np.zeros((n, self.input_dim))

    def episode_start(self, rng: np.random.Generator, options: dict | None) -> tuple[Scenario, tuple]:
        """A new episode's (start case, (parameters, drawn values)): :meth:`draw_params`, then
        :meth:`scenario_for` on those parameters, both from ``rng``."""
        draw = self.draw_params(rng)
        return self.scenario_for(rng, options, draw[0]), draw

    def scenario_for(self, rng: np.random.Generator, options: dict | None, params: Any = None) -> Scenario:
        """The episode's starting case: a named scenario or a random sample (the task's sampler on
        ``params``, default the env's), then overrides."""
        params = self.params if params is None else params
        if not options and isinstance(options, (dict, type(None))):
            return self.task.sample(rng, params)            # the common (autoreset) case
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise TypeError(f"options: expected a dict, got {type(options).__name__} {checks.show(options)}")
        for key in options:
            if key not in RESET_OPTION_KEYS:
                raise ValueError(f"options: unknown key {checks.show(key)}; expected some of {RESET_OPTION_KEYS}")
        name = options.get("scenario")
        if name is not None:
            names = tuple(self.task.scenarios)
            if not isinstance(name, str):
                raise TypeError(f"scenario: expected a scenario name, one of {names}, got "
                                f"{type(name).__name__} {checks.show(name)}")
            if name not in self.task.scenarios:
                raise ValueError(f"scenario: unknown {name!r}; {self.task.id} has {names}")
            base = self.task.scenarios[name]
        else:
            base = self.task.sample(rng, params)
        state = base.state_on(params)
        if "state" in options:
            state = self._names("state", options["state"], self.state_names)
        reference = dict(base.reference)
        if "reference" in options:
            reference.update(self._names("reference", options["reference"], self.ref_names))
        load, load_step = base.load, base.load_step
        if "load" in options:
            if not self.task.has_load:
                raise ValueError(f"load: {self.task.id} holds its speed and takes no load")
            lo = self._names("load", options["load"], (self.load_name, "step_time", "step_to"))
            if "step_time" in lo:
                checks.real("load['step_time']", lo["step_time"], 0.0)
            load = lo.get(self.load_name, load)
            if "step_time" in lo or "step_to" in lo:
                load_step = (lo.get("step_time", 0.0), lo.get("step_to", load))
        return Scenario(state, reference, load, load_step)

    @staticmethod
    def _names(what: str, given, allowed: tuple[str, ...]) -> dict[str, float]:
        if not isinstance(given, dict):
            raise TypeError(f"{what}: expected a dict with keys from {allowed}, got {checks.show(given)}")
        out = {}
        for key, value in given.items():
            if key not in allowed:
                raise ValueError(f"{what}: unknown name {checks.show(key)}; expected some of {allowed}")
            out[key] = checks.real(f"{what}[{key!r}]", value)
        return out

    def reset_rows(self, batch: Batch, rows: np.ndarray, scenarios: list[Scenario],
                   draws: list[tuple] | None = None) -> dict[str, np.ndarray]:
        """Start the episodes ``rows`` of ``batch`` from ``scenarios`` (one per row) on ``draws``
        (one :meth:`draw_params` result per row; None: the env's ``params``); returns the signals
        of those rows' starting states.

        The rows are filled together, then checked and given their target bands (one signal
        evaluation for all of them).
        """
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        complete = self.task.extras.get("complete_state")
        state_index = {name: j for j, name in enumerate(self.state_names)}
        xs, refs, loads, step_times, step_tos = [], [], [], [], []
        if draws is None:
            draws = [(self.params, ())] * len(scenarios)
        for sc, (params, _) in zip(scenarios, draws):
            state = sc.state if complete is None else complete(dict(sc.state), params)
            x = [0.0] * self.plant.n_state
            for name, value in state.items():
                x[state_index[name]] = value
            ref = [0.0] * len(self.ref_names)
            for name, value in sc.reference.items():
                ref[self._ref_index[name]] = value
            load = sc.load + self.load_torque
            step = sc.load_step if sc.load_step is not None else self.load_step
            xs.append(x)
            refs.append(ref)
            loads.append(load)
            step_times.append(np.inf if step is None else step[0])
            step_tos.append(load if step is None else step[1] + self.load_torque)
        if len(scenarios) != len(rows) or len(draws) != len(rows):
            raise ValueError(f"scenarios, draws: expected one per row ({len(rows)}), got {len(scenarios)}, {len(draws)}")
        n = len(rows)
        x = np.array(xs, dtype=np.float64).reshape(n, self.plant.n_state)
        ref = np.array(refs, dtype=np.float64).reshape(n, len(self.ref_names))
        load = np.array(loads, dtype=np.float64)
        step_to = np.array(step_tos, dtype=np.float64)
        row_params = np.empty(n, dtype=object)
        row_params[:] = [params for params, _ in draws]
        sig = self.task.signals(x, self.signal_params(row_params))
        self._validate_rows(ref, load, step_to, sig)
        band = np.empty_like(ref)
        for name, j in self._ref_index.items():
            c = self.task.controlled[name]
            band[:, j] = np.maximum(0.02 * np.abs(ref[:, j] - sig[c.signal]), self.band_floors[name])
        per_row = ([] if self.params_range is None
                   else [self._row_parameters(1, params, drawn) for params, drawn in draws])
        batch.x[rows] = x                      # checked: now change the batch
        batch.ref[rows] = ref
        batch.load[rows] = load
        batch.step_time[rows] = step_times
        batch.step_to[rows] = step_to
        batch.t[rows] = 0.0
        batch.steps[rows] = 0
        batch.pending[rows] = self._zero_action(1)[0]
        batch.band[rows] = band
        batch.params[rows] = row_params
        for k, arrays in zip(rows, per_row):
            for key, value in arrays.items():
                getattr(batch, key)[k] = value[0]
        view = Batch(**{k: v[rows] for k, v in batch.__dict__.items()})
        batch.dwell[rows] = self.in_band(view, sig).astype(np.int64)     # the start sample counts
        batch.potential[rows] = self.shaping_weight * self.potential(view, sig)
        return sig

    def _validate_rows(self, ref: np.ndarray, load: np.ndarray, step_to: np.ndarray, sig: dict) -> None:
        """Starting states within the trip limits (and finite), references and loads within the
        observation bounds; ``ref`` (N, r), ``load`` and ``step_to`` (N,) of the rows to start."""
        for name, trip in self._limits:
            bad = np.flatnonzero(~(np.abs(sig[name]) <= trip))
            if len(bad):
                raise ValueError(f"state: {name} = {sig[name][bad[0]]:.6g} is beyond its trip limit ±{trip:.6g}")
        for o in self.obs_spec:
            if o.source.startswith("ref:"):
                limit = o.bound * o.scale
                value = ref[:, self._ref_index[o.source[4:]]]
                bad = np.flatnonzero(np.abs(value) > limit)
                if len(bad):
                    raise ValueError(f"reference: {o.source[4:]} = {value[bad[0]]:.6g} exceeds ±{limit:.6g}")
        if self._load_limit is not None:
            worst = np.maximum(np.abs(load), np.abs(step_to)) + self.friction
            bad = np.flatnonzero(~(worst <= self._load_limit))
            if len(bad):
                raise ValueError(f"load: |{self.load_name}| = {worst[bad[0]]:.6g} exceeds ±{self._load_limit:.6g}")

    # ------------------------------------------------------------------ actions
    def action_shape(self, n: int | None) -> tuple[int, ...]:
        """The shape of the scalar env's action (``n`` None: () for a switching state, (m,) for
        a Box) or of a vector env's ``n`` actions ((n,) or (n, m)): the action space's shape."""
        return self._one_action if n is None else (n,) + self._one_action

    def check_actions(self, action, n: int, scalar: bool = False) -> np.ndarray:
        """Validate a batch of actions; returns (N, 1) state indices or (N, m) floats.

        Anything outside the action space is a ValueError naming ``action``: besides wrong
        values, any other shape than the space's (:meth:`action_shape`; ``scalar``: the scalar
        env's, else ``n`` sub-envs'), also one of the right size (a transposed batch), bools,
        strings, complex and object arrays, and masked arrays (whose mask would be ignored).
        Integral floats are accepted as state indices.
        """
        if isinstance(action, np.ma.MaskedArray):
            raise ValueError(f"action: expected a plain number or array, got a masked array {checks.show(action)}")
        a = np.asarray(action)
        shape = self.action_shape(None if scalar else n)
        if self.discrete_action:
            if a.dtype.kind not in "iu" and not (a.dtype.kind == "f" and np.all(np.isfinite(a))
                                                 and np.all(a == np.round(a))):
                raise ValueError(f"action: expected integer switching-state indices in [0, {self.n_actions}), "
                                 f"got {checks.show(action)}")
            if a.shape != shape:
                what = "one integer" if scalar else f"{n} integer(s) of shape {shape}"
                raise ValueError(f"action: expected {what} in [0, {self.n_actions}), got shape {a.shape}")
            a = a.reshape(n, 1).astype(np.float64)
            if np.any(a < 0) or np.any(a >= self.n_actions):
                raise ValueError(f"action: expected integers in [0, {self.n_actions}), got {checks.show(action)}")
            return a
        if a.dtype.kind not in "iuf":
            raise ValueError(f"action: expected a float array of shape ({self.action_dim},), got "
                             f"{a.dtype} {checks.show(action)}")
        if a.shape != shape:
            what = "" if scalar else f" per env, i.e. {shape}"
            raise ValueError(f"action: expected shape ({self.action_dim},){what}, got {a.shape}")
        a = a.reshape(n, self.action_dim).astype(np.float64)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action: expected finite values in [-1, 1], got {checks.show(action)}")
        if np.any(np.abs(a) > 1.0 + 1e-6):
            raise ValueError(f"action: expected values in [-1, 1] (the Box), got {checks.show(action)}")
        return np.clip(a, -1.0, 1.0)

    def inputs(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray]:
        """Plant inputs of validated actions.

        Returns (u (N, m) or (N, S, m), fractions or None, duty (N, 3) or None,
        period-average input (N, m)).
        """
        n = a.shape[0]
        if self.task.is_abstract:
            u = (a - 1.0) * self.u_max if self.actuation == "finite" else a * self.u_max
            return u, None, None, u
        if self.actuation == "finite":
            u = self.v_dc * inv.VECTORS[a[:, 0].astype(np.int64)]
            return u, None, None, u
        v_ref = a * (2.0 * self.v_dc / 3.0)
        duty = inv.svm_duty_cycles(v_ref, self.v_dc)
        mean = inv.duty_voltage(duty, self.v_dc)
        if self.pwm == "average":
            return mean, None, duty, mean
        frac, seg = inv.pwm_segments(duty, self.v_dc)
        del n
        return seg, frac, duty, mean

    def load_now(self, batch: Batch) -> np.ndarray:
        """Load torque over the coming period [N m]: base/step plus friction at the current speed."""
        d = np.where(batch.t >= batch.step_time - 1e-12, batch.step_to, batch.load)
        if self._friction_index is not None:
            d = d + self.friction * np.sign(batch.x[:, self._friction_index])
        return d

    # ------------------------------------------------------------------ stepping
    def step(self, batch: Batch, a: np.ndarray, rng: np.random.Generator | None = None) -> dict:
        """Advance every row by one agent step (``decision_interval`` periods) with validated
        actions ``a``; updates ``batch``.

        Returns a dict of arrays: obs, reward (summed over the samples), terminated (trip,
        blow-up or target reached), blowup, tripped (index of the limit that tripped or −1),
        applied (the applied action), u (period-average input), duty (or None), load (the load
        over the period), reached (the target's dwell completed), samples (periods taken),
        potential (Φ at the last sample); per-period entries are of the last period. Runs the compiled kernel
        (:mod:`qtoc_envs.kernels`); :meth:`step_numpy` is the same step in NumPy.
        """
        obs, out = self.step_raw(batch, np.asarray(a).reshape(self.action_shape(batch.x.shape[0])), rng)
        f = self._fused
        return {"obs": obs.copy(), "reward": out[:, kernels.REWARD].copy(),
                "terminated": out[:, kernels.TERMINATED] > 0, "blowup": out[:, kernels.BLOWUP] > 0,
                "tripped": out[:, kernels.TRIPPED].astype(np.int64),
                "applied": out[:, f.applied0:].copy(), "u": out[:, kernels.U0:f.duty0].copy(),
                "duty": out[:, f.duty0:f.applied0].copy() if f.mode in (kernels.SVM_AVERAGE, kernels.SVM_SWITCHED)
                else None, "load": out[:, kernels.LOAD_PERIOD].copy(), "reached": out[:, kernels.REACHED] > 0,
                "samples": out[:, kernels.SAMPLES].astype(np.int64), "potential": out[:, kernels.POTENTIAL].copy()}

    def step_raw(self, batch: Batch, action, rng=None, scalar: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The fast step: raw ``action`` (N actions of the shape :meth:`action_shape` gives, checked
        here; ``scalar``: the scalar env's one action, N = 1) → (obs (N, k) float32, out (N,
        width)), both work buffers overwritten by the next call of this batch size.

        ``out`` columns: ``kernels.REWARD, TERMINATED, BLOWUP, TRIPPED, IN_BAND, LOAD_PERIOD,
        LOAD_AFTER``, then the period-average input, duty cycles (drives) and the applied
        action (see :class:`kernels.StepKernel`). ``rng``: a Generator, or one per row (None:
        no noise on that row), for the current noise of the measured mode.
        """
        f = self._fused
        n = batch.x.shape[0]
        a, noise, obs, out = f.work(n)
        t = type(action)
        if (t is int or t is np.int64) and scalar and self.discrete_action and 0 <= action < self.n_actions:
            a[0, 0] = action
        elif (t is np.ndarray or t is list or t is tuple) and \
                (arr := np.asarray(action)).dtype.kind in "iuf" and \
                arr.shape == (self._one_action if scalar else (n,) + self._one_action):
            a.reshape(-1)[:] = arr.reshape(-1)         # values: checked by the kernel
        else:
            a.reshape(-1)[:] = self.check_actions(action, n, scalar).reshape(-1)
        if f.noisy and rng is not None:
            if isinstance(rng, np.random.Generator):
                noise[:] = rng.normal(0.0, self.current_noise, size=(n, 2))
            else:
                for k, g in enumerate(rng):
                    noise[k] = 0.0 if g is None else g.normal(0.0, self.current_noise, size=(1, 2))[0]
        elif f.noisy:
            noise[:] = 0.0
        if f.run(batch, a, noise, obs, out):
            self.check_actions(action, n, scalar)
            raise ValueError(f"action: invalid {checks.show(action)}")
        if self.shaping_gamma is not None:
            out[:, kernels.REWARD] += self.shape(batch, out[:, kernels.POTENTIAL], out[:, kernels.TERMINATED] > 0)
        return obs, out

    def shape(self, batch: Batch, phi: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """The potential-based shaping term F = γΦ(s′) − Φ(s) per row (Ng et al. 1999) for the
        step that ended in potentials ``phi`` (unweighted, :meth:`potential`); Φ(s′) = 0 when the
        episode terminated (the absorbing state), not on truncation. Updates ``batch.potential``."""
        new = self.shaping_weight * phi
        f = self.shaping_gamma * np.where(terminated, 0.0, new) - batch.potential
        batch.potential[:] = new
        return f

    def step_numpy(self, batch: Batch, a: np.ndarray, rng: np.random.Generator | None = None) -> dict:
        """:meth:`step` in readable NumPy: the reference the compiled kernel is tested against.

        One agent step = ``decision_interval`` samples of :meth:`sample_numpy` with the
        action held; a row whose episode ends (trip, blow-up, target, sample budget) stops.
        """
        n = batch.x.shape[0]
        active = np.ones(n, dtype=bool)
        total = np.zeros(n)
        samples = np.zeros(n, dtype=np.int64)
        res = None
        for _ in range(self.decision_interval):
            rows = np.flatnonzero(active)
            view = Batch(**{k: v[rows] for k, v in batch.__dict__.items()})
            r = self.sample_numpy(view, a[rows])
            for k, v in view.__dict__.items():
                getattr(batch, k)[rows] = v
            if res is None:
                res = {k: np.zeros((n,) + np.shape(v)[1:], dtype=np.asarray(v).dtype)
                       for k, v in r.items() if v is not None}
                res["duty"] = None if r["duty"] is None else res["duty"]
            for k, v in r.items():
                if v is not None:
                    res[k][rows] = v
            total[rows] += r["reward"]
            samples[rows] += 1
            ended = r["terminated"] | r["reached"] | (view.steps >= self.max_episode_steps)
            active[rows[ended]] = False
            if not active.any():
                break
        reward = np.nan_to_num(total, nan=-1e6, posinf=-1e6, neginf=-1e6)
        sig = self.signals(batch)
        obs = self.observe(batch, sig, rng)
        terminated = res["terminated"] | res["reached"]
        phi = self.potential(batch, sig)
        if self.shaping_gamma is not None:
            reward = reward + self.shape(batch, phi, terminated)
        return {"obs": obs, "reward": reward, "terminated": terminated,
                "blowup": res["blowup"], "tripped": res["tripped"], "applied": res["applied"],
                "u": res["u"], "duty": res["duty"], "load": res["load"], "reached": res["reached"],
                "samples": samples, "potential": phi}

    def sample_numpy(self, batch: Batch, a: np.ndarray) -> dict:
        """One plant sample of every row of ``batch`` with validated actions ``a``."""
        if self.command == "torque":
            applied = self.inner_inputs(batch.x, a, batch)
        elif self.delay:
            applied = batch.pending
            batch.pending = a.copy()
        else:
            applied = a
        u, frac, duty, mean = self.inputs(applied)
        d = self.load_now(batch)
        if self.params_range is None:
            x_new = self.plant.integrate(batch.x, u, d, self.kernel, self.h, self.substeps, frac)
        else:                                     # each row on its episode's parameters
            x_new = np.concatenate([self.plant.integrate(
                batch.x[r:r + 1], u[r:r + 1], d[r:r + 1], batch.params[r].kernel(), self.h, self.substeps,
                None if frac is None else frac[r:r + 1]) for r in range(batch.x.shape[0])])
        blowup = ~np.all(np.isfinite(x_new), axis=1)
        if np.any(blowup):
            x_new[blowup] = np.nan_to_num(x_new[blowup], nan=0.0, posinf=1e300, neginf=-1e300)
        batch.x = x_new
        batch.t = batch.t + self.h
        batch.steps = batch.steps + 1
        sig = self.signals(batch)
        tripped = np.full(batch.x.shape[0], -1)
        for k, (name, trip) in enumerate(self._limits):
            tripped = np.where((tripped < 0) & (np.abs(sig[name]) > trip), k, tripped)
        terminated = blowup | (tripped >= 0)
        reward = self.reward(batch, sig, terminated)
        inside = self.in_band(batch, sig)
        if self.episode_end == "target":
            batch.dwell = np.where(inside, batch.dwell + 1, 0)
            reached = ~terminated & (batch.dwell >= self.dwell_samples)
        else:
            reached = np.zeros(batch.x.shape[0], dtype=bool)
        return {"reward": reward, "terminated": terminated, "blowup": blowup, "tripped": tripped,
                "applied": applied, "u": mean, "duty": duty, "load": d, "reached": reached}

    def inner_inputs(self, x: np.ndarray, commands: np.ndarray, batch: Batch | None = None) -> np.ndarray:
        """``command="torque"``: the inner loop's plant inputs (N, 1) switching states or (N, 2)
        normalised voltages for the states ``x`` (N, n) and commands (N, c) in [−1, 1]; with
        ``params_range``, on each row's parameters (of ``batch``, whose rows ``x`` are)."""
        row = inner_loop.INNER_ROWS[self.inner_name]
        out = np.zeros((x.shape[0], 1 if self.actuation == "finite" else self.input_dim))
        per_row = self.params_range is not None and batch is not None
        for r in range(x.shape[0]):
            kernel, inner = ((batch.params[r].kernel(), np.ascontiguousarray(batch.inner[r])) if per_row
                             else (self.kernel, self.inner_params))
            row(np.ascontiguousarray(x[r]), np.ascontiguousarray(commands[r], dtype=np.float64), kernel,
                inner, out[r])
        return out

    def potential(self, batch: Batch, sig: dict) -> np.ndarray:
        """Φ per row: −mean |error|/scale over the controlled quantities (the tracking reward
        without its limit terms), the potential of ``shaping``."""
        scales = np.array([self.task.controlled[n].scale for n in self.ref_names])
        phi = -np.mean(np.abs(self.errors(batch, sig)) / scales, axis=1)
        return np.nan_to_num(phi, nan=-1e6, posinf=-1e6, neginf=-1e6)

    def errors(self, batch: Batch, sig: dict) -> np.ndarray:
        """(N, r) control errors signal − reference, SI."""
        return np.stack([sig[self.task.controlled[n].signal] - batch.ref[:, j]
                         for j, n in enumerate(self.ref_names)], axis=1)

    def in_band(self, batch: Batch, sig: dict) -> np.ndarray:
        return np.all(np.abs(self.errors(batch, sig)) <= batch.band, axis=1)

    def reward(self, batch: Batch, sig: dict, terminated: np.ndarray) -> np.ndarray:
        """Reward per row; see the env docstring's Rewards section."""
        if self.reward_kind == "tracking":
            scales = np.array([self.task.controlled[n].scale for n in self.ref_names])
            r = -np.mean(np.abs(self.errors(batch, sig)) / scales, axis=1)
        else:
            r = -(~self.in_band(batch, sig)).astype(np.float64)
        for name, soft in self._limit_soft:
            r = r - self.limit_penalty * np.maximum(np.abs(sig[name]) / soft - 1.0, 0.0)
        remaining = np.maximum(self.max_episode_steps - batch.steps, 0)
        r = np.where(terminated, r - remaining, r)
        return np.nan_to_num(r, nan=-1e6, posinf=-1e6, neginf=-1e6)

    def observe(self, batch: Batch, sig: dict | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
        """(N, k) float32 normalised observation, inside the declared bounds."""
        if sig is None:
            sig = self.signals(batch)
        if self.observation == "measured":
            theta = sig["theta"]
            q = np.floor(theta / self._encoder_step) * self._encoder_step
            sig = dict(sig, cos_theta=np.cos(q), sin_theta=np.sin(q), theta_encoder=q)
            if self.current_noise > 0 and rng is not None:
                noise = rng.normal(0.0, self.current_noise, size=(batch.x.shape[0], 2))
                sig = dict(sig, i_alpha=sig["i_alpha"] + noise[:, 0], i_beta=sig["i_beta"] + noise[:, 1])
        cols = []
        load = None
        for o in self.obs_spec:
            if o.source.startswith("ref:"):
                cols.append(batch.ref[:, self._ref_index[o.source[4:]]])
            elif o.source == "load":
                if load is None:
                    load = self.load_now(batch)
                cols.append(load)
            else:
                cols.append(sig[o.source])
        obs = np.stack(cols, axis=1) / self.obs_scale
        obs = np.nan_to_num(obs, nan=0.0, posinf=1e3, neginf=-1e3)
        return np.clip(obs, -self.obs_bound, self.obs_bound).astype(np.float32)

    # ------------------------------------------------------------------ helpers for policies
    def description(self) -> EnvDescription:
        """The env's :class:`EnvDescription` (a new frozen record; cheap)."""
        task = self.task
        return EnvDescription(
            task.id, self.actuation, self.observation, self.command, self.params, self.h, self.v_dc,
            self.u_max, self.delay, self.decision_interval, task.plant, task.family, task.is_abstract,
            tuple(self.state_names), tuple(self.ref_names), tuple(self.observation_names),
            tuple(float(v) for v in self.obs_scale), tuple(float(v) for v in self.obs_bound),
            MappingProxyType(dict(task.constants)),
            tuple((lim.signal, lim.soft, lim.trip) for lim in task.limits),
            getattr(self, "_encoder_step", None), MappingProxyType(dict(self.command_ranges)),
            self.load_torque, self.friction,
            MappingProxyType({} if self.params_range is None else dict(zip(
                self.params_range.names, zip(self.params_range.low, self.params_range.high)))))

    def decode_observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Observation (k,) or (N, k) → dict of SI values keyed by observation name."""
        o = np.asarray(obs, dtype=np.float64) * self.obs_scale
        return {name: o[..., j] for j, name in enumerate(self.observation_names)}
