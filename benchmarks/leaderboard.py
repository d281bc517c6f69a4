"""The leaderboard: learned agents against the thesis controllers and the time-optimal bound.

    python -m benchmarks.leaderboard [--zoo agents/zoo | --no-zoo] [--out results/leaderboard]
        [--env ID ...] [--actuation finite|continuous ...] [--cases 50] [--jobs J]
        [--max-time S] [--reps 5000] [--bounds analytic|all] [--backend local|ray] [--address ADDR]
    (= python -m benchmarks.run --suite leaderboard ...; make leaderboard)

For each env and actuation: every run folder found under ``<zoo>/<EnvShort>/<algo>/seed<k>/``
(``agents.run_folder``: ``model.zip``, optional ``vecnormalize.pkl``, ``config.json``,
``evaluations.csv``; the actuation and env kwargs come from ``config.json``, so ``<algo>`` is a
free label that can name the variant where one env has several, e.g. ``ppo_finite``,
``sac_torque``; the seeds of one label form one family), deciding through its exported forward pass (``agents.export``, spec
``export:<folder>``; on the thesis cases also through SB3's ``predict``, spec ``<folder>``,
so both decision times are reported), beside the thesis controllers (``baselines.available(env,
benchmark=True)`` without zero/random) and the bound, on

* the thesis cases (``benchmarks.scenarios``, suite ``thesis``: the step and the load step), and
* ``--cases`` (default 50) random cases with seeds ``TEST_SEED, TEST_SEED + 1, …`` (suite
  ``random``), disjoint from every training and validation seed.

Seeds, in one place:

==========================  ======================================================================
training                    a run's ``config.json`` ``seed`` k: its vector env's sub-env i is reset
                            first with seed k + i (i < ``n_envs``); later resets draw from those
                            sub-envs' own generators
validation                  ``agents.evaluation.VALIDATION_SEED`` + j (the ``seed<k>`` case names of
                            ``evaluations.csv``), chosen the best model
benchmark ``random`` suite  0, 1, … (``python -m benchmarks.run --suite random``)
leaderboard test cases      :data:`TEST_SEED` + j, j < ``--cases`` (at most :data:`MAX_CASES`)
==========================  ======================================================================

:func:`check_seeds` refuses a zoo run whose training or validation seeds meet the test seeds.

Output in ``--out``: ``thesis/`` and ``random/`` (``benchmarks.run`` folders: resumable; a
second run skips the finished cases), ``results.csv`` (one row per policy × case, as the
benchmark writes, both suites), ``aggregate.csv`` and ``leaderboard.md`` (``benchmarks.aggregate``
per env × actuation × scope × family; admissible entries first, ``benchmarks.admissibility``),
and the learning curves ``curves/<Env>.png`` (``benchmarks.learning_curves``). An env and
actuation without zoo agents is run with the thesis controllers alone, and its table says so;
a ``--zoo`` that is not a folder, or holds no run for any selected env and actuation, is an
error (``--no-zoo`` runs the thesis controllers alone), and so is a run folder whose
``config.json`` or ``evaluations.csv`` cannot be read or has a field of the wrong type or value.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import admissibility
from .policies import EXPORT_PREFIX as EXPORT
from .scenarios import ACTUATIONS, MAX_CASES, resolve_env

#: The first seed of the leaderboard's random test cases.
TEST_SEED = 1_000_000
DEFAULT_CASES = 50
TRIVIAL = ("zero", "random")


@dataclass(frozen=True)
class ZooRun:
    """One trained agent of the zoo."""

    path: Path
    env_id: str
    actuation: str
    algo: str
    seed: int
    training_seeds: range
    validation_seeds: frozenset[int]


#: Training seeds at most (NumPy's and SB3's seeding takes 0 … 2³² − 1).
MAX_SEED = 2 ** 32 - 1
#: Bootstrap replications at most (``--reps``): a million pin the 95 % interval's ends far below
#: the figures' last digit; more only cost time (``benchmarks.aggregate`` takes at least 10).
MAX_REPS = 1_000_000
ZOO_LAYOUT = "<Env>/<algo>/seed<k>/"
#: The files the leaderboard writes into ``--out`` (beside its ``thesis/``, ``random/`` and ``curves/``).
FILES = ("results.csv", "aggregate.csv", "leaderboard.md")


def _validation_seeds(folder: Path) -> frozenset[int]:
    ev = folder / "evaluations.csv"
    if not ev.is_file():
        return frozenset()
    from .learning_curves import read_evaluations

    return frozenset(int(c[4:]) for per in read_evaluations(ev).values() for c in per)


def zoo_folder(zoo: str | Path) -> Path:
    """``zoo`` as a folder that exists, or a ValueError naming ``zoo`` (a file, a typo)."""
    path = Path(zoo)
    if not path.is_dir():
        raise ValueError(f"zoo: expected a folder of run folders {ZOO_LAYOUT}, got {str(path)!r} "
                         f"({'a file' if path.exists() else 'no such folder'})")
    return path


def require_runs(runs: list[ZooRun], zoo: str | Path, selection: str = "") -> list[ZooRun]:
    """``runs``, or a ValueError naming ``zoo`` when there are none (``selection``: what was asked for)."""
    if not runs:
        raise ValueError(f"zoo: {str(zoo)!r} holds no run folder {ZOO_LAYOUT}{selection}")
    return runs


def read_config(path: Path) -> dict[str, Any]:
    """A run folder's ``config.json`` as a dict, or a ValueError naming the file (unreadable, not
    JSON, not a JSON object)."""
    try:
        cfg = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it: {getattr(exc, 'strerror', None) or exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: expected a JSON object {{\"env_id\": …, \"env_kwargs\": …, …}}, "
                         f"got a {type(cfg).__name__}")
    return cfg


def _zoo_run(folder: Path, zoo: Path) -> ZooRun:
    """The :class:`ZooRun` of ``folder`` from its ``config.json`` (module docstring), every field
    it uses checked: a ValueError or TypeError naming the file and the field."""
    from agents.envs import kwarg_defaults
    from agents.run_folder import read_run_config
    from qtoc_envs import checks
    from qtoc_envs.vector import MAX_NUM_ENVS

    path = folder / "config.json"
    cfg = read_run_config(path)                 # env_id, env_kwargs and algo checked there
    missing = [k for k in ("seed", "n_envs") if k not in cfg]
    if missing:
        raise ValueError(f"{path}: missing {missing} (agents.train writes them)")
    env_id, kwargs = cfg["env_id"], cfg["env_kwargs"]
    short = env_id.split("/")[-1].split("-")[0]
    if short != folder.parent.parent.name:
        raise ValueError(f"zoo: {folder} holds a run of {env_id}; expected it under {zoo / short}")
    act = checks.choice(f"{path}: env_kwargs.actuation", kwargs.get("actuation", kwarg_defaults()["actuation"]),
                        ACTUATIONS)
    seed = checks.integer(f"{path}: seed", cfg["seed"], 0, MAX_SEED)
    n_envs = checks.integer(f"{path}: n_envs", cfg["n_envs"], 1, MAX_NUM_ENVS)
    return ZooRun(folder, env_id, act, cfg["algo"], seed, range(seed, seed + n_envs),
                  _validation_seeds(folder))


def zoo_runs(zoo: str | Path, envs: list[str] | None = None, actuations: list[str] | None = None) -> list[ZooRun]:
    """The run folders ``<zoo>/<EnvShort>/<algo>/seed<k>/`` for the selected envs and actuations.

    Every run folder's ``config.json`` and ``evaluations.csv`` is read and checked, also those of
    the envs and actuations not selected (a broken zoo is reported, not half read).

    Raises:
        ValueError: ``zoo`` is not a folder; a folder that is not a run folder, or whose config
            names another env than its place in the zoo; a ``config.json`` or ``evaluations.csv``
            that cannot be read or has a field of the wrong type or value (the message names the
            file and the field: env_id, env_kwargs and its actuation, algo, the training seed
            ≥ 0 and n_envs ≥ 1, whose seeds :func:`check_seeds` checks).
    """
    from agents.run_folder import is_run_folder

    zoo = zoo_folder(zoo)
    wanted = None if not envs else {resolve_env(e) for e in envs}
    out = []
    for folder in sorted(zoo.glob("*/*/seed*")):
        if not folder.is_dir():
            raise ValueError(f"zoo: {folder} is a file where the zoo keeps run folders <Env>/<algo>/seed<k>/")
        if not is_run_folder(folder) or not (folder / "config.json").is_file():
            raise ValueError(f"zoo: {folder} is not a run folder (no config.json / model)")
        try:
            run = _zoo_run(folder, zoo)
        except TypeError as exc:            # a file's field of the wrong type: a bad value of the file
            raise ValueError(str(exc)) from None
        if folder.name != f"seed{run.seed}":
            raise ValueError(f"zoo: {folder}: its config.json says seed {run.seed}; the folder must be "
                             f"seed{run.seed} (one seed a folder, named for it)")
        if (wanted is None or run.env_id in wanted) and (not actuations or run.actuation in actuations):
            out.append(run)
    return out


def check_seeds(runs: list[ZooRun], n_cases: int) -> None:
    """Raise ValueError if any run's training or validation seeds meet the test seeds."""
    test = range(TEST_SEED, TEST_SEED + n_cases)
    for r in runs:
        hit = [s for s in r.training_seeds if s in test] + sorted(s for s in r.validation_seeds if s in test)
        if hit:
            raise ValueError(f"zoo run {r.path}: training/validation seeds {hit[:5]} are leaderboard test seeds "
                             f"({test.start}–{test.stop - 1}); retrain with other seeds")


