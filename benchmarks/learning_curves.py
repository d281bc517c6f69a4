"""Learning curves of the zoo: the ratio on the validation cases against env steps.

    python -m benchmarks.learning_curves [--zoo agents/zoo] [--out results/leaderboard/curves]

Each run folder's ``evaluations.csv`` (``agents.run_folder``: timesteps, case, t_target,
ratio, settled, and admissible in the runs trained since that column was added; one row per
validation case per evaluation) gives, per evaluation, the **median ratio over the validation
cases** (a case not settled counts as never, +∞) and the **settled share** (the ``settled``
column, which every zoo run has; the best model was chosen on settled and admissible where
the column is there). One figure per env (``<Env>.png``), one column per actuation: the ratio
(top, log scale; a median that reads never is drawn at the top edge with ×) and the settled
share (bottom) of every agent (colour per algorithm, one line per seed), beside

* the **thesis controller's** median ratio on the same validation cases (the first of
  :data:`REFERENCE_ORDER` that ``baselines`` registers for the env and actuation: SQTOC
  where the task has one), a dashed line;
* the **time-optimal bound**, ratio 1 (``benchmarks.bounds``), a solid black line.

The reference's ratio uses the bound of each case as the agent's evaluation had it
(t_target / ratio of a settled evaluation row of that case); cases no evaluation settled on
get ``benchmarks.episode.case_bound`` in the validation's own mode
(``agents.evaluation.VALIDATION_BOUNDS``, closed forms: the STPM of a position or two-mass start
can take many minutes), and a case without a bound there is left out. The references are
cached in ``<out>/reference.json`` by env, actuation, controller and case (a cache that cannot
be read is computed again, with a warning naming it).

The run folders are read as ``benchmarks.leaderboard.zoo_runs`` reads them: a ``--zoo`` that is
not a folder or holds no run folder, and a run folder whose ``config.json`` or
``evaluations.csv`` is broken, are errors naming the argument or the file (exit status 2).
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

#: The thesis controller drawn beside the agents: the first of these registered for the env.
REFERENCE_ORDER = ("sqtoc", "cs_mpc", "fs_mpc", "optimal_bi", "fs_cost")
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
Y_MAX = 5.0


_BOOLS = {"True": True, "true": True, "1": True, "False": False, "false": False, "0": False}
_NEEDED = ("timesteps", "case", "t_target", "ratio", "settled")


def read_evaluations(path: str | Path) -> dict[int, dict[str, dict[str, Any]]]:
    """``evaluations.csv`` → {timesteps: {case: {"t_target" [s], "ratio", "settled"}}} (NaN for
    an empty or ``nan`` cell: no arrival or no bound).

    Raises:
        ValueError: a file that cannot be read, a missing column, or a cell that is not what
            its column holds (the message names the file, the line and the column): timesteps
            an integer ≥ 0, case ``seed<k>`` (a validation case), t_target and ratio a number
            ≥ 0 or empty, settled (and admissible where the column is there) True/False/1/0;
            a row with too few or too many cells, or one (timesteps, case) twice.
    """
    out: dict[int, dict[str, dict[str, Any]]] = {}
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = set(_NEEDED) - set(reader.fieldnames or ())
            if missing:
                raise ValueError(f"{path}: expected columns timesteps, case, t_target, ratio, settled; missing "
                                 f"{sorted(missing)}")
            for r in reader:
                where = f"{path}, line {reader.line_num}"
                extra = r.pop(None, None)
                if extra is not None or None in r.values():
                    n = sum(v is not None for v in r.values()) + len(extra or ())
                    raise ValueError(f"{where}: expected {len(r)} cells ({', '.join(reader.fieldnames)}), got {n}")
                steps, case = _cell_int(where, "timesteps", r["timesteps"]), r["case"]
                if not (case.startswith("seed") and case[4:].isdigit()):
                    raise ValueError(f"{where}: case: expected a validation case named seed<k>, got {case!r}")
                if case in out.get(steps, {}):
                    raise ValueError(f"{where}: timesteps {steps}, case {case}: a second row")
                if "admissible" in r:
                    _cell_bool(where, "admissible", r["admissible"], empty=True)
                out.setdefault(steps, {})[case] = {
                    "t_target": _cell_number(where, "t_target", r["t_target"]),
                    "ratio": _cell_number(where, "ratio", r["ratio"]),
                    "settled": _cell_bool(where, "settled", r["settled"])}
    except OSError as exc:
        raise ValueError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: not a readable CSV file ({exc})") from None
    return out


def _cell_int(where: str, column: str, text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f"{where}: {column}: expected an integer >= 0, got {text!r}")
    return value


def _cell_number(where: str, column: str, text: str) -> float:
    """A number ≥ 0, or NaN for an empty or ``nan`` cell."""
    if text in ("", "nan"):
        return math.nan
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{where}: {column}: expected a finite number >= 0, empty or nan, got {text!r}")
    return value


def _cell_bool(where: str, column: str, text: str, empty: bool = False) -> bool | None:
    if empty and text == "":
        return None
    if text not in _BOOLS:
        raise ValueError(f"{where}: {column}: expected True/False/1/0{', or empty' if empty else ''}, got {text!r}")
    return _BOOLS[text]


def curve(evals: dict[int, dict[str, dict[str, Any]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(timesteps, median ratio (+∞: never), settled share) per evaluation; cases without a
    ratio because they have no bound are left out of the median, and a run whose settled rows
    have no ratio at all (validated without bounds, e.g. the position task in closed-form mode)
    has no ratio curve (NaN)."""
    steps = np.array(sorted(evals), dtype=float)
    rows_all = [x for per in evals.values() for x in per.values()]
    unbounded = any(x["settled"] for x in rows_all) and all(math.isnan(x["ratio"]) for x in rows_all)
    med, share = [], []
    for s in sorted(evals):
        rows = evals[s].values()
        r = [] if unbounded else [x["ratio"] if x["settled"] else math.inf for x in rows
                                  if not x["settled"] or not math.isnan(x["ratio"])]
        med.append(float(np.median(r)) if r else math.nan)
        share.append(float(np.mean([x["settled"] for x in rows])) if rows else math.nan)
    return steps, np.array(med), np.array(share)


