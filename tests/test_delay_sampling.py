"""Every thesis controller with the env's one-sample delay and with another sampling period.

The measure is the benchmark's own: ``benchmarks.episode.run_case`` on the thesis step
scenario (the task's episode time, at the env's own h), ``t_target`` and ``settled`` of
``benchmarks.metrics``.

* ``delay=1``: the step within 1.05 × the controller's ``delay=0`` t_target plus one sample
  (the policies compensate the delay, §3.2.2: they predict one sample ahead under the action
  they committed before, knowing the delay from ``EnvModel.delay``).
* ``sampling_time`` halved and doubled: the step settles (its band entered and held to the
  end of the episode).

The default run takes the envs with short episodes (full observation); the whole sweep, every
env × actuation × controller × observation mode, is ``slow`` (``pytest -m slow``).
Known exceptions are strict xfails with their reason.
"""
from __future__ import annotations

import functools
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import linprog

import baselines
import qtoc_envs
from benchmarks.episode import run_case
from benchmarks.scenarios import cases
from qtoc_envs.core import default_sampling_time

DELAY_FACTOR = 1.05

#: (env short name, actuation, observation, policy, setting) that cannot meet the criterion.
KNOWN = {
    ("PMSMTorque", "finite", "full", "fs_mpc_current", "delay"):
        "the 12-sample step (0.369 ms, the certified bound) becomes 14 samples (0.430 ms > 0.418 ms): "
        "the delayed loop applies the delay-0 switching sequence one sample late, after the pending v_0 "
        "of the first period has lost 0.12 N m to the back-emf; the (3.15) cost's v_2/v_3 alternation "
        "(i_d held near 0) gains 0.778 N m per sample where 0.787 are needed, and lands at 9.217 N m, "
        "0.105 N m short of the band edge, at sample 13 (a two-step horizon of (3.15) takes 14 too); "
        "the torque FS-MPC (fs_mpc) reaches 9.441 N m there",
    ("PMSMTorque", "finite", "measured", "fs_mpc_current", "delay"):
        "as with the full observation (the same 12 → 14 samples on the EKF)",
    ("IMFlux", "finite", "measured", "fs_mpc", "delay"):
        "on the App. B flux observer: 49.93 ms against 1.05 × 46.67 + h = 49.04 ms (with the full "
        "observation 47.10 against 47.07 ms). The flux is in its band from 43.6 ms either way; the "
        "T_e band (±0.2 N m about 0) decides: while i_d falls from î the FS-MPC's T_e ripple is "
        "±0.35 N m, and with the delay on the observer's ψ̂ the loop chatters between active vectors "
        "(zero vectors 0–6 % of 45–49 ms, against 15–34 % without the delay) with T_e down to −0.50 "
        "N m until 49.9 ms. When that ripple ends is chaotic: with v_dc = 564–566 V the step's t_target "
        "is 46.7–52.9 ms (measured, delay 0), and the delay adds −1.2 … +5.1 ms on the observer "
        "(2 of those 5 miss) against +0.03 … +0.31 ms with the full observation",
    ("AbstractTwoMass", "finite", "full", "sqtoc", "2h"):
        "proven (test_abstract_two_mass_finite_2h_cannot_hold_its_band): at 2h the finite steps move "
        "x_0 by δ = 2hû/τ_0 = 1.84 N m, so from rest |x_0| ≤ x̂_0 = 10.24 leaves the levels up to 5δ = 9.18 "
        "(6δ = 11.02) below x_0^ss = σx_3* = 9.59; there x_3 can only pass through its band, and no "
        "admissible input sequence keeps it inside for more than 118 samples (7.25 ms, LP relaxation)",
}


def _steps():
    out = []
    for env_id in qtoc_envs.ENV_IDS:
        short = env_id.split("/")[1].split("-")[0]
        for case in cases("thesis", [env_id]):
            if case.scenario != "step":
                continue
            for observation in ("full", "measured"):
                if observation == "measured" and qtoc_envs.TASKS[env_id].is_abstract:
                    continue
                env = gym.make(env_id, actuation=case.actuation, observation=observation)
                names = [n for n in baselines.available(env, benchmark=True) if n not in ("zero", "random")]
                env.close()
                out += [(short, case, observation, name) for name in names]
    return out


