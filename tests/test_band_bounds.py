"""The certified band-to-band bounds (benchmarks.band_lp): against the analytic DI band time,
and against every registered policy (and a random one) on the abstract envs: no policy may
enter its band and hold it to the end of the case before the certified lower bound."""
import math

import numpy as np
import pytest

from benchmarks import band_lp
from benchmarks.bounds import CERTIFIED, di_band_time
from benchmarks.episode import case_bound, make_env, run_case
from benchmarks.scenarios import cases
from qtoc_envs.physics import params as P

H = P.H_FINITE


def _di_lp_and_analytic(di, x0, x1, ref, d, band, steps, h=H):
    c = band_lp.abstract_case(di, [x0, x1], ref, band, h=h, steps=steps, load=d)
    tb = di_band_time(x0 - d, x1 - ref, band, k=di.u_max / di.tau0, tau1=di.tau1, lo=-di.x0_max - d,
                      hi=di.x0_max - d)
    return band_lp.band_time(c, tb), tb


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_lp_band_time_is_the_analytic_di_band_time_within_one_sample(actuation):
    """Seeded DI starts (steps up to 2π·40 rad/s, loads up to ±2.4 N m, moving starts), h = 4
    finite periods: the LP's least band sample N·h is within one sample of the analytic
    continuous-time minimum (bounds.di_band_time), and N holds over the whole horizon."""
    di = P.abstract_preset("di", actuation)
    rng = np.random.default_rng(3 if actuation == "finite" else 4)
    h = 4 * H
    for _ in range(5):
        d = rng.uniform(-2.4, 2.4)
        x0 = float(np.clip(d + rng.uniform(-3, 3), -di.x0_max, di.x0_max))
        x1, ref = rng.uniform(-2 * math.pi * 20, 2 * math.pi * 20, 2)
        band = max(0.02 * abs(ref - x1), 2 * math.pi)
        lp, tb = _di_lp_and_analytic(di, x0, x1, ref, d, band, 600, h)
        assert lp.exact and lp.time is not None
        assert abs(lp.time - tb) <= h * (1 + 1e-9), (x0, x1, ref, d, lp.time, tb)


@pytest.mark.slow
def test_lp_band_time_thesis_di_step():
    """The DoubleIntegrator thesis step 0 → 2π·150 rad/s over its whole 0.8 s (26037 samples):
    8959 samples, the analytic 275.256 ms / h = 8958.7."""
    di = P.abstract_preset("di", "finite")
    ref = 2 * math.pi * 150
    lp, tb = _di_lp_and_analytic(di, 0.0, 0.0, ref, 0.0, 0.02 * ref, 26037)
    assert lp.samples == 8959 and lp.exact
    assert abs(lp.time - tb) <= H


@pytest.mark.slow
def test_band_lp_is_a_relaxation_of_rest_and_below_exact_arrival():
    """TI step −3 → 3 rad (band 0.12 rad) at the finite h: band LP ≤ rest LP ≤ the STPM's exact
    arrival, and the band LP is below the STPM trajectory's band time (an upper estimate)."""
    (case,) = [c for c in cases("thesis", ["TripleIntegrator"], ["finite"]) if c.name == "step"]
    b = case_bound(case)
    assert b["band_kind"] == CERTIFIED
    assert b["t_min_band"] <= b["t_min_rest"] <= b["t_min"]
    assert b["t_min_band"] < b["t_min_band_stpm"]
    assert b["t_min_band"] == pytest.approx(73.62e-3, abs=H)      # 2396 samples


def test_small_ti_case_band_below_rest_below_stpm():
    """TI move 0 → 0.5 rad (band 0.05 rad) at h = 4 finite periods over 60 ms: band LP < rest LP
    ≤ the STPM exact arrival (+ a sample), and the band LP ≤ the STPM trajectory's band time."""
    from baselines import stpm
    from benchmarks.bounds import stpm_band_time
    ti = P.abstract_preset("ti", "continuous")
    h = 4 * H
    c = band_lp.abstract_case(ti, [0.0, 0.0, 0.0], 0.5, 0.05, h=h, steps=int(0.06 / h))
    res = stpm.solve(ti, [0.0, 0.0, 0.0], 0.5)
    sb = stpm_band_time(res, 2, 0.5, 0.05)
    band, rest = band_lp.band_time(c, sb, guess_step=4), band_lp.rest_time(c, sb, guess_step=4)
    assert band.exact and rest.exact
    assert band.time < rest.time <= res.time + h
    assert band.time <= sb + h