def case_bounds(evals_per_run: list[dict[int, dict[str, dict[str, Any]]]]) -> dict[str, float]:
    """t_min band per validation case, read back from settled evaluation rows (t_target / ratio)."""
    out: dict[str, float] = {}
    for evals in evals_per_run:
        for per_case in evals.values():
            for case, x in per_case.items():
                if x["settled"] and x["ratio"] > 0 and math.isfinite(x["t_target"]):
                    out.setdefault(case, x["t_target"] / x["ratio"])
    return out


def reference_ratio(env_id: str, actuation: str, case_names: list[str], known_bounds: dict[str, float],
                    cache: dict) -> tuple[str | None, float, int]:
    """(controller, median ratio over the cases, cases with a bound) of the thesis reference on
    the validation cases ``case_names`` (``seed<k>`` random resets)."""
    import gymnasium as gym

    import baselines
    from .bounds import ratio
    from .episode import case_bound, run_case
    from .scenarios import cases

    env = gym.make(env_id, actuation=actuation)
    names = [n for n in REFERENCE_ORDER if n in baselines.available(env)]
    env.close()
    if not names:
        return None, math.nan, 0
    ctl = names[0]
    ratios = []
    for name in sorted(case_names):
        if not name.startswith("seed") or not name[4:].isdigit():
            raise ValueError(f"validation case {name!r}: expected a random case named seed<k>")
        key = f"{env_id}|{actuation}|{ctl}|{name}"
        if key not in cache:
            case = cases("random", [env_id], [actuation], 1, int(name[4:]))[0]
            row = run_case(case, ctl)
            band = known_bounds.get(name)
            if band is None:
                from agents.evaluation import VALIDATION_BOUNDS

                band = case_bound(case, VALIDATION_BOUNDS)["t_min_band"]
            t = row.get("t_target")
            cache[key] = {"t_target": t if t is not None and math.isfinite(t) else None, "t_min_band": band,
                          "status": row["status"]}
        c = cache[key]
        if c["t_min_band"] is None:
            continue
        t = c["t_target"]
        ratios.append(math.inf if t is None or not math.isfinite(t) else ratio(t, c["t_min_band"]))
    return ctl, (float(np.median(ratios)) if ratios else math.nan), len(ratios)


