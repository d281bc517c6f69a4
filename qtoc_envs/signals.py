"""Physical signals of each plant family, computed from a batch of states, and the same
signals as a compiled row in the same operation order (the fused step kernel's).

``pmsm_signals(x, params)`` etc. return a dict of (N,) arrays in SI units, electrical angles
and speeds: what observations, rewards, limits and metrics are built from. ``pmsm_signals_row``
etc. write one state row's signals into the slots ``PMSM_SLOTS`` etc.;
``tests/test_vector.py`` checks the two forms agree. The family record
(:mod:`qtoc_envs.families`) names both for each family.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .physics.formulas import PY, im_torque as im_torque_formula, pmsm_torque, to_dq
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


# ----------------------------------------------------------------------------- compiled rows
#: The slots of each compiled signal row below; a drive's last slot is the encoder angle of the
#: measured mode (filled by the fused step kernel, ``qtoc_envs.kernels``).
_PMSM_SIG = ("i_alpha", "i_beta", "i_mag", "i_d", "i_q", "cos_theta", "sin_theta", "T_e")
PMSM_SLOTS = _PMSM_SIG + ("omega", "theta", "theta_encoder")
TWO_MASS_SLOTS = _PMSM_SIG + ("omega_m", "theta_m", "theta", "T_s", "omega_l", "theta_encoder")
IM_SLOTS = ("i_alpha", "i_beta", "i_mag", "psi_alpha", "psi_beta", "psi", "omega", "theta",
            "cos_theta", "sin_theta", "T_e", "theta_encoder")


@njit(cache=True, inline="always")
def _pmsm_common(x, m, s):
    """The shared PMSM signals of :func:`_pmsm`: currents, dq currents, cos/sin θ, T_e (2.30)."""
    c = np.cos(x[3])
    sn = np.sin(x[3])
    i_d, i_q = to_dq(c, sn, x[0], x[1])
    s[0] = x[0]
    s[1] = x[1]
    s[2] = np.hypot(x[0], x[1])
    s[3] = i_d
    s[4] = i_q
    s[5] = c
    s[6] = sn
    s[7] = pmsm_torque(m.p, m.psi_m, m.L_d, m.L_q, i_d, i_q)


@njit(cache=True, inline="always")
def pmsm_signals_row(x, m, s):
    """:func:`pmsm_signals` for one row into ``s`` (slots :data:`PMSM_SLOTS`)."""
    _pmsm_common(x, m, s)
    s[8] = x[2]
    s[9] = x[3]


@njit(cache=True, inline="always")
def two_mass_signals_row(x, m, s):
    """:func:`two_mass_signals` for one row (``m``: the two-mass kernel, motor fields; :data:`TWO_MASS_SLOTS`)."""
    _pmsm_common(x, m, s)
    s[8] = x[2]
    s[9] = x[3]
    s[10] = x[3]
    s[11] = x[4]
    s[12] = x[5]


@njit(cache=True, inline="always")
def im_signals_row(x, m, s):
    """:func:`im_signals` for one row (:data:`IM_SLOTS`); T_e (2.57) = (3/2) p k_r (ψ⃗_r × i⃗_s)."""
    s[0] = x[0]
    s[1] = x[1]
    s[2] = np.hypot(x[0], x[1])
    s[3] = x[2]
    s[4] = x[3]
    s[5] = np.hypot(x[2], x[3])
    s[6] = x[4]
    s[7] = x[5]
    s[8] = np.cos(x[5])
    s[9] = np.sin(x[5])
    s[10] = im_torque_formula(m.p, m.k_r, x[2], x[3], x[0], x[1])


@njit(cache=True, inline="always")
def abstract_signals_row(x, m, s):
    """:func:`abstract_signals` for one row: the states themselves (slots x0, x1, …)."""
    for j in range(x.shape[0]):
        s[j] = x[j]
