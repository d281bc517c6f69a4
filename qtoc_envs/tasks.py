"""The task table: one row per environment id, no class per variant.

A :class:`Task` says which plant runs, which signals are observed (with their scales),
which are controlled (with their references and target bands), which limits hold, and
how episodes start. Units are SI with electrical angles and speeds (rad, rad/s).
Observations are normalised only at the boundary: element = signal / scale.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .physics import params as P
from .physics import steady_state
from .physics.steady_state import VoltageLine, im_line, pmsm_line
from .families import FAMILIES

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Obs:
    """One observation element: ``source`` is a signal name, ``ref:NAME`` or ``load``.

    ``bound`` is the declared Box bound in normalised units (|value/scale| ≤ bound).
    """

    name: str
    source: str
    scale: float
    bound: float = 1.0


@dataclass(frozen=True)
class Controlled:
    """A controlled quantity: its signal, its reference, error scale and band floor.

    ``per_sample``: the floor is what one sample of the actuation moves (hû/τ_0), given at
    the default period and dc-link voltage; an env with another h or v_dc scales it by
    (h/h_default)·(v_dc/565 V) (``DriveCore.band_floors``).
    """

    signal: str
    scale: float
    band_floor: float
    per_sample: bool = False


@dataclass(frozen=True)
class Limit:
    """|signal| ≤ soft is the operating limit (penalised beyond); |signal| > trip ends the episode."""

    signal: str
    soft: float | None
    trip: float


@dataclass(frozen=True)
class Scenario:
    """A named starting case: initial state, references and load, all in SI units.

    ``load_step`` = (time [s], new load torque [N m]) applied during the episode.
    ``plant_state``: for a start that depends on the plant (the IM magnetised to its flux), the
    state on the episode's parameters (``state`` is it on the task's preset).
    """

    state: dict[str, float]
    reference: dict[str, float]
    load: float = 0.0
    load_step: tuple[float, float] | None = None
    description: str = ""
    plant_state: Callable[[object], dict[str, float]] | None = None

    def state_on(self, params: object) -> dict[str, float]:
        """The starting state on the episode's plant ``params`` (a new dict)."""
        return dict(self.state if self.plant_state is None else self.plant_state(params))


@dataclass(frozen=True)
class SteadyPoint:
    """The steady operating point of a task's reference range that needs the most voltage:
    its voltage line (``qtoc_envs.physics.steady_state``), rotor speed [rad/s el.] and a
    description ("ω* = 2π·150 rad/s with T_l = 2.4 N m")."""

    line: VoltageLine
    omega: float
    what: str


@dataclass(frozen=True)
class Task:
    id: str
    chapter: str
    plant: str
    family: str                                   # pmsm | im | two_mass | abstract
    make_params: Callable[[str, float], object]   # (actuation, v_dc) -> params
    controlled: dict[str, Controlled]             # reference name -> controlled quantity
    observe_full: tuple[Obs, ...]
    observe_measured: tuple[Obs, ...]
    limits: tuple[Limit, ...]
    scenarios: dict[str, Scenario]
    sample: Callable[[np.random.Generator, object], Scenario]
    random_description: str
    #: Episode length [s]: covers the slowest transient of the random start distribution at the
    #: time-optimal bound (e.g. a PMSM speed reversal ±2π·150 rad/s against a 2.4 N m load: 0.75 s;
    #: an IM reversal ±2π·50 rad/s against 1.5 N m: 1.05 s).
    episode_time: float
    has_load: bool = True
    description: str = ""
    #: Operating limits and references a controller may know: T_max [N m], omega_max [rad/s], …
    constants: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)
    #: (params, extra load [N m]) -> the reference range's most demanding steady point; the env
    #: warns when û cannot hold it (``DriveCore``). The extra load is what the env's
    #: ``load_torque``, ``load_step`` and ``friction`` add to the random cases' largest load.
    steady_point: Callable[[object, float], SteadyPoint] | None = None
    #: The largest |load| [N m] (abstract: |d|) that ``sample`` draws; the env's ``load_torque``
    #: and ``friction`` add to it (``DriveCore`` checks the sum at construction).
    random_load: float = 0.0

    @property
    def is_abstract(self) -> bool:
        return self.family == "abstract"

    def __reduce__(self):
        """Pickle by id: a task row holds samplers (lambdas) that only its module can name."""
        return _task_by_id, (self.id,)

    def signals(self, x: np.ndarray, params) -> dict[str, np.ndarray]:
        return FAMILIES[self.family].signals(x, params)