STEPS = _steps()
#: the default run: full observation on the envs with short episodes (≤ 3255 steps)
FAST_ENVS = ("PMSMTorque", "TwoMassTorsion", "AbstractTwoMass", "IMFlux")


@functools.lru_cache(maxsize=None)
def _row(case, observation: str, policy: str, delay: int = 0, h_factor: float = 1.0) -> dict:
    kw = {}
    if delay:
        kw["delay"] = delay
    if h_factor != 1.0:
        h0 = default_sampling_time(case.actuation)
        kw["sampling_time"] = h0 * h_factor
    with warnings.catch_warnings():
        warnings.simplefilter("error")                   # no voltage warning at these settings
        row = run_case(case, policy, observation, None, kw)
    assert row["status"] == "ok", row.get("error")
    return row


def _params(setting: str):
    """Every step case for ``setting``; outside the default subset (:data:`FAST_ENVS`, full
    observation) slow-marked; the known exceptions strict xfails."""
    out = []
    for short, case, observation, name in STEPS:
        marks = [] if short in FAST_ENVS and observation == "full" else [pytest.mark.slow]
        reason = KNOWN.get((short, case.actuation, observation, name, setting))
        if reason is not None:
            marks.append(pytest.mark.xfail(strict=True, reason=reason))
        out.append(pytest.param(case, observation, name, marks=marks,
                                id=f"{short}-{case.actuation}-{observation}-{name}"))
    return out


def _check_delay(case, observation, name):
    r0 = _row(case, observation, name)
    r1 = _row(case, observation, name, delay=1)
    assert r0["settled"], f"delay=0 does not settle: {r0['t_target']}"
    limit = DELAY_FACTOR * r0["t_target"] + r0["h"]
    assert r1["settled"] and r1["t_target"] <= limit * (1 + 1e-12), \
        (f"delay=1: t_target {r1['t_target'] * 1e3:.4g} ms > 1.05 × {r0['t_target'] * 1e3:.4g} ms + h "
         f"= {limit * 1e3:.4g} ms")


def _check_settles(case, observation, name, factor):
    r = _row(case, observation, name, h_factor=factor)
    assert r["settled"] and math.isfinite(r["t_target"]), f"h × {factor}: never held its band"


@pytest.mark.parametrize("case,observation,name", _params("delay"))
def test_delay_compensated(case, observation, name):
    _check_delay(case, observation, name)


@pytest.mark.parametrize("case,observation,name", _params("h/2"))
def test_settles_at_half_h(case, observation, name):
    _check_settles(case, observation, name, 0.5)


@pytest.mark.parametrize("case,observation,name", _params("2h"))
def test_settles_at_double_h(case, observation, name):
    _check_settles(case, observation, name, 2.0)


def test_the_sweep_covers_every_thesis_controller():
    """Every env × actuation with thesis controllers is in the sweep, in both observation
    modes for the drives."""
    combos = {(s, c.actuation, o) for s, c, o, _ in STEPS}
    for env_id in qtoc_envs.ENV_IDS:
        short = env_id.split("/")[1].split("-")[0]
        modes = ("full",) if qtoc_envs.TASKS[env_id].is_abstract else ("full", "measured")
        for act in ("finite", "continuous"):
            for obs in modes:
                assert (short, act, obs) in combos, (short, act, obs)


def test_policies_read_the_delay_from_the_env_model():
    """The delay reaches a policy through the env's public model description."""
    env = gym.make("qtoc/AbstractTwoMass-v0", delay=1)
    assert env.unwrapped.delay == 1
    assert baselines.EnvModel.of(env).delay == 1
    assert baselines.EnvModel.of(gym.make("qtoc/AbstractTwoMass-v0")).delay == 0


