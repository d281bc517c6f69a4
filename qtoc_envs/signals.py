"""Physical signals of each plant family, computed from a batch of states.

``signals(family, x, params)`` returns a dict of (N,) arrays in SI units, electrical
angles and speeds: what observations, rewards, limits and metrics are built from.
"""
from __future__ import annotations

import numpy as np

from .physics.formulas import PY
from .physics.plants import im_torque, pmsm_dq_currents


def _pmsm(x: np.ndarray, m) -> dict[str, np.ndarray]:
    i_d, i_q = pmsm_dq_currents(x)
    return {
        "i_alpha": x[:, 0], "i_beta": x[:, 1], "i_mag": np.hypot(x[:, 0], x[:, 1]),
        "i_d": i_d, "i_q": i_q,
        "cos_theta": np.cos(x[:, 3]), "sin_theta": np.sin(x[:, 3]),
        "T_e": PY.pmsm_torque(m.p, m.psi_m, m.L_d, m.L_q, i_d, i_q),
    }


def pmsm_signals(x: np.ndarray, m) -> dict[str, np.ndarray]:
    """PMSM: currents (αβ, dq, magnitude) [A], cos/sin θ, ω [rad/s], θ [rad], T_e [N m]."""
    out = _pmsm(x, m)
    out.update(omega=x[:, 2], theta=x[:, 3])
    return out


def two_mass_signals(x: np.ndarray, t) -> dict[str, np.ndarray]:
    """Two-mass drive: the PMSM signals with ω_m, θ_m, T_s [N m], ω_l [rad/s]."""
    out = _pmsm(x, t.motor)
    out.update(omega_m=x[:, 2], theta_m=x[:, 3], theta=x[:, 3], T_s=x[:, 4], omega_l=x[:, 5])
    return out


def im_signals(x: np.ndarray, m) -> dict[str, np.ndarray]:
    """IM: currents [A], rotor flux (αβ, magnitude) [Wb], ω [rad/s], θ [rad], T_e [N m]."""
    return {
        "i_alpha": x[:, 0], "i_beta": x[:, 1], "i_mag": np.hypot(x[:, 0], x[:, 1]),
        "psi_alpha": x[:, 2], "psi_beta": x[:, 3], "psi": np.hypot(x[:, 2], x[:, 3]),
        "omega": x[:, 4], "theta": x[:, 5],
        "cos_theta": np.cos(x[:, 5]), "sin_theta": np.sin(x[:, 5]),
        "T_e": im_torque(x, m),
    }


def abstract_signals(x: np.ndarray, _p) -> dict[str, np.ndarray]:
    """Abstract systems: the states x0, x1, … themselves."""
    return {f"x{j}": x[:, j] for j in range(x.shape[1])}


