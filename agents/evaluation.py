"""Benchmark evaluation of learned agents: validation during training, and of a saved run.

Both use the benchmark's own definitions: an episode is ``benchmarks.episode.run_policy`` (the
recorder and ``benchmarks.metrics.compute`` behind every row of the benchmark), the bound is
``benchmarks.episode.case_bound`` and the ratio ``benchmarks.bounds.ratio`` of t_target to the
band-to-band bound, as in the benchmark's tables.

Validation cases are random resets of the training env with fixed seeds (default
:data:`VALIDATION_SEED` …, away from the benchmark's random suite, seeds 0–49, and from its
thesis steps), so the best model is not chosen on the cases it is benchmarked on. Their bounds
are computed once, before training (:func:`validation_bounds`), in the benchmark's random-suite
mode by default, :data:`VALIDATION_BOUNDS` = ``"analytic"`` (closed forms only): the band LP and
the STPM of the position and two-mass tasks take seconds to many minutes on some random starts
(a PMSMPosition start did not finish in 200 s), which held a run before its first step. Where a
task has no closed form the ratio is NaN and the best model is chosen on t_target instead.
"""
from __future__ import annotations

import csv
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.admissibility import admissible, tolerance
from benchmarks.bounds import ratio
from benchmarks.episode import case_bound, run_policy
from benchmarks.scenarios import Case, cases
from qtoc_envs import checks

from .run_folder import EVALUATION_COLUMNS, Run, RunPolicy, case_env_kwargs, save_model, write_atomic

VALIDATION_SEED = 100_000
#: ``benchmarks.episode.case_bound`` mode of the validation bounds (the leaderboard's random cases use it too).
VALIDATION_BOUNDS = "analytic"


def validation_cases(env_id: str, actuation: str, n: int, seed: int = VALIDATION_SEED) -> list[Case]:
    """``n`` random-reset cases of ``env_id`` with seeds ``seed, seed + 1, …``."""
    return cases("random", [env_id], [actuation], n, seed)


def validation_bounds(val_cases: list[Case], mode: str = VALIDATION_BOUNDS) -> list[dict]:
    """Each case's :func:`~benchmarks.episode.case_bound` in ``mode`` (``"analytic"``, ``"lp"`` or
    ``"all"``), once per case (and from the on-disk bound cache where it has them)."""
    from benchmarks.run import MODES

    if mode not in MODES:
        raise ValueError(f"eval_bounds: expected one of {MODES}, got {mode!r}")
    return [case_bound(c, mode) for c in val_cases]


def freeze(vecnormalize) -> tuple[Any | None, bytes | None]:
    """A copy of a VecNormalize's statistics, detached from its env, with training=False and
    norm_reward=False, and the pickle it came from (what ``VecNormalize.save`` writes);
    (None, None) without one."""
    if vecnormalize is None:
        return None, None
    blob = pickle.dumps(vecnormalize)   # __getstate__ drops the venv
    vn = pickle.loads(blob)
    vn.training = False
    vn.norm_reward = False
    return vn, blob


def csv_cell(x: float | None) -> float | str:
    """A t_target [s] or ratio as an ``evaluations.csv`` cell: empty for None or NaN (the case did
    not settle, or has no bound: the benchmark's ``results.csv`` convention), else the number."""
    return "" if x is None or not math.isfinite(x) else x


def episode_admissible(row: dict[str, Any], case: Case) -> bool:
    """Whether the finished episode ``row`` of :func:`benchmarks.episode.run_policy` on ``case`` is
    admissible by the leaderboard's rule (``benchmarks.admissibility``). ``run_policy`` returns
    only when the episode ran to its end, which is the rule's status "ok" (the runner's rows carry
    it; these do not)."""
    return admissible(dict(row, status="ok"), tolerance(case.actuation, case.env_id))


def evaluate_case(run: Run, case: Case, bound: dict | None = None) -> dict[str, Any]:
    """One benchmark episode of ``run`` on ``case``: t_target [s], ratio, settled, admissible
    (``benchmarks.admissibility``, the leaderboard's rule), overshoot [%], limit violations
    (samples), worst excess [% of the limit], tripped; ``bound``: the case's :func:`case_bound`
    (computed if None)."""
    b = case_bound(case, "all") if bound is None else bound
    row = run_policy(case, RunPolicy(run), run.env_kwargs.get("observation", "full"), case_env_kwargs(run))
    t = row["t_target"]
    return {"case": case.name, "t_target": t, "t_min_band": b["t_min_band"],
            "ratio": ratio(t, b["t_min_band"], b.get("t_offset") or 0.0), "settled": bool(row["settled"]),
            "admissible": episode_admissible(row, case), "overshoot_pct": row["overshoot_pct"], "violations": row["violations"],
            "worst_excess_pct": row["worst_excess_pct"], "tripped": row["tripped"]}


