"""The benchmark runner: every applicable policy on every case of a suite.

    python -m benchmarks.run --suite thesis [--env ID ...] [--policy SPEC ...]
        [--actuation finite|continuous ...] [--out DIR] [--cases N] [--seed S]
        [--jobs J] [--max-time SECONDS] [--bounds model|all|lp|analytic] [--no-plots]
        [--backend local|ray] [--address auto|HOST:PORT|ray://HOST:PORT]
    python -m benchmarks.run --suite leaderboard [...]   (= python -m benchmarks.leaderboard)

``--policy`` (default: every reference controller that ``baselines.available(env,
benchmark=True)`` lists for each env and actuation: the registered policies that control
the env's own task; e.g. ``pi_sqtoc``, which tracks its own load-speed reference, runs only
when named) takes registered names, ``module:attr`` objects or
factories with ``predict``, and saved SB3 models (``path.zip`` or ``algo:path``); see
``benchmarks.policies``. Finished cases are written to ``DIR/results.json``,
``results.csv`` and ``results.md`` (temporary file + ``os.replace``; the previous
``results.json`` is kept as ``results.json.bak``): with ``--jobs 1`` after each case, with
workers every :data:`SAVE_MIN_S` seconds or so (:meth:`Store.save_due`), and at the end or on
an interrupt; running again with the same ``--out`` skips the finished cases, so an
interrupted run loses nothing and a killed one the cases of its last seconds (cases that raised, and rows
measured with another band than the env now sets, are rerun; bounds of another
``bounds.VERSION`` are recomputed). The thesis suite also writes the per-env plots to ``DIR/plots``.
Cases run in ``--jobs`` worker processes (default: up to 2), the longest first, and a case
waits while a worker compiles the kernels of its env variant for another (:func:`next_task`:
the second worker then reads them from numba's on-disk cache instead of building them too); each
case's time-optimal bound (``benchmarks.bounds``) is computed once per case, not per policy.
A random suite's cases of one env and actuation run each policy in batches of up to
:data:`BATCH` cases (``benchmarks.episode.run_cases``: one vector env, one policy object per
case, the same rows as one by one, each decision still timed on its own).
``--backend ray`` runs the same tasks (:func:`run_task`) as Ray tasks instead, on a local Ray
instance or the cluster at ``--address`` (``benchmarks.ray_backend``: a task whose worker dies
is retried), and this process writes their results into the same files as they arrive.

Crash safety. One run writes to a folder at a time: ``DIR/.lock`` is held with ``flock``,
which the kernel releases when the run's process dies, however it dies; the workers
(``benchmarks.workers``) do not hold it and die with the run (SIGKILL included); with
``--backend ray``, a local Ray instance that the run started is ended by the reaper process of
``benchmarks.ray_backend.session`` when the run is SIGKILLed. SIGTERM stops a run like Ctrl-C, on
either backend (the finished cases are saved; exit status 130). An unreadable
``results.json`` (truncated, empty, or valid JSON of another shape: ``tables.check_results``)
is set aside as ``results.json.damaged`` (``.damaged.2``, … beside an earlier one, which is kept)
with a warning naming it, and the run goes on from
``results.json.bak`` (the cases after that copy are rerun) or, without a good copy, from
nothing; an unusable heartbeat in ``.lock`` is ignored with a warning naming it; the temporary
files a killed run's writes left (``results.json.tmp``, a trace's ``.npz.tmp``) are removed by the
next run that takes the folder, under the lock (:func:`leftover_tmps`). Every
argument is checked, and every ``--policy`` loaded, before the folder is touched: a rejected
command line (exit 2) leaves it as it was, and so does a path of the wrong kind in it
(:func:`check_folder`: ``results.json`` a directory, ``traces`` a file); so does a folder the
run cannot write in (``qtoc_envs.checks.output_folder``, ``traces`` too) or a ``.lock`` or
``results.json`` it cannot read (exit 2, naming the path). A file that cannot be written mid-run
(a full disk: :func:`guarded`) stops the run with an error naming it (exit 1); each file is the
old or the new one, and the same command goes on. A folder without rows
takes any configuration. ``meta.wall_s`` is the wall time of every
run that wrote the folder, killed ones included (``meta.sessions_wall_s``, one entry per
run; a run's entry is kept up to date in ``DIR/.lock`` about every second while it waits
for its workers, and after each finished case).
"""
from __future__ import annotations

import argparse
import fcntl
import json
import math
import os
import shlex
import sys
import time
from concurrent.futures import FIRST_COMPLETED, wait
from itertools import zip_longest
from pathlib import Path
from typing import Callable

