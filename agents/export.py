"""Learned-policy inference at controller speed: an SB3 MLP policy as a compiled forward pass.

    python -m agents.export MODEL.zip --algo ALGO [--vecnormalize PATH | --no-vecnormalize] [--out PATH.npz]

An SB3 ``predict`` call costs 100–200 µs, almost all of it torch and argument handling,
against the drives' sampling periods h = 30.7 / 46.1 µs; the network itself (two hidden
layers of 64–256 units) is a few µs of arithmetic. :func:`export` reads the deterministic
decision path of a trained model out of its torch modules into plain arrays, and
:class:`ExportedPolicy` runs it in one numba call, so the benchmark's decision-time and
RTF columns compare a learned agent with the thesis controllers like with like.

What is exported (the deterministic ``predict(obs, deterministic=True)`` path):

* **Observation normalisation** of a ``VecNormalize`` wrapper (``norm_obs``), exactly as
  SB3 applies it: ``clip((obs − mean) / sqrt(var + epsilon), −clip_obs, clip_obs)`` in
  float64 with the frozen running statistics, then cast to float32.
* **The network**: the ``nn.Sequential`` stacks of ``Linear`` layers and activations
  (Tanh, ReLU, LeakyReLU, ELU, Hardtanh, Identity) behind a ``FlattenExtractor``:
  PPO/A2C (``ActorCriticPolicy``: ``mlp_extractor.policy_net`` → ``action_net``),
  SAC and sb3-contrib's TQC (actor ``latent_pi`` → ``mu``), TD3 (actor ``mu``) and DQN
  (``q_net``). Computed in float64 from the float32 weights.
* **The head**, as SB3's ``predict`` ends: Box actions of an unsquashed Gaussian (PPO/A2C)
  are the mean, clipped to ``[low, high]``; squashed policies (SAC/TQC: tanh of the mean;
  TD3: the actor's own tanh; gSDE with ``squash_output``) are rescaled
  ``low + (a + 1)(high − low)/2``; Discrete actions are the argmax of the logits (PPO/A2C)
  or of the Q-values (DQN). The action has SB3's dtype and shape (float32 (n,) or an int64
  0-d array).
* **The observation space's bounds** (the Box's ``low`` / ``high``, float64, finite or ±inf as
  the space has them): ``predict`` refuses an observation with an element that is NaN, ±inf or
  outside them, naming its index, value and bound in the words of every observation check of
  the project (``baselines.registry.check_observation_within``, the reference policies' and
  ``agents.run_folder.RunPolicy``'s), so the export used by itself refuses what a run refuses
  rather than letting the normalisation clip it; without ``VecNormalize`` statistics it also
  refuses an element beyond float32's range (SB3 feeds float32 tensors). Checked in the
  forward pass's compiled call, before the network. The file format is version
  :data:`FORMAT_VERSION`; :func:`load` also reads version 1, which holds no bounds: its
  ``predict`` refuses NaN and ±inf and, without statistics, an element beyond float32's
  range, and nothing else (with statistics a large finite element is clipped as SB3's
  ``normalize_obs`` clips it).

Anything else (CNN or dict observations, recurrent policies, other action spaces, unknown
layers) raises a ``TypeError`` that names it; a file, an array or an observation that does not
work is a ``ValueError`` naming it (:func:`load` checks every field; ``predict`` refuses an
observation of another shape, one outside the bounds, and one whose decision would overflow,
so no action is NaN). The command line checks
``--algo`` against the model file (:func:`model_algos`) and, where normalisation statistics lie
beside the model, asks for ``--vecnormalize`` or ``--no-vecnormalize``; its errors are usage
errors (exit 2). The arrays go to a small ``.npz``
(:meth:`ExportedPolicy.save`, :func:`load`), normally ``model_export.npz`` beside ``model.zip``
(:func:`export_path`; :func:`exported_run` makes a run folder's ``agents.run_folder.Run``
decide through it).
"""
from __future__ import annotations

import argparse
import json
import math
import numbers
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from baselines.registry import batched, check_predict_arguments, outside_observation_space, unbatched
from qtoc_envs import checks, files

#: Format version of the .npz that :func:`export` makes (with the observation space's bounds,
#: ``obs_low`` / ``obs_high``); :func:`load` reads it and version 1 (the same without the bounds;
#: :meth:`ExportedPolicy.save` writes a policy without bounds as version 1) and refuses any other.
FORMAT_VERSION = 2
#: The format versions :func:`load` reads.
FORMATS = (1, 2)
#: Activation codes of the compiled forward pass, and their names.
ACTIVATIONS = {"identity": 0, "tanh": 1, "relu": 2, "leaky_relu": 3, "elu": 4, "hardtanh": 5}
#: How the network output becomes the action (SB3 ``predict``'s last step).
HEADS = {"clip": 0, "squash_unscale": 1, "unscale": 2, "argmax": 3}
#: The header fields of the .npz (``meta`` is optional); another field is refused by :func:`load`.
HEADER_KEYS = ("format", "layers", "activations", "head", "obs_shape", "epsilon", "clip_obs", "n_actions")
#: The largest magnitude of an unnormalised observation element: SB3 feeds float32 tensors, and a
#: larger value is inf there (the network's output then NaN or meaningless).
FLOAT32_MAX = float(np.finfo(np.float32).max)


#: The largest float64: the bound that keeps ±inf out where nothing smaller does.
FLOAT64_MAX = float(np.finfo(np.float64).max)


#: :func:`_forward`'s status: the action is good; an observation element is outside the box
#: (NaN included); the network's output is not finite.
_OK, _OUTSIDE, _OVERFLOW = 0, 1, 2


