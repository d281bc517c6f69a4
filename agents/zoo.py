"""The zoo's recorded thesis-step results, and the check that a zoo agent still reproduces them.

    python -m agents.zoo record [FOLDER ...]    # (re)write FOLDER/thesis_step.json
    python -m agents.zoo check [FOLDER ...]     # rerun each and compare with its record
    python -m agents.zoo table [FOLDER ...]     # the zoo as a markdown table, with its CPU total
    python -m agents.zoo retrain [FOLDER ...] [--out DIR]   # train every agent again (hours)

FOLDER defaults to every run folder of ``agents/zoo`` (``<Env>/<algo>/seed<k>/``, the layout
``benchmarks.leaderboard`` reads). ``thesis_step.json`` holds what the leaderboard measures for
the agent on its env's thesis ``step`` case: the run folder's model as ``load_run(folder)``
picks it (``best_model.zip`` where there is one) deciding through its exported forward pass
(``agents.export``), one episode of the benchmark (``benchmarks.episode.run_policy``), with
t_target [s], settled, overshoot [%], limit-violation samples, the trip and the sampling period h [s].

:func:`check` reruns the episode and compares: the same settled flag, trip and violation count,
and t_target within one sampling period (the exported network equals SB3's ``predict`` to 1e-6,
not bit for bit across machines, so a decision on a band edge may move the arrival by a sample).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path
from typing import Any

from .run_folder import VALIDATION_KEYS

ZOO = Path(__file__).with_name("zoo")
RECORD = "thesis_step.json"
FIELDS = ("t_target", "settled", "overshoot_pct", "violations", "tripped")


def folders(zoo: str | Path = ZOO) -> list[Path]:
    """The run folders ``<zoo>/<Env>/<algo>/seed<k>/`` (sorted)."""
    return sorted(p for p in Path(zoo).glob("*/*/seed*") if p.is_dir())


def thesis_step(folder: str | Path) -> dict[str, Any]:
    """The agent of ``folder`` on its env's thesis step, as the leaderboard runs it (module
    docstring): ``{"model", "case", "h", "t_target", "settled", "overshoot_pct", "violations",
    "tripped"}`` (t_target None when it never settles)."""
    from benchmarks.episode import make_env, run_policy
    from benchmarks.scenarios import cases

    from .export import exported_run
    from .run_folder import RunPolicy, case_env_kwargs, load_run

    run = exported_run(load_run(folder), save=False)
    actuation = run.env_kwargs.get("actuation", "finite")
    observation = run.env_kwargs.get("observation", "full")
    step = [c for c in cases("thesis", [run.env_id], [actuation]) if c.scenario == "step"]
    if len(step) != 1:
        raise ValueError(f"{folder}: {run.env_id} ({actuation}) has no single thesis 'step' case")
    case = step[0]
    env = make_env(case, observation, **case_env_kwargs(run))
    h = float(env.unwrapped.description.h)
    env.close()
    row = run_policy(case, RunPolicy(run), observation, case_env_kwargs(run))
    t = row["t_target"]
    return {"model": run.model_path.name, "case": case.name, "h": h,
            "t_target": None if t is None or not math.isfinite(t) else float(t),
            "settled": bool(row["settled"]), "overshoot_pct": float(row["overshoot_pct"]),
            "violations": int(row["violations"]), "tripped": row["tripped"] or None}


def record(folder: str | Path) -> dict[str, Any]:
    """Run :func:`thesis_step` and write it to ``folder/thesis_step.json``."""
    rec = thesis_step(folder)
    (Path(folder) / RECORD).write_text(json.dumps(rec, indent=2) + "\n")
    return rec


def differences(recorded: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """Where ``now`` departs from ``recorded`` beyond the tolerance of the module docstring."""
    out = [f"{k}: recorded {recorded.get(k)!r}, now {now.get(k)!r}"
           for k in ("model", "case", "settled", "violations", "tripped") if recorded.get(k) != now.get(k)]
    a, b = recorded.get("t_target"), now.get("t_target")
    if (a is None) != (b is None) or (a is not None and abs(a - b) > recorded["h"] * (1 + 1e-9)):
        out.append(f"t_target: recorded {a!r} s, now {b!r} s (tolerance one period, {recorded['h']:.4g} s)")
    return out


def check(folder: str | Path) -> list[str]:
    """The differences between ``folder``'s record and a rerun (empty: reproduced).

    Raises:
        ValueError: the folder has no ``thesis_step.json``.
    """
    path = Path(folder) / RECORD
    if not path.is_file():
        raise ValueError(f"{folder}: no {RECORD} (python -m agents.zoo record {folder})")
    return differences(json.loads(path.read_text()), thesis_step(folder))


TABLE_COLUMNS = ("env", "actuation", "command", "agent", "seed", "steps [M]", "CPU-min", "model",
                 "thesis step t_target [ms]", "overshoot [%]", "violations")


def table(todo: list[Path] | None = None) -> str:
    """The zoo's agents, one line each, from each run folder's ``config.json`` (env kwargs,
    timesteps, ``cpu_seconds`` of the training process) and ``thesis_step.json`` (the recorded
    thesis step, "never" where it does not settle), and the total training CPU time.

    Raises:
        ValueError: a folder has no ``config.json`` or no ``thesis_step.json``.
    """
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"]
    total = 0.0
    for f in todo if todo is not None else folders():
        f = Path(f)
        cfg_path, rec_path = f / "config.json", f / RECORD
        for q in (cfg_path, rec_path):
            if not q.is_file():
                raise ValueError(f"{f}: no {q.name}" + (f" (python -m agents.zoo record {f})" if q == rec_path else ""))
        cfg, rec = json.loads(cfg_path.read_text()), json.loads(rec_path.read_text())
        kw = cfg.get("env_kwargs", {})
        cpu = float(cfg["cpu_seconds"])
        total += cpu
        t = rec["t_target"]
        lines.append("| " + " | ".join([
            cfg["env_id"].split("/")[1].removesuffix("-v0"), kw.get("actuation", "finite"), kw.get("command", "voltage"),
            f.parent.name, str(cfg["seed"]), f"{cfg['timesteps'] / 1e6:.2g}", f"{cpu / 60:.2f}", rec["model"],
            "never" if t is None else f"{1e3 * t:.4g}", f"{rec['overshoot_pct']:.2f}",
            str(rec["violations"]) + (f", tripped ({rec['tripped']})" if rec.get("tripped") else "")]) + " |")
    n = len(lines) - 2
    return "\n".join(lines) + f"\n\n{n} agents, {total / 60:.1f} CPU-min of training in total.\n"


def retrain(folder: str | Path, out: str | Path, *, timesteps: int | None = None,
            progress_bar: bool = False) -> Path:
    """Train the agent of ``folder`` again from its ``config.json`` (env id, algorithm, the whole
    hyperparameter entry it was trained with, env kwargs, seed, timesteps, and the validation
    that chose its best model: period, cases, bounds mode) into the run folder ``out``, and
    record its thesis step there (:func:`record`). ``timesteps`` overrides the recorded number
    (a short check of the recipe; the record then no longer reproduces the zoo).

    Raises:
        ValueError: ``folder`` has no ``config.json``, or one without a complete ``validation``
            entry; what :func:`agents.train.train` raises.
    """
    import tempfile

    import yaml

    from .train import train

    cfg_path = Path(folder) / "config.json"
    if not cfg_path.is_file():
        raise ValueError(f"{folder}: no config.json (not a run folder)")
    cfg = json.loads(cfg_path.read_text())
    val = cfg.get("validation")
    if not (isinstance(val, dict) and set(val) == set(VALIDATION_KEYS)):
        raise ValueError(f"{cfg_path}: validation: expected {{{', '.join(VALIDATION_KEYS)}}} (the evaluation "
                         f"that chose the best model), got {val!r}")
    entry = dict(cfg["hyperparams"], env_kwargs=cfg["env_kwargs"])
    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / f"{cfg['algo']}.yml"
        conf.write_text(yaml.safe_dump({cfg["env_id"]: entry}))
        path = train(cfg["env_id"], cfg["algo"], seed=int(cfg["seed"]),
                     timesteps=int(cfg["timesteps"]) if timesteps is None else timesteps,
                     out=out, conf=conf, progress_bar=progress_bar, tensorboard=False,
                     eval_freq=int(val["freq"]), eval_cases=int(val["cases"]), eval_bounds=str(val["bounds"]))
    for junk in ("checkpoints", "tb"):                  # keep a zoo folder at a few hundred kB
        shutil.rmtree(path / junk, ignore_errors=True)
    record(path)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.zoo", description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=("record", "check", "table", "retrain"))
    ap.add_argument("folders", nargs="*", help=f"zoo run folders (default: all under {ZOO})")
    ap.add_argument("--out", default="runs/zoo",
                    help="retrain: the folder that gets <Env>/<algo>/seed<k>/ (default runs/zoo; agents/zoo replaces the zoo)")
    ap.add_argument("--timesteps", type=int, default=None, help="retrain: override the recorded timesteps (a quick check)")
    args = ap.parse_args(argv)
    todo = [Path(f) for f in args.folders] or folders()
    if args.action == "retrain":
        for f in todo:
            try:
                path = retrain(f, Path(args.out) / f.parent.parent.name / f.parent.name / f.name, timesteps=args.timesteps)
            except (ValueError, TypeError) as exc:
                print(f"error: {f}: {exc}", file=sys.stderr)
                return 2
            cfg, rec = json.loads((path / "config.json").read_text()), json.loads((path / RECORD).read_text())
            print(f"{path}: {cfg['cpu_seconds'] / 60:.2f} CPU-min; thesis step t_target {rec['t_target']} s")
        return 0
    if args.action == "table":
        try:
            print(table(todo), end="")
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    bad = 0
    for f in todo:
        try:
            if args.action == "record":
                rec = record(f)
                print(f"{f}: {rec['case']} t_target {rec['t_target']} s, settled {rec['settled']}")
            else:
                diff = check(f)
                bad += bool(diff)
                print(f"{f}: {'reproduced' if not diff else '; '.join(diff)}")
        except (ValueError, TypeError) as exc:
            print(f"error: {f}: {exc}", file=sys.stderr)
            return 2
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
