"""Validation of the envs' arguments and reset options: the accepted types and ranges.

The rule everywhere: a value of the wrong type is a ``TypeError``, a value of the right type
outside its range a ``ValueError``; both messages start with the argument's name and say what
was expected. Numbers are ``int``/``float`` (and NumPy's integer and floating scalars); bools,
strings, complex numbers, ``None`` and arrays are not numbers here, even where Python or NumPy
would convert them (``float(True)``, ``float("565")``). Actions are checked by
:meth:`qtoc_envs.core.DriveCore.check_actions` (a ``ValueError`` for anything outside the
action space).
"""
from __future__ import annotations

import contextlib
import math
import numbers
import os
import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

#: dc-link voltage v_dc [V]: two-level inverters run from low-voltage battery links (12–48 V) to
#: about 1.5 kV; 1 V … 10 kV covers all of them with a decade of margin. Outside it the inverter
#: arithmetic of the kernel under- or overflows (v_dc = 1e-200 divides by zero in the SVM,
#: v_dc = 1e200 gives inf − inf = NaN duty cycles).
V_DC_RANGE = (1.0, 1.0e4)
#: The magnitude of a plant or model parameter in SI units (a resistance, inductance, flux,
#: inertia, stiffness, time constant, limit): 1e-12 … 1e12 holds every machine from a micro
#: motor to a rolling-mill drive with orders of magnitude to spare. Outside it the drives'
#: derived quantities over- or underflow float64 (ψ_m = 1e160 squares to inf in the top-speed
#: figure, an OverflowError; L_m = 1e-160 divides to one).
PARAM_MAGNITUDE_RANGE = (1.0e-12, 1.0e12)
#: Sampling period h [s]: 1 µs (a 1 MHz control rate, beyond any two-level inverter's switching
#: frequency) … 1 ms (a slow speed loop; the PMSMTorque episode of 3 ms is then three periods).
SAMPLING_TIME_RANGE = (1.0e-6, 1.0e-3)
#: Most RK4 sub-steps per period (per PWM segment when switched). One RK4 step already matches
#: solve_ivp to < 1e-8 at the default periods; 1000 sub-steps shrink its truncation error by
#: 1000⁴ = 1e12, below round-off, so more only cost time (one period then takes ≈ 0.2 ms).
MAX_SUBSTEPS = 1000
#: Most plant samples per agent step (``decision_interval``): 1e5 samples are 3 s at the
#: default period, longer than every task's episode; the bound keeps one step finite.
MAX_DECISION_INTERVAL = 100_000
#: Most steps of an episode (``max_episode_steps``): the largest count the kernel's float64
#: arithmetic (the trip penalty, steps left) holds exactly.
MAX_EPISODE_STEPS = 2 ** 53


def show(value: object, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters (a 2**1100 or a big array in a message)."""
    text = repr(value)
    if len(text) <= limit:
        return text
    if isinstance(value, numbers.Integral):
        return f"{text[:12]}… (an integer of {len(text)} digits)"
    return text[:limit] + " …"


def is_number(value: object) -> bool:
    """An int or float (Python or NumPy scalar), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def real(name: str, value: object, lo: float | None = None, hi: float | None = None, *,
         positive: bool = False) -> float:
    """``value`` as a finite float in [lo, hi] (``positive``: > 0), else TypeError/ValueError."""
    if not is_number(value):
        raise TypeError(f"{name}: expected a real number (int or float), got {type(value).__name__} {show(value)}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected a finite number, got {show(value)}")
    if positive and not v > 0:
        raise ValueError(f"{name}: expected a positive number, got {show(value)}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        span = (f"in [{lo:g}, {hi:g}]" if lo is not None and hi is not None
                else f"≥ {lo:g}" if lo is not None else f"≤ {hi:g}")
        raise ValueError(f"{name}: expected a number {span}, got {show(value)}")
    return v


def integer(name: str, value: object, lo: int, hi: int) -> int:
    """``value`` as an int in [lo, hi] (Python or NumPy integer, not a bool)."""
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected an integer in [{lo}, {hi}], got {type(value).__name__} {show(value)}")
    v = int(value)
    if not lo <= v <= hi:
        raise ValueError(f"{name}: expected an integer in [{lo}, {hi}], got {show(value)}")
    return v


def flag(name: str, value: object, *, optional: bool = False) -> bool | None:
    """A switch: a bool (Python or NumPy), or with ``optional`` also None; not a truthy value
    (``"False"`` from a YAML or command line, 0, 1, NaN) that Python would take as one."""
    if optional and value is None:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected {'None or ' if optional else ''}a bool (True or False), got "
                        f"{type(value).__name__} {show(value)}")
    return bool(value)