@njit(cache=True)
def _forward(obs, box, mean, scale, clip_obs, norm, weights, biases, acts, act_params, head, low, high):
    """The decision: check the observation, normalise, the MLP layer by layer, the head. float64
    throughout; the check in the same compiled call (numpy's isfinite/comparisons on a few
    elements, or a second call, cost more than the forward pass).

    Returns (action, status): :data:`_OUTSIDE` (no action) when an element is not within
    ``box[0, j] ≤ obs[j] ≤ box[1, j]`` (NaN never is), :data:`_OVERFLOW` when the network's output
    (before the head) has a NaN or ±inf element, an overflow the head would hide (argmax, tanh)
    or pass on as NaN, else :data:`_OK`."""
    n_in = obs.shape[0]
    for i in range(n_in):
        if not (box[0, i] <= obs[i] and obs[i] <= box[1, i]):
            return np.empty(0), _OUTSIDE
    x = np.empty(n_in)
    for i in range(n_in):
        v = obs[i]
        if norm:
            v = (v - mean[i]) / scale[i]
            if v > clip_obs:
                v = clip_obs
            elif v < -clip_obs:
                v = -clip_obs
            v = np.float64(np.float32(v))        # VecNormalize returns float32
        else:
            v = np.float64(np.float32(v))        # SB3 feeds float32 tensors
        x[i] = v
    for k in range(len(weights)):
        w = weights[k]
        b = biases[k]
        y = np.dot(w, x) + b                     # BLAS gemv in float64
        code = acts[k]
        p0 = act_params[k, 0]
        p1 = act_params[k, 1]
        for j in range(y.shape[0]):
            s = y[j]
            if code == 1:
                s = math.tanh(s)
            elif code == 2:
                s = s if s > 0.0 else 0.0
            elif code == 3:
                s = s if s >= 0.0 else p0 * s
            elif code == 4:
                s = s if s > 0.0 else p0 * (math.exp(s) - 1.0)
            elif code == 5:
                s = p0 if s < p0 else (p1 if s > p1 else s)
            y[j] = s
        x = y
    for j in range(x.shape[0]):
        if not math.isfinite(x[j]):
            return np.empty(0), _OVERFLOW
    if head == 3:
        best = 0
        for j in range(1, x.shape[0]):
            if x[j] > x[best]:
                best = j
        out = np.empty(1)
        out[0] = best
        return out, _OK
    out = np.empty(x.shape[0])
    for j in range(x.shape[0]):
        a = x[j]
        if head == 1:
            a = math.tanh(a)
        if head == 0:
            a = low[j] if a < low[j] else (high[j] if a > high[j] else a)
        else:
            a = low[j] + 0.5 * (a + 1.0) * (high[j] - low[j])
        out[j] = a
    return out, _OK


