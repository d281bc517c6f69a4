"""benchmarks.metrics on synthetic signals whose answers are known in closed form."""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.metrics import (Channel, LimitTrace, Trajectory, compute, leg_commutations_from_duty,
                                leg_commutations_from_states, settling_index)
from qtoc_envs.physics.params import PMSMParams

H = 1e-4


def _t(n: int) -> np.ndarray:
    return np.arange(n + 1) * H


def _first_sample_at_or_after(t_exact: float) -> float:
    return math.ceil(t_exact / H - 1e-9) * H


def test_first_order_step_settles_at_T_ln50():
    t = _t(2000)
    tau = 0.02
    y = 1.0 - np.exp(-t / tau)
    m = compute(Trajectory(t, H, (Channel("y", y, 1.0, 0.02),)))
    expected = _first_sample_at_or_after(tau * math.log(50.0))
    assert m["settled"]
    assert m["t_target"] == pytest.approx(expected, abs=1e-12)
    assert m["t_rise"] == pytest.approx(expected, abs=1e-12)      # monotone: first entry = settling
    assert m["overshoot_pct"] == 0.0
    tail = 1.0 - y[int(round(expected / H)):]
    assert m["channels"]["y"]["ripple"] == pytest.approx(tail.max() - tail.min())


def test_ramp_reaches_band_at_98_percent_of_ramp_time():
    t = _t(1000)
    y = np.minimum(t / 0.05, 1.0) * 10.0          # ramp 0 → 10 in 50 ms
    m = compute(Trajectory(t, H, (Channel("y", y, 10.0, 0.2),)))
    assert m["t_target"] == pytest.approx(_first_sample_at_or_after(0.049), abs=1e-12)
    assert m["channels"]["y"]["rms"] == pytest.approx(
        np.sqrt(np.mean((y[int(round(0.049 / H)):] - 10.0) ** 2)))


def test_sinusoid_inside_band_from_start_ripple_and_rms():
    n = 4000
    t = _t(n)
    amp, f = 0.3, 100.0                          # 100 samples per period: the peaks are sampled
    y = 5.0 + amp * np.sin(2 * math.pi * f * t)
    m = compute(Trajectory(t, H, (Channel("y", y, 5.0, 0.5),)))
    assert m["t_target"] == 0.0 and m["t_rise"] == 0.0
    assert m["channels"]["y"]["ripple"] == pytest.approx(2 * amp, rel=1e-9)
    assert m["channels"]["y"]["rms"] == pytest.approx(amp / math.sqrt(2), rel=1e-3)
    assert math.isnan(m["overshoot_pct"])        # no step larger than the band


def test_band_reentry_rise_is_first_entry_target_is_last():
    t = _t(100)
    y = np.zeros(101)
    y[20:40] = 1.0                               # in band
    y[40:60] = 0.5                               # leaves
    y[60:] = 1.0                                 # re-enters for good
    m = compute(Trajectory(t, H, (Channel("y", y, 1.0, 0.1),)))
    assert m["t_rise"] == pytest.approx(20 * H)
    assert m["t_target"] == pytest.approx(60 * H)


def test_never_settles_and_trip_are_nan():
    t = _t(100)
    y = np.linspace(0.0, 0.5, 101)
    m = compute(Trajectory(t, H, (Channel("y", y, 1.0, 0.1),)))
    assert not m["settled"] and math.isnan(m["t_target"]) and math.isnan(m["t_rise"])
    assert math.isnan(m["channels"]["y"]["rms"]) and math.isnan(m["channels"]["y"]["ripple"])
    y2 = np.ones(101)
    m2 = compute(Trajectory(t, H, (Channel("y", y2, 1.0, 0.1),), terminated=True))
    assert math.isnan(m2["t_target"]) and m2["t_rise"] == 0.0


def test_second_order_overshoot_matches_closed_form():
    zeta, wn = 0.3, 2 * math.pi * 50
    t = np.arange(200001) * 1e-6
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 2.0 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    m = compute(Trajectory(t, 1e-6, (Channel("y", y, 2.0, 0.04),)))
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-5)
    # settling of the envelope-bounded response is after the first entry
    assert m["t_rise"] < m["t_target"]


def test_negative_step_overshoot_sign():
    t = _t(10)
    y = np.array([0.0, -0.5, -1.2, -0.9, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0])
    m = compute(Trajectory(t, H, (Channel("y", y, -1.0, 0.02),)))
    assert m["overshoot_pct"] == pytest.approx(20.0)
    assert m["t_target"] == pytest.approx(4 * H)