I_MAX = 10.0
I_TRIP = 2.0 * I_MAX                  # |i_s| beyond twice the limit ends the episode
OMEGA_TRIP_PMSM = TWO_PI * 250        # [rad/s el.]
OMEGA_TRIP_IM = TWO_PI * 100
THETA_TRIP = 4 * math.pi              # position task [rad el.]
PSI_TRIP = 2.0                        # [Wb]
PSI_REF = 0.6                         # thesis flux reference [Wb]


def _currents(bound: float = I_TRIP / I_MAX) -> tuple[Obs, ...]:
    return (Obs("i_alpha", "i_alpha", I_MAX, bound), Obs("i_beta", "i_beta", I_MAX, bound))


def _encoder() -> tuple[Obs, ...]:
    return (Obs("cos_theta", "cos_theta", 1.0), Obs("sin_theta", "sin_theta", 1.0))


def _u(rng, lo, hi):
    """U(lo, hi): the same number as ``rng.uniform(lo, hi)`` (lo + (hi − lo)·u), 3× cheaper."""
    return float(lo + (hi - lo) * rng.random())


# ----------------------------------------------------------------------------- drive tasks
def _pmsm_point(m: P.PMSMParams, omega: float, torque: float, what: str) -> SteadyPoint:
    """The PMSM at speed ω [rad/s el.] with the MTPA currents of ``torque`` [N m] (at most T̂_e)."""
    torque = min(torque, m.max_torque)
    return SteadyPoint(pmsm_line(m, torque), omega, f"{what} (T_e = {torque:.3g} N m)")


def _im_point(m: P.IMParams, omega: float, psi: float, torque: float, what: str) -> SteadyPoint:
    return SteadyPoint(im_line(m, psi, torque), omega, f"{what} (|ψ_r| = {psi:g} Wb, T_e = {torque:.3g} N m)")


def _two_mass_point(m: P.TwoMassParams, T_s: float, load: float, t_end: float) -> SteadyPoint:
    """T_s* held against the load −|T_l| for the episode: both masses accelerate at
    p(T_s − T_l)/J_l, so T_e = T_s + (J_m/J_l)(T_s − T_l) and ω_m(t_end) = p(T_s − T_l)t_end/J_l."""
    net = T_s + load
    omega = m.motor.p * net * t_end / m.J_l
    return _pmsm_point(m.motor, omega, T_s + m.J_m / m.J_l * net,
                       f"T_s* = {T_s:g} N m held for {t_end * 1e3:g} ms against a load of {load:.3g} N m "
                       f"(ω_m → {omega:.0f} rad/s)")


def _pmsm_params(actuation: str, v_dc: float) -> P.PMSMParams:
    return P.PMSMParams(v_dc=v_dc)


def _im_params(actuation: str, v_dc: float) -> P.IMParams:
    return P.IMParams(v_dc=v_dc)


def _two_mass_params(actuation: str, v_dc: float) -> P.TwoMassParams:
    return P.TwoMassParams(motor=P.PMSMParams(v_dc=v_dc))


T_PT = P.T_MAX_PMSM_TORQUE
T_PS = P.T_MAX_PMSM_SPEED
T_IM = P.T_MAX_IM
T_TM = P.T_MAX_TWO_MASS
#: The largest |load| [N m] (abstract: |d|) of the random starts: U(±T̂/4) on the PMSM speed and
#: position drives and their DI/TI abstractions, and on the IM speed drive (``Task.random_load``).
PMSM_RANDOM_LOAD = 0.25 * T_PS
IM_RANDOM_LOAD = 0.25 * T_IM
_pmsm_current_limit = Limit("i_mag", I_MAX, I_TRIP)
_PMSM = P.PMSMParams()
#: [N m] The PMSMTorque band floor: the torque one finite-set sample can move, hû_FS/τ_0 with
#: τ_0 = 2L_q/(3pψ_m) (thesis-notes §14: 0.919 N m at 565.7 V). FS-MPC's inherent ripple is about
#: that peak-to-peak (1.1–1.2 N m measured, |error| up to ≈ 0.6–0.65 N m with EKF noise), so
#: a tighter floor (0.2, or 0.6 N m) makes the FS time-to-target the time of the last ripple
#: excursion, not of the step. It is 9 % of T̂_e = 10.24 N m. This is the floor at the default
#: h and v_dc; an env with another period or voltage scales it (``Controlled.per_sample``).
FS_TORQUE_STEP = P.H_FINITE * P.u_max(_PMSM.v_dc, "finite") * 3 * _PMSM.p * _PMSM.psi_m / (2 * _PMSM.L_q)

