"""Induction-motor state observer for measured mode: the App. B current model and the
encoder speed.

The current-model rotor-flux observer (App. B, (B.1)–(B.5); thesis-notes §12) integrates

    τ_r dψ̂⃗_r/dt + ψ̂⃗_r = L_m i⃗_s + J ω_r τ_r ψ̂⃗_r            (B.1) = (2.44)

from the measured stator currents and the rotor speed. The thesis discretises it with the
Euler rule of §2.4 ((B.2) "implemented using the discrete version of (B.1)").

Discretisation (a finding, tested in ``tests/test_flux_observer.py``): the literal
forward-Euler step in the stationary frame,
``ψ̂[n+1] = ψ̂[n] + (h/τ_r)((J ω τ_r − I) ψ̂[n] + L_m i⃗[n])``, integrates the rotation
``J ω ψ̂`` with the growth factor √(1 + (ωh)²) per step. At h = 46.088 µs and ω = 2π·50 rad/s
that growth ((ωh)²/2 ≈ 1.0e-4 per step) is half the decay h/τ_r ≈ 2.2e-4, and the steady-state
estimate is 1.13 Wb for a true 0.6 Wb (1.46× at h = 30.725 µs). thesis-notes §12 marks (B.1)–(B.5)
[OK] as equations; the equations are right, the stationary-frame Euler is not usable at speed.
The default (``rotation="exact"``) applies the same Euler step to the decay and the current
input, i.e. in rotor coordinates where (B.1) has no rotation term, and turns the result by
the measured rotor-angle increment Δθ = θ[n+1] − θ[n] (= ω h):

    ψ̂[n+1] = T(Δθ) ((1 − h/τ_r) ψ̂[n] + (h/τ_r) L_m i⃗_s[n]).

The speed therefore enters as the encoder angle difference, as in Fig 6.3's observer block.
``rotation="euler"`` keeps the literal stationary-frame (B.2) for comparison.

Then (B.3) θ̃_k = atan2(ψ̂_β, ψ̂_α) and (B.4)/(B.5) give dq quantities ([OCR] App. B's title
says "stator flux"; it estimates the rotor flux).

The speed for the controllers comes from the encoder angle (Fig 6.3 uses the difference
quotient ω[k] ≈ (θ[k] − θ[k−1])/h). With the IM's 1024-line quadrature encoder one count is
2π/4096 rad, i.e. 50 rad/s per count over one 30.725 µs period, far too coarse for the
time-optimal costs, whose gain near the target is unbounded (e_Te = √(|e_ω|/τ_ω): 0.1 rad/s
of speed noise asks for 5.7 N m). :class:`EncoderSpeed` therefore defaults to a tracking
observer driven by the encoder angle error and the model torque (which also estimates the
load, as the EKF's (A.1) does); the difference quotient over a window stays available.
Angles and speeds are electrical (rad, rad/s).
"""
from __future__ import annotations

import math
from collections import deque

from qtoc_envs import checks
from qtoc_envs.physics.formulas import PY
from qtoc_envs.physics.params import IMParams

ROTATIONS = ("exact", "euler")


