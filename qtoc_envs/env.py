"""The Gymnasium environment: one class over the task table, a thin subclass per id.

Each registered id (``qtoc/PMSMSpeed-v0`` …) is a subclass of :class:`DriveEnv` whose
docstring is generated from its :class:`~qtoc_envs.tasks.Task` row (Gymnasium's Markdown
sections). The physics is the batch-of-one case of :class:`~qtoc_envs.core.DriveCore`.
"""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import checks, kernels
from .control import inner as inner_loop
from .core import DriveCore, EnvDescription, default_target_dwell, registered_steps
from .families import FAMILIES
from .physics.params import H_CONTINUOUS, H_FINITE
from .physics.plants import PLANTS
from .tasks import TASKS, Task


def single_spaces(core: DriveCore) -> tuple[spaces.Box, spaces.Space]:
    """Observation and action space of one episode of ``core`` (the scalar env's spaces)."""
    obs = spaces.Box(-core.obs_bound, core.obs_bound, dtype=np.float32)
    if core.discrete_action:
        return obs, spaces.Discrete(core.n_actions)
    return obs, spaces.Box(-1.0, 1.0, shape=(core.action_dim,), dtype=np.float32)


class _CoreView:
    """A read-only attribute of an env that reads its core's (``attr``): the env's settings are
    fixed when it is built, so an assignment is an AttributeError naming the attribute."""

    def __init__(self, attr: str) -> None:
        self.attr = attr

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, env: Any, owner: type | None = None) -> Any:
        return self if env is None else getattr(env.core, self.attr)

    def __set__(self, env: Any, value: Any) -> None:
        raise AttributeError(f"{self.name}: read-only, fixed when the env is built; make another env "
                             f"(gym.make(id, ...)) for another value")


class ModelAttributes:
    """The attributes users and policies read on an env, scalar or vector (read-only; the
    env's ``core`` holds them): names, params, h [s], û [V], the one-sample computation delay
    (0 or 1, §3.2.2) and v_dc [V]."""

    observation_names = _CoreView("observation_names")
    state_names = _CoreView("state_names")
    reference_names = _CoreView("ref_names")
    params = _CoreView("params")
    sampling_time = _CoreView("h")
    u_max = _CoreView("u_max")
    delay = _CoreView("delay")
    v_dc = _CoreView("v_dc")


