"""Result files: results.json (everything), results.csv (one row per case × policy) and
results.md (the summary table per env × actuation × policy), each written atomically; and the
checks of what a results.json holds (:func:`check_results`).

    python -m benchmarks.tables results/thesis       # the headline table of a thesis folder again
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from qtoc_envs import checks, files
from qtoc_envs.tasks import TASKS

from .bounds import VERSION, check_bound, check_fields, ratio
from .episode import UNITS
from .scenarios import ACTUATIONS, SUITES

SUMMARY_COLUMNS = ("scenario", "actuation", "policy", "cases", "settled", "t_target median [ms]", "t_target worst [ms]",
                   "t_min band [ms]", "bound kind", "t_min model [ms]", "model kind", "ratio median", "ratio exact median", "overshoot max [%]", "ripple median", "f_sw median [kHz]",
                   "violations", "worst excess [%]", "decision median / p99 [µs]", "RTF")


def atomic_write(path: Path, text: str | bytes, backup: Path | None = None) -> None:
    """Write ``text`` (or bytes) to ``path`` atomically through ``path`` + ``.tmp`` (``backup``:
    the file ``path`` holds now kept there first), an OSError naming the file:
    ``qtoc_envs.files.write_atomic`` with the temporary names of the runner's folders
    (``qtoc_envs.files.beside``), which ``benchmarks.run`` recognises."""
    files.write_atomic(path, text, tmp=files.beside, backup=backup)


#: The tools that write a ``results.csv`` into their ``--out``: (who, what its folder is called,
#: the file that marks a folder as its own). One tool's folder is not another's.
RESULTS_FOLDERS = (("the benchmark", "a benchmark results", "results.json"),
                   ("the robustness run", "a robustness", "robustness.md"),
                   ("the leaderboard", "a leaderboard", "leaderboard.md"))


def check_targets(out: Path, names: tuple[str, ...], who: str) -> None:
    """A ValueError naming the path where ``out`` is another tool's results folder
    (:data:`RESULTS_FOLDERS`: its mark file there; ``who`` would replace its results.csv), or
    where one of the files ``names`` that ``who`` writes into ``out`` (:func:`atomic_write`), or
    its ``.tmp``, is a folder or another non-file: checked before a run whose files are written
    at its end."""
    if who not in [w for w, _, _ in RESULTS_FOLDERS]:
        raise ValueError(f"who: expected one of {[w for w, _, _ in RESULTS_FOLDERS]}, got {who!r}")
    for other, kind, mark in RESULTS_FOLDERS:
        if other != who and (out / mark).exists():
            raise ValueError(f"out: {str(out)!r} is {kind} folder ({mark}): {who} would replace its results.csv; "
                             "use another --out")
    for path in [p for n in names for p in (out / n, files.beside(out / n))]:
        if path.exists() and not path.is_file():
            raise ValueError(f"out: {str(path)!r} is {'a directory' if path.is_dir() else 'not a file'}; {who} "
                             "writes a file there: move it away or use another --out")


#: The longest wall time a run can have taken [s] (a year): a longer one in results.json or in a
#: run's heartbeat is corrupt, not a measurement.
MAX_WALL_S = 365 * 86400.0
#: The fields every result row has (``benchmarks.episode.run_case``), each a text.
ROW_FIELDS = ("key", "env", "actuation", "suite", "case", "policy", "status")
#: The row's other text fields (text or null); every other field holds a finite number, a bool or null.
ROW_TEXT = ("primary", "tripped", "error", "traceback")
STATUSES = ("ok", "n/a", "error")


def wall_times(name: str, value: object) -> list[float]:
    """``value`` as a list of wall times [s], each finite in 0 … :data:`MAX_WALL_S`, else a
    ValueError/TypeError naming ``name``."""
    if not isinstance(value, list):
        raise TypeError(f"{name}: expected a list of wall times [s], got {type(value).__name__} {checks.show(value)}")
    return [checks.real(f"{name}[{i}]", w, 0.0, MAX_WALL_S) for i, w in enumerate(value)]


def check_row(name: str, row: object, key: str) -> dict:
    """``row`` if it is a result row stored under ``key`` (:data:`ROW_FIELDS` texts, its ``key``
    field ``key``, a registered env id, an actuation of ``benchmarks.scenarios.ACTUATIONS``, a
    status of :data:`STATUSES`, a finished row's ``primary`` channel, the other
    fields texts (:data:`ROW_TEXT`) or finite numbers, bools or null, every ``*.band`` positive),
    else a ValueError/TypeError naming ``name`` and the field."""
    for field, v in check_fields(name, row, "a result row", ROW_FIELDS).items():
        where = f"{name}.{field}"
        if field in ROW_FIELDS or field in ROW_TEXT:
            if not isinstance(v, str) and not (v is None and field in ROW_TEXT):
                raise TypeError(f"{where}: expected a text, got {type(v).__name__} {checks.show(v)}")
        elif v is not None and not isinstance(v, bool):
            checks.real(where, v, positive=field.endswith(".band"))
    checks.choice(f"{name}.env", row["env"], tuple(TASKS))
    checks.choice(f"{name}.actuation", row["actuation"], ACTUATIONS)
    checks.choice(f"{name}.status", row["status"], STATUSES)
    if row["key"] != key:
        raise ValueError(f"{name}.key: expected {key!r} (its key in rows), got {row['key']!r}")
    if row["status"] == "ok" and not isinstance(row.get("primary"), str):
        raise TypeError(f"{name}.primary: a finished row names its primary channel, got {row.get('primary')!r}")
    return row


def check_meta(name: str, meta: object) -> dict:
    """``meta`` if it is results.json's meta (each field optional: ``suite``, ``max_time`` [s],
    ``observation``, ``seed``, ``command``, ``wall_s`` and ``sessions_wall_s`` [s]), else a
    ValueError/TypeError naming ``name`` and the field."""
    if not isinstance(meta, dict):
        raise TypeError(f"{name}: expected an object, got {type(meta).__name__}")
    if "suite" in meta:
        checks.choice(f"{name}.suite", meta["suite"], SUITES)
    if meta.get("max_time") is not None:
        checks.real(f"{name}.max_time", meta["max_time"], positive=True)
    if "observation" in meta:
        checks.choice(f"{name}.observation", meta["observation"], ("full", "measured"))
    if "seed" in meta:
        checks.integer(f"{name}.seed", meta["seed"], 0, 2 ** 63 - 1)
    if "command" in meta and not isinstance(meta["command"], str):
        raise TypeError(f"{name}.command: expected a text, got {type(meta['command']).__name__}")
    if meta.get("wall_s") is not None:
        checks.real(f"{name}.wall_s", meta["wall_s"], 0.0, MAX_WALL_S * max(1, len(meta.get("sessions_wall_s") or ())))
    if "sessions_wall_s" in meta:
        wall_times(f"{name}.sessions_wall_s", meta["sessions_wall_s"])
    return meta


def check_results(name: str, data: object) -> dict:
    """``data`` if it is a results.json's content, an object of ``meta`` (:func:`check_meta`),
    ``bounds`` (case key → ``benchmarks.bounds.check_bound``) and ``rows`` (row key →
    :func:`check_row`), each optional; else a ValueError/TypeError naming ``name`` and the field."""
    if not isinstance(data, dict):
        raise TypeError(f"{name}: expected an object with meta, bounds and rows, got {type(data).__name__}")
    unknown = sorted(set(data) - {"meta", "bounds", "rows"})
    if unknown:
        raise ValueError(f"{name}: unknown fields {unknown} (expected meta, bounds and rows)")
    check_meta(f"{name}: meta", data.get("meta", {}))
    for field in ("bounds", "rows"):
        if not isinstance(data.get(field, {}), dict):
            raise TypeError(f"{name}: {field}: expected an object (key → {field[:-1]}), got "
                            f"{type(data[field]).__name__}")
    for key, b in data.get("bounds", {}).items():
        check_bound(f"{name}: bounds[{key!r}]", b, strict=isinstance(b, dict) and b.get("version") == VERSION)
    for key, r in data.get("rows", {}).items():
        check_row(f"{name}: rows[{key!r}]", r, key)
    return data


def read_results(folder: str | Path) -> dict:
    """The checked content of ``folder``'s results.json (:func:`check_results`), or a ValueError
    naming the folder (not one, no results.json) or the file and its field."""
    folder = Path(folder)
    path = folder / "results.json"
    if not folder.is_dir():
        raise ValueError(f"{str(folder)!r}: expected a benchmark output folder (holding results.json), found "
                         f"{'a file' if folder.exists() else 'nothing'}")
    if not path.is_file():
        raise ValueError(f"{str(path)!r}: expected the results file of a benchmark run, found "
                         f"{'a directory' if path.exists() else 'nothing'}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as exc:      # a UnicodeDecodeError is a ValueError
        raise ValueError(f"{str(path)!r}: unreadable ({exc})") from None
    try:
        return check_results(str(path), data)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


def _clean(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _clean(v.item())
    return v


#: Bound fields copied onto each result row (``benchmarks.bounds.Bound``).
BOUND_FIELDS = ("band_kind", "t_min_kind", "t_min_rest", "t_min_band_stpm", "t_min_band_analytic", "t_min_model",
                "t_min_model_upper", "model_kind", "t_min_model_nlp", "solve_s")


def _kind(rs: list[dict], field: str = "band_kind", counts: bool = False) -> str:
    """The kinds of ``field`` in the rows ``rs``; ``counts``: each with its number of rows when
    they are more than one (a pooled random suite: "upper estimate 12/50, …")."""
    kinds = sorted({r.get(field) for r in rs if r.get(field)})
    if not kinds:
        return "—"
    if counts and len(rs) > 1:
        return ", ".join(f"{k} {sum(r.get(field) == k for r in rs)}/{len(rs)}" for k in kinds)
    return ", ".join(kinds)


def joined(rows: dict, bounds_: dict) -> list[dict]:
    """Result rows with their case's bound and ratios, in a stable order."""
    out = []
    for key in sorted(rows):
        r = dict(rows[key])
        case_key = key.rsplit("|", 1)[0]
        b = bounds_.get(case_key, {})
        r["t_min"] = b.get("t_min")
        r["t_min_band"] = b.get("t_min_band")
        r["bound"] = b.get("bound")
        for f in BOUND_FIELDS:
            r[f] = b.get(f)
        t = r.get("t_target")
        t = math.nan if t is None else t
        off = b.get("t_offset", 0.0) or 0.0
        # the headline ratio is band to band; the exact-arrival one is secondary (bounds.py)
        r["ratio"] = ratio(t, r["t_min_band"], off)
        r["ratio_exact"] = ratio(t, r["t_min"], off, r["t_min_band"])
        # against the full drive model's band time (of kind model_kind), where the case has one
        r["ratio_model"] = ratio(t, r.get("t_min_model"), off)
        if b.get("error"):                  # the bound's solve raised (results.md lists it)
            r["bound_error"] = b["error"]
        out.append(r)
    return out


