"""A training sweep on Ray: envs × algorithms × hyperparameter variants × seeds, one
``agents.train`` run per trial, each trial a Ray task.

    python -m agents.sweep --env ENV ... --algo ALGO ... [--seed S ...] [--grid K=[V1,V2] ...]
        [--hp K=V ...] [--env-kwargs K=V ...] [--timesteps N] [--n-envs N] [--conf FILE]
        [--eval-freq N] [--eval-cases N] [--eval-bounds MODE] [--checkpoint-freq N] [--out agents/sweep]
        [--address auto|HOST:PORT|ray://HOST:PORT] [--max-retries 3] [--cpus-per-trial 1] [--list]

Each trial is :func:`agents.train.train` with one env, algorithm, seed and set of
hyperparameter overrides (``--hp`` for every trial, and one value of each ``--grid`` key: the
trials take the Cartesian product of the grid's lists; values are YAML), writing its run folder
at ``<out>/<Env>/<label>/seed<k>/`` — the layout of the leaderboard's zoo, so
``python -m benchmarks.leaderboard --zoo <out>`` ranks the sweep's agents. ``<label>`` is the
algorithm, followed by the grid values where there is a grid (``ppo-learning_rate=0.001``).

A trial trains on its worker's node into a scratch folder and comes back to this process (the
driver) as the run folder's files, which the driver writes to ``<out>``, so the nodes need no
shared file system. A trial whose worker process dies (killed, out of memory, its node lost) is
retried by Ray (``--max-retries``); the retry clears the scratch folder first. A finished trial
— its folder holds the ``config.json`` that ``train`` writes last and the ``model.zip`` it lists
(``agents.run_folder.finished``) — is not run again, so the same command after an interruption
runs only what is missing (the driver writes a folder as ``.seed<k>.partial`` and renames it, so
a folder is finished or absent). ``<out>/sweep.json`` lists the trials with their status and CPU
seconds (rewritten atomically as each one ends). Each trial reserves
``--cpus-per-trial`` Ray CPUs and trains with that many torch threads; Ray starts as in
``benchmarks.ray_backend`` (no ``--address``: this machine's cluster, else a local instance,
started without the dashboard).

Every trial's arguments are checked in the driver before Ray starts (:func:`check_trials`: what
``agents.train.train`` checks before it trains, and the seeds, which must stay clear of the
leaderboard's test seeds, ``benchmarks.leaderboard.TEST_SEED`` …): a bad one is a usage error
naming it (exit 2). A trial that still raises a ValueError or TypeError in its worker is
reported as such (exit 2: the same on every run); one whose worker died on every attempt as
worth running again (exit 1). ``sweep.json`` records each failure's error without colour codes.

SIGTERM stops a sweep as Ctrl-C does (its tasks cancelled, Ray shut down; exit 130). SIGKILL of
the driver cannot be caught: the reaper process of ``benchmarks.ray_backend.session``
(``benchmarks.ray_backend.reaper``) then ends the processes the driver started (a local Ray
instance's GCS, raylet, agents and workers) and removes the scratch folders of this node that
lost their owner (:data:`CLEANUP`); the next sweep, and each trial as it starts, removes such
stale scratch folders on its node too (:func:`clear_stale_scratch`).
"""
from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import re
import shutil
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.ray_backend import clear_stale_scratch as clear_stale
from benchmarks.ray_backend import scratch, scratch_root, sigterm_interrupts
from qtoc_envs import checks

from .algos import get_algo
from .config import parse_overrides
from .envs import resolve_env_id
from .run_folder import finished
from .train import EVAL_BOUNDS, EVAL_CASES, validation_options