class DriveEnv(ModelAttributes, gym.Env):
    """Base class; see the per-id subclasses for their documentation."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    task: Task

    def __init__(self, *, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            checks.choice("render_mode", render_mode, ("rgb_array",))
        self.render_mode = render_mode
        self.core = core = DriveCore(self.task, **kwargs)
        self.observation_space, self.action_space = single_spaces(core)
        self._batch = core.new_batch(1)
        self._band: dict[str, float] = {}        # info["band"]: computed at reset, a copy in each info
        self._history: list[dict] = []
        self._last_obs = np.zeros(len(self.observation_names), dtype=np.float32)
        self._started = False                    # a step before the first reset is an error

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (Gymnasium's ``reset``); the options are in the class docstring.

        Atomic: a reset that raises (a bad seed or option) leaves the episode, its band and the
        generator as they were, so the next ``step`` goes on from the pre-reset state.
        """
        seed = checks.seed("seed", seed)                 # a Python int for Gymnasium (NumPy's too)
        rng, rng_seed = self._np_random, self._np_random_seed
        rng_state = None if rng is None else rng.bit_generator.state
        try:
            super().reset(seed=seed)
            scenario, draw = self.core.episode_start(self.np_random, options)
            self.core.reset_rows(self._batch, np.array([0]), [scenario], [draw])
        except Exception:
            self._np_random, self._np_random_seed = rng, rng_seed
            if rng is not None:
                rng.bit_generator.state = rng_state
            raise
        self._started = True
        self._band = dict(zip(self.core.ref_names, self._batch.band[0].tolist()))
        obs = self.core.observe(self._batch, rng=self.np_random)[0]
        self._last_obs = obs
        info = self._info(None)
        self._history = [self._record(info)] if self.render_mode else []
        return obs, info

    def step(self, action):
        """Gymnasium's ``step``: one action (held for ``decision_interval`` samples).

        Raises:
            RuntimeError: before the first :meth:`reset` (as the vector env's ``step``).
            TypeError, ValueError: a bad action, naming it (:meth:`DriveCore.check_actions`).
        """
        if not self._started:
            raise RuntimeError("step: call reset() before the first step")
        obs_buf, out = self.core.step_raw(self._batch, action, self.np_random, scalar=True)
        obs = obs_buf[0].copy()
        self._last_obs = obs
        row = out[0].tolist()
        info = self._step_info(row, out)
        if self.render_mode:
            self._history.append(self._record(info))
        return obs, row[kernels.REWARD], row[kernels.TERMINATED] > 0, self._truncated(), info

    def _truncated(self) -> bool:
        """The env truncates itself at the episode's duration, ``core.max_episode_steps`` plant
        samples (``episode_time``), whatever ``decision_interval``; ``gym.make``'s
        ``max_episode_steps`` is Gymnasium's TimeLimit, agent steps on top."""
        return self._batch.steps.item() >= self.core.max_episode_steps

    @property
    def description(self) -> EnvDescription:
        """What this env is (parameters, h, û, limits, observation layout and scales, encoder):
        the frozen :class:`~qtoc_envs.core.EnvDescription` policies and benchmarks are built from."""
        return self.core.description()

    @property
    def episode_params(self) -> Any:
        """The plant parameters of the current episode (a dataclass of
        ``qtoc_envs.physics.params``): the env's ``params``, or with ``params_range`` this episode's
        draw (``gym.make(id, params=env.unwrapped.episode_params)`` builds that plant; pass it as
        ``baselines.make(name, env, model=...)`` for a controller that knows the draw)."""
        return self._batch.params[0]

    @property
    def scheduled_load_step(self) -> tuple[float, float] | None:
        """The episode's scheduled load step (time [s], load after it [N m]; abstract: d), or None.

        ``info["load"]`` is the load over the coming period; a step scheduled for later (a
        scenario's ``load_step``, the ``load_step`` argument or ``reset(options={"load":
        {"step_time", "step_to"}})``) is known to the env from the reset on.
        """
        b = self._batch
        return None if not np.isfinite(b.step_time[0]) else (float(b.step_time[0]), float(b.step_to[0]))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_history
        return render_history(self, self._history)

    # ------------------------------------------------------------------ info
    def _info(self, out: dict | None) -> dict:
        b, core = self._batch, self.core
        sig = core.signals(b)
        info: dict[str, Any] = {
            "state": {n: float(v) for n, v in zip(core.state_names, b.x[0])},
            "reference": {n: float(v) for n, v in zip(core.ref_names, b.ref[0])},
            "load": {core.load_name: float(core.load_now(b)[0])},
            "time": float(b.t[0]),
            "in_band": bool(core.in_band(b, sig)[0]),
            "band": self._band.copy(),
        }
        if out is not None:
            if core.task.is_abstract:
                info["u"] = float(out["u"][0, 0])
            else:
                info["v_alpha"], info["v_beta"] = float(out["u"][0, 0]), float(out["u"][0, 1])
            if core.actuation == "finite":
                info[core.applied_key] = int(out["applied"][0, 0])
            elif out["duty"] is not None:
                info["duty_cycles"] = out["duty"][0].copy()
            k = int(out["tripped"][0])
            info["tripped"] = core.task.limits[k].signal if k >= 0 else None
            info["numerical_blowup"] = bool(out["blowup"][0])
        if core.params_range is not None:
            info["params"] = self._params_info()
        return info

    def _params_info(self) -> dict[str, float]:
        """``info["params"]``: the episode's drawn values of the ``params_range`` names [SI]."""
        return dict(zip(self.core.params_range.names, self._batch.drawn[0].tolist()))

    def _step_info(self, row: list, out: np.ndarray) -> dict:
        """:meth:`_info` after a step, from the kernel's output row (plain floats, no signals)."""
        b, core = self._batch, self.core
        f = core._fused
        info: dict[str, Any] = {
            "state": dict(zip(core.state_names, b.x[0].tolist())),
            "reference": dict(zip(core.ref_names, b.ref[0].tolist())),
            "load": {core.load_name: row[kernels.LOAD_AFTER]},
            "time": b.t.item(),
            "in_band": row[kernels.IN_BAND] > 0,
            "band": self._band.copy(),          # 45 ns: fresh info data per call (Gymnasium)
        }
        if core.task.is_abstract:
            info["u"] = row[kernels.U0]
        else:
            info["v_alpha"], info["v_beta"] = row[kernels.U0], row[kernels.U0 + 1]
        if core.actuation == "finite":
            info[core.applied_key] = int(row[f.applied0])
        elif f.mode != kernels.CONT_ABSTRACT:
            info["duty_cycles"] = out[0, f.duty0:f.applied0].copy()
        k = int(row[kernels.TRIPPED])
        info["tripped"] = core.task.limits[k].signal if k >= 0 else None
        info["numerical_blowup"] = row[kernels.BLOWUP] > 0
        if core.decision_interval > 1:
            info["samples"] = int(row[kernels.SAMPLES])
        if core.episode_end == "target":
            info["target_reached"] = row[kernels.REACHED] > 0
        if core.params_range is not None:
            info["params"] = self._params_info()
        return info

    def _record(self, info: dict) -> dict:
        sig = self.core.signals(self._batch)
        return {"time": info["time"], "signals": {k: float(v[0]) for k, v in sig.items()},
                "reference": dict(info["reference"]), "load": info["load"][self.core.load_name]}

    # ------------------------------------------------------------------ for policies
    def decode_observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Observation → dict of SI values keyed by ``observation_names``."""
        return self.core.decode_observation(obs)


# ----------------------------------------------------------------------------- documentation
_ARGUMENTS = """\
* `actuation`: `"finite"` (default) or `"continuous"`.
* `observation`: `"full"` (default) or `"measured"` (drive envs).
* `reward`: `"tracking"` (default) or `"time"`.
* `sampling_time`: period h [s] in [1 µs, 1 ms]; default 30.725 µs (finite) or 46.088 µs (continuous).
* `v_dc`: dc-link voltage [V] in [1 V, 10 kV], default 565 V (the thesis gives none, thesis-notes §14).
* `pwm`: `"average"` (default) or `"switched"` (centre-aligned PWM segments, continuous drives).
* `delay`: 0 (default) or 1, the one-sample computation delay (§3.2.2).
* `load_torque` [N m], `load_step` (time [s] ≥ 0, torque [N m]), `friction` [N m] ≥ 0 (drives with
  mechanics): |load_torque| + friction and |load_step torque + load_torque| + friction within the
  load observation's bound (checked at construction).
