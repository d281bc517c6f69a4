"""On-disk cache of the per-case bounds: one JSON file per case and ``bounds.VERSION``.

A case's bounds depend only on its inputs (env id, actuation, parameters, start, references,
load and load step, bands, sampling period, number of samples, solver mode), so they are
stored under a hash of those inputs: a random suite never solves the same case twice, in any
results folder. The folder is ``benchmarks/bound_cache/`` beside this module (the thesis
cases' files ship with the repository, so ``make demo`` solves nothing), or
``$QTOC_BOUNDS_CACHE``; ``QTOC_BOUNDS_CACHE=off`` disables the cache.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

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


def get(stem: str) -> dict | None:
    """The cached bound dict of ``stem``, or None (no cache, no file, or an unreadable one)."""
    d = folder()
    path = None if d is None else d / f"{stem}.json"
    if path is None or not path.exists():
        return None
    try:
        return json.loads(path.read_text())["bound"]
    except (OSError, ValueError, KeyError):
        return None


def put(stem: str, inputs: dict, bound: dict) -> None:
    """Store ``bound`` (with its inputs, for reading) atomically; no-op when the cache is off."""
    d = folder()
    if d is None:
        return
    d.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{stem}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump({"inputs": inputs, "bound": bound}, f, indent=1, sort_keys=True, default=repr,
                  allow_nan=False)
    os.replace(tmp, d / f"{stem}.json")
