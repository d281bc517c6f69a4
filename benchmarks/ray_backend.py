"""The Ray backend: the benchmark's tasks, and any other per-item function, as Ray tasks.

    python -m benchmarks.run --backend ray [--address auto|HOST:PORT|ray://HOST:PORT] ...
    python -m agents.sweep ... [--address ...]

:func:`map_unordered` submits one Ray task per item, each with ``max_retries`` (a task whose
worker process dies — killed, out of memory, its node lost — runs again on another worker)
and hands each result to a callback in the driver as soon as it arrives. The benchmark runner
(``benchmarks.run``, ``--backend ray``) runs its own task function, :func:`benchmarks.run.run_task`,
this way and writes every result into the same resumable, atomically written
``results.json``/``.csv``/``.md`` as the local runner, in the driver: workers never write the
output folder, so a cluster's nodes need no shared file system for it. A row's plot trace is
written by the worker into a scratch folder of its own node (:func:`scratch`) and shipped back
with the row.

Scratch folders (:func:`scratch`): a worker's folder on its node under ``<tmp>/qtoc-<kind>/``
with an owner file naming the worker process; a worker killed while it holds one (SIGKILL, its
node's out-of-memory killer) leaves both, and the next :func:`scratch` of that kind on the node
removes the folders whose owners are gone (:func:`clear_stale_scratch`; ``agents.sweep``'s
trials and the benchmark's traces).

Connecting (:func:`connect`): no address is ``ray.init()``: the cluster that ``ray start`` made
on this machine if there is one (or ``$RAY_ADDRESS``), else a new local instance with one worker
per CPU, shut down at the end; ``"auto"`` only connects to an existing cluster; ``HOST:PORT``
connects to a head node's GCS port and ``ray://HOST:PORT`` through the Ray client (port 10001).
Each node needs the same qtoc (a checkout of the same commit, ``pip install -e '.[ray]'``);
policy specs that name files (``module:attr`` modules, SB3 run folders) are resolved on the
workers, so those files must be there too.

Kill safety (:func:`session`, when it initialises Ray itself): a reaper process (:func:`reaper`)
watches the driver; if the driver is SIGKILLed (which it cannot catch) the reaper ends the
processes it started, a local Ray instance's GCS, raylet, dashboard and runtime-env agents and
workers (the agents outlive a killed driver by a minute or more otherwise). SIGTERM of the
driver stops it as Ctrl-C does (``KeyboardInterrupt``: the tasks cancelled, Ray shut down),
not through ``ray.init``'s own handler (``sys.exit``).

``ray`` is imported inside these functions only: nothing else in qtoc needs it (the ``ray``
extra, ``pip install -e '.[ray]'``).
"""
from __future__ import annotations

import contextlib
import importlib
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

#: Retries of a task whose worker process died (Ray's ``max_retries``).
MAX_RETRIES = 3
#: How often the driver's heartbeat runs while it waits for results [s].
HEARTBEAT_S = 1.0
#: The driver collects the results that are ready within this long in one batch [s].
BATCH_S = 0.05
#: How often a reaper records the driver's processes [s] (:func:`reap`).
REAP_PERIOD_S = 0.25
#: How long a reaper waits for the processes it SIGKILLed to end [s].
REAP_WAIT_S = 10.0


#: ANSI escape sequences (the colours of a Ray traceback), removed from the errors it reports.
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def _last_line(exc: BaseException) -> str:
    """The last line of an exception's message, without ANSI colour codes (Ray's tracebacks)."""
    text = ANSI.sub("", str(exc)).strip()
    return text.splitlines()[-1] if text else ""


class TasksFailed(RuntimeError):
    """Some tasks failed on every attempt (their worker died ``max_retries + 1`` times, or the
    task raised); ``failures`` holds (item, exception) pairs. The other tasks' results were
    delivered."""

    def __init__(self, failures: list[tuple[Any, BaseException]]) -> None:
        self.failures = failures
        lines = [f"  {_label(item)}: {type(exc).__name__}: {_last_line(exc)}" for item, exc in failures[:10]]
        more = f"\n  … and {len(failures) - 10} more" if len(failures) > 10 else ""
        super().__init__(f"{len(failures)} Ray task(s) failed after their retries:\n" + "\n".join(lines) + more)


def _label(item: Any) -> str:
    text = repr(item)
    return text if len(text) <= 120 else text[:117] + "..."


def _ray():
    try:
        import ray
    except ImportError:
        raise ImportError("the Ray backend needs the ray package: pip install -e '.[ray]'") from None
    return ray


