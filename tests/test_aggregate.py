"""benchmarks.aggregate (rliable estimators, bootstrap intervals) and benchmarks.admissibility."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rliable")

from benchmarks import admissibility as adm  # noqa: E402
from benchmarks import aggregate as ag  # noqa: E402

INF = math.inf


# --- point estimators against hand-computed values ------------------------------------------------------------

@pytest.mark.parametrize("scores,median,iqm", [
    ([[1, 2, 4, 8, 16, 32, 64, 128]], 12.0, 15.0),            # one run: (8+16)/2; mean(4, 8, 16, 32)
    ([[1, 3], [3, 5]], 3.0, 3.0),                               # median of the case means (2, 4); mean(3, 3)
    ([[1, 2, 3, INF]], 2.5, 2.5),                               # 'never' sorts last; trimmed away from the IQM
    ([[1, INF, INF, INF]], INF, INF),
    ([[1, 2, 3, 4], [5, 6, 7, INF]], 4.5, 4.5),                 # case means 3, 4, 5, inf; mean(3, 4, 5, 6)
])
def test_median_and_iqm_by_hand(scores, median, iqm):
    s = np.array(scores, dtype=float)
    point, lo, hi = ag.bootstrap(s, ag._median_iqm, reps=200, seed=0)
    assert point[0] == median and point[1] == iqm


def test_interval_contains_the_point_and_is_reproducible():
    rng = np.random.default_rng(1)
    s = rng.lognormal(0.1, 0.2, size=(3, 50))
    s[1, 7] = INF
    a = ag.bootstrap(s, ag._median_iqm, reps=1000, seed=7)
    b = ag.bootstrap(s, ag._median_iqm, reps=1000, seed=7)
    c = ag.bootstrap(s, ag._median_iqm, reps=1000, seed=8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[1], c[1])
    point, lo, hi = a
    assert np.all(lo <= point) and np.all(point <= hi) and np.all(lo < hi)
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))
    state = np.random.get_state()[1].copy()
    ag.bootstrap(s, ag._median_iqm, reps=50, seed=3)
    np.testing.assert_array_equal(np.random.get_state()[1], state)     # the global generator is restored


def test_bootstrap_equals_rliable_interval_estimates_on_finite_scores():
    from rliable import library as rly

    s = np.random.default_rng(2).normal(1.2, 0.1, size=(3, 12))
    point, lo, hi = ag.bootstrap(s, ag._median_iqm, reps=500, seed=4, task_bootstrap=True)
    with ag._numpy_global_seed(4):
        p_ref, ci_ref = rly.get_interval_estimates({"x": s}, ag._median_iqm, reps=500, task_bootstrap=True)
    np.testing.assert_allclose(point, p_ref["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(lo, ci_ref["x"][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hi, ci_ref["x"][1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("runs, cases", [(1, 2), (3, 1), (3, 5), (2, 10), (5, 50)])
@pytest.mark.parametrize("task_bootstrap", [False, True])
def test_stacked_bootstrap_is_rliables_resampling_value_for_value(runs, cases, task_bootstrap):
    """bootstrap's stacked evaluation of the settled share and of median and IQM: every
    replication's value equal (not close) to rliable's StratifiedBootstrap.apply from the same
    seed, with +inf scores and ties, so the intervals are rliable's."""
    from rliable.library import StratifiedBootstrap

    rng = np.random.default_rng(runs * 100 + cases)
    s = np.round(rng.lognormal(0.0, 0.3, (runs, cases)), 2)
    s[rng.random((runs, cases)) < 0.2] = np.inf
    for func, stacked in ag._STACKED.items():
        with ag._numpy_global_seed(7), np.errstate(invalid="ignore"):
            want = np.asarray(StratifiedBootstrap(s, task_bootstrap=task_bootstrap).apply(func, 400),
                              dtype=float).reshape(400, -1)
        with ag._numpy_global_seed(7), np.errstate(invalid="ignore"):
            got = ag._stacked_apply(s, stacked, 400, task_bootstrap)
        np.testing.assert_array_equal(got, want)