@dataclass
class ExportedPolicy:
    """A deterministic MLP policy as arrays, with an SB3-style ``predict``.

    Attributes:
        weights: per Linear layer, (out, in) float64 weight matrices.
        biases: per Linear layer, (out,) float64 biases.
        activations: per Linear layer, the activation after it (a key of :data:`ACTIVATIONS`).
        activation_params: per layer (p0, p1): LeakyReLU slope / ELU alpha in p0, Hardtanh
            (min, max).
        head: a key of :data:`HEADS`.
        obs_shape: the observation shape (a 1-D Box).
        obs_low, obs_high: the observation space's Box bounds (float64 of ``obs_shape``, finite
            or ±inf), or None (a version-1 file: no bounds, :meth:`predict` checks finiteness
            and float32's range only).
        obs_mean, obs_var, epsilon, clip_obs: VecNormalize's frozen statistics, or None
            (``obs_mean is None``: raw observations).
        low, high: the Box action bounds (float64), or None for a Discrete action space.
        n_actions: the size of the Discrete action space, or None for a Box.
        meta: where it came from (algo, SB3 version, source file).
    """

    weights: list[np.ndarray]
    biases: list[np.ndarray]
    activations: list[str]
    activation_params: list[tuple[float, float]]
    head: str
    obs_shape: tuple[int, ...]
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None
    epsilon: float = 1e-8
    clip_obs: float = 10.0
    low: np.ndarray | None = None
    high: np.ndarray | None = None
    n_actions: int | None = None
    meta: dict = field(default_factory=dict)
    obs_low: np.ndarray | None = None
    obs_high: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._validate()
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)   # noqa: E731
        self._weights = tuple(f64(w) for w in self.weights)
        self._biases = tuple(f64(b) for b in self.biases)
        self._acts = np.array([ACTIVATIONS[a] for a in self.activations], dtype=np.int64)
        self._act_params = np.array(self.activation_params, dtype=np.float64).reshape(-1, 2)
        n_in = int(np.prod(self.obs_shape))
        self._norm = self.obs_mean is not None
        if self._norm:
            self._mean = f64(self.obs_mean).reshape(n_in)
            self._scale = np.sqrt(f64(self.obs_var).reshape(n_in) + self.epsilon)
        else:
            self._mean = self._scale = np.zeros(n_in)
        self._head = HEADS[self.head]
        if self.n_actions is None:
            self._low, self._high = f64(self.low), f64(self.high)
            self._action_shape = self._low.shape
        else:
            self._low = self._high = np.zeros(0)
        self._n_in = n_in
        # the one compiled check of predict: [-limit, limit], within the observation space's
        # bounds where they are known; limit keeps out what the network cannot read (beyond
        # float32 for raw observations) and ±inf (what normalisation would clip silently)
        limit = FLOAT64_MAX if self._norm else FLOAT32_MAX
        self._box = np.array([np.full(n_in, -limit), np.full(n_in, limit)])
        if self.obs_low is not None:
            self._obs_low, self._obs_high = f64(self.obs_low).reshape(n_in), f64(self.obs_high).reshape(n_in)
            self._box = np.ascontiguousarray([np.maximum(self._box[0], self._obs_low),
                                              np.minimum(self._box[1], self._obs_high)])

    @property
    def format_version(self) -> int:
        """The .npz format it is saved in: :data:`FORMAT_VERSION` with observation bounds, 1 without."""
        return FORMAT_VERSION if self.obs_low is not None else 1

    def _validate(self) -> None:
        """Every field checked, named in the message: a TypeError for the wrong kind, a ValueError
        for a value out of range (non-finite arrays, var + epsilon ≤ 0, low > high, ...)."""
        self.obs_shape = _obs_shape(self.obs_shape)
        lists = {"weights": self.weights, "biases": self.biases, "activations": self.activations,
                 "activation_params": self.activation_params}
        for name, value in lists.items():
            if not isinstance(value, (list, tuple)):
                raise TypeError(f"{name}: expected a list (one entry per Linear layer), got {type(value).__name__}")
        if not self.weights or len({len(v) for v in lists.values()}) != 1:
            raise ValueError("ExportedPolicy: weights, biases, activations and activation_params must be "
                             f"non-empty lists of one length, got {len(self.weights)}, {len(self.biases)}, "
                             f"{len(self.activations)}, {len(self.activation_params)}")
        n = self.obs_shape[0]
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            w, b = _real_array(f"layer {k}: weights", w), _real_array(f"layer {k}: biases", b)
            if w.ndim != 2 or b.shape != (w.shape[0],) or w.shape[1] != n or w.shape[0] < 1:
                raise ValueError(f"layer {k}: expected weights (out, {n}) and biases (out,), got {w.shape} and "
                                 f"{b.shape}")
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ValueError(f"layer {k}: weights or biases are not finite")
            n = w.shape[0]
        for a in self.activations:
            if not isinstance(a, str) or a not in ACTIVATIONS:
                raise ValueError(f"activations: unknown {a!r}; expected one of {sorted(ACTIVATIONS)}")
        params = _real_array("activation_params", self.activation_params)
        if params.shape != (len(self.weights), 2) or not np.all(np.isfinite(params)):
            raise ValueError(f"activation_params: expected one finite pair (p0, p1) per layer, got "
                             f"{self.activation_params!r}")
        for k, (a, (p0, p1)) in enumerate(zip(self.activations, params)):
            if a == "hardtanh" and not p0 < p1:
                raise ValueError(f"activation_params: layer {k}'s hardtanh needs min < max, got ({p0}, {p1})")
        if not isinstance(self.head, str) or self.head not in HEADS:
            raise ValueError(f"head: expected one of {sorted(HEADS)}, got {self.head!r}")
        if (self.head == "argmax") != (self.n_actions is not None):
            raise ValueError(f"head {self.head!r}: argmax goes with a Discrete space (n_actions), the others "
                             f"with a Box (low, high); got n_actions={self.n_actions!r}")
        if self.n_actions is not None:
            self.n_actions = checks.integer("n_actions", self.n_actions, 1, 2 ** 31)
            if self.n_actions != n:
                raise ValueError(f"n_actions: {self.n_actions} but the last layer has {n} outputs")
            if self.low is not None or self.high is not None:
                raise ValueError("low, high: a Discrete policy (n_actions) has no action bounds; got them")
        else:
            if self.low is None or self.high is None or np.shape(self.low) != (n,) or np.shape(self.high) != (n,):
                raise ValueError(f"low, high: expected two arrays of shape ({n},) like the last layer, got "
                                 f"{None if self.low is None else np.shape(self.low)} and "
                                 f"{None if self.high is None else np.shape(self.high)}")
            low, high = _real_array("low", self.low), _real_array("high", self.high)
            if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
                raise ValueError("low, high: a Box action space with infinite bounds cannot be exported")
            if not np.all(low <= high):
                raise ValueError(f"low, high: expected low <= high element by element, got {low} and {high}")
        self.epsilon = checks.real("epsilon", self.epsilon, 0.0)
        self.clip_obs = checks.real("clip_obs", self.clip_obs, positive=True)
        if (self.obs_mean is None) != (self.obs_var is None):
            raise ValueError("obs_mean, obs_var: give both (a VecNormalize's statistics) or neither, got "
                             f"{'obs_mean' if self.obs_var is None else 'obs_var'} alone")
        if self.obs_mean is not None:
            shape = tuple(self.obs_shape)
            mean, var = _real_array("obs_mean", self.obs_mean), _real_array("obs_var", self.obs_var)
            if mean.shape != shape or var.shape != shape:
                raise ValueError(f"obs_mean, obs_var: expected shape {shape}, got {mean.shape} and {var.shape}")
            if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var))):
                raise ValueError("obs_mean, obs_var: VecNormalize statistics must be finite, got "
                                 f"mean {mean} and var {var}")
            if not (np.all(var >= 0) and np.all(var.astype(np.float64) + self.epsilon > 0)):
                raise ValueError(f"obs_var, epsilon: expected var >= 0 and var + epsilon > 0 (the scale "
                                 f"sqrt(var + epsilon) divides), got var {var} and epsilon={self.epsilon!r}")
        if not isinstance(self.meta, dict):
            raise TypeError(f"meta: expected a dict, got {type(self.meta).__name__}")
        if (self.obs_low is None) != (self.obs_high is None):
            raise ValueError("obs_low, obs_high: give both (the observation space's bounds) or neither, got "
                             f"{'obs_low' if self.obs_high is None else 'obs_high'} alone")
        if self.obs_low is not None:
            shape = tuple(self.obs_shape)
            bounds = {}
            for name, value in (("obs_low", self.obs_low), ("obs_high", self.obs_high)):
                a = _real_array(name, value)
                if a.shape != shape:
                    raise ValueError(f"{name}: expected shape {shape} (obs_shape), got {a.shape}")
                if np.any(np.isnan(a)):
                    raise ValueError(f"{name}: expected numbers or ±inf, got NaN at "
                                     f"{[int(j) for j in np.flatnonzero(np.isnan(a))]}")
                bounds[name] = a.astype(np.float64)
            low, high = bounds["obs_low"], bounds["obs_high"]
            if not np.all(low <= high):
                bad = [int(j) for j in np.flatnonzero(~(low <= high))]
                raise ValueError("obs_low, obs_high: expected obs_low <= obs_high element by element, got "
                                 + ", ".join(f"[{j}] {float(low[j])!r} > {float(high[j])!r}" for j in bad))

    # --- deciding ---------------------------------------------------------------------------------------------

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's ``predict`` for one observation: (action, None). Deterministic only. A vector
        env's batch of one observation gets the action with its leading axis
        (``baselines.registry.unbatched``).

        ``episode_start`` is checked (``baselines.registry.check_predict_arguments``); the
        forward pass keeps no state, so a new episode changes nothing.

        Raises:
            ValueError: ``observation`` is not a real array of the exported shape; an element
                is NaN, ±inf or outside the observation space's bounds (``obs_low``,
                ``obs_high``: ``baselines.registry.outside_observation_space``'s message, the
                words of every observation check of the project); without normalisation an
                element beyond ±:data:`FLOAT32_MAX` (what SB3's float32 tensors hold); the
                network's output for it is not finite (an overflow: the action would be NaN);
                ``deterministic`` is False or ``state`` not None. An export without bounds (a
                version-1 file) checks the elements for NaN, ±inf and (without normalisation)
                float32's range only.
            TypeError: ``deterministic`` or ``episode_start`` of another type.
        """
        observation, batch = unbatched(observation, self.obs_shape)
        check_predict_arguments(state, episode_start, deterministic)
        if not deterministic:
            raise ValueError("deterministic: the exported policy is the deterministic decision; got False")
        obs = np.asarray(observation)
        if obs.shape != self.obs_shape or obs.dtype.kind not in "fiu":
            raise ValueError(f"observation: expected a numeric array of shape {self.obs_shape}, got "
                             f"{obs.dtype} {obs.shape}")
        x = obs.astype(np.float64).reshape(self._n_in)
        out, status = _forward(x, self._box, self._mean, self._scale, float(self.clip_obs), self._norm, self._weights,
                               self._biases, self._acts, self._act_params, self._head, self._low, self._high)
        if status == _OUTSIDE:
            self._refuse(x)
        if status == _OVERFLOW:
            raise ValueError(f"observation: the network's output overflows (not finite) for {checks.show(obs)}: "
                             "the observation is far outside the range the policy was trained on")
        if self.n_actions is not None:
            return batched(np.array(int(out[0]), dtype=np.int64), batch), None
        return batched(out.astype(np.float32).reshape(self._action_shape), batch), None

    def _refuse(self, x: np.ndarray) -> None:
        """The ValueError for ``x``, which the compiled check refused: an element outside the
        observation space (NaN, ±inf included), else (without bounds, or within them) one that is
        not finite or beyond float32's range."""
        if self.obs_low is not None and not np.all(np.isfinite(x) & (self._obs_low <= x) & (x <= self._obs_high)):
            raise outside_observation_space(x, self._obs_low, self._obs_high,
                                            [f"observation[{j}]" for j in range(self._n_in)])
        bad = [j for j in range(x.shape[0]) if not np.isfinite(x[j])]
        if bad:
            raise ValueError(f"observation: expected finite elements, got "
                             f"{', '.join(f'[{j}] = {float(x[j])!r}' for j in bad)}")
        bad = [j for j in range(x.shape[0]) if abs(x[j]) > FLOAT32_MAX]
        raise ValueError(f"observation: {', '.join(f'[{j}] = {float(x[j])!r}' for j in bad)} beyond float32's range "
                         f"±{FLOAT32_MAX:.4g} (the policy reads float32 observations)")

    def reset(self) -> None:
        """Stateless: nothing to reset (the benchmark calls it before each case)."""

    # --- files ------------------------------------------------------------------------------------------------

    def save(self, path: str | Path, name: str = "path") -> Path:
        """Write the arrays to ``path`` (.npz) atomically (``qtoc_envs.files.write_atomic``, through
        ``.<name>.<pid>@<host>.tmp`` as ``agents.run_folder``'s files); returns the path.

        Raises:
            ValueError: naming ``name`` (the caller's word for ``path``, e.g. ``out``): ``path`` does
                not end in .npz, is a folder, its folder does not exist or cannot be written; or
                ``meta`` is not JSON.
        """
        path = _npz_target(name, path)
        arrays: dict[str, np.ndarray] = {}
        for k, (w, b) in enumerate(zip(self.weights, self.biases)):
            arrays[f"w{k}"] = np.asarray(w, dtype=np.float32 if np.asarray(w).dtype == np.float32 else np.float64)
            arrays[f"b{k}"] = np.asarray(b, dtype=arrays[f"w{k}"].dtype)
        arrays["activation_params"] = np.array(self.activation_params, dtype=np.float64).reshape(-1, 2)
        if self.obs_mean is not None:
            arrays["obs_mean"] = np.asarray(self.obs_mean, dtype=np.float64)
            arrays["obs_var"] = np.asarray(self.obs_var, dtype=np.float64)
        if self.n_actions is None:
            arrays["low"] = np.asarray(self.low, dtype=np.float64)
            arrays["high"] = np.asarray(self.high, dtype=np.float64)
        if self.obs_low is not None:
            arrays["obs_low"] = np.asarray(self.obs_low, dtype=np.float64)
            arrays["obs_high"] = np.asarray(self.obs_high, dtype=np.float64)
        header = {"format": self.format_version, "layers": len(self.weights), "activations": list(self.activations),
                  "head": self.head, "obs_shape": list(self.obs_shape), "epsilon": float(self.epsilon),
                  "clip_obs": float(self.clip_obs), "n_actions": self.n_actions, "meta": self.meta}
        try:
            arrays["header"] = np.array(json.dumps(header, allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"meta: expected JSON values (str, finite numbers, lists, dicts): {exc}") from None
        try:
            files.write_atomic(path, lambda f: np.savez(f, **arrays), tmp=files.pid_tmp)
        except OSError as exc:
            raise ValueError(f"{name}: cannot write {str(path)!r}: {exc.strerror or exc}") from None
        return path


def _obs_shape(value: Any) -> tuple[int]:
    """``obs_shape`` as a tuple of one positive int (a list or tuple of an integer)."""
    if not isinstance(value, (tuple, list)) or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool)
                                                      for v in value):
        raise TypeError(f"obs_shape: expected a 1-D shape, a tuple (n,) of one positive integer, got "
                        f"{type(value).__name__} {checks.show(value)}")
    if len(value) != 1 or value[0] < 1:
        raise ValueError(f"obs_shape: expected a 1-D observation, a tuple (n,) with n >= 1, got {tuple(value)}")
    return (int(value[0]),)