def validation_summary(rows: list[dict]) -> tuple[int, float, float]:
    """(the number of :func:`evaluate_case` rows settled and admissible, their median ratio (NaN:
    none has one), their median t_target [ms] (NaN: none))."""
    ok = [r for r in rows if r["settled"] and r["admissible"]]
    ratios = [r["ratio"] for r in ok if math.isfinite(r["ratio"])]
    med_ratio = float(np.median(ratios)) if ratios else math.nan
    med_t = float(np.median([r["t_target"] for r in ok])) * 1e3 if ok else math.nan
    return len(ok), med_ratio, med_t


def selection_score(rows: list[dict], by_ratio: bool, episode_return: float) -> tuple[int, float, float]:
    """The best-model key of one validation (higher is better): the number of cases settled and
    admissible, then the negated median ratio (``by_ratio``) or median t_target of those, then the
    mean training-episode return ``episode_return``."""
    n, med_ratio, med_t = validation_summary(rows)
    if by_ratio:
        second = -med_ratio if math.isfinite(med_ratio) else -math.inf
    else:
        second = -med_t if n else -math.inf
    return n, second, float(episode_return)


class BenchmarkEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps (timesteps), run the validation cases with the current
    model and its current normalisation statistics (frozen copy); append the rows to
    ``evaluations.csv`` (:data:`~agents.run_folder.EVALUATION_COLUMNS`; :func:`csv_cell`), log ``eval/settled``
    (the share settled and admissible, as the leaderboard counts it: ``benchmarks.admissibility``),
    ``eval/ratio_median`` and ``eval/t_target_ms_median`` (of those cases), and save
    ``best_model.zip`` (+ ``best_vecnormalize.pkl``, written first; each atomically:
    ``agents.run_folder.write_atomic``) when the evaluation is the best so far: most
    cases settled and admissible, then the lowest median ratio (the lowest median t_target where a
    case has no bound), then (none) the highest mean training-episode return."""

    def __init__(self, run_template: Run, val_cases: list[Case], bounds: list[dict], eval_freq: int,
                 out: Path, verbose: int = 1) -> None:
        super().__init__(verbose)
        if eval_freq < 1:
            raise ValueError(f"eval_freq: expected a positive number of timesteps, got {eval_freq!r}")
        if not val_cases or len(bounds) != len(val_cases):
            raise ValueError(f"val_cases: expected at least one validation case and one bound each, got "
                             f"{len(val_cases)} cases and {len(bounds)} bounds")
        self.template = run_template
        self.cases = val_cases
        self.bounds = bounds
        #: rank by ratio only when every case has a bound (else by t_target, on the same cases)
        self.by_ratio = all(b.get("t_min_band") is not None for b in bounds)
        self.eval_freq = int(eval_freq)
        self.out = Path(out)
        self.csv = self.out / "evaluations.csv"
        self._next = self.eval_freq
        self.best: tuple | None = None
        self._last: int | None = None
        with checks.naming(self.csv), open(self.csv, "w", newline="") as f:
            csv.writer(f).writerow(EVALUATION_COLUMNS)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.eval_freq
            self.evaluate()
        return True

    def _on_training_end(self) -> None:
        if self.best is None or self._last != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> None:
        self._last = self.num_timesteps
        vn, blob = freeze(self.model.get_vec_normalize_env())
        run = Run(self.out, "agents", self.out / "best_model.zip", self.model, vn, self.template.env_id,
                  self.template.env_kwargs, self.template.algo)
        rows = [evaluate_case(run, c, b) for c, b in zip(self.cases, self.bounds)]
        with checks.naming(self.csv), open(self.csv, "a", newline="") as f:
            w = csv.writer(f)
            for r in rows:
                w.writerow([self.num_timesteps, r["case"], csv_cell(r["t_target"]), csv_cell(r["ratio"]),
                            int(r["settled"]), int(r["admissible"])])
        n, med_ratio, med_t = validation_summary(rows)
        self.logger.record("eval/settled", n / len(rows))
        self.logger.record("eval/ratio_median", med_ratio)
        self.logger.record("eval/t_target_ms_median", med_t)
        ep = [e["r"] for e in self.model.ep_info_buffer] if self.model.ep_info_buffer else []
        ret = float(np.mean(ep)) if ep else -math.inf
        score = selection_score(rows, self.by_ratio, ret)
        new_best = self.best is None or score > self.best
        if new_best:
            self.best = score
            if blob is not None:       # the statistics first, the model last, each atomically
                write_atomic(self.out / "best_vecnormalize.pkl", blob)
            save_model(self.model, self.out / "best_model.zip")
        if self.verbose:
            print(f"eval @ {self.num_timesteps}: settled and admissible {n}/{len(rows)}, "
                  f"median ratio {med_ratio:.3f}, "
                  f"median t_target {med_t:.4g} ms{' (best)' if new_best else ''}", flush=True)