#: The sweep's manifest file in ``--out``.
MANIFEST = "sweep.json"
#: Ray retries of a trial at most (``--max-retries``; each retry trains the trial again).
MAX_RETRIES = 100
#: What the reaper of a sweep's Ray session runs after the driver ends (``benchmarks.ray_backend.reap``).
CLEANUP = "agents.sweep:clear_stale_scratch"


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep (the arguments of :func:`agents.train.train`)."""

    env_id: str
    algo: str
    seed: int
    label: str                      # the folder name under <out>/<Env>/: the algorithm and grid values
    folder: str
    hp: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    timesteps: int | None = None
    n_envs: int | None = None
    threads: int = 1
    conf: str | None = None
    eval_freq: int | None = None
    eval_cases: int = EVAL_CASES
    eval_bounds: str = EVAL_BOUNDS
    checkpoint_freq: int | None = None


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].split("-")[0]


def variant_label(algo: str, values: dict[str, Any]) -> str:
    """``ppo`` without grid values, else ``ppo-key=value-...`` (characters other than letters,
    digits and ``._=+-`` replaced by ``_``)."""
    parts = [algo] + [f"{k}={json.dumps(v, separators=(',', ':')) if not isinstance(v, str) else v}"
                      for k, v in values.items()]
    return re.sub(r"[^A-Za-z0-9._=+-]", "_", "-".join(parts))


def expand_grid(grid: dict[str, Any]) -> list[dict[str, Any]]:
    """The Cartesian product of ``grid``'s lists, as one dict per variant ([{}] for no grid).

    Raises:
        ValueError: a grid value that is not a non-empty list.
    """
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"grid {k}: expected a non-empty YAML list of values such as {k}=[1,2], got {v!r}")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def trials(envs: list[str], algos: list[str], seeds: list[int], out: str | Path, *,
           grid: dict[str, Any] | None = None, hp: dict[str, Any] | None = None,
           env_kwargs: dict[str, Any] | None = None, **train_kwargs: Any) -> list[Trial]:
    """The sweep's trials, env by env, algorithm by algorithm, variant by variant, seed by seed.

    ``train_kwargs``: ``timesteps``, ``n_envs``, ``threads``, ``conf``, ``eval_freq``,
    ``eval_cases``, ``eval_bounds``, ``checkpoint_freq`` of :func:`agents.train.train`, the same
    for every trial.

    Raises:
        ValueError: no env, algorithm or seed; an unknown env or algorithm; a negative or
            repeated seed, a repeated env or algorithm (by any of its names); a bad grid; a grid
            key also in ``hp``; ``threads`` < 1.
    """
    for name, values in (("envs", envs), ("algos", algos), ("seeds", seeds)):
        if not values:
            raise ValueError(f"{name}: expected at least one")
    if any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds: expected distinct integers ≥ 0, got {checks.show(seeds)}")
    threads = train_kwargs.get("threads", 1)
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads: expected a positive integer (CPUs per trial), got {threads!r}")
    grid, hp = dict(grid or {}), dict(hp or {})
    both = sorted(set(grid) & set(hp))
    if both:
        raise ValueError(f"grid: {both} also fixed by hp; give each hyperparameter in one of them")
    variants = expand_grid(grid)
    out = checks.folder_path("out", out)
    env_ids, algo_names = [resolve_env_id(e) for e in envs], [get_algo(a).name for a in algos]
    for name, given, named in (("envs", envs, env_ids), ("algos", algos, algo_names)):
        if len(set(named)) != len(named):
            raise ValueError(f"{name}: expected distinct ones, got {checks.show(list(given))} (as {named})")
    found = []
    for env_id in env_ids:
        for algo in algo_names:
            for values in variants:
                label = variant_label(algo, values)
                for seed in seeds:
                    found.append(Trial(env_id, algo, seed, label, str(out / _short(env_id) / label / f"seed{seed}"),
                                       {**hp, **values}, dict(env_kwargs or {}), **train_kwargs))
    labels = [(t.env_id, t.label, t.seed) for t in found]
    if len(set(labels)) != len(labels):
        raise ValueError("grid: two variants map to the same folder name; use values that differ in their text")
    check_trials(found)
    return found


def _check_variant(trial: Trial) -> int:
    """What ``agents.train.train`` checks of ``trial`` before it trains (``agents.train.prepare``),
    without training; returns the trial's ``n_envs``."""
    from .train import prepare

    return prepare(trial.env_id, trial.algo, timesteps=trial.timesteps, n_envs=trial.n_envs,
                   env_kwargs=trial.env_kwargs, hp=trial.hp, conf=trial.conf, eval_freq=trial.eval_freq,
                   checkpoint_freq=trial.checkpoint_freq, eval_bounds=trial.eval_bounds).tc.n_envs


