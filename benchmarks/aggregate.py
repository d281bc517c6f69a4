"""Aggregates of benchmark rows over seeds × cases, with rliable's estimators.

    python -m benchmarks.aggregate results/leaderboard [--reps 5000] [--seed 0]

(a benchmark output folder, or a leaderboard's, whose ``thesis/`` and ``random/`` rows are
aggregated together as the leaderboard does: :func:`read_rows`).

Input: result rows (``benchmarks.tables.joined``: one per policy × case, with the case's
bound and ratio). They are grouped per env × actuation × scope × family, where the scope is
the thesis scenario name (``step``, ``load_step``: one case each) or ``random`` (the random
cases pooled), and the *family* is a policy with its training seeds: a zoo agent
``…/<algo>/seed<k>`` is run ``seed<k>`` of family ``…/<algo>``; a thesis controller is a
family of one run (:func:`family_and_run`). In each group the scores form rliable's
(runs × cases) matrix over the cases every run has.

Per group (:func:`aggregate_group`):

* **admissible**: the share of runs × cases admissible (``benchmarks.admissibility``).
* **settled**: the share of runs × cases that are admissible and reach the target.
* **ratio** (the headline): t_target / t_min band, an inadmissible or unsettled run counted
  as never (+∞); cases without a bound are left out (``ratio cases``). Its **median**
  (``rliable.metrics.aggregate_median``: the median over cases of the mean over runs) and
  **interquartile mean** (``aggregate_iqm``: the 25 % trimmed mean over all runs × cases),
  and the **worst case** (max). ``ratio_all``: the median with admissibility ignored.
* **ratio model**: t_target / t_min model (the full drive model's band time, ``tables.joined``),
  its median as the headline's (rliable's; inadmissible or unsettled: +∞), over the
  cases that have one (``ratio_model_cases``), the **least** over the settled admissible runs
  (``ratio_model_least``), and the model kinds of those cases (``model_kinds``: below 1 against
  a ``certified lower bound`` is a bug, against an ``upper estimate`` a policy faster than the
  NLP found).
* 95 % **stratified-bootstrap intervals** of settled, median and IQM:
  ``rliable.library.StratifiedBootstrap`` resamples the runs within each case and, where a
  group has at least :data:`TASK_BOOTSTRAP_MIN_CASES` cases (the random scope), the cases
  too (rliable's ``task_bootstrap``: the random cases are themselves a sample of the env's
  reset distribution); percentile intervals as rliable's, computed here so that +∞ entries
  interpolate correctly (numpy's interpolation gives NaN between two infinities). A thesis
  controller on one case has a zero-width interval. rliable draws its indices from numpy's
  global generator, so :func:`bootstrap` seeds it (and restores it): a fixed ``seed``
  reproduces every interval. The settled share, median and IQM are evaluated on all
  replications at once (:func:`_stacked_apply`: rliable's resamples, drawn by the same calls,
  and the same values, some 30 times faster than its loop).
* **violations** (samples beyond a soft limit, summed), the runs with any, and the **worst
  excess** [% of the limit]; the **MTPA residual** (median of the runs' RMS, A; PMSM drives
  only); **decision** time (median of the runs' medians, µs; max p99) and **RTF** (median).
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from qtoc_envs import checks, files

from . import admissibility

#: Groups with at least this many cases bootstrap over cases as well as runs.
TASK_BOOTSTRAP_MIN_CASES = 10
#: Bootstrap replications (rliable's default is 50,000; intervals move in the third digit), and
#: the fewest :func:`bootstrap` takes.
DEFAULT_REPS = 5000
MIN_REPS = 10
CONFIDENCE = 0.95
_SEED_DIR = re.compile(r"^(?P<family>.+)/(?P<run>seed\d+)/?$")


def family_and_run(policy: str) -> tuple[str, str]:
    """(family, run) of a policy spec: ``…/<algo>/seed<k>`` → (``…/<algo>``, ``seed<k>``); any
    other spec is a family of one run (``"-"``)."""
    m = _SEED_DIR.match(policy.replace("\\", "/"))
    return (m["family"], m["run"]) if m else (policy, "-")


@contextlib.contextmanager
def _numpy_global_seed(seed: int):
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def percentile(values: np.ndarray, q: float) -> float:
    """Linear-interpolation percentile (numpy's default) that reads +∞ as a value: the result is
    +∞ when the interpolation involves an infinite neighbour with a nonzero weight."""
    v = np.sort(np.asarray(values, dtype=float).ravel())
    if v.size == 0 or np.isnan(v).any():
        raise ValueError(f"percentile: expected non-empty values without NaN, got {v.size} values")
    pos = q / 100.0 * (v.size - 1)
    i = int(math.floor(pos))
    f = pos - i
    a, b = v[i], v[min(i + 1, v.size - 1)]
    if f == 0.0 or a == b:
        return float(a)
    return float(a + (b - a) * f)


def bootstrap(scores: np.ndarray, func: Callable[[np.ndarray], np.ndarray], *, reps: int = DEFAULT_REPS,
              seed: int = 0, task_bootstrap: bool | None = None,
              confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point estimates and stratified-bootstrap percentile intervals of ``func`` on ``scores``.

    Args:
        scores: (runs, cases) matrix, no NaN (+∞ allowed).
        func: (runs, cases) → 1-D array of statistics (e.g. rliable's ``aggregate_iqm``).
        reps: bootstrap replications.
        seed: seeds the resampling (reproducible intervals).
        task_bootstrap: resample cases too; default: when there are at least
            :data:`TASK_BOOTSTRAP_MIN_CASES` cases.

    Returns:
        (point, lower, upper), each of the statistics' length.
    """
    from rliable.library import StratifiedBootstrap

    s = np.asarray(scores, dtype=float)
    if s.ndim != 2 or s.size == 0:
        raise ValueError(f"scores: expected a non-empty (runs, cases) matrix, got shape {s.shape}")
    if np.isnan(s).any():
        raise ValueError("scores: NaN entries (a missing score must be left out or counted as +inf)")
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < MIN_REPS:
        raise ValueError(f"reps: expected an integer >= {MIN_REPS}, got {reps!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence: expected a number in (0, 1), got {confidence!r}")
    if task_bootstrap is None:
        task_bootstrap = s.shape[1] >= TASK_BOOTSTRAP_MIN_CASES
    point = np.atleast_1d(np.asarray(func(s), dtype=float))
    if np.all(s == s.flat[0]):                # every resample is this matrix: the interval is the point
        return point, point.copy(), point.copy()
    with _numpy_global_seed(seed), np.errstate(invalid="ignore"):
        # rliable draws the resampling indices from numpy's global generator (seeded above)
        if func in _STACKED:
            values = _stacked_apply(s, _STACKED[func], reps, task_bootstrap)
        else:
            bs = StratifiedBootstrap(s, task_bootstrap=task_bootstrap)
            values = np.asarray(bs.apply(func, reps), dtype=float).reshape(reps, -1)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    lower = np.array([percentile(values[:, j], alpha) for j in range(values.shape[1])])
    upper = np.array([percentile(values[:, j], 100.0 - alpha) for j in range(values.shape[1])])
    return point, lower, upper


def _median_iqm(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    with np.errstate(invalid="ignore"):
        return np.array([metrics.aggregate_median(scores), metrics.aggregate_iqm(scores)])


def _mean(scores: np.ndarray) -> np.ndarray:
    return np.array([float(np.mean(scores))])


def _median_iqm_stacked(stack: np.ndarray) -> np.ndarray:
    """:func:`_median_iqm` of each (runs, cases) matrix of ``stack`` (reps, runs, cases) at once,
    by the same numpy operations along the matrix axes (rliable's median of the means over runs;
    scipy's ``trim_mean(·, 0.25, axis=None)``: a partition of the flattened matrix and the mean
    of its middle): (reps, 2), equal to the matrix-by-matrix values (tests/test_aggregate.py)."""
    reps = stack.shape[0]
    flat = stack.reshape(reps, -1)
    n = flat.shape[1]
    lo = int(0.25 * n)
    part = np.partition(flat, (lo, n - lo - 1), axis=1)
    return np.stack([np.median(np.mean(stack, axis=1), axis=1), np.mean(part[:, lo:n - lo], axis=1)], axis=1)


def _mean_stacked(stack: np.ndarray) -> np.ndarray:
    """:func:`_mean` of each matrix of ``stack`` (reps, runs, cases): (reps, 1)."""
    return np.mean(stack.reshape(stack.shape[0], -1), axis=1)[:, None]


#: The statistics :func:`bootstrap` evaluates on all resamples at once, and how.
_STACKED: dict[Callable, Callable[[np.ndarray], np.ndarray]] = {_mean: _mean_stacked,
                                                                _median_iqm: _median_iqm_stacked}
#: Resampled matrices held at once by :func:`_stacked_apply` (elements).
_STACK_ELEMENTS = 2 ** 22


def _stacked_apply(s: np.ndarray, stacked: Callable[[np.ndarray], np.ndarray], reps: int,
                   task_bootstrap: bool) -> np.ndarray:
    """``StratifiedBootstrap(s, task_bootstrap=…).apply(func, reps)`` for a ``func`` with a
    stacked form (:data:`_STACKED`): the same resamples, drawn from numpy's global generator by
    the same calls in the same order (per replication the run indices (runs, cases), then with
    ``task_bootstrap`` the case indices (1, cases)), evaluated in stacks of replications."""
    runs, cases = s.shape
    strata = np.arange(cases)[None, :]
    per = max(1, min(reps, _STACK_ELEMENTS // s.size))
    out = []
    for start in range(0, reps, per):
        n = min(per, reps - start)
        if task_bootstrap:
            stack = np.empty((n, runs, cases))
            for r in range(n):
                # np.random.choice(k, shape, replace=True) is np.random.randint(0, k, shape)
                rows = np.random.randint(0, runs, (runs, cases))
                stack[r] = s[rows, np.random.randint(0, cases, (1, cases))]
        else:       # one draw for the stack: the same integers as one draw per replication
            stack = s[np.random.randint(0, runs, (n, runs, cases)), strata[None]]
        out.append(stacked(stack))
    return np.concatenate(out, axis=0)


def _num(v: Any) -> float:
    if v is None or v == "":
        return math.nan
    return float(v)


def _settled(row: Mapping[str, Any]) -> bool:
    v = row.get("settled")
    if isinstance(v, str):
        return v == "True"
    return bool(v) and not math.isnan(_num(row.get("t_target")))


def scope(row: Mapping[str, Any]) -> str:
    """The thesis scenario's name, or the suite name for random cases (pooled)."""
    return row["case"] if row.get("suite") == "thesis" else str(row.get("suite", ""))


@dataclass(frozen=True)
class _Entry:
    run: str
    case: str
    admissible: bool
    reason: str | None
    settled: bool
    ratio: float            # +inf: not settled; NaN: no bound
    row: Mapping[str, Any]


def _entries(rows: Iterable[Mapping[str, Any]], tolerance_pct: float | None) -> list[_Entry]:
    out = []
    for r in rows:
        why = admissibility.reason(r, tolerance_pct)
        settled = r.get("status") == "ok" and _settled(r)
        band = _num(r.get("t_min_band"))
        if math.isnan(band) or band <= 0:
            ratio = math.nan
        elif not settled:
            ratio = math.inf
        else:
            ratio = _num(r.get("ratio"))
        out.append(_Entry(family_and_run(r["policy"])[1], r["case"], why is None, why, settled, ratio, r))
    return out


def aggregate_group(rows: list[Mapping[str, Any]], *, reps: int = DEFAULT_REPS, seed: int = 0,
                    tolerance_pct: float | None = None) -> dict[str, Any]:
    """The aggregate of one family's rows in one env × actuation × scope (module docstring)."""
    entries = _entries(rows, tolerance_pct)
    runs = sorted({e.run for e in entries})
    by_run = {run: {e.case: e for e in entries if e.run == run} for run in runs}
    cases = sorted(set.intersection(*(set(d) for d in by_run.values()))) if by_run else []
    if not cases:
        raise ValueError("rows: no case is shared by every run of the group")
    grid = [[by_run[run][c] for c in cases] for run in runs]
    flat = [e for line in grid for e in line]
    adm = np.array([[e.admissible for e in line] for line in grid], dtype=float)
    settled = np.array([[e.admissible and e.settled for e in line] for line in grid], dtype=float)
    out: dict[str, Any] = {"runs": len(runs), "cases": len(cases), "admissible": float(adm.mean())}
    p, lo, hi = bootstrap(settled, _mean, reps=reps, seed=seed)
    out.update(settled=p[0], settled_lo=lo[0], settled_hi=hi[0])
    times = [_num(e.row.get("t_target")) if e.admissible and e.settled else math.inf for e in flat]
    out["t_target_median"] = float(np.median(times))
    with_bound = [j for j, c in enumerate(cases) if not math.isnan(grid[0][j].ratio)]
    out["ratio_cases"] = len(with_bound)
    if with_bound:
        ratio = np.array([[line[j].ratio if line[j].admissible else math.inf for j in with_bound] for line in grid])
        raw = np.array([[line[j].ratio for j in with_bound] for line in grid])
        p, lo, hi = bootstrap(ratio, _median_iqm, reps=reps, seed=seed)
        out.update(ratio_median=p[0], ratio_median_lo=lo[0], ratio_median_hi=hi[0],
                   ratio_iqm=p[1], ratio_iqm_lo=lo[1], ratio_iqm_hi=hi[1], ratio_worst=float(np.max(ratio)),
                   ratio_all_median=float(_median_iqm(raw)[0]))
    else:
        for k in ("ratio_median", "ratio_median_lo", "ratio_median_hi", "ratio_iqm", "ratio_iqm_lo", "ratio_iqm_hi",
                  "ratio_worst", "ratio_all_median"):
            out[k] = math.nan
    model = [j for j, c in enumerate(cases) if _num(grid[0][j].row.get("t_min_model")) > 0]
    out["ratio_model_cases"] = len(model)
    out["model_kinds"] = "; ".join(sorted({str(grid[0][j].row.get("model_kind")) for j in model}))
    if model:
        rm = np.array([[_num(line[j].row.get("ratio_model")) if line[j].admissible and line[j].settled else math.inf
                        for j in model] for line in grid])
        out["ratio_model_median"] = float(_median_iqm(rm)[0])
        fin = rm[np.isfinite(rm)]
        out["ratio_model_least"] = float(np.min(fin)) if fin.size else math.inf
    else:
        out["ratio_model_median"] = out["ratio_model_least"] = math.nan
    ok = [e.row for e in flat if e.row.get("status") == "ok"]
    viol = np.array([_num(r.get("violations")) for r in ok])
    out["violations"] = int(np.nansum(viol)) if viol.size else 0
    out["runs_with_violations"] = int(np.sum(viol > 0)) if viol.size else 0
    excess = np.array([_num(r.get("worst_excess_pct")) for r in ok])
    out["worst_excess_pct"] = float(np.nanmax(excess)) if excess.size and not np.isnan(excess).all() else math.nan

    def med(field: str) -> float:
        x = np.array([_num(r.get(field)) for r in ok])
        x = x[~np.isnan(x)]
        return float(np.median(x)) if x.size else math.nan

    out["mtpa_rms"] = med("mtpa_rms")
    out["decision_us_median"] = med("decision_us_median")
    p99 = np.array([_num(r.get("decision_us_p99")) for r in ok])
    out["decision_us_p99"] = float(np.nanmax(p99)) if p99.size and not np.isnan(p99).all() else math.nan
    out["rtf"] = med("rtf")
    reasons: dict[str, int] = {}
    for e in flat:
        if e.reason is not None:
            key = e.reason.split(" by ")[0]
            reasons[key] = reasons.get(key, 0) + 1
    out["inadmissible"] = "; ".join(f"{k}: {n}" for k, n in sorted(reasons.items()))
    return out


def relative_t_target(rows: Iterable[Mapping[str, Any]], family: str, reference: str,
                      tolerance_pct: float | None = None) -> list[float]:
    """Case by case, each run of ``family`` against the one run of ``reference`` on the same case:
    t_target / the reference's t_target, over the cases where the reference settles admissibly with
    t_target > 0; a run of ``family`` that does not (unsettled or inadmissible) reads +inf. ``rows``:
    one env × actuation × scope."""
    ents = _entries([r for r in rows if family_and_run(r["policy"])[0] in (family, reference)], tolerance_pct)
    ref = {e.case: e for e in ents if family_and_run(e.row["policy"])[0] == reference}
    out = []
    for e in ents:
        if family_and_run(e.row["policy"])[0] != family or e.case not in ref:
            continue
        r = ref[e.case]
        t_ref = _num(r.row.get("t_target"))
        if not (r.admissible and r.settled) or not t_ref > 0:
            continue
        out.append(_num(e.row.get("t_target")) / t_ref if e.admissible and e.settled else math.inf)
    return out


def aggregate(rows: Iterable[Mapping[str, Any]], *, reps: int = DEFAULT_REPS, seed: int = 0,
              tolerance_pct: float | None = None) -> list[dict[str, Any]]:
    """One aggregate per env × actuation × scope × family, ranked within each env × actuation ×
    scope: families admissible on every run × case first, then by headline IQM, median, then (where
    the cases have no bound, so no ratio) by the settled-and-admissible share, highest first, and the
    median t_target over runs × cases (an unsettled or inadmissible run counts as never)."""
    groups: dict[tuple, list] = {}
    for r in rows:
        if r.get("status") == "n/a":
            continue
        fam = family_and_run(r["policy"])[0]
        groups.setdefault((r["env"], r["actuation"], scope(r), fam), []).append(r)
    out = []
    for (env, act, sc, fam), rs in sorted(groups.items()):
        a = {"env": env, "actuation": act, "scope": sc, "family": fam}
        try:
            a.update(aggregate_group(rs, reps=reps, seed=seed, tolerance_pct=tolerance_pct))
        except ValueError as exc:
            raise ValueError(f"group {env} {act} {sc} {fam}: {exc}") from None
        out.append(a)

    def rank_key(a):
        nan_last = lambda x: math.inf if math.isnan(x) else x     # noqa: E731
        return (a["env"], a["actuation"], a["scope"] != "random", a["scope"], a["admissible"] < 1.0,
                nan_last(a["ratio_iqm"]), nan_last(a["ratio_median"]), -a["settled"],
                nan_last(a["t_target_median"]), a["family"])

    out.sort(key=rank_key)
    rank, last = 0, None
    for a in out:
        k = (a["env"], a["actuation"], a["scope"])
        rank = 1 if k != last else rank + 1
        last = k
        a["rank"] = rank
    return out


#: The benchmark folders of a leaderboard's ``--out`` (``benchmarks.leaderboard``), whose rows it aggregates together.
LEADERBOARD_SUITES = ("thesis", "random")


def read_rows(folder: str | Path) -> list[dict]:
    """The joined rows of a benchmark output folder (its results.json, ``tables.read_results``:
    a ValueError naming the folder, or the file and its field, where it holds no results), or of a
    leaderboard's folder (no results.json, but ``thesis/`` and ``random/`` benchmark folders:
    the rows of both, as ``benchmarks.leaderboard`` aggregates them)."""
    from .tables import joined, read_results

    folder = Path(folder)
    parts = [folder / s for s in LEADERBOARD_SUITES if (folder / s / "results.json").exists()]
    if (folder / "results.json").exists() or not parts:
        parts = [folder]
    rows = []
    for part in parts:
        data = read_results(part)
        rows += joined(data.get("rows", {}), data.get("bounds", {}))
    return rows


def write_csv(path: Path, aggregates: list[dict]) -> None:
    """The aggregates, one line each (NaN as empty, +inf as ``inf``)."""
    from .tables import atomic_write
    import io

    fields = list(aggregates[0]) if aggregates else ["env", "actuation", "scope", "family"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    for a in aggregates:
        w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in a.items()})
    atomic_write(path, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.aggregate", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a benchmark output folder (results.json), or a leaderboard's (thesis/, random/); "
                    "aggregate.csv is written there unless --out names another file")
    ap.add_argument("--reps", type=int, default=DEFAULT_REPS,
                    help=f"bootstrap replications, at least {MIN_REPS} (default {DEFAULT_REPS})")
    ap.add_argument("--seed", type=int, default=0, help="seed of the bootstrap resampling, 0 … 2**32 − 1")
    ap.add_argument("--out", default=None, help="the CSV to write (default FOLDER/aggregate.csv; a leaderboard's "
                    "own aggregate.csv, which its leaderboard.md was made from, is not replaced)")
    args = ap.parse_args(argv)
    own = Path(args.folder) / "aggregate.csv"
    target = own if args.out is None else checks.folder_path("out", args.out)

    def work() -> None:
        aggs = aggregate(rows, reps=args.reps, seed=args.seed)
        write_csv(target, aggs)
        print(f"{len(aggs)} aggregates → {target}")

    try:
        checks.integer("--reps", args.reps, MIN_REPS, 10 ** 7)
        checks.integer("--seed", args.seed, 0, 2 ** 32 - 1)
        if target.exists() and not target.is_file():
            raise ValueError(f"{str(target)!r}: is a directory; the aggregates are written to a file there")
        board = Path(args.folder) / "leaderboard.md"
        if board.exists() and target.resolve() == own.resolve():
            raise ValueError(f"{str(own)!r} is the leaderboard's, which {board.name} was made from: name another "
                             "file with --out")
        rows = read_rows(args.folder)
        if not any(r.get("status") != "n/a" for r in rows):
            raise ValueError(f"{args.folder!r}: no result rows to aggregate (its results.json, or a leaderboard's "
                             "thesis/ and random/)")
        return files.exit_status(work, f"{target} is as it was")     # a write that fails: 1; Ctrl-C: 130
    except ValueError as exc:
        ap.error(str(exc))


if __name__ == "__main__":
    raise SystemExit(main())