def _real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as an array of real numbers (not bools, strings or objects), else a TypeError naming it."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array of real numbers: {exc}") from None
    if a.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected an array of real numbers, got dtype {a.dtype}")
    return a


def _npz_target(name: str, path: str | Path) -> Path:
    """``path`` as a .npz file to write: its folder exists and it is no folder itself."""
    try:
        path = Path(path)
    except TypeError:
        raise TypeError(f"{name}: expected a path, got {type(path).__name__}") from None
    if path.suffix != ".npz":
        raise ValueError(f"{name}: expected a file name ending in .npz, got {str(path)!r}")
    if path.is_dir():
        raise ValueError(f"{name}: {str(path)!r} is a folder; expected a .npz file name")
    if not path.parent.is_dir():
        raise ValueError(f"{name}: no folder {str(path.parent)!r} to write {path.name} in")
    return path


def load(path: str | Path) -> ExportedPolicy:
    """An :class:`ExportedPolicy` from a file written by :meth:`ExportedPolicy.save`.

    Every part is checked (:meth:`ExportedPolicy._validate`): the header's fields and the arrays
    it names, no others, finite statistics, weights and action bounds; a version-2 file's
    observation bounds ``obs_low`` / ``obs_high`` (float64 of ``obs_shape``, no NaN, low ≤ high;
    ±inf allowed). A version-1 file has none (:attr:`ExportedPolicy.obs_low` None).

    Raises:
        ValueError: no such file, a file that cannot be read (cut, empty, no .npz), not an
            exported policy, another format version, or a field out of range; the message
            names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no exported policy at {str(path)!r}"
                         + (" (a folder)" if path.is_dir() else ""))
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"a single {type(z).__name__}, not an .npz archive")
        with z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:   # noqa: BLE001 - BadZipFile, EOFError, zlib.error, OSError, pickled data
        raise ValueError(f"{path}: cannot read it as an exported policy (.npz): {type(exc).__name__}: {exc}") from None
    if "header" not in arrays:
        raise ValueError(f"{path}: not an exported policy (no header)")
    hv = arrays.pop("header")
    if hv.shape != () or hv.dtype.kind != "U":
        raise ValueError(f"{path}: header: expected a JSON string, got {hv.dtype} of shape {hv.shape}")
    try:
        h = json.loads(str(hv))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: header: not JSON ({exc})") from None
    if not isinstance(h, dict):
        raise ValueError(f"{path}: header: expected a JSON object, got {checks.show(h)}")
    fmt = h.get("format")
    if isinstance(fmt, bool) or not isinstance(fmt, int) or fmt not in FORMATS:
        raise ValueError(f"{path}: format {fmt!r}, this code reads {' or '.join(map(str, FORMATS))} (an integer)")
    missing = [k for k in HEADER_KEYS if k not in h]
    unknown = sorted(set(h) - set(HEADER_KEYS) - {"meta"})
    if missing or unknown:
        raise ValueError(f"{path}: header: " + "; ".join(
            ([f"missing {missing}"] if missing else []) + ([f"unknown fields {unknown}"] if unknown else [])))
    n = h["layers"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"{path}: header: layers: expected a positive integer, got {checks.show(n)}")
    layer_names = [f"{c}{k}" for k in range(n) for c in "wb"]
    names = set(layer_names) | {"activation_params"}
    names |= {"obs_mean", "obs_var"} & set(arrays)
    names |= {"low", "high"} & set(arrays)
    if fmt >= 2:
        names |= {"obs_low", "obs_high"}
    absent = [k for k in sorted(names) if k not in arrays]
    extra = sorted(set(arrays) - names)
    if absent or extra:
        raise ValueError(f"{path}: header: layers = {n}, the arrays do not fit it: " + "; ".join(
            ([f"missing {checks.show(absent)}"] if absent else []) + ([f"unexpected {checks.show(extra)}"] if extra else [])))
    params = arrays["activation_params"]
    if params.ndim != 2 or params.shape[1:] != (2,):
        raise ValueError(f"{path}: activation_params: expected shape ({n}, 2), got {params.shape}")
    for k in ("obs_low", "obs_high"):
        if k in arrays and arrays[k].dtype != np.float64:
            raise ValueError(f"{path}: {k}: expected a float64 array (the observation space's bounds), got "
                             f"{arrays[k].dtype}")
    try:
        return ExportedPolicy(
            weights=[arrays[f"w{k}"] for k in range(n)], biases=[arrays[f"b{k}"] for k in range(n)],
            activations=h["activations"], activation_params=[tuple(p) for p in params],
            head=h["head"], obs_shape=h["obs_shape"],
            obs_mean=arrays.get("obs_mean"), obs_var=arrays.get("obs_var"),
            epsilon=h["epsilon"], clip_obs=h["clip_obs"],
            low=arrays.get("low"), high=arrays.get("high"),
            n_actions=h["n_actions"], meta=h.get("meta", {}),
            obs_low=arrays.get("obs_low"), obs_high=arrays.get("obs_high"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


# --- reading an SB3 model ---------------------------------------------------------------------------------------


def _layers(modules, where: str) -> tuple[list, list, list, list]:
    """Linear layers and the activation after each, from a sequence of torch modules."""
    from torch import nn

    weights, biases, acts, params = [], [], [], []
    for m in modules:
        if isinstance(m, nn.Sequential):
            sub = _layers(list(m), where)
            if sub[0]:
                weights += sub[0]
                biases += sub[1]
                acts += sub[2]
                params += sub[3]
            continue
        if isinstance(m, nn.Linear):
            weights.append(m.weight.detach().cpu().numpy().astype(np.float32))
            biases.append(np.zeros(m.out_features, np.float32) if m.bias is None
                          else m.bias.detach().cpu().numpy().astype(np.float32))
            acts.append("identity")
            params.append((0.0, 0.0))
            continue
        if isinstance(m, (nn.Identity, nn.Flatten)):
            continue
        if isinstance(m, nn.Dropout):            # eval mode: identity (SB3 predict sets eval mode)
            continue
        kinds = ((nn.Tanh, "tanh", lambda m: (0.0, 0.0)), (nn.ReLU, "relu", lambda m: (0.0, 0.0)),
                 (nn.LeakyReLU, "leaky_relu", lambda m: (float(m.negative_slope), 0.0)),
                 (nn.ELU, "elu", lambda m: (float(m.alpha), 0.0)),
                 (nn.Hardtanh, "hardtanh", lambda m: (float(m.min_val), float(m.max_val))))
        for cls, name, par in kinds:
            if type(m) is cls:
                if not acts or acts[-1] != "identity":
                    raise TypeError(f"{where}: {type(m).__name__} must follow a Linear layer (two activations in a "
                                    "row, or one first, cannot be exported)")
                acts[-1] = name
                params[-1] = par(m)
                break
        else:
            raise TypeError(f"{where}: cannot export a {type(m).__name__} layer; supported: Linear, "
                            f"{', '.join(sorted(ACTIVATIONS))}, Flatten, Dropout")
    return weights, biases, acts, params


def _check_extractor(fe, where: str) -> None:
    from stable_baselines3.common.torch_layers import FlattenExtractor

    if not isinstance(fe, FlattenExtractor):
        raise TypeError(f"{where}: only MLP policies (FlattenExtractor) can be exported, got {type(fe).__name__}")


def _network(policy) -> tuple[list, list, list, list, str, bool]:
    """(weights, biases, activations, params, where, squashed-by-head) of the deterministic path."""
    from stable_baselines3.common import distributions as d
    from stable_baselines3.common.policies import ActorCriticPolicy

    name = type(policy).__name__
    if isinstance(policy, ActorCriticPolicy):
        fe = policy.pi_features_extractor if not policy.share_features_extractor else policy.features_extractor
        _check_extractor(fe, name)
        dist = policy.action_dist
        if not isinstance(dist, (d.DiagGaussianDistribution, d.StateDependentNoiseDistribution,
                                 d.CategoricalDistribution)):
            raise TypeError(f"{name}: cannot export the action distribution {type(dist).__name__}; supported: "
                            "DiagGaussian, StateDependentNoise (Box), Categorical (Discrete)")
        w, b, a, p = _layers([policy.mlp_extractor.policy_net, policy.action_net], name)
        squash = isinstance(dist, d.StateDependentNoiseDistribution) and dist.bijector is not None
        return w, b, a, p, name, squash
    if hasattr(policy, "q_net") and hasattr(policy.q_net, "q_net"):           # DQN
        _check_extractor(policy.q_net.features_extractor, name)
        w, b, a, p = _layers([policy.q_net.q_net], name)
        return w, b, a, p, name, False
    actor = getattr(policy, "actor", None)
    if actor is not None and hasattr(actor, "latent_pi"):                     # SAC, TQC
        _check_extractor(actor.features_extractor, name)
        dist = actor.action_dist
        if not isinstance(dist, (d.SquashedDiagGaussianDistribution, d.StateDependentNoiseDistribution)):
            raise TypeError(f"{name}: cannot export the actor distribution {type(dist).__name__}")
        if isinstance(dist, d.StateDependentNoiseDistribution) and dist.bijector is None:
            raise TypeError(f"{name}: a gSDE actor without squashing cannot be exported")
        w, b, a, p = _layers([actor.latent_pi, actor.mu], name)
        return w, b, a, p, name, True
    if actor is not None and hasattr(actor, "mu"):                            # TD3 (DDPG)
        _check_extractor(actor.features_extractor, name)
        w, b, a, p = _layers([actor.mu], name)
        return w, b, a, p, name, False
    raise TypeError(f"policy: cannot export a {name}; supported: ActorCriticPolicy (PPO, A2C), DQN's QNetwork, "
                    "SAC/TQC and TD3 actors")


def export(model, vec_normalize=None, meta: dict | None = None) -> ExportedPolicy:
    """The deterministic decision of an SB3 ``model`` (and its ``VecNormalize``) as an :class:`ExportedPolicy`.

    Args:
        model: a stable-baselines3 (or sb3-contrib) algorithm with an MLP policy.
        vec_normalize: the ``VecNormalize`` the model was trained in (its observation
            statistics are frozen into the export; reward normalisation plays no part in
            deciding), or None for raw observations.
        meta: extra provenance stored with the arrays.

    The export holds the observation space's Box bounds (``obs_low``, ``obs_high``, float64):
    its ``predict`` refuses an observation outside them.

    Raises:
        TypeError: a policy, space or layer that cannot be exported (named in the message).
    """
    from gymnasium import spaces

    if getattr(model, "policy", None) is None:
        raise TypeError(f"model: expected an SB3 algorithm with .policy, got {type(model).__name__}")
    policy = model.policy
    if getattr(policy, "lstm_actor", None) is not None:
        raise TypeError("model: recurrent policies cannot be exported")
    obs_space, act_space = policy.observation_space, policy.action_space
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise TypeError(f"observation space: expected a 1-D Box, got {obs_space}")
    w, b, a, p, where, squash = _network(policy)
    if isinstance(act_space, spaces.Discrete):
        if int(act_space.start) != 0:
            raise TypeError(f"action space: a Discrete space must start at 0, got start={act_space.start}")
        head, low, high, n_act = "argmax", None, None, int(act_space.n)
    elif isinstance(act_space, spaces.Box) and len(act_space.shape) == 1:
        n_act = None
        low, high = act_space.low.astype(np.float64), act_space.high.astype(np.float64)
        if squash:
            head = "squash_unscale"
        elif policy.squash_output:
            head = "unscale"
        else:
            head = "clip"
    else:
        raise TypeError(f"action space: expected Discrete or a 1-D Box, got {act_space}")
    mean = var = None
    eps, clip = 1e-8, 10.0
    if vec_normalize is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        if not isinstance(vec_normalize, VecNormalize):
            raise TypeError(f"vec_normalize: expected a VecNormalize or None, got {type(vec_normalize).__name__}")
        if vec_normalize.norm_obs:
            rms = vec_normalize.obs_rms
            if isinstance(rms, dict):
                raise TypeError("vec_normalize: dict observations cannot be exported")
            mean, var = np.array(rms.mean, dtype=np.float64), np.array(rms.var, dtype=np.float64)
            eps, clip = float(vec_normalize.epsilon), float(vec_normalize.clip_obs)
    import stable_baselines3

    info = {"algo": type(model).__name__, "policy": where, "sb3": stable_baselines3.__version__,
            "normalized": mean is not None}
    info.update(meta or {})
    return ExportedPolicy(weights=w, biases=b, activations=a, activation_params=p, head=head,
                          obs_shape=tuple(int(s) for s in obs_space.shape), obs_mean=mean, obs_var=var, epsilon=eps,
                          clip_obs=clip, low=low, high=high, n_actions=n_act, meta=info,
                          obs_low=np.asarray(obs_space.low, dtype=np.float64),
                          obs_high=np.asarray(obs_space.high, dtype=np.float64))


#: Keys of a saved model's ``data`` that tell algorithms with one policy class apart (PPO, A2C and
#: TRPO all save an ActorCriticPolicy): the zip is algorithm X only when X's markers are in it and
#: no algorithm of the same policy class has more markers there. A2C has none (its keys are PPO's
#: less these); TD3 and DDPG (TD3 with other defaults) save the same, either name is taken.
MARKERS = {"ppo": ("clip_range", "n_epochs"), "trpo": ("cg_max_steps", "n_critic_updates")}


def _model_data(path: Path) -> dict[str, Any]:
    """The ``data`` JSON of a saved SB3 model, read without loading it."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data").decode())
    except KeyError:
        raise ValueError(f"model: {path} is a zip but not a saved SB3 model (no 'data' in it)") from None
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"model: cannot read {path} as a saved SB3 model (.zip): {type(exc).__name__}: {exc}") from None
    if not isinstance(data, dict) or "policy_class" not in data:
        raise ValueError(f"model: {path}: its 'data' has no policy_class; not a saved SB3 model")
    return data