def check_trials(trial_list: list[Trial]) -> None:
    """Check every trial's arguments in this process, before any runs on Ray (a bad argument is
    a ValueError there: the same on every attempt): what ``agents.train.train`` checks before
    training (each variant once), ``eval_cases`` in 1 … ``benchmarks.leaderboard.MAX_CASES``,
    and the seeds: each trial's training seeds (``seed`` … ``seed + n_envs − 1``, at most
    ``benchmarks.leaderboard.MAX_SEED``) and validation seeds clear of the leaderboard's test seeds
    (``benchmarks.leaderboard.check_seeds``), and its folder's place (``qtoc_envs.checks.folder_place``:
    not a file, which the trained run could not land in).

    Raises:
        ValueError, TypeError: the argument named in the message.
    """
    from .train import check_seeds

    n_envs: dict[str, int] = {}
    for t in trial_list:
        checks.folder_place("out", t.folder)
        key = json.dumps({**asdict(t), "seed": None, "folder": None, "label": None}, sort_keys=True, default=repr)
        if key not in n_envs:
            n_envs[key] = _check_variant(t)
        check_seeds(t.seed, n_envs[key], t.eval_cases)


def _summary(folder: str | Path, status: str) -> dict[str, Any]:
    config = json.loads((Path(folder) / "config.json").read_text())
    return {"status": status, "cpu_seconds": config["cpu_seconds"], "wall_seconds": config["wall_seconds"]}


def _scratch_root() -> Path:
    return scratch_root("sweep")


def _scratch(trial: Trial) -> Path:
    """The trial's folder on the worker's node: one per trial, so that a retry clears what an
    attempt that died left there."""
    tag = hashlib.sha256(str(Path(trial.folder).resolve()).encode()).hexdigest()[:16]
    return _scratch_root() / tag


def clear_stale_scratch() -> list[Path]:
    """Remove this node's trial scratch folders whose owner is gone (the trial's worker process, named
    by the ``<tag>.owner`` file beside the folder: a killed sweep's), and the folders without an
    owner file (``benchmarks.ray_backend.clear_stale_scratch``); returns what was removed."""
    return clear_stale(_scratch_root())


def run_trial(trial: Trial) -> dict[str, Any]:
    """On a worker: train ``trial`` into a scratch folder of this node (cleared first, with the
    stale scratch folders of killed sweeps: :func:`clear_stale_scratch`) and return
    {"status": "trained", "cpu_seconds", "wall_seconds", "files": {relative path: bytes}}; the
    driver writes the files into ``trial.folder``."""
    from .train import train

    with scratch(_scratch(trial)) as folder:
        train(trial.env_id, trial.algo, seed=trial.seed, timesteps=trial.timesteps, n_envs=trial.n_envs,
              env_kwargs=trial.env_kwargs, hp=trial.hp, out=folder, threads=trial.threads, conf=trial.conf,
              eval_freq=trial.eval_freq, eval_cases=trial.eval_cases, eval_bounds=trial.eval_bounds,
              checkpoint_freq=trial.checkpoint_freq,
              progress_bar=False, tensorboard=False)
        files = {str(f.relative_to(folder)): f.read_bytes() for f in sorted(folder.rglob("*")) if f.is_file()}
        return {**_summary(folder, "trained"), "files": files}