* `current_noise`: std [A] in [0, 10 A] of Gaussian noise on the observed currents (measured mode).
* `substeps`: RK4 sub-steps per period, an integer in [1, 1000] (default the larger of ⌈h/50 µs⌉ and
  ⌈15 h/τ⌉, τ the plant's fastest time constant: 1 at the default periods and parameters; an explicit
  value must keep h/substeps ≤ 2τ; beyond 1000 the truncation error is below round-off and a step
  only slower),
  `limit_penalty` ≥ 0 (default 1.0).
* `decision_interval`: K in [1, 100000] (default 1): the agent acts every K samples, the plant
  still runs at h (see Rewards and Episode End).
* `episode_end`: `"time_limit"` (default) or `"target"` (see Episode End); `target_dwell` [s]: the
  dwell of `"target"`, > 0 and at most the episode (default 10 % of the task's episode time, see Episode
  End).
* `episode_time` [s]: the episode's duration, > 0 (default the task's; see Episode End).
* `command`: `"voltage"` (default) or `"torque"` (the outer-loop envs; see Action Space).
* `shaping_gamma`: None (default) or the agent's discount γ ∈ (0, 1]; `shaping_weight` ≥ 0 (default 1):
  potential-based shaping (see Rewards).
* `params`: the plant's parameters, the family's dataclass of `qtoc_envs.physics.params` or a dict
  of overrides of its fields (SI units; default the thesis preset).
