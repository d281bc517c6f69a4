"""CS-MPC, Fig 4.5 and (4.12)–(4.15): a linear combination of predictions in the error plane.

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
"""
from __future__ import annotations

import numpy as np
from numba import njit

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


def voltage_to_action(v: np.ndarray, v_dc: float) -> np.ndarray:
    """The env's continuous action of an αβ voltage reference [V]: v*/(2v_dc/3), float32 in [-1, 1]."""
    s = 1.5 / v_dc
    return np.array([min(max(float(v[0]) * s, -1.0), 1.0), min(max(float(v[1]) * s, -1.0), 1.0)],
                    dtype=np.float32)
