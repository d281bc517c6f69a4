"""TwoMassTorsion drive controllers (baselines/torsion.py): SQTOC → CS/FS-MPC torque, PI load speed.

Figures and tolerances (and why):

* T_s step 0 → 7 N m (the env's "step", Fig 10.5), band = the env's max(2 % · 7, 0.1) = 0.14 N m.
  Time-to-target against two STPM figures of the abstract two-mass system (10.12)–(10.13)
  with the actuation's û: the exact-arrival minimum time t_min (``stpm.minimum_time``:
  5.90 ms continuous, 5.84 ms finite) and the time at which that optimal trajectory itself
  enters the band for good (5.18 / 5.15 ms). Band entry can come before exact arrival, so the
  test asks t_target ≤ 1.1 t_min and |t_target / t_band(STPM) − 1| ≤ 0.1.
  Measured: continuous 5.21 ms (0.883 t_min, 1.006 t_band), finite 5.13 ms (0.878, 0.996).
* Overshoot of T_s: measured 0.11 % (continuous) and 0.15 % (finite); asserted < 1 %. (Fig 10.5
  shows a larger one, which the thesis puts down to the neglected back-emf; here ω_m is only
  ≈ 11 rad/s el. when T_s enters its band.)
* Current limit: continuous (CS-MPC, MTPA, T̂_e = 10.24 N m ⇔ 10 A) within 0.5 %; finite:
  FS-MPC skips candidates predicted beyond 1.05 î, so within 5 % (measured 10.48 A).
* Chattering, after T_s has entered its band for good: sign changes of the SQTOC's u until
  its LQR takes over (|u| > 5 % û counted for continuous, > 50 % û for finite, where the FS
  torque ripple moves the measured T_e around T_e*), ≤ 12 (measured 9 and 6, in the
  terminal cycle before the LQR takes over ≈ 4.3 / 4.6 ms after settling); after that no
  return to the bang-bang stages (measured: none), and for continuous no sign change of
  the LQR's u. T_s peak-to-peak over the last 5 ms ≤ 0.005 N m (measured ≤ 0.0005 N m).
* Random cases (the env's seeds 4, 9 continuous; 4, 6 finite): time-to-target within 5 % of
  the STPM trajectory's band time (measured within 3 %).
* Load-speed PI (Fig 10.8): ω_l 0 → 2π·50 rad/s el., load 0 → 5 N m at 0.2 s, 0.35 s. The
  ω_l overshoot ≤ 5 % (measured 2.0 %); ω_l back within 1 % of its reference at the end;
  the T_s amplitude in 0.8–1.2 f_c (Hann-windowed FFT over 50 ms) in the last 50 ms ≤ 0.01 N m
  and ≤ 0.1 × the one during the start-up's end (0.10–0.15 s): measured 0.0007 vs 0.147 N m
  (continuous), 0.0007 vs 0.137 N m (finite).
"""
import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401
from baselines import stpm
from baselines.torsion import OMEGA_L_REF, TwoMassDriveTuning, TwoMassPISpeed, TwoMassPISpeedTuning, TwoMassSQTOC
from benchmarks.metrics import settling_index
from conftest import fc_amplitude
from qtoc_envs.physics.params import AbstractTwoMassParams

ENV = "qtoc/TwoMassTorsion-v0"
T_S_REF, I_MAX = 7.0, 10.0


def run(env, policy, n: int, seed: int = 0, options=None):
    """Signals after each step (and at t = 0), the policy's per-step decisions and the references."""
    obs, info = env.reset(seed=seed, options=options if options is not None else {"scenario": "step"})
    policy.reset()
    reference = dict(info["reference"])
    band = info["band"]["T_s"]
    names = env.unwrapped.state_names
    xs = [[info["state"][k] for k in names]]
    rec = {"u": [], "T_ref": [], "T_s_ref": [], "stage": []}
    for _ in range(n):
        obs, _, term, trunc, info = env.step(policy.act(obs))
        xs.append([info["state"][k] for k in names])
        rec["stage"].append(policy.last_stage)
        rec["u"].append(policy.last_u)
        rec["T_ref"].append(policy.last_T_ref)
        rec["T_s_ref"].append(getattr(policy, "last_T_s_ref", math.nan))
        assert not term, info.get("tripped")
        if trunc:
            break
    core = env.unwrapped.core
    sig = core.task.signals(np.array(xs), core.params)
    out = {k: np.array(v) for k, v in rec.items()}
    out["reference"] = reference
    out["band"] = band
    return sig, out


def stpm_band_time(abstract: AbstractTwoMassParams, band: float) -> tuple[float, float]:
    """(t_min, time at which the STPM trajectory enters the band for good) from rest to T_s* = 7."""
    res = stpm.solve(abstract, [0.0, 0.0, 0.0, 0.0], T_S_REF)
    assert res.feasible
    k = settling_index(np.abs(res.x[:, 3] - T_S_REF) <= band)
    return res.time, float(res.t[k])