def model_algos(path: str | Path) -> list[str]:
    """The names (``agents.algos``) of the algorithms that could have saved the model at ``path``,
    from its policy class and :data:`MARKERS`; more than one only where they save the same
    (TD3 and DDPG).

    Raises:
        ValueError: ``path`` is no readable SB3 model, or of a policy class no algorithm knows.
    """
    from stable_baselines3.common.save_util import json_to_data

    from .algos import ALGOS

    path = Path(path)
    data = _model_data(path)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # json_to_data warns and skips what it cannot unpickle
        pc = json_to_data(json.dumps({"policy_class": data["policy_class"]})).get("policy_class")
    if not isinstance(pc, type):
        raise ValueError(f"model: {path}: cannot read its policy class")
    fits: dict[str, int] = {}                  # algo → depth of the policy class it knows pc by
    for name, algo in ALGOS.items():
        try:
            known = algo.cls().policy_aliases.values()
        except ImportError:
            continue
        depths = [len(c.__mro__) for c in known if issubclass(pc, c)]
        if depths:
            fits[name] = max(depths)
    if not fits:
        raise ValueError(f"model: {path}: its policy class {pc.__name__} is none of {sorted(ALGOS)}'s")
    deepest = max(fits.values())
    named = [a for a, d in fits.items() if d == deepest and all(k in data for k in MARKERS.get(a, ()))]
    most = max(len(MARKERS.get(a, ())) for a in named)
    return sorted(a for a in named if len(MARKERS.get(a, ())) == most)


