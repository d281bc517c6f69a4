"""On-disk cache of the per-case bounds: one JSON file per case and ``bounds.VERSION``.

A case's bounds depend only on its inputs (env id, actuation, parameters, start, references,
load and load step, bands, sampling period, number of samples, solver mode), so they are
stored under a hash of those inputs: a random suite never solves the same case twice, in any
results folder. The folder is ``benchmarks/bound_cache/`` beside this module (the thesis
cases' files ship with the repository, so ``make demo`` solves nothing), or
``$QTOC_BOUNDS_CACHE``; ``QTOC_BOUNDS_CACHE=off`` disables the cache. An entry that is not a
valid bound of its case (unreadable, cut short, another case's inputs, a field out of range:
:func:`check_entry`) is solved again, with a warning naming its file; so is one that cannot be
written (a read-only or full cache folder: :func:`put`).
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

from qtoc_envs import files
from qtoc_envs.tasks import TASKS

from . import bounds

DEFAULT_DIR = Path(__file__).with_name("bound_cache")


def folder() -> Path | None:
    """The cache folder, or None when ``QTOC_BOUNDS_CACHE=off``."""
    env = os.environ.get("QTOC_BOUNDS_CACHE")
    if env is not None and env.strip().lower() in ("off", "0", "none", ""):
        return None
    return Path(env) if env else DEFAULT_DIR


def key(inputs: dict, version: int) -> str:
    """The file stem of a case: the bounds version and a hash of its inputs (JSON, sorted keys)."""
    text = json.dumps(inputs, sort_keys=True, default=repr)
    return f"v{version}-{hashlib.sha256(text.encode()).hexdigest()[:20]}"


def get(stem: str, inputs: dict) -> dict | None:
    """The cached bound dict of ``stem`` (the case's ``inputs``), or None: no cache, no file, or an
    entry :func:`check_entry` refuses, which is then solved again (a warning names the file)."""
    d = folder()
    path = None if d is None else d / f"{stem}.json"
    if path is None or not path.exists():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:     # cut short; not UTF-8 (a ValueError)
        problem = f"{path}: unreadable ({exc})"
    else:
        try:
            return check_entry(str(path), data, inputs)
        except (ValueError, TypeError) as exc:
            problem = str(exc)
    print(f"warning: {problem}; this bound cache entry is solved again", file=sys.stderr, flush=True)
    return None


#: The fields every entry of a case's bound has (``benchmarks.episode``), and every full-model one.
BASE_FIELDS = ("t_min", "t_min_band", "bound", "t_offset", "mode", "version")
MODEL_FIELDS = ("t_min_model", "model_kind")
#: The times that are positive when the case starts outside its band (no load step): each is a
#: time to reach the band, or the target, from outside it.
REACH_FIELDS = ("t_min", "t_min_band", "t_min_rest", "t_min_band_stpm", "t_min_band_analytic", "t_min_model",
                "t_min_model_upper", "t_min_model_nlp")


def check_entry(name: str, data: object, inputs: dict) -> dict:
    """The bound of a cache file's content ``data`` (``{"inputs", "bound"}``), or a ValueError /
    TypeError naming ``name`` and the field: ``inputs`` other than the case's, a bound that
    ``benchmarks.bounds.check_bound`` refuses or that lacks :data:`BASE_FIELDS` (a full-model entry,
    ``inputs["mode"] == "model"``: :data:`MODEL_FIELDS`), a ``mode`` or ``version`` other than its
    file's, or a :data:`REACH_FIELDS` time of 0 for a case that starts outside its band."""
    if not isinstance(data, dict) or set(data) != {"inputs", "bound"}:
        raise ValueError(f"{name}: expected an object with the fields inputs and bound")
    if data["inputs"] != json.loads(json.dumps(inputs, sort_keys=True, default=repr)):
        raise ValueError(f"{name}: inputs: not this case's")
    model = inputs.get("mode") == "model"
    b = bounds.check_bound(f"{name}: bound", data["bound"], MODEL_FIELDS if model else BASE_FIELDS)
    if not model and (b["mode"], b["version"]) != (inputs.get("mode"), bounds.VERSION):
        raise ValueError(f"{name}: bound: mode {b['mode']!r}, version {b['version']!r}, expected "
                         f"{inputs.get('mode')!r}, {bounds.VERSION}")
    if _starts_outside(inputs):
        zero = [f for f in REACH_FIELDS if b.get(f) == 0.0]
        if zero:
            raise ValueError(f"{name}: bound.{zero[0]}: expected a positive time (the case starts outside its "
                             "band), got 0")
    return b


def _starts_outside(inputs: dict) -> bool:
    """Whether the case of ``inputs`` starts outside the band of every reference, with no load step."""
    task = TASKS.get(inputs.get("env"))
    if task is None or inputs.get("load_step") is not None:
        return False
    start, ref, band = inputs["start"], inputs["reference"], inputs["bands"]
    return all(abs(start[c.signal] - ref[n]) > band[n] for n, c in task.controlled.items())


def put(stem: str, inputs: dict, bound: dict) -> None:
    """Store ``bound`` (with its inputs, for reading) atomically; no-op when the cache is off. A
    cache that cannot be written (read-only, full) is a warning naming the file (once per folder
    and process), and the bound is solved again next time: the caller keeps the bound it solved."""
    d = folder()
    if d is None:
        return
    path = d / f"{stem}.json"
    text = json.dumps({"inputs": inputs, "bound": bound}, indent=1, sort_keys=True, default=repr, allow_nan=False)
    try:
        d.mkdir(parents=True, exist_ok=True)
        files.write_atomic(path, text, tmp=files.pid_tmp)     # (workers writing one entry: one temporary each)
    except OSError as exc:
        if d not in _UNWRITABLE:
            _UNWRITABLE.add(d)
            print(f"warning: {path}: cannot write this bound cache entry ({exc.strerror or exc}); the bounds "
                  f"this run cannot store in {d} are solved again next time", file=sys.stderr, flush=True)


#: The cache folders :func:`put` could not write in (warned about once).
_UNWRITABLE: set[Path] = set()