def test_bad_input_names_the_argument():
    di = P.abstract_preset("di", "finite")
    with pytest.raises(ValueError, match="band"):
        band_lp.abstract_case(di, [0, 0], 1.0, 0.0, h=H, steps=10)
    with pytest.raises(ValueError, match="steps"):
        band_lp.abstract_case(di, [0, 0], 1.0, 0.1, h=H, steps=0)
    with pytest.raises(ValueError, match="x_init"):
        band_lp.abstract_case(di, [0, 0, 0], 1.0, 0.1, h=H, steps=10)


@pytest.mark.parametrize("kwargs, message", [
    ({"reference": math.nan}, "reference: expected a finite number"),      # was a band time of 0.0
    ({"reference": math.inf}, "reference: expected a finite number"),      # was a LinAlgError
    ({"load": math.nan}, "load: expected a finite number"),
    ({"load_step": (math.nan, 1.0)}, "load_step: expected (time [s], load)"),   # was ignored
    ({"load_step": (0.0, math.nan)}, "load_step: expected (time [s], load)"),
    ({"steps": True}, "steps: expected an integer"),
])
def test_a_reference_or_load_that_is_not_a_number_is_refused_naming_it(kwargs, message):
    args = {"reference": 1.0, "load": 0.0, "load_step": None, "steps": 10, **kwargs}
    with pytest.raises((ValueError, TypeError)) as e:
        band_lp.abstract_case(P.abstract_preset("di", "finite"), [0, 0], args["reference"], 0.1, h=H,
                              steps=args["steps"], load=args["load"], load_step=args["load_step"])
    assert message in str(e.value)


def _policies(case) -> list[str]:
    from baselines import available
    env = make_env(case)
    try:
        return available(env)
    finally:
        env.close()


def _no_policy_beats_the_bound(env: str, actuation: str, seeds: range, max_time: float | None) -> int:
    """Runs every registered policy (and ``random``) on the seeded random cases; asserts each
    settled run's t_target is at least the certified band bound. Returns the runs compared and
    prints the tally (cases, runs compared, the least t_target / t_min band per policy)."""
    compared = 0
    least: dict[str, float] = {}
    n_cases = 0
    for case in cases("random", [env], [actuation], len(seeds), seeds.start, max_time):
        n_cases += 1
        b = case_bound(case, "lp")
        assert b["band_kind"] == CERTIFIED, b
        if b["t_min_band"] is None:
            continue
        for spec in _policies(case):
            row = run_case(case, spec)
            assert row["status"] == "ok", row.get("traceback")
            t = row["t_target"]
            if t is None or not math.isfinite(t):
                continue
            assert t >= b["t_min_band"] - 1e-12, (case.key, spec, t, b["t_min_band"])
            compared += 1
            if b["t_min_band"] > 0:
                least[spec] = min(least.get(spec, math.inf), t / b["t_min_band"])
    print(f"\n{env} {actuation}: {n_cases} cases, {compared} settled runs compared, least t_target / t_min band: "
          + ", ".join(f"{k} {v:.4f}" for k, v in sorted(least.items())))
    return compared


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_no_policy_beats_the_certified_bound_fast(actuation):
    """Fast subset: AbstractTwoMass seeds 0–1 (full cases); the sweep is ``slow``."""
    assert _no_policy_beats_the_bound("AbstractTwoMass", actuation, range(0, 2), None) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("actuation", ["finite", "continuous"])
@pytest.mark.parametrize("env,max_time", [("AbstractTwoMass", None), ("TripleIntegrator", None),
                                          ("DoubleIntegrator", None)])
def test_no_policy_beats_the_certified_bound_sweep(env, max_time, actuation):
    """≥ 20 seeded random cases per env and actuation, every registered policy and random."""
    assert _no_policy_beats_the_bound(env, actuation, range(0, 20), max_time) >= 20