def load_sb3(path: str | Path, algo: str):
    """Load a saved SB3 / sb3-contrib model of algorithm ``algo`` on the CPU.

    ``algo``: a name ``agents.algos`` knows (``ppo``, ``tqc``, ``ppo_lstm``, its alias
    ``recurrentppo``; case-insensitive, so also the class names PPO, TQC).

    Raises:
        ValueError: an unknown ``algo``, no model file at ``path`` (a folder, a missing file),
            a file that is no SB3 model, a model another algorithm saved (:func:`model_algos`),
            or one that fails to load (the message names the file).
    """
    from .algos import get_algo
    from .run_folder import _load_model

    spec = get_algo(algo)
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"model: {str(path)!r} is a folder; expected a saved model .zip (e.g. {path / 'model.zip'})")
    if not path.is_file():
        raise ValueError(f"model: no file {str(path)!r}")
    saved = model_algos(path)
    if spec.name not in saved:
        raise ValueError(f"algo: {path} was saved by {' or '.join(saved)}, not {spec.name}; pass --algo {saved[0]}")
    try:
        spec.cls()
    except ImportError as exc:
        raise ValueError(str(exc)) from None
    return _load_model(spec, path, "cpu", "--algo")


def load_vec_normalize(path: str | Path):
    """The ``VecNormalize`` statistics pickled by SB3 (``VecNormalize.save``), without an env.

    Raises:
        ValueError: no file at ``path``, or one that is not a pickled VecNormalize (named).
    """
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"vecnormalize: no file {str(path)!r}" + (" (a folder)" if path.is_dir() else ""))
    try:
        with open(path, "rb") as f:
            vn = pickle.load(f)
    except Exception as exc:     # noqa: BLE001 - UnpicklingError, EOFError, a class that no longer exists
        raise ValueError(f"vecnormalize: cannot read {path} as a pickled VecNormalize: {type(exc).__name__}: "
                         f"{exc}") from None
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"vecnormalize: {path}: expected a pickled VecNormalize, got {type(vn).__name__}")
    return vn


