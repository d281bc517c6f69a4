"""Plots of the thesis scenario (matplotlib PNG), from the traces the runner saved.

Per env × actuation:

* ``<Env>_<actuation>.png``: every policy's controlled quantities over time, with the
  reference, the target band and the operating limits (the thesis's time views).
* ``<Env>_<actuation>_<policy>.png``: one policy in the env's own view
  (``qtoc_envs.render.render_history``): time signals with references and limits, and the
  phase plane with the switching curve (5.8), the Γ_12 curve (9.15) or the MTPA curve.

    python -m benchmarks.plots results/thesis [--jobs J]     # (re)draw from saved traces

A trace file that cannot be read (cut short, empty, of an unknown env: :func:`load_trace`) is
left out with a warning naming it: the plots are drawn from the others. Each PNG is written
atomically through a temporary file named for its process (``qtoc_envs.files.pid_tmp``: the
plots are drawn after the run lets go of its folder's lock, and ``python -m benchmarks.plots``
may draw them meanwhile); :func:`plot_all` first removes those whose writers no longer run (a
killed plotter's).
"""
from __future__ import annotations

import argparse
import io
import json
import math
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs import files as qfiles
from qtoc_envs.render import MAX_POINTS, render_history
from qtoc_envs.tasks import TASKS

from .episode import UNITS
from .scenarios import ACTUATIONS

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
           "tab:cyan", "tab:gray", "tab:red")