def connect(address: str | None = None, **init_kwargs: Any) -> bool:
    """Initialise Ray unless it already is; True when this call did (the caller then shuts it down).

    ``address``: None (``ray.init()``: the machine's running cluster, else a new local instance),
    ``"local"`` (always a new local instance), ``"auto"``, ``HOST:PORT`` or ``ray://HOST:PORT``.
    ``init_kwargs`` go to ``ray.init`` (e.g. ``num_cpus``, ``object_store_memory`` for a new
    local instance).

    Raises:
        TypeError: ``address`` is not None or a str.
        ImportError: ray is not installed.
    """
    if address is not None and not isinstance(address, str):
        raise TypeError(f"address: expected None or a str such as 'auto' or 'ray://HOST:10001', got {address!r}")
    ray = _ray()
    if ray.is_initialized():
        return False
    ray.init(address=address, **init_kwargs)
    return True


def _start_time(pid: int) -> str | None:
    """When ``pid`` started (clock ticks since boot, ``/proc/<pid>/stat`` field 22: a pid taken
    again by a later process has another), or None when it is gone or a zombie; off Linux (no
    ``/proc``) ``"?"`` while a process of that pid lives."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        if Path("/proc/self/stat").exists():
            return None
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except OSError:
            pass
        return "?"
    return None if fields[0] in ("Z", "X") else fields[19]


def scratch_root(kind: str) -> Path:
    """This node's folder of the scratch folders of ``kind`` (``<tmp>/qtoc-<kind>``)."""
    return Path(tempfile.gettempdir()) / f"qtoc-{kind}"


def _owner(path: Path) -> tuple[int, str] | None:
    """The (pid, start time) an owner file names, or None for a file that cannot be read as one."""
    try:
        pid, started = path.read_text().split()
        return int(pid), started
    except (OSError, ValueError):
        return None


def clear_stale_scratch(root: Path) -> list[Path]:
    """Remove the scratch folders in ``root`` whose owner is gone (the process, of that start
    time, that the ``<name>.owner`` file beside the folder names: a killed worker's), the folders
    without an owner file, and owner files without a live owner; returns the folders removed."""
    try:
        entries = list(root.iterdir())
    except OSError:
        return []
    removed = []
    for path in entries:
        marker = path if path.suffix == ".owner" else path.with_name(path.name + ".owner")
        owner = _owner(marker)
        if owner is not None and _start_time(owner[0]) == owner[1]:
            continue
        if path.suffix != ".owner":
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        if owner is not None or path.suffix == ".owner":
            with contextlib.suppress(OSError):
                marker.unlink()
    return removed


@contextlib.contextmanager
def scratch(folder: Path) -> Iterator[Path]:
    """The scratch folder ``folder`` (a name under a :func:`scratch_root`) owned by this process for
    the ``with`` block: its owner file ``<folder>.owner`` (this process's pid and start time) is
    written first, so the folder is never unowned; then the stale folders of its root are removed
    (:func:`clear_stale_scratch`) and ``folder`` is made empty (what a dead earlier attempt of the
    same name left is gone). Both are removed at the block's end."""
    owner = folder.with_name(folder.name + ".owner")
    owner.parent.mkdir(parents=True, exist_ok=True)
    owner.write_text(f"{os.getpid()} {_start_time(os.getpid())}\n")
    try:
        clear_stale_scratch(folder.parent)
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        with contextlib.suppress(OSError):
            owner.unlink()


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (Linux ``/proc/<pid>/task/<tid>/children``; [] elsewhere)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                kids = [int(c) for c in Path(f"/proc/{p}/task/{task}/children").read_text().split()]
                out += kids
                todo += kids
        except OSError:          # it ended meanwhile
            continue
    return out


def _resolve(cleanup: str | None) -> Callable[[], Any] | None:
    """The function a ``"module:function"`` spec names (None for None)."""
    if cleanup is None:
        return None
    module, _, name = cleanup.partition(":")
    if not module or not name:
        raise ValueError(f"cleanup: expected 'module:function', got {cleanup!r}")
    return getattr(importlib.import_module(module), name)


