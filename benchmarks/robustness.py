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
``robustness.md`` (the table) into ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import multiprocessing
import os
import sys
import time
from typing import Any

import gymnasium as gym

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from qtoc_envs.physics import params as P

from .episode import run_policy
from .scenarios import cases, resolve_env

ENVS = ("qtoc/PMSMSpeed-v0", "qtoc/PMSMPosition-v0", "qtoc/TwoMassTorsion-v0", "qtoc/IMSpeed-v0")
FACTORS = (0.8, 1.2)
#: Policies of the benchmark set that are not controllers.
NOT_CONTROLLERS = ("zero", "random")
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
    text = f"{r['t_target_ratio']:.2f}"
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.robustness", description=__doc__.split("\n")[0])
    ap.add_argument("--env", nargs="+", default=None, help="env short names or ids (default: the four outer-loop drives)")
    ap.add_argument("--factors", nargs="+", type=float, default=list(FACTORS))
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default="results/robustness")
    args = ap.parse_args(argv)
    ids = ENVS if args.env is None else [resolve_env(e) for e in args.env]
    for f in args.factors:
        if not (math.isfinite(f) and f > 0):
            ap.error(f"--factors: expected positive numbers, got {f}")
    todo = jobs(ids, tuple(args.factors))
    wall, cpu = time.perf_counter(), time.process_time()
    if args.jobs > 1:
        with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
            rows = pool.map(run_one, todo, chunksize=1)
    else:
        rows = [run_one(j) for j in todo]
    rows = with_ratios(rows)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "results.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    text = markdown(rows, tuple(args.factors))
    with open(os.path.join(args.out, "robustness.md"), "w") as fh:
        fh.write(text + "\n")
    print(text)
    print(f"{len(rows)} runs in {time.perf_counter() - wall:.0f} s wall "
          f"(this process {time.process_time() - cpu:.0f} s CPU) → {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
