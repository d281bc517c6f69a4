"""Abstract two-mass SQTOC (§10.3): Γ_23 against backward simulation, and the closed loop on
qtoc/AbstractTwoMass-v0 (continuous actuation) against the STPM over seeded random resets."""
import numpy as np
import pytest

import qtoc_envs  # noqa: F401
from baselines import stpm
from baselines.two_mass import TwoMassModel
from qtoc_envs.physics.params import abstract_preset
from test_ti_sqtoc import sqtoc_vs_stpm


@pytest.mark.parametrize("x3_ref,d", [(-3.685, 0.0), (5.0, 1.0), (2.0, -2.0)])
def test_gamma23_matches_backward_simulation(x3_ref, d):
    """Γ^± (10.24)–(10.28) corrected: backward from x^ss with ∓û until x_0 = ±x̂_0, then u = 0."""
    p = abstract_preset("two_mass", "continuous")
    m = TwoMassModel(p, p.u_max, 46e-6)
    g = m.targets(x3_ref, d)
    xss = stpm.steady_state("two_mass", p, x3_ref, d)
    for lim in (p.x0_max, -p.x0_max):
        u = -np.sign(lim) * p.u_max
        t1 = abs(lim - xss[0]) * p.tau0 / p.u_max
        arc = stpm.two_mass_response(xss, u, -np.linspace(0, t1, 9)[1:], d, p)
        assert arc[-1, 0] == pytest.approx(lim)
        hold = stpm.two_mass_response(arc[-1], 0.0, -np.linspace(0, 4e-3, 9)[1:], d, p)
        for x in np.vstack([arc, hold]):
            assert x[3] == pytest.approx(m.gamma23(x[2], g), abs=1e-9)


def test_expansion_sign_10_22():
    """(10.22) corrected: at rest below the reference the expansion raises T_s (u_e = +û)."""
    p = abstract_preset("two_mass", "continuous")
    m = TwoMassModel(p, p.u_max, 46e-6)
    g = m.targets(7.0, 0.0)
    x = stpm.steady_state("two_mass", p, 0.0)
    assert -np.sign(m.side(x, g)) > 0
    u, stage = m.control(x, g)
    assert stage == "expand" and u == pytest.approx(p.u_max)


def test_sqtoc_within_3_percent_of_stpm_continuous():
    ratios, changes = sqtoc_vs_stpm("qtoc/AbstractTwoMass-v0", "continuous", range(26), 3)
    assert len(ratios) >= 20
    assert max(abs(r - 1) for r in ratios) <= 0.03, ratios
    assert max(changes) <= 12, changes


def test_lattice_limits_reach_the_last_levels_inside_x0_max():
    """Finite steps move x_0 by δ = hû/τ_0: the limits are the extreme lattice levels x_0 + jδ
    inside ±x̂_0, and both are reachable (a step onto either is allowed, one beyond is not)."""
    p = abstract_preset("two_mass", "finite")
    h = 30.725e-6
    m = TwoMassModel(p, p.u_max, h)
    dl = h * p.u_max / p.tau0
    for x0 in np.random.default_rng(3).uniform(-p.x0_max, p.x0_max, 200):
        lo, hi = m.lattice_limits(x0)
        j_lo, j_hi = (lo - x0) / dl, (hi - x0) / dl
        assert j_lo == pytest.approx(round(j_lo), abs=1e-6) and j_hi == pytest.approx(round(j_hi), abs=1e-6)
        assert -p.x0_max - 1e-6 <= lo and hi <= p.x0_max + 1e-6
        assert lo - dl < -p.x0_max and hi + dl > p.x0_max
        lvl_lo, lvl_hi = x0 + round(j_lo) * dl, x0 + round(j_hi) * dl
        assert lo <= lvl_lo and lvl_hi <= hi            # the extreme levels count as inside


def test_scalar_response_matches_stpm():
    """The decision's scalar S(t, x, u) is the exact response of baselines.stpm (10.16)–(10.20)."""
    p = abstract_preset("two_mass", "finite")
    m = TwoMassModel(p, p.u_max, 30.725e-6)
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.uniform(-1, 1, 4) * np.array([10, 50, 30, 7])
        u, t, d = rng.uniform(-p.u_max, p.u_max), rng.uniform(0, 5e-3), rng.uniform(-3, 3)
        np.testing.assert_allclose(m.response(x, u, t, d), stpm.two_mass_response(x, u, t, d, p),
                                   rtol=1e-12, atol=1e-10)