class CurrentModelFluxObserver:
    """App. B rotor-flux observer, one Euler period per :meth:`update`.

    Args:
        params: the IM parameters (Table 2.2 by default in the envs).
        h: sampling period [s].
        rotation: ``"exact"`` (rotor-frame Euler, rotation by Δθ; default) or ``"euler"``
            (the literal stationary-frame (B.2); biased at speed, see the module docstring).
        prefix: put before ``rotation`` in its error (the IM controllers' ``observer_``).
    """

    def __init__(self, params: IMParams, h: float, rotation: str = "exact", *, prefix: str = "") -> None:
        if not isinstance(params, IMParams):
            raise ValueError(f"params: expected IMParams, got {type(params).__name__}")
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ValueError(f"h: expected a positive sampling period [s], got {h!r}")
        checks.choice(f"{prefix}rotation", rotation, ROTATIONS)
        self.params = params
        self.h = float(h)
        self.rotation = rotation
        self._a = self.h / params.tau_r
        self.psi_alpha = 0.0
        self.psi_beta = 0.0

    def reset(self, psi_alpha: float = 0.0, psi_beta: float = 0.0) -> None:
        """Set the estimate [Wb]."""
        self.psi_alpha = float(psi_alpha)
        self.psi_beta = float(psi_beta)

    def reset_steady(self, i_alpha: float, i_beta: float) -> None:
        """Start from the standstill steady state ψ̂ = L_m i⃗_s (exact for a machine at rest in
        steady state, magnetised or not, and for a zero-slip start). With noisy current
        samples (the env's ``current_noise`` σ) the start carries an error of about L_m σ
        (16 mWb at σ = 0.05 A), which decays with τ_r = 207 ms like any other."""
        self.reset(self.params.L_m * i_alpha, self.params.L_m * i_beta)

    def peek(self, i_alpha: float, i_beta: float, dtheta: float) -> tuple[float, float]:
        """The estimate ψ̂[n+1] (α, β) [Wb] that :meth:`update` with these arguments would give,
        without taking the step (the delay compensation's flux one sample ahead, §3.2.2)."""
        a = self._a
        fa, fb = self.psi_alpha, self.psi_beta
        lm = self.params.L_m
        if self.rotation == "exact":
            qa = (1.0 - a) * fa + a * lm * i_alpha
            qb = (1.0 - a) * fb + a * lm * i_beta
            return PY.to_alphabeta(math.cos(dtheta), math.sin(dtheta), qa, qb)
        # literal (B.2): ψ̂ += (h/τ_r)((Jωτ_r − I)ψ̂ + L_m i⃗), ω τ_r h/τ_r = Δθ
        return fa + a * (lm * i_alpha - fa) - dtheta * fb, fb + a * (lm * i_beta - fb) + dtheta * fa

    def update(self, i_alpha: float, i_beta: float, dtheta: float) -> tuple[float, float]:
        """Advance ψ̂ from sample n to n+1 with the current i⃗_s[n] [A] and the rotor-angle
        increment Δθ = θ[n+1] − θ[n] = ω h [rad el.]; returns ψ̂[n+1] (α, β) [Wb]."""
        self.psi_alpha, self.psi_beta = self.peek(i_alpha, i_beta, dtheta)
        return self.psi_alpha, self.psi_beta

    @property
    def angle(self) -> float:
        """θ̃_k = atan2(ψ̂_β, ψ̂_α) (B.3) [rad el.]."""
        return math.atan2(self.psi_beta, self.psi_alpha)

    @property
    def magnitude(self) -> float:
        """|ψ̂⃗_r| [Wb]."""
        return math.hypot(self.psi_alpha, self.psi_beta)

    def to_dq(self, x_alpha: float, x_beta: float) -> tuple[float, float]:
        """(B.4)/(B.5): T(θ̃_k)ᵀ x⃗, for currents or voltages."""
        th = self.angle
        return PY.to_dq(math.cos(th), math.sin(th), x_alpha, x_beta)


#: :class:`EncoderSpeed`'s default tracking bandwidth ω_o [rad/s] and difference window M [samples].
SPEED_BANDWIDTH = 2 * math.pi * 20
SPEED_WINDOW = 32


