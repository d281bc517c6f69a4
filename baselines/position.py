"""PMSMPosition drive controller (chapter 9, Fig 9.1): TI SQTOC → speed law → CS-MPC torque.

The drive ``qtoc/PMSMPosition-v0`` seen as the triple integrator of (9.5): x_0 = T_e [N m]
(from the observed currents, (2.30)), x_1 = ω_r [rad/s el.], x_2 = θ_r [rad el.], d = T_l,
τ_0 = 2L_q/(3pψ_m), τ_1 = J_m/p, τ_2 = 1, |x_0| ≤ T̂_e = 9.58 N m, |x_1| ≤ ω̂ = 2π·120 rad/s
(:meth:`TIParams.from_pmsm_position`, û of the actuation).

* **Outer loop.** :class:`baselines.ti.TIModel` decides the TI input u ∈ [−û, û] for the
  coming period (§9.3.2: expansion against Γ_12, rollback/contraction and the expansion
  toward ±ω̂ through the DI speed law (5.19)–(5.21) — the SQTOC speed controller of §7.3 —
  the near-switch linear combination, the LQR near steady state).  Its x_0 prediction is
  the torque reference ``T_e* = x_0 + hu/τ_0`` (exact, since ẋ_0 = u/τ_0), clipped to ±T̂_e.
* **Inner loop.** The CS-MPC torque + MTPA controller of :mod:`baselines.pmsm` (§4.3,
  (4.12)–(4.15), |v⃗*| ≤ û_CS) tracks T_e* (continuous actuation); FS-MPC torque + MTPA
  ((4.4)–(4.6)) for finite actuation, among the switching states whose predicted current keeps
  |i⃗| ≤ î and predicted torque |T_e| ≤ T̂_e (one FS torque step is ≈ 0.9 N m, so tracking
  T_e* = T̂_e alone would overshoot the limit).

The TI model ignores the back-emf and r_s in dT_e/dt (9.3 vs 7.2); at the speeds of the
position step (|ω| ≈ 2π·23 rad/s) the back-emf is ≈ 30 V of the 294 V, and the inner loop
absorbs it.  Angles are electrical; θ is the observed (unwrapped) rotor angle.
"""
from __future__ import annotations

from qtoc_envs.physics.params import OMEGA_MAX_POSITION, TIParams

from .pmsm import PMSMPolicy
from .registry import register
from .ti import TIModel

PMSM_POSITION = ("qtoc/PMSMPosition-v0",)


class PositionSQTOC(PMSMPolicy):
    """TI SQTOC (§9.3) over the PMSM torque controller (Fig 9.1) for ``qtoc/PMSMPosition-v0``.

    Args:
        advance_angle: rotate the current predictions to dq at θ + ωh (see :mod:`baselines.pmsm`).
    """

    name = "sqtoc"

    def __init__(self, env, advance_angle: bool = True) -> None:
        super().__init__(env, advance_angle)
        omega_max = self.model.constants.get("omega_max", OMEGA_MAX_POSITION)
        self.ti_params = TIParams.from_pmsm_position(self.m, self.T_max, omega_max, self.model.actuation)
        p = self.ti_params
        # finite: the FS torque loop moves T_e in steps of ≈ hû/τ_0 (0.92 N m) and keeps |T_e| ≤ T̂_e,
        # so it holds T̂_e − hû/(2τ_0) on average; Γ_12 must assume what the inner loop can hold
        x0_hold = p.x0_max - (0.5 * self.h * p.u_max / p.tau0 if self.model.actuation == "finite" else 0.0)
        self.ti = TIModel(p.tau0, p.tau1, p.tau2, p.u_max, x0_hold, p.x1_max, self.h)
        self.lam2 = (1.5 * self.m.p * self.m.psi_m) ** 2
        self.last_stage = ""
        self.last_torque_ref = 0.0

    def torque_reference(self, o: list[float], state) -> float:
        """T_e* [N m] from the TI SQTOC decision at the (delay-compensated) state."""
        ix = self._index
        i_a, i_b, w, th_wrapped = state
        te = self.m.torque(*self._dq(i_a, i_b, th_wrapped))
        theta = o[ix["theta"]] + (w * self.h if self.model.delay else 0.0)
        d = o[ix["T_l"]]
        e = (te - d, w, theta - o[ix["theta_ref"]])
        lo, hi = -self.ti.x0_max - d, self.ti.x0_max - d
        u, self.last_stage = self.ti.control(e, lo, hi)
        ref = te + self.h * u / self.ti.tau0
        return float(min(max(ref, -self.T_max), self.T_max))

    def decide(self, o):
        state = self._state(o)
        t_ref = self.torque_reference(o, state)
        self.last_torque_ref = t_ref
        if self.model.actuation == "continuous":
            return self.cs_mpc_action(state, t_ref)
        return self.fs_torque(*state, t_ref, self.lam2, self.i_max, self.T_max)[0]


register("sqtoc", PositionSQTOC, envs=PMSM_POSITION, actuations=("continuous", "finite"),
         description="TI SQTOC (§9.3) → CS-MPC (continuous) / FS-MPC (finite) torque + MTPA (Fig 9.1)")
