"""Evaluate a trained run on its env's thesis scenarios with the benchmark's metrics.

    python -m agents.evaluate RUN_DIR [--env ID] [--which auto|final|best] [--random N]

``RUN_DIR``: a run folder of ``agents.train`` or rl-zoo3 (``agents.run_folder``), or a model
``.zip`` inside one; its frozen normalisation statistics and env kwargs are used. ``--env``
names the env to evaluate on (default: the run's own); a run that does not fit it (another
env, actuation or observation mode, plant kwargs, spaces) is refused, naming the mismatch.
Prints t_target, the band-to-band time-optimal bound, ratio, overshoot and limit violations
per case (``agents.evaluation.evaluate_case``); ``--random N`` adds N of the validation seeds
(their bounds in the validation mode, ``agents.evaluation.VALIDATION_BOUNDS``; N at most
``benchmarks.leaderboard.MAX_CASES``). ``--which final`` or ``best`` with a ``.zip`` names that
model: another file is refused. A run folder that cannot be read (``agents.run_folder.load_run``:
training that did not finish, a file cut or changed) is an error naming it (exit 2).
The full benchmark table: ``python -m benchmarks.run --suite thesis --env ENV --policy RUN_DIR``.
"""
from __future__ import annotations

import argparse
import math
import sys

import gymnasium as gym

from benchmarks.leaderboard import MAX_CASES
from benchmarks.scenarios import cases
from qtoc_envs import checks, files

from .envs import resolve_env_id
from .evaluation import evaluate_case, validation_bounds, validation_cases
from .run_folder import WHICH, Run, case_env_kwargs, load_run, mismatches, space_mismatches


def check_fits(run: Run, env_id: str) -> str:
    """The run's actuation on ``env_id``; a ValueError naming every mismatch if it does not fit."""
    env_id = resolve_env_id(env_id)
    actuation = run.env_kwargs.get("actuation", "finite")
    observation = run.env_kwargs.get("observation", "full")
    wrong = mismatches(run, env_id, actuation, observation)
    if not wrong:
        env = gym.make(env_id, actuation=actuation, observation=observation, **case_env_kwargs(run))
        wrong = space_mismatches(run, env.unwrapped)
        env.close()
    if wrong:
        raise ValueError(f"run {str(run.path)!r} does not fit {env_id}: {'; '.join(wrong)}")
    return actuation


def evaluate(run: Run, env_id: str | None = None, n_random: int = 0) -> list[dict]:
    """Rows of :func:`~agents.evaluation.evaluate_case` on the thesis scenarios (+ ``n_random``
    validation seeds, 0 … ``benchmarks.leaderboard.MAX_CASES``: a ValueError naming ``random``)."""
    checks.integer("random", n_random, 0, MAX_CASES)
    env_id = resolve_env_id(run.env_id if env_id is None else env_id)
    actuation = check_fits(run, env_id)
    rows = [evaluate_case(run, c) for c in cases("thesis", [env_id], [actuation])]
    if n_random:
        val = validation_cases(env_id, actuation, n_random)
        rows += [evaluate_case(run, c, b) for c, b in zip(val, validation_bounds(val))]
    return rows


def _fmt(x, scale: float = 1.0, fmt: str = ".4g", missing: str = "—") -> str:
    """``x × scale`` in ``fmt``, or ``missing`` for None or NaN (no figure; "never" for a time)."""
    return missing if x is None or (isinstance(x, float) and math.isnan(x)) else format(x * scale, fmt)


def _ratio(r: dict) -> str:
    """The ratio cell: "never" where the case has a bound and the run did not settle, "—" where
    it has no bound (benchmarks.tables' convention)."""
    never = r["t_target"] is None or math.isnan(r["t_target"])
    return "never" if never and (r["t_min_band"] or 0) > 0 else _fmt(r["ratio"], 1, ".3f")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.evaluate", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="run folder (agents.train or rl-zoo3 layout) or a .zip inside one")
    ap.add_argument("--env", default=None, help="env to evaluate on (default: the run's)")
    ap.add_argument("--which", choices=WHICH, default="auto", help="model: best (if any) / final")
    ap.add_argument("--random", type=int, default=0, help=f"also N validation-seed cases (0 … {MAX_CASES})")
    args = ap.parse_args(argv)

    def work() -> None:
        checks.integer("random", args.random, 0, MAX_CASES)      # before the run is loaded
        run = load_run(args.run, args.which)
        _print(run, evaluate(run, args.env, args.random))

    try:
        return files.exit_status(work)                            # Ctrl-C: 130
    except (ValueError, TypeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _print(run: Run, rows: list[dict]) -> None:
    """The command line's table of :func:`evaluate`'s ``rows``."""
    print(f"{run.path} ({run.layout}, {run.algo}, {run.model_path.name}) on {run.env_id} {run.env_kwargs}")
    print("| case | t_target [ms] | bound: t_min band [ms] | ratio | overshoot [%] | violations | worst excess [%] "
          "| tripped | admissible |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {_fmt(r['t_target'], 1e3, missing='never')} | {_fmt(r['t_min_band'], 1e3)} | {_ratio(r)} "
              f"| {_fmt(r['overshoot_pct'], 1, '.2f')} | {r['violations']} | {_fmt(r['worst_excess_pct'], 1, '.3g')} "
              f"| {r['tripped'] or '—'} | {'yes' if r['admissible'] else 'no'} |")


if __name__ == "__main__":
    raise SystemExit(main())