def test_every_channel_must_be_inside():
    t = _t(100)
    a = np.where(np.arange(101) >= 10, 1.0, 0.0)
    b = np.where(np.arange(101) >= 70, 2.0, 0.0)
    m = compute(Trajectory(t, H, (Channel("a", a, 1.0, 0.05), Channel("b", b, 2.0, 0.05))))
    assert m["t_target"] == pytest.approx(70 * H) and m["t_rise"] == pytest.approx(70 * H)


def test_settling_index_edge_cases():
    assert settling_index(np.array([True, True])) == 0
    assert settling_index(np.array([True, False])) is None
    assert settling_index(np.array([False, True, False, True, True])) == 3


def test_switching_frequency_from_states_and_duty():
    n = 1000
    t = _t(n)
    ch = (Channel("y", np.ones(n + 1), 1.0, 0.1),)
    alternating = np.where(np.arange(n) % 2 == 0, 0, 7)       # every leg flips every period
    assert compute(Trajectory(t, H, ch, switching=alternating))["f_sw"] == pytest.approx((n - 1) / (n * H))
    one_leg = np.where(np.arange(n) % 2 == 0, 0, 1)           # only leg a flips
    assert compute(Trajectory(t, H, ch, switching=one_leg))["f_sw"] == pytest.approx((n - 1) / 3 / (n * H))
    half = np.full((n, 3), 0.5)
    assert compute(Trajectory(t, H, ch, duty=half))["f_sw"] == pytest.approx(2.0 / H)
    assert compute(Trajectory(t, H, ch, duty=np.ones((n, 3))))["f_sw"] == 0.0
    assert leg_commutations_from_duty(np.array([[1.0, 0.0, 0.5], [0.0, 0.0, 1.0]])) == 2 + 1 + 1
    assert leg_commutations_from_states(np.array([0, 3, 3, 4])) == 2 + 3


def test_abstract_levels_and_continuous_abstract():
    t = _t(4)
    ch = (Channel("y", np.ones(5), 1.0, 0.1),)
    m = compute(Trajectory(t, H, ch, levels=np.array([1.0, -1.0, -1.0, 0.0])))
    assert m["f_sw"] == pytest.approx(2 / (4 * H))
    assert math.isnan(compute(Trajectory(t, H, ch))["f_sw"])


def test_limit_violations_count_and_worst_excess():
    t = _t(100)
    i = 12.0 * np.sin(2 * math.pi * np.arange(101) / 100)
    m = compute(Trajectory(t, H, (Channel("y", np.ones(101), 1.0, 0.1),), limits=(LimitTrace("i", i, 10.0),)))
    assert m["violations"] == int(np.count_nonzero(np.abs(i) > 10.0))
    assert m["limits"]["i"]["worst_excess"] == pytest.approx(2.0)
    assert m["worst_excess_pct"] == pytest.approx(20.0)


def test_mtpa_residual_and_copper_losses():
    p = PMSMParams()
    k = (p.L_d - p.L_q) / p.psi_m
    i_d, i_q = p.mtpa_currents(10.0)
    t = _t(10)
    ch = (Channel("y", np.ones(11), 1.0, 0.1),)
    on = compute(Trajectory(t, H, ch, mtpa=(np.full(11, i_d), np.full(11, i_q), k)))
    assert on["mtpa_rms"] < 1e-9
    off = compute(Trajectory(t, H, ch, mtpa=(np.zeros(11), np.full(11, 10.0), k),
                             copper=((p.r_s, np.full(11, 100.0)),)))
    assert off["mtpa_rms"] == pytest.approx(abs(k) * 100.0)
    assert off["copper_w"] == pytest.approx(1.5 * p.r_s * 100.0)
    assert off["copper_j"] == pytest.approx(1.5 * p.r_s * 100.0 * 10 * H)


def test_decision_time_statistics():
    t = _t(100)
    ds = np.full(100, 10e-6)
    ds[-1] = 1e-3
    m = compute(Trajectory(t, H, (Channel("y", np.ones(101), 1.0, 0.1),), decision_s=ds))
    assert m["decision_us_median"] == pytest.approx(10.0)
    assert m["decision_us_p99"] == pytest.approx(np.percentile(ds, 99) * 1e6)
    assert m["rtf"] == pytest.approx(H / 10e-6)


def test_load_dip_after_the_step():
    t = _t(100)
    y = np.ones(101)
    y[60:70] = 0.7
    m = compute(Trajectory(t, H, (Channel("y", y, 1.0, 0.05),), load_step_time=50 * H))
    assert m["channels"]["y"]["load_dip"] == pytest.approx(0.3)
    assert m["t_target"] == pytest.approx(70 * H)


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="channel 'y'"):
        compute(Trajectory(_t(3), H, (Channel("y", np.ones(2), 1.0, 0.1),)))
    with pytest.raises(ValueError, match="band"):
        compute(Trajectory(_t(3), H, (Channel("y", np.ones(4), 1.0, 0.0),)))
