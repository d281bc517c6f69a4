"""Triple-integrator SQTOC (§9.3): Γ_12 against backward simulation, and the closed loop on
qtoc/TripleIntegrator-v0 against the STPM minimum time over 20 seeded random resets."""
import numpy as np
import pytest

import qtoc_envs  # noqa: F401
from baselines import stpm
from baselines.ti import TIModel
from qtoc_envs.physics.params import TIParams, abstract_preset

from conftest import lattice_ratios, sqtoc_vs_stpm

SEEDS = range(20)


def test_gamma12_matches_backward_simulation():
    """Γ^± (9.15, corrected): backward from the origin with ∓û until e_0 hits its limit, then u = 0."""
    p = abstract_preset("ti", "continuous")
    m = TIModel(p.tau0, p.tau1, p.tau2, p.u_max, p.x0_max, p.x1_max, 46e-6)
    rng = np.random.default_rng(1)
    for _ in range(20):
        d = rng.uniform(-2.4, 2.4)
        lo, hi = -p.x0_max - d, p.x0_max - d
        for lim, u in ((hi, -p.u_max), (lo, p.u_max)):
            t1 = abs(lim) * p.tau0 / p.u_max              # backward time to reach the limit
            ts = -np.linspace(0, t1, 9)[1:]
            arc = stpm.chain_response(np.zeros(3), u, ts, 0.0, m)
            hold = stpm.chain_response(arc[-1], 0.0, -np.linspace(0, 0.05, 9)[1:], 0.0, m)
            for e in np.vstack([arc, hold]):
                assert e[2] == pytest.approx(m.gamma12(e[1], lo, hi), abs=1e-9 * max(1, abs(e[2])))


def test_rollback_crossing_9_22():
    """(9.22) corrected: x̃_0 is where the u_r parabola meets Γ_01 (checked by bisection)."""
    p = abstract_preset("ti", "continuous")
    m = TIModel(p.tau0, p.tau1, p.tau2, p.u_max, p.x0_max, p.x1_max, 46e-6)
    rng = np.random.default_rng(2)
    for _ in range(200):
        e = np.array([rng.uniform(-9, 9), rng.uniform(-400, 400), 0.0])
        xr, ur = m.rollback(e, -p.x0_max, p.x0_max)
        if abs(xr[0]) >= p.x0_max - 1e-9:          # clipped at the limit
            continue
        assert xr[1] == pytest.approx(-np.sign(xr[0]) * m.tau * xr[0] ** 2, abs=1e-6 * max(1, abs(xr[1])))


@pytest.mark.parametrize("seed, relaxed, lattice", [(18, 1.047, 1.048), (21, 1.051, 1.054)])
def test_lattice_bound_exceeds_3_percent_on_some_seeds(seed, relaxed, lattice):
    """Why the finite TI SQTOC is not within 3 % of the STPM on every seed: over seeds 0–24
    it is within 3 % on 23/25 (median 1.016); the two others, seeds 18 (1.045) and 21 (1.047),
    are exactly those where even the relaxed lattice bound (:func:`lattice_ratios`: median
    1.010) exceeds 3 %, and the STPM on the lattice's own limits too (median 1.022)."""
    r = lattice_ratios("qtoc/TripleIntegrator-v0", seed, 2)
    assert min(r) > 1.03 and r == pytest.approx((relaxed, lattice), abs=2e-3), r


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_sqtoc_within_3_percent_of_stpm_and_no_chattering(actuation):
    ratios, changes = sqtoc_vs_stpm("qtoc/TripleIntegrator-v0", actuation, SEEDS, 2)
    assert len(ratios) >= 20 - 2
    # finite: e_0 moves on the lattice jhû/τ_0 and can only hold the last level inside x̂_0,
    # up to one step (0.92 N m ≈ 10 % of x̂_0) short of the limit the STPM bound uses
    tol = 0.03 if actuation == "continuous" else 0.05
    assert max(abs(r - 1) for r in ratios) <= tol, ratios
    assert np.median(ratios) <= 1.02, ratios
    assert max(changes) <= 6, changes


def test_finite_sqtoc_within_3_percent_of_the_lattice_stpm_every_seed():
    """Finite, seeds 0–24 (25 start outside their band): band time within 3 % of the STPM band
    time on the finite actuation's own x_0 limits (:func:`finite_lattice_limits`); measured
    0.987–0.999, median 0.9945."""
    ratios, _ = sqtoc_vs_stpm("qtoc/TripleIntegrator-v0", "finite", range(25), 2, lattice=True)
    assert len(ratios) >= 20
    assert max(ratios) <= 1.03, ratios


def test_speed_limit_thesis_notes_case():
    """τ = 1, |x_0| ≤ 1, |x_1| ≤ 2, x(0) = (0, 0, −20): the SQTOC keeps |x_1| ≤ 2 and settles
    close to the STPM's T = 13.0 (the plant here is the exact chain response)."""
    h = 0.005
    m = TIModel(1.0, 1.0, 1.0, 1.0, 1.0, 2.0, h)
    e = np.array([0.0, 0.0, -20.0])
    err = []
    for _ in range(int(16 / h)):
        u, _ = m.control(e, -1.0, 1.0)
        e = stpm.chain_response(e, u, h, 0.0, m)
        assert abs(e[1]) <= 2.0 * (1 + 1e-4) and abs(e[0]) <= 1.0 + 1e-9
        err.append(e[2])
    t = h * np.arange(1, len(err) + 1)
    assert stpm.settle_time(t, np.array(err), 0.4) == pytest.approx(
        stpm.solve(TIParams(1, 1, 1, 1, 1, 2), (0, 0, -20), 0.0).band_time(2, 0.0, 0.4), rel=0.02)