def _runs(zoo: str | Path) -> dict[str, dict[str, list[tuple[str, str, Path]]]]:
    """{EnvShort: {actuation: [(algo, seed<k>, evaluations.csv)]}} of the zoo's run folders that
    have an ``evaluations.csv`` (``benchmarks.leaderboard.zoo_runs``: every config checked).

    Raises:
        ValueError: no zoo folder, no run folder in it, or a broken one (the message names the file).
    """
    from .leaderboard import require_runs, zoo_runs

    out: dict[str, dict[str, list]] = {}
    for run in require_runs(zoo_runs(zoo), zoo):
        ev = run.path / "evaluations.csv"
        if ev.is_file():
            out.setdefault(run.path.parent.parent.name, {}).setdefault(run.actuation, []).append(
                (run.path.parent.name, run.path.name, ev))
    return out


def plot_env(env_short: str, per_act: dict[str, list[tuple[str, str, Path]]], path: Path, cache: dict) -> Path:
    """One env's figure (module docstring), written atomically (``benchmarks.plots.write_png``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import ScalarFormatter

    from .plots import write_png
    from .scenarios import resolve_env

    env_id = resolve_env(env_short)
    acts = sorted(per_act)
    fig = Figure(figsize=(6.5 * len(acts), 6.0), dpi=100)
    FigureCanvasAgg(fig)
    for col, act in enumerate(acts):
        ax = fig.add_subplot(2, len(acts), col + 1)
        ax2 = fig.add_subplot(2, len(acts), len(acts) + col + 1, sharex=ax)
        runs = per_act[act]
        algos = sorted({a for a, _, _ in runs})
        evals = {(a, s): read_evaluations(p) for a, s, p in runs}
        x_max, y_min = 1.0, 0.8
        for (algo, seed), ev in sorted(evals.items()):
            steps, med, share = curve(ev)
            if steps.size == 0:
                continue
            x_max = max(x_max, float(steps.max()))
            color = _COLORS[algos.index(algo) % len(_COLORS)]
            label = algo if seed == min(s for a, s in evals if a == algo) else None
            shown = np.where(np.isinf(med), Y_MAX, med)
            if np.isfinite(med).any():
                y_min = min(y_min, 0.9 * float(np.nanmin(med[np.isfinite(med)])))
            ax.plot(steps, shown, color=color, lw=1.0, alpha=0.85, label=label, marker=".", ms=3)
            never = np.isinf(med)
            if never.any():
                ax.plot(steps[never], np.full(never.sum(), Y_MAX), "x", color=color, ms=5)
            ax2.plot(steps, share, color=color, lw=1.0, alpha=0.85)
        case_names = sorted({c for ev in evals.values() for per in ev.values() for c in per})
        ctl, ref, n = reference_ratio(env_id, act, case_names, case_bounds(list(evals.values())), cache)
        if ctl is not None and math.isfinite(ref):
            y_min = min(y_min, 0.9 * ref)
            ax.axhline(ref, color="k", ls="--", lw=1.0, label=f"{ctl} (thesis), {n} cases: {ref:.3f}")
        ax.axhline(1.0, color="k", lw=1.2, label="time-optimal bound")
        ax.set_yscale("log")
        ax.set_ylim(y_min, Y_MAX * 1.1)
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(ScalarFormatter())
        ax.set_title(f"{env_short} ({act}): median ratio on {len(case_names)} validation cases", fontsize=9)
        ax.set_ylabel("t_target / t_min band", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
        ax2.set_ylim(-0.05, 1.05)
        ax2.set_ylabel("settled share", fontsize=9)
        ax2.set_xlabel("env steps", fontsize=9)
        ax2.set_xlim(0, x_max * 1.02)
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    write_png(path, buf.getvalue())
    return path


def _read_cache(path: Path) -> dict:
    """The reference cache at ``path`` ({key: {"t_target", "t_min_band", "status"}}, the times [s]
    finite and >= 0, or null: never, no bound; a t_target NaN is read as never, null); {} when
    there is none, and {} with a warning naming the file when it is not such a cache (it is derived:
    the references are computed again); a ValueError when it is a folder (it cannot be written).
    """
    if path.is_dir():
        raise ValueError(f"{path}: a folder where the reference cache (a file) goes")
    if not path.exists():
        return {}
    try:
        cache = json.loads(path.read_text())
        good = isinstance(cache, dict) and all(
            isinstance(c, dict) and {"t_target", "t_min_band", "status"} <= set(c)
            and all(c[k] is None or (isinstance(c[k], (int, float)) and not isinstance(c[k], bool)
                                     and (c[k] >= 0 and math.isfinite(c[k]) or k == "t_target" and math.isnan(c[k])))
                    for k in ("t_target", "t_min_band")) for c in cache.values())
        problem = "" if good else "not a reference cache ({key: {t_target, t_min_band, status}}, times [s] " \
            "finite, >= 0 or null)"
    except json.JSONDecodeError as exc:
        problem = f"not valid JSON ({exc})"
    except (OSError, UnicodeDecodeError) as exc:
        problem = f"unreadable ({getattr(exc, 'strerror', None) or exc})"
    if not problem:
        return {k: dict(c, t_target=None) if c["t_target"] is not None and math.isnan(c["t_target"]) else c
                for k, c in cache.items()}
    warnings.warn(f"{path}: {problem}; computing the references again", stacklevel=2)
    return {}


def check_out(out: str | Path) -> Path:
    """``out`` as a Path where the figures' folder is or can be made, with no folder in the place
    of its reference.json; else a ValueError naming it (before anything runs: the leaderboard
    checks its curves folder so)."""
    from qtoc_envs import checks

    out = checks.folder_place("out", out)
    if (out / "reference.json").is_dir():
        raise ValueError(f"{out / 'reference.json'}: a folder where the reference cache (a file) goes")
    return out


def plot_all(zoo: str | Path = "agents/zoo", out: str | Path = "results/leaderboard/curves") -> list[Path]:
    """Every env's learning-curve figure from the zoo's run folders; returns the files (none
    when no run folder has an ``evaluations.csv``).

    Raises:
        ValueError: ``zoo`` is not a folder or holds no run folder, a broken run folder (the
            message names the file and the field), an ``out`` that cannot be made, or a folder
            in the place of ``out/reference.json``.
    """
    from qtoc_envs import checks

    from qtoc_envs import files

    runs = _runs(zoo)
    out = checks.output_folder("out", check_out(out))
    files.remove_left_by_dead(out)                 # a killed writer's temporary files
    cache_path = out / "reference.json"
    cache = _read_cache(cache_path)
    written = []
    try:
        for env_short, per_act in sorted(runs.items()):
            written.append(plot_env(env_short, per_act, out / f"{env_short}.png", cache))
    finally:
        from .tables import atomic_write

        atomic_write(cache_path, json.dumps(cache, indent=1, sort_keys=True, allow_nan=False))
    return written


def main(argv: list[str] | None = None) -> int:
    from .run import guarded

    ap = argparse.ArgumentParser(prog="python -m benchmarks.learning_curves", description=__doc__.split("\n\n")[0])
    ap.add_argument("--zoo", default="agents/zoo", help="folder of run folders <Env>/<algo>/seed<k>/")
    ap.add_argument("--out", default="results/leaderboard/curves")
    args = ap.parse_args(argv)
    rc, files = guarded(lambda: plot_all(args.zoo, args.out), args.out)
    if rc:
        return rc
    print("\n".join(str(f) for f in files) if files else f"no evaluations.csv under {args.zoo}/<Env>/<algo>/seed<k>/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
