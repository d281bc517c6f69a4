"""Model parameters: frozen dataclasses with the thesis presets and validation.

Every speed and angle is **electrical** (rad/s, rad), as in the thesis (thesis-notes §0).
Each dataclass validates its fields on construction: a non-positive resistance,
inductance, inertia, stiffness, limit or voltage, ``L_m >= L_s`` or a NaN raises
``ValueError`` naming the field.  ``kernel()`` returns a plain ``NamedTuple`` of
floats that the compiled right-hand sides (``qtoc_envs.physics.plants``) take.

Presets:

* :data:`PMSM_TABLE_2_1` — Table 2.1 (thesis-notes §1.1).
* :data:`IM_TABLE_2_2` — Table 2.2 (thesis-notes §1.2).
* :data:`TWO_MASS_TABLE_10_1` — Table 10.1 mechanics with Table 2.1 electrics (thesis-notes §1.3).

Abstract systems (:class:`DIParams`, :class:`TIParams`, :class:`AbstractTwoMassParams`)
are built from a drive by the thesis mappings (7.13), (6.14)/(8.5), (8.8), (9.5) and
(10.12)–(10.13); see their ``from_*`` constructors.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from .. import checks
from .formulas import PY
from .switching_curves import PY as SWITCHING

SQRT3 = math.sqrt(3.0)
#: Default dc-link voltage [V]. The thesis never states one; 565 V reproduces its timing
#: ratios ("233 times", "about 50 times"), thesis-notes §14.
V_DC_DEFAULT = 565.0
#: Sampling periods [s], thesis-notes §1.4.
H_FINITE = 30.725e-6
H_CONTINUOUS = 46.088e-6
#: Share of the inscribed-circle amplitude used by continuous-set (SVM) schemes, (6.5).
SVM_MARGIN = 0.9


def u_max(v_dc: float, actuation: str) -> float:
    """Actuation bound û [V] of (1.7)/(6.4)/(6.5).

    ``finite``: the inscribed-circle radius (√3/3)·v_dc; ``continuous``: 0.9 of it.
    """
    if actuation == "finite":
        return v_dc / SQRT3
    if actuation == "continuous":
        return SVM_MARGIN * v_dc / SQRT3
    raise ValueError(f"actuation: expected 'finite' or 'continuous', got {actuation!r}")


def _check_positive(obj, names: tuple[str, ...]) -> None:
    """Every field of ``obj`` a finite real number, those in ``names`` positive, and each that is
    not zero of a magnitude in ``checks.PARAM_MAGNITUDE_RANGE``; a ValueError naming the field."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{f.name}: expected a real number, got {value!r}")
        _check_magnitude(f.name, value, positive=f.name in names)


def _check_magnitude(name: str, value: float, positive: bool) -> None:
    lo, hi = checks.PARAM_MAGNITUDE_RANGE
    if math.isnan(value) or math.isinf(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"{name}: expected a positive value, got {value!r}")
    if value != 0 and not lo <= abs(value) <= hi:
        raise ValueError(f"{name}: expected a magnitude in {lo:g} … {hi:g} (SI units), got {value!r}")


class PMSMKernel(NamedTuple):
    p: float
    r_s: float
    psi_m: float
    L_d: float
    L_q: float
    J_m: float


