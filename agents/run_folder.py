"""Load a trained agent's folder — ``agents.train``'s layout or rl-zoo3's — as one :class:`Run`.

``agents.train`` layout (``<out>/``)::

    model.zip            the final model
    best_model.zip       the best model on the validation seeds (if evaluation ran)
    best_vecnormalize.pkl  the normalisation statistics at that evaluation (if normalised)
    vecnormalize.pkl     the final normalisation statistics (if normalised)
    config.json          {"env_id", "env_kwargs", "algo", "hyperparams", "seed", "n_envs",
                          "timesteps", "normalize", "versions", "git_commit", "cpu_seconds",
                          "wall_seconds"}
    evaluations.csv      timesteps, case, t_target, ratio, settled (one row per validation case)

rl-zoo3 layout (``logs/<algo>/<env_name>_<k>/``, ``env_name`` the id with ``/`` → ``-``)::

    <env_name>.zip, best_model.zip
    <env_name>/vecnormalize.pkl, <env_name>/config.yml, <env_name>/args.yml (env, algo, env_kwargs)

:func:`load_run` reads either and returns the model with its normalisation statistics frozen
(``training=False``, ``norm_reward=False``), the env id, env kwargs and algorithm. ``which``
picks the model: ``"final"``, ``"best"`` or ``"auto"`` (best when the folder has one: it was
chosen on validation seeds, not on the benchmark's cases). A path to a ``.zip`` inside a run
folder loads that file with the folder's configuration.
"""
from __future__ import annotations

import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from baselines.registry import check_observation_within, check_predict_arguments

from .algos import get_algo
from .envs import evaluation_kwargs, kwarg_defaults, plant_mismatches

CONFIG_KEYS = ("env_id", "env_kwargs", "algo", "hyperparams", "seed", "n_envs", "timesteps", "normalize",
               "validation", "versions", "git_commit", "cpu_seconds", "wall_seconds")
#: The keys of config.json's ``validation``: the evaluation period (timesteps; 0: none), the
#: number of validation cases and their bounds' ``case_bound`` mode (``agents.train.train``).
VALIDATION_KEYS = ("freq", "cases", "bounds")
EVALUATION_COLUMNS = ("timesteps", "case", "t_target", "ratio", "settled", "admissible")
WHICH = ("auto", "final", "best")