# ----------------------------------------------------------------------------- AbstractTwoMass at 2h
def _two_mass_zoh(p, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Φ(h), Γ(h) of (10.11) (d = 0) by the matrix exponential, u in abstract units."""
    a = np.zeros((5, 5))
    a[1, 2], a[2, 1], a[3, 2] = -p.omega_c, p.omega_c, 1.0 / p.tau3
    a[0, 4], a[1, 4] = 1.0 / p.tau0, p.k_u
    m = expm(a * h)
    return m[:4, :4], m[:4, 4]


def _band_hold_lp(phi, gam, p, top: float, ref: float, band: float, n: int) -> bool:
    """Whether some input sequence u ∈ [−û, û] keeps |x_3 − ref| ≤ band at n + 1 consecutive
    samples with |x_0| ≤ top at each of them, from any start state on the invariant
    x_1 = k_1(x_0 − σx_3): an LP feasibility problem on the ZOH model (variables u_0 … u_{n−1}
    /û, x_0, x_2, x_3 at the first sample)."""
    nv = n + 3
    f = np.zeros((4, nv))                       # x[k] = f @ v (the start state is a variable)
    f[0, n], f[1, n], f[1, n + 2], f[2, n + 1], f[3, n + 2] = 1.0, p.k1, -p.k1 * p.sigma, 1.0, 1.0
    rows, rhs = [], []
    for k in range(n + 1):
        rows += [f[3], -f[3], f[0], -f[0]]
        rhs += [ref + band, -(ref - band), top, top]
        if k < n:
            f = phi @ f
            f[:, k] += gam * p.u_max
    res = linprog(np.zeros(nv), A_ub=np.array(rows), b_ub=np.array(rhs),
                  bounds=[(-1.0, 1.0)] * n + [(None, None)] * 3, method="highs")
    assert res.status in (0, 2), res.message    # 0 feasible, 2 infeasible
    return res.status == 0


def test_abstract_two_mass_finite_2h_cannot_hold_its_band():
    """The proof behind the AbstractTwoMass finite 2h exception of :data:`KNOWN`.

    (i) x_0 obeys ẋ_0 = u/τ_0 with no coupling (the ZOH model's first row is e_0ᵀ, and the env's
    own step agrees with the model), so finite steps keep x_0 on the lattice x_0[0] + δℤ,
    δ = hû/τ_0 = 1.84 N m at 2h: from rest the admissible levels are |x_0| ≤ 5δ = 9.18 N m
    (6δ = 11.02 > x̂_0 = 10.24). (ii) With x_0 ≤ 5δ and x_3 ≥ x_3* − band, the invariant gives
    ẍ_3 = (ω_c²/σ)(x_0 − σx_3) < 0 throughout the band: x_3 can pass through it, never stay.
    The LP relaxation (continuous u, x_0 within ±5δ at every sample, any start state) bounds
    the longest stay: at most 118 samples (7.25 ms, bisection of this LP); none holds it for 120
    samples. (Only a transit timed to end the episode inside the band could meet the metric's
    "settled"; a rest in the band is impossible.)"""
    h = 2.0 * default_sampling_time("finite")
    env = gym.make("qtoc/AbstractTwoMass-v0", sampling_time=h, max_episode_steps=10**6)
    p = env.unwrapped.core.params
    _, info = env.reset(options={"scenario": "step"})
    ref, band = info["reference"]["x3"], info["band"]["x3"]
    phi, gam = _two_mass_zoh(p, h)
    assert np.array_equal(phi[0], [1.0, 0.0, 0.0, 0.0]) and gam[0] == pytest.approx(h / p.tau0, rel=1e-12)
    delta = h * p.u_max / p.tau0
    # the env's trajectory under random finite actions: the ZOH model's step, x_0 on the lattice
    rng = np.random.default_rng(0)
    x = np.zeros(4)
    for a in rng.integers(0, 3, 300):
        _, _, _, _, info = env.step(int(a))
        x = phi @ x + gam * (int(a) - 1) * p.u_max
        got = np.array([info["state"][n] for n in ("x0", "x1", "x2", "x3")])
        assert got == pytest.approx(x, rel=1e-6, abs=1e-6 * np.abs(x).max())
        assert abs(got[0] / delta - round(got[0] / delta)) < 1e-9
    top = math.floor(p.x0_max / delta) * delta
    assert top == pytest.approx(5 * delta) and 6 * delta > p.x0_max
    assert p.sigma * (ref - band) > top          # ẍ_3 < 0 everywhere in the band
    assert _band_hold_lp(phi, gam, p, top, ref, band, 100)          # the LP is not vacuous
    assert not _band_hold_lp(phi, gam, p, top, ref, band, 119)