from qtoc_envs import checks, files

from . import policies
from .bounds import MODES
from .bounds import VERSION as BOUNDS_VERSION
from .episode import batchable, case_bands, case_bound, case_steps, make_env, run_case, run_cases
from .leaderboard import MAX_CASES
from .scenarios import ACTUATIONS, DEFAULT_CASES, SUITES, Case, cases, resolve_env
from .tables import (atomic_write, check_results, check_targets, joined, markdown, wall_times, write_csv,
                     write_json)
from .workers import stop_workers, worker_pool

#: The most worker processes ``--jobs`` takes.
MAX_JOBS = 256

RESULTS = ("results.json", "results.csv", "results.md")
#: The other files the runner writes in a results folder (beside each file, its ``.tmp`` while it is
#: written) and its folders.
OTHER_FILES = ("results.json.bak", ".lock")
#: The suffix of a results.json set aside as unreadable (``results.json.damaged``, then ``.damaged.2``, …:
#: ``qtoc_envs.files.set_aside``).
DAMAGED = ".damaged"
FOLDERS = ("traces", "plots")
#: While it waits for its workers, a run rewrites its wall-time entry in DIR/.lock this often [s].
HEARTBEAT_S = 1.0
#: Where the tasks run: this machine's processes, or Ray tasks (``benchmarks.ray_backend``).
BACKENDS = ("local", "ray")
#: What the policies observe: the env's full state, or its measured signals.
OBSERVATIONS = ("full", "measured")
#: Finished cases are written at most this often [s] (and at the end of the run, and when it
#: is interrupted): a killed run loses the cases of its last few seconds, which its rerun redoes.
SAVE_MIN_S = 2.0
#: … and at most this share of the run's time goes to writing (a write of a few thousand rows
#: takes most of a second).
SAVE_SHARE = 0.1
#: Most cases of one batched task (``benchmarks.episode.run_cases``): its recorded states take
#: about 2 MB per case of 35,800 samples (IMSpeed finite), and the workers' loads stay even.
BATCH = 50


