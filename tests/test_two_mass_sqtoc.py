"""Abstract two-mass SQTOC (§10.3): Γ_23 against backward simulation, and the closed loop on
qtoc/AbstractTwoMass-v0 against the STPM over seeded random resets (both actuations).

Finite actuation (u ∈ {−û, 0, +û}) is within 3 % of the STPM of its own x_0 constraint, the
lattice of levels finite steps reach (``stpm.solve(..., x0_limits=(lo, hi))``), on every seed;
against the STPM with ±x̂_0 it misses exactly where that lattice STPM is itself > 3 % slower.
"""
from functools import lru_cache

import gymnasium as gym
import numpy as np
import pytest

import baselines

import qtoc_envs  # noqa: F401
from baselines import stpm
from baselines.two_mass import TwoMassModel
from qtoc_envs.physics.params import abstract_preset
from conftest import lattice_ratios, sqtoc_vs_stpm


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


FINITE_SEEDS = range(25)


@lru_cache(maxsize=None)
def _finite_vs_stpm() -> tuple[list[float], list[int]]:
    return sqtoc_vs_stpm("qtoc/AbstractTwoMass-v0", "finite", FINITE_SEEDS, 3)


def test_finite_sqtoc_vs_stpm_measured_status():
    """Finite: band time over the STPM's (continuous switching times, |x_0| ≤ x̂_0).
    Measured on seeds 0–24 (24 start outside their band): median 1.0085, 20/24 within 3 %,
    worst 1.059; the four others are the lattice seeds of
    :func:`test_lattice_bound_exceeds_3_percent_on_some_seeds`.  Before the terminal-phase
    fixes of TwoMassModel (finite_near_on_gamma, finite_lqr_moving, finite_exit_window):
    1.017, 14/24, worst 2.18 (second full-torque cycles).  Regression bounds: every run
    settles, median ≤ 1.015, at least 19 within 3 %, worst ≤ 1.1."""
    ratios, _ = _finite_vs_stpm()
    assert len(ratios) >= 20
    assert all(np.isfinite(ratios)), ratios
    assert np.median(ratios) <= 1.015, ratios
    assert sum(abs(r - 1) <= 0.03 for r in ratios) >= 19, ratios
    assert max(ratios) <= 1.1, ratios


@pytest.mark.parametrize("seed, relaxed, lattice", [(5, 1.038, 1.038), (13, 1.046, 1.054),
                                                    (1, 1.015, 1.0375), (3, 1.0145, 1.0505)])
def test_lattice_bound_exceeds_3_percent_on_some_seeds(seed, relaxed, lattice):
    """Why "within 3 % of the STPM on every seed" cannot hold for finite actuation while
    |x_0| ≤ x̂_0 is kept: finite steps move x_0 by δ = hû/τ_0 (≈ 0.9 N m, 9 % of x̂_0), so x_0
    can only hold the lattice levels inside ±x̂_0 (:meth:`TwoMassModel.lattice_limits`).  On
    seeds 5 and 13 even the optimistic relaxation of :func:`lattice_ratios` gives an STPM band
    time more than 3 % above the STPM's with x̂_0; on seeds 1 and 3 the STPM on the lattice's
    own limits does.  These are four of the five seeds (0–24) where the finite SQTOC misses 3 %
    (1.035, 1.050, 1.044, 1.059), and the only ones since TwoMassModel.hold_exit (seed 10's
    1.50 was a controller miss).  Measured on
    seeds 0–24 (24 start outside their band): relaxed median 1.014, 22/24 within 3 %; lattice
    median 1.019, 19/24 (also 21 at 1.036, where the SQTOC's band entry beats the exact-arrival
    trajectory's: 1.003)."""
    r = lattice_ratios("qtoc/AbstractTwoMass-v0", seed, 3)
    assert max(r) > 1.03 and r == pytest.approx((relaxed, lattice), abs=2e-3), r


def test_finite_sqtoc_within_3_percent_of_the_lattice_stpm_every_seed():
    """Finite, on every seed of 0–24 (24 start outside their band): band time within 3 % of
    the STPM band time on the finite actuation's own x_0 limits (lo, hi); measured 0.969–1.008,
    median 0.996 (seeds 25–49: 0.977–1.015).  Below 1 where band entry beats the exact-arrival
    optimum's."""
    ratios, _ = sqtoc_vs_stpm("qtoc/AbstractTwoMass-v0", "finite", FINITE_SEEDS, 3, lattice=True)
    assert len(ratios) >= 20
    assert max(ratios) <= 1.03, ratios


