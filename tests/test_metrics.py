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


@pytest.mark.parametrize("soft", [0.0, -1.0, math.nan, math.inf])
def test_a_limit_that_is_not_a_positive_number_is_refused_naming_it(soft):
    # soft = 0 divided by zero (a ZeroDivisionError) in the excess share; -1 and NaN were
    # silently "no violation"
    tr = Trajectory(_t(3), H, (Channel("y", np.ones(4), 1.0, 0.1),), limits=(LimitTrace("i", np.ones(4), soft),))
    with pytest.raises(ValueError, match="limit 'i': soft"):
        compute(tr)


def test_a_limit_trace_of_another_length_or_a_bad_period_is_refused():
    ch = (Channel("y", np.ones(4), 1.0, 0.1),)
    with pytest.raises(ValueError, match="limit 'i': expected 4 samples"):
        compute(Trajectory(_t(3), H, ch, limits=(LimitTrace("i", np.ones(2), 1.0),)))
    for h in (0.0, -H, math.nan, math.inf):
        with pytest.raises(ValueError, match="h: expected"):
            compute(Trajectory(_t(3), h, ch, levels=np.ones(3)))
    with pytest.raises(ValueError, match="t: expected"):
        compute(Trajectory(np.array([0.0, math.nan, 2 * H, 3 * H]), H, ch))


@pytest.mark.parametrize("decision", [[math.nan] * 3, [-1e-6] * 3, [1e-6, math.inf, 1e-6]])
def test_a_decision_time_that_is_not_a_time_is_refused(decision):
    # a NaN median was rtf = inf (the branch of a zero median), a negative one too
    tr = Trajectory(_t(3), H, (Channel("y", np.ones(4), 1.0, 0.1),), decision_s=np.array(decision))
    with pytest.raises(ValueError, match="decision_s: expected finite times"):
        compute(tr)


def test_copper_terms_of_another_length_are_refused():
    # (r, None) was an IndexError of a scalar
    for i2 in (None, np.ones(2)):
        tr = Trajectory(_t(3), H, (Channel("y", np.ones(4), 1.0, 0.1),), copper=((0.1, i2),))
        with pytest.raises(ValueError, match="copper: expected"):
            compute(tr)


def test_settling_index_of_a_scalar_is_refused():
    with pytest.raises(ValueError, match="inside: expected a 1-D"):
        settling_index(True)


# ----------------------------------------------------------------------------- time-optimal bounds
from collections import deque  # noqa: E402

from benchmarks.bounds import case_bound, di_band_time, di_viable, ratio  # noqa: E402
from qtoc_envs.physics.minimum_time import di_time, di_times  # noqa: E402
from qtoc_envs.physics.params import DIParams, abstract_preset  # noqa: E402


def _bfs_steps(p: int, q2: int, lo: int, hi: int, goal) -> int:
    """Fewest steps of the exactly sampled DI (h = k = τ_1 = 1, u ∈ {−1, 0, 1}) to ``goal``.

    x_0' = x_0 + u, x_1' = x_1 + x_0 + u/2; with X = 2x_1 every state stays on the integer
    lattice, so the search is exact (breadth-first, no rounding).
    """
    start = (p, q2)
    seen = {start: 0}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if goal(*s):
            return seen[s]
        x0, x2 = s
        for u in (-1, 0, 1):
            y0 = x0 + u
            if lo <= y0 <= hi:
                nxt = (y0, x2 + 2 * x0 + u)
                if nxt not in seen and abs(nxt[1]) < 6000:
                    seen[nxt] = seen[s] + 1
                    queue.append(nxt)
    raise AssertionError("target not reached")


@pytest.mark.parametrize("lo,hi", [(-6, 6), (-3, 8)])
def test_di_minimum_time_against_breadth_first_search(lo, hi):
    # target: x_0 = 0 and |x_1| ≤ 1/2; the continuous optimum over that small set must lie
    # within one sampling period below the sampled bang-bang optimum (never above it)
    rng = np.random.default_rng(7)
    targets_c = np.linspace(-0.5, 0.5, 201)
    for _ in range(12):
        p = int(rng.integers(lo, hi + 1))
        q2 = int(rng.integers(-400, 400))
        steps = _bfs_steps(p, q2, lo, hi, lambda a, b: a == 0 and abs(b) <= 1)
        t = float(np.min(di_times(float(p), q2 / 2, np.zeros_like(targets_c), targets_c, 1.0, 1.0, float(lo), float(hi))))
        assert -1e-9 <= steps - t <= 1.5, (p, q2, steps, t)


def test_di_band_time_against_breadth_first_search():
    rng = np.random.default_rng(3)
    band = 3.0
    for _ in range(12):
        p = int(rng.integers(-6, 7))
        q2 = int(rng.integers(-400, 400))
        steps = _bfs_steps(p, q2, -6, 6, lambda a, b: bool(di_viable(a, b / 2, band, 0.5)))
        t = di_band_time(p, q2 / 2, band, k=1.0, tau1=1.0, lo=-6, hi=6)
        assert -1e-6 <= steps - t <= 1.5, (p, q2, steps, t)


