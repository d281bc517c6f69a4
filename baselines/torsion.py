"""TwoMassTorsion drive controllers (owner: torsion engineer).

The two-mass drive ``qtoc/TwoMassTorsion-v0`` (chapter 10, Fig 10.1): a PMSM drives a load
through an elastic shaft (Table 10.1, f_c = 52.64 Hz). Angles and speeds are electrical
(rad, rad/s), torques in N m.

Composition (Fig 10.1, thesis-notes §10.5 decision notes):

* **Abstract state.** From the observation (``i_alpha, i_beta, cos_theta, sin_theta,
  omega_m, T_s, omega_l, T_s_ref, T_l``) the drive state is mapped to the abstract
  two-mass state of (10.9)–(10.10), ``x = [T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s]``,
  ``d = T_l``, with T_e from the measured currents ((3/2)p(ψ_m i_q + (L_d − L_q)i_d i_q)),
  σ = 1 + J_m/J_l and k_1 = p/(J_mω_c). The abstract parameters are (10.12)–(10.13)
  (:meth:`AbstractTwoMassParams.from_two_mass`, T̂_e = 10.24 N m, û of the actuation).
* **Outer loop.** The abstract two-mass SQTOC of :mod:`baselines.two_mass` (§10.3 with the
  thesis-notes §10.5 corrections (10.22), (10.24), (10.26), (10.27), (10.29)–(10.31), (10.35) and the
  LQR hand-over) decides u ∈ [−û, û] for the coming period; the torque reference is the
  x_0 it predicts, ``T_e* = x_0 + h u/τ_0`` (expansion: the u_e prediction; rollback: the
  −u_e prediction; the linear combination of two predictions is the prediction of the
  combined u, because ẋ_0 = u/τ_0 is linear), clipped to ±T̂_e.
* **Inner loop.** The PMSM torque + MTPA controllers of :mod:`baselines.pmsm` on the motor
  electrics (the two-mass drive's currents obey the PMSM equation (2.36) with ω = ω_m,
  θ = θ_m, (10.2)): CS-MPC (§4.3, (4.12)–(4.15), |v⃗*| ≤ û_CS) for continuous actuation,
  FS-MPC torque + MTPA ((4.4)–(4.6)) for finite actuation, skipping the candidates whose
  predicted current exceeds ``FS_CURRENT_MARGIN`` · î = 1.05 î: one FS torque increment
  (hû/τ_0 ≈ 0.92 N m) is about 0.9 A, so at T̂_e = 10.24 N m (10 A on MTPA) a strict î would
  forbid every step up and T_e would sag far below T_e* (T_s drifted out of its band); with
  the margin the current stays within 5 % of î.
  While the LQR acts, the FS torque quantisation is fed back (first-order sigma-delta): the
  FS-MPC tracks ``T_e* + c`` and the carry ``c ← clip(T_e*+c − T_e⁺(chosen), ±hû/τ_0)``
  (T_e⁺ the Euler prediction of the chosen vector) makes the applied torque average to
  T_e*. Without it, at low torque and speed the zero vector holds T_e still and the FS
  loop has a dead zone of half an increment (≈ ±0.46 N m); the LQR then drifts and the
  state leaves the LQR region into full-torque limit cycles (the env's random seed 4,
  T_s* = 0.16 N m: never settled in 40 ms without it, 0.58 ms with it). Outside the LQR
  region the carry is 0 (the feedback there upsets the bang-bang stages).

LQR hand-over hysteresis (both actuations; the thesis's remark after Fig 10.8 asks for a way
to keep the LQR from chattering across its region's frontier): once the SQTOC has handed
over to its LQR (:meth:`TwoMassModel.control`, region zᵀPz ≤ c), the LQR keeps acting while
zᵀPz ≤ ``lqr_exit``·c = 4c (twice the radius); only beyond that does the SQTOC decide again.
With FS actuation the torque ripple otherwise kicks z across the frontier (55 LQR exits
after settling on the 7 N m step, T_s peak-to-peak 0.01 N m; with the hysteresis: 0 exits,
0.001 N m, over the step and 20 random cases). With continuous actuation nothing changes
on those cases (the LQR is never left).

LQR region: the drive uses an ellipsoid twice the abstract SQTOC's (``lqr_scale`` 8 instead
of 4, u still clipped to ±û and x_0 to its limits). The drive's mismatch with (10.11)
(resistive drop, back-emf, Euler prediction) lets the SQTOC's terminal arc end a little off
x^ss; with the abstract scale it sometimes just misses the ellipsoid and runs a second
full-torque cycle (random seed 9, T_s* = −2.98 N m: 7.05 ms against 3.41 ms with 8, the
STPM trajectory's band time being 3.43 ms). 16 would catch more but slows small steps.

The T_e* of the SQTOC neglects the back-emf (10.5) (and the resistive drop): the inner loop
cannot always realise the slope û/τ_0 the outer loop assumes (|v⃗| ≤ û must also cover
r_s i_q + ω_mψ_m, ≈ 22 V + ω_m · 0.226 V of 294 V at full current). The thesis blames the
back-emf for the small overshoot of Fig 10.5. The SQTOC re-decides every period from the
measured state, so the discrepancy shows up as a small overshoot, not a drift. Measured on
the env's step (tests/test_torsion.py): overshoot 0.11 % (continuous) and 0.15 % (finite);
ω_m is only ≈ 11 rad/s el. when T_s enters its band (ω_mψ_m ≈ 2.5 V).

Controllers
-----------
``sqtoc`` (continuous and finite)
    :class:`TwoMassSQTOC`: T_s control, reference ``T_s_ref`` from the observation.
``pi_sqtoc`` (continuous and finite)
    :class:`TwoMassPISpeed`: load-speed control (Fig 10.8). A PI on ω_l, tuned by pole
    placement for ``dω_l/dt = (p/J_l)(T_s − T_l)`` (the thesis's ``G(s) = 1/(J_l s)`` on the
    mechanical speed has the same poles; here J = J_l/p for the electrical speed), natural
    frequency ω_n = 2π·8.67 rad/s (f_c/6.07, thesis-notes §1.6), ξ = 1/√2 (not given in the
    thesis; as Fig 4.8), conditional-integration anti-windup, gives the T_s reference of
    the SQTOC. Its output is clipped to the shaft torques the drive can hold while the
    whole system accelerates (x_2 = 0 steady state (10.14) within ``pi_margin``·T̂_e):
    ``(−m T̂_e + (σ−1)T_l)/σ ≤ T_s* ≤ (m T̂_e + (σ−1)T_l)/σ``, m = ``pi_margin`` (0.95, so
    that x_0^ss stays inside its limit and the Γ curve (10.24) is not degenerate).
    The controlled quantity changes (ω_l instead of the env's T_s): the ω_l reference is
    the constructor argument ``omega_l_ref`` [rad/s el.] (default 2π·50 rad/s el. = 1000
    rpm, the start-up of Fig 10.8); the env's ``T_s_ref`` is ignored. Change it between
    samples with :meth:`TwoMassPISpeed.set_reference` (speed reversal).

Delay compensation (§3.2.2): with the env's ``delay=1`` the state one period ahead is
predicted with the committed action: the currents by the Euler step (3.12)–(3.13), θ by
ω_mh, and the mechanics (10.2) by one Euler step.

``observation="measured"``: both run on the reduced-order EKF (:mod:`baselines.measured`)
with the large saturating LQR region of :data:`MEASURED_TUNING`; see there for why and the figures.

Tuned constants: :class:`TwoMassDriveTuning` (``sqtoc``) and :class:`TwoMassPISpeedTuning`
(``pi_sqtoc``), the ``tuning=`` argument.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from qtoc_envs import checks
from qtoc_envs.control.inner import TWO_MASS_FS_CURRENT_MARGIN
from qtoc_envs.physics.params import AbstractTwoMassParams, TwoMassParams

from .foc import PI, pi_pole_placement
from .pmsm import PMSMPolicy
from .predict import committed_voltage, pmsm_euler
from .registry import own_tuning, register
from .two_mass import LQR_CAP, TwoMassModel

TWO_MASS_TORSION = ("qtoc/TwoMassTorsion-v0",)
#: FS-MPC skips candidates predicted beyond this multiple of î (module docstring; the env's
#: ``command="torque"`` inner loop uses the same margin).
FS_CURRENT_MARGIN = TWO_MASS_FS_CURRENT_MARGIN
#: ω_l reference of the Fig 10.8 start-up [rad/s el.] (1000 rpm mechanical at p = 3).
OMEGA_L_REF = 2 * math.pi * 50


@dataclass(frozen=True)
class TwoMassDriveTuning:
    """The tuned constants of :class:`TwoMassSQTOC` (our design; the thesis gives no values)."""

    #: LQR hand-over hysteresis: the LQR, once acting, keeps the state until zᵀPz exceeds this
    #: multiple of the entry level of :meth:`TwoMassModel.lqr_action`: 4 (twice the radius) stops
    #: the FS torque ripple from kicking z across the frontier (module docstring).
    lqr_exit: float = 4.0
    #: the SQTOC's LQR ellipsoid as a multiple of the one on which |Kz| ≤ 0.9û: 8, twice the
    #: abstract SQTOC's 4, so the drive's terminal arc, a little off x^ss, still ends in it
    #: (module docstring).
    lqr_scale: float = 8.0
    #: the ellipsoid's cap by the x_0 margin (:attr:`TwoMassModel.lqr_cap`): the abstract SQTOC's.
    lqr_cap: float = LQR_CAP


@dataclass(frozen=True)
class TwoMassPISpeedTuning(TwoMassDriveTuning):
    """The tuned constants of :class:`TwoMassPISpeed`: the SQTOC's and the load-speed PI's (Fig 10.8)."""

    #: PI natural frequency [rad/s]: 2π·8.67 (8.67 Hz), "6 times slower" than f_c (thesis-notes §1.6).
    omega_n: float = 2 * math.pi * 8.67
    #: damping: 1/√2 (not given in the thesis; as Fig 4.8).
    zeta: float = 1 / math.sqrt(2)
    #: share of T̂_e the accelerating steady state may use: 0.95, so x_0^ss stays inside its limit
    #: and the Γ curve (10.24) is not degenerate (module docstring).
    pi_margin: float = 0.95


#: Measured mode (on the EKF): a large, saturating LQR region (why: baselines.measured docstring).
MEASURED_TUNING = {"sqtoc": TwoMassDriveTuning(lqr_scale=64.0, lqr_cap=16.0),
                   "pi_sqtoc": TwoMassPISpeedTuning(lqr_scale=64.0, lqr_cap=16.0)}


class TwoMassDrivePolicy(PMSMPolicy):
    """Shared plumbing: the drive state, the abstract state (10.9)–(10.10), SQTOC → T_e*, inner loop.

    Args:
        env: a ``qtoc/TwoMassTorsion-v0`` env. advance_angle: rotate the current
            predictions to dq at θ + ω_mh (default) or θ (see :mod:`baselines.pmsm`).
        sigma_delta: finite actuation: error feedback of the FS torque quantisation while
            the LQR acts (module docstring); False gives the plain FS-MPC torque loop.
        tuning: the LQR hand-over constants (default :class:`TwoMassDriveTuning`); the
            measured-mode variant uses :data:`MEASURED_TUNING`.
    """

    TUNING = TwoMassDriveTuning

    def __init__(self, env, advance_angle: bool = True, sigma_delta: bool = True,
                 tuning: TwoMassDriveTuning | None = None) -> None:
        super().__init__(env, advance_angle)
        self.tuning = own_tuning(tuning, self.TUNING)
        md = self.model
        if not isinstance(md.params, TwoMassParams):
            raise ValueError(f"env: expected a two-mass drive (TwoMassParams), got {type(md.params).__name__}")
        self.tms: TwoMassParams = md.params
        self.m = self.tms.motor                           # the PMSM electrics for the inner loop
        self.abstract = AbstractTwoMassParams.from_two_mass(self.tms, self.T_max, md.actuation)
        self.sqtoc = TwoMassModel(self.abstract, self.abstract.u_max, self.h)
        self.sqtoc.lqr_scale = float(self.tuning.lqr_scale)
        self.sqtoc.lqr_cap = float(self.tuning.lqr_cap)
        self.lam2 = (1.5 * self.m.p * self.m.psi_m) ** 2  # FS-MPC MTPA weight λ² (4.6)
        self.last_stage = ""
        self.last_T_ref = 0.0
        self.last_u = 0.0
        self.i_fs_max = FS_CURRENT_MARGIN * self.i_max
        self.fs_sigma_delta = checks.flag("sigma_delta", sigma_delta)
        self.lqr_exit = self.tuning.lqr_exit
        self.fs_step = self.h * self.abstract.u_max / self.abstract.tau0
        self.fs_carry = 0.0

    # ------------------------------------------------------------------ state
    def drive_state(self, o: list[float]) -> tuple[float, float, float, float, float, float]:
        """(i_α, i_β, ω_m, θ_m, T_s, ω_l) now, or predicted one period ahead when delay = 1."""
        ix = self._index
        i_a, i_b = o[ix["i_alpha"]], o[ix["i_beta"]]
        w_m, T_s, w_l = o[ix["omega_m"]], o[ix["T_s"]], o[ix["omega_l"]]
        th = math.atan2(o[ix["sin_theta"]], o[ix["cos_theta"]])
        if self.model.delay:
            m, t, h = self.m, self.tms, self.h
            v = committed_voltage(self._last, self.model.actuation, self.v_dc).reshape(1, 2)
            nxt = pmsm_euler(i_a, i_b, w_m, th, v, m.r_s, m.psi_m, m.L_d, m.L_q, h, th)
            te = m.torque(*self._dq(i_a, i_b, th))
            w_m, T_s, w_l = (w_m + h * m.p / t.J_m * (te - T_s),                      # (10.2), Euler
                             T_s + h * t.c / m.p * (w_m - w_l),
                             w_l + h * m.p / t.J_l * (T_s - o[ix["T_l"]]))
            i_a, i_b, th = nxt[0, 0], nxt[0, 1], th + o[ix["omega_m"]] * h
        return i_a, i_b, w_m, th, T_s, w_l

    def _state(self, o: list[float]) -> tuple[float, float, float, float]:
        """The electrical part (i_α, i_β, ω_m, θ_m) of :meth:`drive_state` (the inner loop's state)."""
        return self.drive_state(o)[:4]

    def abstract_state(self, state: tuple[float, ...]) -> tuple[float, float, float, float]:
        """(10.9)–(10.10): x = (T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s) from the drive state."""
        i_a, i_b, w_m, th, T_s, w_l = state
        te = self.m.torque(*self._dq(i_a, i_b, th))
        a = self.abstract
        return (te, a.k1 * (te - a.sigma * T_s), w_m - w_l, T_s)

    # ------------------------------------------------------------------ loops
    def torque_reference(self, x: tuple[float, ...], T_s_ref: float, T_l: float) -> float:
        """The SQTOC's T_e* = x_0 + h u/τ_0 (its x_0 prediction), clipped to ±T̂_e."""
        sq = self.sqtoc
        g = sq.targets(T_s_ref, T_l)
        u = None
        if self.last_stage == "lqr":          # LQR hysteresis: the region scaled by lqr_exit
            u = sq.lqr_action(x, g, sq.lqr_scale * self.lqr_exit, sq.lqr_cap * self.lqr_exit)
        if u is not None:
            u = sq.clip_u(x[0], u)
        else:
            u, self.last_stage = sq.control(x, g)
        self.last_u = u
        T_ref = x[0] + self.h * u / self.abstract.tau0
        return min(max(T_ref, -self.T_max), self.T_max)

    def torque_action(self, state: tuple[float, ...], T_ref: float):
        """Inner loop: CS-MPC torque + MTPA (continuous) or FS-MPC torque + MTPA (finite)."""
        elec = state[:4]
        if self.model.actuation == "continuous":
            return self.cs_mpc_action(elec, T_ref)
        lqr = self.last_stage == "lqr" and self.fs_sigma_delta
        T_cmd = T_ref + (self.fs_carry if lqr else 0.0)
        k, e_T = self.fs_torque(*elec, T_cmd, self.lam2, self.i_fs_max)             # no T_e cap here
        self.fs_carry = min(max(-e_T, -self.fs_step), self.fs_step) if lqr else 0.0
        return k

    def reset(self) -> None:
        super().reset()
        self.last_stage = ""
        self.fs_carry = 0.0

    def shaft_torque_reference(self, o: list[float], T_s_ref: float) -> tuple[tuple[float, ...], float]:
        """(drive state, T_e* [N m]): the outer loop's decision for the shaft-torque reference ``T_s_ref``."""
        state = self.drive_state(o)
        T_ref = self.torque_reference(self.abstract_state(state), T_s_ref, o[self._index["T_l"]])
        self.last_T_ref = T_ref
        return state, T_ref

    def control_shaft(self, o: list[float], T_s_ref: float):
        """One decision for the shaft-torque reference ``T_s_ref`` [N m] → env action."""
        state, T_ref = self.shaft_torque_reference(o, T_s_ref)
        return self.torque_action(state, T_ref)


class TwoMassSQTOC(TwoMassDrivePolicy):
    """Shaft-torque control (Fig 10.1): two-mass SQTOC → CS-MPC (or FS-MPC) torque + MTPA.

    The T_s reference is the observation's ``T_s_ref``. See the module docstring.
    """

    name = "sqtoc"

    def decide(self, o):
        return self.control_shaft(o, o[self._index["T_s_ref"]])


class TwoMassPISpeed(TwoMassDrivePolicy):
    """Load-speed control (Fig 10.8): PI on ω_l → T_s* → two-mass SQTOC → inner torque loop.

    Args:
        env: a ``qtoc/TwoMassTorsion-v0`` env. advance_angle, sigma_delta: see
            :class:`TwoMassDrivePolicy`.
        omega_l_ref: the load-speed reference [rad/s el.] (default 2π·50 = 1000 rpm).
        tuning: the SQTOC's and the PI's constants (default :class:`TwoMassPISpeedTuning`).
    """

    name = "pi_sqtoc"
    TUNING = TwoMassPISpeedTuning

    def __init__(self, env, advance_angle: bool = True, sigma_delta: bool = True,
                 omega_l_ref: float = OMEGA_L_REF, tuning: TwoMassPISpeedTuning | None = None) -> None:
        super().__init__(env, advance_angle, sigma_delta, tuning)
        pi_margin = self.tuning.pi_margin
        if not pi_margin <= 1:                         # a positive finite number (own_tuning)
            raise ValueError(f"tuning.pi_margin: expected a share of T̂_e in (0, 1], got {pi_margin!r}")
        self.set_reference(omega_l_ref)
        kp, ki = pi_pole_placement(self.tms.J_l / self.m.p, self.tuning.omega_n, self.tuning.zeta)
        self.pi = PI(kp, ki, self.h)
        self.pi_margin = float(pi_margin)
        self.last_T_s_ref = 0.0

    def set_reference(self, omega_l_ref: float) -> None:
        """Set the load-speed reference [rad/s el.]."""
        self.omega_l_ref = checks.real("omega_l_ref", omega_l_ref)

    def reset(self) -> None:
        super().reset()
        self.pi.reset()

    def shaft_limits(self, T_l: float) -> tuple[float, float]:
        """T_s* range whose accelerating steady state (10.14) keeps |x_0^ss| ≤ m T̂_e [N m]."""
        s, top = self.abstract.sigma, self.pi_margin * self.T_max
        return (-top + (s - 1) * T_l) / s, (top + (s - 1) * T_l) / s

    def decide(self, o):
        T_l = o[self._index["T_l"]]
        w_l = self.drive_state(o)[5]
        err = self.omega_l_ref - w_l
        lo, hi = self.shaft_limits(T_l)
        T_s_ref = min(max(self.pi.output(err), lo), hi)
        self.pi.update(err, T_s_ref)
        self.last_T_s_ref = T_s_ref
        return self.control_shaft(o, T_s_ref)


register("sqtoc", TwoMassSQTOC, envs=TWO_MASS_TORSION,
         description="two-mass SQTOC (§10.3, corrected) → CS-MPC / FS-MPC torque + MTPA (Fig 10.1)")
# benchmark=False: it tracks its own ω_l reference (omega_l_ref), not the env's T_s reference,
# so its T_s figures on the env's step say nothing; `--policy pi_sqtoc` still runs it.
register("pi_sqtoc", TwoMassPISpeed, envs=TWO_MASS_TORSION, benchmark=False,
         description="PI load speed ω_l (Fig 10.8, 8.67 Hz, omega_l_ref argument) over the two-mass SQTOC")
