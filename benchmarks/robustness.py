"""Robustness to model error: each thesis controller with a wrong model of its plant.

The plant keeps the thesis parameters; the controller is built with
``baselines.make(name, env, model=…)`` on a parameter set with one parameter scaled by
0.8 or 1.2 (the model believes it 20 % smaller or larger than it is). Each run is the
controller's thesis step (``benchmarks.scenarios``, suite "thesis", scenario "step") through
the benchmark's own episode (:func:`benchmarks.episode.run_policy`), so t_target, overshoot
and limit violations are the benchmark's metrics.

Parameters scaled: every plant parameter of the family's dataclass except the env's settings
(``qtoc_envs.physics.params.ENV_SETTINGS``) and the pole-pair count; the two-mass motor's
electrical parameters as ``motor.NAME``. The IM's inductances are scaled as the machine's
parts: ``L_m`` with the leakage inductances held (``L_s``, ``L_r`` move with it), and the
stator and rotor leakages ``L_ls = L_s − L_m``, ``L_lr = L_r − L_m`` with ``L_m`` held (a 20 %
error on the whole ``L_s`` at fixed ``L_m`` would put ``L_s`` below ``L_m``).

Usage::

    python -m benchmarks.robustness [--env PMSMSpeed …] [--factors 0.8 1.2] [--jobs 2]
                                    [--out results/robustness]

writes ``results.csv`` (one row per env × actuation × controller × mismatch) and
``robustness.md`` (the table) into ``--out``. Each factor is in :data:`FACTOR_RANGE`; t_target_ms
[ms] is empty where the run does not settle (or trips), and t_target_ratio where either it or
the exact-model run does not: no NaN or inf is written, the convention of ``benchmarks.run``'s
``results.csv`` (a non-finite value is an empty cell); error rows have the metrics empty too.

Drawn plants instead (``params_range``)::

    python -m benchmarks.robustness --params-range J_m=0.8,1.2 psi_m=0.8,1.2 [--draws 8] …

runs each controller's thesis step on ``--draws`` plants drawn by the env's ``params_range``
(the reset seeds 0, 1, …: one plant per seed), each twice: with the nominal model (the
default of ``baselines.make``: the thesis parameters) and with the draw as its model. It writes
``draws.csv`` (one row per env × actuation × controller × draw × model, the drawn values
included; t_target_ms empty where the run does not settle) and ``draws.md`` (per controller:
t_target of the nominal over the matched model, median and worst over the draws, the draws that
never settle, the largest overshoot; "—" where no draw gives the figure). ``--draws`` is at
most :data:`MAX_DRAWS`.

The arguments are checked before any run (a usage error, exit status 2, naming the argument):
``--env`` a registered env, ``--jobs`` in 1 … ``benchmarks.run.MAX_JOBS``, ``--out`` a folder
that can be made with no folder in the place of a file it gets (:data:`OUTPUTS`, or their
``.tmp``), ``--factors`` (scaled models only) and ``--draws`` (``--params-range`` only). The two
files are written at the end, each atomically (``tables.atomic_write``); one that cannot be
written (a full disk) is an error naming it (exit 1), and Ctrl-C stops the runs (the workers
with them, ``benchmarks.workers``) with nothing written (exit 130). Finished runs are not kept.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs.physics import params as P

from qtoc_envs import files

from .episode import run_policy
from .scenarios import cases, resolve_env
from .tables import _clean, _fmt, atomic_write, check_targets

ENVS = ("qtoc/PMSMSpeed-v0", "qtoc/PMSMPosition-v0", "qtoc/TwoMassTorsion-v0", "qtoc/IMSpeed-v0")
FACTORS = (0.8, 1.2)
#: The model-error factors accepted: a model 10× too small or too large is far past any
#: identification error; beyond it the controllers' designs under- or overflow (1e-300 did).
FACTOR_RANGE = (0.1, 10.0)
#: Plants drawn per controller at most (each draw is two thesis-step runs per controller).
MAX_DRAWS = 10_000
#: Policies of the benchmark set that are not controllers.
NOT_CONTROLLERS = ("zero", "random")
#: The files written into ``--out``: (csv, markdown) of the scaled models and of the drawn plants.
OUTPUTS = {"scaled": ("results.csv", "robustness.md"), "drawn": ("draws.csv", "draws.md")}
COLUMNS = ("env", "actuation", "policy", "mismatch", "factor", "status", "settled", "t_target_ms",
           "t_target_ratio", "overshoot_pct", "violations", "worst_excess_pct", "tripped", "error")


#: The IM's leakage inductances, as mismatch names (see the module docstring).
IM_LEAKAGES = {"L_ls": "L_s", "L_lr": "L_r"}


def mismatch_names(params: Any) -> list[str]:
    """The parameters of ``params`` that :func:`scaled_model` scales (nested as ``motor.NAME``)."""
    if isinstance(params, P.IMParams):
        return ["r_s", "r_r", "L_ls", "L_lr", "L_m", "J_m"]
    out = []
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            out += [f"{f.name}.{n}" for n in mismatch_names(value) if n != "J_m"]
        elif f.name not in P.ENV_SETTINGS and f.name != "p":
            out.append(f.name)
    return out


def scaled_model(params: Any, name: str, factor: float) -> Any:
    """``params`` with parameter ``name`` (``motor.L_q`` for a nested one) times ``factor``."""
    head, _, tail = name.partition(".")
    if tail:
        inner = scaled_model(getattr(params, head), tail, factor)
        return P.with_overrides(params, {head: inner})
    if isinstance(params, P.IMParams) and head in IM_LEAKAGES:   # a leakage, L_m held
        total = IM_LEAKAGES[head]
        return P.with_overrides(params, {total: params.L_m + factor * (getattr(params, total) - params.L_m)})
    value = getattr(params, head)
    over = {head: value * factor}
    if isinstance(params, P.IMParams) and head == "L_m":        # the leakage inductances held
        delta = value * (factor - 1.0)
        over.update(L_s=params.L_s + delta, L_r=params.L_r + delta)
    return P.with_overrides(params, over)


def _step_cases(env_ids) -> list:
    return [c for c in cases("thesis", list(env_ids)) if c.scenario == "step"]


def jobs(env_ids=ENVS, factors=FACTORS) -> list[tuple]:
    """(case, policy, mismatch name or "", factor) for every controller and mismatch."""
    out = []
    for case in _step_cases(env_ids):
        env = gym.make(case.env_id, actuation=case.actuation)
        names = [n for n in baselines.available(env, benchmark=True) if n not in NOT_CONTROLLERS]
        for name in names:
            out.append((case, name, "", 1.0))
            out += [(case, name, m, f) for m in mismatch_names(env.unwrapped.params) for f in factors]
        env.close()
    return out


def run_one(job: tuple) -> dict:
    """One controller's thesis step with one mismatch; a row of :data:`COLUMNS` (without the ratio)."""
    case, name, mismatch, factor = job
    row = {"env": case.env_id.split("/")[1], "actuation": case.actuation, "policy": name,
           "mismatch": mismatch or "none", "factor": factor}
    try:
        env = gym.make(case.env_id, actuation=case.actuation)
        model = scaled_model(env.unwrapped.params, mismatch, factor) if mismatch else None
        r = run_policy(case, baselines.make(name, env, model=model))
        env.close()
    except (ValueError, TypeError) as exc:
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(status="ok", settled=bool(r["settled"]), t_target_ms=1e3 * r["t_target"],
               overshoot_pct=r["overshoot_pct"], violations=r["violations"],
               worst_excess_pct=r["worst_excess_pct"], tripped=r["tripped"] or "")
    return row


