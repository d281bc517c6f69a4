"""Every benchmark metric, from one recorded trajectory, by one function: :func:`compute`.

The same definitions serve every policy (reference controllers, learned agents, any
object with ``predict``). Samples are the sampling instants ``t_k = k h`` (k = 0 … N);
the state at t_0 is the episode's start.

Definitions
-----------
* **Band** of a controlled quantity: ``max(2 % of the step |ref − y(0)|, band_floor)``,
  the task's ``Controlled.band_floor`` (``qtoc_envs.tasks``). The env computes it at reset
  (``DriveCore.reset_rows``) and reports it as ``info["band"]``; the runner passes that value in, so there is
  one definition.
* **Time-to-target** ``t_target`` [s]: the first sample time after which *every*
  controlled error |y − ref| stays inside its band until the end of the episode. NaN
  ("never") when the last sample is outside or the episode was terminated by a trip.
* **Rise time** ``t_rise`` [s]: the first sample time at which every error is inside its
  band (first entry; it may leave again). NaN if it never enters.
* **Overshoot** [%] per channel: ``100 · max(0, max_k s (y_k − ref)) / |step|`` with
  ``s = sign(step)``; NaN when the step is not larger than the band (nothing to overshoot).
* **Steady-state RMS error** and **peak-to-peak ripple** per channel, over the samples
  from ``t_target`` to the end (NaN if it never settles). Units of the signal.
* **Load dip** per channel: max |error| after the load step (NaN without one).
* **Switching frequency** ``f_sw`` [Hz]: commutations per inverter leg per second over the
  whole episode. From switching states k (bits s_a, s_b, s_c): bit changes between
  consecutive periods. From duty cycles (centre-aligned PWM, each period starts and ends
  with the leg low, ``qtoc_envs.physics.inverter.pwm_segments``): 2 per period when
  0 < d < 1, plus one at a period boundary where the leg is high on one side only
  (d = 1 on one side). Abstract finite actuation: changes of the input level per second.
  NaN for continuous abstract input (no switches).
* **Limit violations**: per soft limit |s| ≤ limit of the task, the number of samples
  beyond it by more than ``LIMIT_TOLERANCE`` (1e-6) of the limit (a controller that rides
  its limit is not flagged for rounding) and the worst excess (SI units, % of the limit).
* **MTPA residual** (PMSM drives) [A]: RMS over the episode of
  ``i_d + ((L_d − L_q)/ψ_m)(i_d² − i_q²)`` (2.35).
* **Copper losses** [W]: mean over the episode of ``(3/2) Σ r |i|²`` (amplitude-invariant
  Clarke; stator, and rotor for the IM), and the energy [J].
* **Decision time** [µs]: median and 99th percentile of the time spent in one
  ``predict`` call that decides; **real-time factor** ``rtf = decision period / median
  decision time`` (> 1: the policy decides faster than its period on this machine). A policy
  with a ``decision_interval`` K > 1 (a learned agent that holds each action for K samples)
  decides on samples 0, K, 2K, …: only those calls are timed (the holding calls return the
  held action) and its decision period is K·h; every other policy decides on every sample, h.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from qtoc_envs import checks

_DUTY_EPS = 1e-9
#: A sample counts as a violation when it exceeds its limit by more than this share (rounding).
LIMIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Channel:
    """One controlled quantity: samples ``y`` (N+1,) [SI], reference, band half-width."""

    name: str
    y: np.ndarray
    ref: float
    band: float

    @property
    def step(self) -> float:
        return self.ref - float(self.y[0])


@dataclass(frozen=True)
class LimitTrace:
    """An operating limit |values| ≤ soft over the samples (N+1,)."""

    name: str
    values: np.ndarray
    soft: float


@dataclass
class Trajectory:
    """A recorded episode.

    Attributes:
        t: sample times (N+1,) [s], t[0] = 0.
        h: sampling period [s].
        channels: the controlled quantities.
        limits: the soft operating limits to check.
        switching: applied switching states k = s_c s_b s_a (N,) ints (finite drives).
        duty: applied per-phase duty cycles (N, 3) (continuous drives).
        levels: applied input levels (N,) (finite abstract systems: −û, 0, +û).
        mtpa: (i_d (N+1,), i_q (N+1,), (L_d − L_q)/ψ_m) for PMSM drives.
        copper: ((r [Ω], |i|² (N+1,) [A²]), …) per winding.
        decision_s: wall time of each policy decision [s] (one per sample, or one per K samples
            for a policy that decides every K samples).
        decision_period: the time between decisions [s] (None: h).
        load_step_time: time of the load step [s], or None.
        terminated: the episode ended on a trip or a numerical blow-up.
    """

    t: np.ndarray
    h: float
    channels: tuple[Channel, ...]
    limits: tuple[LimitTrace, ...] = ()
    switching: np.ndarray | None = None
    duty: np.ndarray | None = None
    levels: np.ndarray | None = None
    mtpa: tuple[np.ndarray, np.ndarray, float] | None = None
    copper: tuple[tuple[float, np.ndarray], ...] = ()
    decision_s: np.ndarray | None = None
    decision_period: float | None = None
    load_step_time: float | None = None
    terminated: bool = False
    extra: dict = field(default_factory=dict)


def settling_index(inside: np.ndarray) -> int | None:
    """Index of the first sample after which ``inside`` (bool (N+1,)) holds to the end, or None."""
    inside = np.asarray(inside, dtype=bool)
    if inside.ndim != 1:
        raise ValueError(f"inside: expected a 1-D array of booleans, got shape {inside.shape}")
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return 0 if outside.size == 0 else int(outside[-1]) + 1


def _first(inside: np.ndarray) -> int | None:
    idx = np.flatnonzero(inside)
    return int(idx[0]) if idx.size else None


def leg_commutations_from_states(k: np.ndarray) -> int:
    """Total leg commutations (bit changes of s_a, s_b, s_c) between consecutive states."""
    k = np.asarray(k, dtype=np.int64)
    if k.size < 2:
        return 0
    flips = np.bitwise_xor(k[1:], k[:-1])
    return int(sum(int(np.count_nonzero((flips >> j) & 1)) for j in range(3)))


def leg_commutations_from_duty(duty: np.ndarray) -> int:
    """Total leg commutations of centre-aligned PWM with per-period duty cycles (N, 3)."""
    d = np.asarray(duty, dtype=float)
    if d.size == 0:
        return 0
    partial = (d > _DUTY_EPS) & (d < 1.0 - _DUTY_EPS)
    high = d >= 1.0 - _DUTY_EPS
    boundary = np.count_nonzero(high[1:] != high[:-1]) if d.shape[0] > 1 else 0
    return int(2 * np.count_nonzero(partial) + boundary)


def _nan_stat(fn, x: np.ndarray) -> float:
    return float(fn(x)) if x.size else math.nan


def compute(tr: Trajectory) -> dict:
    """All metrics of one trajectory, as a flat-ish dict (see the module docstring).

    Keys: ``t_target``, ``t_rise``, ``settled``, ``duration``, ``terminated``,
    ``overshoot_pct`` (max over channels), ``channels`` {name: {band, step, overshoot_pct,
    rms, ripple, load_dip}}, ``f_sw``, ``violations`` (samples), ``worst_excess_pct``,
    ``limits`` {name: {count, worst_excess, worst_excess_pct}}, ``mtpa_rms``,
    ``copper_w``, ``copper_j``, ``decision_us_median``, ``decision_us_p99``, ``rtf``.
    Times in seconds; NaN where a metric does not apply or never happens.

    Raises:
        ValueError / TypeError: no sample or channel, a NaN or inf in ``t``, ``h`` not a positive
            number [s], a channel, limit trace or copper term of another length than ``t``, a band
            or a soft limit that is not a positive number, a decision time not finite and >= 0.
    """
    t = np.asarray(tr.t, dtype=float)
    n = t.size
    if n < 1:
        raise ValueError("trajectory: expected at least one sample (t has size 0)")
    if not np.all(np.isfinite(t)):
        raise ValueError("t: expected finite sample times [s], got a NaN or inf")
    checks.real("h", tr.h, positive=True)
    for ch in tr.channels:
        if np.shape(ch.y) != (n,):
            raise ValueError(f"channel {ch.name!r}: expected {n} samples like t, got shape {np.shape(ch.y)}")
        if not ch.band > 0:
            raise ValueError(f"channel {ch.name!r}: band must be positive, got {ch.band!r}")
    if not tr.channels:
        raise ValueError("trajectory: expected at least one controlled channel")
    for lim in tr.limits:
        checks.real(f"limit {lim.name!r}: soft", lim.soft, positive=True)
        if np.shape(lim.values) != (n,):
            raise ValueError(f"limit {lim.name!r}: expected {n} samples like t, got shape {np.shape(lim.values)}")
    for _, i2 in tr.copper:
        if np.shape(i2) != (n,):
            raise ValueError(f"copper: expected (r [Ω], |i|² of {n} samples like t) per winding, got shape "
                             f"{np.shape(i2)}")
    if tr.decision_s is not None:
        ds = np.asarray(tr.decision_s, dtype=float)
        if not (np.all(np.isfinite(ds)) and np.all(ds >= 0)):
            raise ValueError("decision_s: expected finite times >= 0 [s], got a NaN, inf or negative one")
    errors = [np.asarray(ch.y, dtype=float) - ch.ref for ch in tr.channels]
    inside = np.all([np.abs(e) <= ch.band for e, ch in zip(errors, tr.channels)], axis=0)
    k_settle = None if tr.terminated else settling_index(inside)
    k_rise = _first(inside)
    duration = float(t[-1] - t[0]) if n > 1 else 0.0
    out: dict = {
        "t_target": math.nan if k_settle is None else float(t[k_settle]),
        "t_rise": math.nan if k_rise is None else float(t[k_rise]),
        "settled": k_settle is not None,
        "duration": duration,
        "terminated": bool(tr.terminated),
    }
    if tr.load_step_time is not None:
        after_step = t >= tr.load_step_time - 1e-12
    else:
        after_step = None
    channels = {}
    for ch, e in zip(tr.channels, errors):
        step = ch.step
        c: dict = {"band": ch.band, "step": step}
        if abs(step) > ch.band:
            c["overshoot_pct"] = 100.0 * max(0.0, float(np.max(np.sign(step) * e))) / abs(step)
        else:
            c["overshoot_pct"] = math.nan
        tail = e[k_settle:] if k_settle is not None else np.empty(0)
        c["rms"] = _nan_stat(lambda x: np.sqrt(np.mean(x * x)), tail)
        c["ripple"] = _nan_stat(np.ptp, tail)
        c["load_dip"] = (_nan_stat(lambda x: np.max(np.abs(x)), e[after_step])
                         if after_step is not None else math.nan)
        channels[ch.name] = c
    out["channels"] = channels
    over = [c["overshoot_pct"] for c in channels.values() if not math.isnan(c["overshoot_pct"])]
    out["overshoot_pct"] = max(over) if over else math.nan

    periods = n - 1
    span = periods * tr.h
    if tr.switching is not None and span > 0:
        out["f_sw"] = leg_commutations_from_states(tr.switching) / 3.0 / span
    elif tr.duty is not None and span > 0:
        out["f_sw"] = leg_commutations_from_duty(tr.duty) / 3.0 / span
    elif tr.levels is not None and span > 0:
        lv = np.asarray(tr.levels, dtype=float)
        out["f_sw"] = float(np.count_nonzero(lv[1:] != lv[:-1])) / span if lv.size > 1 else 0.0
    else:
        out["f_sw"] = math.nan

    limits = {}
    total, worst_pct = 0, 0.0
    for lim in tr.limits:
        excess = np.abs(np.asarray(lim.values, dtype=float)) - lim.soft
        over_mask = excess > LIMIT_TOLERANCE * lim.soft
        count = int(np.count_nonzero(over_mask))
        worst = float(np.max(excess)) if count else 0.0
        limits[lim.name] = {"limit": lim.soft, "count": count, "worst_excess": worst,
                            "worst_excess_pct": 100.0 * worst / lim.soft}
        total += count
        worst_pct = max(worst_pct, 100.0 * worst / lim.soft)
    out["limits"] = limits
    out["violations"] = total
    out["worst_excess_pct"] = worst_pct

    if tr.mtpa is not None:
        i_d, i_q, k = tr.mtpa
        resid = np.asarray(i_d) + k * (np.asarray(i_d) ** 2 - np.asarray(i_q) ** 2)
        out["mtpa_rms"] = float(np.sqrt(np.mean(resid ** 2)))
    else:
        out["mtpa_rms"] = math.nan
    if tr.copper:
        power = sum(1.5 * r * np.asarray(i2, dtype=float) for r, i2 in tr.copper)
        out["copper_w"] = float(np.mean(power))
        out["copper_j"] = float(np.sum(power[1:]) * tr.h) if n > 1 else 0.0
    else:
        out["copper_w"] = out["copper_j"] = math.nan

    if tr.decision_s is not None and np.size(tr.decision_s):
        ds = np.asarray(tr.decision_s, dtype=float)
        med = float(np.median(ds))
        out["decision_us_median"] = 1e6 * med
        out["decision_us_p99"] = 1e6 * float(np.percentile(ds, 99))
        period = tr.h if tr.decision_period is None else tr.decision_period
        out["rtf"] = period / med if med > 0 else math.inf
    else:
        out["decision_us_median"] = out["decision_us_p99"] = out["rtf"] = math.nan
    return out