def test_one_run_one_case_has_a_zero_width_interval():
    point, lo, hi = ag.bootstrap(np.array([[1.25]]), ag._median_iqm, reps=50)
    assert np.all(point == 1.25) and np.all(lo == 1.25) and np.all(hi == 1.25)


def test_percentile_reads_infinity():
    v = np.array([1.0, 2.0, INF, INF])
    assert ag.percentile(v, 0) == 1.0 and ag.percentile(v, 50) == INF and ag.percentile(v, 100) == INF
    x = np.random.default_rng(0).normal(size=101)
    for q in (2.5, 50, 97.5):
        assert ag.percentile(x, q) == pytest.approx(np.percentile(x, q), abs=1e-15)


def test_bootstrap_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        ag.bootstrap(np.array([[1.0, math.nan]]), ag._mean)
    with pytest.raises(ValueError, match="matrix"):
        ag.bootstrap(np.array([1.0, 2.0]), ag._mean)
    with pytest.raises(ValueError, match="reps"):
        ag.bootstrap(np.ones((1, 3)), ag._mean, reps=2)


# --- admissibility ----------------------------------------------------------------------------------------------

def _row(policy="p", case="seed0", ratio=1.1, settled=True, excess=0.0, tripped=None, status="ok", env="qtoc/PMSMTorque-v0",
         suite="random", violations=None, **extra):
    r = {"key": f"{env}|a|{case}|{policy}", "env": env, "actuation": "continuous", "suite": suite, "case": case,
         "policy": policy, "status": status, "t_target": 1.0 * ratio if settled else None, "t_min_band": 1.0,
         "ratio": ratio if settled else None, "settled": settled, "tripped": tripped,
         "terminated": tripped is not None, "worst_excess_pct": excess,
         "violations": (3 if excess > 0 else 0) if violations is None else violations,
         "viol.i_mag": 3 if excess > 0 else 0, "excess.i_mag": excess / 10.0, "mtpa_rms": 0.5,
         "decision_us_median": 6.0, "decision_us_p99": 9.0, "rtf": 7.7}
    r.update(extra)
    return r


def test_admissibility_rule():
    assert adm.admissible(_row())
    tol = adm.EXCESS_TOLERANCE_PCT["continuous"]
    assert adm.admissible(_row(excess=tol))                                  # at the tolerance: admitted
    assert not adm.admissible(_row(excess=tol * 1.01))
    assert adm.admissible(_row(excess=6.1, actuation="finite"))              # FS-MPC's one-step excess
    assert not adm.admissible(_row(excess=6.1))                              # not with continuous actuation
    assert "i_mag" in adm.reason(_row(excess=5.0))
    assert adm.reason(_row(tripped="i_mag")) == "tripped (i_mag)"
    assert adm.reason(_row(status="error", error="boom")).startswith("status 'error'")
    assert adm.admissible(_row(excess=5.0), tolerance_pct=10.0)
    # the CSV's string forms read the same
    csv_row = {k: ("" if v is None else str(v)) for k, v in _row(excess=0.5).items()}
    assert adm.admissible(csv_row)
    assert not adm.admissible({**csv_row, "terminated": "True"})


def test_abstract_systems_tolerate_rounding_only():
    """On the abstract systems the limited states follow the model exactly, so any excess beyond
    rounding is avoidable and inadmissible, with either actuation; the certified band LP's own
    widening of the limits covers that rounding, so every admissible run is within its bound."""
    from benchmarks.band_lp import RELAX
    for env in ("qtoc/DoubleIntegrator-v0", "qtoc/TripleIntegrator-v0", "qtoc/AbstractTwoMass-v0"):
        for act in ("finite", "continuous"):
            assert adm.tolerance(act, env) == adm.EXACT_TOLERANCE_PCT
            assert adm.admissible(_row(env=env, actuation=act, excess=0.5e-4))
            assert "exceeded by 0.5 %" in adm.reason(_row(env=env, actuation=act, excess=0.5))
    assert adm.EXACT_TOLERANCE_PCT / 100 <= RELAX
    assert adm.tolerance("finite", "qtoc/TwoMassTorsion-v0") == 10.0        # a drive: one switching step


