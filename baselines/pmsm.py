"""PMSM torque (ch. 3–4) and speed (ch. 7) controllers, composed from the pieces.

Every controller reads the observation (``EnvModel`` scales) and the model parameters,
nothing else. Angles and speeds are electrical (rad, rad/s). The predictive model is the
Euler step (3.12)–(3.13) of :mod:`baselines.predict`; the predicted currents are rotated
to dq at θ + ωh (thesis-notes §3.2 [NOTE]: where the next sample is taken, not in the thesis;
``advance_angle=False`` restores (3.16)).

Delay compensation (§3.2.2, (3.19)): with ``delay=1`` the env applies the action one
period late, so the controller first predicts ``x̂[n+1] = f(x[n], u[n])`` with the action
it committed at the previous sample (θ̂ = θ + ωh, ω̂ by (2.31)) and optimises from there.

PMSMTorque
    * ``fs_mpc_current`` (finite): FS-MPC current control, cost (3.15)
      ``i_d² + (i_q − i_q*)²`` with ``i_d* = 0``, ``i_q* = T_e*/((3/2)pψ_m)``.
    * ``fs_mpc`` (finite): FS-MPC torque + MTPA, cost (4.5) ``e_Te² + λ² e_d²`` with e of
      (4.4) and λ = 3pψ_m/2 (4.6).
    * ``cs_mpc`` (continuous): CS-MPC (4.12)–(4.15) with g = (4.4), |v⃗*| ≤ û_CS.
    * ``foc`` (continuous): PI current loops with decoupling and MTPA references (§3.1).
PMSMSpeed
    * ``fs_mpc`` (finite): cost (7.16) ``|ẽ_ω + sgn(e_Te)τe_Te²| + λ²e_d²``, τ (7.19),
      λ = √τ(3/2)pψ_m (thesis-notes erratum 21), ẽ_ω clipped with the corrected (5.13)/(5.14)
      at x̂_0 = T̂_e, d = T_l (erratum 13).
    * ``sqtoc`` (continuous): SQTOC (§5.2) on the DI (7.13) gives T_e*, CS-MPC torque +
      MTPA tracks it (§7.3).
    * ``pi_cs_mpc`` (continuous): PI speed (pole placement for 1/(J s), ω_n = 2π·10 rad/s,
      ξ = 1/√2, anti-windup) over the CS-MPC torque controller (Fig 4.8).

These are registered for ``observation="full"``; ``baselines.measured`` registers each of them for
``observation="measured"`` on the reduced-order EKF of App. A (``baselines.ekf``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from qtoc_envs import checks
from qtoc_envs.physics.formulas import PY
from qtoc_envs.physics.params import DIParams

from .csmpc import cs_mpc_voltage, voltage_to_action
from .di import fs_cost
from .foc import PI, MTPATable, PMSMCurrentLoops, SpeedPITuning, pi_pole_placement
from .fsmpc import argmin_feasible, fs_torque_step
from .predict import candidate_voltages, committed_voltage, current_within, pmsm_euler, pmsm_torque_errors
from .registry import Policy, own_tuning, register
from .sqtoc import K_LINEAR, sqtoc_di

PMSM_TORQUE = ("qtoc/PMSMTorque-v0",)
PMSM_SPEED = ("qtoc/PMSMSpeed-v0",)


class PMSMPolicy(Policy):
    """Shared plumbing: observation decoding, the Euler predictions and delay compensation.

    Args:
        env: a PMSM env. advance_angle: rotate predictions to dq at θ + ωh (default) or θ.
    """

    def __init__(self, env, advance_angle: bool = True) -> None:
        super().__init__(env)
        md = self.model
        self.m = md.params
        self.h = md.h
        self.v_dc = md.v_dc
        self.voltages = candidate_voltages(md.v_dc)
        self.advance_angle = checks.flag("advance_angle", advance_angle)
        self._index = {n: j for j, n in enumerate(md.observation_names)}
        self._scale = md.obs_scale
        self.i_max = md.constants["i_max"]
        self.T_max = md.constants["T_max"]
        self._last = self._zero_action()

    def _zero_action(self):
        return 0 if self.model.actuation == "finite" else np.zeros(2, dtype=np.float32)

    def reset(self) -> None:
        """Forget the committed action (the env starts with the zero action pending)."""
        self._last = self._zero_action()

    def _values(self, obs) -> list[float]:
        return (np.asarray(obs).reshape(-1) * self._scale).tolist()

    def _state(self, o: list[float]) -> tuple[float, float, float, float]:
        """(i_α, i_β, ω, θ) now, or x̂[n+1] under the committed action when delay = 1."""
        ix = self._index
        i_a, i_b, w = o[ix["i_alpha"]], o[ix["i_beta"]], o[ix["omega"]]
        th = math.atan2(o[ix["sin_theta"]], o[ix["cos_theta"]])
        if self.model.delay:
            v = committed_voltage(self._last, self.model.actuation, self.v_dc).reshape(1, 2)
            nxt = pmsm_euler(i_a, i_b, w, th, v, self.m.r_s, self.m.psi_m, self.m.L_d, self.m.L_q, self.h, th)
            if "T_l" in ix:                                   # speed env: (2.31) over one period
                te = self.m.torque(*self._dq(i_a, i_b, th))
                w_next = w + self.h * self.m.p / self.m.J_m * (te - o[ix["T_l"]])
            else:
                w_next = w
            i_a, i_b, th, w = nxt[0, 0], nxt[0, 1], th + w * self.h, w_next
        return i_a, i_b, w, th

    @staticmethod
    def _dq(i_a: float, i_b: float, th: float) -> tuple[float, float]:
        return PY.to_dq(math.cos(th), math.sin(th), i_a, i_b)

    def predictions(self, i_a: float, i_b: float, w: float, th: float) -> np.ndarray:
        """(7, 4) i_α, i_β, i_d, i_q [A] at n + 1 for v_0 … v_6 (3.12)–(3.13)."""
        th_e = th + w * self.h if self.advance_angle else th
        m = self.m
        return pmsm_euler(i_a, i_b, w, th, self.voltages, m.r_s, m.psi_m, m.L_d, m.L_q, self.h, th_e)

    def fs_torque(self, i_a: float, i_b: float, w: float, th: float, T_ref: float, lam2: float,
                  i_lim: float, T_max: float = math.inf) -> tuple[int, float]:
        """FS-MPC torque + MTPA (4.4)–(4.6) with MTPA weight ``lam2`` (λ², (4.6)) among the
        switching states predicted within |i⃗| ≤ ``i_lim`` [A] and |T_e| ≤ ``T_max`` [N m]
        (:func:`baselines.fsmpc.fs_torque_choice`), in one compiled call; returns (state index,
        its predicted T_e − T_e* [N m])."""
        m = self.m
        th_e = th + w * self.h if self.advance_angle else th
        return fs_torque_step(i_a, i_b, w, th, self.voltages, m.r_s, m.psi_m, m.L_d, m.L_q, float(m.p),
                              self.h, th_e, T_ref, lam2, i_lim, T_max)

    def torque_errors(self, pred: np.ndarray, T_ref: float) -> np.ndarray:
        """(7, 2) e = g(x⁺) of (4.4): [T_e − T_e*, MTPA residual] on the predictions."""
        m = self.m
        return pmsm_torque_errors(pred, T_ref, float(m.p), m.psi_m, m.L_d, m.L_q)

    def current_ok(self, pred: np.ndarray) -> np.ndarray:
        """(7,) bool: the prediction keeps |i⃗| ≤ î."""
        return current_within(pred, self.i_max)

    def cs_mpc_action(self, state: tuple[float, float, float, float], T_ref: float) -> np.ndarray:
        """The CS-MPC torque + MTPA inner loop (§4.3): g = (4.4), v⃗* (4.14), |v⃗*| ≤ û_CS → action."""
        e = self.torque_errors(self.predictions(*state), T_ref)
        return voltage_to_action(cs_mpc_voltage(e, self.voltages, self.model.u_max), self.v_dc)

    def speed_di(self) -> DIParams:
        """The DI of (7.13): x_0 = T_e, x_1 = ω_r, τ_0 = 2L_q/(3pψ_m), τ_1 = J_m/p, û, x̂_0 = T̂_e."""
        m = self.m
        return DIParams(2 * m.L_q / (3 * m.p * m.psi_m), m.J_m / m.p, self.model.u_max, self.T_max)

    def act(self, obs):
        a = self.decide(self._values(obs))
        self._last = a
        return a

    def decide(self, o: list[float]):
        raise NotImplementedError


# ----------------------------------------------------------------------------- PMSM torque
class FSMPCCurrent(PMSMPolicy):
    """FS-MPC current control (3.15): ``F_c = i_d² + (i_q − i_q*)²``, i_d* = 0, i_q* = T_e*/((3/2)pψ_m)."""

    name = "fs_mpc_current"

    def decide(self, o):
        pred = self.predictions(*self._state(o))
        iq_ref = o[self._index["T_e_ref"]] / (1.5 * self.m.p * self.m.psi_m)
        return argmin_feasible(pred[:, 2] ** 2 + (pred[:, 3] - iq_ref) ** 2)


class FSMPCTorque(PMSMPolicy):
    """FS-MPC torque + MTPA (4.4)–(4.6): ``F_c = e_Te² + λ² e_d²``, λ = 3pψ_m/2."""

    name = "fs_mpc"

    def __init__(self, env, advance_angle: bool = True) -> None:
        super().__init__(env, advance_angle)
        self.lam2 = (1.5 * self.m.p * self.m.psi_m) ** 2

    def decide(self, o):
        e = self.torque_errors(self.predictions(*self._state(o)), o[self._index["T_e_ref"]])
        return argmin_feasible(e[:, 0] ** 2 + self.lam2 * e[:, 1] ** 2)


class CSMPCTorque(PMSMPolicy):
    """CS-MPC torque + MTPA (§4.3): g = (4.4), (4.12)–(4.15), |v⃗*| ≤ û_CS, then SVM."""

    name = "cs_mpc"

    def decide(self, o):
        return self.cs_mpc_action(self._state(o), o[self._index["T_e_ref"]])


@dataclass(frozen=True)
class PMSMFOCTuning:
    """The tuned constants of :class:`FOCTorque` (§3.1; the thesis gives no values)."""

    #: current-loop bandwidth ω_c [rad/s]: 2π·600 (600 Hz), about 1/36 of the sampling rate
    #: 1/h = 21.7 kHz at h = 46.088 µs, so the sampled PI keeps its continuous-time poles.
    current_bandwidth: float = 2 * math.pi * 600


class FOCTorque(PMSMPolicy):
    """FOC (§3.1): MTPA references (4.2)–(4.3) for T_e*, dq PI current loops with decoupling.

    Args:
        tuning: the current-loop bandwidth (default :class:`PMSMFOCTuning`).
    """

    name = "foc"

    def __init__(self, env, advance_angle: bool = True, tuning: PMSMFOCTuning | None = None) -> None:
        super().__init__(env, advance_angle)
        self.tuning = own_tuning(tuning, PMSMFOCTuning)
        self.mtpa = MTPATable(self.m, self.i_max)
        self.loops = PMSMCurrentLoops(self.m, self.h, self.model.u_max, self.tuning.current_bandwidth)

    def reset(self) -> None:
        super().reset()
        self.loops.reset()

    def decide(self, o):
        i_a, i_b, w, th = self._state(o)
        i_d, i_q = self._dq(i_a, i_b, th)
        i_d_ref, i_q_ref = self.mtpa.currents(o[self._index["T_e_ref"]])
        v_d, v_q = self.loops.voltage(i_d, i_q, i_d_ref, i_q_ref, w)
        # the voltage is held over the period while the rotor turns by ωh: apply it at mid-period
        th_v = th + 0.5 * w * self.h if self.advance_angle else th
        return voltage_to_action(np.array(PY.to_alphabeta(math.cos(th_v), math.sin(th_v), v_d, v_q)), self.v_dc)


# ----------------------------------------------------------------------------- PMSM speed
class FSMPCSpeed(PMSMPolicy):
    """FS-MPC speed control (7.16).

    ``F_c = |ẽ_ω + sgn(e_Te) τ e_Te²| + λ² e_d²`` on the predictions: e_ω = ω⁺ − ω* (ω⁺ by
    the N = 2 Taylor step, :func:`baselines.predict.speed_next`), e_Te = T_e⁺ − T_l (T_l
    from the observation), e_d the MTPA residual (4.4). τ = L_q/(√3ψ_mJ_mv_dc) (7.19) =
    τ_0/(2τ_1û_FS); λ = √τ(3/2)pψ_m (7.23 corrected, thesis-notes erratum 21). ẽ_ω is e_ω
    clipped to [ě, ê], ê = τ(T̂_e + T_l)², ě = −τ(T̂_e − T_l)² (5.13)/(5.14) corrected
    (erratum 13), T̂_e = 9.58 N m. Candidates whose prediction breaks |i⃗| ≤ î are skipped
    (the DI's |x_0| ≤ x̂_0 is enforced by the clipped cost, whose minimum on the limit
    branch is e_Te = T̂_e − T_l).
    """

    name = "fs_mpc"

    def __init__(self, env, advance_angle: bool = True) -> None:
        super().__init__(env, advance_angle)
        self.di = self.speed_di()
        self.tau = self.di.tau
        self.lam2 = self.tau * (1.5 * self.m.p * self.m.psi_m) ** 2

    def decide(self, o):
        ix = self._index
        i_a, i_b, w, th = self._state(o)
        pred = self.predictions(i_a, i_b, w, th)
        m = self.m
        te_now = m.torque(*self._dq(i_a, i_b, th))
        cost = fs_speed_cost(pred, te_now, w, o[ix["omega_ref"]], o[ix["T_l"]], self.h, float(m.p), m.J_m,
                             m.psi_m, m.L_d, m.L_q, self.tau, self.T_max, self.lam2)
        return argmin_feasible(cost, self.current_ok(pred))


@njit(cache=True)
def fs_speed_cost(pred: np.ndarray, te_now: float, w: float, w_ref: float, T_l: float, h: float, p: float,
                  J_m: float, psi_m: float, L_d: float, L_q: float, tau: float, T_max: float,
                  lam2: float) -> np.ndarray:
    """(7.16) on predictions (K, 4): ``|ẽ_ω + sgn(e_Te)τe_Te²| + λ²e_d²`` → (K,) [rad/s].

    ω⁺ by the N = 2 Taylor (trapezoid) step; the DI part is :func:`baselines.di.fs_cost`
    with x̂_0 = T̂_e and d = T_l.
    """
    e = pmsm_torque_errors(pred, T_l, p, psi_m, L_d, L_q)       # [T_e⁺ − T_l, e_d] (4.4)
    cost = np.empty(pred.shape[0])
    for j in range(pred.shape[0]):
        w_next = w + h * p / J_m * 0.5 * (te_now - T_l + e[j, 0])   # trapezoid: ((T_e + T_e⁺)/2 − T_l)
        cost[j] = fs_cost(e[j, 0], w_next - w_ref, tau, T_max, T_l) + lam2 * e[j, 1] ** 2
    return cost


class SQTOCSpeed(PMSMPolicy):
    """SQTOC + CS-MPC speed control (§7.3): the DI SQTOC (5.19)–(5.27) on (T_e, ω_r) of
    (7.13), with d = T_l from the observation, gives T_e* (clipped to ±T̂_e); the CS-MPC
    torque + MTPA controller (§4.3) tracks it. û = û_CS.

    Args:
        k: the linear-law gain of (5.24) (0.24498: ζ = 1/√2).
    """

    name = "sqtoc"

    def __init__(self, env, advance_angle: bool = True, k: float = K_LINEAR) -> None:
        super().__init__(env, advance_angle)
        self.di = self.speed_di()
        self.k = checks.real("k", k, positive=True)

    def torque_reference(self, o: list[float], state: tuple[float, float, float, float]) -> float:
        """T_e* [N m]: the DI SQTOC's x_0 reference at the (delay-compensated) state."""
        ix = self._index
        i_a, i_b, w, th = state
        te = self.m.torque(*self._dq(i_a, i_b, th))
        di = self.di
        return sqtoc_di(te, w, o[ix["omega_ref"]], o[ix["T_l"]], di.tau0, di.tau1, di.u_max, di.x0_max,
                        self.h, self.k).x0_ref

    def decide(self, o):
        state = self._state(o)
        return self.cs_mpc_action(state, self.torque_reference(o, state))