@dataclass(frozen=True)
class PMSMParams:
    """Permanent-magnet synchronous motor, Table 2.1.

    Attributes:
        p: pole pairs. r_s: stator resistance [Ω]. psi_m: magnet flux [Wb].
        L_d, L_q: d/q inductances [H]. J_m: rotor inertia [kg m²].
        v_dc: dc-link voltage [V]. i_max: stator-current limit |i_s| ≤ î [A].
    """

    p: int = 3
    r_s: float = 2.2
    psi_m: float = 0.226
    L_d: float = 8.4e-3
    L_q: float = 11.1e-3
    J_m: float = 8.56e-3
    v_dc: float = V_DC_DEFAULT
    i_max: float = 10.0

    def __post_init__(self) -> None:
        _check_positive(self, ("p", "r_s", "psi_m", "L_d", "L_q", "J_m", "v_dc", "i_max"))

    def kernel(self) -> PMSMKernel:
        return PMSMKernel(float(self.p), self.r_s, self.psi_m, self.L_d, self.L_q, self.J_m)

    @property
    def fastest_time_constant(self) -> float:
        """The stator's electrical time constant min(L_d, L_q)/r_s [s] (3.8 ms for Table 2.1)."""
        return min(self.L_d, self.L_q) / self.r_s

    def torque(self, i_d: float, i_q: float) -> float:
        """Electrical torque (2.30) [N m] from dq currents [A]."""
        return PY.pmsm_torque(self.p, self.psi_m, self.L_d, self.L_q, i_d, i_q)

    def mtpa_currents(self, i_n: float) -> tuple[float, float]:
        """MTPA dq currents [A] for a current magnitude i_n [A]: (4.2)–(4.3).

        Written as the root of 2k i_d² + i_d − k i_n² = 0 with k = (L_d − L_q)/ψ_m, which
        is (4.2) rearranged and also holds for L_d ≥ L_q. At i_n = 10 A (Table 2.1):
        i_d = −1.1624 A, i_q = 9.9322 A.
        """
        k = (self.L_d - self.L_q) / self.psi_m
        a = abs(i_n)
        i_d = 0.0 if k == 0.0 else (-1.0 + math.sqrt(1.0 + 8.0 * k * k * a * a)) / (4.0 * k)
        i_q = math.copysign(math.sqrt(max(a * a - i_d * i_d, 0.0)), i_n)
        return i_d, i_q

    @property
    def max_torque(self) -> float:
        """Largest torque at |i_s| = î under MTPA [N m] (10.2413 N m for Table 2.1, thesis-notes §14)."""
        return self.torque(*self.mtpa_currents(self.i_max))


class IMKernel(NamedTuple):
    p: float
    r_s: float
    r_r: float
    L_s: float
    L_r: float
    L_m: float
    J_m: float
    k_r: float
    sigma: float
    r_sigma: float
    tau_sigma: float
    tau_r: float


@dataclass(frozen=True)
class IMParams:
    """Squirrel-cage induction motor, Table 2.2 (rotor quantities referred to the stator).

    Attributes:
        p: pole pairs. r_s, r_r: stator/rotor resistance [Ω]. L_s, L_r, L_m: stator,
        rotor and magnetising inductance [H]. J_m: inertia [kg m²]. v_dc [V]. i_max [A].
    """

    p: int = 1
    r_s: float = 2.5
    r_r: float = 1.57
    L_s: float = 324.8e-3
    L_r: float = 324.8e-3
    L_m: float = 318.0e-3
    J_m: float = 7.53e-3
    v_dc: float = V_DC_DEFAULT
    i_max: float = 10.0

    def __post_init__(self) -> None:
        _check_positive(self, ("p", "r_s", "r_r", "L_s", "L_r", "L_m", "J_m", "v_dc", "i_max"))
        if self.L_m >= self.L_s:
            raise ValueError(f"L_m: expected L_m < L_s = {self.L_s}, got {self.L_m}")
        if self.L_m >= self.L_r:
            raise ValueError(f"L_m: expected L_m < L_r = {self.L_r}, got {self.L_m}")

    @property
    def k_r(self) -> float:
        return self.L_m / self.L_r

    @property
    def sigma(self) -> float:
        """Leakage factor σ = 1 − L_m²/(L_s L_r)."""
        return 1.0 - self.L_m**2 / (self.L_s * self.L_r)

    @property
    def r_sigma(self) -> float:
        return self.r_s + self.k_r**2 * self.r_r

    @property
    def tau_sigma(self) -> float:
        return self.sigma * self.L_s / self.r_sigma

    @property
    def tau_r(self) -> float:
        return self.L_r / self.r_r

    @property
    def fastest_time_constant(self) -> float:
        """The stator transient time constant τ_σ = σL_s/r_σ [s] (3.4 ms for Table 2.2)."""
        return self.tau_sigma

    def kernel(self) -> IMKernel:
        return IMKernel(float(self.p), self.r_s, self.r_r, self.L_s, self.L_r, self.L_m, self.J_m,
                        self.k_r, self.sigma, self.r_sigma, self.tau_sigma, self.tau_r)


