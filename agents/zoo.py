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

A ``thesis_step.json`` or ``config.json`` that is missing, not a JSON object, or has a field of
the wrong type or value, and a model that cannot be loaded, are errors naming the file and the
field (:func:`read_record`, :func:`read_config`; exit 2 on the command line).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path
from typing import Any

from qtoc_envs import checks, files

from .run_folder import VALIDATION_KEYS

ZOO = Path(__file__).with_name("zoo")
RECORD = "thesis_step.json"
FIELDS = ("t_target", "settled", "overshoot_pct", "violations", "tripped")
#: Every field of a record (:func:`thesis_step`).
RECORD_KEYS = ("model", "case", "h") + FIELDS
#: Most training timesteps a config.json or --timesteps may state (agents.train's bound on its frequencies).
MAX_TIMESTEPS = 10 ** 12


def folders(zoo: str | Path = ZOO) -> list[Path]:
    """The run folders ``<zoo>/<Env>/<algo>/seed<k>/`` (sorted)."""
    return sorted(p for p in Path(zoo).glob("*/*/seed*") if p.is_dir())


def _text(path: Path, name: str) -> str:
    """``path``'s text, or a ValueError naming it; ``name``: the file's role in the message."""
    if not path.is_file():
        raise ValueError(f"{path.parent}: no {path.name} ({name})")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it: {getattr(exc, 'strerror', None) or exc}") from None


def read_record(folder: str | Path) -> dict[str, Any]:
    """``folder/thesis_step.json`` (written by :func:`record`) with every field checked: a JSON
    object with :data:`RECORD_KEYS`, ``model`` and ``case`` names, ``h`` [s] > 0, ``t_target`` [s]
    null or ≥ 0, ``settled`` a bool, ``overshoot_pct`` a finite number, ``violations`` a count,
    ``tripped`` null or a reason.

    Raises:
        ValueError, TypeError: no such file, not a JSON object, a missing field or one of the wrong
            type or value (the message names the file and the field).
    """
    path = Path(folder) / RECORD
    text = _text(path, f"python -m agents.zoo record {folder}")
    try:
        rec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc}); python -m agents.zoo record {folder} writes it again") from None
    if not isinstance(rec, dict):
        raise ValueError(f"{path}: expected a JSON object with {list(RECORD_KEYS)}, got a {type(rec).__name__}")
    missing = [k for k in RECORD_KEYS if k not in rec]
    if missing:
        raise ValueError(f"{path}: missing {missing} (python -m agents.zoo record {folder} writes them)")
    for key in ("model", "case"):
        if not isinstance(rec[key], str) or not rec[key]:
            raise TypeError(f"{path}: {key}: expected a name (a non-empty str), got {checks.show(rec[key])}")
    checks.real(f"{path}: h", rec["h"], positive=True)
    if rec["t_target"] is not None:
        checks.real(f"{path}: t_target", rec["t_target"], 0.0)
    if not isinstance(rec["settled"], bool):
        raise TypeError(f"{path}: settled: expected true or false, got {checks.show(rec['settled'])}")
    checks.real(f"{path}: overshoot_pct", rec["overshoot_pct"])
    checks.integer(f"{path}: violations", rec["violations"], 0, 2 ** 63 - 1)
    if rec["tripped"] is not None and not isinstance(rec["tripped"], str):
        raise TypeError(f"{path}: tripped: expected null or the trip's reason (a str), got {checks.show(rec['tripped'])}")
    return rec


def read_config(folder: str | Path, keys: tuple[str, ...]) -> dict[str, Any]:
    """``folder/config.json`` (written by ``agents.train``) with the fields ``keys`` checked:
    ``env_id`` a registered id, ``env_kwargs`` env keyword arguments, ``algo`` an algorithm,
    ``seed`` a training seed, ``timesteps`` a count, ``cpu_seconds`` [s] ≥ 0, ``hyperparams``
    a dict, ``validation`` {freq, cases, bounds}.

    Raises:
        ValueError, TypeError: no such file, not a JSON object, a missing field or one of the wrong
            type or value (the message names the file and the field).
    """
    from benchmarks import leaderboard
    from qtoc_envs.tasks import TASKS

    from .algos import get_algo
    from .envs import check_env_kwargs

    path = Path(folder) / "config.json"
    _text(path, "not a run folder")
    cfg = leaderboard.read_config(path)
    missing = [k for k in keys if k not in cfg]
    if missing:
        raise ValueError(f"{path}: missing {missing} (agents.train writes them)")
    if "env_id" in keys and (not isinstance(cfg["env_id"], str) or cfg["env_id"] not in TASKS):
        raise ValueError(f"{path}: env_id: expected a registered env id, one of {sorted(TASKS)}; "
                         f"got {checks.show(cfg['env_id'])}")
    if "env_kwargs" in keys:
        check_env_kwargs(cfg["env_kwargs"], where=f"{path}: env_kwargs")
    if "algo" in keys:
        try:
            get_algo(cfg["algo"])
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"{path}: {exc}") from None
    if "seed" in keys:
        checks.integer(f"{path}: seed", cfg["seed"], 0, leaderboard.MAX_SEED)
    if "timesteps" in keys:
        checks.integer(f"{path}: timesteps", cfg["timesteps"], 1, MAX_TIMESTEPS)
    if "cpu_seconds" in keys:
        checks.real(f"{path}: cpu_seconds", cfg["cpu_seconds"], 0.0)
    if "hyperparams" in keys and not isinstance(cfg["hyperparams"], dict):
        raise TypeError(f"{path}: hyperparams: expected the YAML entry as a JSON object, "
                        f"got {type(cfg['hyperparams']).__name__} {checks.show(cfg['hyperparams'])}")
    val = cfg.get("validation")
    if "validation" in keys and not (isinstance(val, dict) and set(val) == set(VALIDATION_KEYS)):
        raise ValueError(f"{path}: validation: expected {{{', '.join(VALIDATION_KEYS)}}} (the evaluation "
                         f"that chose the best model), got {val!r}")
    return cfg


