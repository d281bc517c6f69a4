"""The thesis's predictive controllers as compiled pieces: CS-MPC, FS-MPC, the IM costs.

Shared by ``baselines`` and the inner loop of ``command="torque"`` (:mod:`qtoc_envs.control.inner`).

CS-MPC, Fig 4.5 and (4.12)–(4.15): a linear combination of predictions in the error plane.

Given the predicted errors ``e_k = g(f(x[n], v_k))`` of the seven distinct switching
states (k = 0 … 6, v_7 ≡ v_0; ``e_0`` the zero-vector prediction):

1. target direction ``t = −e_0``; for each adjacent active pair (a, b) in hexagon order
   (1,3), (3,2), (2,6), (6,4), (4,5), (5,1) the pair is valid if
   ``[(e_a−e_0)×t]·[(e_b−e_0)×t] ≤ 0`` and ``(e_a−e_0)·t > 0`` and ``(e_b−e_0)·t > 0`` (4.12);
2. solve ``[(e_a−e_0) (e_b−e_0)] d′ = −e_0`` (4.13);
3. ``d = d′`` if ``d′_a + d′_b ≤ 1``, else ``d′/(d′_a + d′_b)`` (4.15): the target is outside
   the hexagon, go to its boundary along the ray from e_0;
4. ``v⃗* = d_a v⃗_a + d_b v⃗_b`` (4.14), then SVM (the env's continuous actuation).

If no pair qualifies (e.g. e_0 ≈ 0) v_0 is applied (thesis-notes §4.3 [NOTE]). The validity
rests on the dynamics being linear over one period. The SVM schemes of the thesis keep
``|v⃗*| ≤ û_CS = 0.9 (√3/3) v_dc`` ((6.5), (7.15)); :func:`cs_mpc_voltage` takes that
bound as ``v_max`` and scales a longer v* back along its ray, which (the error map being
affine over a period) is the ray from e_0 towards the target, as in (4.15).

FS-MPC (Fig 3.4): the arg-min of a cost over the seven distinct switching states (ties to
the lowest index, i.e. v_0), skipping those whose prediction breaks a hard constraint (all
of them if none is feasible): :func:`argmin_masked`, the torque + MTPA choice (4.5)
:func:`fs_torque_choice` and the IM torque + flux cost (6.16)–(6.22) :func:`torque_flux_cost`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .predict import current_within, pmsm_euler, pmsm_torque_errors

#: Adjacent active vectors in counter-clockwise hexagon order (thesis-notes §2.1, §4.3).
HEXAGON_PAIRS = np.array([(1, 3), (3, 2), (2, 6), (6, 4), (4, 5), (5, 1)], dtype=np.int64)


@njit(cache=True)
def cs_mpc_duties(e: np.ndarray) -> tuple[int, int, float, float]:
    """Pair selection (4.12), solve (4.13) and scaling (4.15) on predicted errors e (7, 2).

    Returns:
        (a, b, d_a, d_b): the switching states of the pair and their shares of the period;
        (0, 0, 0.0, 0.0) when no pair qualifies (apply v_0).
    """
    t0 = -e[0, 0]
    t1 = -e[0, 1]
    for j in range(6):
        a = HEXAGON_PAIRS[j, 0]
        b = HEXAGON_PAIRS[j, 1]
        A0 = e[a, 0] - e[0, 0]
        A1 = e[a, 1] - e[0, 1]
        B0 = e[b, 0] - e[0, 0]
        B1 = e[b, 1] - e[0, 1]
        cross_a = A0 * t1 - A1 * t0
        cross_b = B0 * t1 - B1 * t0
        if cross_a * cross_b <= 0.0 and A0 * t0 + A1 * t1 > 0.0 and B0 * t0 + B1 * t1 > 0.0:
            det = A0 * B1 - A1 * B0
            if det == 0.0:
                continue
            da = (t0 * B1 - t1 * B0) / det
            db = (A0 * t1 - A1 * t0) / det
            da = max(da, 0.0)
            db = max(db, 0.0)
            s = da + db
            if s > 1.0:
                da /= s
                db /= s
            return a, b, da, db
    return 0, 0, 0.0, 0.0


@njit(cache=True)
def cs_mpc_voltage(e: np.ndarray, voltages: np.ndarray, v_max: float) -> np.ndarray:
    """v⃗* (4.14) [V] from predicted errors e (7, 2) and the candidate voltages (7, 2) [V].

    ``v_max`` > 0 bounds |v⃗*| (û_CS of (6.5)/(7.15)); pass ``np.inf`` for the bare hexagon.
    """
    a, b, da, db = cs_mpc_duties(e)
    out = np.zeros(2)
    out[0] = da * voltages[a, 0] + db * voltages[b, 0]
    out[1] = da * voltages[a, 1] + db * voltages[b, 1]
    mag = np.hypot(out[0], out[1])
    if mag > v_max:
        out *= v_max / mag
    return out


@njit(cache=True)
def argmin_masked(cost: np.ndarray, ok: np.ndarray) -> int:
    """The arg-min of ``cost`` over the entries with ``ok`` (over all entries if none is ok)."""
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
    k = pred.shape[0]
    cost = np.empty(k)
    ok_i = current_within(pred, i_max)
    ok = np.empty(k, dtype=np.bool_)
    any_ok = False
    for j in range(k):
        cost[j] = e[j, 0] * e[j, 0] + lam2 * (e[j, 1] * e[j, 1])
        ok[j] = ok_i[j] and abs(e[j, 0] + t_ref) <= T_max
        any_ok = any_ok or ok[j]
    return argmin_masked(cost, ok if any_ok else ok_i)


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


@njit(cache=True)
def clipped_switching_term(e1: float, e0: float, tau: float, x0_max: float, d: float) -> float:
    """``ẽ_1 + sgn(e_0) τ e_0²`` of (5.15)–(5.16): the distance to the switching curve (5.8),
    with ẽ_1 = clip(e_1, −τ(x̂_0 − d)², τ(x̂_0 + d)²) (corrected (5.13)/(5.14), erratum 13)."""
    e1c = min(max(e1, -tau * (x0_max - d) ** 2), tau * (x0_max + d) ** 2)
    return e1c + np.sign(e0) * tau * e0 * e0


@njit(cache=True)
def torque_flux_cost(pred: np.ndarray, psi_d: float, T_ref: float, psi_ref: float, kt: float,
                     tau: float, i_max: float, L_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(6.16)–(6.22) on predictions (K, 4) [i_α, i_β, i_d, i_q] with ψ_d[n+1]; and |i⃗| ≤ î.

    ``F_c = e_Te² + λ²|ẽ_ψ + sgn(e_id) τ e_id²|``, e_Te = kt i_q − T_e* (6.17), e_ψ = ψ_d − |ψ|*
    (6.18), e_id = i_d − |ψ|*/L_m (6.19), x̂_0 = î (6.20), λ² = kt²/τ (erratum 17).
    Returns (costs (K,), feasible (K,)).
    """
    k = pred.shape[0]
    cost = np.empty(k)
    ok = np.empty(k, dtype=np.bool_)
    id_ref = psi_ref / L_m
    lam2 = kt * kt / tau
    for j in range(k):
        e_te = kt * pred[j, 3] - T_ref
        sw = clipped_switching_term(psi_d - psi_ref, pred[j, 2] - id_ref, tau, i_max, id_ref)
        cost[j] = e_te * e_te + lam2 * abs(sw)
        ok[j] = pred[j, 0] ** 2 + pred[j, 1] ** 2 <= i_max * i_max
    return cost, ok


@njit(cache=True)
def torque_flux_errors(pred: np.ndarray, kt: float, T_ref: float, id_ref: float) -> np.ndarray:
    """e = g(x⁺) of (6.23)/(8.18) for predictions (K, 4): [kt i_q − T_e*, i_d − i_d*] → (K, 2)."""
    k = pred.shape[0]
    e = np.empty((k, 2))
    for j in range(k):
        e[j, 0] = kt * pred[j, 3] - T_ref
        e[j, 1] = pred[j, 2] - id_ref
    return e