def _land(folder: Path, files: dict[str, bytes]) -> None:
    """Write a trained run's ``files`` as ``folder``: into ``.<name>.partial`` beside it (hidden from
    the leaderboard's ``seed*`` glob), then renamed (what an unfinished earlier run left in
    ``folder`` is removed first)."""
    partial = folder.with_name(f".{folder.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    for rel, data in files.items():
        path = partial / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(partial, folder)


def _write_manifest(out: Path, entries: dict[str, dict]) -> None:
    from benchmarks.tables import atomic_write

    atomic_write(out / MANIFEST, json.dumps({"trials": list(entries.values())}, indent=1, default=repr) + "\n")


def sweep(trial_list: list[Trial], out: str | Path, *, address: str | None = None,
          max_retries: int | None = None) -> dict[str, dict]:
    """Run the unfinished trials of ``trial_list`` as Ray tasks (``benchmarks.ray_backend``);
    returns {folder: manifest entry} (``status``: trained, done before or failed; a failed one
    has ``error`` and ``deterministic``: :func:`describe_failure`).

    Raises:
        ValueError, TypeError: a bad argument of a trial (:func:`check_trials`), ``max_retries``
            not in 0 … :data:`MAX_RETRIES`, or an ``out`` that cannot be made; before Ray starts.
        benchmarks.ray_backend.TasksFailed: after the others ended, if a trial failed on every attempt
            (or raised).
    """
    from benchmarks.ray_backend import MAX_RETRIES as DEFAULT_RETRIES, TasksFailed, map_unordered, session

    retries = DEFAULT_RETRIES if max_retries is None else checks.integer("max_retries", max_retries, 0, MAX_RETRIES)
    check_trials(trial_list)
    out = checks.output_folder("out", out)
    clear_stale_scratch()                   # what a killed sweep left on this node
    entries = {t.folder: {**asdict(t), "status": "done before" if finished(t.folder) else "pending"}
               for t in trial_list}
    todo = [t for t in trial_list if entries[t.folder]["status"] == "pending"]
    for t in trial_list:
        if entries[t.folder]["status"] == "done before":
            entries[t.folder].update(_summary(t.folder, "done before"))
    _write_manifest(out, entries)
    print(f"sweep: {len(trial_list)} trials, {len(trial_list) - len(todo)} finished before, {len(todo)} to run "
          f"→ {out}", file=sys.stderr)

    def landed(trial: Trial, result: dict) -> None:
        _land(Path(trial.folder), result.pop("files"))
        entries[trial.folder].update(result)
        _write_manifest(out, entries)
        print(f"{result['status']}: {trial.folder} ({result['cpu_seconds'] / 60:.2f} CPU-min)", file=sys.stderr)

    cpus = max((t.threads for t in todo), default=1)
    # a new local instance without the dashboard (one process fewer to outlive a killed driver)
    init = {"include_dashboard": False} if address in (None, "local") else {}
    try:
        if todo:
            # a session that starts Ray runs in a reaper (a SIGKILLed driver's Ray processes ended, then
            # the stale scratch folders removed) and turns SIGTERM into KeyboardInterrupt
            with session(address, cleanup=CLEANUP, **init):
                map_unordered(run_trial, todo, landed, address=address, num_cpus=cpus, max_retries=retries)
    except TasksFailed as exc:
        for trial, err in exc.failures:
            text, again = describe_failure(err)
            entries[trial.folder].update(status="failed", error=text[-2000:], deterministic=not again)
        _write_manifest(out, entries)
        raise
    return entries


def describe_failure(err: BaseException) -> tuple[str, bool]:
    """A failed trial's error (``benchmarks.ray_backend.TasksFailed.failures``) as text without
    ANSI colour codes, and whether running it again may succeed: not where ``run_trial`` raised a
    ValueError or TypeError (a bad argument, the same on every run), yes where its worker died."""
    from benchmarks.ray_backend import ANSI

    cause = getattr(err, "cause", None)          # ray.exceptions.RayTaskError: what the task raised
    if isinstance(cause, BaseException):
        return ANSI.sub("", f"{type(cause).__name__}: {cause}"), not isinstance(cause, (ValueError, TypeError))
    return ANSI.sub("", f"{type(err).__name__}: {err}"), True


def main(argv: list[str] | None = None) -> int:
    from .train import add_run_options

    ap = argparse.ArgumentParser(prog="python -m agents.sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", nargs="+", required=True, help="env ids (PMSMTorque, PMSMTorque-v0 or qtoc/PMSMTorque-v0)")
    ap.add_argument("--algo", nargs="+", required=True, help="algorithms (agents.algos.ALGOS)")
    ap.add_argument("--seed", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--grid", nargs="*", default=[], metavar="K=[V1,V2]",
                    help="hyperparameters to sweep: YAML lists, one trial per combination")
    ap.add_argument("--hp", nargs="*", default=[], metavar="K=V", help="hyperparameter overrides of every trial")
    ap.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="env keyword arguments of every trial")
    ap.add_argument("--timesteps", type=int, default=None, help="default: each entry's n_timesteps")
    ap.add_argument("--n-envs", type=int, default=None, help="default: each entry's n_envs")
    add_run_options(ap)
    ap.add_argument("--cpus-per-trial", type=int, default=1, help="Ray CPUs and torch threads per trial")
    ap.add_argument("--out", default="agents/sweep", help="the zoo-layout folder of the run folders")
    ap.add_argument("--address", default=None, help="Ray cluster: auto, HOST:PORT or ray://HOST:10001; default "
                    "ray.init()'s (this machine's cluster if one runs, else a new local instance)")
    ap.add_argument("--max-retries", type=int, default=None, help="Ray retries of a trial whose worker died (3)")
    ap.add_argument("--list", action="store_true", help="print the trials and their status; train nothing")
    args = ap.parse_args(argv)
    if args.max_retries is not None and not 0 <= args.max_retries <= MAX_RETRIES:
        ap.error(f"--max-retries: expected an integer in [0, {MAX_RETRIES}], got {args.max_retries}")
    from benchmarks.ray_backend import TasksFailed

    try:
        eval_cases, eval_bounds = validation_options(args)
        found = trials(args.env, args.algo, args.seed, args.out, grid=parse_overrides(args.grid, "--grid"),
                       hp=parse_overrides(args.hp, "--hp"), env_kwargs=parse_overrides(args.env_kwargs, "--env-kwargs"),
                       timesteps=args.timesteps, n_envs=args.n_envs, threads=args.cpus_per_trial, conf=args.conf,
                       eval_freq=args.eval_freq, eval_cases=eval_cases, eval_bounds=eval_bounds,
                       checkpoint_freq=args.checkpoint_freq)
        if args.list:
            for t in found:
                checks.folder_place("out", t.folder)
            for t in found:
                print(f"{'finished' if finished(t.folder) else 'to run  '}  {t.folder}  hp={t.hp}")
            return 0
        with sigterm_interrupts():
            entries = sweep(found, args.out, address=args.address, max_retries=args.max_retries)
    except (ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except TasksFailed as exc:
        again = False
        print(f"error: {len(exc.failures)} trial(s) failed:", file=sys.stderr)
        for trial, err in exc.failures:
            text, retry = describe_failure(err)
            again |= retry
            last = [ln for ln in text.splitlines() if ln.strip()][-1:] or [""]
            print(f"  {trial.folder}: {last[0][:500]} ("
                  + ("its worker died on every attempt: run the same command again to retry it" if retry else
                     "the same on every run: fix the trial's arguments") + ")", file=sys.stderr)
        return 1 if again else 2
    except KeyboardInterrupt as exc:
        print(f"\ninterrupted{f' ({exc})' if str(exc) else ''}: the finished trials are in {args.out}; run the same "
              "command again to go on", file=sys.stderr)
        return 130
    cpu = sum(e.get("cpu_seconds") or 0 for e in entries.values() if e["status"] == "trained")
    print(f"sweep done: {len(entries)} trials in {args.out} ({cpu / 60:.2f} CPU-min trained now); rank them with "
          f"python -m benchmarks.leaderboard --zoo {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