def statistics_beside(model_path: str | Path) -> list[Path]:
    """The VecNormalize pickles in the model's folder (``*vecnormalize*.pkl``: ``vecnormalize.pkl``,
    ``best_vecnormalize.pkl``, the checkpoints' ``model_vecnormalize_<n>_steps.pkl``)."""
    return sorted(Path(model_path).parent.glob("*vecnormalize*.pkl"))


def export_file(model_path: str | Path, algo: str, vecnormalize_path: str | Path | None = None,
                out: str | Path | None = None, *, no_vecnormalize: bool = False) -> Path:
    """Export a saved model (and its ``vecnormalize.pkl``) to ``out`` (default :func:`export_path`).

    A model trained under normalisation decides on normalised observations: exported without
    its statistics it is a different policy. So where VecNormalize pickles lie beside the model
    (:func:`statistics_beside`) one of them must be given, or ``no_vecnormalize`` say that raw
    observations are meant.

    Raises:
        ValueError: any input that does not work (the model, ``algo``, the statistics, ``out``),
            named, before anything is written.
        TypeError: a model that cannot be exported (recurrent, CNN, other layers).
    """
    model_path = Path(model_path)
    if vecnormalize_path is not None and no_vecnormalize:
        raise ValueError("vecnormalize: given together with no_vecnormalize; pass one of them")
    model = load_sb3(model_path, algo)
    target = _npz_target("out", Path(out) if out is not None else export_path(model_path))
    beside = statistics_beside(model_path)
    if vecnormalize_path is None and beside and not no_vecnormalize:
        raise ValueError(f"vecnormalize: {model_path} has normalisation statistics beside it "
                         f"({', '.join(p.name for p in beside)}); pass the one it was trained with "
                         "(--vecnormalize) or --no-vecnormalize for a policy on raw observations")
    vn = load_vec_normalize(vecnormalize_path) if vecnormalize_path is not None else None
    if vn is not None and vn.norm_obs and tuple(np.shape(vn.obs_rms.mean)) != tuple(model.observation_space.shape):
        raise ValueError(f"vecnormalize: {vecnormalize_path}: statistics of shape {np.shape(vn.obs_rms.mean)} do "
                         f"not fit the model's observation space {model.observation_space}")
    try:
        pol = export(model, vn, meta={"source": model_path.name})
    except ValueError as exc:
        raise ValueError(f"{model_path}" + (f" with {vecnormalize_path}" if vn is not None else "") + f": {exc}") \
            from None
    path = pol.save(target, "out")
    print(f"wrote {path}")
    return path