def with_ratios(rows: list[dict]) -> list[dict]:
    """``t_target_ratio``: t_target over the same controller's with its exact model."""
    nominal = {(r["env"], r["actuation"], r["policy"]): r.get("t_target_ms") for r in rows
               if r["mismatch"] == "none"}
    for r in rows:
        t0, t = nominal.get((r["env"], r["actuation"], r["policy"])), r.get("t_target_ms")
        r["t_target_ratio"] = (t / t0 if t is not None and t0 and math.isfinite(t) and math.isfinite(t0)
                               else math.nan)
    return rows


def _cell(r: dict) -> str:
    if r["status"] != "ok":
        return "error"
    if r["tripped"]:
        return f"trip ({r['tripped']})"
    if not r["settled"]:
        return "never"
    ratio = r["t_target_ratio"]       # NaN: the exact-model run does not settle
    text = f"{ratio:.2f}" if math.isfinite(ratio) else f"{r['t_target_ms']:.4g} ms (exact model: never)"
    if r["overshoot_pct"] is not None and r["overshoot_pct"] >= 1.0:
        text += f" ({r['overshoot_pct']:.0f} %)"
    if r["violations"]:
        text += f" [{r['violations']} v]"
    return text


def markdown(rows: list[dict], factors=FACTORS) -> str:
    """One table per env: a row per (actuation, controller), a column per mismatch × factor;
    each cell t_target over the exact-model t_target, (overshoot ≥ 1 %), [limit violations]."""
    out = []
    for env in dict.fromkeys(r["env"] for r in rows):
        mine = [r for r in rows if r["env"] == env]
        names = list(dict.fromkeys(r["mismatch"] for r in mine if r["mismatch"] != "none"))
        head = ["actuation", "controller", "t_target (exact model)"] + [f"{n} ×{f:g}" for n in names for f in factors]
        out += [f"### {env}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for act, pol in dict.fromkeys((r["actuation"], r["policy"]) for r in mine):
            cell = {(r["mismatch"], r["factor"]): r for r in mine if (r["actuation"], r["policy"]) == (act, pol)}
            nom = cell[("none", 1.0)]
            t0 = (f"{nom['t_target_ms']:.4g} ms" + (f" [{nom['violations']} v]" if nom["violations"] else "")
                  if nom["status"] == "ok" and nom["settled"] and not nom["tripped"] else _cell(nom))
            out.append("| " + " | ".join([act, pol, t0] + [_cell(cell[(n, f)]) for n in names for f in factors])
                       + " |")
        out.append("")
    return "\n".join(out)


DRAW_COLUMNS = ("env", "actuation", "policy", "draw", "model", "params", "status", "settled", "t_target_ms",
                "overshoot_pct", "violations", "tripped", "error")


def draw_jobs(env_ids, spec: dict, draws: int) -> list[tuple]:
    """(case at reset seed k, policy, spec, model kind) for every controller, draw k and model."""
    out = []
    for case in _step_cases(env_ids):
        env = gym.make(case.env_id, actuation=case.actuation)
        names = [n for n in baselines.available(env, benchmark=True) if n not in NOT_CONTROLLERS]
        env.close()
        out += [(dataclasses.replace(case, seed=k), name, spec, model) for name in names for k in range(draws)
                for model in ("nominal", "matched")]
    return out


def run_draw(job: tuple) -> dict:
    """One controller's thesis step on the plant that ``params_range=spec`` draws at the case's
    reset seed, with the nominal model or with the draw as its model; a row of :data:`DRAW_COLUMNS`."""
    case, name, spec, model = job
    row = {"env": case.env_id.split("/")[1], "actuation": case.actuation, "policy": name, "draw": case.seed,
           "model": model}
    try:
        env = gym.make(case.env_id, actuation=case.actuation, params_range=spec)
        info = env.reset(**case.reset_kwargs())[1]          # the episode's draw (run_policy resets alike)
        row["params"] = " ".join(f"{k}={v:.6g}" for k, v in info["params"].items())
        policy = baselines.make(name, env, model=env.unwrapped.episode_params if model == "matched" else None)
        r = run_policy(case, policy, env_kwargs={"params_range": spec})
        env.close()
    except (ValueError, TypeError) as exc:
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
        return row
    row.update(status="ok", settled=bool(r["settled"]) and not r["tripped"], t_target_ms=1e3 * r["t_target"],
               overshoot_pct=r["overshoot_pct"], violations=r["violations"], tripped=r["tripped"] or "")
    return row


def draws_markdown(rows: list[dict], spec: dict) -> str:
    """One row per (env, actuation, controller): over the draws, t_target with the nominal model
    over t_target with the matched one (median, worst), draws not settled per model, the
    largest overshoot per model and the summed limit violations per model."""
    ranges = ", ".join(f"{n} × [{lo:g}, {hi:g}]" for n, (lo, hi) in spec.items())
    head = ["env", "actuation", "controller", "draws", "t_target matched: median [ms]",
            "nominal / matched: median", "worst", "not settled (nominal, matched)",
            "max overshoot % (nominal, matched)", "violations (nominal, matched)"]
    out = [f"Plants drawn from params_range: {ranges}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in dict.fromkeys((r["env"], r["actuation"], r["policy"]) for r in rows):
        mine = [r for r in rows if (r["env"], r["actuation"], r["policy"]) == key]
        by = {(r["draw"], r["model"]): r for r in mine}
        ks = sorted({r["draw"] for r in mine})
        ok = lambda r: r["status"] == "ok" and r["settled"]            # noqa: E731
        ratios = [by[k, "nominal"]["t_target_ms"] / by[k, "matched"]["t_target_ms"] for k in ks
                  if ok(by[k, "nominal"]) and ok(by[k, "matched"])]
        matched = [by[k, "matched"]["t_target_ms"] for k in ks if ok(by[k, "matched"])]
        unsettled = tuple(sum(not ok(by[k, m]) for k in ks) for m in ("nominal", "matched"))
        over = tuple(max((by[k, m].get("overshoot_pct") or 0.0 for k in ks if by[k, m]["status"] == "ok"), default=math.nan)
                     for m in ("nominal", "matched"))
        viol = tuple(sum(by[k, m].get("violations") or 0 for k in ks) for m in ("nominal", "matched"))
        med = lambda v: statistics.median(v) if v else math.nan        # noqa: E731
        out.append("| " + " | ".join([*key, str(len(ks)), _fmt(med(matched), ".4g"), _fmt(med(ratios), ".3f"),
                                      _fmt(max(ratios, default=math.nan), ".3f"), f"{unsettled[0]}, {unsettled[1]}",
                                      f"{_fmt(over[0], '.2f')}, {_fmt(over[1], '.2f')}", f"{viol[0]}, {viol[1]}"])
                   + " |")
    return "\n".join(out)


def parse_range(items: list[str]) -> dict[str, tuple[float, float]]:
    """``["J_m=0.8,1.2", …]`` → ``{"J_m": (0.8, 1.2), …}`` (the env validates the names and factors;
    a name given twice is a ValueError)."""
    spec = {}
    for item in items:
        name, sep, rest = item.partition("=")
        if name in spec:
            raise ValueError(f"--params-range: {name!r} given twice ({item!r}); give each name once")
        lo, comma, hi = rest.partition(",")
        try:
            spec[name] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--params-range: expected NAME=LOW,HIGH, got {item!r}") from None
        if not (sep and comma):
            raise ValueError(f"--params-range: expected NAME=LOW,HIGH, got {item!r}")
    return spec


def _run(fn, todo: list, n_jobs: int) -> list[dict]:
    """``fn`` of each job, in ``n_jobs`` processes (``benchmarks.workers``: they leave Ctrl-C to
    this process, which ends them)."""
    if n_jobs <= 1:
        return [fn(j) for j in todo]
    from .workers import run_tasks

    return run_tasks(n_jobs, fn, [(j,) for j in todo])


def check_outputs(out: Path, names: tuple[str, ...]) -> None:
    """A ValueError naming ``out`` and the path where one of the files ``names`` (or its ``.tmp``)
    that the run writes into ``out`` is a folder or another non-file, or where ``out`` is another
    tool's results folder (``tables.check_targets``)."""
    check_targets(out, names, "the robustness run")


def main(argv: list[str] | None = None) -> int:
    from qtoc_envs import checks

    from .run import check_jobs, unique

    ap = argparse.ArgumentParser(prog="python -m benchmarks.robustness", description=__doc__.split("\n")[0])
    ap.add_argument("--env", nargs="+", default=None, help="env short names or ids (default: the four outer-loop drives)")
    ap.add_argument("--factors", nargs="+", type=float, default=None,
                    help=f"model-error factors, each in [{FACTOR_RANGE[0]:g}, {FACTOR_RANGE[1]:g}] (default "
                         f"{' '.join(map(str, FACTORS))}; scaled models only, not with --params-range)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default="results/robustness")
    ap.add_argument("--params-range", nargs="+", default=None, metavar="NAME=LOW,HIGH",
                    help="drawn plants instead of scaled models: params_range factors per name")
    ap.add_argument("--draws", type=int, default=None,
                    help=f"plants drawn per controller, 1 … {MAX_DRAWS} (default 8; with --params-range only)")
    args = ap.parse_args(argv)
    drawn = args.params_range is not None
    try:
        if drawn and args.factors is not None:
            raise ValueError("--factors: scales the model in the scaled-model mode; with --params-range the "
                             "plants are drawn (give --draws)")
        if not drawn and args.draws is not None:
            raise ValueError("--draws: applies with --params-range only (drawn plants)")
        factors = tuple(checks.real("--factors", f, *FACTOR_RANGE) for f in (args.factors or FACTORS))
        draws = checks.integer("--draws", 8 if args.draws is None else args.draws, 1, MAX_DRAWS)
        n_jobs = check_jobs(args.jobs)
        ids = ENVS if args.env is None else unique([resolve_env(e) for e in args.env])     # repeats run once
        if drawn:
            spec = parse_range(args.params_range)
            for env_id in ids:                          # the env's own validation, before any run
                gym.make(env_id, params_range=spec).close()
        out = checks.output_folder("out", args.out)
        check_outputs(out, OUTPUTS["drawn" if drawn else "scaled"])
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    wall, cpu = time.perf_counter(), time.process_time()

    def work() -> None:
        if drawn:
            rows = _run(run_draw, draw_jobs(ids, spec, draws), n_jobs)
            _write(out, OUTPUTS["drawn"], DRAW_COLUMNS, rows, draws_markdown(rows, spec), wall, cpu)
        else:
            rows = with_ratios(_run(run_one, jobs(ids, factors), n_jobs))
            _write(out, OUTPUTS["scaled"], COLUMNS, rows, markdown(rows, factors), wall, cpu)

    return files.exit_status(work, "the runs are not kept; run the same command again")


def _write(out: str | Path, names: tuple[str, str], columns: tuple[str, ...], rows: list[dict], text: str,
           wall: float, cpu: float) -> None:
    """Write ``rows`` to ``out/<csv name>`` (a NaN or inf as an empty cell: not settled, as in
    ``benchmarks.run``'s results.csv) and ``text`` to ``out/<md name>`` (``names``: the pair, as
    :data:`OUTPUTS`), each atomically, print the table and the run's wall [s] and CPU [s] seconds."""
    csv_name, md_name = names
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore")
    w.writeheader()
    w.writerows({k: "" if _clean(v) is None else _clean(v) for k, v in r.items()} for r in rows)
    atomic_write(out / csv_name, buf.getvalue())
    atomic_write(out / md_name, text + "\n")
    print(text)
    print(f"{len(rows)} runs in {time.perf_counter() - wall:.0f} s wall "
          f"(this process {time.process_time() - cpu:.0f} s CPU) → {out}", file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