class TwoMassKernel(NamedTuple):
    p: float
    r_s: float
    psi_m: float
    L_d: float
    L_q: float
    J_m: float
    J_l: float
    c: float


@dataclass(frozen=True)
class TwoMassParams:
    """PMSM driving a load through an elastic shaft: Table 10.1 mechanics, Table 2.1 electrics.

    Attributes:
        motor: the PMSM electrics (its J_m is replaced by ``J_m`` here).
        J_m, J_l: motor-side and load-side inertia [kg m²]. c: shaft stiffness [N m/rad].
    """

    motor: PMSMParams = PMSMParams()
    J_m: float = 3.265e-3
    J_l: float = 8.815e-3
    c: float = 260.657

    def __post_init__(self) -> None:
        if not isinstance(self.motor, PMSMParams):
            raise ValueError(f"motor: expected PMSMParams, got {type(self.motor).__name__}")
        for name in ("J_m", "J_l", "c"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name}: expected a positive finite value, got {value!r}")
            _check_magnitude(name, value, positive=True)

    @property
    def omega_c(self) -> float:
        """Shaft resonance (10.4) [rad/s]; 330.762 rad/s for Table 10.1."""
        return math.sqrt(self.c * (self.J_m + self.J_l) / (self.J_m * self.J_l))

    @property
    def sigma(self) -> float:
        """σ = 1 + J_m/J_l (chapter 10's σ, not the IM leakage factor)."""
        return 1.0 + self.J_m / self.J_l

    @property
    def fastest_time_constant(self) -> float:
        """The faster of the motor's electrical time constant and the shaft's 1/ω_c [s]."""
        return min(self.motor.fastest_time_constant, 1.0 / self.omega_c)

    def kernel(self) -> TwoMassKernel:
        m = self.motor
        return TwoMassKernel(float(m.p), m.r_s, m.psi_m, m.L_d, m.L_q, self.J_m, self.J_l, self.c)


PMSM_TABLE_2_1 = PMSMParams()
IM_TABLE_2_2 = IMParams()
TWO_MASS_TABLE_10_1 = TwoMassParams()


# ----------------------------------------------------------------------------- abstract systems
class DIKernel(NamedTuple):
    tau0: float
    tau1: float


@dataclass(frozen=True)
class DIParams:
    """Double integrator (5.1)/(5.11): ẋ_0 = u/τ_0, ẋ_1 = (x_0 − d)/τ_1, |u| ≤ û, |x_0| ≤ x̂_0.

    Preset: :func:`abstract_preset` (the PMSM speed mapping (7.13): x_0 = T_e [N m],
    x_1 = ω_r [rad/s el.], u = v_q [V]).
    """

    tau0: float
    tau1: float
    u_max: float
    x0_max: float

    def __post_init__(self) -> None:
        _check_positive(self, ("tau0", "tau1", "u_max", "x0_max"))

    def kernel(self) -> DIKernel:
        return DIKernel(self.tau0, self.tau1)

    @property
    def fastest_time_constant(self) -> float:
        """Pure integrators have no time constant to resolve: inf."""
        return math.inf

    @property
    def tau(self) -> float:
        """Switching-curve constant τ = τ_0/(2 τ_1 û) of (5.8)."""
        return SWITCHING.di_tau(self.tau0, self.tau1, self.u_max)

    @classmethod
    def from_pmsm_speed(cls, m: PMSMParams, T_max: float, actuation: str) -> "DIParams":
        """(7.13): u = v_q, x_0 = T_e, τ_0 = 2L_q/(3pψ_m), x_1 = ω_r, τ_1 = J_m/p."""
        return cls(2 * m.L_q / (3 * m.p * m.psi_m), m.J_m / m.p, u_max(m.v_dc, actuation), T_max)

    @classmethod
    def from_im_flux(cls, m: IMParams, actuation: str) -> "DIParams":
        """(6.14)/(8.5): u = v_d, x_0 = i_d, τ_0 = σL_s, x_1 = ψ_d, τ_1 = τ_r/L_m, x̂_0 = î."""
        return cls(m.sigma * m.L_s, m.tau_r / m.L_m, u_max(m.v_dc, actuation), m.i_max)

    @classmethod
    def from_im_speed(cls, m: IMParams, psi: float, T_max: float, actuation: str) -> "DIParams":
        """(8.8): u = v_q, x_0 = T_e, τ_0 = 2σL_s/(3pk_rψ_d), x_1 = ω_r, τ_1 = J_m/p."""
        return cls(2 * m.sigma * m.L_s / (3 * m.p * m.k_r * psi), m.J_m / m.p,
                   u_max(m.v_dc, actuation), T_max)