def choice(name: str, value: object, allowed: tuple[str, ...]) -> str:
    """One of the strings ``allowed``."""
    if not isinstance(value, str):
        raise TypeError(f"{name}: expected one of {allowed}, got {type(value).__name__} {show(value)}")
    if value not in allowed:
        raise ValueError(f"{name}: expected one of {allowed}, got {value!r}")
    return value


def load_step(name: str, value: object) -> tuple[float, float] | None:
    """A scheduled load step: None or (time [s], load after it), two finite numbers."""
    if value is None:
        return None
    if not (isinstance(value, (tuple, list)) and len(value) == 2
            and all(is_number(v) and math.isfinite(v) for v in value)):
        raise ValueError(f"{name}: expected (time [s], load) of finite numbers or None, got {show(value)}")
    return float(value[0]), float(value[1])


def seed(name: str, value: object) -> int | None:
    """A reset seed: None or a non-negative integer."""
    if value is None:
        return None
    if not isinstance(value, numbers.Integral) or isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name}: expected None or a non-negative integer, got {type(value).__name__} {show(value)}")
    if value < 0:
        raise ValueError(f"{name}: expected None or a non-negative integer, got {show(value)}")
    return int(value)


def folder_path(name: str, path: str | Path) -> Path:
    """``path`` as a Path, or a ValueError naming ``name`` where it is an empty or blank text
    (``Path("")`` is the working directory: an ``--out ''`` would write there)."""
    if isinstance(path, str) and not path.strip():
        raise ValueError(f"{name}: expected a folder path, got {path!r}")
    return Path(path)


def folder_place(name: str, path: str | Path) -> Path:
    """``path`` (:func:`folder_path`) as a Path where a folder is or can be made, or a ValueError
    naming ``name`` where something else is in the way (a file, a symbolic link to nothing, there
    or at the nearest existing folder above it); the folder is not made (``agents.train`` checks
    every seed's folder so before the first trains)."""
    out = folder_path(name, path)
    if out.is_symlink() and not out.exists():
        raise ValueError(f"{name}: cannot make the output folder {str(out)!r}: it is a symbolic link to "
                         f"{os.readlink(out)!r}, which does not exist")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{name}: cannot make the output folder {str(out)!r}: it is "
                         f"{'a file' if out.is_file() else 'not a folder'}")
    above = next((a for a in out.absolute().parents if a.exists() or a.is_symlink()), None)
    if not out.exists() and above is not None and not above.is_dir():
        raise ValueError(f"{name}: cannot make the output folder {str(out)!r}: {str(above)!r} above it is "
                         f"{'a file' if above.is_file() else 'not a folder'}")
    return out


def output_folder(name: str, path: str | Path) -> Path:
    """``path`` (:func:`folder_place`) as a folder that exists (made with its parents) and that this
    process can write in (a file is made there and removed), or a ValueError naming ``name`` and
    saying what is in the way (a file, a symbolic link to nothing, no permission, a read-only file
    system): the output folders of the benchmark runner, the leaderboard and ``agents.train``."""
    out = folder_place(name, path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"{name}: cannot make the output folder {str(out)!r}: {exc.strerror or exc}") from None
    try:
        tempfile.TemporaryFile(dir=out).close()
    except OSError as exc:
        raise ValueError(f"{name}: cannot write in the output folder {str(out)!r}: {exc.strerror or exc}") from None
    return out


@contextlib.contextmanager
def naming(path: str | Path) -> Iterator[None]:
    """An OSError raised in the block (a full disk, no permission) re-raised as one that names
    ``path``, the file the block writes (an error of ``write`` or ``fsync`` names none), with its
    errno and reason: what :func:`file_error` words."""
    try:
        yield
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def file_error(exc: OSError) -> str:
    """What an OSError that names its file says: ``'<file>': <the system's reason>``, e.g.
    ``'…/results.json': No space left on device``."""
    return f"{str(exc.filename)!r}: {exc.strerror or exc}"