def test_interior_point_infeasibility_comes_with_a_checked_farkas_certificate(monkeypatch):
    """AbstractTwoMass thesis step 0 → 7 N m (band 0.14 N m) at the finite h, with the simplex
    given no time (as when it stalls): the interior-point method decides, N = 163 (the certified
    minimum, 5.008 ms) stays feasible, and its verdict on N = 162 and N = 150 is "infeasible"
    only with a Farkas certificate that ``certifies_infeasible`` checks. The check itself: the
    certificate with its sign flipped, or zero, proves nothing, and the feasible LP has none."""
    tm = P.abstract_preset("two_mass", "finite")
    c = band_lp.abstract_case(tm, [0.0, 0.0, 0.0, 0.0], 7.0, 0.14, h=H, steps=650)
    lp = band_lp._LP(c)
    assert lp.feasible(163, 650) and not lp.feasible(162, 650)      # the simplex's verdicts
    monkeypatch.setattr(band_lp, "SIMPLEX_TIME_LIMIT", 0.0)
    assert lp.feasible(163, 650)
    assert not lp.feasible(162, 650) and not lp.feasible(150, 650)
    assert lp.ipm_infeasible == 2 and lp.certificates == 2
    A, b, bounds = lp.system(162, 650)
    n = c.A.shape[0]
    box = band_lp.implied_bounds(lp.Ads, lp.Bds, lp.Eds, c.loads[:650], bounds, n)
    assert np.all(np.isfinite(box)) and np.all(box[:, 0] >= bounds[:, 0]) and np.all(box[:, 1] <= bounds[:, 1])
    y = band_lp.farkas_certificate(A, b, box)
    assert y is not None and band_lp.certifies_infeasible(A, b, box, y)
    assert not band_lp.certifies_infeasible(A, b, box, -y)
    assert not band_lp.certifies_infeasible(A, b, box, np.zeros_like(y))
    A, b, bounds = lp.system(163, 650)
    assert band_lp.farkas_certificate(A, b, band_lp.implied_bounds(lp.Ads, lp.Bds, lp.Eds, c.loads[:650],
                                                                   bounds, n)) is None


def test_an_interior_point_verdict_without_a_certificate_is_an_error(monkeypatch):
    """If no certificate checks out, the LP raises instead of reporting "infeasible"."""
    tm = P.abstract_preset("two_mass", "finite")
    c = band_lp.abstract_case(tm, [0.0, 0.0, 0.0, 0.0], 7.0, 0.14, h=H, steps=650)
    lp = band_lp._LP(c)
    monkeypatch.setattr(band_lp, "SIMPLEX_TIME_LIMIT", 0.0)
    monkeypatch.setattr(band_lp, "farkas_certificate", lambda A, b, box: None)
    with pytest.raises(RuntimeError, match="certificate"):
        lp.feasible(162, 650)


def _ti_fastest_descent(ti, x2_0: float, d: float, t: float) -> float:
    """The least x_2(t) [rad] any input |u| ≤ û can reach from rest (x_0 = d, x_1 = 0, x_2 = x2_0)
    in continuous time: u = −û until x_0 = −x̂_0, then held there (x_1's limit ignored, so it is
    no higher than the sampled model's least). With k = û/τ_0, a = x̂_0 + d, t_a = a/k ≤ t:
    x_2 = x2_0 − a/(τ_1 τ_2)·(t²/2 − t_a t/2 + t_a²/6)."""
    k, a = ti.u_max / ti.tau0, ti.x0_max + d
    ta = a / k
    assert ta <= t
    return x2_0 - a / (ti.tau1 * ti.tau2) * (t ** 2 / 2 - ta * t / 2 + ta ** 2 / 6)


def test_an_out_of_reach_band_is_proved_by_interval_propagation(monkeypatch):
    """TripleIntegrator continuous random seed 7 (x_2: 2.496 → 1.732 rad, band 0.05 rad, load
    0.599, h = 46.088 µs): at N = 317 the simplex gave up (HiGHS "unknown") and the interior-point
    method's "infeasible" had no Farkas certificate, because interval propagation of the dynamics
    already leaves x_2 at sample 317 above the band (the phase-one LP's box is empty): that
    propagation is the proof. Checked against the closed-form fastest descent, which misses the
    band at 317 h too; the certified minimum N = 509 stays feasible on the interior-point path."""
    ti = P.abstract_preset("ti", "continuous")
    d, x2_0, ref, band = 0.5992072850363548, 2.49576792, 1.7321842783482628, 0.05
    c = band_lp.abstract_case(ti, [d, 0.0, x2_0], ref, band, h=P.H_CONTINUOUS, steps=4339, load=d)
    assert _ti_fastest_descent(ti, x2_0, d, 317 * c.h) > ref + band * (1 + band_lp.RELAX) + 0.3
    lp = band_lp._LP(c)
    A, b, bounds = lp.system(317, 917)
    box = band_lp.implied_bounds(lp.Ads, lp.Bds, lp.Eds, c.loads[:917], bounds, 3)
    empty = np.nonzero(box[:, 0] > box[:, 1])[0]
    assert len(empty) and empty[0] == 317 * 3 + 2         # x_2 at sample 317: the band's first sample
    assert box[empty[0], 0] * lp.s[2] <= _ti_fastest_descent(ti, x2_0, d, 317 * c.h)   # an outer bound
    assert not lp.feasible(317, 917)                      # the sweep's LP: no RuntimeError any more
    monkeypatch.setattr(band_lp, "SIMPLEX_TIME_LIMIT", 0.0)
    ipm = band_lp._LP(c)
    assert not ipm.feasible(317, 917) and ipm.interval_proofs == 1 and ipm.certificates == 0
    assert ipm.feasible(509, 1109)
