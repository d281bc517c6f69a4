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
        "the 12-sample step (0.369 ms, the least time within |i| ≤ 10 A) becomes 14 samples (0.430 ms > 0.418 ms). "
        "The compensation is exact (test_current_fs_mpc_delayed_is_its_delay0_loop_from_x1): the delayed "
        "loop is the delay-0 loop started from x[1], the state after the pending v_0 of the first period, "
        "which has lost 0.12 N m to the back-emf; from there (3.15) itself takes 13 samples: its v_2/v_3 "
        "alternation (i_d held near 0) lands at 9.217 N m, 0.105 N m short of the band edge, at sample 13 "
        "(a two-step horizon of (3.15) takes 14 too), where the torque FS-MPC (fs_mpc) reaches 9.441 N m",
    ("PMSMTorque", "finite", "measured", "fs_mpc_current", "delay"):
        "as with the full observation: on the EKF the same 12 → 14 samples, and the delayed loop's switching "
        "sequence is again the delay-0 loop's from x[1] (13 samples there)",
    ("AbstractTwoMass", "finite", "full", "sqtoc", "2h"):
        "proven (test_abstract_two_mass_finite_2h_cannot_hold_its_band): at 2h the finite steps move "
        "x_0 by δ = 2hû/τ_0 = 1.84 N m, so from rest |x_0| ≤ x̂_0 = 10.24 leaves the levels up to 5δ = 9.18 "
        "(6δ = 11.02) below x_0^ss = σx_3* = 9.59; there x_3 can only pass through its band, and no "
        "admissible input sequence (the abstract systems tolerate no excess over x̂_0 beyond rounding, "
        "benchmarks.admissibility) keeps it inside for more than 118 samples (7.25 ms, LP relaxation)",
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


# ----------------------------------------------------------------------------- what the delay costs
def _step_case(env_id: str, actuation: str):
    return next(c for c in cases("thesis", [env_id]) if c.scenario == "step" and c.actuation == actuation)


def _one_sample_late(observation: str, v_dc: float) -> tuple[float, float, float]:
    """(delay-0 t_target, delay-1 t_target, h) [s] of the IMFlux finite ``fs_mpc`` step at v_dc [V]."""
    case = _step_case("qtoc/IMFlux-v0", "finite")
    rows = []
    for delay in (0, 1):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            rows.append(run_case(case, "fs_mpc", observation, None, {"v_dc": v_dc, "delay": delay}))
        assert rows[-1]["status"] == "ok", rows[-1].get("error")
        assert rows[-1]["settled"]
    return rows[0]["t_target"], rows[1]["t_target"], rows[0]["h"]


@pytest.mark.parametrize("v_dc", [pytest.param(565.0, id="565V"),
                                  *(pytest.param(v, id=f"{v:g}V", marks=pytest.mark.slow)
                                    for v in (564.0, 564.5, 565.5, 566.0))])
def test_im_flux_measured_fs_mpc_delay_costs_one_sample(v_dc):
    """On the App. B observer the delayed IMFlux FS-MPC step is its delay-0 step one sample later
    (46.702 against 46.671 ms at 565 V; over v_dc = 564 … 566 V, where the delay-0 t_target itself
    spans 46.7–52.9 ms, the delay added −1.2 … +5.1 ms while the compensation advanced the observer's
    flux by the plant model's RK4 step instead of the observer's own step)."""
    t0, t1, h = _one_sample_late("measured", v_dc)
    assert t1 == pytest.approx(t0 + h, rel=0, abs=1e-3 * h)


def test_im_compensation_starts_from_the_observers_next_estimate():
    """With the App. B observer the compensated state's flux is the estimate the observer holds at
    the next sample (standstill, IMFlux: the predicted and the encoder's Δθ are both 0, so exactly)."""
    env = gym.make("qtoc/IMFlux-v0", actuation="finite", observation="measured", delay=1)
    pol = baselines.make("fs_mpc", env)
    ahead = []
    own = pol._ahead
    pol._ahead = lambda x, T_l: ahead.append(own(x, T_l)) or ahead[-1]
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    pol.reset()
    held = []
    for _ in range(400):
        action, _ = pol.predict(obs, deterministic=True)
        held.append((pol.observer.psi_alpha, pol.observer.psi_beta))
        obs, *_ = env.step(action)
    assert len(ahead) == len(held) == 400
    assert max(abs(a[2]) + abs(a[3]) for a in ahead) > 0.1            # the flux is building
    for k in range(len(held) - 1):
        assert (ahead[k][2], ahead[k][3]) == held[k + 1], k


