"""STPM (§3.3.2) against independent references: the analytic DI minimum time, the thesis-notes §3.3.2
TI case (T = 13.0) and the discrete-time LP minimum horizon (expm ZOH + linprog)."""
import math

import numpy as np
import pytest

from baselines import stpm
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import DIParams, TIParams, abstract_preset


@pytest.mark.parametrize("x0,ref,d", [((0.0, -10.0), 0.0, 0.0), ((0.5, 2.0), 0.0, 0.2), ((-0.3, 0.1), 1.5, -0.1)])
def test_di_matches_analytic(x0, ref, d):
    p = DIParams(1.0, 1.0, 1.0, 1.0)
    res = stpm.solve(p, x0, ref, d)
    assert res.feasible
    assert res.time == pytest.approx(di_minimum_time(p, x0, ref, d), rel=2e-4)


def test_ti_thesis_notes_case_13():
    """thesis-notes §3.3.2: τ = 1, |x_0| ≤ 1, |x_1| ≤ 2, x(0) = (0, 0, −20) → T = 13.0."""
    res = stpm.solve(TIParams(1, 1, 1, 1, 1, 2), (0, 0, -20), 0.0)
    assert res.feasible and res.time == pytest.approx(13.0, rel=2e-4)
    assert np.max(np.abs(res.x[:, 1])) <= 2 + 1e-5 and np.max(np.abs(res.x[:, 0])) <= 1 + 1e-5
    assert np.allclose(res.x[-1], (0, 0, 0), atol=2e-3 * 20)     # the target ball (tol × state scale)


def test_ti_preset_against_lp():
    p = abstract_preset("ti", "continuous")
    res = stpm.solve(p, (1.0, 0.0, -2.0), 1.5, d=1.0)
    h = res.time / 300
    t_lp, n = stpm.discrete_minimum_time(p, (1.0, 0.0, -2.0), 1.5, d=1.0, h=h)
    # a ZOH input is admissible in continuous time: T ≤ N h; the discrete optimum is at most a few h longer
    assert res.time <= t_lp + 1e-9
    assert t_lp - res.time <= 5 * h


def test_two_mass_against_lp():
    p = abstract_preset("two_mass", "continuous")
    x0 = stpm.steady_state("two_mass", p, 0.0)
    res = stpm.solve(p, x0, 7.0)
    assert res.feasible and np.max(np.abs(res.x[:, 0])) <= p.x0_max * (1 + 1e-6)
    h = res.time / 300
    t_lp, _ = stpm.discrete_minimum_time(p, x0, 7.0, h=h)
    assert res.time <= t_lp + 1e-9 and t_lp - res.time <= 5 * h


def test_minimum_time_cached_and_errors():
    t1 = stpm.minimum_time("ti", (0.0, 0.0, -1.0), 1.0)
    assert math.isfinite(t1) and stpm.minimum_time("ti", (0.0, 0.0, -1.0), 1.0) == t1
    with pytest.raises(ValueError, match="system"):
        stpm.minimum_time("quad", (0, 0), 1.0)
    with pytest.raises(ValueError, match="x0"):
        stpm.solve("ti", (0.0, 0.0), 1.0)


def test_asymmetric_x0_limits_are_honoured_and_validated():
    """``x0_limits`` (lo, hi) replaces ±x̂_0: the dense trajectory stays inside, a tighter
    upper limit costs time, and limits outside ±x̂_0 or reversed are refused by name."""
    p = abstract_preset("two_mass", "continuous")
    x0 = stpm.steady_state("two_mass", p, 0.0)
    free = stpm.solve(p, x0, 5.0)
    tight = stpm.solve(p, x0, 5.0, x0_limits=(-p.x0_max, 0.8 * p.x0_max))
    assert free.feasible and tight.feasible
    assert tight.x[:, 0].max() <= 0.8 * p.x0_max + 1e-9
    assert free.x[:, 0].max() > 0.8 * p.x0_max
    assert tight.time > free.time
    for bad in ((-p.x0_max, 1.1 * p.x0_max), (1.0, -1.0), (math.nan, 1.0)):
        with pytest.raises(ValueError, match="x0_limits"):
            stpm.solve(p, x0, 5.0, x0_limits=bad)