def export_path(model_path: str | Path) -> Path:
    """Where the export of ``model_path`` lives: ``<stem>_export.npz`` beside it."""
    p = Path(model_path)
    return p.with_name(p.stem + "_export.npz")


def _digest(*paths: Path | None) -> str:
    import hashlib

    h = hashlib.sha256()
    for p in paths:
        if p is not None and Path(p).is_file():
            h.update(Path(p).read_bytes())
    return h.hexdigest()


class ExportedModel:
    """An :class:`ExportedPolicy` in the place of a run's SB3 model: ``predict`` and the spaces."""

    def __init__(self, policy: ExportedPolicy, observation_space, action_space) -> None:
        self.policy, self.observation_space, self.action_space = policy, observation_space, action_space

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self.policy.predict(observation, state=state, episode_start=episode_start, deterministic=deterministic)


def exported_run(run, save: bool = True):
    """A copy of an ``agents.run_folder.Run`` that decides through its export.

    The export (network and normalisation) is read from ``<model>_export.npz`` beside the
    model when that file was made from the same model and statistics files (a SHA-256 of
    both in its meta; a version-1 file is read as such, without observation bounds), else made
    (:func:`export`, with the observation space's bounds) and, with ``save``, written there in
    format :data:`FORMAT_VERSION`. The copy's ``vecnormalize`` is None: the normalisation is
    part of the export.

    Raises:
        TypeError: the run's policy cannot be exported (recurrent, CNN, other layers).
    """
    import dataclasses

    digest = _digest(run.model_path, run.vecnormalize_path if run.vecnormalize is not None else None)
    path = export_path(run.model_path)
    pol = None
    if path.is_file():
        try:
            cached = load(path)
        except ValueError:
            cached = None
        if cached is not None and cached.meta.get("sha256") == digest:
            pol = cached
    if pol is None:
        pol = export(run.model, run.vecnormalize, meta={"source": run.model_path.name, "sha256": digest})
        if save:
            pol.save(path)
    model = ExportedModel(pol, run.model.observation_space, run.model.action_space)
    return dataclasses.replace(run, model=model, vecnormalize=None)


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module docstring): 0 when the export is written, 2 after a usage
    error (printed, naming the argument or file; nothing written), 130 after Ctrl-C (nothing written)."""
    from .algos import ALGOS

    ap = argparse.ArgumentParser(prog="python -m agents.export", description=__doc__.split("\n\n")[0])
    ap.add_argument("model", help="a saved SB3 model (.zip)")
    ap.add_argument("--algo", required=True,
                    help=f"the algorithm that saved it: one of {sorted(ALGOS)} (agents.algos; case-insensitive)")
    norm = ap.add_mutually_exclusive_group()
    norm.add_argument("--vecnormalize", default=None, help="the VecNormalize pickle saved beside the model")
    norm.add_argument("--no-vecnormalize", action="store_true",
                      help="export for raw observations although normalisation statistics lie beside the model")
    ap.add_argument("--out", default=None, help="output .npz (default: <model>_export.npz beside the model)")
    args = ap.parse_args(argv)

    def work() -> None:
        export_file(args.model, args.algo, args.vecnormalize, args.out, no_vecnormalize=args.no_vecnormalize)

    try:
        return files.exit_status(work)                            # Ctrl-C: 130
    except (ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