def thesis_step(folder: str | Path) -> dict[str, Any]:
    """The agent of ``folder`` on its env's thesis step, as the leaderboard runs it (module
    docstring): ``{"model", "case", "h", "t_target", "settled", "overshoot_pct", "violations",
    "tripped"}`` (t_target None when it never settles)."""
    from benchmarks.episode import make_env, run_policy
    from benchmarks.scenarios import cases

    from .export import exported_run
    from .run_folder import RunPolicy, case_env_kwargs, load_run

    folder = Path(folder)
    read_config(folder, ("env_id", "env_kwargs", "algo"))
    try:
        run = exported_run(load_run(folder), save=False)
    except (ValueError, TypeError) as exc:      # load_run names the file it could not read
        if str(folder) in str(exc):
            raise
        raise type(exc)(f"{folder}: {exc}") from None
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
    """Run :func:`thesis_step` and write it to ``folder/thesis_step.json`` (atomically,
    ``qtoc_envs.files.write_atomic``; a ValueError naming it where it cannot be written)."""
    rec = thesis_step(folder)
    path = Path(folder) / RECORD
    try:
        files.write_atomic(path, json.dumps(rec, indent=2) + "\n", tmp=files.pid_tmp)
    except OSError as exc:
        raise ValueError(f"{path}: cannot write it: {exc.strerror or exc}") from None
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
        ValueError, TypeError: the folder's ``thesis_step.json`` is missing or broken
            (:func:`read_record`), or its run cannot be loaded (:func:`thesis_step`).
    """
    return differences(read_record(folder), thesis_step(folder))


TABLE_COLUMNS = ("env", "actuation", "command", "agent", "seed", "steps [M]", "CPU-min", "model",
                 "thesis step t_target [ms]", "overshoot [%]", "violations")


def table(todo: list[Path] | None = None) -> str:
    """The zoo's agents, one line each, from each run folder's ``config.json`` (env kwargs,
    timesteps, ``cpu_seconds`` of the training process) and ``thesis_step.json`` (the recorded
    thesis step, "never" where it does not settle), and the total training CPU time.

    Raises:
        ValueError, TypeError: a folder's ``config.json`` or ``thesis_step.json`` is missing or broken
            (:func:`read_config`, :func:`read_record`).
    """
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "|".join("---" for _ in TABLE_COLUMNS) + "|"]
    total = 0.0
    for f in todo if todo is not None else folders():
        f = Path(f)
        cfg = read_config(f, ("env_id", "env_kwargs", "seed", "timesteps", "cpu_seconds"))
        rec = read_record(f)
        kw = cfg["env_kwargs"] or {}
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
    (a short check of the recipe; the record then no longer reproduces the zoo). ``out`` may be
    ``folder`` itself: the run is then trained beside it (``.<name>.retrain``) and replaces it
    once recorded; any other ``out`` must hold no run (``agents.run_folder.check_free``).

    Raises:
        ValueError, TypeError: ``folder``'s ``config.json`` is missing or broken (:func:`read_config`:
            also one without a complete ``validation`` entry); ``out`` holds another run; what
            :func:`agents.train.train` raises on its recipe (the message then names the ``config.json``).
    """
    import tempfile

    import yaml

    from .run_folder import check_free
    from .train import train

    cfg_path = Path(folder) / "config.json"
    cfg = read_config(folder, ("env_id", "env_kwargs", "algo", "hyperparams", "seed", "timesteps", "validation"))
    if timesteps is not None:
        checks.integer("timesteps", timesteps, 1, MAX_TIMESTEPS)
    target = checks.output_folder("out", out)
    in_place = target.resolve() == Path(folder).resolve()
    out = target.with_name(f".{target.name}.retrain") if in_place else target      # train makes it
    if in_place:
        _remove_stopped_retrain(out)
    check_free("out", out)                        # train's errors below are then the recipe's
    val = cfg["validation"]
    entry = dict(cfg["hyperparams"], env_kwargs=cfg["env_kwargs"])
    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / f"{cfg['algo']}.yml"
        conf.write_text(yaml.safe_dump({cfg["env_id"]: entry}))
        try:
            path = train(cfg["env_id"], cfg["algo"], seed=cfg["seed"],
                         timesteps=cfg["timesteps"] if timesteps is None else timesteps,
                         out=out, conf=conf, progress_bar=progress_bar, tensorboard=False,
                         eval_freq=val["freq"], eval_cases=val["cases"], eval_bounds=val["bounds"])
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"{cfg_path}: {exc}") from None
    for junk in ("checkpoints", "tb"):                  # keep a zoo folder at a few hundred kB
        shutil.rmtree(path / junk, ignore_errors=True)
    record(path)
    if in_place:                                        # the new run in the place of the old
        old = target.with_name(f".{target.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        target.rename(old)
        path.rename(target)
        shutil.rmtree(old)
        path = target
    return path


def _remove_stopped_retrain(scratch: Path) -> None:
    """Remove ``scratch``, the ``.<name>.retrain`` folder of an in-place retrain that was stopped
    (killed, Ctrl-C, a full disk): nothing else writes there, and a training that still runs
    holds its ``.lock`` (``agents.run_folder.claim``), which is then a ValueError naming it."""
    import fcntl

    from .run_folder import LOCK

    if not scratch.is_dir():
        return
    lock = scratch / LOCK
    if lock.exists():
        with open(lock, "a+", encoding="utf-8") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise ValueError(f"out: {str(scratch)!r}: another retrain of this agent is training there; wait "
                                 "for it") from None
    shutil.rmtree(scratch)


def restore_swaps(root: str | Path) -> list[Path]:
    """The in-place retrain's swap (:func:`retrain`: the agent renamed to ``.<name>.old``, the new
    run renamed in, the old removed) finished where a kill cut it, under the zoo-layout folder
    ``root``: an agent whose folder is gone gets its ``.old`` back (the retrain then replaces it
    again), a ``.old`` beside its agent is removed. Returns the agent folders restored."""
    restored = []
    for old in sorted(Path(root).glob("*/*/.seed*.old")):
        agent = old.with_name(old.name[1:].removesuffix(".old"))
        if agent.exists():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.rename(agent)
            restored.append(agent)
    return restored


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.zoo", description=__doc__.split("\n\n")[0])
    ap.add_argument("action", choices=("record", "check", "table", "retrain"))
    ap.add_argument("folders", nargs="*", help=f"zoo run folders (default: all under {ZOO})")
    ap.add_argument("--out", default=None,
                    help="retrain: the folder that gets <Env>/<algo>/seed<k>/ (default runs/zoo; agents/zoo replaces the zoo)")
    ap.add_argument("--timesteps", type=int, default=None, help="retrain: override the recorded timesteps (a quick check)")
    args = ap.parse_args(argv)
    for flag, value in (("--out", args.out), ("--timesteps", args.timesteps)):
        if value is not None and args.action != "retrain":
            ap.error(f"{flag}: applies to retrain only, not to {args.action}")
    if args.timesteps is not None and not 1 <= args.timesteps <= MAX_TIMESTEPS:
        ap.error(f"--timesteps: expected an integer in [1, {MAX_TIMESTEPS}], got {args.timesteps}")
    args.out = "runs/zoo" if args.out is None else args.out
    try:
        checks.folder_path("--out", args.out)
    except ValueError as exc:
        ap.error(str(exc))
    if args.action == "retrain":
        for agent in restore_swaps(args.out):
            print(f"note: {agent} restored (a retrain stopped while it replaced it)", file=sys.stderr)
    todo = [Path(f) for f in args.folders] or folders()
    todo = [f for i, f in enumerate(todo) if f.resolve() not in {g.resolve() for g in todo[:i]}]    # repeats once
    after = (f"a training that did not finish stays in its folder under {args.out} (remove it before retraining "
             "that agent), or, retraining into the zoo itself, in .seed<k>.retrain beside the agent, which the "
             "same command removes when it goes on" if args.action == "retrain" else "")
    return files.exit_status(lambda: _act(args, todo), after)


def _act(args: argparse.Namespace, todo: list[Path]) -> int:
    """The command line's action on the run folders ``todo``: its exit status (2: an error naming
    the folder or its file, printed; 1: ``check`` found a difference)."""
    if args.action == "retrain":
        for f in todo:
            try:
                path = retrain(f, Path(args.out) / f.parent.parent.name / f.parent.name / f.name, timesteps=args.timesteps)
            except (ValueError, TypeError) as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            cfg, rec = json.loads((path / "config.json").read_text()), json.loads((path / RECORD).read_text())
            print(f"{path}: {cfg['cpu_seconds'] / 60:.2f} CPU-min; thesis step t_target {rec['t_target']} s")
        return 0
    if args.action == "table":
        try:
            print(table(todo), end="")
        except (ValueError, TypeError) as exc:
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
        except (ValueError, TypeError) as exc:        # each names the folder or its file
            print(f"error: {exc}", file=sys.stderr)
            return 2
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