def test_di_minimum_time_closed_forms():
    # from rest, no limit reached: 2 sqrt(Δ τ_1 / k); with the limit: ramp, coast, ramp
    assert float(di_time(0.0, -4.0, 0.0, 0.0, k=1.0, tau1=1.0, lo=-10, hi=10)) == pytest.approx(4.0)
    # Δ = 100, limit 2: ramps 2 + 2 s (moving 4), coast (100 − 4)/2 = 48 s
    assert float(di_time(0.0, -100.0, 0.0, 0.0, k=1.0, tau1=1.0, lo=-2, hi=2)) == pytest.approx(52.0)
    # already there
    assert float(di_time(0.0, 0.0, 0.0, 0.0, k=1.0, tau1=1.0, lo=-2, hi=2)) == pytest.approx(0.0, abs=1e-12)
    # on the switching curve: one arc of length |e_0|/k
    assert float(di_time(2.0, -2.0, 0.0, 0.0, k=1.0, tau1=1.0, lo=-5, hi=5)) == pytest.approx(2.0)


def test_pmsm_speed_step_bound_matches_notes():
    # thesis-notes §5.2: the PMSM speed DI (v_dc = 565 V, CS û) has a continuous-time minimum of 281.1 ms
    di = abstract_preset("di", "continuous")
    from benchmarks.bounds import _DI
    t, tb = _DI(di.tau0, di.tau1, di.u_max, di.x0_max).times(0.0, 0.0, 2 * math.pi * 150, 0.0, 2 * math.pi * 3)
    assert t == pytest.approx(0.2811, abs=1e-4)
    assert tb < t
    # direct closed form: ramp to x̂_0 and back (x̂_0 τ_0/û each), coast for the rest
    ramp = di.x0_max * di.tau0 / di.u_max
    coast = (2 * math.pi * 150 - di.x0_max * ramp / di.tau1) * di.tau1 / di.x0_max
    assert t == pytest.approx(2 * ramp + coast, rel=1e-9)


def test_case_bound_per_task_and_ratio():
    from qtoc_envs.physics.params import PMSMParams
    p = PMSMParams()
    b = case_bound("qtoc/PMSMTorque-v0", p, "finite", {"T_e": 0.0}, {"T_e": 10.24}, 0.0, None, {"T_e": 0.2048})
    tau0 = 2 * p.L_q / (3 * p.p * p.psi_m)
    assert b.t_min == pytest.approx(10.24 * tau0 / (p.v_dc / math.sqrt(3)))
    assert b.t_min_band == pytest.approx((10.24 - 0.2048) * tau0 / (p.v_dc / math.sqrt(3)))
    di = DIParams(1.0, 1.0, 1.0, 2.0)
    b = case_bound("qtoc/DoubleIntegrator-v0", di, "finite", {"x0": 0.0, "x1": 0.0}, {"x1": 100.0}, 0.0, None,
                   {"x1": 1.0})
    assert b.t_min == pytest.approx(52.0)
    # a load step from the target: t_s + the recovery from e_0 = −d_new
    b = case_bound("qtoc/DoubleIntegrator-v0", di, "finite", {"x0": 0.0, "x1": 0.0}, {"x1": 0.0}, 0.0, (5.0, 1.0),
                   {"x1": 0.01})
    assert b.t_min == pytest.approx(5.0 + float(di_time(-1.0, 0.0, 0.0, 0.0, k=1.0, tau1=1.0, lo=-3, hi=1)))
    assert ratio(1.0, 0.5) == 2.0 and math.isnan(ratio(math.nan, 1.0)) and math.isnan(ratio(1.0, 0.0))
    assert case_bound("qtoc/Nope-v0", di, "finite", {}, {}, 0.0, None, {}) is None


@pytest.mark.parametrize("field, value, message", [
    ("bands", {"x1": -1.0}, "bands['x1']: expected a positive number"),       # was "math domain error"
    ("bands", {"x1": 0.0}, "bands['x1']: expected a positive number"),
    ("bands", {"x1": math.nan}, "bands['x1']: expected a finite number"),     # was t_min_band inf
    ("reference", {"x1": math.inf}, "reference['x1']: expected a finite number"),   # was t_min inf
    ("start", {"x0": 0.0, "x1": math.nan}, "start['x1']: expected a finite number"),
    ("load", math.nan, "load: expected a finite number"),
    ("load_step", (math.nan, 1.0), "load_step: expected (time [s], load)"),
])
def test_case_bound_refuses_a_band_reference_or_start_that_is_not_a_number(field, value, message):
    args = {"start": {"x0": 0.0, "x1": 0.0}, "reference": {"x1": 100.0}, "load": 0.0, "load_step": None,
            "bands": {"x1": 1.0}, field: value}
    with pytest.raises(ValueError) as e:
        case_bound("qtoc/DoubleIntegrator-v0", DIParams(1.0, 1.0, 1.0, 2.0), "finite", args["start"],
                   args["reference"], args["load"], args["load_step"], args["bands"], solver=False)
    assert message in str(e.value)