class _Progress:
    """tqdm when installed, else one line per finished task."""

    def __init__(self, total: int) -> None:
        self.total, self.done = total, 0
        try:
            from tqdm import tqdm
            self._bar = tqdm(total=total, unit="case", dynamic_ncols=True, file=sys.stderr)
        except ImportError:
            self._bar = None

    def update(self, label: str) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.set_postfix_str(label[-60:], refresh=False)
            self._bar.update(1)
        else:
            print(f"[{self.done}/{self.total}] {label}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _policy_specs(case: Case, requested: list[str] | None, seen: set[str]) -> list[str]:
    """The specs to run on ``case``; adds the registered names that fit it to ``seen``."""
    env = make_env(case)
    try:
        seen.update(policies.baselines.available(env))
        if requested:
            return [s for s in requested if policies.applicable(s, env)]
        # the default set: the policies registered with benchmark=True (those that control
        # the env's own task); the others run only when named with --policy
        return policies.baselines.available(env, benchmark=True)
    finally:
        env.close()


def _bound(case: Case, mode: str) -> dict:
    """The case's bound dict (``benchmarks.episode.case_bound``), or one that says why there is none."""
    try:
        return case_bound(case, mode)
    except Exception as exc:          # noqa: BLE001 - no bound is a result, not a crash
        return {"t_min": None, "t_min_band": None, "bound": None, "error": f"{type(exc).__name__}: {exc}"}


def run_task(task: tuple) -> tuple:
    """One task of a run: ``("bound", case, mode)`` → ``("bound", case key, bound dict)``,
    ``("row", case, spec, observation, trace_dir)`` → ``("row", row key, row)`` or
    ``("rows", cases, spec, observation, trace_dir)`` → ``("rows", row keys, rows)`` (one batch,
    ``benchmarks.episode.run_cases``) or ``("bounds", cases, mode)`` → ``("bounds", case keys,
    bound dicts)``; the function every backend runs (in this process, a ``--jobs`` worker or a
    Ray task)."""
    kind = task[0]
    if kind == "rows":
        _, batch, spec, observation, trace_dir = task
        rows = run_cases(batch, spec, observation, trace_dir)
        return "rows", [r["key"] for r in rows], rows
    if kind == "bounds":
        return "bounds", [c.key for c in task[1]], [_bound(c, task[2]) for c in task[1]]
    if kind == "bound":
        return "bound", task[1].key, _bound(task[1], task[2])
    _, case, spec, observation, trace_dir = task
    row = run_case(case, spec, observation, trace_dir)
    return "row", row["key"], row


def leftover_tmps(out: Path) -> list[Path]:
    """The temporary files of the runner's writes under its lock in the results folder ``out``
    (``tables.atomic_write``'s ``<name>.tmp``): beside each of :data:`RESULTS` and
    :data:`OTHER_FILES`, and every ``.tmp`` in ``traces`` (the ones there, of the traces). While
    no run holds the lock, those that exist are a killed run's. ``plots`` is not among them: the
    plots are drawn after the run lets go of the lock, through temporary files named for their
    process, which ``plots.plot_all`` removes once their writers are gone."""
    found = [files.beside(out / n) for n in RESULTS + OTHER_FILES]
    traces = out / FOLDERS[0]
    if traces.is_dir():
        found += sorted(traces.glob("*" + files.TMP_SUFFIX))
    return found


class Store:
    """The run's state on disk: rows and bounds, rewritten atomically after each case.

    Holds ``out/.lock`` (``flock``) while open; the lock file's text is this run's
    heartbeat, ``{"pid", "sessions_wall_s"}`` (every run's wall time so far, this one's
    last), read back by the next run to account for killed runs (module docstring). Once it
    holds the lock and has read the folder, it removes the temporary files a killed run left
    (:func:`leftover_tmps`); a folder it refuses keeps them.
    """

    def __init__(self, out: Path, meta: dict) -> None:
        self.out = out
        try:
            self._lock = open(out / ".lock", "a+", encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"out: cannot open the folder's lock file {str(out / '.lock')!r}: "
                             f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = self._heartbeat(warn=False).get("pid")
            self._lock.close()
            raise ValueError(f"out: {str(out)!r}: another benchmark run{f' (pid {holder})' if holder else ''} is "
                             "writing there; wait for it or use another --out") from None
        self.path = out / "results.json"
        self.backup = out / "results.json.bak"
        self.rows: dict = {}
        self.bounds: dict = {}
        self.meta = dict(meta)
        self._clock = time.perf_counter()
        self._dirty = False
        self._saved_at = -math.inf
        self._save_s = 0.0
        try:
            self._load(meta)
        except BaseException:
            self.close()
            raise
        files.remove_tmps(leftover_tmps(out))

    @property
    def lock_fd(self) -> int:
        """The lock's descriptor (for the workers to close: they must not hold it)."""
        return self._lock.fileno()

    def _heartbeat(self, warn: bool = True) -> dict:
        """The lock file's heartbeat, or {} where there is none (an empty file) or it is unusable:
        unreadable (e.g. cut by a kill) or not ``{"pid", "sessions_wall_s"}`` with a positive
        integer pid and wall times [s] in 0 … ``tables.MAX_WALL_S`` (``warn``: with a warning naming
        the file)."""
        try:
            self._lock.seek(0)
            text = self._lock.read()
            beat = json.loads(text) if text.strip() else {}
            if not isinstance(beat, dict):
                raise TypeError(f"expected an object, got {type(beat).__name__}")
            if "pid" in beat:
                checks.integer("pid", beat["pid"], 1, 2 ** 31 - 1)
            if "sessions_wall_s" in beat:
                beat["sessions_wall_s"] = wall_times("sessions_wall_s", beat["sessions_wall_s"])
        except (OSError, ValueError, TypeError, RecursionError) as exc:    # UnicodeDecodeError: a ValueError
            if warn:
                print(f"warning: {self.out / '.lock'}: unusable heartbeat ({exc}); ignored (the wall time of "
                      "the run that wrote it is not counted)", file=sys.stderr)
            return {}
        return beat

    def _read_results(self) -> dict | None:
        """results.json, else results.json.bak, else None; a results.json whose content is not the
        runner's is moved to results.json.damaged (``.damaged.2``, … where that name is taken: an
        earlier damaged file is kept), with a warning naming both files. A file the
        system does not let this run read (no permission, an I/O error) is a ValueError naming it:
        it may be good, so it is left as it is."""
        damaged, kept = [], ""
        for path in (self.path, self.backup):
            if not path.exists():
                continue
            try:
                text = path.read_bytes()
            except OSError as exc:
                raise ValueError(f"out: cannot read {str(path)!r}: {exc.strerror or exc}; make it readable "
                                 "(or move it away) and run again") from None
            try:
                data = check_results(path.name, json.loads(text.decode("utf-8")))
            except (ValueError, TypeError, RecursionError) as exc:    # UnicodeDecodeError: a ValueError
                damaged.append(f"{path} ({exc})")
                if path == self.path:
                    kept = f", kept as {files.set_aside(path, DAMAGED).name}"
                continue
            if damaged:
                print(f"warning: unreadable {'; '.join(damaged)}{kept}; going on from "
                      f"{path} (cases finished after it was written are rerun)", file=sys.stderr)
            return data
        if damaged:
            print(f"warning: unreadable {'; '.join(damaged)}{kept}; no good copy "
                  f"({self.backup.name}): every case is rerun", file=sys.stderr)
        return None

    def _load(self, meta: dict) -> None:
        data = self._read_results()
        old = {} if data is None else data.get("meta", {})
        other = [key for key in ("suite", "max_time", "observation", "seed") if key in old and old[key] != meta[key]]
        if other and data.get("rows"):
            key = other[0]
            raise ValueError(f"out: {str(self.out)!r} holds results with {key}={old[key]!r}, this run has "
                             f"{meta[key]!r}; use another --out")
        if data is not None and not other:     # a folder without rows takes any configuration (not its bounds)
            self.rows = data.get("rows", {})
            self.bounds = data.get("bounds", {})
        sessions = old.get("sessions_wall_s", [old["wall_s"]] if old.get("wall_s") else [])
        # the previous run's last heartbeat (killed or not) holds every run's time up to its own,
        # also those of runs killed before they saved a case
        beat = self._heartbeat().get("sessions_wall_s")
        if beat is not None:
            sessions = [max(a, b) for a, b in zip_longest(sessions, beat, fillvalue=0.0)]
        self._session = len(sessions)
        self.meta["sessions_wall_s"] = sessions + [0.0]
        self._beat()

    def _beat(self) -> None:
        """Bring this run's wall time up to date in meta and in the lock file's heartbeat."""
        sessions = self.meta["sessions_wall_s"]
        sessions[self._session] = time.perf_counter() - self._clock
        self.meta["wall_s"] = sum(sessions)
        if self._lock.closed:
            return
        with checks.naming(self.out / ".lock"):
            self._lock.seek(0)
            self._lock.truncate()
            self._lock.write(json.dumps({"pid": os.getpid(), "sessions_wall_s": sessions}))
            self._lock.flush()

    def heartbeat(self) -> None:
        """Record this run's wall time so far (the next run counts it if this one is killed), and
        write the files if cases finished since the last write and it is due (:meth:`save_due`)."""
        self._beat()
        self.save_due()

    def finished(self, key: str, bands: dict[str, float] | None = None) -> bool:
        """A row is finished if it ran (or does not apply) and, given the case's current
        ``bands``, was measured with the same bands (a changed band floor reruns it)."""
        r = self.rows.get(key)
        if r is None or r.get("status") not in ("ok", "n/a"):
            return False
        return r["status"] == "n/a" or bands is None or all(
            r.get(f"{n}.band") is not None and abs(r[f"{n}.band"] - b) <= 1e-12 * max(1.0, abs(b))
            for n, b in bands.items())

    def add(self, kind: str, key: str, value: dict) -> None:
        """A finished row or bound (written by the next :meth:`save` or due :meth:`save_due`)."""
        (self.bounds if kind == "bound" else self.rows)[key] = value
        self._dirty = True
        self._beat()

    def add_many(self, kind: str, values: dict[str, dict]) -> None:
        """Several finished rows or bounds (a batch) at once."""
        (self.bounds if kind == "bounds" else self.rows).update(values)
        self._dirty = True
        self._beat()

    def save_due(self) -> None:
        """Write the files if something is unwritten and the last write is at least
        :data:`SAVE_MIN_S` s, and :data:`SAVE_SHARE`⁻¹ times its own duration, ago: a run spends
        at most that share of its time writing, however many rows it holds."""
        if self._dirty and time.perf_counter() - self._saved_at >= max(SAVE_MIN_S, self._save_s / SAVE_SHARE):
            self.save()

    def save(self) -> None:
        """Write results.json (the previous one kept as results.json.bak), results.csv and results.md."""
        t0 = time.perf_counter()
        self._beat()
        write_json(self.path, self.meta, self.rows, self.bounds, backup=self.backup)
        rows = joined(self.rows, self.bounds)
        write_csv(self.out / "results.csv", rows)
        atomic_write(self.out / "results.md", markdown(rows, self.meta))
        self._dirty = False
        self._saved_at = time.perf_counter()
        self._save_s = self._saved_at - t0

    def markdown(self) -> str:
        return markdown(joined(self.rows, self.bounds), self.meta)

    def close(self) -> None:
        """Release the folder's lock (also released when the process ends)."""
        if not self._lock.closed:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()


def _batched(tasks: list[tuple]) -> list[tuple]:
    """``tasks`` with the row tasks of one policy spec on batchable cases (one env, actuation,
    suite and duration, random resets: ``benchmarks.episode.batchable``) joined into
    ``("rows", cases, spec, observation, trace_dir)`` tasks of at most :data:`BATCH` cases, and
    those cases' bound tasks into ``("bounds", cases, mode)`` tasks (saved once per task)."""
    groups: dict[tuple, list[Case]] = {}
    bound_groups: dict[tuple, list[Case]] = {}
    out = []
    for t in tasks:
        if t[0] == "row" and t[1].scenario is None:
            c = t[1]
            groups.setdefault((c.env_id, c.actuation, c.suite, c.duration, t[2], t[3], t[4]), []).append(c)
        elif t[0] == "bound" and t[1].scenario is None:
            c = t[1]
            bound_groups.setdefault((c.env_id, c.actuation, c.suite, t[2]), []).append(c)
        else:
            out.append(t)
    for (*_, mode), group in bound_groups.items():
        out += [("bounds", group[i:i + BATCH], mode) for i in range(0, len(group), BATCH)]
    for (*_, spec, observation, trace_dir), group in groups.items():
        for i in range(0, len(group), BATCH):
            chunk = group[i:i + BATCH]
            out += ([("rows", chunk, spec, observation, trace_dir)] if batchable(chunk)
                    else [("row", c, spec, observation, trace_dir) for c in chunk])
    return out


def _task_samples(task: tuple) -> float:
    """A task's plant samples (its cost, roughly): a row's case length, a batch's in all."""
    if task[0] in ("rows", "bounds"):
        return len(task[1]) * case_steps(task[1][0], 46e-6 if task[1][0].actuation == "continuous" else 30e-6)
    return case_steps(task[1], 46e-6 if task[1].actuation == "continuous" else 30e-6)


def warm_key(task: tuple) -> tuple | None:
    """What a task compiles on its first run in a worker: a row task's env variant (env id,
    actuation, observation and the policy's interface kwargs, ``policies.env_kwargs``), whose
    numba kernels (plant, inner loop, and mostly the policy's own) are cached on disk once built;
    None for a bound task."""
    if task[0] not in ("row", "rows"):
        return None
    case = task[1][0] if task[0] == "rows" else task[1]
    kwargs = tuple(sorted((k, repr(v)) for k, v in policies.env_kwargs(task[2]).items()))
    return case.env_id, case.actuation, task[3], kwargs


def next_task(queue: list[tuple[tuple | None, tuple]], running, warm: set) -> int:
    """The index in ``queue`` ((warm key, task) pairs, in priority order) of the task to start
    next: the first whose key is None, warm (a task of that key has finished: its compiled code
    is in numba's on-disk cache) or not being built by a running task (``running``: the keys of
    the running tasks); else the first, when every queued task waits on a running one's build.
    So two workers do not compile the same kernels side by side."""
    busy = {k for k in running if k is not None and k not in warm}
    for i, (key, _) in enumerate(queue):
        if key is None or key in warm or key not in busy:
            return i
    return 0


def _plan(todo_cases: list[Case], policy_specs: list[str] | None,
          max_time: float | None) -> dict[tuple[str, str], list[str]]:
    """The specs to run on each (env id, actuation) of ``todo_cases`` (a case's env depends on
    those alone, ``make_env``), or a ValueError naming ``--policy`` for a spec that cannot be loaded
    (``policies.check``) or fits none of the cases, or ``max_time`` where a case is shorter than
    one sampling period of its env."""
    for spec in policy_specs or ():
        policies.check(spec)
    fitting: set[str] = set()
    specs_of: dict[tuple[str, str], list[str]] = {}
    for case in todo_cases:
        here = (case.env_id, case.actuation)
        if here in specs_of:
            continue
        specs_of[here] = _policy_specs(case, policy_specs, fitting)
        env = make_env(case)
        h = env.unwrapped.core.h
        env.close()
        if case.duration < h * (1.0 - 1e-9):
            raise ValueError(f"max_time: expected at least one sampling period of every case ({h * 1e6:.5g} µs "
                             f"for {case.env_id} {case.actuation}), got {max_time!r} s")
    for s in policy_specs or ():
        msg = policies.run_misfit(s, list(specs_of))
        if msg:
            raise ValueError(msg)
    unknown = [s for s in policy_specs or () if policies.kind(s) == "registry" and s not in fitting]
    if unknown:
        raise ValueError(f"--policy: {unknown} fit none of the selected envs/actuations; registered names that "
                         f"do: {sorted(fitting)}")
    return specs_of


def _execute(store: Store, todo_cases: list[Case], specs_of: dict[tuple[str, str], list[str]], mode: str,
             observation: str, trace_dir: str, jobs: int, after_each, suite: str, backend: str = "local",
             address: str | None = None) -> None:
    tasks = []
    for case in todo_cases:
        old = store.bounds.get(case.key)
        if (old is None or old.get("version") != BOUNDS_VERSION
                or MODES.index(mode) > MODES.index(old.get("mode", "analytic"))):
            tasks.append(("bound", case, mode))
        bands = case_bands(case)
        for spec in specs_of[(case.env_id, case.actuation)]:
            if not store.finished(f"{case.key}|{spec}", bands):
                tasks.append(("row", case, spec, observation, trace_dir))
    tasks = _batched(tasks)
    # the bounds and the longest episodes first: better use of the workers
    tasks.sort(key=lambda t: (t[0] not in ("bound", "bounds"), -_task_samples(t)))
    n_rows = sum(1 if t[0] == "row" else len(t[1]) for t in tasks if t[0] in ("row", "rows"))
    workers = "on Ray" if backend == "ray" else f"{jobs} worker(s)"
    print(f"{suite}: {len(todo_cases)} cases, {n_rows} policy runs to do "
          f"({sum(1 for r in store.rows.values() if r.get('status') in ('ok', 'n/a'))} done before), "
          f"{workers} → {store.out}", file=sys.stderr)
    bar = _Progress(sum(len(t[1]) if t[0] in ("rows", "bounds") else 1 for t in tasks))

    def done(result: tuple) -> None:
        kind, key, value = result
        if kind in ("rows", "bounds"):
            store.add_many(kind, dict(zip(key, value)))
            for k, v in zip(key, value):
                if kind == "rows":
                    _report(k, v)
                else:
                    bar.update(f"bound {k}" + (f" ERROR {v['error']}" if v.get("error") else ""))
            return
        store.add(kind, key, value)
        if kind == "row":
            _report(key, value)
        else:
            bar.update(f"bound {key}" + (f" ERROR {value['error']}" if value.get("error") else ""))

    def _report(key: str, value: dict) -> None:
        label = key
        if value.get("status") == "error":
            label += f" ERROR {value.get('error')}"
        bar.update(label)
        if after_each is not None:
            after_each(key, value)

    try:
        if backend == "ray":
            from .ray_backend import run_benchmark_tasks     # imports ray; the local runner does not

            run_benchmark_tasks(tasks, done, store.heartbeat, address=address)
            return
        if jobs <= 1:
            for t in tasks:
                done(run_task(t))
                store.save()
            return
        pool = worker_pool(jobs, close_fds=(store.lock_fd,))
        try:
            queue = [(warm_key(t), t) for t in tasks]
            running: dict = {}                 # future → its task's warm key
            warm: set = set()

            def fill() -> None:
                while queue and len(running) < jobs:
                    key, t = queue.pop(next_task(queue, running.values(), warm))
                    running[pool.submit(run_task, t)] = key

            fill()
            while running:
                finished, _ = wait(running, timeout=HEARTBEAT_S, return_when=FIRST_COMPLETED)
                results = []
                for f in finished:
                    warm.add(running.pop(f))
                    results.append(f.result())
                fill()                          # the workers first, then the bookkeeping
                for r in results:
                    done(r)
                store.heartbeat()
        except BaseException:
            stop_workers(pool)                  # now, not after the running cases
            raise
        pool.shutdown(wait=True)
    finally:
        bar.close()


def check_jobs(jobs: object) -> int:
    """``--jobs`` as an int in 1 … :data:`MAX_JOBS`, or a ValueError/TypeError naming ``jobs``."""
    return checks.integer("jobs", jobs, 1, MAX_JOBS)


def check_folder(out: Path, plots: bool) -> None:
    """A ValueError naming ``out`` and the path where the results folder ``out`` holds something
    else than a file where the runner writes one (:data:`RESULTS`, :data:`OTHER_FILES` and their
    ``.tmp`` files: ``results.json`` a directory) or a file where it makes a folder (``traces``,
    and ``plots`` with ``plots``), or where ``out`` is another tool's results folder (a robustness
    run's or a leaderboard's, whose results.csv the run would replace: ``tables.check_targets``);
    nothing where ``out`` does not exist yet."""
    check_targets(out, RESULTS + OTHER_FILES, "the benchmark")
    for name in FOLDERS[:2 if plots else 1]:
        path = out / name
        if path.exists() and not path.is_dir():
            raise ValueError(f"out: {str(path)!r} is a file; the runner keeps a folder there: move it away or use "
                             "another --out")


def unique(values: list | None) -> list | None:
    """``values`` without repeats, in their order (None stays None)."""
    return None if values is None else [v for i, v in enumerate(values) if v not in values[:i]]


def run_suite(suite: str = "thesis", *, envs: list[str] | None = None, policy_specs: list[str] | None = None,
              actuations: list[str] | None = None, out: str | Path = "results/thesis", n_cases: int | None = None,
              seed: int = 0, jobs: int = 1, max_time: float | None = None, observation: str = "full",
              plots: bool = True, command: str = "", after_each: Callable[[str, dict], None] | None = None,
              bounds: str | None = None, backend: str = "local", address: str | None = None) -> Store:
    """Run the suite and write the results to ``out``; returns the :class:`Store`.

    ``backend``: ``"local"`` (this process, or ``jobs`` worker processes) or ``"ray"`` (every
    bound and row a Ray task, ``benchmarks.ray_backend``; ``jobs`` is then unused, Ray runs as
    many at once as its cluster has CPUs) at ``address`` (None: ``ray.init()``'s default, a
    new local instance unless this machine runs a cluster). The files are the same either way.

    ``bounds``: ``"model"`` (also the drives' full-model NLP, ``benchmarks.collocation``),
    ``"all"`` (closed forms, band LPs and STPM), ``"lp"`` (without the STPM) or ``"analytic"``; default "all" for the thesis suite and "analytic" for the random one
    (band LPs take seconds to a minute per case, STPM solves from arbitrary starts
    up to minutes each).

    ``n_cases``: the random suite's cases per env and actuation, 1 … :data:`MAX_CASES` (default
    ``scenarios.DEFAULT_CASES``); the thesis suite takes none. ``max_time`` [s]: at least one
    sampling period of every case's env. Repeated envs, actuations and policies run once.

    ``after_each(key, row)`` is called after each case is written (a hook for tests).

    Every argument is checked, and every policy loaded, before anything is written to ``out``:
    a ValueError/TypeError naming the argument leaves the folder as it was.
    """
    jobs = check_jobs(jobs)
    checks.choice("suite", suite, SUITES)
    if suite == "thesis" and n_cases is not None:
        raise ValueError(f"cases: the thesis suite's cases are its scenarios; a number of cases ({n_cases!r}) is "
                         "for the random suite")
    n_cases = DEFAULT_CASES if n_cases is None else checks.integer("cases", n_cases, 1, MAX_CASES)
    seed = checks.integer("seed", seed, 0, 2 ** 63 - 1)
    checks.choice("observation", observation, OBSERVATIONS)
    mode = bounds or ("all" if suite == "thesis" else "analytic")
    if mode not in MODES:
        raise ValueError(f"bounds: expected one of {MODES}, got {mode!r}")
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError(f"address: only the ray backend takes an address, got {address!r} with backend {backend!r}")
    envs = unique(None if not envs else [resolve_env(e) for e in envs])
    todo_cases = cases(suite, envs, unique(actuations), n_cases, seed, max_time)
    policy_specs = unique(policy_specs)
    specs_of = _plan(todo_cases, policy_specs, max_time)
    check_folder(Path(out), plots and suite == "thesis")
    out = checks.output_folder("out", out)
    trace_dir = checks.output_folder("out", out / "traces")
    meta = {"suite": suite, "max_time": max_time, "observation": observation, "seed": seed, "command": command}
    store = Store(out, meta)
    try:
        _execute(store, todo_cases, specs_of, mode, observation, str(trace_dir), jobs, after_each, suite,
                 backend, address)
    finally:
        try:
            store.save()
        finally:
            store.close()
    if plots and suite == "thesis":
        from .plots import plot_all

        written = plot_all(out, jobs)
        print(f"plots: {len(written)} files in {out / 'plots'}", file=sys.stderr)
    return store


def guarded(call: Callable[[], object], out) -> tuple[int, object]:
    """A command line's run: (0, what ``call`` returned); (2, None) after a ValueError (printed),
    (1, None) after Ray tasks that failed on every attempt (printed; the others' results are in
    ``out``) or an OSError that names its file (printed: a file that could not be written, e.g. on a
    full disk; the cases saved before stay in ``out``), (130, None) after Ctrl-C (the finished cases
    stay in ``out``)."""
    from .ray_backend import TasksFailed          # the exception class only: ray is not imported

    try:
        return 0, call()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2, None
    except TasksFailed as exc:
        print(f"error: {exc}\nthe other results are in {out}; run the same command again to retry these",
              file=sys.stderr)
        return 1, None
    except OSError as exc:
        if exc.filename is None:
            raise
        print(f"error: {checks.file_error(exc)}\nthe cases saved before are in {out}; run the same command again "
              "to go on once the file can be written", file=sys.stderr)
        return 1, None
    except KeyboardInterrupt:
        print(f"\ninterrupted: the finished cases are in {out}; run the same command again to go on",
              file=sys.stderr)
        return 130, None


def main(argv: list[str] | None = None) -> int:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--suite")
    known, rest = pre.parse_known_args(argv)
    if known.suite == "leaderboard":          # the zoo against the thesis controllers: its own options
        from .leaderboard import main as leaderboard_main

        return leaderboard_main(rest)
    ap = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", choices=SUITES + ("leaderboard",), default="thesis",
                    help="thesis, random, or leaderboard (python -m benchmarks.leaderboard --help)")
    ap.add_argument("--env", nargs="+", help="env ids (PMSMSpeed, PMSMSpeed-v0 or qtoc/PMSMSpeed-v0); default all")
    ap.add_argument("--policy", nargs="+", help="registered name, module:attr, or an SB3 model (path.zip, algo:path)")
    ap.add_argument("--actuation", nargs="+", choices=ACTUATIONS, help="default both")
    ap.add_argument("--out", default=None, help="output folder (default results/<suite>)")
    ap.add_argument("--cases", type=int, default=None,
                    help=f"random suite: cases per env and actuation (default {DEFAULT_CASES}, at most {MAX_CASES})")
    ap.add_argument("--seed", type=int, default=0, help="seed of the first case")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (local backend)")
    ap.add_argument("--backend", choices=BACKENDS, default="local",
                    help="local: this machine's --jobs processes; ray: every bound and case a Ray task")
    ap.add_argument("--address", default=None,
                    help="Ray cluster (--backend ray): auto, HOST:PORT or ray://HOST:10001; default ray.init()'s: "
                         "this machine's cluster if one runs, else a new local instance")
    ap.add_argument("--max-time", type=float, default=None, help="cap every case at this many seconds")
    ap.add_argument("--observation", choices=OBSERVATIONS, default="full")
    ap.add_argument("--no-plots", action="store_true", help="skip the plots of the thesis suite")
    ap.add_argument("--bounds", choices=MODES, default=None,
                    help="time-optimal bounds: closed forms only (analytic), also the band LPs (lp), or also "
                         "the STPM (all), or also the drives' full-model NLP (model; minutes per case, needs casadi); "
                         "default: all for the thesis suite, analytic for random (cached full-model figures "
                         "are shown in every mode)")
    args = ap.parse_args(argv)
    if args.cases is not None and args.suite != "random":
        ap.error(f"--cases: only the random suite takes a number of cases (the {args.suite} suite's are its "
                 "scenarios)")
    out = f"results/{args.suite}" if args.out is None else args.out
    try:
        kinds = [policies.kind(s) for s in args.policy or ()]
    except ValueError as exc:
        ap.error(str(exc))
    if "sb3" in kinds and not args.env:
        print("note: SB3 models run on every env whose spaces match theirs; name the env with --env",
              file=sys.stderr)
    command = "python -m benchmarks.run " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    from .ray_backend import sigterm_interrupts     # (ray is not imported)

    with sigterm_interrupts():                      # SIGTERM stops the run like Ctrl-C
        rc, store = guarded(lambda: run_suite(
            args.suite, envs=args.env, policy_specs=args.policy, actuations=args.actuation, out=out,
            n_cases=args.cases, seed=args.seed, jobs=args.jobs, max_time=args.max_time,
            observation=args.observation, plots=not args.no_plots, command=command.strip(),
            bounds=args.bounds, backend=args.backend, address=args.address), out)
    if rc:
        return rc
    print(store.markdown())
    print(f"\nwall time: {store.meta['wall_s']:.1f} s in total for {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