def _thesis_controllers(env_ids: list[str], actuations: list[str]) -> list[str]:
    import gymnasium as gym

    import baselines

    names: list[str] = []
    for env_id in env_ids:
        for act in actuations:
            env = gym.make(env_id, actuation=act)
            names += [n for n in baselines.available(env, benchmark=True) if n not in TRIVIAL and n not in names]
            env.close()
    return names


def family_label(family: str) -> str:
    """``export:agents/zoo/PMSMTorque/ppo`` → ``ppo (zoo)``; a zoo run on SB3 predict →
    ``ppo (zoo, SB3 predict)``; a thesis controller → ``cs_mpc (thesis)``."""
    exported = family.startswith(EXPORT)
    path = family[len(EXPORT):] if exported else family
    if "/" in path:
        return f"{Path(path).name} (zoo{'' if exported else ', SB3 predict'})"
    return f"{path} (thesis)"


def _fmt(x: float, spec: str) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "never"
    return format(x, spec)


def _ci(a: dict, key: str, spec: str = ".3f") -> str:
    return f"{_fmt(a[key], spec)} [{_fmt(a[key + '_lo'], spec)}, {_fmt(a[key + '_hi'], spec)}]"


def _model_ratio(a: dict) -> str:
    """``median (least)`` of t_target / t_min model over the cases with a full-model bound, with
    their count where some cases have none; "—" where none has one."""
    n = a.get("ratio_model_cases", 0)
    if not n:
        return "—"
    part = "" if n == a["cases"] else f", {n} of {a['cases']} cases"
    return f"{_fmt(a['ratio_model_median'], '.3f')} ({_fmt(a['ratio_model_least'], '.3f')}{part})"


