"""Worker processes that die with the process that started them.

A plain ``ProcessPoolExecutor``'s workers outlive a SIGKILLed parent: they keep its pipes
and every descriptor they inherited through ``fork`` (the output folder's lock among them)
open until they are killed by hand. The workers of :func:`worker_pool`

* ask the kernel to SIGKILL them when their parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``),
  and also watch their parent's pid every :data:`WATCH_PERIOD_S` seconds (a second line
  of defence, and the only one off Linux), exiting when it changes;
* close the descriptors they are given (``close_fds``), so that e.g. an ``flock`` held by
  the parent is released by the kernel as soon as the parent is gone;
* ignore SIGINT (a Ctrl-C reaches the whole process group; the parent handles it and ends
  the workers with :func:`stop_workers`) and die on SIGTERM.
"""
from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable

#: prctl option: the signal the kernel sends this process when its parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: How often a worker checks that its parent still lives [s].
WATCH_PERIOD_S = 0.25


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(WATCH_PERIOD_S)
    os._exit(1)


def _tie_to_parent(parent: int, close_fds: tuple[int, ...]) -> None:
    """Pool initializer: die with ``parent``, drop the inherited ``close_fds``, leave SIGINT to the parent."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass                            # the watchdog below still ends the worker
    if os.getppid() != parent:              # the parent died before prctl took effect
        os._exit(1)
    for fd in close_fds:
        try:
            os.close(fd)
        except OSError:
            pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch_parent, args=(parent,), name="parent-watchdog", daemon=True).start()


def worker_pool(jobs: int, close_fds: tuple[int, ...] = ()) -> ProcessPoolExecutor:
    """A ``ProcessPoolExecutor`` of ``jobs`` forked workers tied to this process (module docstring).

    Raises:
        ValueError: ``jobs`` is not a positive integer.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs: expected a positive integer, got {jobs!r}")
    # fork: the workers' parent is this process (forkserver/spawn would make it a server process)
    ctx = multiprocessing.get_context("fork")
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_tie_to_parent,
                               initargs=(os.getpid(), tuple(int(fd) for fd in close_fds)))


def stop_workers(pool: ProcessPoolExecutor, grace_s: float = 5.0) -> None:
    """End the pool now: cancel the queued tasks, SIGTERM the workers (their running tasks
    are abandoned), SIGKILL any still alive after ``grace_s`` seconds, and shut it down."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + grace_s
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)
    pool.shutdown(wait=True, cancel_futures=True)


def run_tasks(jobs: int, fn: Callable[..., Any], tasks: list[tuple]) -> list:
    """``[fn(*t) for t in tasks]``, computed in a :func:`worker_pool` of ``jobs`` workers. Any
    exception (Ctrl-C too) ends the workers now (:func:`stop_workers`) and propagates. (Not
    ``Executor.map``: its cancel of the waiting futures, from this thread, races with the pool's
    own thread on Python 3.11, which then prints an InvalidStateError traceback.)"""
    pool = worker_pool(jobs)
    try:
        futures = [pool.submit(fn, *t) for t in tasks]
        results = [f.result() for f in futures]
    except BaseException:
        stop_workers(pool)
        raise
    pool.shutdown(wait=True)
    return results