class TIKernel(NamedTuple):
    tau0: float
    tau1: float
    tau2: float


@dataclass(frozen=True)
class TIParams:
    """Triple integrator (9.1)–(9.2) with limits (9.7)–(9.10): |x_0| ≤ x̂_0, |x_1| ≤ x̂_1.

    Preset: :func:`abstract_preset` (the PMSM position mapping (9.5): x_0 = T_e [N m],
    x_1 = ω_r [rad/s el.], x_2 = θ_r [rad el.], τ_2 = 1).
    """

    tau0: float
    tau1: float
    tau2: float
    u_max: float
    x0_max: float
    x1_max: float

    def __post_init__(self) -> None:
        _check_positive(self, ("tau0", "tau1", "tau2", "u_max", "x0_max", "x1_max"))

    def kernel(self) -> TIKernel:
        return TIKernel(self.tau0, self.tau1, self.tau2)

    @property
    def fastest_time_constant(self) -> float:
        """Pure integrators have no time constant to resolve: inf."""
        return math.inf

    @classmethod
    def from_pmsm_position(cls, m: PMSMParams, T_max: float, omega_max: float,
                           actuation: str) -> "TIParams":
        """(9.5): τ_0 = 2L_q/(3pψ_m), τ_1 = J_m/p, τ_2 = 1."""
        return cls(2 * m.L_q / (3 * m.p * m.psi_m), m.J_m / m.p, 1.0, u_max(m.v_dc, actuation),
                   T_max, omega_max)


class AbstractTwoMassKernel(NamedTuple):
    tau0: float
    omega_c: float
    k_u: float
    k_d: float
    tau3: float


@dataclass(frozen=True)
class AbstractTwoMassParams:
    """Abstract two-mass system (10.11): ẋ_0 = u/τ_0, ẋ_1 = −ω_c x_2 + k_u u,
    ẋ_2 = ω_c x_1 + k_d d, ẋ_3 = x_2/τ_3, with x = [T_e, k_1(T_e − σT_s), ω_m − ω_l, T_s].

    The state obeys the invariant x_1 = k_1 (x_0 − σ x_3) (k_1 = k_u τ_0, σ k_1 = τ_3 ω_c).
    Preset: :func:`abstract_preset` (Table 10.1 with Table 2.1 electrics).
    """

    tau0: float
    omega_c: float
    k_u: float
    k_d: float
    tau3: float
    u_max: float
    x0_max: float

    def __post_init__(self) -> None:
        _check_positive(self, ("tau0", "omega_c", "k_u", "k_d", "tau3", "u_max", "x0_max"))

    @property
    def fastest_time_constant(self) -> float:
        """The shaft oscillation's 1/ω_c [s]."""
        return 1.0 / self.omega_c

    def kernel(self) -> AbstractTwoMassKernel:
        return AbstractTwoMassKernel(self.tau0, self.omega_c, self.k_u, self.k_d, self.tau3)

    @property
    def k1(self) -> float:
        return self.k_u * self.tau0

    @property
    def sigma(self) -> float:
        return self.tau3 * self.omega_c / self.k1

    @classmethod
    def from_two_mass(cls, t: TwoMassParams, T_max: float, actuation: str) -> "AbstractTwoMassParams":
        """(10.12)–(10.13): τ_0 = 2L_q/(3pψ_m), k_u = 3p²ψ_m/(2L_qJ_mω_c), k_d = p/J_l, τ_3 = p/c."""
        m = t.motor
        w = t.omega_c
        return cls(2 * m.L_q / (3 * m.p * m.psi_m), w, 3 * m.p**2 * m.psi_m / (2 * m.L_q * t.J_m * w),
                   m.p / t.J_l, m.p / t.c, u_max(m.v_dc, actuation), T_max)