COLUMNS = ("rank", "policy", "scope", "runs × cases", "admissible", "settled [95 % CI]", "ratio median [95 % CI]",
           "ratio IQM [95 % CI]", "ratio worst", "ratio model median (least)", "violations (runs)",
           "worst excess [%]", "MTPA residual [A]", "decision median [µs]", "RTF", "inadmissible")


def markdown(aggs: list[dict], runs: list[ZooRun], env_acts: list[tuple[str, str]], meta: dict,
             bound_sources: dict[tuple[str, str], set[str]], rows: list[dict] | None = None) -> str:
    """The leaderboard tables, one per env × actuation."""
    lines = ["# Leaderboard: learned agents, thesis controllers and the time-optimal bound", "",
             f"Command: `{meta['command']}`", "",
             f"Cases: the thesis scenarios and {meta['cases']} random cases per env and actuation (seeds "
             f"{TEST_SEED}–{TEST_SEED + meta['cases'] - 1}, disjoint from every training and validation seed). "
             "ratio = t_target / t_min band (1 = the time-optimal bound, `benchmarks.bounds`); an inadmissible run "
             "(a trip, or a soft limit exceeded beyond the tolerance of `benchmarks.admissibility`: on the drives "
             f"{admissibility.EXCESS_TOLERANCE_PCT['continuous']:g} % continuous, "
             f"{admissibility.EXCESS_TOLERANCE_PCT['finite']:g} % finite; on the abstract systems rounding only, "
             f"{admissibility.EXACT_TOLERANCE_PCT:g} %) or an unsettled one counts as never. Median and IQM are rliable's "
             "(median over cases of the mean over seeds; 25 % trimmed mean over seeds × cases) with 95 % "
             "stratified-bootstrap intervals; entries admissible on every run × case rank first. Zoo agents "
             "decide through their exported forward pass (`agents.export`); on the thesis step the same agents "
             "through SB3's `predict` are listed too (`SB3 predict`), for the decision time.", "",
             f"## Summary ({meta['cases']} random cases per env and actuation)", "",
             "Per env × actuation the best-ranked thesis controller and the best-ranked learned agent family "
             "(all seeds pooled); settled = settled and admissible; t_target median over runs × cases, an "
             "unsettled or inadmissible run counting as never; agent ÷ controller: each agent run's t_target "
             "over the controller's on the same case (cases the controller settles), the median over runs × "
             "cases; the last column is the leaderboard target (a learned agent settling on ≥ 90 % of the "
             "random cases).", "",
             summary(aggs, env_acts, rows), ""]
    by_key: dict[tuple[str, str], list[dict]] = {}
    for a in aggs:
        by_key.setdefault((a["env"], a["actuation"]), []).append(a)
    for env_id, act in env_acts:
        lines += [f"## {env_id.split('/')[1]} ({act})", ""]
        zoo_here = [r for r in runs if r.env_id == env_id and r.actuation == act]
        if not zoo_here:
            lines += [f"No trained agents in the zoo for {env_id} with {act} actuation: thesis controllers only.",
                      ""]
        else:
            names = sorted({r.path.parent.name for r in zoo_here})
            lines += [f"Zoo: {', '.join(f'{a} ({sum(r.path.parent.name == a for r in zoo_here)} seeds)' for a in names)}.",
                      ""]
        src = ", ".join(sorted(bound_sources.get((env_id, act), ()))) or "none (no bound for these cases)"
        lines += [f"Bound: {src}.", ""]
        kinds = sorted({k for a in by_key.get((env_id, act), []) for k in a.get("model_kinds", "").split("; ") if k})
        if kinds:
            lines += [f"Full-model bound (ratio model = t_target / t_min model): {', '.join(kinds)}.", ""]
        rows = by_key.get((env_id, act), [])
        if not rows:
            lines += ["No finished runs yet.", ""]
            continue
        lines.append("| " + " | ".join(COLUMNS) + " |")
        lines.append("|" + "|".join("---" for _ in COLUMNS) + "|")
        for a in rows:
            lines.append("| " + " | ".join([
                str(a["rank"]), family_label(a["family"]), a["scope"], f"{a['runs']} × {a['cases']}",
                f"{100 * a['admissible']:.0f} %", _ci(a, "settled", ".2f"), _ci(a, "ratio_median"), _ci(a, "ratio_iqm"),
                _fmt(a["ratio_worst"], ".3f"), _model_ratio(a), f"{a['violations']} ({a['runs_with_violations']})",
                _fmt(a["worst_excess_pct"], ".2g"), _fmt(a["mtpa_rms"], ".3g"), _fmt(a["decision_us_median"], ".3g"),
                _fmt(a["rtf"], ".3g"), a["inadmissible"] or "—"]) + " |")
        lines.append("")
    return "\n".join(lines)