def finite_settled_dither(seeds, steps: int = 650, tail: int = 200):
    """Finite closed loop over the env's whole episode (650 periods = 20 ms); per reset that
    starts outside its band, the settled behaviour over the last ``tail`` periods (6.1 ms):

    * ``levels``: max |x_0 − x_0^ss| / δ (δ = hû/τ_0 the lattice step): ≤ 1 means x_0 only
      visits the two lattice levels that bracket x_0^ss (adjacent-level dither);
    * ``ripple``: peak-to-peak of x_3 − x_3* over the last 100 periods [N m];
    * ``flips``: sign changes of u (±û) per millisecond — the dither rate;
    """
    env = gym.make("qtoc/AbstractTwoMass-v0", actuation="finite")
    core = env.unwrapped.core
    policy = baselines.make("sqtoc", env)
    p, h = core.params, core.h
    dl = h * p.u_max / p.tau0
    out = {}
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        band = info["band"]["x3"]                            # the env's band
        o = core.decode_observation(obs)
        if abs(o["x3"] - o["x3_ref"]) <= band:
            continue
        x0ss = stpm.steady_state("two_mass", p, o["x3_ref"], o["d"])[0]
        policy.reset()
        x0, e3, u = [], [], []
        for _ in range(steps):
            a = int(policy.predict(obs)[0])
            obs, _, term, _, _ = env.step(a)
            o = core.decode_observation(obs)
            assert not term
            x0.append(o["x0"])
            e3.append(o["x3"] - o["x3_ref"])
            u.append(a - 1)
        lev = np.array(u[-tail:])
        nz = lev[lev != 0]
        out[seed] = {"levels": float(np.max(np.abs(np.array(x0[-tail:]) - x0ss)) / dl),
                     "ripple": float(np.ptp(e3[-100:])),
                     "flips": float(np.sum(nz[1:] != nz[:-1])) / (tail * h * 1e3)}
    return out


@lru_cache(maxsize=None)
def _finite_dither():
    return finite_settled_dither(FINITE_SEEDS)


def test_finite_settled_state_is_adjacent_level_dither():
    """No chattering after settling, made precise for finite actuation: x_0^ss is in general
    not a lattice level, so the settled actuation must keep switching. "Settled without
    chattering" here means: over the last 200 periods (6.1 ms) of the 20 ms episode x_0 only
    visits the two lattice levels that bracket x_0^ss (levels ≤ 1.05 δ, so every sign change
    of u is a one-level ±û step, none at full x_0 amplitude) and the x_3 ripple is below
    0.005 N m (5 % of the env's 0.1 N m band floor). The ±û dither rate is inherent (the LQR's
    sigma-delta sets it) and only measured: 0.5–32 sign changes per ms. Measured on seeds
    0–24: levels ≤ 0.98 δ, ripple ≤ 0.0006 N m on all 24 (seeds 0–49: ≤ 1.006 δ, ≤ 0.0016 N m).
    Before the finite LQR ellipsoid was enlarged, seeds 4 and 11 limit-cycled at full
    amplitude (x_0 swinging between its lattice limits, x_3 ripple 0.15 N m)."""
    res = _finite_dither()
    assert len(res) >= 20
    bad = {s: r for s, r in res.items() if r["levels"] > 1.05 or r["ripple"] > 0.005}
    assert not bad, bad


@pytest.mark.parametrize("x3_ref, d, x0_hold", [(-3.0, 0.0, 9.5), (4.0, 1.0, -9.2), (2.0, -2.0, 9.9)])
def test_hold_exit_point_descends_onto_the_steady_state(x3_ref, d, x0_hold):
    """TwoMassModel.hold_exit's P*: from x_0 held at a limit and (x_1, x_2) = P*, the descent
    with sgn(x_0^ss − x_0)û for τ_0|x_0^ss − x_0|/û ends at x^ss (10.14), by the exact
    response of baselines.stpm; and hold_exit starts the descent there."""
    p = abstract_preset("two_mass", "finite")
    h = 30.725e-6
    m = TwoMassModel(p, p.u_max, h)
    g = m.targets(x3_ref, d)
    s = np.sign(g["x0ss"] - x0_hold)
    cy = p.k_u * s * p.u_max / p.omega_c
    phi = p.omega_c * p.tau0 * abs(g["x0ss"] - x0_hold) / p.u_max
    px, py = g["x1ss"] - np.sin(phi) * cy, cy - np.cos(phi) * cy
    x = np.array([x0_hold, px, py, (x0_hold - px / p.k1) / p.sigma])   # x_3 by the invariant
    end = stpm.two_mass_response(x, s * p.u_max, phi / p.omega_c, d, p)
    np.testing.assert_allclose(end, stpm.steady_state("two_mass", p, x3_ref, d), atol=1e-9)
    m.lo, m.hi = (x0_hold, p.x0_max) if s > 0 else (-p.x0_max, x0_hold)
    assert m.hold_exit(tuple(x), g) == (2 if s > 0 else 0) and m.descending == s