@dataclass
class Run:
    """A trained agent: model, frozen normalisation (or None), and what it was trained on."""

    path: Path                    # the run folder
    layout: str                   # "agents" or "rl-zoo3"
    model_path: Path
    model: Any
    vecnormalize: Any | None      # a VecNormalize with training=False, norm_reward=False, no venv
    env_id: str
    env_kwargs: dict[str, Any]
    algo: str
    config: dict[str, Any] = field(default_factory=dict)
    vecnormalize_path: Path | None = None   # the file ``vecnormalize`` was read from

    @property
    def observation_space(self):
        return self.model.observation_space

    @property
    def action_space(self):
        return self.model.action_space

    @property
    def recurrent(self) -> bool:
        return get_algo(self.algo).recurrent

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the model saw it in training (identity without VecNormalize)."""
        if self.vecnormalize is None:
            return obs
        return self.vecnormalize.normalize_obs(obs).astype(np.float32, copy=False)


def _custom_objects() -> dict[str, Any]:
    # schedules are pickled closures; evaluation does not need them (as rl-zoo3's enjoy.py)
    return {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}


def _load_model(cls, model_path: Path, device: str):
    """``cls.load`` on one torch thread: loading builds the network and initialises its weights
    (orthogonal, a QR per layer) before it reads them, and torch's thread pool spinning beside
    other busy processes (a benchmark's workers) makes that 10× slower on a 2-core machine."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return cls.load(model_path, device=device, custom_objects=_custom_objects())
    finally:
        torch.set_num_threads(threads)


def _load_vecnormalize(path: Path, model) -> Any | None:
    if not path.is_file():
        return None
    with open(path, "rb") as f:
        vn = pickle.load(f)
    vn.training = False
    vn.norm_reward = False
    if vn.norm_obs and getattr(vn.obs_rms, "mean", None) is not None:
        shape = tuple(np.shape(vn.obs_rms.mean))
        if shape != tuple(model.observation_space.shape):
            raise ValueError(f"{path}: normalisation statistics of shape {shape} do not fit the model's "
                             f"observation space {model.observation_space}")
    return vn


def _zoo_parts(folder: Path) -> tuple[Path, Path] | None:
    """(model zip, params folder) of an rl-zoo3 run folder, or None."""
    for params in sorted(p for p in folder.iterdir() if p.is_dir() and (p / "args.yml").is_file()):
        model = folder / f"{params.name}.zip"
        if model.is_file():
            return model, params
    return None


def _read_yaml(path: Path) -> Any:
    import yaml

    with open(path) as f:
        # rl-zoo3 writes config.yml with yaml.dump of an OrderedDict (python tags); these are the
        # run folder's own files, as trusted as the pickled model beside them
        return yaml.load(f, Loader=yaml.UnsafeLoader)  # noqa: S506


def _pick(folder: Path, final: Path, which: str) -> Path:
    best = folder / "best_model.zip"
    if which == "best":
        if not best.is_file():
            raise ValueError(f"{folder}: no best_model.zip (evaluation did not run); use which='final'")
        return best
    if which == "auto" and best.is_file():
        return best
    return final


def _resolve(path: Path, which: str) -> tuple[Path, Path | None]:
    """(run folder, explicit model file or None)."""
    if path.is_file() and path.suffix == ".zip":
        return path.parent, path
    if path.is_dir():
        return path, None
    if path.with_suffix(".zip").is_file():
        return path.parent, path.with_suffix(".zip")
    raise ValueError(f"run: no run folder or model file at {str(path)!r}")


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a run folder (either layout) or a model file inside one."""
    p = Path(path)
    folder = p.parent if p.suffix == ".zip" else p
    if not folder.is_dir():
        return False
    return (folder / "config.json").is_file() or _zoo_parts(folder) is not None


def load_run(path: str | Path, which: str = "auto", device: str = "cpu") -> Run:
    """The run at ``path`` (a run folder of either layout, or a ``.zip`` inside one).

    Raises:
        ValueError: no run there, an unknown algorithm, or statistics that do not fit the model.
    """
    if which not in WHICH:
        raise ValueError(f"which: expected one of {WHICH}, got {which!r}")
    folder, explicit = _resolve(Path(path), which)
    if (folder / "config.json").is_file():
        config = json.loads((folder / "config.json").read_text())
        missing = [k for k in ("env_id", "env_kwargs", "algo") if k not in config]
        if missing:
            raise ValueError(f"{folder / 'config.json'}: missing {missing}")
        algo = get_algo(config["algo"])
        model_path = explicit or _pick(folder, folder / "model.zip", which)
        best = model_path.name == "best_model.zip"
        vn_path = folder / ("best_vecnormalize.pkl" if best and (folder / "best_vecnormalize.pkl").is_file()
                            else "vecnormalize.pkl")
        layout, env_id, env_kwargs = "agents", config["env_id"], dict(config["env_kwargs"] or {})
    else:
        parts = _zoo_parts(folder)
        if parts is None:
            raise ValueError(f"run: {str(folder)!r} is neither an agents.train run folder (config.json) nor an "
                             "rl-zoo3 one (<env>.zip and <env>/args.yml)")
        final, params = parts
        args = _read_yaml(params / "args.yml") or {}
        hp = _read_yaml(params / "config.yml") if (params / "config.yml").is_file() else {}
        hp = dict(hp or {})
        algo = get_algo(str(args.get("algo") or folder.parent.name))
        env_id = str(args.get("env") or params.name)
        env_kwargs = dict(args.get("env_kwargs") or hp.get("env_kwargs") or {})
        model_path = explicit or _pick(folder, final, which)
        vn_path = params / "vecnormalize.pkl"
        layout = "rl-zoo3"
        config = {"env_id": env_id, "env_kwargs": env_kwargs, "algo": algo.name, "hyperparams": hp,
                  "seed": args.get("seed"), "n_envs": hp.get("n_envs"), "timesteps": hp.get("n_timesteps"),
                  "normalize": hp.get("normalize", False)}
    if not model_path.is_file():
        raise ValueError(f"run {str(folder)!r}: no model file {model_path.name}")
    model = _load_model(algo.cls(), model_path, device)
    vn = _load_vecnormalize(vn_path, model)
    if vn is None and config.get("normalize"):
        raise ValueError(f"run {str(folder)!r} was trained with normalize={config['normalize']!r} but has no "
                         f"{vn_path.relative_to(folder)}: its model would run on raw observations")
    return Run(folder, layout, model_path, model, vn, env_id, env_kwargs, algo.name, config,
               vn_path if vn is not None else None)


class RunPolicy:
    """A run as a benchmark policy: ``predict(obs)`` checks the observation against the run's
    observation space (every call, held or not: ``baselines.registry.check_observation_within``,
    the reference policies' check), normalises with the frozen statistics, keeps a recurrent
    model's state between calls, and with ``decision_interval`` K decides every K-th sample and
    holds that action in between (the env's ``decision_interval`` semantics); ``reset()``
    starts a new episode. A rejected observation leaves the policy as it was.

    Args:
        run: the loaded run (:func:`load_run`, or ``agents.export.exported_run`` of one).
        observation_names: the names of the observation elements, for the error messages
            (default ``observation[j]``; ``benchmarks.policies`` passes the env's).

    Raises:
        ValueError: the run's ``decision_interval`` is not a positive integer, or its
            observation space is not a 1-D Box symmetric about 0 with finite bounds (every qtoc
            env's), or ``observation_names`` does not name each element once.
    """

    def __init__(self, run: Run, observation_names: Sequence[str] | None = None) -> None:
        self.run = run
        k = run.env_kwargs.get("decision_interval", 1)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"run {run.path}: decision_interval: expected a positive integer, got {k!r}")
        self.decision_interval = int(k)
        self._bound = _symmetric_bound(run)
        n = self._bound.shape[0]
        names = [f"observation[{j}]" for j in range(n)] if observation_names is None else list(observation_names)
        if len(names) != n or not all(isinstance(x, str) for x in names):
            raise ValueError(f"observation_names: expected {n} names (str), got {observation_names!r}")
        self._names = tuple(names)
        self.reset()

    def reset(self) -> None:
        self._k = 0
        self._state = None
        self._start = np.ones((1,), dtype=bool)
        self._action = None

    def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[Any, None]:
        """SB3-style ``(action, None)``; the held action between decisions. ``episode_start``
        true starts a new episode first, as :meth:`reset` (``baselines.registry.check_predict_arguments``).

        Raises:
            ValueError, TypeError: a bad observation (another shape, not real, NaN, ±inf or
                outside the observation space) or argument; the policy is as it was before the call.
        """
        o = check_observation_within(obs, self._bound, self._names)
        if check_predict_arguments(state, episode_start, deterministic):
            self.reset()
        if self._k % self.decision_interval == 0:
            x = self.run.normalize_obs(np.asarray(o, dtype=np.float32))
            if self.run.recurrent:
                self._action, self._state = self.run.model.predict(x, state=self._state, episode_start=self._start,
                                                                   deterministic=deterministic)
                self._start = np.zeros((1,), dtype=bool)
            else:
                self._action, _ = self.run.model.predict(x, deterministic=deterministic)
        self._k += 1
        return self._action, None


def _symmetric_bound(run: Run) -> np.ndarray:
    """The run's observation bound |o_j| ≤ b_j (float64), from its 1-D symmetric finite Box."""
    from gymnasium import spaces

    space = run.observation_space
    if not isinstance(space, spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"run {run.path}: expected a 1-D Box observation space, got {space!r}")
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    if not (np.all(np.isfinite(high)) and np.array_equal(low, -high)):
        raise ValueError(f"run {run.path}: expected an observation Box symmetric about 0 with finite bounds "
                         f"(a qtoc env's), got {space!r}")
    return high


def case_env_kwargs(run: Run) -> dict[str, Any]:
    """The env kwargs an evaluation case's env is built with for ``run``: its interface kwargs
    (``agents.envs.evaluation_kwargs``) less ``actuation`` and ``observation`` (the case's own,
    checked by :func:`mismatches`) and ``decision_interval`` (:class:`RunPolicy` holds actions)."""
    interface, _ = evaluation_kwargs(run.env_kwargs)
    for k in ("actuation", "observation", "decision_interval"):
        interface.pop(k, None)
    return interface


def mismatches(run: Run, env_id: str, actuation: str, observation: str = "full") -> list[str]:
    """Why ``run`` does not fit a case on ``env_id`` with ``actuation`` and ``observation`` (empty
    when it fits): another env, another actuation or observation mode, or plant/scenario kwargs
    other than the case's defaults."""
    out = []
    if run.env_id != env_id:
        out.append(f"env: the model was trained on {run.env_id}, the case is {env_id}")
    defaults = kwarg_defaults()
    for name, case_value in (("actuation", actuation), ("observation", observation)):
        value = run.env_kwargs.get(name, defaults[name])
        if value != case_value:
            out.append(f"{name}: the model was trained with {value!r}, the case has {case_value!r}")
    _, plant = evaluation_kwargs(run.env_kwargs)
    out += [f"env kwarg {m}" for m in plant_mismatches(plant)]
    return out


def space_mismatches(run: Run, env) -> list[str]:
    """Where the model's observation/action spaces differ from ``env``'s (empty when they fit)."""
    out = []
    for name in ("observation_space", "action_space"):
        m, e = getattr(run.model, name), getattr(env, name)
        same = type(m) is type(e) and m.shape == e.shape and getattr(m, "n", None) == getattr(e, "n", None)
        if same and hasattr(m, "low"):
            same = np.array_equal(m.low, e.low) and np.array_equal(m.high, e.high)
        if not same:
            out.append(f"{name}: the model has {m}, the env has {e}")
    return out
