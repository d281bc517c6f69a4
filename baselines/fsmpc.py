"""FS-MPC, Fig 3.4: enumerate the actuation set through the predictive model, minimise a cost.

Horizon 1 (n_it = |𝒰| = 7 for a two-level VSI, (3.18); v_7 ≡ v_0). The piece is
generic: ``predict`` maps the (K, m) candidate inputs to (K, n) predicted states in one
vectorised call, ``cost`` maps those to (K,) costs. Candidates that break a hard
constraint can be masked out with ``feasible``; if none is feasible the unconstrained
arg-min is taken (the controller never returns nothing).

Ties go to the lowest index, i.e. to v_0 (no switching) for the drives and to the first
listed candidate for abstract systems.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from numba import njit

from .predict import current_within, pmsm_euler, pmsm_torque_errors


def fs_mpc_select(predict: Callable[[np.ndarray], np.ndarray], cost: Callable[[np.ndarray], np.ndarray],
                  candidates: np.ndarray,
                  feasible: Callable[[np.ndarray], np.ndarray] | None = None) -> int:
    """Index of the candidate whose prediction has the least cost (Fig 3.4).

    Args:
        predict: candidates (K, m) → predictions (K, n) (any array the cost takes).
        cost: predictions → (K,) costs.
        candidates: (K, m) the actuation set (e.g. :func:`baselines.predict.candidate_voltages`).
        feasible: optional predictions → (K,) bool; infeasible candidates are skipped.

    Returns:
        int: index into ``candidates`` (for the drives, the switching state 0–6).
    """
    pred = predict(candidates)
    c = np.asarray(cost(pred), dtype=np.float64)
    if c.shape != (len(candidates),):
        raise ValueError(f"cost: expected {len(candidates)} costs, got shape {c.shape}")
    return argmin_feasible(c, None if feasible is None else np.asarray(feasible(pred), dtype=bool))


def argmin_feasible(cost: np.ndarray, feasible: np.ndarray | None = None) -> int:
    """The arg-min of ``cost`` over the feasible entries (all entries if none is feasible)."""
    c = np.asarray(cost, dtype=np.float64)
    if feasible is None:
        return int(c.argmin())
    return int(_argmin_masked(c, np.asarray(feasible, dtype=np.bool_)))


@njit(cache=True)
def _argmin_masked(cost: np.ndarray, ok: np.ndarray) -> int:
    if ok.shape[0] != cost.shape[0]:
        raise ValueError("_argmin_masked: cost and ok differ in length")
    best, best_ok = 0, False
    for j in range(cost.shape[0]):
        if ok[j] and (not best_ok or cost[j] < cost[best]):
            best, best_ok = j, True
        elif not best_ok and cost[j] < cost[best]:
            best = j
    return best


@njit(cache=True)
def fs_torque_choice(pred: np.ndarray, e: np.ndarray, t_ref: float, lam2: float, i_max: float,
                     T_max: float) -> int:
    """FS-MPC torque + MTPA choice (4.5) among the switching states that keep |i⃗| ≤ î and
    |T_e| ≤ T̂_e at n + 1 (only |i⃗| ≤ î if none does; any state if none of those does).

    Args:
        pred: (K, 4) predicted currents (:meth:`PMSMPolicy.predictions`). e: (K, 2) the errors
            (4.4) [T_e − T_e*, MTPA residual] on them. t_ref: T_e* [N m]. lam2: λ² of (4.6).
        i_max: î [A]. T_max: T̂_e [N m].
    """
    if e.shape[0] != pred.shape[0] or e.shape[1] < 2 or pred.shape[1] < 2:
        raise ValueError("fs_torque_choice: pred must be (K, 4) and e (K, 2)")
    k = pred.shape[0]
    cost = np.empty(k)
    ok_i = current_within(pred, i_max)
    ok = np.empty(k, dtype=np.bool_)
    any_ok = False
    for j in range(k):
        cost[j] = e[j, 0] * e[j, 0] + lam2 * (e[j, 1] * e[j, 1])
        ok[j] = ok_i[j] and abs(e[j, 0] + t_ref) <= T_max
        any_ok = any_ok or ok[j]
    return _argmin_masked(cost, ok if any_ok else ok_i)


@njit(cache=True)
def fs_torque_step(i_a: float, i_b: float, w: float, th: float, v: np.ndarray, r_s: float, psi_m: float,
                   L_d: float, L_q: float, p: float, h: float, th_eval: float, t_ref: float, lam2: float,
                   i_max: float, T_max: float) -> tuple[int, float]:
    """The FS-MPC torque + MTPA decision in one compiled call: the Euler predictions (3.12)–(3.13)
    for the candidate voltages ``v`` (``pmsm_euler``), the errors (4.4) (``pmsm_torque_errors``)
    and :func:`fs_torque_choice`. Returns (index, T_e⁺ − T_e* of that candidate [N m])."""
    pred = pmsm_euler(i_a, i_b, w, th, v, r_s, psi_m, L_d, L_q, h, th_eval)
    e = pmsm_torque_errors(pred, t_ref, p, psi_m, L_d, L_q)
    k = fs_torque_choice(pred, e, t_ref, lam2, i_max, T_max)
    return k, e[k, 0]