#: Torque limits of the thesis experiments [N m] (thesis-notes §1.6).
T_MAX_PMSM_TORQUE = 10.24
T_MAX_PMSM_SPEED = 9.58
T_MAX_TWO_MASS = 10.24
T_MAX_IM = 6.0
#: Speed bound of the position experiments [rad/s el.] (thesis-notes §1.6).
OMEGA_MAX_POSITION = 2 * math.pi * 120


def abstract_preset(system: str, actuation: str, v_dc: float = V_DC_DEFAULT):
    """The abstract systems' default parameters, derived from the thesis drives.

    ``"di"``: PMSM speed (7.13), T̂_e = 9.58 N m; ``"ti"``: PMSM position (9.5),
    T̂_e = 9.58 N m, ω̂ = 2π·120 rad/s; ``"two_mass"``: (10.12)–(10.13), T̂_e = 10.24 N m.
    û follows the actuation ((6.4) finite, (6.5) continuous).
    """
    motor = PMSMParams(v_dc=v_dc)
    if system == "di":
        return DIParams.from_pmsm_speed(motor, T_MAX_PMSM_SPEED, actuation)
    if system == "ti":
        return TIParams.from_pmsm_position(motor, T_MAX_PMSM_SPEED, OMEGA_MAX_POSITION, actuation)
    if system == "two_mass":
        return AbstractTwoMassParams.from_two_mass(TwoMassParams(motor=motor), T_MAX_TWO_MASS, actuation)
    raise ValueError(f"system: expected 'di', 'ti' or 'two_mass', got {system!r}")


# ----------------------------------------------------------------------------- overrides
#: Fields that belong to the env's settings and its task, not to the plant: ``v_dc`` is the
#: env's ``v_dc`` argument, and ``i_max``, ``u_max``, ``x0_max``, ``x1_max`` are the task's
#: limits and reference range (its trip and soft limits, the observation bounds). They cannot
#: be overridden through ``params`` or a controller's ``model``.
ENV_SETTINGS = ("v_dc", "i_max", "u_max", "x0_max", "x1_max")
#: Integer fields (pole pairs).
_INTEGER_FIELDS = ("p",)


def with_overrides(base: Any, overrides: Any, name: str = "params") -> Any:
    """``base`` (a parameter dataclass of this module) with ``overrides`` applied.

    ``overrides``: None (``base`` itself), a dataclass of ``base``'s type (its
    :data:`ENV_SETTINGS` fields must equal ``base``'s), or a mapping of field names to values
    in SI units (a nested dataclass field, e.g. the two-mass ``motor``, takes a mapping or a
    dataclass of its own). Every value is checked: a wrong type is a TypeError, an unknown
    name, an env setting or a non-physical value (the dataclass's own validation) a ValueError,
    each naming ``name[field]``.
    """
    if overrides is None:
        return base
    if isinstance(overrides, type(base)):
        for f in fields(base):
            if f.name in ENV_SETTINGS and getattr(overrides, f.name) != getattr(base, f.name):
                raise ValueError(_setting_message(name, f.name, getattr(overrides, f.name), getattr(base, f.name)))
            if dataclasses.is_dataclass(getattr(base, f.name)):
                with_overrides(getattr(base, f.name), getattr(overrides, f.name), f"{name}[{f.name!r}]")
        return overrides
    if dataclasses.is_dataclass(overrides) and not isinstance(overrides, type):
        raise TypeError(f"{name}: expected {type(base).__name__} (or a dict of its fields), "
                        f"got {type(overrides).__name__}")
    if not isinstance(overrides, Mapping):
        raise TypeError(f"{name}: expected {type(base).__name__} or a dict of its fields "
                        f"{tuple(f.name for f in fields(base))}, got {type(overrides).__name__} {checks.show(overrides)}")
    known = {f.name: f for f in fields(base)}
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        where = f"{name}[{key!r}]"
        if not isinstance(key, str) or key not in known:
            raise ValueError(f"{where}: unknown parameter of {type(base).__name__}; expected one of "
                             f"{tuple(n for n in known if n not in ENV_SETTINGS)}")
        if key in ENV_SETTINGS:
            raise ValueError(_setting_message(name, key, value, getattr(base, key)))
        current = getattr(base, key)
        if dataclasses.is_dataclass(current):
            if isinstance(base, TwoMassParams) and key == "motor" and isinstance(value, Mapping) and "J_m" in value:
                raise ValueError(f"{where}['J_m']: the two-mass motor's inertia is {name}['J_m'] "
                                 f"(the motor's own J_m is not used)")
            changes[key] = with_overrides(current, value, where)
        elif key in _INTEGER_FIELDS:
            changes[key] = checks.integer(where, value, 1, 1000)
        else:
            changes[key] = checks.real(where, value)
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as exc:
        field, sep, rest = str(exc).partition(": ")
        raise ValueError(f"{name}[{field!r}]: {rest}" if sep and field in known else f"{name}: {exc}") from None


