"""Native batched environments: N plants stepped by one compiled call (gymnasium 1.x ``VectorEnv``).

Every registered id has a ``<Name>VectorEnv`` here (``PMSMSpeedVectorEnv`` …), registered as
the id's ``vector_entry_point``, so ``gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=N, **kwargs)``
builds it (``vectorization_mode`` default or ``"vector_entry_point"``) with the scalar env's
keyword arguments. It is :class:`~qtoc_envs.core.DriveCore` on a :class:`~qtoc_envs.core.Batch`
of N, stepped by the fused kernel of :mod:`qtoc_envs.kernels`.

Semantics — each sub-env i behaves exactly like the scalar env (same numbers):

* **Seeding** (as ``SyncVectorEnv``): ``reset(seed=s)`` seeds sub-env i with ``s + i``, a list
  seeds each one, ``None`` keeps each generator (a fresh random one the first time). Sub-env i
  then reproduces ``gym.make(id, **kwargs)`` reset with seed ``s + i`` and driven by the same
  actions, through its resets (an autoreset is a ``reset()`` without seed).
* **Autoreset**: ``autoreset_mode="next_step"`` (default, ``AutoresetMode.NEXT_STEP``): the step
  that ends an episode returns its last observation; the next ``step`` resets that sub-env,
  ignores its action and returns the reset observation with reward 0, terminated and
  truncated False. ``"same_step"`` (``AutoresetMode.SAME_STEP``): the ending step already
  returns the reset observation and puts the last one in ``infos["final_obs"]`` (object array)
  and its info in ``infos["final_info"]``. ``metadata["autoreset_mode"]`` says which.
* **Truncation** at the episode's duration, ``core.max_episode_steps`` samples (the task's
  episode time at the env's h, or ``episode_time``; the trip penalty counts to it), and, given
  ``max_episode_steps``, after that many agent steps (Gymnasium's TimeLimit meaning, as over
  ``gym.make``'s env and in ``gym.make_vec``'s ``sync`` mode).
* **Infos** follow the gymnasium vector convention: the scalar env's keys, each an array over
  the sub-envs with a boolean ``"_key"`` mask (nested dicts such as ``"state"`` likewise);
  ``"tripped"`` is an object array of limit names or None.
* ``reset(options=...)`` takes the scalar env's options for every sub-env, and
  ``options["reset_mask"]`` (bool (N,)) to reset only some.

With ``observation="measured"`` and ``current_noise > 0`` each sub-env draws its noise from its
own generator (a short Python loop per step) to stay equal to the scalar env.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import checks, kernels
from .core import DriveCore
from .env import ENV_CLASSES, ModelAttributes, single_spaces
from .tasks import TASKS, Task

#: The autoreset modes the vector env takes, by name (Gymnasium's own value strings, "NextStep" and
#: "SameStep", and the enum members name the same two). Not ``AutoresetMode.DISABLED``: an ended
#: sub-env is always reset by the env.
AUTORESET_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
                   AutoresetMode.NEXT_STEP.value: AutoresetMode.NEXT_STEP,
                   AutoresetMode.SAME_STEP.value: AutoresetMode.SAME_STEP}
#: Most sub-envs of one vector env: about 0.4 kB each in the batch and work arrays, so 2**24
#: take some 7 GB before the infos' copies.
MAX_NUM_ENVS = 2 ** 24


def _mask(n: int, value: bool = True) -> np.ndarray:
    return np.full(n, value, dtype=np.bool_)


class DriveVectorEnv(ModelAttributes, VectorEnv):
    """Base class; see the per-id subclasses (and this module's docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    task: Task

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 autoreset_mode: str | AutoresetMode = "next_step", render_mode: str | None = None,
                 **kwargs: Any) -> None:
        num_envs = checks.integer("num_envs", num_envs, 1, MAX_NUM_ENVS)
        if render_mode is not None:
            raise ValueError(f"render_mode: the vector env does not render (expected None), got "
                             f"{checks.show(render_mode)}")
        if isinstance(autoreset_mode, AutoresetMode):
            if autoreset_mode not in AUTORESET_MODES.values():
                raise ValueError(f"autoreset_mode: expected one of {tuple(AUTORESET_MODES)} or their AutoresetMode, "
                                 f"got {autoreset_mode} (the env resets every ended sub-env)")
            mode = autoreset_mode
        else:
            mode = AUTORESET_MODES[checks.choice("autoreset_mode", autoreset_mode, tuple(AUTORESET_MODES))]
        self.num_envs = num_envs
        self.render_mode = None
        self.autoreset_mode = mode
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.core = core = DriveCore(self.task, **kwargs)
        #: Agent steps (``step`` calls) after which an episode is truncated, as Gymnasium's
        #: TimeLimit counts them over ``gym.make``'s env (None: no such limit); every episode
        #: also ends at its duration, ``core.max_episode_steps`` samples (``episode_time``).
        self.max_episode_steps = (None if max_episode_steps is None else
                                  checks.integer("max_episode_steps", max_episode_steps, 1, checks.MAX_EPISODE_STEPS))
        self._step_keys = self._step_names()     # the settings are fixed: one list for every step
        self.single_observation_space, self.single_action_space = single_spaces(core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._batch = core.new_batch(n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._obs = np.zeros((n, len(core.observation_names)), dtype=np.float32)
        self._autoreset = _mask(n, False)
        self._needs_reset = True
        self._noisy = core._fused.noisy
        limits = [lim.signal for lim in self.task.limits]
        self._trip_names = np.array([None] + limits, dtype=object)

    # ------------------------------------------------------------------ gym API
    @property
    def episode_params(self) -> tuple:
        """Each sub-env's plant parameters of its current episode (the scalar env's
        ``episode_params``): the env's ``params``, or with ``params_range`` the sub-env's draw."""
        return tuple(self._batch.params)

    @property
    def scheduled_load_steps(self) -> list[tuple[float, float] | None]:
        """Each sub-env's scheduled load step of its current episode (time [s], load after it
        [N m]; abstract: d), or None: the scalar env's ``scheduled_load_step``."""
        b = self._batch
        return [None if not np.isfinite(t) else (float(t), float(to)) for t, to in zip(b.step_time, b.step_to)]

    @property
    def description(self):
        """What each sub-env is: the :class:`~qtoc_envs.core.EnvDescription` of the scalar env."""
        return self.core.description()

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset every sub-env (or those of ``options["reset_mask"]``); see the module docstring.

        Atomic: a reset that raises (a bad seed or option) leaves every sub-env, its generator
        and the batch as they were.
        """
        n = self.num_envs
        if isinstance(seed, (list, tuple)) or (isinstance(seed, np.ndarray) and seed.ndim == 1):
            if len(seed) != n:
                raise ValueError(f"seed: expected an int, None or a list of {n} seeds, got {checks.show(seed)}")
            seeds = [checks.seed(f"seed[{i}]", s) for i, s in enumerate(seed)]
        else:
            first = checks.seed("seed", seed)
            seeds = [None] * n if first is None else [first + i for i in range(n)]
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options: expected a dict, got {type(options).__name__} {checks.show(options)}")
        options = dict(options) if options else {}
        mask = options.pop("reset_mask", None)
        if mask is None:
            rows = np.arange(n)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask']: expected a bool array of shape ({n},) with a True, "
                                 f"got {checks.show(mask)}")
            if self._needs_reset and not mask.all():
                raise ValueError("options['reset_mask']: the first reset must reset every sub-env")
            rows = np.flatnonzero(mask)
        saved = self._generators(rows)
        try:
            if isinstance(seed, (int, np.integer)):
                self._np_random, self._np_random_seed = seeding.np_random(int(seed))
            for i in rows:
                if seeds[i] is not None:
                    self._rngs[i] = seeding.np_random(seeds[i])[0]
                elif self._rngs[i] is None:
                    self._rngs[i] = seeding.np_random(None)[0]
            fresh = self._reset_rows(rows, options)
        except Exception:
            self._restore_generators(rows, saved)
            raise
        self._autoreset[rows] = False
        self._needs_reset = False
        valid = np.zeros(n, dtype=np.bool_)
        valid[rows] = True
        infos = self._base_info(valid, fresh=fresh)
        return self._obs.copy(), infos

    def _generators(self, rows: np.ndarray) -> tuple:
        """The vector env's generator and those of ``rows``, with their states, for a rollback."""
        own = self._np_random
        subs = [(self._rngs[i], None if self._rngs[i] is None else self._rngs[i].bit_generator.state) for i in rows]
        return own, self._np_random_seed, None if own is None else own.bit_generator.state, subs

    def _restore_generators(self, rows: np.ndarray, saved: tuple) -> None:
        own, own_seed, own_state, subs = saved
        self._np_random, self._np_random_seed = own, own_seed
        if own is not None:
            own.bit_generator.state = own_state
        for i, (gen, state) in zip(rows, subs):
            self._rngs[i] = gen
            if gen is not None:
                gen.bit_generator.state = state

    def step(self, actions):
        if self._needs_reset:
            raise RuntimeError("step: call reset() before the first step")
        core, n = self.core, self.num_envs
        resetting = np.flatnonzero(self._autoreset) if self.autoreset_mode == AutoresetMode.NEXT_STEP else ()
        if self._noisy:
            rngs = list(self._rngs)
            for i in resetting:
                rngs[i] = None
        else:
            rngs = None
        obs, out = core.step_raw(self._batch, actions, rngs)
        self._obs[:] = obs
        reward = out[:, kernels.REWARD].copy()
        terminated = out[:, kernels.TERMINATED] > 0
        steps = self._batch.steps
        truncated = steps >= core.max_episode_steps
        if self.max_episode_steps is not None:        # agent steps: ⌈samples / K⌉
            truncated |= -(-steps // core.decision_interval) >= self.max_episode_steps
        stepped = _mask(n)
        fresh = None
        if len(resetting):
            fresh = self._reset_rows(resetting, {})
            reward[resetting] = 0.0
            terminated[resetting] = False
            truncated[resetting] = False
            stepped[resetting] = False
        infos = self._base_info(_mask(n), out, fresh)
        self._step_info(infos, out, stepped)
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            rows = np.flatnonzero(done)
            final_obs = np.full(n, None, dtype=object)
            for i in rows:
                final_obs[i] = self._obs[i].copy()
            final_info = self._select(infos, done)
            fresh = self._reset_rows(rows, {})
            stepped &= ~done
            infos = self._base_info(_mask(n), out, fresh)
            self._step_info(infos, out, stepped)
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()
            self._autoreset[:] = False
        else:
            self._autoreset = done
        return self._obs.copy(), reward, terminated, truncated, infos

    def step_arrays(self, actions) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One step of every sub-env without rewards' bookkeeping, infos, truncation or autoreset,
        for a caller that records whole episodes and itself stops using a sub-env whose episode
        ended (the benchmark's batched episodes, ``benchmarks.episode.run_cases``): the same
        plant step as :meth:`step`, so a sub-env's samples up to its episode's end are those of
        :meth:`step` (and of the scalar env); after its end it is stepped on from where it ended.

        Returns (observations (N, k) float32, states (N, n_state) in ``state_names`` order [SI],
        arrays): ``terminated`` (bool), ``tripped`` (object: the limit's signal or None),
        ``numerical_blowup`` (bool) and, as the step's infos name it, the applied action
        (``switching_state`` / ``action_index`` int64, or ``duty_cycles`` (N, 3)); all fresh arrays.

        Raises:
            RuntimeError: before the first reset, or while a sub-env waits for its autoreset
                (:meth:`step` ended its episode).
        """
        if self._needs_reset or self._autoreset.any():
            raise RuntimeError("step_arrays: call reset() first (no sub-env may be waiting for its autoreset)")
        core, f = self.core, self.core._fused
        obs, out = core.step_raw(self._batch, actions, list(self._rngs) if self._noisy else None)
        self._obs[:] = obs
        terminated = out[:, kernels.TERMINATED] > 0      # a trip ends the episode
        arrays = {"terminated": terminated, "numerical_blowup": out[:, kernels.BLOWUP] > 0,
                  "tripped": self._tripped(out) if terminated.any() else np.full(self.num_envs, None, dtype=object)}
        key = self.core.applied_key
        if key == "duty_cycles":
            arrays[key] = out[:, f.duty0:f.applied0].copy()
        elif key is not None:
            arrays[key] = out[:, f.applied0].astype(np.int64)
        return self._obs.copy(), self._batch.x.copy(), arrays

    def _tripped(self, out: np.ndarray) -> np.ndarray:
        """Per sub-env the signal of the limit that tripped in the step of ``out``, or None (object)."""
        tripped = np.full(self.num_envs, None, dtype=object)
        k = np.flatnonzero(out[:, kernels.TRIPPED] >= 0)
        tripped[k] = self._trip_names[out[k, kernels.TRIPPED].astype(np.int64) + 1]
        return tripped

    # ------------------------------------------------------------------ internals
    def _reset_rows(self, rows: np.ndarray, options: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reset sub-envs ``rows`` from their generators, as the scalar env's ``reset``;
        returns (rows, in_band, load) of the new episodes for the infos."""
        core, b = self.core, self._batch
        rows = np.asarray(rows, dtype=np.int64)
        starts = [core.episode_start(self._rngs[i], options) for i in rows]
        sig = core.reset_rows(b, rows, [sc for sc, _ in starts], [draw for _, draw in starts])
        view = type(b)(**{k: v[rows] for k, v in b.__dict__.items()})
        if self._noisy:
            for j, i in enumerate(rows):
                row = type(b)(**{k: v[j:j + 1] for k, v in view.__dict__.items()})
                self._obs[i] = core.observe(row, {k: v[j:j + 1] for k, v in sig.items()}, rng=self._rngs[i])[0]
        else:
            self._obs[rows] = core.observe(view, sig)
        return rows, core.in_band(view, sig), core.load_now(view)

    def _base_info(self, valid: np.ndarray, out: np.ndarray | None = None, fresh: tuple | None = None) -> dict:
        """Infos every step and reset has (state, reference, load, time, in_band, band), masked by
        ``valid``: load and in_band from the kernel's output, and for the ``fresh`` rows (just
        reset: (rows, in_band, load) of :meth:`_reset_rows`) from their reset."""
        core, b, n = self.core, self._batch, self.num_envs
        in_band = np.zeros(n, dtype=np.bool_)
        load = np.zeros(n)
        if out is not None:
            in_band[:] = out[:, kernels.IN_BAND] > 0
            load[:] = out[:, kernels.LOAD_AFTER]
        if fresh is not None:
            rows, fresh_in_band, fresh_load = fresh
            in_band[rows] = fresh_in_band
            load[rows] = fresh_load

        def group(names, matrix) -> dict:
            d = {}
            for j, name in enumerate(names):      # columns of one copy; one shared mask
                d[name], d["_" + name] = matrix[:, j], valid
            return d

        infos = {"state": group(core.state_names, b.x.T.copy().T), "_state": valid,
                 "reference": group(core.ref_names, b.ref.T.copy().T), "_reference": valid,
                 "load": {core.load_name: load, "_" + core.load_name: valid}, "_load": valid,
                 "time": b.t.copy(), "_time": valid, "in_band": in_band, "_in_band": valid,
                 "band": group(core.ref_names, b.band.T.copy().T), "_band": valid}
        if core.params_range is not None:
            infos["params"], infos["_params"] = group(core.params_range.names, b.drawn.T.copy().T), valid
        return infos

    def info_names(self) -> tuple[str, ...]:
        """Every key the infos of :meth:`reset` and :meth:`step` carry for this env's settings
        (without their ``"_name"`` masks and an autoreset's ``final_obs``/``final_info``): the
        reset's (state, reference, load, time, in_band, band; params with ``params_range``), then
        the step's (:meth:`_step_names`)."""
        base = ("state", "reference", "load", "time", "in_band", "band")
        return base + (("params",) if self.core.params_range is not None else ()) + self._step_keys

    def _step_names(self) -> tuple[str, ...]:
        """The per-step info keys: the input, the applied action, trips; samples with
        ``decision_interval`` > 1, target_reached with ``episode_end="target"``."""
        core = self.core
        keys = ["u"] if core.task.is_abstract else ["v_alpha", "v_beta"]
        if core.applied_key is not None:
            keys.append(core.applied_key)
        keys += ["tripped", "numerical_blowup"]
        if core.decision_interval > 1:
            keys.append("samples")
        if core.episode_end == "target":
            keys.append("target_reached")
        return tuple(keys)

    def _step_info(self, infos: dict, out: np.ndarray, stepped: np.ndarray) -> None:
        """Add the per-step keys (inputs, applied action, trips) for the ``stepped`` sub-envs."""
        core, f = self.core, self.core._fused
        if core.task.is_abstract:
            infos["u"] = out[:, kernels.U0].copy()
        else:
            infos["v_alpha"], infos["v_beta"] = out[:, kernels.U0].copy(), out[:, kernels.U0 + 1].copy()
        key = self.core.applied_key
        if key == "duty_cycles":
            infos[key] = out[:, f.duty0:f.applied0].copy()
        elif key is not None:
            infos[key] = out[:, f.applied0].astype(np.int64)
        infos["tripped"] = self._tripped(out)
        infos["numerical_blowup"] = out[:, kernels.BLOWUP] > 0
        if core.decision_interval > 1:
            infos["samples"] = out[:, kernels.SAMPLES].astype(np.int64)
        if core.episode_end == "target":
            infos["target_reached"] = out[:, kernels.REACHED] > 0
        mask = stepped.copy()
        for key in self._step_keys:
            infos["_" + key] = mask

    @staticmethod
    def _select(infos: dict, rows: np.ndarray) -> dict:
        """The infos of the sub-envs ``rows`` (bool mask) only: masks cleared elsewhere."""
        out = {}
        for key, value in infos.items():
            if isinstance(value, dict):
                out[key] = DriveVectorEnv._select(value, rows)
            elif key.startswith("_"):
                out[key] = value & rows
            else:
                out[key] = value.copy()
        return out

    # ------------------------------------------------------------------ for policies
    def decode_observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Observations (N, k) → dict of SI arrays keyed by ``observation_names``."""
        return self.core.decode_observation(obs)


def _doc(task: Task) -> str:
    scalar = ENV_CLASSES[task.id].__name__
    return (f"{task.id} as a native vector env: N sub-envs of :class:`qtoc_envs.env.{scalar}` stepped "
            f"together by one compiled kernel.\n\n``gym.make_vec('{task.id}', num_envs=N, **kwargs)`` with "
            f"the scalar env's kwargs, plus ``autoreset_mode`` ('next_step' or 'same_step'). Seeding, "
            f"autoreset, truncation and infos: see :mod:`qtoc_envs.vector`. The scalar env's docs:\n\n"
            + (ENV_CLASSES[task.id].__doc__ or ""))


VECTOR_ENV_CLASSES: dict[str, type[DriveVectorEnv]] = {}
for _task in TASKS.values():
    _name = ENV_CLASSES[_task.id].__name__[:-3] + "VectorEnv"
    _cls = type(_name, (DriveVectorEnv,), {"task": _task, "__doc__": _doc(_task), "__module__": __name__})
    globals()[_name] = _cls
    VECTOR_ENV_CLASSES[_task.id] = _cls
