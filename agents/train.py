"""Train a stable-baselines3 / sb3-contrib agent on a qtoc environment.

    python -m agents.train ENV_ID --algo ALGO [--env-kwargs k=v ...] [--seed S ...]
        [--timesteps N] [--n-envs N] [--threads T] [--out DIR] [--hp k=v ...] [--conf FILE]
        [--eval-freq N] [--eval-cases N] [--eval-bounds MODE] [--checkpoint-freq N] [--no-progress] [--[no-]tensorboard]

The configuration is the env's entry in ``agents/hyperparams/<algo>.yml`` (rl-zoo3's format,
``agents.config``; ``--conf`` another file), updated by ``--hp`` (hyperparameters),
``--env-kwargs`` (merged into the entry's ``env_kwargs``), ``--timesteps`` and ``--n-envs``.
The env is the native vector env through the SB3 adapter (``qtoc_envs.sb3``) under
``VecMonitor``, the entry's ``vec_env_wrapper`` (e.g. ``agents.shaping.DITimeToGo``) and, where the entry
says ``normalize``, ``VecNormalize``. ``--threads`` sets
``torch.set_num_threads`` (default 1). Algorithms: ``agents.algos.ALGOS``.

The run folder (``--out``, default ``runs/<Env>/<algo>/seed<S>``; with several seeds
``<out>/seed<S>`` each; a folder that holds a run already, or that another training is writing (its
``.lock``, ``agents.run_folder.claim``), is refused: train into another one, or remove it) is the
layout ``agents.run_folder`` documents: ``model.zip``,
``best_model.zip`` and ``evaluations.csv`` from the validation callback
(``agents.evaluation``; t_target and ratio as the benchmark defines them), ``vecnormalize.pkl``,
``checkpoints/``, ``tb/`` (TensorBoard, with the ``tb`` extra) and ``config.json`` (env kwargs,
hyperparameters, versions, git commit, CPU and wall seconds, the timesteps requested and trained,
the SHA-256 of the files it vouches for), each file written atomically and ``config.json`` last,
the run's completion marker. Every argument is checked before the folder is made (ranges:
:data:`MAX_TIMESTEPS`, :data:`MAX_N_ENVS`, :data:`MAX_THREADS`, :data:`MAX_ROLLOUT_STEPS`; the
hyperparameters' own in ``agents.config``; seeds 0 … 2³² − 1, clear of the leaderboard's test seeds) and the
folder made and written to before training: a rejected argument or folder is exit 2. A file of the run that
cannot be written (a full disk) is exit 1 and Ctrl-C exit 130, each with a message naming the file or the
folder, which then holds a run that did not finish (no ``config.json``): remove it and train again. Benchmark it with
``python -m benchmarks.run --suite thesis --env ENV --policy <run folder>`` or
``python -m agents.evaluate <run folder>``.
"""
from __future__ import annotations

import argparse
import inspect
import json
import math
import platform
import resource
import subprocess
import sys
import time
from importlib import metadata
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs import checks

from .algos import ALGOS, Algo, check_action_space, get_algo
from .config import TrainingConfig, parse_overrides, read_entry, training_config
from .envs import check_env_kwargs, resolve_env_id
from .run_folder import Run, check_free, claim, finish_run, run_files, save_model, save_vecnormalize

#: Most env steps of a run (``--timesteps``): 200 times the zoo's longest run (5e6), days of
#: training on one machine; more is a typo, not a run.
MAX_TIMESTEPS = 10 ** 9
#: Most parallel envs (``--n-envs``): the zoo uses 16–32; a thousand already fill any rollout.
MAX_N_ENVS = 1024
#: Most torch threads (``--threads``): beyond any machine's cores (libgomp aborts at 100000).
MAX_THREADS = 256
#: Validation cases and bounds of a run by default (``--eval-cases``, ``--eval-bounds``).
EVAL_CASES = 3
EVAL_BOUNDS = "analytic"
#: Most steps of one on-policy rollout, ``n_envs × n_steps`` (the rollout buffer, allocated up
#: front: about 100 bytes a step for a qtoc env, so 0.4 GB; the zoo's is 32 × 128 = 4096).
MAX_ROLLOUT_STEPS = 2 ** 22