def _setting_message(name: str, key: str, value: Any, base: Any) -> str:
    how = "the env's v_dc argument" if key == "v_dc" else "the task (its limits and reference range)"
    return (f"{name}[{key!r}]: {key} = {checks.show(value)} is set by {how}, not by {name} "
            f"(the env has {key} = {base!r})")


# ----------------------------------------------------------------------------- randomisation
#: The separator of a nested field in a ``params_range`` name: ``"motor.L_q"`` is the two-mass
#: motor's q inductance.
NESTED = "."


def range_names(base: Any) -> tuple[str, ...]:
    """The names ``params_range`` takes for the parameter dataclass ``base``, in the order they
    are drawn: its real-valued plant fields (not :data:`ENV_SETTINGS`, not the integer pole
    pairs), a nested dataclass field's own as ``"motor.NAME"`` (not the two-mass motor's unused
    ``J_m``)."""
    out: list[str] = []
    for f in fields(base):
        value = getattr(base, f.name)
        if f.name in ENV_SETTINGS or f.name in _INTEGER_FIELDS:
            continue
        if dataclasses.is_dataclass(value):
            unused = ("J_m",) if isinstance(base, TwoMassParams) else ()
            out += [f"{f.name}{NESTED}{n}" for n in range_names(value) if n not in unused]
        else:
            out.append(f.name)
    return tuple(out)


def _nominal(base: Any, name: str) -> float:
    head, _, tail = name.partition(NESTED)
    return float(getattr(getattr(base, head), tail) if tail else getattr(base, head))