PMSM_TORQUE = Task(
    id="qtoc/PMSMTorque-v0", chapter="4", plant="pmsm_held", family="pmsm",
    make_params=_pmsm_params,
    # band floor = FS_TORQUE_STEP (0.918 N m), not 0.2 N m: see FS_TORQUE_STEP.
    controlled={"T_e": Controlled("T_e", T_PT, FS_TORQUE_STEP, per_sample=True)},
    observe_full=_currents() + _encoder() + (Obs("omega", "omega", OMEGA_TRIP_PMSM),
                                             Obs("T_e_ref", "ref:T_e", T_PT)),
    observe_measured=_currents() + _encoder() + (Obs("T_e_ref", "ref:T_e", T_PT),),
    limits=(_pmsm_current_limit, Limit("omega", None, OMEGA_TRIP_PMSM)),
    scenarios={"step": Scenario({"omega": TWO_PI * 30}, {"T_e": T_PT},
                                description="T_e 0 → 10.24 N m at ω = 2π·30 rad/s, θ = 0 (Fig 4.7)")},
    sample=lambda rng, p: Scenario({"omega": _u(rng, -TWO_PI * 100, TWO_PI * 100),
                                    "theta": _u(rng, -math.pi, math.pi)},
                                   {"T_e": _u(rng, -T_PT, T_PT)}),
    random_description="i = 0; ω ~ U(±2π·100) rad/s (held); θ ~ U(±π); T_e* ~ U(±10.24) N m",
    episode_time=3e-3, has_load=False, constants={"T_max": T_PT, "i_max": I_MAX},
    steady_point=lambda p, load: _pmsm_point(p, TWO_PI * 100, T_PT, "T_e* = 10.24 N m at the held ω = 2π·100 rad/s"),
    description="PMSM torque control with MTPA; the speed is held by the load machine.",
)

PMSM_SPEED = Task(
    id="qtoc/PMSMSpeed-v0", chapter="7", plant="pmsm", family="pmsm", make_params=_pmsm_params,
    controlled={"omega": Controlled("omega", TWO_PI * 150, TWO_PI * 1.0)},
    observe_full=_currents() + _encoder() + (Obs("omega", "omega", OMEGA_TRIP_PMSM),
                                             Obs("omega_ref", "ref:omega", OMEGA_TRIP_PMSM),
                                             Obs("T_l", "load", T_PS)),
    observe_measured=_currents() + _encoder() + (Obs("omega_ref", "ref:omega", OMEGA_TRIP_PMSM),),
    limits=(_pmsm_current_limit, Limit("omega", None, OMEGA_TRIP_PMSM)),
    scenarios={
        "step": Scenario({}, {"omega": TWO_PI * 150},
                         description="ω 0 → 2π·150 rad/s from rest (Figs 7.3, 7.6)"),
        "load_step": Scenario({"omega": TWO_PI * 50}, {"omega": TWO_PI * 50}, 0.0, (5e-3, 5.0),
                              description="at ω* = 2π·50, T_l 0 → 5 N m at 5 ms (Fig 3.5's load)"),
    },
    sample=lambda rng, p: Scenario({"omega": _u(rng, -TWO_PI * 150, TWO_PI * 150),
                                    "theta": _u(rng, -math.pi, math.pi)},
                                   {"omega": _u(rng, -TWO_PI * 150, TWO_PI * 150)},
                                   _u(rng, -PMSM_RANDOM_LOAD, PMSM_RANDOM_LOAD)),
    random_description="i = 0; ω, ω* ~ U(±2π·150) rad/s; θ ~ U(±π); T_l ~ U(±2.4) N m",
    random_load=PMSM_RANDOM_LOAD,
    episode_time=0.8, constants={"T_max": T_PS, "i_max": I_MAX},
    steady_point=lambda p, load: _pmsm_point(p, TWO_PI * 150, PMSM_RANDOM_LOAD + load,
                                             f"ω* = 2π·150 rad/s with T_l = {PMSM_RANDOM_LOAD + load:.3g} N m"),
    description="PMSM speed control; T_e limited to 9.58 N m.",
)