def reap(driver: int, period_s: float = REAP_PERIOD_S, cleanup: str | None = None) -> list[int]:
    """The reaper process of a driver (:func:`reaper`): records the driver's descendant processes
    (a local Ray instance's GCS, raylet, agents and workers) every ``period_s`` seconds until its
    standard input ends. ``q`` first: the driver ended normally (Ray shut down what it started).
    End of input alone: the driver was killed (SIGKILL cannot be caught); every recorded process
    that still lives as the same process (same start time) is then SIGKILLed, and the reaper
    waits up to :data:`REAP_WAIT_S` for them to end. Either way it then calls ``cleanup``, a
    ``"module:function"`` of no arguments (imported when the reaper starts). Ignores SIGINT and
    SIGTERM (a Ctrl-C of the terminal is the driver's to handle). Returns the pids it killed."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    finish = _resolve(cleanup)
    me, fd, seen = os.getpid(), sys.stdin.fileno(), {}
    while True:
        for p in _descendants(driver):
            if p != me and p not in seen:
                seen[p] = _start_time(p)
        if select.select([fd], [], [], period_s)[0]:
            word = os.read(fd, 1)
            break
    killed = []
    if word != b"q":
        for p, started in seen.items():
            if started is not None and _start_time(p) == started:
                with contextlib.suppress(OSError):
                    os.kill(p, signal.SIGKILL)
                    killed.append(p)
        deadline = time.monotonic() + REAP_WAIT_S
        while any(_start_time(p) == seen[p] for p in killed) and time.monotonic() < deadline:
            time.sleep(0.05)
        if killed:
            print(f"benchmarks.ray_backend: driver {driver} is gone; ended its {len(killed)} processes",
                  file=sys.stderr)
    if finish is not None:
        finish()
    return killed


@contextlib.contextmanager
def reaper(cleanup: str | None = None) -> Iterator[None]:
    """A reaper process (:func:`reap`, started with this Python) for the ``with`` block: if this
    process is killed meanwhile, the processes it started (a local Ray instance) are ended. At the
    block's end (also on an exception) the reaper is told so and kills nothing. Either way it
    calls ``cleanup`` (``"module:function"``, e.g. ``"agents.sweep:clear_stale_scratch"``) last;
    the block's end waits for it (up to 30 s). Not on a system without ``/proc`` (nothing to do
    there).

    Raises:
        ValueError: ``cleanup`` is not None or ``"module:function"``.
    """
    if cleanup is not None:
        _resolve(cleanup)             # a bad spec here, not in the reaper process
    if not Path("/proc/self/task").is_dir():
        yield
        return
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    code = ("import sys; from benchmarks.ray_backend import reap; "
            "reap(int(sys.argv[1]), cleanup=sys.argv[2] or None)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(os.getpid()), cleanup or ""],
                            stdin=subprocess.PIPE, env=env)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            proc.stdin.write(b"q")
            proc.stdin.close()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _interrupt(signum: int, frame: Any) -> None:
    """SIGTERM handler: stop as a Ctrl-C does (Ray's tasks cancelled, Ray shut down)."""
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the ``with`` block, as a Ctrl-C; the previous handler
    is back at its end. In the main thread only, where Python runs signal handlers (elsewhere
    the block runs unchanged). ``ray.init`` sets a handler of its own (``sys.exit``), so enter
    the block after it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def session(address: str | None = None, *, cleanup: str | None = None, **init_kwargs: Any) -> Iterator[Any]:
    """Ray, initialised for the ``with`` block by :func:`connect` (same arguments) unless it already
    was, and then shut down at its end; yields the ``ray`` module.

    When this call initialises Ray, the block also runs inside a :func:`reaper` (started before
    ``ray.init``: a SIGKILL of this process ends the processes of the Ray instance it started,
    and ``cleanup``, ``"module:function"``, runs after either end) and, from ``ray.init`` on,
    inside :func:`sigterm_interrupts` (SIGTERM is a KeyboardInterrupt, not ``ray.init``'s
    ``sys.exit``; the handler from before ``ray.init`` is back at the end). Where Ray already
    was initialised, nothing of this (the caller owns that instance).

    Raises:
        ValueError: ``cleanup`` is not None or ``"module:function"``.
    """
    ray = _ray()
    if ray.is_initialized():
        yield ray
        return
    with contextlib.ExitStack() as stack:
        stack.enter_context(reaper(cleanup))
        if threading.current_thread() is threading.main_thread():
            stack.callback(signal.signal, signal.SIGTERM, signal.getsignal(signal.SIGTERM))
        started = connect(address, **init_kwargs)
        with sigterm_interrupts() if started else contextlib.nullcontext():
            try:
                yield ray
            finally:
                if started:
                    ray.shutdown()


def map_unordered(fn: Callable[[Any], Any], items: Iterable[Any], on_result: Callable[[Any, Any], None], *,
                  address: str | None = None, max_retries: int = MAX_RETRIES, num_cpus: float = 1,
                  heartbeat: Callable[[], None] | None = None, period_s: float = HEARTBEAT_S) -> None:
    """Run ``fn(item)`` for every item as a Ray task and call ``on_result(item, value)`` in this
    process as each one finishes (in order of completion).

    ``fn`` must be importable by the workers (a module-level function). Each task reserves
    ``num_cpus`` CPUs and is retried up to ``max_retries`` times when its worker process dies;
    an exception that ``fn`` raises is not retried. ``heartbeat()`` runs about every
    ``period_s`` seconds while the driver waits. Ray is initialised by :func:`session` if it
    is not yet (with its reaper and SIGTERM handling), and then shut down at the end. On KeyboardInterrupt (or any exception in the
    driver) the tasks still queued or running are cancelled and the exception propagates.

    Raises:
        ValueError: ``max_retries`` is not an integer ≥ 0, ``num_cpus`` not a number > 0.
        TasksFailed: after every other result was delivered, if any task failed on every attempt.
    """
    if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
        raise ValueError(f"max_retries: expected an integer ≥ 0, got {max_retries!r}")
    if isinstance(num_cpus, bool) or not isinstance(num_cpus, (int, float)) or not num_cpus > 0:
        raise ValueError(f"num_cpus: expected a number > 0, got {num_cpus!r}")
    items = list(items)
    if not items:
        return
    with session(address) as ray:
        _stream(ray, fn, items, on_result, max_retries, num_cpus, heartbeat, period_s)


def _stream(ray, fn, items, on_result, max_retries, num_cpus, heartbeat, period_s) -> None:
    pending: dict = {}
    failures: list[tuple[Any, BaseException]] = []
    try:
        task = ray.remote(num_cpus=num_cpus, max_retries=max_retries, retry_exceptions=False)(fn)
        pending = {task.remote(item): item for item in items}
        waiting = list(pending)
        beat = time.monotonic()
        while waiting:
            # whatever is ready within BATCH_S: one wait and one get per batch, not per task
            ready, waiting = ray.wait(waiting, num_returns=len(waiting), timeout=BATCH_S)
            try:
                values = ray.get(ready)
            except ray.exceptions.RayError:      # one of them failed: take them one by one
                values = None
            for k, ref in enumerate(ready):
                item = pending.pop(ref)
                if values is not None:
                    on_result(item, values[k])
                    continue
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayError as exc:   # worker died on every attempt, or fn raised
                    failures.append((item, exc))
                    continue
                on_result(item, value)
            if heartbeat is not None and time.monotonic() - beat >= period_s:
                heartbeat()
                beat = time.monotonic()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    if failures:
        raise TasksFailed(failures)


def _run_task_shipping_traces(task: tuple) -> tuple[tuple, dict[str, bytes]]:
    """On a worker: ``benchmarks.run.run_task(task)`` with a row's trace written to a scratch folder
    of this node (:func:`scratch`, kind ``traces``, one per worker process); (its result, {trace
    file name: bytes})."""
    from .run import run_task

    if task[0] != "row" or task[-1] is None:
        return run_task(task), {}
    with scratch(scratch_root("traces") / f"{os.getpid()}") as tmp:
        result = run_task(task[:-1] + (str(tmp),))
        return result, {p.name: p.read_bytes() for p in tmp.iterdir() if p.is_file()}


def run_benchmark_tasks(tasks: list[tuple], done: Callable[[tuple], None], heartbeat: Callable[[], None], *,
                        address: str | None = None, max_retries: int = MAX_RETRIES) -> None:
    """The runner's ``tasks`` (``benchmarks.run``: bounds and rows) as Ray tasks; ``done(result)``
    gets each result in this process (the runner writes it to its files), after the row's
    trace, if any, is written into the task's trace folder (atomically, ``tables.atomic_write``)."""
    from .tables import atomic_write

    def landed(task: tuple, value: tuple) -> None:
        result, traces = value
        for name, data in traces.items():
            atomic_write(Path(task[-1]) / name, data)
        done(result)

    with session(address) as ray:
        print(f"ray: {len(tasks)} tasks on a cluster of {ray.cluster_resources().get('CPU', 0):g} CPUs",
              file=sys.stderr)
        map_unordered(_run_task_shipping_traces, tasks, landed, max_retries=max_retries, heartbeat=heartbeat)