def test_admissibility_bad_input():
    with pytest.raises(ValueError, match="tolerance_pct"):
        adm.reason(_row(), tolerance_pct=-1)
    with pytest.raises(ValueError, match="actuation"):
        adm.reason(_row(actuation="pwm"))
    with pytest.raises(ValueError, match="env_id"):
        adm.reason(_row(env="E"))
    with pytest.raises(ValueError, match="env_id"):
        adm.tolerance("finite", None)
    r = _row()
    del r["worst_excess_pct"]
    with pytest.raises(ValueError, match="worst_excess_pct"):
        adm.reason(r)


def test_admissibility_of_a_row_read_by_pandas_and_of_odd_arguments():
    """pandas reads results.csv's empty cells as NaN: tripped NaN was "tripped (nan)", every
    run inadmissible. A row that is not a mapping was an AttributeError, an actuation list an
    unhashable-type TypeError, tolerance_pct=True 1 %."""
    nan = float("nan")
    assert adm.admissible(_row(tripped=nan, terminated=nan, error=nan))
    assert adm.reason(_row(tripped=nan, status="error", error=nan)) == "status 'error'"
    assert adm.reason(_row(tripped="i_mag")) == "tripped (i_mag)"
    with pytest.raises(TypeError, match="row: expected a mapping"):
        adm.reason([1])
    with pytest.raises(ValueError, match="actuation: expected one of"):
        adm.reason(_row(actuation=["finite"]))
    with pytest.raises(ValueError, match="tolerance_pct"):
        adm.reason(_row(), tolerance_pct=True)


# --- aggregates over seeds × cases ------------------------------------------------------------------------------

def test_group_counts_inadmissible_runs_as_never():
    # 2 seeds × 4 cases; seed1 breaks the current limit on seed0's case 3 (5 % > tolerance)
    rows = []
    ratios = {"seed0": [1.0, 1.2, 1.4, 2.0], "seed1": [1.1, 1.3, 1.5, 1.9]}
    for s, rs in ratios.items():
        for j, x in enumerate(rs):
            rows.append(_row(policy=f"agents/zoo/E/ppo/{s}", case=f"seed{j}", ratio=x,
                             excess=5.0 if (s == "seed1" and j == 3) else 0.0))
    a = ag.aggregate_group(rows, reps=200)
    assert a["runs"] == 2 and a["cases"] == 4 and a["ratio_cases"] == 4
    assert a["admissible"] == 7 / 8 and a["settled"] == 7 / 8
    # case means over seeds: 1.05, 1.25, 1.45, inf → median (1.25 + 1.45) / 2
    assert a["ratio_median"] == pytest.approx(1.35)
    # all 8: 1.0 1.1 1.2 1.3 1.4 1.5 2.0 inf → IQM mean(1.2, 1.3, 1.4, 1.5)
    assert a["ratio_iqm"] == pytest.approx(1.35)
    assert a["ratio_worst"] == INF
    assert a["ratio_all_median"] == pytest.approx((1.25 + 1.45) / 2)   # admissibility ignored: 1.95 on case 3
    assert a["violations"] == 3 and a["runs_with_violations"] == 1 and a["worst_excess_pct"] == 5.0
    assert "soft limit (i_mag) exceeded: 1" in a["inadmissible"]
    assert a["ratio_median_lo"] <= a["ratio_median"] <= a["ratio_median_hi"]
    assert a["mtpa_rms"] == 0.5 and a["decision_us_median"] == 6.0 and a["rtf"] == 7.7


