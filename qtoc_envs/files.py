"""Files written atomically (:func:`write_atomic`), the temporary files of a write that a kill
cut short, and a command line's exit status when a file cannot be written or Ctrl-C stops it
(:func:`exit_status`).

A file is written to a temporary file in its folder, flushed to disk, and renamed over its name
(``os.replace``): the name holds the old file or the new one, never a part of one. A process
killed while it writes (SIGKILL, a power cut) leaves the temporary file behind. The caller picks
its name, one of two, which the readers of its folders recognise:

* :func:`beside`, ``<name>.tmp``: for a folder one process writes at a time under a lock
  (``benchmarks.run``'s results folder); the next process that takes the lock removes what a
  killed one left.
* :func:`pid_tmp`, ``.<name>.<pid>@<host>.tmp``: hidden, and named for the writing process and its
  machine, so that processes writing one file at once (on one machine, or on the nodes of a Ray
  cluster sharing a folder) each have their own, and whether its writer still runs can be told
  without a lock on the machine that wrote it (:func:`left_by_dead`): ``agents.train``'s run folders
  (``agents.run_folder``, where the next run removes a killed one's), the exported policies
  (``agents.export``) and the bounds cache (``benchmarks.bound_cache``).

Only the standard library and :mod:`qtoc_envs.checks`: ``benchmarks`` and ``agents`` both import it.
"""
from __future__ import annotations

import contextlib
import itertools
import os
import re
import shutil
import socket
import sys
from pathlib import Path
from typing import Any, BinaryIO, Callable

from .checks import file_error, naming

#: The suffix of every temporary file :func:`write_atomic` writes.
TMP_SUFFIX = ".tmp"
#: ``.<file>.<pid>@<host>.tmp`` (``@<host>`` absent in the names of earlier versions: this machine's)
_PID_TMP = re.compile(r"\.(.+)\.([0-9]+)(?:@([^@/]+))?" + re.escape(TMP_SUFFIX))


def host() -> str:
    """This machine's name as :func:`pid_tmp` writes it (letters, digits, ``.``, ``-``; others ``_``)."""
    return re.sub(r"[^A-Za-z0-9.-]", "_", socket.gethostname()) or "localhost"


def beside(path: Path) -> Path:
    """The temporary file ``<name>.tmp`` beside ``path``."""
    return path.with_name(path.name + TMP_SUFFIX)


def pid_tmp(path: Path) -> Path:
    """The temporary file ``.<name>.<pid>@<host>.tmp`` beside ``path``, ``pid`` this process's and
    ``host`` this machine's (:func:`host`)."""
    return path.with_name(f".{path.name}.{os.getpid()}@{host()}{TMP_SUFFIX}")