def test_abstract_state_is_the_drive_state():
    """(10.9)–(10.10) at a drive state, and (10.14): uniform acceleration is the abstract steady state."""
    env = gym.make(ENV, actuation="continuous")
    pol = baselines.make("sqtoc", env)
    t = env.unwrapped.core.params
    m, a = t.motor, pol.abstract
    assert a.sigma == pytest.approx(1 + t.J_m / t.J_l, rel=1e-12)
    assert a.k1 == pytest.approx(m.p / (t.J_m * t.omega_c), rel=1e-12)
    # i on the q axis at θ = 0.4: T_e = (3/2)pψ_m i_q
    th, i_q, T_s = 0.4, 6.0, 5.0
    T_e = 1.5 * m.p * m.psi_m * i_q
    # the whole shaft accelerating together: ω̇_m = ω̇_l ⇔ (T_e − T_s)/J_m = T_s/J_l ⇔ T_e = σT_s
    T_s_uniform = T_e / a.sigma
    state = (-math.sin(th) * i_q, math.cos(th) * i_q, 100.0, th, T_s_uniform, 100.0)
    x = pol.abstract_state(state)
    np.testing.assert_allclose(x, [T_e, 0.0, 0.0, T_s_uniform], atol=1e-12)
    x = pol.abstract_state(state[:4] + (T_s, 97.0))
    np.testing.assert_allclose(x, [T_e, a.k1 * (T_e - a.sigma * T_s), 3.0, T_s], atol=1e-12)
    # and from an observation: decode → drive_state → the same x
    obs, _ = env.reset(seed=3)
    o = pol._values(obs)
    x = pol.abstract_state(pol.drive_state(o))
    assert x[3] == pytest.approx(o[pol._index["T_s"]]) and x[2] == pytest.approx(
        o[pol._index["omega_m"]] - o[pol._index["omega_l"]])


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_shaft_torque_step(actuation):
    """Fig 10.5: time-to-target vs the STPM bound, overshoot, current limit, no chattering."""
    env = gym.make(ENV, actuation=actuation)
    pol = baselines.make("sqtoc", env)
    assert isinstance(pol, TwoMassSQTOC)
    h = env.unwrapped.core.h
    sig, rec = run(env, pol, int(round(0.02 / h)))
    band = rec["band"]
    assert band == pytest.approx(max(0.02 * T_S_REF, 0.1))
    T_s = sig["T_s"]
    k = settling_index(np.abs(T_s - T_S_REF) <= band)
    assert k is not None
    t_target = k * h
    t_min, t_band = stpm_band_time(pol.abstract, band)
    assert t_target <= 1.1 * t_min, (t_target, t_min)
    assert abs(t_target / t_band - 1) <= 0.1, (t_target, t_band)
    overshoot = 100 * (T_s.max() - T_S_REF) / T_S_REF
    assert overshoot < 1.0
    tol = 0.005 if actuation == "continuous" else 0.05
    assert sig["i_mag"].max() <= I_MAX * (1 + tol)
    # chattering after T_s entered its band for good: sign changes of the SQTOC's u until
    # the LQR takes over, and no return from the LQR to the bang-bang stages afterwards
    u = rec["u"][k:] / pol.abstract.u_max
    stage = rec["stage"][k:]
    lqr = np.flatnonzero(stage == "lqr")
    assert lqr.size, "the LQR never took over"
    first = lqr[0]
    big = u[:first][np.abs(u[:first]) > (0.05 if actuation == "continuous" else 0.5)]
    assert np.count_nonzero(np.diff(np.sign(big))) <= 12
    assert np.all(stage[first:] == "lqr")
    if actuation == "continuous":          # and the LQR's own u does not flip either
        late = u[first:][np.abs(u[first:]) > 0.05]
        assert np.count_nonzero(np.diff(np.sign(late))) == 0
    assert np.ptp(T_s[-int(0.005 / h):]) <= 0.005
    # T_e* stays inside ±T̂_e; T_e settles at the steady state (10.14) σT_s* (no load), and so
    # does T_e* (finite: within the FS ripple's bias, 0.15 N m)
    assert np.abs(rec["T_ref"]).max() <= pol.T_max + 1e-12
    last = int(0.005 / h)
    assert np.mean(sig["T_e"][-last:]) == pytest.approx(pol.abstract.sigma * T_S_REF, abs=0.05)
    assert np.mean(rec["T_ref"][-last:]) == pytest.approx(pol.abstract.sigma * T_S_REF,
                                                          abs=0.05 if actuation == "continuous" else 0.15)


@pytest.mark.parametrize("actuation, seed", [("continuous", 4), ("continuous", 9), ("finite", 4), ("finite", 6)])
def test_random_steps(actuation, seed):
    """The env's random cases the drive-specific measures address (module docstring of
    baselines/torsion.py): a 0.16 N m step (seed 4: FS dead zone → sigma-delta), −2.98 N m
    (seed 9: LQR ellipsoid scale) and −2.19 N m (finite seed 6: LQR hysteresis): the band
    time of the STPM trajectory within 5 %."""
    env = gym.make(ENV, actuation=actuation, episode_time=10.0)
    pol = baselines.make("sqtoc", env)
    h = env.unwrapped.core.h
    sig, rec = run(env, pol, int(round(0.015 / h)), seed=seed, options={})
    ref = rec["reference"]["T_s"]
    band = rec["band"]
    k = settling_index(np.abs(sig["T_s"] - ref) <= band)
    res = stpm.solve(pol.abstract, [0.0, 0.0, 0.0, 0.0], ref)
    t_band = res.t[settling_index(np.abs(res.x[:, 3] - ref) <= band)]
    assert k is not None and abs(k * h / t_band - 1) <= 0.05, (k * h if k else None, t_band)
    assert np.all(rec["stage"][np.flatnonzero(rec["stage"] == "lqr")[0]:] == "lqr")