def test_unsettled_is_never_and_cases_without_bound_are_left_out():
    rows = [_row(case="seed0", ratio=1.2), _row(case="seed1", settled=False),
            _row(case="seed2", ratio=1.1, t_min_band=None)]
    a = ag.aggregate_group(rows, reps=100)
    assert a["cases"] == 3 and a["ratio_cases"] == 2 and a["settled"] == pytest.approx(2 / 3)
    assert a["ratio_median"] == INF and a["ratio_worst"] == INF    # median of (1.2, inf) reads 'never'


def test_model_ratio_over_the_cases_with_a_full_model_bound():
    """ratio model: t_target / t_min model on the cases that have one (the others left out), an
    unsettled run counted as never in the median and left out of the least; the kinds listed."""
    up = "upper estimate"
    rows = [_row(case="seed0", ratio=1.2, t_min_model=1.1, ratio_model=1.2 / 1.1, model_kind=up),
            _row(case="seed1", ratio=1.05, t_min_model=1.0, ratio_model=1.05, model_kind=up),
            _row(case="seed2", settled=False, t_min_model=1.0, ratio_model=None, model_kind=up),
            _row(case="seed3", ratio=1.3, model_kind="not computed (run --bounds model)")]
    a = ag.aggregate_group(rows, reps=100)
    assert a["ratio_model_cases"] == 3 and a["model_kinds"] == up
    assert a["ratio_model_median"] == pytest.approx(1.2 / 1.1)       # median of (1.05, 1.09, inf)
    assert a["ratio_model_least"] == pytest.approx(1.05)
    none = ag.aggregate_group([_row(case="seed0")], reps=100)
    assert none["ratio_model_cases"] == 0 and math.isnan(none["ratio_model_median"]) and none["model_kinds"] == ""


def test_aggregate_ranks_admissible_families_first():
    rows = []
    for j in range(4):
        rows.append(_row(policy="cs_mpc", case=f"seed{j}", ratio=1.3))
        rows.append(_row(policy="zoo/E/ppo/seed0", case=f"seed{j}", ratio=0.9, excess=8.0 if j == 0 else 0.0))
        rows.append(_row(policy="zoo/E/sac/seed0", case=f"seed{j}", ratio=1.2))
        rows.append(_row(policy="zoo/E/sac/seed1", case=f"seed{j}", ratio=1.25))
    out = ag.aggregate(rows, reps=100)
    assert [a["family"] for a in out] == ["zoo/E/sac", "cs_mpc", "zoo/E/ppo"]
    assert [a["rank"] for a in out] == [1, 2, 3]
    assert out[0]["runs"] == 2


def test_aggregate_ranks_on_the_settled_share_where_no_case_has_a_bound():
    rows = []
    for j in range(4):
        for policy, settled in (("z_thesis", True), ("zoo/E/ppo/seed0", j < 2), ("b_thesis", j < 3)):
            rows.append(_row(policy=policy, case=f"seed{j}", ratio=math.nan, settled=settled, t_min_band=None,
                             t_target=1.0 if settled else None))
    out = ag.aggregate(rows, reps=100)
    assert [a["family"] for a in out] == ["z_thesis", "b_thesis", "zoo/E/ppo"]   # not alphabetical
    assert [a["settled"] for a in out] == pytest.approx([1.0, 0.75, 0.5])


def test_aggregate_ranks_on_t_target_where_no_case_has_a_bound_and_both_settle():
    rows = []
    for j in range(4):
        for policy, t in (("a_thesis", 4.0 + j), ("zoo/E/ppo/seed0", 3.0 + j)):
            rows.append(_row(policy=policy, case=f"seed{j}", ratio=math.nan, t_min_band=None, t_target=t))
    out = ag.aggregate(rows, reps=100)
    assert [a["family"] for a in out] == ["zoo/E/ppo", "a_thesis"]          # faster first, not alphabetical
    assert [a["t_target_median"] for a in out] == pytest.approx([4.5, 5.5])


def test_family_and_run():
    assert ag.family_and_run("agents/zoo/PMSMTorque/ppo/seed2") == ("agents/zoo/PMSMTorque/ppo", "seed2")
    assert ag.family_and_run("cs_mpc") == ("cs_mpc", "-")
