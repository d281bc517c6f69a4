"""Measured-mode policies: the reduced-order EKF (App. A) in front of a full-state policy.

With ``observation="measured"`` a drive env shows only the stator currents, the
quantised encoder angle (cos/sin θ_enc, and θ_enc itself on PMSMPosition) and the
references. :class:`MeasuredAdapter` turns that stream back into the observation the
same env gives with ``observation="full"``, by running :class:`baselines.ekf.ReducedOrderEKF`
— as the thesis does, where every controller acts on x̂ of (A.22) — and hands it to the
full-state policy:

    >>> env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured",
    ...                current_noise=0.05)
    >>> policy = baselines.make("sqtoc", env)        # SQTOC + CS-MPC on the EKF estimate

Per sample n: decode the measurement; unwrap the angle; correction (A.14) → p̂[n|n];
assemble x̂[n] = [i⃗[n], p̂[n|n]] (A.22) and T̂_l as the full observation; the inner
policy decides; the EKF prediction (A.15)–(A.21) runs with the voltage applied over
[n, n+1] — the action just chosen, or with ``delay=1`` the one chosen at n−1 (the
inner policy does its own delay compensation from x̂[n], as in full mode).

Registered measured-mode variants (each tested in tests/test_ekf.py against its full-state
run): PMSMTorque ``fs_mpc_current``, ``fs_mpc`` (finite), ``cs_mpc``, ``foc`` (continuous);
PMSMSpeed ``fs_mpc`` (finite), ``sqtoc``, ``pi_cs_mpc`` (continuous); PMSMPosition
``sqtoc`` (both actuations, with the absolute encoder angle θ_enc); IMSpeed
``fs_mpc_ekf``, ``sqtoc_ekf`` (the IM controllers' own measured mode, App. B flux observer,
keeps their names); TwoMassTorsion ``sqtoc`` and ``pi_sqtoc`` (both actuations).

TwoMassTorsion: T_s, ω_l and T_l are four integrators from the motor's encoder. Three choices
make its controllers settle on the estimate (tests/test_ekf.py, σ_i = 0.05 A):

* the EKF's T_s random walk is 0.005 N m per sample (``baselines.ekf.OBSERVER_MODELS``' tuning; with
  0.05, T̂_s followed the encoder's quantisation);
* the SQTOC's LQR region is large and saturating (:data:`baselines.torsion.MEASURED_TUNING`:
  scale 64, cap 16 instead of 8 and 0.81). With the full-state region the estimate rarely
  entered it: the region is capped by the x_0 margin, and at T_s* = 7 N m x_0^ss = σT_s* =
  9.6 N m lies 0.64 N m from T̂_e, while T̂_l errs during the transient (moving x_0^ss by
  (σ−1)T̂_l); the bang-bang stages then kept correcting estimate noise;
* the closed loops' filter takes the encoder angle's error at 15 × the quantisation's step/√12
  (:data:`TWO_MASS_CLOSED_LOOP_TUNING`). With the plain quantisation noise the filter resolves
  the encoder's staircase at the transient's low speeds (ω_m ≤ 40 rad/s el., about one step
  per sample), and the chain θ_m → ω_m → T_s → ω_l → T_l reads its steps as torques: on the
  env's step (no current noise) |T̂_l − T_l| reached 1.56 N m (continuous) and 4.86 N m
  (finite), pulling T_s down to 6.1 N m and costing a shaft half-period (≈ 9.5 ms) to recover;
  at 15 × it is 0.26 and 0.25 N m, as the filter leans on the current model (T_e from the
  measured currents). The step then enters its band in 13.2 / 13.0 ms (continuous / finite;
  18.2 / 14.4 ms with the quantisation noise), and at h/2, 2h and with ``delay=1`` in
  12.4–16.7 ms (tests/test_delay_sampling.py). Factors 10–35 give the same (all eight
  settings settle); 5 and 7 miss the finite ``delay=1`` criterion by 0.2–0.3 ms. The
  filter's own default keeps the quantisation noise: from a wrong prior at speed (the
  open-loop test of tests/test_ekf.py) the 15 × angle error leaves |ω̂_m − ω_m| at 4.0 rad/s
  after 15 ms instead of 0.85.

Each is needed: over the nine cases below (40 ms runs), with neither of the first two
|T_s − T_s*| peaked at 0.4–1.0 N m over the last 10 ms in 8 of 9 cases (the slower walk alone
settled 6 of 9, the region alone 3 of 9; without the angle noise); with the walk and the angle
noise but the full-state region, one finite case settles only at 34 ms.

With all three, over the env's step under three noise seeds and six random resets, the T_s step
enters its band in 7.7–17.7 ms (continuous) / 4.9–15.6 ms (finite) — 5.2 ms with the full
state (11.4–19.0 / 14.6–26.8 ms before the angle noise); the thesis's experiment, Fig 10.5,
hands over to its LQR ≈ 16 ms after the step — and stays within 0.014 / 0.017 N m; the
load-speed PI (Fig 10.8) shows no sustained f_c oscillation (0.007 / 0.001 N m against
0.21 / 0.16 N m during the start-up).

The adapter knows what a drive engineer knows: the model parameters, the inverter
(:func:`baselines.predict.committed_voltage`), the encoder's line count
(``qtoc_envs.families.FAMILIES``) and an assumed current-sensor noise level. It never
reads the simulator's state.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np
from numba import njit

from qtoc_envs.families import FAMILIES

from .ekf import OBSERVER_MODELS, EncoderAngle, ReducedOrderEKF, Tuning
from .predict import committed_voltage
from .registry import EnvModel, Policy, check_observation, make, register
from .torsion import MEASURED_TUNING, TWO_MASS_TORSION

def encoder_step(model: EnvModel) -> float:
    """Encoder resolution [electrical rad] of the env's drive family on the model's parameters
    (``qtoc_envs.families.Family.encoder_step``)."""
    return FAMILIES[model.family].encoder_step(model.params)


def _full_twin(env):
    """The same env configuration with ``observation="full"``: what the inner policy is built for."""
    base = env.unwrapped
    core = base.core
    return type(base)(actuation=core.actuation, observation="full", reward=core.reward_kind,
                      sampling_time=core.h, v_dc=core.v_dc, pwm=core.pwm, delay=core.delay,
                      params=core.params, substeps=core.substeps)


class MeasuredAdapter(Policy):
    """A full-state policy run on the EKF estimate of a measured-mode env.

    Args:
        env: a drive env made with ``observation="measured"``.
        inner: the full-mode policy: a registered name or a factory ``f(env, **kwargs)``.
        current_noise: current-sensor noise std [A] the EKF's R assumes (default 0.05 A).
        tuning: EKF Q/R/P_0 (default the family's ``baselines.ekf.OBSERVER_MODELS`` tuning).
        inner_tuning: the inner policy's own ``tuning=`` (default: its defaults).
        **inner_kwargs: passed to the inner policy.
    """

    name = "measured"

    def __init__(self, env, inner: str | Callable[..., Policy], *, current_noise: float = 0.05,
                 tuning: Tuning | None = None, inner_tuning: Any = None, **inner_kwargs: Any) -> None:
        super().__init__(env)
        if inner_tuning is not None:
            inner_kwargs = {**inner_kwargs, "tuning": inner_tuning}
        md = self.model
        if md.observation != "measured":
            raise ValueError(f"env: MeasuredAdapter needs observation='measured', got {md.observation!r}")
        if md.family not in OBSERVER_MODELS:
            raise ValueError(f"env: no EKF model for the {md.family!r} family; expected one of {tuple(OBSERVER_MODELS)}")
        self.drive = md.family
        self.twin = _full_twin(env)
        self.inner = make(inner, self.twin, **inner_kwargs) if isinstance(inner, str) \
            else inner(self.twin, **inner_kwargs)
        step = encoder_step(md)
        self.ekf = ReducedOrderEKF(self.drive, md.params.kernel(), md.h, encoder_step=step,
                                   current_noise=current_noise, tuning=tuning)
        self.angle = EncoderAngle(step)
        self._ix = {n: j for j, n in enumerate(md.observation_names)}
        self._absolute = "theta" in self._ix          # PMSMPosition shows θ_enc itself
        tcore = self.twin.unwrapped.core
        self._tcore = tcore
        # Each element of the full observation is taken from the pool
        # [x̂ (the plant layout [i⃗, p without T_l]), cos θ̂, sin θ̂, T̂_l, the measured obs (refs)].
        states = tcore.state_names
        n = len(states)
        meas = {o.source: j for j, o in enumerate(env.unwrapped.core.obs_spec)}
        self._theta_x = states.index("theta_m" if "theta_m" in states else "theta")
        take = []
        for o in tcore.obs_spec:
            if o.source.startswith("ref:"):
                take.append(n + 3 + meas[o.source])
            elif o.source in ("cos_theta", "sin_theta", "load"):
                take.append(n + ("cos_theta", "sin_theta", "load").index(o.source))
            elif o.source in states:
                take.append(states.index(o.source))
            else:
                raise ValueError(f"env: the full observation's {o.source!r} is not an EKF state")
        self._take = np.array(take)
        self._pool = np.zeros(n + 3 + len(meas))
        self._scale = tcore.obs_scale
        self._bound = tcore.obs_bound.astype(np.float64)
        self._L_m = getattr(md.params, "L_m", None)
        # the hot path's look-ups, resolved once: measured scales, element indices, env settings
        self._meas_scale = np.asarray(md.obs_scale, dtype=np.float64)
        ix = self._ix
        self._meas_ix = (ix["i_alpha"], ix["i_beta"], ix["cos_theta"], ix["sin_theta"], ix.get("theta", 0))
        self._delay, self._actuation, self._v_dc = md.delay, md.actuation, md.v_dc
        self._vectors = np.array([committed_voltage(k, "finite", md.v_dc) for k in range(8)])
        self.reset()

    def reset(self) -> None:
        self.angle.reset()
        self._started = False
        # the action the env holds before the first decision (delay = 1): v_0, or a zero reference
        self._pending = 0 if self.model.actuation == "finite" else np.zeros(2, dtype=np.float32)
        if hasattr(self, "inner"):
            self.inner.reset()

    def _prior(self, theta: float, i_a: float, i_b: float) -> np.ndarray:
        """p̂[0|0]: at rest, no load, θ from the encoder; IM flux ψ⃗ = L_m i⃗ (standstill steady state)."""
        if self.drive == "im":
            return np.array([self._L_m * i_a, self._L_m * i_b, 0.0, theta, 0.0])
        if self.drive == "pmsm":
            return np.array([0.0, theta, 0.0])
        return np.array([0.0, theta, 0.0, 0.0, 0.0])

    def full_observation(self, obs) -> np.ndarray:
        """Correction step (A.14) on a measured observation → the full observation of x̂ (A.22).

        Raises:
            ValueError, TypeError: a bad observation (:func:`baselines.registry.check_observation`),
                before the filter changes.
        """
        return self._full_observation(check_observation(obs, self.model))

    def _full_observation(self, o: np.ndarray) -> np.ndarray:
        """:meth:`full_observation` of a checked observation (shape and values)."""
        sc, (j_a, j_b, j_c, j_s, j_t) = self._meas_scale, self._meas_ix
        i_a, i_b = float(o[j_a]) * sc[j_a], float(o[j_b]) * sc[j_b]
        theta = self.angle(float(o[j_c]) * sc[j_c], float(o[j_s]) * sc[j_s],
                           float(o[j_t]) * sc[j_t] if self._absolute else None)
        p = self.ekf.correct(theta, (i_a, i_b)) if self._started else None
        if p is None or not self.ekf.finite:
            # first sample, or a diverged filter (a NaN in P reaches p̂ through H one sample
            # later): restart from the prior, never hand on a NaN
            self.ekf.reset(self._prior(theta, i_a, i_b))
            self._started = True
            p = self.ekf.correct(theta, (i_a, i_b))
        full = np.empty(self._take.shape[0], dtype=np.float32)
        _assemble(o, sc, i_a, i_b, p, self._theta_x, self._pool, self._take, self._scale, self._bound, full)
        return full

    @property
    def estimate(self) -> dict[str, float]:
        """x̂[n] (A.22) of the last observation: currents and the reduced state, SI units."""
        return self.ekf.estimate()

    def act(self, obs):
        a = self.inner.act(self._full_observation(obs))
        applied = a if self._delay == 0 else self._pending
        if self._actuation == "finite":          # the eight v⃗_k [V] of committed_voltage, tabulated
            self.ekf.predict(self._vectors[int(applied)])
        else:
            self.ekf.predict(committed_voltage(applied, self._actuation, self._v_dc))
        self._pending = a
        return a


@njit(cache=True)
def _assemble(o, meas_scale, i_a, i_b, p, theta_x, pool, take, scale, bound, out) -> None:
    """The full observation into ``out`` (float32) from x̂[n] (A.22) and the measured refs.

    ``pool`` = [i⃗, p̂ without T_l (the plant layout), cos θ̂, sin θ̂, T̂_l, the measured
    observation in SI]; element j of the full observation is pool[take[j]] / scale[j],
    clipped to ±bound[j]. Raises ValueError, writing nothing, when the lengths disagree
    (the caller checks the observation first; this guards the buffers).
    """
    n = p.shape[0] + 1                            # plant states: i⃗ and p without T_l
    if (o.shape[0] != meas_scale.shape[0] or pool.shape[0] != n + 3 + o.shape[0] or not 2 <= theta_x < n
            or take.shape[0] != out.shape[0] or scale.shape[0] != out.shape[0] or bound.shape[0] != out.shape[0]):
        raise ValueError("_assemble: buffer lengths disagree with the observation")
    for j in range(take.shape[0]):
        if not 0 <= take[j] < pool.shape[0]:
            raise ValueError("_assemble: take indexes outside the pool")
    pool[0] = i_a
    pool[1] = i_b
    for j in range(n - 2):
        pool[2 + j] = p[j]
    th = pool[theta_x]
    pool[n] = math.cos(th)
    pool[n + 1] = math.sin(th)
    pool[n + 2] = p[n - 2]                         # T̂_l, the last element of p
    for j in range(o.shape[0]):
        pool[n + 3 + j] = np.float64(o[j]) * meas_scale[j]
    for j in range(take.shape[0]):
        out[j] = min(max(pool[take[j]] / scale[j], -bound[j]), bound[j])


def with_ekf(name: str, *, envs: tuple[str, ...], actuations: tuple[str, ...] = ("finite", "continuous"),
             as_name: str | None = None, description: str = "", defaults: dict | None = None,
             benchmark: bool = True) -> None:
    """Register ``as_name`` (default ``name``) for ``observation="measured"`` on ``envs``:
    the full-mode policy ``name`` run on the EKF estimate, built with ``defaults`` (keyword
    arguments of :class:`MeasuredAdapter` or of the inner policy, overridable by the caller's)."""
    defaults = dict(defaults or {})

    def factory(env, **kwargs):
        return MeasuredAdapter(env, name, **{**defaults, **kwargs})

    register(as_name or name, factory, envs=envs, actuations=actuations, observations=("measured",),
             description=description or f"{name} on the reduced-order EKF (App. A)", benchmark=benchmark)


# The PMSM controllers (baselines/pmsm.py) in measured mode, each tested in tests/test_ekf.py.
_PMSM_TORQUE = ("qtoc/PMSMTorque-v0",)
_PMSM_SPEED = ("qtoc/PMSMSpeed-v0",)
for _name, _envs, _act in (("fs_mpc_current", _PMSM_TORQUE, "finite"), ("fs_mpc", _PMSM_TORQUE, "finite"),
                           ("cs_mpc", _PMSM_TORQUE, "continuous"), ("foc", _PMSM_TORQUE, "continuous"),
                           ("fs_mpc", _PMSM_SPEED, "finite"), ("sqtoc", _PMSM_SPEED, "continuous"),
                           ("pi_cs_mpc", _PMSM_SPEED, "continuous")):
    with_ekf(_name, envs=_envs, actuations=(_act,))
with_ekf("sqtoc", envs=("qtoc/PMSMPosition-v0",), actuations=("finite", "continuous"))
#: The TwoMassTorsion closed loops' EKF tuning: the two-mass ``baselines.ekf.OBSERVER_MODELS`` tuning with the encoder
#: angle's error in R at 15 × the quantisation's step/√12 (this module's docstring).
TWO_MASS_CLOSED_LOOP_TUNING = dataclasses.replace(OBSERVER_MODELS["two_mass"].tuning, angle_noise=15.0)
# The TwoMassTorsion controllers (baselines/torsion.py) on the EKF, with the large saturating
# LQR region of torsion.MEASURED_TUNING and TWO_MASS_CLOSED_LOOP_TUNING (this module's docstring).
for _name in ("sqtoc", "pi_sqtoc"):
    _lqr = MEASURED_TUNING[_name]
    with_ekf(_name, envs=TWO_MASS_TORSION, defaults={"inner_tuning": _lqr, "tuning": TWO_MASS_CLOSED_LOOP_TUNING},
             benchmark=_name == "sqtoc",
             description=f"{_name} (TwoMassTorsion) on the reduced-order EKF (App. A), LQR region scale "
                         f"{_lqr.lqr_scale:g}, cap {_lqr.lqr_cap:g}, angle noise "
                         f"{TWO_MASS_CLOSED_LOOP_TUNING.angle_noise:g} steps/√12")

# The induction-motor controllers (baselines/im.py) run their own App. B flux observer and
# encoder speed in measured mode; these "_ekf" variants run them on the EKF's ψ̂, ω̂, T̂_l.
_IM_SPEED = ("qtoc/IMSpeed-v0",)
for _name, _act in (("fs_mpc", "finite"), ("sqtoc", "continuous")):
    with_ekf(_name, envs=_IM_SPEED, actuations=(_act,), as_name=f"{_name}_ekf")