class PISpeed(PMSMPolicy):
    """PI speed control over the CS-MPC torque controller (Fig 4.8).

    The plant is ``dω_r/dt = (p/J_m)(T_e − T_l)`` (2.31), i.e. ``1/(J s)`` with J = J_m/p
    for the electrical speed (the thesis's 1/(J_m s) on the mechanical speed has the same
    poles). Pole placement ``s = ω_n(−ξ ± j√(1−ξ²))``: K_p = 2ξω_nJ, K_i = ω_n²J, output
    clipped to ±T̂_e with conditional-integration anti-windup.

    Args:
        tuning: the speed loop's poles (default :class:`baselines.foc.SpeedPITuning`).
    """

    name = "pi_cs_mpc"

    def __init__(self, env, advance_angle: bool = True, tuning: SpeedPITuning | None = None) -> None:
        super().__init__(env, advance_angle)
        self.tuning = own_tuning(tuning, SpeedPITuning)
        kp, ki = pi_pole_placement(self.m.J_m / self.m.p, self.tuning.omega_n, self.tuning.zeta)
        self.pi = PI(kp, ki, self.h, limit=self.T_max)

    def reset(self) -> None:
        super().reset()
        self.pi.reset()

    def decide(self, o):
        state = self._state(o)
        T_ref = self.pi.step(o[self._index["omega_ref"]] - state[2])
        return self.cs_mpc_action(state, T_ref)


register("fs_mpc_current", FSMPCCurrent, envs=PMSM_TORQUE, actuations=("finite",),
         description="FS-MPC current control (3.15), i_d* = 0")
register("fs_mpc", FSMPCTorque, envs=PMSM_TORQUE, actuations=("finite",),
         description="FS-MPC torque + MTPA (4.4)–(4.6)")
register("cs_mpc", CSMPCTorque, envs=PMSM_TORQUE, actuations=("continuous",),
         description="CS-MPC torque + MTPA (§4.3, (4.12)–(4.15))")
register("foc", FOCTorque, envs=PMSM_TORQUE, actuations=("continuous",),
         description="FOC: PI current loops, decoupling, MTPA references (§3.1, (4.2)–(4.3))")
register("fs_mpc", FSMPCSpeed, envs=PMSM_SPEED, actuations=("finite",),
         description="FS-MPC speed control (7.16)")
register("sqtoc", SQTOCSpeed, envs=PMSM_SPEED, actuations=("continuous",),
         description="SQTOC (§5.2) + CS-MPC torque (§7.3)")
register("pi_cs_mpc", PISpeed, envs=PMSM_SPEED, actuations=("continuous",),
         description="PI speed (Fig 4.8) over CS-MPC torque")