def _nested(values: Mapping[str, float]) -> dict[str, Any]:
    """``{"motor.L_q": v, "J_l": w}`` → ``{"motor": {"L_q": v}, "J_l": w}`` (``with_overrides``' form)."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        head, _, tail = name.partition(NESTED)
        if tail:
            out.setdefault(head, {})[tail] = value
        else:
            out[head] = value
    return out


@dataclass(frozen=True)
class ParamsRange:
    """Relative ranges of plant parameters, drawn per episode (``params_range=`` of the envs).

    Attributes:
        base: the nominal parameters (the env's ``params``). names: the drawn names
            (:func:`range_names` order). low, high: the relative factors per name.
    """

    base: Any
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def apply(self, factors: Any) -> tuple[Any, dict[str, float]]:
        """(the parameter dataclass, ``{name: value}``) with each name's value its nominal value
        × its factor; the dataclass is :func:`with_overrides` of ``base`` with those values, so
        ``params=`` that dict gives the same dataclass. A non-physical result is a ValueError
        naming ``params_range[...]``."""
        values = {n: _nominal(self.base, n) * float(f) for n, f in zip(self.names, factors)}
        return with_overrides(self.base, _nested(values), "params_range"), values

    def draw(self, rng: Any) -> tuple[Any, dict[str, float]]:
        """:meth:`apply` of factors drawn from ``rng`` (a ``numpy.random.Generator``): one
        ``rng.random(len(names))`` call, factor = low + (high − low)·u per name."""
        u = rng.random(len(self.names))
        return self.apply(lo + (hi - lo) * float(v) for lo, hi, v in zip(self.low, self.high, u))

    def corners(self):
        """Every corner of the box of factors (2^k of them), as :meth:`apply` results."""
        for corner in itertools.product(*zip(self.low, self.high)):
            yield corner, self.apply(corner)[0]


def params_range(base: Any, spec: Any, name: str = "params_range") -> ParamsRange | None:
    """The validated :class:`ParamsRange` of ``spec`` (None or ``{}``: no randomisation) around
    ``base``: a mapping of :func:`range_names` names to ``(low, high)`` relative factors (a tuple,
    or a list of two as YAML/JSON configurations give), finite, 0 < low ≤ high. Every corner
    of the box must be a valid plant (the dataclass's own checks, e.g. ``L_m < L_s``), so every
    draw is. Wrong types are a TypeError, the rest a ValueError, each naming ``name[key]``."""
    if spec is None:
        return None
    if not isinstance(spec, Mapping):
        raise TypeError(f"{name}: expected a dict of parameter name: (low, high) relative factors, got "
                        f"{type(spec).__name__} {checks.show(spec)}")
    choices = range_names(base)
    ranges: dict[str, tuple[float, float]] = {}
    for key, value in spec.items():
        where = f"{name}[{key!r}]"
        if not isinstance(key, str):
            raise TypeError(f"{name}: expected parameter names (str) as keys, got {type(key).__name__} "
                            f"{checks.show(key)}; the names are {choices}")
        field_name = key.rpartition(NESTED)[2]
        if key not in choices:
            if field_name in ENV_SETTINGS:
                why = "an env setting (the env's v_dc argument, the task's limits), not a plant parameter"
            elif field_name in _INTEGER_FIELDS:
                why = "the integer pole-pair number, not drawn from a relative range"
            elif isinstance(base, TwoMassParams) and key == f"motor{NESTED}J_m":
                why = f"the two-mass motor's inertia is {name}['J_m'] (the motor's own J_m is not used)"
            else:
                why = f"unknown parameter of {type(base).__name__}"
            raise ValueError(f"{where}: {why}; expected one of {choices}")
        if not isinstance(value, (tuple, list)) or len(value) != 2:
            raise TypeError(f"{where}: expected (low, high) relative factors, got {checks.show(value)}")
        lo = checks.real(f"{where}[0]", value[0], positive=True)
        hi = checks.real(f"{where}[1]", value[1], positive=True)
        if lo > hi:
            raise ValueError(f"{where}: expected low ≤ high, got ({lo!r}, {hi!r})")
        ranges[key] = (lo, hi)
    if not ranges:
        return None
    names = tuple(n for n in choices if n in ranges)
    result = ParamsRange(base, names, tuple(ranges[n][0] for n in names), tuple(ranges[n][1] for n in names))
    for corner in itertools.product(*zip(result.low, result.high)):
        try:
            result.apply(corner)
        except ValueError as exc:
            factors = ", ".join(f"{n} × {f:g}" for n, f in zip(names, corner))
            raise ValueError(f"{exc} (at the corner {factors} of {name}: every draw must be a valid "
                             f"plant)") from None
    return result


def stack(sets: Any) -> SimpleNamespace:
    """Parameter dataclasses of one type (a sequence or (N,) object array) as one object whose
    fields are (N,) float arrays (a nested dataclass field likewise), so the NumPy signals of N
    rows run each row on its own set (fields only, not the derived properties)."""
    sets = list(sets)
    out = {}
    for f in fields(sets[0]):
        values = [getattr(s, f.name) for s in sets]
        out[f.name] = stack(values) if dataclasses.is_dataclass(values[0]) else np.array(values, dtype=np.float64)
    return SimpleNamespace(**out)