def write_atomic(path: str | Path, data: str | bytes | Callable[[BinaryIO], Any], *, tmp: Callable[[Path], Path],
                 backup: str | Path | None = None) -> None:
    """Write ``data`` to ``path`` through the temporary file ``tmp(path)`` (:func:`beside` or
    :func:`pid_tmp`), flushed to disk, then ``os.replace``: ``path`` holds the old file or the new
    one, never a part of one. ``data``: text (written as UTF-8), bytes, or a function that writes
    the bytes to the open binary file it is given (``model.save``: no copy in memory).

    An exception (a full disk, Ctrl-C, one of ``data``'s function) removes the temporary files and
    propagates; an OSError as one naming the file it was writing, ``path`` or ``backup``
    (``qtoc_envs.checks.naming``).

    ``backup``: first keep the file ``path`` holds now (if any) as ``backup`` (a hard link, or a
    copy where links are not possible, through ``tmp(backup)``), so that one good previous
    version survives.
    """
    path = Path(path)
    backup = None if backup is None else Path(backup)
    temp = tmp(path)
    keep = None if backup is None else tmp(backup)
    try:
        with naming(path), open(temp, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data.encode("utf-8") if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        # (backup the same file already, after a failed write: rename would not move the link)
        if keep is not None and path.exists() and not (backup.exists() and os.path.samefile(path, backup)):
            with naming(backup):
                keep.unlink(missing_ok=True)
                try:
                    os.link(path, keep)
                except OSError:
                    shutil.copyfile(path, keep)
                os.replace(keep, backup)
        with naming(path):
            os.replace(temp, path)
    except BaseException:
        for name in (temp, keep):
            if name is not None:
                with contextlib.suppress(OSError):
                    name.unlink(missing_ok=True)
        raise


def exit_status(work: Callable[[], int | None], after: str = "") -> int:
    """A command line's exit status from its ``work``: what it returns (None: 0); 1 after an
    OSError that names its file (one that could not be written, a full disk: printed as ``error:
    '<file>': <reason>``, ``qtoc_envs.checks.file_error``), 130 after Ctrl-C (``interrupted``);
    ``after``: what both messages add (what is left written, what to do). An OSError that names
    no file propagates."""
    try:
        rc = work()
    except OSError as exc:
        if exc.filename is None:
            raise
        print(f"error: {file_error(exc)}" + (f"; {after}" if after else ""), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\ninterrupted" + (f": {after}" if after else ""), file=sys.stderr)
        return 130
    return 0 if rc is None else rc


def set_aside(path: str | Path, suffix: str) -> Path:
    """Rename the file ``path`` to ``<name><suffix>``, or where that exists already to the first free
    ``<name><suffix>.2``, ``.3``, …: an earlier file set aside is never overwritten (a hard link to
    the new name, then ``path`` unlinked; a rename checked for the name where the file system has
    no links). Returns the new path.

    Raises:
        OSError: naming ``path`` (``qtoc_envs.checks.naming``), e.g. a folder without write
            permission.
    """
    path = Path(path)
    with naming(path):
        for k in itertools.count(1):
            target = path.with_name(path.name + suffix + ("" if k == 1 else f".{k}"))
            try:
                os.link(path, target, follow_symlinks=False)
            except FileExistsError:
                continue
            except OSError:
                if target.exists() or target.is_symlink():
                    continue
                os.replace(path, target)
                return target
            path.unlink()
            return target


def writer(name: str) -> int | None:
    """The pid in the :func:`pid_tmp` name ``name`` of a file written on this machine; None for
    another name, or one another machine wrote (whether its writer runs cannot be told here)."""
    m = _PID_TMP.fullmatch(name)
    if m is None or (m.group(3) is not None and m.group(3) != host()):
        return None
    pid = int(m.group(2))
    return pid if 1 <= pid < 2 ** 31 else None


def alive(pid: int) -> bool:
    """Whether the process ``pid`` exists (on this machine; another user's too)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def left_by_dead(name: str) -> bool:
    """Whether ``name`` is a :func:`pid_tmp` file whose writer no longer runs (a kill cut its
    write short): nothing reads it, and it can be removed."""
    pid = writer(name)
    return pid is not None and not alive(pid)


def remove_left_by_dead(folder: str | Path) -> list[Path]:
    """Remove the :func:`pid_tmp` files in ``folder`` (not below it) whose writers no longer run
    (:func:`left_by_dead`, :func:`remove_tmps`); returns those removed."""
    folder = Path(folder)
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return []
    return remove_tmps([folder / n for n in names if left_by_dead(n)])


def remove_tmps(tmps: list[Path]) -> list[Path]:
    """Remove the temporary files ``tmps`` that are files or links (a folder in the place of one is
    left: the write to it names it); returns those removed. For what no process writes: a folder's
    :func:`beside` files while its lock is held, :func:`left_by_dead` files. One that cannot be
    removed is left, harmless: the next write of its file replaces it, or takes another name."""
    removed = []
    for tmp in tmps:
        tmp = Path(tmp)
        if tmp.is_symlink() or tmp.is_file():
            with contextlib.suppress(OSError):
                tmp.unlink()
                removed.append(tmp)
    return removed