PMSM_POSITION = Task(
    id="qtoc/PMSMPosition-v0", chapter="9", plant="pmsm", family="pmsm", make_params=_pmsm_params,
    controlled={"theta": Controlled("theta", 6.0, 0.05)},
    observe_full=_currents() + _encoder() + (Obs("omega", "omega", OMEGA_TRIP_PMSM),
                                             Obs("theta", "theta", THETA_TRIP),
                                             Obs("theta_ref", "ref:theta", THETA_TRIP),
                                             Obs("T_l", "load", T_PS)),
    observe_measured=_currents() + _encoder() + (Obs("theta", "theta_encoder", THETA_TRIP),
                                                 Obs("theta_ref", "ref:theta", THETA_TRIP)),
    limits=(_pmsm_current_limit, Limit("omega", P.OMEGA_MAX_POSITION, OMEGA_TRIP_PMSM),
            Limit("theta", None, THETA_TRIP)),
    scenarios={
        "step": Scenario({"theta": -3.0}, {"theta": 3.0},
                         description="θ −3 → 3 rad from rest (Fig 9.4)"),
        "load_step": Scenario({"theta": 3.0}, {"theta": 3.0}, 0.0, (5e-3, 5.0),
                              description="held at θ* = 3 rad, T_l 0 → 5 N m at 5 ms (Fig 9.6)"),
    },
    sample=lambda rng, p: Scenario({"theta": _u(rng, -math.pi, math.pi)},
                                   {"theta": _u(rng, -math.pi, math.pi)},
                                   _u(rng, -PMSM_RANDOM_LOAD, PMSM_RANDOM_LOAD)),
    random_description="i = 0, ω = 0; θ, θ* ~ U(±π) rad; T_l ~ U(±2.4) N m",
    random_load=PMSM_RANDOM_LOAD,
    episode_time=0.2, constants={"T_max": T_PS, "i_max": I_MAX, "omega_max": P.OMEGA_MAX_POSITION},
    steady_point=lambda p, load: _pmsm_point(p, P.OMEGA_MAX_POSITION, PMSM_RANDOM_LOAD + load,
                                             f"the speed limit |ω_r| = 2π·120 rad/s the position moves at, with "
                                             f"T_l = {PMSM_RANDOM_LOAD + load:.3g} N m"),
    description="PMSM position control with |ω_r| ≤ 2π·120 rad/s and T_e ≤ 9.58 N m.",
)

IM_FLUX = Task(
    id="qtoc/IMFlux-v0", chapter="6", plant="im_held", family="im", make_params=_im_params,
    controlled={"psi": Controlled("psi", PSI_REF, 0.01), "T_e": Controlled("T_e", T_IM, 0.2)},
    observe_full=_currents() + (Obs("psi_alpha", "psi_alpha", PSI_TRIP), Obs("psi_beta", "psi_beta", PSI_TRIP),
                                Obs("omega", "omega", OMEGA_TRIP_IM), Obs("psi_ref", "ref:psi", PSI_TRIP),
                                Obs("T_e_ref", "ref:T_e", T_IM)),
    observe_measured=_currents() + _encoder() + (Obs("psi_ref", "ref:psi", PSI_TRIP),
                                                 Obs("T_e_ref", "ref:T_e", T_IM)),
    limits=(Limit("i_mag", I_MAX, I_TRIP), Limit("psi", None, PSI_TRIP),
            Limit("omega", None, OMEGA_TRIP_IM)),
    scenarios={"step": Scenario({}, {"psi": PSI_REF, "T_e": 0.0},
                                description="|ψ_r| 0 → 0.6 Wb at rest, T_e* = 0 (Figs 6.4, 6.7)")},
    sample=lambda rng, p: Scenario({"omega": _u(rng, -TWO_PI * 25, TWO_PI * 25)},
                                   {"psi": _u(rng, 0.3, 0.9), "T_e": _u(rng, -0.5 * T_IM, 0.5 * T_IM)}),
    random_description="i = ψ = 0; ω ~ U(±2π·25) rad/s (held); |ψ|* ~ U(0.3, 0.9) Wb; T_e* ~ U(±3) N m",
    episode_time=0.1, has_load=False, constants={"T_max": T_IM, "i_max": I_MAX},
    steady_point=lambda p, load: _im_point(p, TWO_PI * 25, 0.9, 0.5 * T_IM,
                                           "|ψ|* = 0.9 Wb, T_e* = 3 N m at the held ω = 2π·25 rad/s"),
    description="Induction-motor rotor-flux and torque control; the speed is held.",
)