class EncoderSpeed:
    """Rotor angle, speed and load torque from quantised encoder cos/sin θ (electrical).

    ``method="tracking"`` (default): a third-order observer on the encoder angle with the
    mechanical model (2.50) and the constant-load model (A.1) dT_l/dt = 0,

        θ̂' = ω̂ + l_1 e,   ω̂' = (p/J_m)(T̂_e − T̂_l) + l_2 e,   T̂_l' = −l_3 e,   e = θ_enc − θ̂,

    with all three error poles at −ω_o (l_1 = 3ω_o, l_2 = 3ω_o², l_3 = ω_o³ J_m/p), stepped
    once per period (predict with T̂_e of the last period, correct with the new angle). ω̂ is 0
    at the first sample and starts from the one-period difference at the second. The
    speed still comes from encoder angle differences (the innovation e), but the model
    carries it between counts, so the count quantisation (≈ 0.4 mrad here) reaches ω̂ only
    through the ω_o filter and the estimate has no lag under acceleration. With
    ``held=True`` (speed held by a load machine) the model input is 0 and T̂_l absorbs any
    drift.

    ``method="difference"``: Fig 6.3's difference quotient over ``window`` periods,
    ``(θ[n] − θ[n−M])/(M h)``, plus the model acceleration over half the window.

    Args:
        params: IM parameters (p, J_m). h: period [s]. method: see above.
        bandwidth: ω_o [rad/s] (tracking). window: M [periods] (difference), at most
        :data:`MAX_WINDOW`. held: see above. prefix: put before ``method``, ``bandwidth`` and
        ``window`` in their errors (the IM controllers' ``speed_``).
    """

    METHODS = ("tracking", "difference")
    #: Most periods of the difference quotient: 1e5 periods are 3 s at the default h, longer than
    #: every task's episode.
    MAX_WINDOW = 100_000

    def __init__(self, params: IMParams, h: float, method: str = "tracking",
                 bandwidth: float = SPEED_BANDWIDTH, window: int = SPEED_WINDOW, held: bool = False, *,
                 prefix: str = "") -> None:
        checks.choice(f"{prefix}method", method, self.METHODS)
        window = checks.integer(f"{prefix}window", window, 1, self.MAX_WINDOW)
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise ValueError(f"h: expected a positive sampling period [s], got {h!r}")
        if not 0 < checks.real(f"{prefix}bandwidth", bandwidth) * h < 0.5:
            raise ValueError(f"{prefix}bandwidth: expected ω_o [rad/s] with 0 < ω_o h < 0.5, got {bandwidth!r}")
        self.h = float(h)
        self.method = method
        self.window = window
        self.held = bool(held)
        self._k = 0.0 if held else params.p / params.J_m          # (p/J_m) [rad/s² per N m]
        w = float(bandwidth)
        self._g = (3 * w * h, 3 * w * w * h, w ** 3 * h * params.J_m / params.p)
        self.reset()

    def reset(self) -> None:
        self.theta = None              # unwrapped encoder angle [rad]
        self.dtheta = 0.0              # its last increment [rad]
        self._hist: deque[float] = deque(maxlen=self.window + 1)
        self._th = self._w = self.load = 0.0
        self._n = 0                    # samples taken (0, 1, then 2 = tracking)

    def update(self, cos_theta: float, sin_theta: float, torque: float = 0.0) -> float:
        """Take the new encoder sample; ``torque`` is T̂_e [N m] over the period just ended.

        Returns the speed estimate ω̂ [rad/s el.].
        """
        raw = math.atan2(sin_theta, cos_theta)
        if self.theta is None:
            self.theta, self.dtheta = raw, 0.0
            self._th, self._n = raw, 1
            self._hist.append(raw)
            return self._w
        d = (raw - self.theta + math.pi) % (2.0 * math.pi) - math.pi
        self.theta += d
        self.dtheta = d
        accel = self._k * (torque - self.load)
        if self.method == "difference":
            self._hist.append(self.theta)
            n = len(self._hist) - 1
            self._w = (self._hist[-1] - self._hist[0]) / (n * self.h) + self._k * torque * n * self.h / 2.0
            return self._w
        h = self.h
        if self._n == 1:       # second sample: start from the one-period difference (± one count/h)
            self._n, self._th, self._w = 2, self.theta, d / h
            return self._w
        th = self._th + h * self._w + 0.5 * h * h * accel
        w = self._w + h * accel
        e = self.theta - th
        g1, g2, g3 = self._g
        self._th, self._w = th + g1 * e, w + g2 * e
        self.load -= g3 * e
        return self._w

    @property
    def omega(self) -> float:
        """The latest speed estimate [rad/s el.]."""
        return self._w