def test_delay_compensation_step():
    """delay = 1: the same step, at most a couple of periods later."""
    env = gym.make(ENV, actuation="continuous", delay=1)
    pol = baselines.make("sqtoc", env)
    h = env.unwrapped.core.h
    sig, _ = run(env, pol, int(round(0.012 / h)))
    k = settling_index(np.abs(sig["T_s"] - T_S_REF) <= 0.14)
    t_min, t_band = stpm_band_time(pol.abstract, 0.14)
    assert k is not None and abs(k * h / t_band - 1) <= 0.1
    assert sig["i_mag"].max() <= I_MAX * 1.005


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_load_speed_pi(actuation):
    """Fig 10.8: ω_l 0 → 2π·50 rad/s el. and a 5 N m load impact, no sustained f_c oscillation."""
    T_end, t_load = 0.35, 0.2
    env = gym.make(ENV, actuation=actuation, load_step=(t_load, 5.0), episode_time=10.0)
    pol = baselines.make("pi_sqtoc", env)
    assert isinstance(pol, TwoMassPISpeed) and pol.omega_l_ref == OMEGA_L_REF
    h = env.unwrapped.core.h
    sig, rec = run(env, pol, int(round(T_end / h)))
    w_l, T_s = sig["omega_l"], sig["T_s"]
    assert w_l[:int(t_load / h)].max() <= 1.05 * OMEGA_L_REF
    assert abs(w_l[-1] - OMEGA_L_REF) <= 0.01 * OMEGA_L_REF
    # the PI's T_s* stays where the accelerating steady state keeps T_e within 0.95 T̂_e
    lo, hi = pol.shaft_limits(0.0)
    assert rec["T_s_ref"][:int(t_load / h)].max() <= hi + 1e-12 and rec["T_s_ref"].min() >= lo - 1e-12
    tol = 0.005 if actuation == "continuous" else 0.05
    assert sig["i_mag"].max() <= I_MAX * (1 + tol)
    transient = fc_amplitude(T_s, h, 0.10, 0.15)
    last = fc_amplitude(T_s, h, T_end - 0.05, T_end)
    assert last <= 0.01 and last <= 0.1 * transient, (last, transient)


def test_pi_reference_argument_and_reset():
    env = gym.make(ENV, actuation="continuous", episode_time=10.0)
    pol = baselines.make("pi_sqtoc", env, omega_l_ref=-100.0)
    h = env.unwrapped.core.h
    a, _ = run(env, pol, int(round(0.01 / h)))
    assert a["omega_l"][-1] < -5.0                 # heads for the negative reference
    b, _ = run(env, pol, int(round(0.01 / h)))    # reset() clears the PI integrator
    np.testing.assert_array_equal(a["omega_l"], b["omega_l"])
    pol.set_reference(50.0)
    assert pol.omega_l_ref == 50.0


def test_bad_arguments():
    env = gym.make(ENV, actuation="continuous")
    with pytest.raises(ValueError, match="omega_l_ref"):
        baselines.make("pi_sqtoc", env, omega_l_ref=math.nan)
    with pytest.raises(ValueError, match="pi_margin"):
        baselines.make("pi_sqtoc", env, tuning=TwoMassPISpeedTuning(pi_margin=1.5))
    with pytest.raises(ValueError, match="lqr_scale"):
        baselines.make("sqtoc", env, tuning=TwoMassDriveTuning(lqr_scale=0.0))
    with pytest.raises(ValueError, match="lqr_cap"):
        baselines.make("sqtoc", env, tuning=TwoMassDriveTuning(lqr_cap=math.inf))
    with pytest.raises(ValueError, match="lqr_exit"):
        baselines.make("sqtoc", env, tuning=TwoMassDriveTuning(lqr_exit=-1.0))
    with pytest.raises(TypeError, match="omega_l_ref"):
        baselines.make("sqtoc", env, omega_l_ref=1.0)
    # a bool was taken as 1 rad/s, a string was a ValueError: the reference is checked as the envs' numbers
    for bad in (True, "100"):
        with pytest.raises(TypeError, match=r"^omega_l_ref: expected a real number"):
            baselines.make("pi_sqtoc", env, omega_l_ref=bad)
    baselines.make("pi_sqtoc", env, omega_l_ref=np.float32(100.0)).set_reference(np.int64(50))
    pmsm = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    with pytest.raises(ValueError, match="two-mass"):
        TwoMassSQTOC(pmsm)
    assert "pi_sqtoc" not in baselines.available(pmsm)