def _im_magnetised(psi: float, m: P.IMParams) -> dict[str, float]:
    return {"psi_alpha": psi, "i_alpha": psi / m.L_m}


IM_SPEED = Task(
    id="qtoc/IMSpeed-v0", chapter="8", plant="im", family="im", make_params=_im_params,
    controlled={"omega": Controlled("omega", TWO_PI * 50, TWO_PI * 0.5),
                "psi": Controlled("psi", PSI_REF, 0.02)},
    observe_full=_currents() + (Obs("psi_alpha", "psi_alpha", PSI_TRIP), Obs("psi_beta", "psi_beta", PSI_TRIP),
                                Obs("omega", "omega", OMEGA_TRIP_IM), Obs("omega_ref", "ref:omega", OMEGA_TRIP_IM),
                                Obs("psi_ref", "ref:psi", PSI_TRIP), Obs("T_l", "load", T_IM)),
    observe_measured=_currents() + _encoder() + (Obs("omega_ref", "ref:omega", OMEGA_TRIP_IM),
                                                 Obs("psi_ref", "ref:psi", PSI_TRIP)),
    limits=(Limit("i_mag", I_MAX, I_TRIP), Limit("psi", None, PSI_TRIP), Limit("omega", None, OMEGA_TRIP_IM)),
    scenarios={
        "step": Scenario(_im_magnetised(PSI_REF, P.IM_TABLE_2_2), {"omega": TWO_PI * 50, "psi": PSI_REF},
                         description="ω 0 → 2π·50 rad/s after magnetisation to 0.6 Wb (Figs 8.3, 8.6)",
                         plant_state=lambda p: _im_magnetised(PSI_REF, p)),
        "load_step": Scenario(dict(_im_magnetised(PSI_REF, P.IM_TABLE_2_2), omega=TWO_PI * 25),
                              {"omega": TWO_PI * 25, "psi": PSI_REF}, 0.0, (10e-3, 3.0),
                              description="at ω* = 2π·25, T_l 0 → 3 N m at 10 ms",
                              plant_state=lambda p: dict(_im_magnetised(PSI_REF, p), omega=TWO_PI * 25)),
    },
    sample=lambda rng, p: Scenario(dict(_im_magnetised(PSI_REF, p), omega=_u(rng, -TWO_PI * 50, TWO_PI * 50),
                                        theta=_u(rng, -math.pi, math.pi)),
                                   {"omega": _u(rng, -TWO_PI * 50, TWO_PI * 50), "psi": PSI_REF},
                                   _u(rng, -IM_RANDOM_LOAD, IM_RANDOM_LOAD)),
    random_description="magnetised to 0.6 Wb; ω, ω* ~ U(±2π·50) rad/s; T_l ~ U(±1.5) N m",
    random_load=IM_RANDOM_LOAD,
    episode_time=1.1, constants={"T_max": T_IM, "i_max": I_MAX, "psi_ref": PSI_REF},
    steady_point=lambda p, load: _im_point(p, TWO_PI * 50, PSI_REF, IM_RANDOM_LOAD + load,
                                           f"ω* = 2π·50 rad/s with T_l = {IM_RANDOM_LOAD + load:.3g} N m"),
    description="Induction-motor speed control with the rotor flux held at |ψ|*; T_e ≤ 6 N m.",
)