# ----------------------------------------------------------------------------- STPM band bound
@pytest.mark.parametrize("env_id,x,ref,band,plant", [
    ("qtoc/TripleIntegrator-v0", [0.0, 0.0, -3.0], 3.0, 0.12, "ti"),
    ("qtoc/AbstractTwoMass-v0", [0.0, 0.0, 0.0, 0.0], 7.0, 0.14, "abstract_two_mass"),
])
def test_stpm_band_time_against_an_independent_integration(env_id, x, ref, band, plant):
    """The band time of the STPM optimum (bisection on the exact responses) equals the last
    band crossing of the same bang-bang input integrated by solve_ivp on the plant's RHS."""
    import gymnasium as gym
    from scipy.integrate import solve_ivp

    import qtoc_envs  # noqa: F401
    from baselines import stpm
    from benchmarks.bounds import stpm_band_time
    from qtoc_envs.physics.plants import PLANTS
    params = gym.make(env_id, actuation="continuous").unwrapped.core.params
    res = stpm.solve(params, x, ref, 0.0)
    assert res.feasible
    tb = stpm_band_time(res, len(x) - 1, ref, band)
    assert 0.0 < tb < res.time
    rhs, kern = PLANTS[plant].rhs, params.kernel()
    y, start, ts, err = np.asarray(res.problem.x0, float), 0.0, [], []
    for u, dt in zip(res.sequence, res.durations):
        if dt <= 0:
            continue
        uu = np.array([[u * params.u_max]])
        sol = solve_ivp(lambda _t, z: rhs(z[None, :], uu, np.zeros(1), kern)[0], (0.0, dt), y,
                        rtol=1e-11, atol=1e-12, dense_output=True)
        tt = np.linspace(0.0, dt, 4001)
        ts.append(start + tt)
        err.append(sol.sol(tt)[-1] - ref)
        y, start = sol.y[:, -1], start + dt
    ts, err = np.concatenate(ts), np.concatenate(err)
    last_out = np.nonzero(np.abs(err) > band)[0][-1]
    assert ts[last_out] <= tb + 1e-9 <= ts[last_out + 1] + 2e-9
    assert np.all(np.abs(err[ts > tb + 1e-9]) <= band + 1e-9)


def test_every_stpm_task_gets_a_band_bound_and_the_headline_ratio_is_band_to_band():
    from benchmarks.episode import case_bound as episode_bound
    from benchmarks.scenarios import cases
    from benchmarks.tables import headline, joined
    c = cases("thesis", ["TripleIntegrator"], ["continuous"])[0]
    b = episode_bound(c)
    assert b["bound"].startswith("STPM") and 0.0 < b["t_min_band"] < b["t_min"]
    rows = {f"{c.key}|p": {"env": c.env_id, "actuation": c.actuation, "case": "step", "policy": "p",
                           "status": "ok", "t_target": 1.1 * b["t_min_band"], "primary": "x2"}}
    r = joined(rows, {c.key: b})[0]
    assert r["ratio"] == pytest.approx(1.1) and r["ratio_exact"] == pytest.approx(1.1 * b["t_min_band"] / b["t_min"])
    head = headline([r])
    assert "| ratio | t_min exact [ms] | ratio exact |" in head[0] and "| 1.100 |" in head[2]


def test_decision_period_sets_the_real_time_factor():
    t = _t(100)
    ds = np.full(20, 10e-6)
    m = compute(Trajectory(t, H, (Channel("y", np.ones(101), 1.0, 0.1),), decision_s=ds, decision_period=5 * H))
    assert m["decision_us_median"] == pytest.approx(10.0)
    assert m["rtf"] == pytest.approx(5 * H / 10e-6)


def test_an_agent_holding_its_action_is_timed_on_its_decisions_only():
    """A policy with ``decision_interval`` K decides on samples 0, K, 2K, …: the benchmark times
    those calls alone (the holding calls cost nothing) and its RTF is K h / decision time."""
    import time

    from benchmarks.episode import decision_every, run_policy
    from benchmarks.scenarios import cases

    class Holding:
        decision_interval = 4

        def __init__(self):
            self.k = 0

        def reset(self):
            self.k = 0

        def predict(self, obs, deterministic=True):
            if self.k % self.decision_interval == 0:
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < 200e-6:   # a slow decision
                    pass
            self.k += 1
            return np.zeros(1, dtype=np.float32), None

    case = cases("thesis", ["qtoc/DoubleIntegrator-v0"], ["continuous"])[0]
    row = run_policy(case, Holding())
    assert row["decision_us_median"] >= 200.0          # per-sample timing would give the holding calls' ~0
    assert row["rtf"] == pytest.approx(4 * row["h"] / (row["decision_us_median"] * 1e-6))
    assert decision_every(object()) == 1
    with pytest.raises(ValueError, match="decision_interval"):
        decision_every(type("P", (), {"decision_interval": 0})())