def _pmsm_loop(policy: str, delay: int, state: dict | None, n: int) -> tuple[list[int], np.ndarray]:
    """The applied switching states and the plant states of n samples of the PMSMTorque finite step."""
    env = gym.make("qtoc/PMSMTorque-v0", actuation="finite", delay=delay)
    pol = baselines.make(policy, env)
    options = {"scenario": "step"} if state is None else {"scenario": "step", "state": state}
    obs, _ = env.reset(seed=0, options=options)
    pol.reset()
    applied, states = [], []
    for _ in range(n):
        action, _ = pol.predict(obs, deterministic=True)
        obs, _, _, _, info = env.step(action)
        applied.append(int(info["switching_state"]))
        states.append(list(info["state"].values()))
    return applied, np.array(states)


def test_current_fs_mpc_delayed_is_its_delay0_loop_from_x1():
    """The reason behind the PMSMTorque ``fs_mpc_current`` exception of :data:`KNOWN`: the delay
    compensation is exact, the delayed loop applies the pending v_0, then exactly the switching
    sequence the delay-0 loop applies from x[1] (the state after that v_0), and reaches the same
    states one sample later. The extra second sample is (3.15)'s own from x[1] (13 samples there);
    the torque FS-MPC recovers the first period within one sample (12 from x[1], 13 delayed)."""
    env = gym.make("qtoc/PMSMTorque-v0", actuation="finite")
    env.reset(seed=0, options={"scenario": "step"})
    x1 = {k: float(v) for k, v in env.step(0)[4]["state"].items()}
    assert x1["i_beta"] < -0.1                         # the back-emf at ω = 188.5 rad/s under v_0
    n = 30
    seq1, states1 = _pmsm_loop("fs_mpc_current", 1, None, n + 1)
    seq0, states0 = _pmsm_loop("fs_mpc_current", 0, x1, n)
    assert seq1[0] == 0 and seq1[1:] == seq0
    assert states1[0] == pytest.approx(list(x1.values()), rel=1e-12)
    assert states1[1:] == pytest.approx(states0, rel=1e-9, abs=1e-12)
    case = _step_case("qtoc/PMSMTorque-v0", "finite")
    steps = {name: (_row(case, "full", name)["t_target"] / _row(case, "full", name)["h"],
                    _row(case, "full", name, delay=1)["t_target"] / _row(case, "full", name)["h"])
             for name in ("fs_mpc_current", "fs_mpc")}
    assert steps["fs_mpc_current"] == pytest.approx((12, 14))
    assert steps["fs_mpc"] == pytest.approx((12, 13))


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
    (6δ = 11.02 > x̂_0 = 10.24; ``benchmarks.admissibility`` tolerates rounding only on the
    abstract systems, so a run at 6δ is inadmissible). (ii) With x_0 ≤ 5δ and x_3 ≥ x_3* − band, the invariant gives
    ẍ_3 = (ω_c²/σ)(x_0 − σx_3) < 0 throughout the band: x_3 can pass through it, never stay.
    The LP relaxation (continuous u, x_0 within ±5δ at every sample, any start state) bounds
    the longest stay: at most 118 samples (7.25 ms, bisection of this LP); none holds it for 120
    samples. (Only a transit timed to end the episode inside the band could meet the metric's
    "settled"; a rest in the band is impossible.)"""
    h = 2.0 * default_sampling_time("finite")
    env = gym.make("qtoc/AbstractTwoMass-v0", sampling_time=h, episode_time=10.0)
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
    # the admissibility rule tolerates rounding only here, so the level 6δ is inadmissible too
    from benchmarks.admissibility import tolerance
    assert 6 * delta > p.x0_max * (1 + tolerance("finite", "qtoc/AbstractTwoMass-v0") / 100)
    assert p.sigma * (ref - band) > top          # ẍ_3 < 0 everywhere in the band
    assert _band_hold_lp(phi, gam, p, top, ref, band, 100)          # the LP is not vacuous
    assert not _band_hold_lp(phi, gam, p, top, ref, band, 119)