* `params_range`: None (default) or a dict of those names (the two-mass motor's as `"motor.L_q"`) to
  `(low, high)` relative factors, 0 < low ≤ high: each reset draws every named parameter as its
  `params` value × U(low, high) from the env's generator, before the start case; `info["params"]`
  holds the drawn values, `env.unwrapped.episode_params` the drawn dataclass. `params`, the
  description and the controllers' default model stay nominal.
* `render_mode`: `None` or `"rgb_array"`.

Numbers are `int` or `float` (NumPy scalars too); a bool, string, complex number, `None` or
array given for a number is a `TypeError`, as is any value of the wrong type; a number
outside its range a `ValueError`. Both name the argument (`qtoc_envs.checks`). The same holds
for `reset`: `seed` is None or an integer ≥ 0, the option values are numbers, and a reset that
raises leaves the env as it was. An action outside the action space is a `ValueError` naming
`action`, including bools (also for the `Discrete` space, whose `contains(True)` holds), strings,
complex, object and masked arrays.
"""

_INTERVAL_DOC = """With `decision_interval=K` one `step` holds the action for K samples (the plant still runs at h;
with `delay=1` the first sample applies the previous action): the reward is the sum of the K
samples' rewards, the observation and `info` are those of the last sample taken, and
`info["samples"]` is the number of samples taken. An episode that ends inside the interval (trip,
target, the sample budget) ends the step there, with the samples up to it."""


def _command_doc(task: Task) -> str:
    if task.id not in inner_loop.CASCADE_TASKS:
        return "`command=\"torque\"` does not apply (no outer loop over an inner torque loop)."
    ranges = inner_loop.command_ranges(task)
    chans = ", ".join(f"{'T_e*' if n == 'T_e' else '|ψ_r|*'} = {c:g} + {hw:g}·a_{j} "
                      f"{'N m' if n == 'T_e' else 'Wb'}" for j, (n, (c, hw)) in enumerate(ranges.items()))
    inner = ("SQTOC flux → i_d* and CS-MPC (6.23) (continuous) or FS-MPC torque + flux (6.16) (finite)"
             if task.family == "im" else
             "CS-MPC torque + MTPA (§4.3) (continuous) or FS-MPC torque + MTPA (4.4)–(4.6) (finite)")
    return (f"`command=\"torque\"`: the cascade of the thesis's SQTOC policies: `Box(-1, 1, ({len(ranges)},))`, "
            f"the inner reference {chans}, tracked at every sample by the thesis's inner loop, {inner}, on the "
            "plant's currents, angle, speed and flux (`qtoc_envs.control.inner`; `delay=0` only). "
            "`info` reports the applied inverter input as for `\"voltage\"`; `baselines.make(\"sqtoc\", env)` "
            "is the thesis's outer law on this interface.")


def _doc(task: Task) -> str:
    full = ", ".join(f"`{o.name}` (/{o.scale:.4g}" + (f", ±{o.bound:g}" if o.bound != 1.0 else "") + ")"
                     for o in task.observe_full)
    meas = ", ".join(f"`{o.name}`" for o in task.observe_measured) or "not available"
    lines = FAMILIES[task.family].encoder_lines
    meas_note = ("." if lines is None else f" (cos/sin of the electrical angle of a quadrature encoder, {lines} "
                 "lines × 4 counts per mechanical turn; optional Gaussian noise `current_noise` [A] on the currents).")
    steps = registered_steps(task)
    load_key = "d" if task.is_abstract else "T_l"
    state_names = ", ".join(f"`{n}`" for n in PLANTS[task.plant].state_names)
    applied = "`u`" if task.is_abstract else "`v_alpha`, `v_beta` [V] and `switching_state` or `duty_cycles`"
    if task.is_abstract:
        action = ("`Discrete(3)`: u ∈ {−û, 0, +û} (index 0, 1, 2) for `actuation=\"finite\"`; "
                  "`Box(-1, 1, (1,))`: u/û for `\"continuous\"`. û = (√3/3)·v_dc (finite) or 0.9 of it.")
    else:
        action = ("`Discrete(8)`: the inverter switching state k = s_c s_b s_a (v_0 … v_7, thesis-notes §2.1) held "
                  "for the period (`actuation=\"finite\"`); or `Box(-1, 1, (2,))`: the αβ voltage reference "
                  "divided by the hexagon vertex 2·v_dc/3, projected along its ray into the hexagon and "
                  "applied through SVM (`\"continuous\"`).")
    controlled = ", ".join(f"`{n}` (error scale {c.scale:.4g}, band max(2 % of the initial error, {c.band_floor:.3g}"
                           + (" at the default h and v_dc, scaled by h/h_default · v_dc/565 V: the torque one "
                              "finite-set sample moves" if c.per_sample else "") + "))"
                           for n, c in task.controlled.items())
    scen = "\n".join(f"* `{k}`: {s.description}" for k, s in task.scenarios.items())
    dwell = default_target_dwell(task)
    limits = ", ".join(f"|{lim.signal}| > {lim.trip:.4g}" for lim in task.limits)
    soft = ", ".join(f"|{lim.signal}| ≤ {lim.soft:.4g}" for lim in task.limits if lim.soft is not None)
    return f"""{task.id}: {task.description} (thesis chapter {task.chapter}).

## Description
{task.description} Plant `{task.plant}` (see `qtoc_envs.physics.plants`); SI units, electrical
angles and speeds. Controlled: {controlled}.

## Action Space
{action}

{_command_doc(task)}

## Observation Space
A flat float32 `Box`; each element is a signal divided by its scale (in brackets) and lies in
[−1, 1] unless another bound is given (`env.unwrapped.observation_names`). A value beyond its
bound only occurs on the terminating step of a trip, and is clipped to the Box there.
`observation="full"`: {full}.
`observation="measured"`: {meas}{meas_note}

`info` holds `state` ({state_names}; SI units, electrical angle and speed), `reference`,
`load` (`{load_key}` over the coming period), `time` [s], `in_band`, `band` (the target band's
half-width per reference name, SI units: max(2 % of the initial error, the floor), set at reset
by `DriveCore.reset_rows`, fixed for the episode), and after a step the applied
input ({applied}), `tripped` (the signal whose trip limit ended the episode, or None) and
`numerical_blowup`. With `params_range`, `params` (the episode's drawn values, name → float, SI
units) at the reset and every step.

## Rewards
`reward="tracking"`: −mean |error|/scale over the controlled quantities. `reward="time"`: −1 per sample
while any controlled error is outside its band. Both subtract `limit_penalty`·Σ max(0, |s|/limit − 1)
for the operating limits ({soft or "none"}) and, on termination by a trip, the number of samples
left. {_INTERVAL_DOC}

Optional potential-based shaping (Ng, Harada & Russell 1999: it leaves the optimal policies of the
discounted problem unchanged): with `shaping_gamma=γ` each step's reward gets γΦ(s′) − Φ(s),
Φ = −`shaping_weight`·mean |error|/scale over the controlled quantities at the step's last
sample, Φ(s′) = 0 when the episode terminates (trip or target: the absorbing state) and not on
truncation. Pass the learner's own γ (per agent step, so with `decision_interval` the γ of the
K-sample step). With γ = 1 the shaping terms of a terminated episode sum to −Φ(s_0).

