"""Induction-motor predictive model: the Euler (N = 1) discretisation (2.58) of (2.56).

    x[n+1] = x[n] + h f(x[n], v⃗[n], T_l),   x = [i_α, i_β, ψ_rα, ψ_rβ, ω_r]   (thesis-notes §2.3, §2.4)

The right-hand side f is the plant's own (2.56) row function
(``qtoc_envs.physics.plants``, shared as the house rules allow); the discretisation is the
controllers' cheap one-step Euler, a separate code path from the plant's RK4 integrator.
f is affine in v⃗ with ∂(di⃗/dt)/∂v⃗ = I/(τ_σ r_σ) = I/(σL_s), so one evaluation at v⃗ = 0
(the *free* prediction) gives every candidate's prediction:

    i⃗[n+1](v⃗) = i⃗_free + (h/(σL_s)) v⃗,    ψ⃗[n+1], ω[n+1] independent of v⃗.

That is what FS-MPC (the seven switching states) and CS-MPC (v_0 … v_6) evaluate. Speeds
and angles are electrical (rad/s, rad); the held plant (``im_held``) keeps ω constant.
"""
from __future__ import annotations

import math

import numpy as np

# the compiled candidate predictions live with the env's inner loop (qtoc_envs.control.predict)
from qtoc_envs.control.predict import IM_CANDIDATES, im_candidate_currents  # noqa: F401
from qtoc_envs.physics.params import IMParams
from qtoc_envs.physics.plants import PLANTS

IM_PLANTS = ("im", "im_held")


class IMEulerModel:
    """One-step Euler predictor of (2.56) for the plant ``plant`` (``"im"`` or ``"im_held"``).

    Args:
        params: IM parameters. h: sampling period [s]. plant: which right-hand side.
    """

    def __init__(self, params: IMParams, h: float, plant: str = "im") -> None:
        if not isinstance(params, IMParams):
            raise ValueError(f"params: expected IMParams, got {type(params).__name__}")
        if plant not in IM_PLANTS:
            raise ValueError(f"plant: expected one of {IM_PLANTS}, got {plant!r}")
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ValueError(f"h: expected a positive sampling period [s], got {h!r}")
        self.params = params
        self.h = float(h)
        self.plant = plant
        self._rhs_row = PLANTS[plant].rhs_row
        self._candidates = IM_CANDIDATES[plant]
        self._kernel = params.kernel()
        #: ∂i⃗[n+1]/∂v⃗ = h/(σL_s) [A/V]
        self.b = self.h / (params.sigma * params.L_s)
        self._x = np.zeros(6)
        self._u = np.zeros(2)
        self._f = np.zeros(6)

    def free(self, i_alpha: float, i_beta: float, psi_alpha: float, psi_beta: float, omega: float,
             T_l: float = 0.0) -> tuple[float, float, float, float, float]:
        """Prediction at n+1 with v⃗ = 0: (i_α, i_β [A], ψ_α, ψ_β [Wb], ω [rad/s])."""
        x, f = self._x, self._f
        x[0], x[1], x[2], x[3], x[4] = i_alpha, i_beta, psi_alpha, psi_beta, omega
        self._u[0] = self._u[1] = 0.0
        self._rhs_row(x, self._u, float(T_l), self._kernel, f)
        h = self.h
        return (i_alpha + h * f[0], i_beta + h * f[1], psi_alpha + h * f[2], psi_beta + h * f[3],
                omega + h * f[4])

    def ahead(self, i_alpha: float, i_beta: float, psi_alpha: float, psi_beta: float, omega: float,
              v_alpha: float, v_beta: float, T_l: float = 0.0) -> tuple[float, float, float, float, float]:
        """The state one period ahead with v⃗ [V] held: the delay compensation's x̂[n+1] (§3.2.2).

        The same right-hand side (2.56), integrated by one classic RK4 step rather than Euler:
        the FS-MPC flux term (6.16) weighs |ψ| errors of 1e-5 Wb against the torque error, and
        the Euler step's error on x̂[n+1] alone made the IMFlux FS-MPC with ``delay=1`` trade
        0.65 N m torque spikes for it (t_target 92.9 ms against 47.1 ms with this step).
        """
        x = np.array([i_alpha, i_beta, psi_alpha, psi_beta, omega, 0.0])
        u = np.array([v_alpha, v_beta], dtype=np.float64)
        h, p, rhs, d = self.h, self._kernel, self._rhs_row, float(T_l)
        k1, k2, k3, k4 = (np.empty(6) for _ in range(4))
        rhs(x, u, d, p, k1)
        rhs(x + 0.5 * h * k1, u, d, p, k2)
        rhs(x + 0.5 * h * k2, u, d, p, k3)
        rhs(x + h * k3, u, d, p, k4)
        y = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return float(y[0]), float(y[1]), float(y[2]), float(y[3]), float(y[4])

    def candidates(self, x, T_l: float, v: np.ndarray) -> tuple[np.ndarray, float, float]:
        """For candidate voltages v (K, 2) [V] at the state x = (i_α, i_β, ψ_α, ψ_β, ω):
        (:func:`im_candidate_currents` (K, 4), ψ_d[n+1] = |ψ⃗[n+1]| [Wb], ω[n+1] (N = 1) [rad/s]),
        one compiled call (the same Euler step as :meth:`free`)."""
        return self._candidates(x[0], x[1], x[2], x[3], x[4], float(T_l), self._kernel, self.h, v, self.b)

    def step(self, i_alpha: float, i_beta: float, psi_alpha: float, psi_beta: float, omega: float,
             v_alpha: float, v_beta: float, T_l: float = 0.0) -> tuple[float, float, float, float, float]:
        """Prediction at n+1 with the voltage v⃗ [V] held over the period."""
        ia, ib, fa, fb, w = self.free(i_alpha, i_beta, psi_alpha, psi_beta, omega, T_l)
        return ia + self.b * v_alpha, ib + self.b * v_beta, fa, fb, w
