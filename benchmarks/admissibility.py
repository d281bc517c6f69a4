"""Admissibility of a benchmark run: did the policy stay within the task's operating limits?

A run (one policy on one case) is **inadmissible** when

* it did not finish (``status`` other than "ok": the policy raised),
* the episode ended on a trip or a numerical blow-up (``tripped`` / ``terminated``: the
  drive's hard limits, ``qtoc_envs.tasks.Limit.trip``), or
* a soft operating limit (``Limit.soft``: |i| ≤ I_max, |ω| ≤ ω_max of the position drive,
  |x_0| ≤ x̂_0 of the abstract systems, …) was exceeded by more than
  :data:`EXCESS_TOLERANCE_PCT` of the limit on any sample (``worst_excess_pct``, from
  ``benchmarks.metrics``).

The tolerance: a sampled controller bounds the current it *predicts* at the next sample; the
switching within one period (finite set) and the one-sample prediction error of its model
move the actual samples slightly past it. 2 % of the limit (0.2 A of the PMSM's 10 A) admits
that and nothing that could be read as using more current than allowed to be faster; the
thesis controllers are measured against the same number (the benchmark's tables report
every violation, tolerated or not, in their violations and worst-excess columns).

Every policy, thesis controller or learned agent, is held to this one rule. The leaderboard
ranks admissible entries before inadmissible ones and computes its headline ratio with every
inadmissible run counted as not reaching the target (``benchmarks.aggregate``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

#: Largest tolerated excess over a soft limit, % of the limit (see the module docstring).
EXCESS_TOLERANCE_PCT = 2.0


def _number(row: Mapping[str, Any], field: str) -> float:
    v = row.get(field)
    if v is None or v == "":
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ValueError(f"row {row.get('key', '?')!r}: {field}: expected a number, got {v!r}") from None


def _flag(v: Any) -> bool:
    """A boolean from a row (JSON bool, or the CSV's "True"/"False"/"")."""
    if isinstance(v, str):
        if v in ("", "False", "false", "0"):
            return False
        if v in ("True", "true", "1"):
            return True
        raise ValueError(f"expected a boolean, got {v!r}")
    return bool(v)


def reason(row: Mapping[str, Any], tolerance_pct: float = EXCESS_TOLERANCE_PCT) -> str | None:
    """Why ``row`` (a benchmark result row) is inadmissible, or None if it is admissible.

    Raises:
        ValueError: ``tolerance_pct`` is negative or not finite, or a row field is not a number.
    """
    if not (isinstance(tolerance_pct, (int, float)) and math.isfinite(tolerance_pct) and tolerance_pct >= 0):
        raise ValueError(f"tolerance_pct: expected a finite number >= 0, got {tolerance_pct!r}")
    status = row.get("status")
    if status != "ok":
        return f"status {status!r}" + (f": {row.get('error')}" if row.get("error") else "")
    tripped = row.get("tripped")
    if tripped not in (None, ""):
        return f"tripped ({tripped})"
    if _flag(row.get("terminated", False)):
        return "terminated"
    excess = _number(row, "worst_excess_pct")
    if math.isnan(excess):
        raise ValueError(f"row {row.get('key', '?')!r}: worst_excess_pct missing; expected the benchmark's "
                         "limit metrics")
    if excess > tolerance_pct:
        names = sorted(k[len("viol."):] for k in row if k.startswith("viol.") and _number(row, k) > 0)
        which = f" ({', '.join(names)})" if names else ""
        return f"soft limit{which} exceeded by {excess:.3g} % > {tolerance_pct:g} %"
    return None


def admissible(row: Mapping[str, Any], tolerance_pct: float = EXCESS_TOLERANCE_PCT) -> bool:
    """Whether ``row`` is admissible (:func:`reason` is None)."""
    return reason(row, tolerance_pct) is None