PACKAGES = ("qtoc", "stable_baselines3", "sb3_contrib", "torch", "gymnasium", "numpy", "numba", "rl_zoo3")


def versions() -> dict[str, str | None]:
    """Installed versions of the packages a run depends on (None: not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit() -> str | None:
    """The repository's HEAD commit (``+dirty`` with uncommitted tracked changes), or None
    outside a git checkout."""
    root = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def _cpu_seconds() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _tensorboard(requested: bool | None) -> bool:
    """Whether to log to TensorBoard: ``requested`` (None: when the package is installed, with a
    note when it is not); a ValueError naming ``tensorboard`` when it is requested and missing."""
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        if requested:
            raise ValueError("tensorboard: requested, but the tensorboard package is not installed: "
                             "pip install -e '.[tb]', or pass --no-tensorboard") from None
        if requested is None:
            print("note: TensorBoard logging is off (pip install -e '.[tb]' to log to <out>/tb)", file=sys.stderr)
        return False
    return requested is not False


def check_sizes(algo: Algo, tc: TrainingConfig) -> None:
    """The rollout buffer an on-policy configuration allocates up front, bounded: ``n_envs × n_steps``
    ≤ :data:`MAX_ROLLOUT_STEPS` (``--hp n_steps=1e10`` was a 447 GiB MemoryError; the replay
    buffer's bound is ``agents.config.MAX_BUFFER_SIZE``); a ValueError naming ``n_steps``."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    cls = algo.cls()
    defaults = inspect.signature(cls.__init__).parameters
    if issubclass(cls, OnPolicyAlgorithm) and "n_steps" in defaults:
        n_steps = int(tc.model_kwargs.get("n_steps", defaults["n_steps"].default))
        if tc.n_envs * n_steps > MAX_ROLLOUT_STEPS:
            raise ValueError(f"hyperparameters: n_steps: a rollout of n_envs × n_steps = {tc.n_envs} × {n_steps} "
                             f"= {tc.n_envs * n_steps} steps; expected at most MAX_ROLLOUT_STEPS = {MAX_ROLLOUT_STEPS}")


@dataclass(frozen=True)
class Prepared:
    """A training recipe, checked (:func:`prepare`): the algorithm, the registered env id, the
    hyperparameter entry with its overrides (and the entry's key in the file), its
    :class:`~agents.config.TrainingConfig` and the env's actuation."""

    spec: Algo
    env_id: str
    entry: dict[str, Any]
    key: str
    tc: TrainingConfig
    actuation: str


def prepare(env_id: str, algo: str = "ppo", *, timesteps: int | None = None, n_envs: int | None = None,
            env_kwargs: dict[str, Any] | None = None, hp: dict[str, Any] | None = None,
            conf: str | Path | None = None, eval_freq: int | None = None, checkpoint_freq: int | None = None,
            eval_bounds: str = EVAL_BOUNDS) -> Prepared:
    """Everything :func:`train` checks of a recipe before it trains, without training (``agents.sweep``
    checks its trials with it before they go to Ray): the algorithm, env and env kwargs, the
    hyperparameter entry and overrides (counts, ranges, no NaN or infinity, keys the algorithm's
    constructor takes, the sizes of :func:`check_sizes`), the algorithm's action space, the
    frequencies and the validation bounds' mode.

    Raises:
        ValueError, TypeError: the argument or hyperparameter named in the message.
    """
    from benchmarks.bounds import MODES

    spec = get_algo(algo)
    env_id = resolve_env_id(env_id)
    entry, key = read_entry(spec.name, env_id, conf)
    entry.update(hp or {})
    own = entry.get("env_kwargs") or {}
    if not isinstance(own, dict):
        raise TypeError(f"hyperparameters: env_kwargs: expected a mapping of env arguments, got "
                        f"{type(own).__name__} {own!r:.60}")
    entry["env_kwargs"] = check_env_kwargs({**own, **(env_kwargs or {})})
    if timesteps is not None:
        entry["n_timesteps"] = checks.integer("timesteps", timesteps, 1, MAX_TIMESTEPS)
    if n_envs is not None:
        entry["n_envs"] = checks.integer("n_envs", n_envs, 1, MAX_N_ENVS)
    for name, value in (("eval_freq", eval_freq), ("checkpoint_freq", checkpoint_freq)):
        if value is not None:
            checks.integer(name, value, 0, MAX_TIMESTEPS)
    checks.choice("eval_bounds", eval_bounds, MODES)
    probe = gym.make(env_id, **entry["env_kwargs"])
    try:
        action_space = probe.action_space
        actuation = probe.unwrapped.description.actuation
    finally:
        probe.close()
    check_action_space(spec, action_space, f"{env_id} with env kwargs {entry['env_kwargs']}")
    tc = training_config(entry, action_space.shape[0] if isinstance(action_space, gym.spaces.Box) else None,
                         algo=spec.name)
    checks.integer("hyperparameters: n_timesteps", tc.n_timesteps, 1, MAX_TIMESTEPS)
    checks.integer("hyperparameters: n_envs", tc.n_envs, 1, MAX_N_ENVS)
    check_sizes(spec, tc)
    _check_constructor_keys(spec, tc)
    return Prepared(spec, env_id, entry, key, tc, actuation)


#: Constructor arguments of an algorithm that :func:`train` sets itself (not hyperparameters).
TRAIN_SETS = frozenset({"env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model"})


def _check_constructor_keys(spec: Algo, tc: TrainingConfig) -> None:
    """The model hyperparameters must be arguments of the algorithm's constructor (``--hp bogus=1``
    was the constructor's TypeError, after the env was built)."""
    params = inspect.signature(spec.cls()).parameters
    takes = sorted(set(params) - TRAIN_SETS)
    unknown = sorted(k for k in tc.model_kwargs if k not in takes)
    if unknown and not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        raise ValueError(f"hyperparameters: {spec.name} takes no {unknown}; its constructor takes {takes}, "
                         "besides the entry keys of agents.config (n_timesteps, n_envs, normalize, ...)")


def check_seeds(seed: int, n_envs: int, eval_cases: int) -> None:
    """A run's seeds: ``seed`` … ``seed + n_envs − 1`` (its training envs') within 0 … 2³² − 1
    (``benchmarks.leaderboard.MAX_SEED``), ``eval_cases`` in 1 … ``benchmarks.leaderboard.MAX_CASES``,
    and the training and validation seeds clear of the leaderboard's test seeds
    (``benchmarks.leaderboard.check_seeds``: the leaderboard refuses a run that met them).

    Raises:
        ValueError, TypeError: naming ``seed`` or ``eval_cases``.
    """
    from benchmarks.leaderboard import MAX_CASES, MAX_SEED, ZooRun
    from benchmarks.leaderboard import check_seeds as check_test_seeds

    from .evaluation import VALIDATION_SEED

    cases = checks.integer("eval_cases", eval_cases, 1, MAX_CASES)
    last = checks.integer("seed", seed, 0, MAX_SEED) + n_envs - 1
    if last > MAX_SEED:
        raise ValueError(f"seed: seed {seed} with n_envs {n_envs} trains on seeds up to {last}; expected at most "
                         f"{MAX_SEED}")
    run = ZooRun(Path("."), "", "", "", seed, range(seed, last + 1),
                 frozenset(range(VALIDATION_SEED, VALIDATION_SEED + cases)))
    try:
        check_test_seeds([run], MAX_CASES)
    except ValueError as exc:
        raise ValueError(f"seed: {str(exc).split(': ', 1)[1]}") from None


def default_out(env_id: str, algo: str, seed: int) -> Path:
    """The default run folder ``runs/<Env>/<algo>/seed<S>`` (relative to the working directory)."""
    return Path("runs") / resolve_env_id(env_id).split("/")[1].split("-")[0] / get_algo(algo).name / f"seed{seed}"


def train(env_id: str, algo: str = "ppo", *, seed: int = 0, timesteps: int | None = None,
          n_envs: int | None = None, env_kwargs: dict[str, Any] | None = None,
          hp: dict[str, Any] | None = None, out: str | Path | None = None, threads: int = 1,
          conf: str | Path | None = None, eval_freq: int | None = None, eval_cases: int = EVAL_CASES,
          eval_bounds: str = EVAL_BOUNDS,
          checkpoint_freq: int | None = None, progress_bar: bool = True, tensorboard: bool | None = None,
          verbose: int = 0) -> Path:
    """Train one seed; returns the run folder.

    ``seed`` (0 … 2³² − 1, ``benchmarks.leaderboard.MAX_SEED``), ``timesteps`` (env steps, 1 … :data:`MAX_TIMESTEPS`;
    SB3 trains whole rollouts, so an on-policy run trains up to one rollout of ``n_envs × n_steps``
    more: ``config.json`` records both, ``timesteps`` and ``timesteps_trained``, with a note
    on stderr when they differ), ``n_envs`` (1 … :data:`MAX_N_ENVS`), ``threads`` (torch
    threads, 1 … :data:`MAX_THREADS`), ``eval_freq`` (timesteps, default a tenth of the run;
    0: no evaluation), ``eval_cases`` (validation cases, 1 … ``benchmarks.leaderboard.MAX_CASES``),
    ``eval_bounds`` (the validation bounds' ``case_bound`` mode, computed once before training:
    ``agents.evaluation.validation_bounds``), ``checkpoint_freq`` (timesteps, default a fifth;
    0: none), ``tensorboard`` (None: on when the package is installed, with a note when it is
    not). ``out`` must not hold a run already (``agents.run_folder.check_free``); every argument
    is checked before it is made. Each file is written atomically and ``config.json`` last
    (``agents.run_folder.finish_run``), so a killed run leaves a folder that ``load_run`` refuses.

    Raises:
        ValueError, TypeError: unknown algorithm, env or env kwarg, an algorithm that cannot take
            the env's action space, a bad hyperparameter entry (a count, a NaN, a size beyond
            :func:`check_sizes`), an argument out of range, an ``out`` that holds a run, that another
            run is writing, or that cannot be made or written in, TensorBoard requested but not installed.
        OSError: a file of the run that could not be written (naming it).
    """
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from qtoc_envs.sb3 import make_sb3_vec_env

    from .checkpoints import AtomicCheckpointCallback
    from .evaluation import BenchmarkEvalCallback, validation_bounds, validation_cases

    prepared = prepare(env_id, algo, timesteps=timesteps, n_envs=n_envs, env_kwargs=env_kwargs, hp=hp, conf=conf,
                       eval_freq=eval_freq, checkpoint_freq=checkpoint_freq, eval_bounds=eval_bounds)
    spec, env_id, key, tc = prepared.spec, prepared.env_id, prepared.key, prepared.tc
    check_seeds(seed, tc.n_envs, eval_cases)
    checks.integer("threads", threads, 1, MAX_THREADS)
    out = check_free("out", checks.folder_path("out", out) if out is not None else default_out(env_id, spec.name, seed))
    tb = _tensorboard(tensorboard)
    every = max(tc.n_timesteps // 10, 1) if eval_freq is None else eval_freq
    if every > 0:
        val = validation_cases(env_id, prepared.actuation, eval_cases)
        bounds = validation_bounds(val, eval_bounds)
    with claim("out", out) as out:          # made, locked, and free of a run under the lock
        if key == "default":
            print(f"note: {spec.name}.yml has no entry for {env_id}; using its 'default' entry", file=sys.stderr)

        torch.set_num_threads(threads)
        commit = git_commit()                # the code the run starts from
        cpu0, wall0 = _cpu_seconds(), time.perf_counter()
        venv = VecMonitor(make_sb3_vec_env(env_id, n_envs=tc.n_envs, **tc.env_kwargs))
        for wrapper, kwargs in tc.vec_env_wrappers:       # under VecNormalize, as rl-zoo3 applies them
            venv = wrapper(venv, **kwargs)
        if tc.normalize is not None:
            venv = VecNormalize(venv, **tc.normalize)
        model = spec.cls()(tc.policy, venv, seed=seed, verbose=verbose, device="cpu",
                           tensorboard_log=str(out / "tb") if tb else None, **tc.model_kwargs)
        callbacks = []
        ckpt = tc.n_timesteps // 5 if checkpoint_freq is None else checkpoint_freq
        if ckpt > 0:
            callbacks.append(AtomicCheckpointCallback(max(ckpt // tc.n_envs, 1), str(out / "checkpoints"),
                                                      name_prefix="model", save_vecnormalize=tc.normalize is not None))
        if every > 0:
            template = Run(out, "agents", out / "best_model.zip", None, None, env_id, tc.env_kwargs, spec.name)
            callbacks.append(BenchmarkEvalCallback(template, val, bounds, every, out, verbose=1))
        model.learn(total_timesteps=tc.n_timesteps, callback=callbacks, progress_bar=progress_bar)
        if model.num_timesteps != tc.n_timesteps:
            print(f"note: {spec.name} trained {model.num_timesteps} timesteps for the {tc.n_timesteps} requested (SB3 "
                  "collects whole rollouts); config.json records both", file=sys.stderr)
        if tc.normalize is not None:          # the statistics first, the model last, config.json at the end
            save_vecnormalize(venv, out / "vecnormalize.pkl")
        save_model(model, out / "model.zip")
        venv.close()
        config = {"env_id": env_id, "env_kwargs": tc.env_kwargs, "algo": spec.name, "hyperparams": tc.raw,
                  "seed": seed, "n_envs": tc.n_envs, "timesteps": tc.n_timesteps,
                  "normalize": tc.normalize if tc.normalize is not None else False,
                  "validation": {"freq": every, "cases": eval_cases, "bounds": eval_bounds}, "versions": versions(),
                  "git_commit": commit, "cpu_seconds": round(_cpu_seconds() - cpu0, 2),
                  "wall_seconds": round(time.perf_counter() - wall0, 2), "timesteps_trained": int(model.num_timesteps)}
        finish_run(out, config)
    return out


def add_run_options(ap: argparse.ArgumentParser) -> None:
    """The options a training run shares with ``agents.sweep``: its hyperparameter file, validation
    and checkpoints."""
    ap.add_argument("--conf", default=None, help="hyperparameter YAML (default agents/hyperparams/<algo>.yml)")
    ap.add_argument("--eval-freq", type=int, default=None, help="timesteps between validations (0: none)")
    ap.add_argument("--eval-cases", type=int, default=None, help=f"validation cases (fixed seeds; default {EVAL_CASES})")
    ap.add_argument("--eval-bounds", default=None, choices=("analytic", "lp", "all"),
                    help=f"validation bounds: closed forms ({EVAL_BOUNDS}, the default), + band LP, + STPM "
                         "(agents.evaluation)")
    ap.add_argument("--checkpoint-freq", type=int, default=None, help="timesteps between checkpoints (0: none)")


def validation_options(args: argparse.Namespace) -> tuple[int, str]:
    """``(eval_cases, eval_bounds)`` of the command line's :func:`add_run_options` (their defaults
    where not given); with ``--eval-freq 0`` (no validation) either given is a ValueError naming
    it, as it would change nothing."""
    if args.eval_freq == 0:
        for name, value in (("eval_cases", args.eval_cases), ("eval_bounds", args.eval_bounds)):
            if value is not None:
                raise ValueError(f"{name}: --eval-freq 0 runs no validation, so --{name.replace('_', '-')} would "
                                 "change nothing; leave it out, or validate (--eval-freq N)")
    return (EVAL_CASES if args.eval_cases is None else args.eval_cases,
            EVAL_BOUNDS if args.eval_bounds is None else args.eval_bounds)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("env_id", help="qtoc env id (qtoc/PMSMTorque-v0, PMSMTorque-v0 or PMSMTorque)")
    ap.add_argument("--algo", default="ppo", help=f"one of {sorted(ALGOS)} (default ppo)")
    ap.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="env keyword arguments (YAML values)")
    ap.add_argument("--hp", nargs="*", default=[], metavar="K=V", help="hyperparameter overrides (YAML values)")
    ap.add_argument("--seed", type=int, nargs="+", default=[0])
    ap.add_argument("--timesteps", type=int, default=None, help="default: the entry's n_timesteps")
    ap.add_argument("--n-envs", type=int, default=None, help="default: the entry's n_envs")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--out", default=None, help="run folder (default runs/<Env>/<algo>/seed<S>)")
    add_run_options(ap)
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument("--tensorboard", action=argparse.BooleanOptionalAction, default=None)
    ap.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2),
                    help="SB3 verbosity (1: episode statistics, 2: debug)")
    args = ap.parse_args(argv)
    current = None                     # the run folder being trained
    try:
        env_kwargs, hp = parse_overrides(args.env_kwargs, "--env-kwargs"), parse_overrides(args.hp, "--hp")
        eval_cases, eval_bounds = validation_options(args)
        if len(set(args.seed)) != len(args.seed):
            raise ValueError(f"seed: expected different seeds, got {args.seed} (each trains into its own folder)")
        if args.out is not None:
            checks.folder_path("out", args.out)
        from benchmarks.leaderboard import MAX_SEED

        outs = {}
        for s in args.seed:                  # every seed and folder checked before the first trains
            checks.integer("seed", s, 0, MAX_SEED)
            out = (default_out(args.env_id, args.algo, s) if args.out is None
                   else Path(args.out) if len(args.seed) == 1 else Path(args.out) / f"seed{s}")
            outs[s] = check_free("out", out)
        for s, out in outs.items():
            current = out
            path = train(args.env_id, args.algo, seed=s, timesteps=args.timesteps, n_envs=args.n_envs,
                         env_kwargs=env_kwargs, hp=hp, out=out, threads=args.threads, conf=args.conf,
                         eval_freq=args.eval_freq, eval_cases=eval_cases,
                         eval_bounds=eval_bounds, checkpoint_freq=args.checkpoint_freq,
                         progress_bar=not args.no_progress, tensorboard=args.tensorboard, verbose=args.verbose)
            cfg = json.loads((path / "config.json").read_text())
            print(f"saved {path} ({cfg['cpu_seconds'] / 60:.2f} CPU-min, {cfg['wall_seconds'] / 60:.2f} min wall)")
    except (ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:             # a file of the run that could not be written (a full disk)
        if exc.filename is None:
            raise
        print(f"error: {checks.file_error(exc)}\n{_unfinished(current)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\ninterrupted: {_unfinished(current)}", file=sys.stderr)
        return 130
    return 0


def _unfinished(out: Path | None) -> str:
    """What the command line says of the run folder ``out`` (None: none yet) of a run that stopped
    before its end: whether it holds the run's files, and what to do."""
    if out is None or not run_files(out):
        return "no run file was written; run the same command again"
    return (f"{out} holds a run that did not finish (no config.json): remove it and run the same command again, "
            "or train into another folder")


if __name__ == "__main__":
    raise SystemExit(main())
