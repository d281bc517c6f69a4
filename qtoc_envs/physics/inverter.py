"""Two-level voltage-source inverter: switching states, Clarke/Park, SVM (thesis-notes §2.1).

Switching state ``k`` is the binary number ``s_c s_b s_a`` (so ``s_a = k & 1``), as the
thesis numbers its vectors v_0 … v_7 (2.4). Voltages are phase quantities in the
amplitude-invariant αβ frame (Clarke (2.2)); all functions take a leading batch axis.
"""
from __future__ import annotations

import math

import numpy as np

SQRT3 = math.sqrt(3.0)
#: Clarke transform (2.2), amplitude invariant.
CLARKE = (2.0 / 3.0) * np.array([[1.0, -0.5, -0.5], [0.0, SQRT3 / 2, -SQRT3 / 2]])
#: Its pseudo-inverse (2.3): αβ → abc.
CLARKE_INV = np.array([[1.0, 0.0], [-0.5, SQRT3 / 2], [-0.5, -SQRT3 / 2]])
#: Phase switch states (s_a, s_b, s_c) of v_0 … v_7, shape (8, 3).
SWITCH_STATES = np.array([[(k >> j) & 1 for j in range(3)] for k in range(8)], dtype=float)
#: αβ voltage of v_0 … v_7 per volt of dc link, shape (8, 2): v_k = v_dc T_αβ s (2.4).
VECTORS = SWITCH_STATES @ CLARKE.T
#: Active vectors in counter-clockwise hexagon order, v_1 at 0°, v_3 at 60°, …
HEXAGON_ORDER = (1, 3, 2, 6, 4, 5)


def switching_voltage(k: np.ndarray, v_dc: float) -> np.ndarray:
    """αβ voltage [V] of switching states ``k`` (ints 0–7, shape (N,)) → (N, 2)."""
    return v_dc * VECTORS[np.asarray(k)]


def clarke(x_abc: np.ndarray) -> np.ndarray:
    """abc → αβ, (N, 3) → (N, 2)."""
    return np.asarray(x_abc) @ CLARKE.T


def inverse_clarke(x_ab: np.ndarray) -> np.ndarray:
    """αβ → abc, (N, 2) → (N, 3)."""
    return np.asarray(x_ab) @ CLARKE_INV.T


def park(x_ab: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """αβ → dq: T(θ)ᵀ x, with θ the electrical angle [rad]; (N, 2), (N,) → (N, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * x_ab[..., 0] + s * x_ab[..., 1], -s * x_ab[..., 0] + c * x_ab[..., 1]], axis=-1)


def inverse_park(x_dq: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """dq → αβ: T(θ) x, with θ the electrical angle [rad]; (N, 2), (N,) → (N, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * x_dq[..., 0] - s * x_dq[..., 1], s * x_dq[..., 0] + c * x_dq[..., 1]], axis=-1)


def _sector_times(v_ref: np.ndarray, v_dc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sector index (0–5) and the active-vector durations δ_a, δ_b (fractions of h), (2.8)."""
    v_ref = np.asarray(v_ref, dtype=float)
    phi = np.arctan2(v_ref[..., 1], v_ref[..., 0]) % (2 * math.pi)
    sector = np.minimum((phi // (math.pi / 3)).astype(int), 5)
    gamma = phi - sector * (math.pi / 3)
    mag = np.hypot(v_ref[..., 0], v_ref[..., 1]) / (2.0 * v_dc / 3.0)
    s60 = SQRT3 / 2
    delta_a = mag * np.sin(math.pi / 3 - gamma) / s60
    delta_b = mag * np.sin(gamma) / s60
    return sector, delta_a, delta_b


def project_to_hexagon(v_ref: np.ndarray, v_dc: float) -> np.ndarray:
    """Scale references outside the hexagon back onto its boundary along the ray (N, 2) → (N, 2).

    References inside (δ_a + δ_b ≤ 1) are returned unchanged.
    """
    v_ref = np.asarray(v_ref, dtype=float)
    _, da, db = _sector_times(v_ref, v_dc)
    scale = np.maximum(da + db, 1.0)
    return v_ref / scale[..., None]


def svm_duty_cycles(v_ref: np.ndarray, v_dc: float) -> np.ndarray:
    """Per-phase duty cycles (N, 3) in [0, 1] that synthesise ``v_ref`` (N, 2) [V] on average.

    Sector-based SVM (2.8)–(2.11) in its general per-phase form (thesis-notes §2.1, erratum 5):
    ``d_x = δ_a s_x(v_a) + δ_b s_x(v_b) + δ_0/2``, the zero time split evenly between
    v_0 and v_7. References outside the hexagon are first projected onto it.
    """
    v = project_to_hexagon(v_ref, v_dc)
    sector, da, db = _sector_times(v, v_dc)
    order = np.array(HEXAGON_ORDER)
    va = SWITCH_STATES[order[sector]]
    vb = SWITCH_STATES[order[(sector + 1) % 6]]
    d0 = np.clip(1.0 - da - db, 0.0, 1.0)
    return np.clip(da[..., None] * va + db[..., None] * vb + 0.5 * d0[..., None], 0.0, 1.0)


def duty_voltage(duty: np.ndarray, v_dc: float) -> np.ndarray:
    """Period-average αβ voltage [V] of per-phase duty cycles (N, 3): v_dc T_αβ d (2.7)."""
    return v_dc * (np.asarray(duty) @ CLARKE.T)


def pwm_segments(duty: np.ndarray, v_dc: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre-aligned PWM within one period: 7 segments of constant voltage.

    Phase x is on during the central ``d_x`` share of the period (triangular carrier
    sampled at its extremes, Fig 4.7), so each period starts and ends in v_0 and the
    sampled current is the carrier-peak value.

    Returns:
        fractions: (N, 7) segment durations as shares of the period (sum 1).
        voltages: (N, 7, 2) αβ voltage [V] of each segment.
    """
    duty = np.asarray(duty, dtype=float)
    n = duty.shape[0]
    on = 0.5 * (1.0 - duty)                      # switch-on instant of each phase
    edges = np.sort(np.concatenate([on, 1.0 - on], axis=1), axis=1)   # (N, 6)
    bounds = np.concatenate([np.zeros((n, 1)), edges, np.ones((n, 1))], axis=1)  # (N, 8)
    fractions = np.diff(bounds, axis=1)
    mid = 0.5 * (bounds[:, :-1] + bounds[:, 1:])  # (N, 7)
    states = (mid[:, :, None] >= on[:, None, :]) & (mid[:, :, None] <= 1.0 - on[:, None, :])
    voltages = v_dc * (states.astype(float) @ CLARKE.T)
    return fractions, voltages
