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

# the compiled choices live with the env's inner loop (qtoc_envs.control)
from qtoc_envs.control.mpc import argmin_masked, fs_torque_choice, fs_torque_step  # noqa: F401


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
    return int(argmin_masked(c, np.asarray(feasible, dtype=np.bool_)))