SUMMARY_COLUMNS = ("env", "actuation", "thesis controller (best)", "settled", "ratio median", "t_target median [ms]",
                   "learned agent (best)", "seeds", "settled [95 % CI]", "ratio median [95 % CI]",
                   "t_target median [ms]", "agent ÷ controller t_target, median over cases", "≥ 90 % settled")


def _is_zoo(family: str) -> bool:
    return family.startswith(EXPORT)


def summary(aggs: list[dict], env_acts: list[tuple[str, str]], rows: list[dict] | None = None,
            scope_name: str = "random") -> str:
    """One line per env × actuation on the ``scope_name`` cases: the best-ranked thesis controller
    beside the best-ranked learned family (exported zoo agents), with the settled-and-admissible
    share, the headline ratio's median, the median t_target (an unsettled or inadmissible run counts
    as never) and, from ``rows`` (the joined result rows; without them "—"), the median over runs ×
    cases of the agent's t_target over the controller's on the same case
    (:func:`benchmarks.aggregate.relative_t_target`: an unsettled or inadmissible agent run reads
    never); "≥ 90 % settled" is the leaderboard target for the agent (yes / no / no agent)."""
    from .aggregate import relative_t_target, scope
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "|".join("---" for _ in SUMMARY_COLUMNS) + "|"]
    for env_id, act in env_acts:
        here = sorted((a for a in aggs if a["env"] == env_id and a["actuation"] == act and a["scope"] == scope_name),
                      key=lambda a: a["rank"])
        ctrl = next((a for a in here if not _is_zoo(a["family"]) and "/" not in a["family"]), None)
        agent = next((a for a in here if _is_zoo(a["family"])), None)
        if ctrl is None and agent is None:
            continue
        cells = [env_id.split("/")[1].removesuffix("-v0"), act]
        if ctrl is None:
            cells += ["—"] * 4
        else:
            cells += [f"`{ctrl['family']}`", f"{100 * ctrl['settled']:.0f} %", _fmt(ctrl["ratio_median"], ".3f"),
                      _fmt(1e3 * ctrl["t_target_median"], ".4g")]
        if agent is None:
            cells += ["none in the zoo"] + ["—"] * 5 + ["no agent"]
        else:
            rel = math.nan
            if ctrl is not None and rows is not None:
                here_rows = [r for r in rows if r["env"] == env_id and r["actuation"] == act
                             and scope(r) == scope_name and r.get("status") != "n/a"]
                vals = relative_t_target(here_rows, agent["family"], ctrl["family"])
                rel = float(np.median(vals)) if vals else math.nan
            cells += [family_label(agent["family"]), str(agent["runs"]),
                      f"{100 * agent['settled']:.0f} % [{100 * agent['settled_lo']:.0f}, {100 * agent['settled_hi']:.0f}]",
                      _ci(agent, "ratio_median"), _fmt(1e3 * agent["t_target_median"], ".4g"), _fmt(rel, ".3f"),
                      "yes" if agent["settled"] >= 0.9 else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def run_leaderboard(zoo: str | Path | None = "agents/zoo", out: str | Path = "results/leaderboard", *,
                    envs: list[str] | None = None, actuations: list[str] | None = None,
                    n_cases: int = DEFAULT_CASES, jobs: int = 1, max_time: float | None = None,
                    reps: int | None = None, bounds: str | None = None, curves: bool = True,
                    command: str = "", backend: str = "local", address: str | None = None) -> dict:
    """Run the leaderboard into ``out`` (module docstring); returns {"aggregates", "runs", "files"}.

    ``zoo``: the folder of run folders; ``None``: no zoo, the thesis controllers alone.
    ``n_cases``: random test cases per env and actuation (1 … :data:`MAX_CASES`); ``reps``:
    bootstrap replications (10 … :data:`MAX_REPS`; None: ``benchmarks.aggregate``'s default);
    ``max_time``: cap of every case [s].
    ``backend``, ``address``: where the cases run (``benchmarks.run.run_suite``: ``"local"``, or
    ``"ray"`` on the Ray cluster at ``address``).

    Raises:
        ValueError, TypeError: an argument out of its range, before any case runs (the message
            names it); a ``zoo`` that is not a folder or holds no run folder for the selected
            envs and actuations, or a broken one (:func:`zoo_runs`).
    """
    from . import aggregate as ag
    from .run import check_jobs, run_suite, unique
    from .tables import atomic_write, check_targets, joined, write_csv
    from qtoc_envs import checks
    from qtoc_envs.tasks import TASKS

    checks.integer("cases", n_cases, 1, MAX_CASES)
    check_jobs(jobs)
    if reps is not None:
        checks.integer("reps", reps, 10, MAX_REPS)
    env_ids = list(TASKS) if not envs else unique([resolve_env(e) for e in envs])      # repeats run once
    acts = unique(list(actuations or ACTUATIONS))
    runs = [] if zoo is None else require_runs(zoo_runs(zoo, env_ids, acts), zoo, f" for {env_ids} with "
                                               f"{' or '.join(acts)} actuation (--no-zoo: the thesis controllers alone)")
    check_seeds(runs, n_cases)
    if curves and runs:
        from .learning_curves import check_out

        check_out(checks.folder_place("out", out) / "curves")   # drawn after every case: checked before the first
    out = checks.output_folder("out", out)
    check_targets(out, FILES, "the leaderboard")                 # written after every case
    controllers = _thesis_controllers(env_ids, acts)
    exported = [EXPORT + str(r.path) for r in runs]
    sb3 = [str(r.path) for r in runs]
    agents = "no zoo" if zoo is None else f"{len(runs)} zoo agents under {zoo}"
    print(f"leaderboard: {agents}, thesis controllers {controllers}", file=sys.stderr)
    # one Ray session for both suites (run_suite joins it rather than starting its own)
    if backend == "ray":
        from .ray_backend import session
    with session(address) if backend == "ray" else contextlib.nullcontext():
        stores = {
            "thesis": run_suite("thesis", envs=env_ids, policy_specs=controllers + exported + sb3, actuations=acts,
                                out=out / "thesis", jobs=jobs, max_time=max_time, plots=False, command=command,
                                bounds=bounds, backend=backend, address=address),
            "random": run_suite("random", envs=env_ids, policy_specs=controllers + exported, actuations=acts,
                                out=out / "random", n_cases=n_cases, seed=TEST_SEED, jobs=jobs, max_time=max_time,
                                plots=False, command=command, bounds=bounds, backend=backend, address=address),
        }
    # the learning curves need the zoo alone: drawn in a worker while this process aggregates
    with contextlib.ExitStack() as stack:
        curves_job = None
        if curves and runs:
            from .learning_curves import plot_all
            from .workers import worker_pool

            curves_job = stack.enter_context(worker_pool(1)).submit(plot_all, zoo, out / "curves")
        rows = []
        for st in stores.values():
            rows += joined(st.rows, st.bounds)
        # a zoo run listed on SB3 predict runs on the thesis cases only (decision time, not ranking)
        write_csv(out / "results.csv", rows)
        aggs = ag.aggregate(rows, **({} if reps is None else {"reps": reps}))
        ag.write_csv(out / "aggregate.csv", aggs)
        bound_sources: dict[tuple[str, str], set[str]] = {}
        for r in rows:
            if r.get("bound"):
                bound_sources.setdefault((r["env"], r["actuation"]), set()).add(r["bound"])
        meta = {"command": command, "cases": n_cases}
        atomic_write(out / "leaderboard.md", markdown(aggs, runs, [(e, a) for e in env_ids for a in acts], meta,
                                                      bound_sources, rows))
        files = [out / name for name in FILES]
        if curves_job is not None:
            files += curves_job.result()
    return {"aggregates": aggs, "runs": runs, "files": files}


def main(argv: list[str] | None = None) -> int:
    from .run import BACKENDS, guarded

    ap = argparse.ArgumentParser(prog="python -m benchmarks.leaderboard", description=__doc__.split("\n\n")[0])
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--zoo", default="agents/zoo", help="folder of run folders <Env>/<algo>/seed<k>/ (default "
                       "agents/zoo); it must hold a run for the selected envs and actuations")
    which.add_argument("--no-zoo", action="store_true", help="no zoo: the thesis controllers alone")
    ap.add_argument("--out", default="results/leaderboard")
    ap.add_argument("--env", nargs="+", help="env ids (PMSMSpeed, …); default all")
    ap.add_argument("--actuation", nargs="+", choices=ACTUATIONS, help="default both")
    ap.add_argument("--cases", type=int, default=DEFAULT_CASES, help="random test cases per env and actuation")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--max-time", type=float, default=None, help="cap every case at this many seconds")
    ap.add_argument("--reps", type=int, default=None, help=f"bootstrap replications, 10 … {MAX_REPS} (default "
                    "benchmarks.aggregate.DEFAULT_REPS)")
    ap.add_argument("--bounds", choices=("all", "analytic"), default=None,
                    help="time-optimal bounds (default: all on the thesis cases, analytic on the random ones)")
    ap.add_argument("--no-curves", action="store_true", help="skip the learning-curve figures")
    ap.add_argument("--backend", choices=BACKENDS, default="local",
                    help="local: --jobs processes; ray: every case a Ray task (benchmarks.ray_backend)")
    ap.add_argument("--address", default=None, help="Ray cluster for --backend ray (auto, HOST:PORT, ray://HOST:10001)")
    args = ap.parse_args(argv)
    command = "python -m benchmarks.leaderboard " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))

    rc, res = guarded(lambda: run_leaderboard(
        None if args.no_zoo else args.zoo, args.out, envs=args.env, actuations=args.actuation, n_cases=args.cases, jobs=args.jobs,
        max_time=args.max_time, reps=args.reps, bounds=args.bounds, curves=not args.no_curves,
        command=command.strip(), backend=args.backend, address=args.address), args.out)
    if rc:
        return rc
    print((Path(args.out) / "leaderboard.md").read_text())
    print("\n".join(f"wrote {f}" for f in res["files"]), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
