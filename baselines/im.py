"""Induction-motor reference controllers: torque + flux (chapter 6) and speed + flux (chapter 8).

Every controller works in the rotor-flux frame: θ_k = atan2(ψ_β, ψ_α) (B.3),
``i̊ = T(θ_k)ᵀ i⃗`` (B.4). In that frame ψ_q = 0, ψ_d = |ψ⃗_r|, ``T_e = (3pk_r/2) ψ_d i_q``
(2.55). The predictive model is the Euler discretisation of (2.56)
(:mod:`baselines.predict_im`): a candidate voltage v⃗ moves the next current by
(h/(σL_s)) v⃗; the predicted currents are rotated into the frame of the predicted flux
ψ⃗[n+1]. Electrical angles and speeds (rad, rad/s) throughout; p = 1 for Table 2.2.

State: ``observation="full"`` gives i⃗, ψ⃗_r, ω (and T_l on IMSpeed); ``"measured"`` gives i⃗
and the encoder cos/sin θ, and the controllers run the App. B current-model flux observer
(rotor-frame Euler, started from the standstill steady state ψ̂ = L_m i⃗[0]) and the encoder
speed/load observer (:mod:`baselines.flux_observer`; its docstring says why the plain
difference quotient of Fig 6.3 is too coarse for these costs). Delay (§3.2.2): with
``delay=1`` the state is first advanced one period with the already committed voltage
(``IMEulerModel.ahead``: the model's right-hand side by one RK4 step); with the observer
running, the flux one period ahead is the observer's own next step (``peek``), the estimate
the controller will next see. The flux reference |ψ|* must be positive (it scales τ_0 of (8.8)
and the costs).

Controllers (thesis-notes §6, §8; errata cited where used):

* :class:`IMFluxFSMPC` — FS-MPC torque + flux, cost (6.16)–(6.22):
  ``F_c = e_Te² + λ² |ẽ_ψ + sgn(e_id) τ e_id²|`` with e_Te (6.17), e_ψ (6.18), e_id (6.19);
  ẽ_ψ = clip(e_ψ, ě, ê) as (5.16) with the corrected limits (erratum 13) for
  x̂_0 = î_d = 10 A (6.20) and "d" = i_d* = |ψ|*/L_m: ``ê = τ(î_d + i_d*)²``,
  ``ě = −τ(î_d − i_d*)²``; τ (6.21) = σL_s / (2(τ_r/L_m)(√3/3)v_dc);
  **λ = (3pk_r/2)|ψ|*/√τ** (erratum 17: the printed /τ is dimensionally inconsistent).
* :class:`IMFluxSQTOC` — SQTOC (§5.2) on the flux DI (6.14) (u = v_d, x_0 = i_d, τ_0 = σL_s,
  x_1 = ψ_d, τ_1 = τ_r/L_m, target (6.6) (|ψ|*/L_m, |ψ|*)) gives i_d*; CS-MPC (4.12)–(4.15)
  with (6.23) ``g = [(3pk_r/2)|ψ|* i_q − T_e*, i_d − i_d*]``. The thesis ran Figs 6.7/6.8 at
  h = 61.5 µs; the env's continuous default is 46.088 µs (thesis-notes §1.4), pass
  ``sampling_time=61.5e-6`` to reproduce the thesis's period.
* :class:`IMFOC` — FOC (§3.1, Fig 3.2): PI flux loop → i_d*, PI current loops in the flux
  frame with decoupling feed-forward from (6.1)/(8.1), circular voltage limit û_CS, SVM; the
  flux from the App. B observer in both observation modes (as Fig 3.2).
* :class:`IMSpeedFSMPC` — FS-MPC speed + flux, cost (8.10):
  ``F_c = ((1/τ_ω)ẽ_ω + sgn(e_Te)e_Te²)² + λ²((1/τ_ψ)ẽ_ψ + sgn(e_id)e_id²)²`` with τ_ψ, τ_ω
  (8.15), T̂_e = 6 N m and î_d = 10 A (8.16), **λ = ((3pk_r/2)|ψ|*)²** (8.17); ẽ_ω, ẽ_ψ clipped
  with the corrected (5.13)/(5.14) (erratum 13), d = T_l for the speed. ω[n+1] is the N = 2
  Taylor step (2.58) (``baselines.predict.speed_next``), the torque entering the speed
  prediction is the physical (2.57) one.
* :class:`IMSpeedSQTOC` — (8.18): SQTOC speed → T_e* (DI (8.8): u = v_q, x_0 = T_e,
  τ_0 = 2σL_s/(3pk_r|ψ|*), x_1 = ω_r, τ_1 = J_m/p), SQTOC flux → i_d*, and the CS-MPC of
  (6.23).
* :class:`IMSpeedPI` — Fig 6.5: PI speed (pole placement for 1/((J_m/p) s), ω_n = 2π·10 rad/s,
  ξ = 1/√2, anti-windup, output limited to ±T̂_e) over the torque/flux controller: the FS-MPC
  (6.16) for finite actuation, SQTOC flux + CS-MPC (6.23) for continuous.

Current limit: FS-MPC skips candidates whose predicted |i⃗[n+1]| exceeds î (if any candidate
is feasible); the continuous controllers give the flux priority, ``|i_q*| ≤ √(î² − i_d*²)``.

Voltage: at the default v_dc = 565 V the IM's T̂_e = 6 N m at 2π·50 rad/s is a configured limit,
not the voltage limit (thesis-notes §14: the steady state needs 221.7 V of û_CS = 293.6 V); the
thesis's bench behaved as if v_dc ≈ 384–427 V. The CS-MPC keeps |v⃗*| ≤ û_CS (6.5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

# the compiled costs and errors live with the env's inner loop (qtoc_envs.control.mpc)
from qtoc_envs.control.mpc import clipped_switching_term, torque_flux_cost, torque_flux_errors  # noqa: F401
from qtoc_envs.checks import flag, real
from qtoc_envs.physics.formulas import PY, im_torque_constant
from qtoc_envs.physics.params import SVM_MARGIN, DIParams, u_max as u_max_of

from .csmpc import cs_mpc_voltage, voltage_to_action
from .flux_observer import SPEED_BANDWIDTH, SPEED_WINDOW, CurrentModelFluxObserver, EncoderSpeed
from .foc import PI, SpeedPITuning, limit_vector, pi_current_gains, pi_pole_placement
from .fsmpc import argmin_feasible
from .predict import candidate_voltages, speed_next
from .predict_im import IM_PLANTS, IMEulerModel
from .registry import Policy, own_tuning, register
from .sqtoc import sqtoc_di

IM_FLUX = "qtoc/IMFlux-v0"
IM_SPEED = "qtoc/IMSpeed-v0"
#: The smallest flux reference |ψ|* [Wb] the controllers take (0.17 % of the thesis's 0.6 Wb):
#: the torque constant (6.17) and the speed DI's τ_0 (8.8) divide by |ψ|*, which at a
#: subnormal reference overflows to inf.
PSI_REF_MIN = 1e-3


def torque_constant(m, psi_ref: float) -> float:
    """(3pk_r/2)|ψ|* [N m/A]: T_e per ampere of i_q at the reference flux ((6.17), (8.10))."""
    return PY.im_torque_constant(m.p, m.k_r, psi_ref)


def flux_dq(i_alpha: float, i_beta: float, psi_alpha: float, psi_beta: float) -> tuple[float, float, float]:
    """(B.3)–(B.4): (i_d, i_q) [A] in the frame of ψ⃗ and ψ_d = |ψ⃗| [Wb]."""
    th = math.atan2(psi_beta, psi_alpha)
    i_d, i_q = PY.to_dq(math.cos(th), math.sin(th), i_alpha, i_beta)
    return i_d, i_q, math.hypot(psi_alpha, psi_beta)


_speed_next = njit(cache=True)(speed_next)       # the N = 2 step of baselines.predict, compiled


@njit(cache=True)
def speed_flux_cost(pred: np.ndarray, psi_d: float, omega: float, T_e: float, omega_ref: float,
                    psi_ref: float, T_l: float, kt: float, tau_w: float, tau_psi: float,
                    T_max: float, i_max: float, L_m: float, k_r: float, p: int, J_m: float,
                    h: float) -> tuple[np.ndarray, np.ndarray]:
    """(8.10) with (8.15)–(8.17) on predictions (K, 4) [i_α, i_β, i_d, i_q]; and |i⃗| ≤ î.

    ``F_c = ((1/τ_ω)ẽ_ω + sgn(e_Te)e_Te²)² + λ²((1/τ_ψ)ẽ_ψ + sgn(e_id)e_id²)²``, e_Te = kt i_q − T_l,
    λ = kt² (8.17). ω[n+1] is the N = 2 step (2.58) (``baselines.predict.speed_next``) from ω,
    T_e[n] and the physical T_e[n+1] = (3pk_r/2) ψ_d[n+1] i_q[n+1] (2.55).
    Returns (costs (K,), feasible (K,)).
    """
    if pred.shape[1] < 4:
        raise ValueError("speed_flux_cost: pred must be (K, 4) [i_alpha, i_beta, i_d, i_q]")
    k = pred.shape[0]
    cost = np.empty(k)
    ok = np.empty(k, dtype=np.bool_)
    id_ref = psi_ref / L_m
    lam2 = kt ** 4
    kt_next = im_torque_constant(p, k_r, psi_d)
    for j in range(k):
        w_next = _speed_next(omega, T_e, kt_next * pred[j, 3], T_l, p, J_m, h)
        sw_w = clipped_switching_term(w_next - omega_ref, kt * pred[j, 3] - T_l, tau_w, T_max, T_l) / tau_w
        sw_f = clipped_switching_term(psi_d - psi_ref, pred[j, 2] - id_ref, tau_psi, i_max, id_ref) / tau_psi
        cost[j] = sw_w * sw_w + lam2 * sw_f * sw_f
        ok[j] = pred[j, 0] ** 2 + pred[j, 1] ** 2 <= i_max * i_max
    return cost, ok


def _or(value, default):
    return default if value is None else value


class IMPolicy(Policy):
    """Shared front end of the IM controllers: the state (observed, or from the observers in
    measured mode), delay compensation, the candidate predictions.

    Args:
        env: an IMFlux/IMSpeed env (``gym.make``, wrappers allowed).
        speed_method, speed_bandwidth, speed_window: the encoder speed estimate of measured
            mode (:class:`EncoderSpeed`: ``"tracking"`` at ω_o = 2π·20 rad/s by default, or
            ``"difference"`` over M periods); given where no encoder speed is estimated (a full
            observation, or the ``_ekf`` variants, whose ω̂ is the EKF's), a ValueError.
        observer_rotation: ``"exact"`` (default) or ``"euler"`` (:class:`CurrentModelFluxObserver`);
            given where the flux observer does not run, a ValueError.
        flux_observer: run the App. B flux observer with ``observation="full"`` too (the speed
            is then the observed ω, Δθ = h(ω[n−1] + ω[n])/2); ``None``: the class default
            (``FLUX_OBSERVER_DEFAULT``; the FOC of Fig 3.2 always uses it). Measured mode
            always runs it.
        T_max: the torque limit T̂_e [N m] of the speed loop and the torque cost (default None:
            the task's configured 6 N m, ``constants["T_max"]``). The drive's own limit is the
            current circle: at |ψ_r|* it allows (3pk_r/2)|ψ_r|*·√(î² − (|ψ_r|*/L_m)²).
    """

    FLUX_OBSERVER_DEFAULT = False

    def __init__(self, env, speed_method: str | None = None, speed_bandwidth: float | None = None,
                 speed_window: int | None = None, observer_rotation: str | None = None,
                 flux_observer: bool | None = None, T_max: float | None = None) -> None:
        super().__init__(env)
        md = self.model
        if md.plant not in IM_PLANTS:
            raise ValueError(f"env: {type(self).__name__} controls the induction-motor envs "
                             f"({IM_FLUX}, {IM_SPEED}); got {md.env_id}")
        self.m = md.params
        self.pred = IMEulerModel(md.params, md.h, md.plant)
        self.volts = candidate_voltages(md.v_dc)
        self.i_max = float(md.constants["i_max"])
        if T_max is None:
            self.T_max = float(md.constants["T_max"])
        else:
            self.T_max = real("T_max", T_max, positive=True)
        self._col = {n: j for j, n in enumerate(md.observation_names)}
        self._held = md.plant == "im_held"
        self.observer = self.encoder = None
        self._di_cache: dict = {}
        flux_observer = flag("flux_observer", flux_observer, optional=True)
        if md.observation == "measured" and flux_observer is False:
            raise ValueError("flux_observer: observation='measured' has no flux; the observer must run")
        if flux_observer is None:
            flux_observer = self.FLUX_OBSERVER_DEFAULT
        if md.observation == "measured" or flux_observer:
            self.observer = CurrentModelFluxObserver(md.params, md.h, _or(observer_rotation, "exact"),
                                                     prefix="observer_")
        elif observer_rotation is not None:
            raise ValueError(f"observer_rotation: the flux observer does not run here (observation="
                             f"{md.observation!r}, flux_observer=False): the argument would be unused")
        if md.observation == "measured":
            self.encoder = EncoderSpeed(md.params, md.h, _or(speed_method, "tracking"),
                                        _or(speed_bandwidth, SPEED_BANDWIDTH), _or(speed_window, SPEED_WINDOW),
                                        held=self._held, prefix="speed_")
        else:
            given = [n for n, v in (("speed_method", speed_method), ("speed_bandwidth", speed_bandwidth),
                                    ("speed_window", speed_window)) if v is not None]
            if given:
                raise ValueError(f"{given[0]}: no encoder speed is estimated here (observation={md.observation!r}: "
                                 "ω is observed, or in the _ekf variants the EKF's ω̂): the argument would be unused")
        IMPolicy.reset(self)          # subclasses build their loops fresh after this

    def reset(self) -> None:
        self._v_pending = (0.0, 0.0)
        self._i_prev = None
        self._w_prev = 0.0
        if self.observer is not None:
            self.observer.reset()
        if self.encoder is not None:
            self.encoder.reset()

    # ------------------------------------------------------------------ state
    def _get(self, o: np.ndarray, name: str, default: float = 0.0) -> float:
        j = self._col.get(name)
        return default if j is None else float(o[j])

    def _state(self, o: np.ndarray) -> tuple[float, float, float, float, float]:
        """(i_α, i_β, ψ_α, ψ_β, ω) at sample n: observed, or from the App. B observer."""
        c = self._col
        ia, ib = float(o[c["i_alpha"]]), float(o[c["i_beta"]])
        obs_, enc = self.observer, self.encoder
        if obs_ is None:
            return ia, ib, float(o[c["psi_alpha"]]), float(o[c["psi_beta"]]), float(o[c["omega"]])
        if enc is None:                 # full observation: the speed is observed
            w = float(o[c["omega"]])
            dtheta = 0.5 * (self._w_prev + w) * self.model.h
            self._w_prev = w
        else:
            m = self.m
            # T̂_e (2.57) over the period just ended: ψ̂[n−1] × i⃗[n−1]
            te = 0.0 if self._i_prev is None else PY.im_torque(m.p, m.k_r, obs_.psi_alpha, obs_.psi_beta,
                                                            self._i_prev[0], self._i_prev[1])
            w = enc.update(float(o[c["cos_theta"]]), float(o[c["sin_theta"]]), te)
            dtheta = enc.dtheta
        if self._i_prev is None:
            obs_.reset_steady(ia, ib)
        else:
            obs_.update(self._i_prev[0], self._i_prev[1], dtheta)
        self._i_prev = (ia, ib)
        return ia, ib, obs_.psi_alpha, obs_.psi_beta, w

    def _load(self, o: np.ndarray) -> float:
        """T_l [N m]: observed (full), the speed observer's estimate (measured), or 0 (held)."""
        if self.encoder is not None:
            return 0.0 if self._held else self.encoder.load
        return self._get(o, "T_l")

    def act(self, obs: np.ndarray):
        o = np.asarray(obs, dtype=np.float64).reshape(-1) * self.model.obs_scale
        if "psi_ref" in self._col and not o[self._col["psi_ref"]] >= PSI_REF_MIN:
            raise ValueError(f"reference: psi = {float(o[self._col['psi_ref']]):g} Wb; the IM controllers need a "
                             f"positive flux reference |ψ|* ≥ {PSI_REF_MIN:g} Wb")
        x = self._state(o)
        T_l = self._load(o)
        if self.model.delay:
            x = self._ahead(x, T_l)
        action, v = self._decide(x, o, T_l)
        self._v_pending = v
        return action

    def _ahead(self, x, T_l: float) -> tuple[float, float, float, float, float]:
        """x̂[n+1] under the committed voltage (§3.2.2): currents and speed by
        :meth:`IMEulerModel.ahead`; with the App. B observer running, the flux is the estimate
        the observer itself will hold at n+1 (its own step from i⃗[n], Δθ = h(ω[n] + ω̂[n+1])/2),
        so the optimisation starts from the state it will next be measured against."""
        ia, ib, fa, fb, w = self.pred.ahead(*x, *self._v_pending, T_l)
        if self.observer is not None:
            fa, fb = self.observer.peek(x[0], x[1], 0.5 * (x[4] + w) * self.model.h)
        return ia, ib, fa, fb, w

    def _decide(self, x, o: np.ndarray, T_l: float):
        """(action, the αβ voltage [V] it applies) for the state x."""
        raise NotImplementedError

    # ------------------------------------------------------------------ shared pieces
    def _candidates(self, x, T_l: float):
        """Euler predictions for v_0 … v_6: (7, 4) [i_α, i_β, i_d, i_q] in the predicted flux
        frame, ψ_d[n+1] and ω[n+1] (the free N = 1 step)."""
        return self.pred.candidates(x, T_l, self.volts)

    def _fs_choice(self, cost: np.ndarray, feasible: np.ndarray):
        """Fig 3.4's arg-min over the candidates that keep |i⃗[n+1]| ≤ î."""
        k = argmin_feasible(cost, feasible)
        return k, (float(self.volts[k, 0]), float(self.volts[k, 1]))

    def _di(self, kind: str, psi_ref: float, actuation: str) -> DIParams:
        """The flux DI (6.14) or the speed DI (8.8) at |ψ|*, cached."""
        key = (kind, psi_ref, actuation)
        di = self._di_cache.get(key)
        if di is None:
            di = (DIParams.from_im_flux(self.m, actuation) if kind == "flux"
                  else DIParams.from_im_speed(self.m, psi_ref, self.T_max, actuation))
            self._di_cache[key] = di
        return di


class _TorqueFluxFS(IMPolicy):
    """The FS-MPC torque + flux controller (6.16)–(6.22) for a given torque reference."""

    def _torque_flux_fs(self, x, T_ref: float, psi_ref: float, T_l: float):
        m = self.m
        pred, psi_d, _ = self._candidates(x, T_l)
        tau = self._di("flux", psi_ref, "finite").tau      # (6.21): (6.14) with û = (√3/3)v_dc (6.4)
        cost, ok = torque_flux_cost(pred, psi_d, T_ref, psi_ref, torque_constant(m, psi_ref), tau,
                                    self.i_max, m.L_m)
        return self._fs_choice(cost, ok)


class _TorqueFluxCS(IMPolicy):
    """SQTOC flux → i_d*, then the CS-MPC of (6.23), for a torque reference."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self._u_cs = SVM_MARGIN * u_max_of(self.model.v_dc, "finite")      # û_CS (6.5)

    def _references(self, x, T_ref: float, psi_ref: float) -> tuple[float, float]:
        """(i_d*, T_e*) for n+1: SQTOC (5.19)–(5.27) on the flux DI, flux priority on î."""
        m = self.m
        di = self._di("flux", psi_ref, self.model.actuation)
        i_d, _, psi_d = flux_dq(x[0], x[1], x[2], x[3])
        id_ref = sqtoc_di(i_d, psi_d, psi_ref, psi_ref / m.L_m, di.tau0, di.tau1, di.u_max,
                          self.i_max, self.model.h).x0_ref
        kt = torque_constant(m, psi_ref)
        iq_max = math.sqrt(max(self.i_max ** 2 - id_ref ** 2, 0.0))
        T_ref = min(max(T_ref, -kt * iq_max), kt * iq_max)
        return id_ref, T_ref

    def _torque_flux_cs(self, x, T_ref: float, psi_ref: float, T_l: float):
        id_ref, T_ref = self._references(x, T_ref, psi_ref)
        pred, _, _ = self._candidates(x, T_l)
        e = torque_flux_errors(pred, torque_constant(self.m, psi_ref), T_ref, id_ref)   # (6.23)
        v = cs_mpc_voltage(e, self.volts, self._u_cs)                                  # (4.12)–(4.15)
        return voltage_to_action(v, self.model.v_dc), (float(v[0]), float(v[1]))


# ----------------------------------------------------------------------------- IMFlux
class IMFluxFSMPC(_TorqueFluxFS):
    """FS-MPC torque + flux control (6.16)–(6.22), Fig 6.4 (see the module docstring)."""

    name = "fs_mpc"

    def _decide(self, x, o, T_l):
        return self._torque_flux_fs(x, self._get(o, "T_e_ref"), self._get(o, "psi_ref"), T_l)


class IMFluxSQTOC(_TorqueFluxCS):
    """SQTOC flux + CS-MPC torque/flux control (6.23), Fig 6.7 (see the module docstring)."""

    name = "sqtoc"

    def _decide(self, x, o, T_l):
        return self._torque_flux_cs(x, self._get(o, "T_e_ref"), self._get(o, "psi_ref"), T_l)


@dataclass(frozen=True)
class IMFOCTuning:
    """The tuned constants of :class:`IMFOC` (Fig 3.2; the thesis gives no values)."""

    #: current-loop bandwidth [rad/s]: 2π·300 (300 Hz), 1/36 of the Nyquist frequency 1/(2h) = 10.8 kHz
    #: of the continuous default h, so the sampled PI keeps its continuous-time poles.
    current_bandwidth: float = 2 * math.pi * 300
    #: flux-loop bandwidth [rad/s]: 2π·20, 15 times below the current loop (the cascade separates).
    flux_bandwidth: float = 2 * math.pi * 20
    #: the slip ω_k − ω_r = L_m i_q/(τ_r ψ_d) (2.54) takes ψ_d at least this share of |ψ|*, so the
    #: decoupling feed-forward stays finite while the flux builds from zero.
    slip_flux_floor: float = 0.05


class IMFOC(IMPolicy):
    """Field-oriented control of flux and torque (§3.1, Fig 3.2).

    Flux PI |ψ|* − ψ_d → i_d* (±î_d, anti-windup), tuned by pole–zero cancellation of
    ψ_d/i_d = L_m/(τ_r s + 1) (3.5) to bandwidth ``flux_bandwidth``, with the magnetising
    current |ψ|*/L_m as feed-forward (without it the integrator leaves the i_d limit empty
    and charges through the cancelled τ_r = 207 ms mode); i_q* = T_e*/((3pk_r/2)|ψ|*),
    limited to √(î² − i_d*²); current PIs for (1/r_σ)/(τ_σ s + 1) (3.3)–(3.4) at bandwidth
    ``current_bandwidth`` with the decoupling feed-forward of (6.1)/(8.1):
    ``v_d += −σL_s ω_k i_q − (k_r/τ_r) ψ_d``, ``v_q += σL_s ω_k i_d + k_r ω_r ψ_d``,
    ω_k = ω_r + L_m i_q/(τ_r ψ_d) (2.54); |v| ≤ û_CS (6.5), then SVM.

    Args:
        tuning: the bandwidths and the slip's flux floor (default :class:`IMFOCTuning`).
    """

    name = "foc"
    FLUX_OBSERVER_DEFAULT = True

    def __init__(self, env, tuning: IMFOCTuning | None = None, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self.tuning = own_tuning(tuning, IMFOCTuning)
        m, h, t = self.m, self.model.h, self.tuning
        self.pi_flux = PI(*pi_current_gains(m.tau_r / m.L_m, 1.0 / m.L_m, t.flux_bandwidth), h, self.i_max)
        self.pi_d = PI(*pi_current_gains(m.sigma * m.L_s, m.r_sigma, t.current_bandwidth), h)
        self.pi_q = PI(*pi_current_gains(m.sigma * m.L_s, m.r_sigma, t.current_bandwidth), h)
        self.v_max = SVM_MARGIN * u_max_of(self.model.v_dc, "finite")      # û_CS (6.5)

    def reset(self) -> None:
        super().reset()
        for pi in (self.pi_flux, self.pi_d, self.pi_q):
            pi.reset()

    def _decide(self, x, o, T_l):
        m = self.m
        psi_ref, T_ref = self._get(o, "psi_ref"), self._get(o, "T_e_ref")
        ia, ib, fa, fb, w = x
        th = math.atan2(fb, fa)
        c, s = math.cos(th), math.sin(th)
        i_d, i_q = PY.to_dq(c, s, ia, ib)
        psi_d = math.hypot(fa, fb)
        id_ref = self.pi_flux.step(psi_ref - psi_d, psi_ref / m.L_m)
        kt = torque_constant(m, psi_ref)
        iq_max = math.sqrt(max(self.i_max ** 2 - id_ref ** 2, 0.0))
        iq_ref = min(max(T_ref / kt, -iq_max), iq_max)
        w_k = w + m.L_m * i_q / (m.tau_r * max(psi_d, self.tuning.slip_flux_floor * psi_ref))
        sls = m.sigma * m.L_s
        ff_d = -sls * w_k * i_q - m.k_r / m.tau_r * psi_d
        ff_q = sls * w_k * i_d + m.k_r * w * psi_d
        e_d, e_q = id_ref - i_d, iq_ref - i_q
        v_d, v_q = limit_vector(self.pi_d.output(e_d, ff_d), self.pi_q.output(e_q, ff_q), self.v_max)
        self.pi_d.update(e_d, v_d, ff_d)
        self.pi_q.update(e_q, v_q, ff_q)
        va, vb = PY.to_alphabeta(c, s, v_d, v_q)
        return voltage_to_action(np.array([va, vb]), self.model.v_dc), (va, vb)


# ----------------------------------------------------------------------------- IMSpeed
class IMSpeedFSMPC(IMPolicy):
    """FS-MPC speed + flux control, cost (8.10) with (8.15)–(8.17), Fig 8.3 (module docstring)."""

    name = "fs_mpc"

    def _decide(self, x, o, T_l):
        m = self.m
        psi_ref, w_ref = self._get(o, "psi_ref"), self._get(o, "omega_ref")
        pred, psi_d, _ = self._candidates(x, T_l)
        kt = torque_constant(m, psi_ref)
        te_now = PY.im_torque(m.p, m.k_r, x[2], x[3], x[0], x[1])                    # (2.57)
        cost, ok = speed_flux_cost(pred, psi_d, x[4], te_now, w_ref, psi_ref, T_l, kt,
                                   self._di("speed", psi_ref, "finite").tau,          # τ_ω (8.15)
                                   self._di("flux", psi_ref, "finite").tau,           # τ_ψ (8.15)
                                   self.T_max, self.i_max, m.L_m, m.k_r, m.p, m.J_m, self.model.h)
        return self._fs_choice(cost, ok)


class IMSpeedSQTOC(_TorqueFluxCS):
    """Two SQTOCs (speed → T_e*, flux → i_d*) + CS-MPC (8.18), Fig 8.6 (module docstring)."""

    name = "sqtoc"

    def torque_reference(self, x, o: np.ndarray, T_l: float) -> float:
        """T_e* [N m]: the speed SQTOC's x_0 reference on the DI (8.8) at the state x."""
        m = self.m
        psi_ref, w_ref = self._get(o, "psi_ref"), self._get(o, "omega_ref")
        sdi = self._di("speed", psi_ref, self.model.actuation)                        # (8.8)
        _, i_q, _ = flux_dq(x[0], x[1], x[2], x[3])
        return sqtoc_di(torque_constant(m, psi_ref) * i_q, x[4], w_ref, T_l, sdi.tau0, sdi.tau1,
                        sdi.u_max, self.T_max, self.model.h).x0_ref

    def _decide(self, x, o, T_l):
        return self._torque_flux_cs(x, self.torque_reference(x, o, T_l), self._get(o, "psi_ref"), T_l)


class IMSpeedPI(_TorqueFluxFS, _TorqueFluxCS):
    """PI speed control over the torque/flux controller (Fig 6.5; module docstring).

    Args:
        tuning: the speed loop's poles (default :class:`baselines.foc.SpeedPITuning`).
    """

    name = "pi_cs_mpc"

    def __init__(self, env, tuning: SpeedPITuning | None = None, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self.tuning = own_tuning(tuning, SpeedPITuning)
        m = self.m
        self.name = "pi_fs_mpc" if self.model.actuation == "finite" else "pi_cs_mpc"
        self.pi_speed = PI(*pi_pole_placement(m.J_m / m.p, self.tuning.omega_n, self.tuning.zeta), self.model.h,
                           self.T_max)

    def reset(self) -> None:
        super().reset()
        self.pi_speed.reset()

    def _decide(self, x, o, T_l):
        psi_ref = self._get(o, "psi_ref")
        T_ref = self.pi_speed.step(self._get(o, "omega_ref") - x[4])
        if self.model.actuation == "finite":
            return self._torque_flux_fs(x, T_ref, psi_ref, T_l)
        return self._torque_flux_cs(x, T_ref, psi_ref, T_l)


_OBS = ("full", "measured")
register("fs_mpc", IMFluxFSMPC, envs=(IM_FLUX,), actuations=("finite",), observations=_OBS,
         description="FS-MPC torque + flux, cost (6.16) (Fig 6.4)")
register("sqtoc", IMFluxSQTOC, envs=(IM_FLUX,), actuations=("continuous",), observations=_OBS,
         description="SQTOC flux + CS-MPC torque/flux (6.23) (Fig 6.7)")
register("foc", IMFOC, envs=(IM_FLUX,), actuations=("continuous",), observations=_OBS,
         description="FOC: PI flux and current loops with decoupling, flux observer in measured mode")
register("fs_mpc", IMSpeedFSMPC, envs=(IM_SPEED,), actuations=("finite",), observations=_OBS,
         description="FS-MPC speed + flux, cost (8.10) (Fig 8.3)")
register("sqtoc", IMSpeedSQTOC, envs=(IM_SPEED,), actuations=("continuous",), observations=_OBS,
         description="two SQTOCs (speed, flux) + CS-MPC (8.18) (Fig 8.6)")
register("pi_fs_mpc", IMSpeedPI, envs=(IM_SPEED,), actuations=("finite",), observations=_OBS,
         description="PI speed (ω_n = 2π·10, ξ = 1/√2) over the FS-MPC torque/flux controller (6.16) (Fig 6.5)")
register("pi_cs_mpc", IMSpeedPI, envs=(IM_SPEED,), actuations=("continuous",), observations=_OBS,
         description="PI speed (ω_n = 2π·10, ξ = 1/√2) over SQTOC flux + CS-MPC torque/flux (6.23)")