TWO_MASS = Task(
    id="qtoc/TwoMassTorsion-v0", chapter="10", plant="two_mass", family="two_mass",
    make_params=_two_mass_params,
    controlled={"T_s": Controlled("T_s", 7.0, 0.1)},
    observe_full=_currents() + _encoder() + (Obs("omega_m", "omega_m", OMEGA_TRIP_PMSM),
                                             Obs("T_s", "T_s", 3 * T_TM),
                                             Obs("omega_l", "omega_l", OMEGA_TRIP_PMSM),
                                             Obs("T_s_ref", "ref:T_s", 3 * T_TM),
                                             Obs("T_l", "load", T_TM)),
    observe_measured=_currents() + _encoder() + (Obs("T_s_ref", "ref:T_s", 3 * T_TM),),
    limits=(_pmsm_current_limit, Limit("T_s", None, 3 * T_TM), Limit("omega_m", None, OMEGA_TRIP_PMSM),
            Limit("omega_l", None, OMEGA_TRIP_PMSM)),
    scenarios={"step": Scenario({}, {"T_s": 7.0}, description="T_s 0 → 7 N m from rest (Fig 10.5)")},
    sample=lambda rng, p: Scenario({"theta_m": _u(rng, -math.pi, math.pi)},
                                   {"T_s": _u(rng, -7.0, 7.0)}),
    random_description="at rest, θ_m ~ U(±π); T_s* ~ U(±7) N m; no load",
    episode_time=0.02, constants={"T_max": T_TM, "i_max": I_MAX},
    steady_point=lambda p, load: _two_mass_point(p, 7.0, load, 0.02),
    description="Shaft-torque control of a PMSM two-mass drive (elastic shaft, f_c = 52.6 Hz).",
)


# ----------------------------------------------------------------------------- abstract tasks
def _abstract(system: str):
    return lambda actuation, v_dc: P.abstract_preset(system, actuation, v_dc)


_TMS = P.abstract_preset("two_mass", "continuous")

DOUBLE_INTEGRATOR = Task(
    id="qtoc/DoubleIntegrator-v0", chapter="5", plant="di", family="abstract", make_params=_abstract("di"),
    controlled={"x1": Controlled("x1", TWO_PI * 150, TWO_PI * 1.0)},
    observe_full=(Obs("x0", "x0", 2 * T_PS), Obs("x1", "x1", OMEGA_TRIP_PMSM),
                  Obs("x1_ref", "ref:x1", OMEGA_TRIP_PMSM), Obs("d", "load", T_PS)),
    observe_measured=(),
    limits=(Limit("x0", T_PS, 2 * T_PS), Limit("x1", None, OMEGA_TRIP_PMSM)),
    scenarios={"step": Scenario({}, {"x1": TWO_PI * 150},
                                description="x 0 → (0, 2π·150): the PMSM speed step as a DI (7.13)")},
    sample=lambda rng, p: (lambda d: Scenario({"x0": d, "x1": _u(rng, -TWO_PI * 150, TWO_PI * 150)},
                                              {"x1": _u(rng, -TWO_PI * 150, TWO_PI * 150)}, d))(
        _u(rng, -PMSM_RANDOM_LOAD, PMSM_RANDOM_LOAD)),
    random_description="x_0 = d ~ U(±2.4); x_1, x_1* ~ U(±2π·150)",
    random_load=PMSM_RANDOM_LOAD,
    episode_time=0.8,
    description="Abstract double integrator (5.1) with the PMSM-speed τ's of (7.13): x_0 = T_e, x_1 = ω_r.",
)