def load_trace(path: Path) -> dict:
    """A saved trace: {"t", "signals": {name: array}, "meta": {...}}, or a ValueError naming the
    file where it is not one (not an .npz archive, cut short, empty; :func:`check_trace`)."""
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("not an .npz archive")
        with z:
            tr = {"t": z["t"].astype(float), "meta": json.loads(str(z["meta"])),
                  "signals": {k[2:]: z[k].astype(float) for k in z.files if k.startswith("s_")}}
    except (OSError, ValueError, EOFError, KeyError, TypeError, RecursionError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: unreadable trace ({type(exc).__name__}: {exc})") from None
    return check_trace(str(path), tr)


def check_trace(name: str, tr: dict) -> dict:
    """``tr`` (:func:`load_trace`) if its meta names a registered env, an actuation, the policy,
    each controlled reference and band (finite), the load (finite) and t_target (finite, or NaN
    or null: never), and its times are 1-D with every signal the plots draw (the controlled and soft-limited
    ones) beside them; else a ValueError naming ``name`` and the field."""
    meta = tr["meta"]
    if not isinstance(meta, dict):
        raise ValueError(f"{name}: meta: expected an object, got {type(meta).__name__}")
    try:
        task = TASKS[meta.get("env")]
    except (KeyError, TypeError):
        raise ValueError(f"{name}: meta.env: expected a registered env id, got {meta.get('env')!r}") from None
    if meta.get("actuation") not in ACTUATIONS or not isinstance(meta.get("policy"), str):
        raise ValueError(f"{name}: meta: expected an actuation of {ACTUATIONS} and a policy text, got "
                         f"{meta.get('actuation')!r}, {meta.get('policy')!r}")
    for field in ("reference", "band"):
        v = meta.get(field)
        if not (isinstance(v, dict) and all(_finite(v.get(n)) for n in task.controlled)):
            raise ValueError(f"{name}: meta.{field}: expected a finite value for each of {list(task.controlled)}, "
                             f"got {v!r}")
    tt = meta.get("t_target")
    if not _finite(meta.get("load")) or not (tt is None or _finite(tt) or (isinstance(tt, float) and math.isnan(tt))):
        raise ValueError(f"{name}: meta: expected a finite load, and a finite t_target or NaN or null (never), got "
                         f"{meta.get('load')!r}, {meta.get('t_target')!r}")
    t, sig = tr["t"], tr["signals"]
    needed = {c.signal for c in task.controlled.values()} | {lim.signal for lim in task.limits if lim.soft is not None}
    missing = sorted(needed - set(sig))
    if t.ndim != 1 or t.size == 0 or missing or any(v.shape != t.shape for v in sig.values()):
        raise ValueError(f"{name}: expected 1-D times with every signal beside them (the plots draw "
                         f"{sorted(needed)}), got times of shape {t.shape}, signals "
                         f"{ {k: v.shape for k, v in sig.items()} }")
    return tr


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _history(tr: dict) -> list[dict]:
    t = tr["t"]
    step = max(1, t.size // MAX_POINTS)
    idx = np.unique(np.r_[np.arange(0, t.size, step), t.size - 1])
    sig, meta = tr["signals"], tr["meta"]
    return [{"time": float(t[i]), "signals": {k: float(v[i]) for k, v in sig.items()},
             "reference": meta["reference"], "load": meta["load"]} for i in idx]


def _decimate(x: np.ndarray, n: int) -> np.ndarray:
    return x[::max(1, x.size // n)]


def comparison(env_id: str, actuation: str, traces: list[dict], path: Path) -> None:
    """The controlled quantities of every policy over time, with reference, band and limits, as the
    PNG ``path`` (written atomically, :func:`write_png`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    task = TASKS[env_id]
    soft = [(lim.signal, lim.soft) for lim in task.limits if lim.soft is not None]
    rows = [(name, c.signal) for name, c in task.controlled.items()] + [(None, s) for s, _ in soft
                                                                        if s not in {c.signal for c in task.controlled.values()}]
    fig = Figure(figsize=(10, 2.3 * len(rows) + 0.6), dpi=100)
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(len(rows), 1, k + 1) for k in range(len(rows))]
    for k, ((ref_name, signal), ax) in enumerate(zip(rows, axes)):
        for j, tr in enumerate(traces):
            t = _decimate(tr["t"] * 1e3, 6000)
            y = _decimate(tr["signals"][signal], 6000)
            tt = tr["meta"].get("t_target")
            label = f"{tr['meta']['policy']}" + (f" (t_target {tt * 1e3:.3g} ms)" if tt is not None and k == 0
                                                  and np.isfinite(tt) else "")
            ax.plot(t, y, color=_COLORS[j % len(_COLORS)], lw=0.9, label=label)
        if ref_name is not None and traces:
            meta = traces[0]["meta"]
            r, b = meta["reference"][ref_name], meta["band"][ref_name]
            ax.axhline(r, color="k", ls="-.", lw=0.9, label="reference")
            ax.axhspan(r - b, r + b, color="tab:green", alpha=0.15, label="band")
        for s, lim in soft:
            if s == signal:
                for sgn in ((1,) if s in ("i_mag", "psi") else (-1, 1)):
                    ax.axhline(sgn * lim, color="tab:red", ls="--", lw=0.8, label="limit" if sgn > 0 else None)
        unit = UNITS.get(signal, "A" if signal.startswith("i") else "")
        ax.set_ylabel(f"{signal} [{unit}]" if unit else signal, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
        ax.tick_params(labelsize=8)
    axes[-1].set_xlabel("t [ms]", fontsize=9)
    axes[0].set_title(f"{env_id} ({actuation}): {task.scenarios['step'].description}", fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    write_png(path, buf.getvalue())


def write_png(path: Path, data: bytes) -> None:
    """Write the PNG bytes ``data`` to ``path`` atomically, through this process's temporary file
    (``qtoc_envs.files.pid_tmp``); an OSError names the file."""
    qfiles.write_atomic(path, data, tmp=qfiles.pid_tmp)


def _plot_group(out: Path, env_id: str, act: str, files: list[str]) -> list[Path]:
    import matplotlib.image as mpimg

    plot_dir = out / "plots"
    traces = sorted((load_trace(Path(f)) for f in files), key=lambda tr: tr["meta"]["policy"])
    short = env_id.split("/")[1].split("-")[0]
    path = plot_dir / f"{short}_{act}.png"
    comparison(env_id, act, traces, path)
    written = [path]
    env = gym.make(env_id, actuation=act).unwrapped
    for tr in traces:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in tr["meta"]["policy"])
        p = plot_dir / f"{short}_{act}_{safe}.png"
        buf = io.BytesIO()
        mpimg.imsave(buf, render_history(env, _history(tr)), format="png")
        write_png(p, buf.getvalue())
        written.append(p)
    env.close()
    return written


def plot_all(out: str | Path, jobs: int = 1) -> list[Path]:
    """Draw every plot from ``out/traces`` into ``out/plots`` (``jobs`` processes); returns the files."""
    out = Path(out)
    (out / "plots").mkdir(exist_ok=True)
    qfiles.remove_left_by_dead(out / "plots")
    groups: dict[tuple[str, str], list[str]] = {}
    for f in sorted((out / "traces").glob("*.npz")):
        try:
            meta = load_trace(f)["meta"]
        except ValueError as exc:
            print(f"warning: {exc}; left out of the plots", file=sys.stderr)
            continue
        groups.setdefault((meta["env"], meta["actuation"]), []).append(str(f))
    items = sorted(groups.items())
    if jobs <= 1 or len(items) <= 1:
        return [p for (env_id, act), files in items for p in _plot_group(out, env_id, act, files)]
    from .workers import run_tasks

    return [p for ps in run_tasks(jobs, _plot_group, [(out, env_id, act, files) for (env_id, act), files in items])
            for p in ps]


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.plots [FOLDER] [--jobs J]``: draw the plots of a thesis results
    folder's traces and list the files; a usage error (exit 2) where the folder holds no trace
    that can be read, or ``--jobs`` is outside 1 … ``run.MAX_JOBS``."""
    from .run import check_jobs

    ap = argparse.ArgumentParser(prog="python -m benchmarks.plots",
                                 description="The thesis scenario's plots, drawn from a results folder's traces.")
    ap.add_argument("folder", nargs="?", default="results/thesis",
                    help="a benchmark output folder of the thesis suite (its traces/; default results/thesis)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    args = ap.parse_args(argv)
    traces = Path(args.folder) / "traces"
    try:
        jobs = check_jobs(args.jobs)
        if not traces.is_dir():
            raise ValueError(f"{str(traces)!r}: expected the traces folder of a thesis run, found "
                             f"{'a file' if traces.exists() else 'nothing'}")
        if (Path(args.folder) / "plots").exists() and not (Path(args.folder) / "plots").is_dir():
            raise ValueError(f"{str(Path(args.folder) / 'plots')!r}: is a file; the plots are written to a folder "
                             "there")
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    def work() -> None:
        files = plot_all(args.folder, jobs=jobs)
        if not files:
            ap.error(f"{str(traces)!r}: no trace that can be read: nothing to plot")
        print("\n".join(str(f) for f in files))

    return qfiles.exit_status(work, "each plot written is whole; run the same command again")


if __name__ == "__main__":
    sys.exit(main())