## Starting State
`reset(options=...)` takes a `scenario` name and `state`, `reference` and `load` dicts (names as in
`info`, SI units): `state` replaces the scenario's initial state (names not given start at 0),
`reference` updates its references, `load` takes `{load_key}` and optionally `step_time` [s] and
`step_to` (a load step). Scenarios:
{scen}

Without a scenario: {task.random_description}.

## Episode End
Terminated when a trip limit is broken ({limits}) or the state is not finite
(`info["numerical_blowup"]`); truncated by the env itself at the episode's duration, {steps} plant
samples ({task.episode_time * 1e3:g} ms at h = 30.725 µs, {steps * H_CONTINUOUS * 1e3:.4g} ms at 46.088 µs, the
defaults of the finite and continuous actuation; ⌈{steps}/K⌉ steps with `decision_interval` K).
Another `sampling_time` keeps that duration in round(steps · h_default / h) samples
(`qtoc_envs.episode_steps(id, actuation, h)`, `env.unwrapped.core.max_episode_steps`);
`episode_time` [s] sets another duration. The trip penalty counts the samples left to it. The id
is registered without a TimeLimit: `max_episode_steps=N` given to `gym.make` or `gym.make_vec`
(any vectorization mode) is Gymnasium's limit of N agent steps on top.

`episode_end="target"` also terminates (without a penalty, `info["target_reached"]`) once every
controlled error has stayed inside its band (`info["band"]`) for the dwell: D = ⌈`target_dwell`/h⌉
consecutive samples, the start sample included; default `target_dwell` = {dwell * 1e3:g} ms (10 % of
the task's episode time {task.episode_time * 1e3:g} ms, with either actuation;
{math.ceil(dwell / H_FINITE - 1e-9)} samples at 30.725 µs). The band and the
"stays inside" are the benchmark's time-to-target t_target (`benchmarks.metrics`): for an episode
that stays inside its band once it has held it for D samples, the episode ends at t_target + (D − 1)h
and with `reward="time"` (and no limit penalty) its return is −(the samples outside the band in
(0, t_target)) = 1 − t_target/h for a trajectory that enters its band once (the start sample
earns no reward) — the time-optimal problem as an episodic RL task.

## Arguments
{_ARGUMENTS}
## Version History
* v0: initial release.
"""


def _class_name(task: Task) -> str:
    return task.id.split("/")[1].split("-")[0] + "Env"


ENV_CLASSES: dict[str, type[DriveEnv]] = {}
for _task in TASKS.values():
    _cls = type(_class_name(_task), (DriveEnv,), {"task": _task, "__doc__": _doc(_task),
                                                   "__module__": __name__})
    globals()[_cls.__name__] = _cls
    ENV_CLASSES[_task.id] = _cls
