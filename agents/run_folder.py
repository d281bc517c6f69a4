"""Load a trained agent's folder — ``agents.train``'s layout or rl-zoo3's — as one :class:`Run`.

``agents.train`` layout (``<out>/``)::

    model.zip            the final model
    best_model.zip       the best model on the validation seeds (if evaluation ran)
    best_vecnormalize.pkl  the normalisation statistics at that evaluation (if normalised)
    vecnormalize.pkl     the final normalisation statistics (if normalised)
    evaluations.csv      timesteps, case, t_target [s], ratio, settled, admissible (one row per
                         validation case; t_target and ratio empty where the case did not settle
                         or has no bound)
    checkpoints/         model checkpoints, SB3's names (model_<n>_steps.zip, with
                         model_vecnormalize_<n>_steps.pkl if normalised), each file written
                         atomically (``agents.checkpoints``; not read here)
    tb/                  TensorBoard logs (not read here)
    .lock                while ``agents.train`` writes the folder (:func:`claim`; not a run file)
    config.json          {"env_id", "env_kwargs", "algo", "hyperparams", "seed", "n_envs",
                          "timesteps" (requested), "normalize", "validation", "versions",
                          "git_commit", "cpu_seconds", "wall_seconds", "timesteps_trained" (the
                          env steps trained: SB3 trains whole rollouts), "files" ({name: SHA-256}
                          of the files above that the run wrote)}

``config.json`` is the completion marker: ``agents.train`` writes it last, atomically (every file
here is written to a temporary file and renamed, :func:`write_atomic`), so a folder without it is a
run that did not finish (:func:`check_finished`, the one test of a finished run), and
:func:`load_run` refuses it. Its ``files`` vouch for the model and
statistics files: a file missing, changed, or not listed (a best model of another run) is refused
too. Folders written before ``files`` existed (no such key) are read without that check.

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

import contextlib
import fcntl
import hashlib
import json
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterator, Sequence

import numpy as np

from baselines.registry import batched, check_observation_within, check_predict_arguments, unbatched
from qtoc_envs import checks, files

from .algos import get_algo
from .envs import check_env_kwargs, evaluation_kwargs, kwarg_defaults, plant_mismatches, resolve_env_id

CONFIG_KEYS = ("env_id", "env_kwargs", "algo", "hyperparams", "seed", "n_envs", "timesteps", "normalize",
               "validation", "versions", "git_commit", "cpu_seconds", "wall_seconds", "timesteps_trained", "files")
#: The files of a run that config.json's ``files`` vouches for (those the run wrote).
VOUCHED = ("model.zip", "vecnormalize.pkl", "best_model.zip", "best_vecnormalize.pkl", "evaluations.csv")
#: Everything ``agents.train`` writes into a run folder: a folder holding any of them holds a run
#: (finished or not), and ``agents.train`` refuses to train into it (:func:`check_free`).
RUN_FILES = ("config.json", *VOUCHED, "checkpoints", "tb")
#: The suffix of :func:`write_atomic`'s temporary files (a killed write leaves one).
TMP_SUFFIX = files.TMP_SUFFIX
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


def write_atomic(path: str | Path, data: bytes | Callable[[BinaryIO], Any]) -> None:
    """Write ``data`` (bytes, or a function that writes them to the open binary file it is given:
    ``model.save``, no copy in memory) to ``path`` atomically through ``.<name>.<pid>@<host>.tmp``, an
    OSError naming ``path``: ``qtoc_envs.files.write_atomic`` with the temporary names of run
    folders (``qtoc_envs.files.pid_tmp``), which :func:`run_files` and :func:`claim` recognise."""
    files.write_atomic(path, data, tmp=files.pid_tmp)


def save_model(model: Any, path: str | Path) -> None:
    """``model.save`` to ``path`` atomically (:func:`write_atomic`)."""
    write_atomic(path, model.save)


def save_vecnormalize(vecnormalize: Any, path: str | Path) -> None:
    """What ``VecNormalize.save`` writes (its pickle, without the wrapped env), atomically."""
    write_atomic(path, lambda f: pickle.dump(vecnormalize, f))


def sha256(path: Path) -> str:
    """The SHA-256 of the file ``path`` (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def run_files(folder: str | Path) -> list[str]:
    """The :data:`RUN_FILES` in ``folder``, and its hidden temporary files (``.<name>…tmp``: one
    :func:`write_atomic` is writing, or one of another writer), but not those whose writer no
    longer runs (``qtoc_envs.files.left_by_dead``: a killed run's, which :func:`claim` removes);
    sorted, empty when ``folder`` is not a folder."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(n for n in os.listdir(folder) if n in RUN_FILES or (
        n.startswith(".") and n.endswith(TMP_SUFFIX) and not files.left_by_dead(n)))


def check_free(name: str, folder: str | Path) -> Path:
    """``folder`` as a Path if it holds no run's files (it may not exist yet, or hold other files),
    else a ValueError naming ``name``, the folder and its run files, and what to do instead; a file
    in its place is one too (``qtoc_envs.checks.folder_place``)."""
    folder = checks.folder_place(name, folder)
    found = run_files(folder)
    if found:
        raise ValueError(f"{name}: {str(folder)!r} already holds a run ({', '.join(found)}); train into another "
                         "folder, or remove that one first")
    return folder


#: The lock file of a run folder while ``agents.train`` writes it (:func:`claim`).
LOCK = ".lock"


@contextlib.contextmanager
def claim(name: str, folder: str | Path) -> Iterator[Path]:
    """``folder`` made (``qtoc_envs.checks.output_folder``) and held for one training run: its
    :data:`LOCK` file is ``flock``ed (the kernel releases it when the process dies, however it
    dies) and holds the run's pid; :func:`check_free` is checked under the lock, so of two runs
    started into one folder at once the second is refused; a folder it takes, it rids of the
    temporary files of :func:`write_atomic` whose writers no longer run (a killed run's, which
    :func:`check_free` does not count: ``qtoc_envs.files.remove_left_by_dead``). The lock file is
    removed when the block ends (a killed run leaves it, which the next run takes over).

    Raises:
        ValueError: naming ``name`` and the folder: one that cannot be made or written in,
            another run holding it (with its pid), or one that holds a run (:func:`check_free`).
    """
    folder = checks.output_folder(name, folder)
    path = folder / LOCK
    while True:
        try:
            lock = open(path, "a+", encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"{name}: cannot open the run folder's lock file {str(path)!r}: "
                             f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.seek(0)
            pid = lock.read().strip()
            lock.close()
            raise ValueError(f"{name}: {str(folder)!r}: another training run{f' (pid {pid})' if pid.isdigit() else ''} "
                             "is writing there; wait for it, or train into another folder") from None
        try:
            held = os.fstat(lock.fileno()).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            held = False
        if held:
            break
        lock.close()             # the run that held it removed this lock file as it ended: take the new one
    try:
        check_free(name, folder)
        files.remove_left_by_dead(folder)
        lock.seek(0)
        lock.truncate()
        lock.write(str(os.getpid()))
        lock.flush()
        yield folder
    finally:
        with contextlib.suppress(OSError):
            path.unlink()
        lock.close()


def finish_run(folder: str | Path, config: dict[str, Any]) -> Path:
    """Write ``config`` as ``folder/config.json``, with ``files`` (the SHA-256 of each
    :data:`VOUCHED` file in ``folder``), atomically: the run's completion marker, written after
    every file it vouches for. Returns its path.

    Raises:
        ValueError: a value that is not finite (JSON has no NaN or infinity).
    """
    folder = Path(folder)
    config = {**config, "files": {n: sha256(folder / n) for n in VOUCHED if (folder / n).is_file()}}
    try:
        text = json.dumps(config, indent=2, default=repr, allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"{folder / 'config.json'}: {exc} (a NaN or an infinity in the configuration)") from None
    write_atomic(folder / "config.json", (text + "\n").encode())
    return folder / "config.json"


def _custom_objects() -> dict[str, Any]:
    # schedules are pickled closures; evaluation does not need them (as rl-zoo3's enjoy.py)
    return {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}


def _load_model(algo, model_path: Path, device: str, where: str):
    """``cls.load`` on one torch thread: loading builds the network and initialises its weights
    (orthogonal, a QR per layer) before it reads them, and torch's thread pool spinning beside
    other busy processes (a benchmark's workers) makes that 10× slower on a 2-core machine.
    A file that cannot be loaded as the algorithm's model (``algo``, an ``agents.algos.Algo``)
    is a ValueError naming it and ``where`` the algorithm came from (``"config.json"``, ``"--algo"``)."""
    import torch

    cls = algo.cls()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return cls.load(model_path, device=device, custom_objects=_custom_objects())
    except Exception as exc:    # noqa: BLE001 - SB3's loader raises whatever the file's bytes lead it to
        raise ValueError(f"{model_path}: cannot load it as a {algo.name} model (the algo {where} names): "
                         f"{type(exc).__name__}: {exc}") from None
    finally:
        torch.set_num_threads(threads)


def _load_vecnormalize(path: Path, model) -> Any | None:
    if not path.is_file():
        return None
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        with open(path, "rb") as f:
            vn = pickle.load(f)  # noqa: S301 - the run's own file, as trusted as its pickled model
    except Exception as exc:    # noqa: BLE001 - unpickling raises whatever the bytes lead it to
        raise ValueError(f"{path}: cannot read it as VecNormalize statistics: {type(exc).__name__}: {exc}") from None
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"{path}: expected pickled VecNormalize statistics, got a {type(vn).__name__}")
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


_YAML_LOADER = None


def _yaml_loader():
    """yaml.SafeLoader and the two Python tags rl-zoo3's files hold (``yaml.dump`` of an
    OrderedDict and of a tuple), read as a dict and a tuple; any other tag is an error, so
    reading a file runs no code."""
    global _YAML_LOADER
    if _YAML_LOADER is None:
        import yaml

        class Loader(yaml.SafeLoader):
            pass

        Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                               lambda loader, node: dict(*loader.construct_sequence(node, deep=True)))
        Loader.add_constructor("tag:yaml.org,2002:python/tuple",
                               lambda loader, node: tuple(loader.construct_sequence(node, deep=True)))
        _YAML_LOADER = Loader
    return _YAML_LOADER


def _read_yaml(path: Path) -> dict[str, Any]:
    """An rl-zoo3 YAML file (args.yml, config.yml) as a dict (empty file: {}), or a ValueError
    naming it (unreadable, not YAML, a Python tag other than OrderedDict/tuple, not a mapping)."""
    import yaml

    try:
        data = yaml.load(path.read_text(), Loader=_yaml_loader())  # noqa: S506 - a safe loader
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it: {getattr(exc, 'strerror', None) or exc}") from None
    except (yaml.YAMLError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not readable as rl-zoo3's YAML (plain data, OrderedDict, tuple): "
                         f"{type(exc).__name__}: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping (rl-zoo3 writes one), got a {type(data).__name__}")
    return data


def _in_file(path: Path, check, *args):
    """``check(*args)``, its ValueError or TypeError a ValueError naming ``path``."""
    try:
        return check(*args)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def _env_id(path: Path, value: Any, field: str = "env_id") -> str:
    """The registered env id ``value`` names (also its short forms), or a ValueError naming
    ``path`` and ``field``."""
    from qtoc_envs.tasks import TASKS

    try:
        return resolve_env_id(value)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {field}: expected a registered env id, one of {sorted(TASKS)}; "
                         f"got {value!r}") from None


def _env_kwargs(path: Path, value: Any) -> dict[str, Any]:
    return _in_file(path, check_env_kwargs, value, "env_kwargs")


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


def _check_which(explicit: Path | None, which: str, folder: Path, final: Path) -> None:
    """A model file given with ``which`` "final" or "best" must be that model."""
    if explicit is None or which == "auto":
        return
    want = final if which == "final" else folder / "best_model.zip"
    if explicit.name != want.name:
        raise ValueError(f"which: {which!r} is {want.name}, but the path names {explicit.name}; give the run "
                         f"folder with which={which!r}, or the file with which='auto'")


def is_run_folder(path: str | Path) -> bool:
    """Whether ``path`` is a run folder (either layout; also one whose training did not finish,
    which :func:`load_run` refuses) or a model file inside one. A ``.zip`` alone in its folder
    (a model SB3's ``save`` wrote, no ``config.json`` or other run file beside it) is not."""
    p = Path(path)
    folder = p.parent if p.suffix == ".zip" else p
    if not folder.is_dir():
        return False
    found = run_files(folder)
    if p.suffix == ".zip":
        found = [n for n in found if n != p.name]
    return bool(found) or _zoo_parts(folder) is not None


def read_run_config(path: Path) -> dict[str, Any]:
    """config.json, its fields checked (``env_id``, ``env_kwargs``, ``algo``, ``normalize``,
    ``files``), or a ValueError naming the file and the field."""
    from benchmarks.leaderboard import read_config

    config = read_config(path)
    missing = [k for k in ("env_id", "env_kwargs", "algo") if k not in config]
    if missing:
        raise ValueError(f"{path}: missing {missing}")
    config["env_id"] = _env_id(path, config["env_id"])
    config["env_kwargs"] = _env_kwargs(path, config["env_kwargs"])
    _in_file(path, get_algo, config["algo"])
    if not isinstance(config.get("normalize", False), (bool, dict)):
        raise ValueError(f"{path}: normalize: expected false or the VecNormalize kwargs (a dict), got "
                         f"{config['normalize']!r}")
    files = config.get("files")
    if files is not None and not (isinstance(files, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in files.items())):
        raise ValueError(f"{path}: files: expected {{file name: SHA-256}}, got {files!r}")
    return config


def _check_files(path: Path, files: dict[str, str] | None, loaded: list[Path]) -> None:
    """Each of the run files ``loaded`` (a model and its statistics) is one config.json ``path``
    vouches for, there and unchanged, or not one it lists and not there (``files`` None: a folder
    from before ``files``, not checked)."""
    if files is None:
        return
    for f in loaded:
        if f.parent != path.parent or f.name not in VOUCHED:
            continue                        # a .zip given by hand, not one the run names
        if f.name not in files:
            if f.is_file():
                raise ValueError(f"{f}: not written by the run {path} describes (not in its files)")
        elif not f.is_file():
            raise ValueError(f"{f}: missing; the run wrote it ({path} lists it)")
        elif sha256(f) != files[f.name]:
            raise ValueError(f"{f}: not the file the run wrote (its SHA-256 is not the one {path} lists); "
                             "the folder was changed after training")


def check_finished(folder: str | Path) -> dict[str, Any]:
    """The configuration of the finished ``agents.train`` run in ``folder``: its completion marker,
    ``config.json`` (:func:`finish_run` writes it last), read and checked by
    :func:`read_run_config`, and the final model ``model.zip`` beside it, which config.json's
    ``files`` lists (a folder from before ``files``: not checked). The SHA-256 of the files is
    :func:`load_run`'s check, of the files it loads.

    Raises:
        ValueError: not a finished run: no config.json (training did not finish; the message
            names the run files there), a config.json that is not a file or cannot be read (named,
            with the field), no model.zip (or not a file) or one the run did not write.
    """
    folder = Path(folder)
    path = folder / "config.json"
    if path.exists() and not path.is_file():
        raise ValueError(f"{path}: {'a directory' if path.is_dir() else 'not a file'}, where agents.train writes "
                         "its configuration file: move it away, or train again into an empty folder")
    if not path.is_file():
        found = run_files(folder)
        held = f"it holds {', '.join(found)} but" if found else "it has"
        raise ValueError(f"run {str(folder)!r}: training did not finish: {held} no config.json, which agents.train "
                         "writes last; train again into an empty folder")
    config = read_run_config(path)
    model = folder / "model.zip"
    if not model.is_file():
        raise ValueError(f"{model}: {'not a file' if model.exists() else 'missing'}; agents.train writes it "
                         f"before {path}")
    if config.get("files") is not None and model.name not in config["files"]:
        raise ValueError(f"{model}: not written by the run {path} describes (not in its files)")
    return config


def finished(folder: str | Path) -> bool:
    """Whether ``folder`` holds a finished ``agents.train`` run (:func:`check_finished`)."""
    try:
        check_finished(folder)
    except ValueError:
        return False
    return True


def load_run(path: str | Path, which: str = "auto", device: str = "cpu") -> Run:
    """The run at ``path`` (a run folder of either layout, or a ``.zip`` inside one).

    Raises:
        ValueError: no run there, a run whose training did not finish (:func:`check_finished`), a
            file that cannot be read (named, with the field), a file missing or not the one the run
            wrote (config.json's ``files``), a normalised run without the statistics of its
            model, ``which`` contradicting the model file, statistics that do not fit the model.
    """
    if which not in WHICH:
        raise ValueError(f"which: expected one of {WHICH}, got {which!r}")
    folder, explicit = _resolve(Path(path), which)
    cfg_path = folder / "config.json"
    if cfg_path.is_file() or (_zoo_parts(folder) is None and run_files(folder)):
        config = check_finished(folder)
        algo = get_algo(config["algo"])
        _check_which(explicit, which, folder, folder / "model.zip")
        model_path = explicit or _pick(folder, folder / "model.zip", which)
        if explicit is None and which == "auto" and "best_model.zip" in (config.get("files") or {}):
            model_path = folder / "best_model.zip"      # the run chose one: its absence is an error
        vn_path = folder / ("best_vecnormalize.pkl" if model_path.name == "best_model.zip" else "vecnormalize.pkl")
        _check_files(cfg_path, config.get("files"), [model_path, vn_path])
        layout, env_id, env_kwargs, where = "agents", config["env_id"], config["env_kwargs"], cfg_path
    else:
        parts = _zoo_parts(folder)
        if parts is None:
            raise ValueError(f"run: {str(folder)!r} is neither an agents.train run folder (config.json) nor an "
                             "rl-zoo3 one (<env>.zip and <env>/args.yml)")
        final, params = parts
        where = params / "args.yml"
        args = _read_yaml(where)
        hp = _read_yaml(params / "config.yml") if (params / "config.yml").is_file() else {}
        algo = _in_file(where, get_algo, args.get("algo") or folder.parent.name)
        # rl-zoo3 names the folder after the id with "/" → "-" (qtoc/X-v0 → qtoc-X-v0)
        name = params.name.replace("qtoc-", "qtoc/", 1) if params.name.startswith("qtoc-") else params.name
        env_id = _env_id(where, args.get("env") or name, "env")
        env_kwargs = _env_kwargs(where, args.get("env_kwargs") or hp.get("env_kwargs"))
        _check_which(explicit, which, folder, final)
        model_path = explicit or _pick(folder, final, which)
        vn_path = params / "vecnormalize.pkl"
        layout = "rl-zoo3"
        config = {"env_id": env_id, "env_kwargs": env_kwargs, "algo": algo.name, "hyperparams": hp,
                  "seed": args.get("seed"), "n_envs": hp.get("n_envs"), "timesteps": hp.get("n_timesteps"),
                  "normalize": hp.get("normalize", False)}
    if not model_path.is_file():
        raise ValueError(f"run {str(folder)!r}: no model file {model_path.name}")
    model = _load_model(algo, model_path, device, where.name)
    vn = _load_vecnormalize(vn_path, model)
    if vn is None and config.get("normalize"):
        raise ValueError(f"run {str(folder)!r} was trained with normalize={config['normalize']!r} but has no "
                         f"{vn_path.relative_to(folder)} (the statistics of {model_path.name}): its model would "
                         "run on raw observations")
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
        TypeError: ``observation_names`` is one string (a sequence of names is expected).
    """

    def __init__(self, run: Run, observation_names: Sequence[str] | None = None) -> None:
        self.run = run
        k = run.env_kwargs.get("decision_interval", 1)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"run {run.path}: decision_interval: expected a positive integer, got {k!r}")
        self.decision_interval = int(k)
        self._bound = _symmetric_bound(run)
        n = self._bound.shape[0]
        if isinstance(observation_names, (str, bytes)):
            raise TypeError(f"observation_names: expected a sequence of {n} names (str), not one "
                            f"{type(observation_names).__name__} {observation_names!r}")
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
        A vector env's batch of one observation gets the action with its leading axis
        (``baselines.registry.unbatched``).

        Raises:
            ValueError, TypeError: a bad observation (another shape, not real, NaN, ±inf or
                outside the observation space) or argument; the policy is as it was before the call.
        """
        obs, batch = unbatched(obs, self._bound.shape)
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
        return batched(self._action, batch), None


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