def write_json(path: Path, meta: dict, rows: dict, bounds_: dict, backup: Path | None = None) -> None:
    """results.json: meta, bounds and rows (non-finite floats as null); ``backup`` as in :func:`atomic_write`."""
    data = {"meta": meta, "bounds": bounds_, "rows": {k: {f: _clean(v) for f, v in r.items()} for k, r in rows.items()}}
    atomic_write(path, json.dumps(data, indent=1, sort_keys=True, allow_nan=False), backup)


def write_csv(path: Path, rows: list[dict]) -> None:
    skip = {"traceback"}
    fields: list[str] = []
    for r in rows:
        for f in r:
            if f not in fields and f not in skip:
                fields.append(f)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({f: ("" if _clean(r.get(f)) is None else _clean(r.get(f))) for f in fields})
    atomic_write(path, buf.getvalue())


def _num(rows: list[dict], field: str) -> np.ndarray:
    vals = [r.get(field) for r in rows]
    return np.array([math.nan if v is None else float(v) for v in vals], dtype=float)


def _fmt(x: float, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "never"
    return format(x, spec)


def _median_inf(x: np.ndarray) -> float:
    """Median with NaN read as 'never' (+inf); NaN for no values."""
    if x.size == 0:
        return math.nan
    return float(np.median(np.where(np.isnan(x), np.inf, x)))


def _nanmedian(x: np.ndarray) -> float:
    x = x[~np.isnan(x)]
    return float(np.median(x)) if x.size else math.nan


def _nanmax(x: np.ndarray) -> float:
    x = x[~np.isnan(x)]
    return float(np.max(x)) if x.size else math.nan


def summary_rows(rows: list[dict]) -> dict[str, list[list[str]]]:
    """env id → table rows (strings) per scenario × actuation × policy over the finished cases.

    The thesis suite keeps its scenarios apart (a step and a load step do not share a
    median); the random suite pools its cases.
    """
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("status") != "ok":
            continue
        scenario = r["case"] if r.get("suite") == "thesis" else r.get("suite", "")
        groups.setdefault((r["env"], scenario, r["actuation"], r["policy"]), []).append(r)
    tables: dict[str, list[list[str]]] = {}
    for (env, scenario, act, pol), rs in sorted(groups.items()):
        primary = rs[0]["primary"]
        tt = _num(rs, "t_target")
        with np.errstate(invalid="ignore"):
            rb = np.where(np.isnan(tt) & (_num(rs, "t_min_band") > 0), np.inf, _num(rs, "ratio"))
            rt = np.where(np.isnan(tt) & ~np.isnan(_num(rs, "t_min")) & ~(_num(rs, "t_min_band") == 0), np.inf,
                          _num(rs, "ratio_exact"))
        rb_valid = rb[~np.isnan(rb)]
        rt_valid = rt[~np.isnan(rt)]
        ripple = _num(rs, f"{primary}.ripple")
        viol = _num(rs, "violations")
        dec_med = _nanmedian(_num(rs, "decision_us_median"))
        dec_p99 = _nanmax(_num(rs, "decision_us_p99"))
        unit = UNITS.get(primary, "")
        tables.setdefault(env, []).append([
            scenario, act, f"`{pol}`", str(len(rs)), f"{int(np.sum(~np.isnan(tt)))}/{len(rs)}",
            _fmt(_median_inf(tt) * 1e3, ".4g"),
            _fmt(float(np.max(np.where(np.isnan(tt), np.inf, tt))) * 1e3, ".4g"),
            _fmt(_nanmedian(_num(rs, "t_min_band")) * 1e3, ".4g"), _kind(rs),
            _fmt(_nanmedian(_num(rs, "t_min_model")) * 1e3, ".4g"), _kind(rs, "model_kind", counts=True),
            _fmt(_median_inf(rb_valid) if rb_valid.size else math.nan, ".3f"),
            _fmt(_median_inf(rt_valid) if rt_valid.size else math.nan, ".3f"),
            _fmt(_nanmax(_num(rs, "overshoot_pct")), ".2f"),
            (_fmt(_nanmedian(ripple), ".3g") + (f" {unit}" if unit and not np.all(np.isnan(ripple)) else "")),
            _fmt(_nanmedian(_num(rs, "f_sw")) / 1e3, ".3g"),
            str(int(np.nansum(viol))),
            _fmt(_nanmax(_num(rs, "worst_excess_pct")), ".2g"),
            f"{_fmt(dec_med, '.3g')} / {_fmt(dec_p99, '.3g')}",
            _fmt(_nanmedian(_num(rs, "rtf")), ".3g"),
        ])
    return tables


#: Trivial policies left out of the headline table (they are in the full tables).
TRIVIAL = ("zero", "random")


def headline(rows: list[dict]) -> list[str]:
    """A compact table of the ``step`` scenario: one line per env × actuation × policy
    (the trivial zero/random policies left out), with the time-optimal bounds and ratios:
    ``ratio`` band to band (the headline, with the bound's kind), ``ratio exact`` against exact
    arrival, the abstract model's time to rest in the band; the soft-limit
    violations (samples, worst excess), the MTPA residual (PMSM drives) and whether the run is
    admissible (``benchmarks.admissibility``: no trip, no soft limit exceeded beyond its tolerance)."""
    from .admissibility import reason

    out = ["| env | actuation | policy | t_target [ms] | t_min band [ms] | bound kind | ratio | t_min exact [ms] | "
           "ratio exact | t_min rest [ms] | t_min model [ms] | model kind | overshoot [%] | f_sw [kHz] | "
           "decision median [µs] | violations | worst excess [%] | MTPA residual [A] | admissible |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["env"], r["actuation"], r["policy"])):
        if r.get("status") != "ok" or r.get("case") != "step" or r["policy"] in TRIVIAL:
            continue
        tt = r.get("t_target")
        tt = math.inf if tt is None or (isinstance(tt, float) and math.isnan(tt)) else tt
        tmin = r.get("t_min")
        rb, rt, tb = r.get("ratio"), r.get("ratio_exact"), r.get("t_min_band")
        if math.isinf(tt):
            rt = math.inf if tmin else rt
            rb = math.inf if tb else rb
        why = reason(r) if r.get("worst_excess_pct") is not None else "no limit metrics"
        out.append(f"| {r['env'].split('/')[1]} | {r['actuation']} | `{r['policy']}` | {_fmt(tt * 1e3, '.4g')} | "
                   f"{_fmt(None if tb is None else tb * 1e3, '.4g')} | {r.get('band_kind') or '—'} | "
                   f"{_fmt(rb, '.3f')} | {_fmt(None if tmin is None else tmin * 1e3, '.4g')} | {_fmt(rt, '.3f')} | "
                   f"{_fmt(None if r.get('t_min_rest') is None else r['t_min_rest'] * 1e3, '.4g')} | "
                   f"{_fmt(None if r.get('t_min_model') is None else r['t_min_model'] * 1e3, '.4g')} | "
                   f"{r.get('model_kind') or '—'} | "
                   f"{_fmt(r.get('overshoot_pct'), '.2f')} | "
                   f"{_fmt(None if r.get('f_sw') is None else r['f_sw'] / 1e3, '.3g')} | "
                   f"{_fmt(r.get('decision_us_median'), '.3g')} | {r.get('violations', '—')} | "
                   f"{_fmt(r.get('worst_excess_pct'), '.2g')} | {_fmt(r.get('mtpa_rms'), '.3g')} | "
                   f"{'yes' if why is None else 'no: ' + why} |")
    return out


def markdown(rows: list[dict], meta: dict) -> str:
    """The results.md text: one summary table per env."""
    lines = [f"# Benchmark results: suite `{meta.get('suite')}`", "",
             f"Command: `{meta.get('command', '')}`", "",
             "t_target: first time after which every controlled error stays inside its band "
             "(max(2 % of the step, the task's floor)) to the end of the case; `never` if it does not. "
             "ratio (the headline): t_target / t_min band, the least time after which the model can stay inside the "
             "same band to the end of the case (benchmarks/bounds.py; — where the case has no bound). Its kind: "
             "`certified lower bound` (the env's own model: a ratio below 1 is a bug), `abstract-model bound` "
             "(certified for the task's abstract model; the drive is not that model and can come out slightly "
             "below it), `estimate` (neither). "
             "ratio exact: t_target / t_min, the minimum time in which the abstract model reaches the target "
             "exactly; below 1 for a time-optimal policy, which enters the band before the exact arrival. "
             "t_min rest: the least time at which the abstract model can rest inside the band (not a lower bound). "
             "t_min model: the full drive model's band time with its kind (model kind): PMSMTorque's convex "
             "relaxation (`certified lower bound`), the other drives' multiple-shooting NLP replayed in the env "
             "(`upper estimate`: a trajectory of the env reaches and holds the band then; continuous actuation, "
             "step cases; benchmarks/collocation.py). "
             "Ripple: peak-to-peak of the first controlled "
             "quantity after settling. f_sw: commutations per leg per second (finite drives: switching "
             "states; continuous: centre-aligned PWM duty cycles; abstract finite: input level changes). "
             "Violations: samples beyond the soft limits. Decision: wall time of one `predict` call on "
             "this machine; RTF = h / median decision time.", ""]
    if meta.get("suite") == "thesis":
        lines += ["## The step scenarios (every policy but zero/random)", ""] + headline(rows) + [""]
    by_env = summary_rows(rows)
    bound_src = {}
    for r in rows:
        if r.get("bound"):
            bound_src.setdefault(r["env"], set()).add(r["bound"])
    errors = [f"* `{r['key']}`: {r.get('error', '')}" for r in rows if r.get("status") == "error"]
    errors += [f"* bound of `{k}`: {e}" for k, e in sorted({(r["key"].rsplit("|", 1)[0], r["bound_error"])
                                                           for r in rows if r.get("bound_error")})]
    for env, table in by_env.items():
        lines += [f"## {env}", ""]
        src = ", ".join(sorted(bound_src.get(env, ()))) or "none yet"
        lines += [f"Bound: {src}.", ""]
        lines.append("| " + " | ".join(SUMMARY_COLUMNS) + " |")
        lines.append("|" + "|".join("---" for _ in SUMMARY_COLUMNS) + "|")
        lines += ["| " + " | ".join(r) + " |" for r in table]
        lines.append("")
    if errors:
        lines += ["## Errors", ""]
        lines += errors
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.tables [FOLDER]``: print the headline table of a thesis results
    folder (:func:`headline`); a usage error (exit 2) naming the folder or its file where it holds
    no results or no step-scenario row to show."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.tables",
                                 description="The headline table (the step scenarios) of a benchmark results folder.")
    ap.add_argument("folder", nargs="?", default="results/thesis",
                    help="a benchmark output folder holding results.json (default results/thesis)")
    args = ap.parse_args(argv)
    try:
        data = read_results(args.folder)
    except ValueError as exc:
        ap.error(str(exc))
    lines = headline(joined(data.get("rows", {}), data.get("bounds", {})))
    if len(lines) <= 2:
        ap.error(f"{args.folder!r}: no finished step-scenario row of a policy other than {'/'.join(TRIVIAL)} to "
                 "show (the headline is of the thesis suite; results.md holds every table)")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
