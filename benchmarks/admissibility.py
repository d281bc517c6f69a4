"""Admissibility of a benchmark run: did the policy stay within the task's operating limits?

A run (one policy on one case) is **inadmissible** when

* it did not finish (``status`` other than "ok": the policy raised),
* the episode ended on a trip or a numerical blow-up (``tripped`` / ``terminated``: the
  drive's hard limits, ``qtoc_envs.tasks.Limit.trip``), or
* a soft operating limit (``Limit.soft``: |i| ≤ I_max, |ω| ≤ ω_max of the position drive,
  |x_0| ≤ x̂_0 of the abstract systems, …) was exceeded by more than the tolerance
  (:func:`tolerance`, % of the limit) on any sample (``worst_excess_pct``, from
  ``benchmarks.metrics``).

The tolerance is the excess a controller that respects the limit at its decisions cannot avoid:

* **Drives** (:data:`EXCESS_TOLERANCE_PCT`, per actuation):

  * ``continuous``: 2 %. The averaged SVM voltage lets a controller hold the current on its
    limit; the thesis's continuous controllers stay within 0.03 % of it on their thesis steps.
  * ``finite``: 10 %. One switching state held for one period moves the PMSM current by about
    (2/3) v_dc h / L_d = (2/3 · 565 V · 30.7 µs) / 8.4 mH ≈ 1.4 A, 14 % of î = 10 A, so a
    controller that bounds the current it predicts still lands past the limit by part of that
    step: the thesis FS-MPC measures 5.2 % (torque + MTPA) and 6.1 % (current control) on the
    PMSM torque step, the two-mass SQTOC over FS-MPC 4.8 % on its T_s step.

* **Abstract systems** (double and triple integrator, abstract two-mass system): none beyond
  rounding, :data:`EXACT_TOLERANCE_PCT` (the metric's own ``LIMIT_TOLERANCE``, 1e-4 %). Their
  limited states follow the model exactly (x_0 integrates the input, ẋ_0 = u/τ_0, and a finite
  step moves it by exactly hû/τ_0), so a controller that keeps its predictions within the
  limits keeps the env within them; the thesis controllers exceed none on any case.

The certified bounds cover every admissible run: the band LP of the abstract systems holds
their limits widened by ``band_lp.RELAX`` (1e-6 ≥ the rounding share), and the PMSMTorque
relaxation (``benchmarks.pmsm_bounds``) holds the current circle widened by the drive
tolerance of the actuation, so no admissible run can come out below a certified bound.

Every policy, thesis controller or learned agent, is held to this one rule. The leaderboard
ranks admissible entries before inadmissible ones and computes its headline ratio with every
inadmissible run counted as not reaching the target (``benchmarks.aggregate``).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from qtoc_envs import checks
from qtoc_envs.tasks import TASKS

from .metrics import LIMIT_TOLERANCE

#: Largest tolerated excess over a soft limit of a drive per actuation, % of the limit (module docstring).
EXCESS_TOLERANCE_PCT = {"continuous": 2.0, "finite": 10.0}
#: The tolerated excess over a soft limit of an abstract system, % of the limit: rounding only
#: (``benchmarks.metrics.LIMIT_TOLERANCE``; module docstring).
EXACT_TOLERANCE_PCT = 100.0 * LIMIT_TOLERANCE


def tolerance(actuation: str, env_id: str) -> float:
    """The tolerated soft-limit excess [% of the limit] of a run of ``env_id`` (a registered
    qtoc id) with ``actuation``: :data:`EXACT_TOLERANCE_PCT` on the abstract systems, else
    :data:`EXCESS_TOLERANCE_PCT` of the actuation.

    Raises:
        ValueError: ``actuation`` or ``env_id`` unknown.
    """
    if not isinstance(actuation, str) or actuation not in EXCESS_TOLERANCE_PCT:
        raise ValueError(f"actuation: expected one of {sorted(EXCESS_TOLERANCE_PCT)}, got {actuation!r}")
    task = TASKS.get(env_id) if isinstance(env_id, str) else None
    if task is None:
        raise ValueError(f"env_id: expected a registered qtoc id ({', '.join(TASKS)}), got {env_id!r}")
    return EXACT_TOLERANCE_PCT if task.is_abstract else EXCESS_TOLERANCE_PCT[actuation]


def _missing(v: Any) -> bool:
    """An absent row field: None (JSON), "" (the CSV) or NaN (an empty cell as pandas reads it)."""
    return v is None or (isinstance(v, str) and v == "") or (isinstance(v, float) and math.isnan(v))


def _number(row: Mapping[str, Any], field: str) -> float:
    v = row.get(field)
    if _missing(v):
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        raise ValueError(f"row {row.get('key', '?')!r}: {field}: expected a number, got {v!r}") from None


def _flag(v: Any) -> bool:
    """A boolean from a row (JSON bool, or the CSV's "True"/"False"/"", or NaN for an empty cell)."""
    if isinstance(v, float) and math.isnan(v):
        return False
    if isinstance(v, str):
        if v in ("", "False", "false", "0"):
            return False
        if v in ("True", "true", "1"):
            return True
        raise ValueError(f"expected a boolean, got {v!r}")
    return bool(v)


def reason(row: Mapping[str, Any], tolerance_pct: float | None = None) -> str | None:
    """Why ``row`` (a benchmark result row) is inadmissible, or None if it is admissible.

    ``tolerance_pct``: the tolerated excess [% of the limit]; default :func:`tolerance` of the
    row's actuation and env.

    Raises:
        ValueError: ``tolerance_pct`` is negative or not finite, the row's actuation or env
            unknown, or a row field is not a number.
        TypeError: ``row`` is not a mapping.

    An absent field is None (JSON), "" (the CSV) or NaN (an empty cell as pandas reads the CSV).
    """
    if not isinstance(row, Mapping):
        raise TypeError(f"row: expected a mapping of a result row's fields, got {type(row).__name__}")
    if tolerance_pct is None:
        tolerance_pct = tolerance(row.get("actuation"), row.get("env"))
    if not (checks.is_number(tolerance_pct) and math.isfinite(tolerance_pct) and tolerance_pct >= 0):
        raise ValueError(f"tolerance_pct: expected a finite number >= 0, got {tolerance_pct!r}")
    status = row.get("status")
    if status != "ok":
        return f"status {status!r}" + ("" if _missing(row.get("error")) else f": {row.get('error')}")
    tripped = row.get("tripped")
    if not _missing(tripped):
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


def admissible(row: Mapping[str, Any], tolerance_pct: float | None = None) -> bool:
    """Whether ``row`` is admissible (:func:`reason` is None)."""
    return reason(row, tolerance_pct) is None