TRIPLE_INTEGRATOR = Task(
    id="qtoc/TripleIntegrator-v0", chapter="9", plant="ti", family="abstract", make_params=_abstract("ti"),
    controlled={"x2": Controlled("x2", 6.0, 0.05)},
    observe_full=(Obs("x0", "x0", 2 * T_PS), Obs("x1", "x1", 2 * P.OMEGA_MAX_POSITION),
                  Obs("x2", "x2", THETA_TRIP), Obs("x2_ref", "ref:x2", THETA_TRIP), Obs("d", "load", T_PS)),
    observe_measured=(),
    limits=(Limit("x0", T_PS, 2 * T_PS), Limit("x1", P.OMEGA_MAX_POSITION, 2 * P.OMEGA_MAX_POSITION),
            Limit("x2", None, THETA_TRIP)),
    scenarios={"step": Scenario({"x2": -3.0}, {"x2": 3.0},
                                description="x_2 −3 → 3: the PMSM position step as a TI (9.5)")},
    sample=lambda rng, p: (lambda d: Scenario({"x0": d, "x2": _u(rng, -math.pi, math.pi)},
                                              {"x2": _u(rng, -math.pi, math.pi)}, d))(
        _u(rng, -PMSM_RANDOM_LOAD, PMSM_RANDOM_LOAD)),
    random_description="x_0 = d ~ U(±2.4), x_1 = 0; x_2, x_2* ~ U(±π)",
    random_load=PMSM_RANDOM_LOAD,
    episode_time=0.2,
    description="Abstract triple integrator (9.1) with the PMSM-position τ's of (9.5).",
)


def _tms_steady(x3: float, d: float, p: P.AbstractTwoMassParams) -> dict[str, float]:
    """(10.14): x^ss = [σx_3 − (σ−1)d, −k_d d/ω_c, 0, x_3]."""
    return dict(zip(("x0", "x1", "x2", "x3"), steady_state.PY.two_mass_steady_state(p.sigma, p.k_d, p.omega_c, x3, d)))


def _tms_complete(state: dict[str, float], p: P.AbstractTwoMassParams) -> dict[str, float]:
    """Fill x_1 from the invariant x_1 = k_1(x_0 − σx_3); reject a state that breaks it."""
    out = dict(state)
    x1 = p.k1 * (out.get("x0", 0.0) - p.sigma * out.get("x3", 0.0))
    if "x1" in out and abs(out["x1"] - x1) > 1e-6 * max(1.0, abs(x1)):
        raise ValueError(f"state: x1 = {out['x1']:.6g} breaks the invariant x1 = k1 (x0 − σ x3) = {x1:.6g}")
    out["x1"] = x1
    return out


ABSTRACT_TWO_MASS = Task(
    id="qtoc/AbstractTwoMass-v0", chapter="10", plant="abstract_two_mass", family="abstract",
    make_params=_abstract("two_mass"),
    controlled={"x3": Controlled("x3", 7.0, 0.1)},
    observe_full=(Obs("x0", "x0", 2 * T_TM), Obs("x1", "x1", _TMS.k1 * (2 + 3 * _TMS.sigma) * T_TM),
                  Obs("x2", "x2", 1000.0), Obs("x3", "x3", 3 * T_TM), Obs("x3_ref", "ref:x3", 3 * T_TM),
                  Obs("d", "load", T_TM)),
    observe_measured=(),
    limits=(Limit("x0", T_TM, 2 * T_TM), Limit("x1", None, _TMS.k1 * (2 + 3 * _TMS.sigma) * T_TM),
            Limit("x2", None, 1000.0), Limit("x3", None, 3 * T_TM)),
    scenarios={"step": Scenario({}, {"x3": 7.0}, description="x_3 (T_s) 0 → 7 from rest (Fig 10.5)")},
    sample=lambda rng, p: Scenario(_tms_steady(_u(rng, -5.0, 5.0), 0.0, p), {"x3": _u(rng, -7.0, 7.0)}),
    random_description="steady state (10.14) at x_3 ~ U(±5), d = 0; x_3* ~ U(±7)",
    episode_time=0.02,
    description="Abstract two-mass system (10.11) with the Table 10.1 parameters of (10.12)–(10.13).",
    extras={"complete_state": _tms_complete},
)

def _task_by_id(task_id: str) -> Task:
    return TASKS[task_id]


TASKS: dict[str, Task] = {t.id: t for t in (PMSM_TORQUE, PMSM_SPEED, PMSM_POSITION, IM_FLUX, IM_SPEED,
                                             TWO_MASS, DOUBLE_INTEGRATOR, TRIPLE_INTEGRATOR,
                                             ABSTRACT_TWO_MASS)}
