"""PMSM torque (ch. 3–4) and speed (ch. 7) controllers on their envs' thesis scenarios.

Tolerances (and why):

* Current limit |i⃗| ≤ î = 10 A: continuous-set controllers and the FS speed controller
  (which skips candidates predicted beyond î) within 0.05 A (the Euler prediction's
  error); the FS torque/current controllers, which do not know î, within one Euler current
  increment of the largest vector, h(2v_dc/3)/L_d = 1.38 A.
* CS-MPC torque: the 2 % band of T_e* = 10.24 N m is reached within 0.9–1.15 × the time the
  voltage allows, t_v = L_q i_q*/(û_CS − ωψ_m) = 0.44 ms (i_q* = 9.93 A on MTPA, ω = 2π·30);
  the MTPA residual stays ≤ 0.15 A on the way; steady state (second half) |T̄_e − T_e*| and
  peak-to-peak ≤ 5 mN m.
* FS-MPC torque: band within 0.6 ms; then mean within 0.1 N m, peak-to-peak within two FS
  torque increments (3/2)pψ_m h(2v_dc/3)/L_q = 2 × 1.06 N m.
* Speed step 0 → 2π·150 rad/s: settled (|ω − ω*| ≤ 2π·0.1 rad/s to the end) within
  0.98–1.10 × the DI minimum time from τ_0, τ_1 of (7.13) (û of the actuation, x̂_0 = 9.58);
  T_e at its limit in between (mean ≥ T̂_e − 0.05 N m continuous, within 0.3 N m finite);
  T_e back at the load (|T_e| ≤ 0.2 N m, 1 ms mean for FS) within 2 ms of ω settling.
"""
import math

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401
from baselines.predict import mtpa_residual
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import DIParams

from conftest import rollout, settle_index

TORQUE, SPEED = "qtoc/PMSMTorque-v0", "qtoc/PMSMSpeed-v0"
T_REF, W_REF, T_MAX = 10.24, 2 * math.pi * 150, 9.58


def episode(env, policy, options, n=None):
    """Run; returns the plant signals (dict of arrays over the samples after each step) and
    whether it terminated."""
    r = rollout(env, policy, n, options=options)
    return r.signals(env), r.terminated


def fs_current_step(env) -> float:
    m, h = env.unwrapped.params, env.unwrapped.sampling_time
    return h * (2 * m.v_dc / 3) / m.L_d


CASES = [(TORQUE, "finite", "fs_mpc_current"), (TORQUE, "finite", "fs_mpc"), (TORQUE, "continuous", "cs_mpc"),
         (TORQUE, "continuous", "foc"), (SPEED, "finite", "fs_mpc"), (SPEED, "continuous", "sqtoc"),
         (SPEED, "continuous", "pi_cs_mpc")]


@pytest.fixture(scope="module")
def runs():
    """One step episode per case (shared by the tests below)."""
    out = {}
    for env_id, act, name in CASES:
        env = gym.make(env_id, actuation=act)
        out[(env_id, act, name)] = (env,) + episode(env, baselines.make(name, env), {"scenario": "step"})
    return out


@pytest.mark.parametrize("case", CASES, ids=["-".join((c[0][5:-3],) + c[1:]) for c in CASES])
def test_full_step_episode_within_the_current_limit(runs, case):
    env, sig, term = runs[case]
    assert not term and len(sig["i_mag"]) == env.unwrapped.core.max_episode_steps
    tol = fs_current_step(env) if case[0] == TORQUE and case[1] == "finite" else 0.05
    assert np.max(sig["i_mag"]) <= 10.0 + tol


def test_cs_mpc_torque_step_along_mtpa_in_the_voltage_time(runs):
    env, sig, _ = runs[(TORQUE, "continuous", "cs_mpc")]
    m, h = env.unwrapped.params, env.unwrapped.sampling_time
    i_d_ref, i_q_ref = m.mtpa_currents(10.0)
    t_v = m.L_q * i_q_ref / (env.unwrapped.u_max - 2 * math.pi * 30 * m.psi_m)
    k = int(np.argmax(np.abs(sig["T_e"] - T_REF) <= 0.02 * T_REF))
    assert 0.9 * t_v <= (k + 1) * h <= 1.15 * t_v
    e_d = mtpa_residual(sig["i_d"], sig["i_q"], m.psi_m, m.L_d, m.L_q)
    assert np.max(np.abs(e_d[:k + 1])) <= 0.15
    half = len(sig["T_e"]) // 2
    assert abs(np.mean(sig["T_e"][half:]) - T_REF) <= 5e-3 and np.ptp(sig["T_e"][half:]) <= 5e-3
    assert np.max(np.abs(e_d[half:])) <= 5e-3 and np.max(sig["i_mag"]) <= 10.0
    assert sig["i_d"][-1] == pytest.approx(i_d_ref, abs=0.02)


def test_fs_mpc_torque_step_with_bounded_ripple(runs):
    env, sig, _ = runs[(TORQUE, "finite", "fs_mpc")]
    m, h = env.unwrapped.params, env.unwrapped.sampling_time
    k = int(np.argmax(np.abs(sig["T_e"] - T_REF) <= 0.02 * T_REF))
    assert (k + 1) * h <= 0.6e-3
    half = len(sig["T_e"]) // 2
    increment = 1.5 * m.p * m.psi_m * h * (2 * m.v_dc / 3) / m.L_q
    assert abs(np.mean(sig["T_e"][half:]) - T_REF) <= 0.1
    assert np.ptp(sig["T_e"][half:]) <= 2 * increment


def test_fs_mpc_current_tracks_id_zero(runs):
    env, sig, _ = runs[(TORQUE, "finite", "fs_mpc_current")]
    m = env.unwrapped.params
    half = len(sig["i_d"]) // 2
    assert abs(np.mean(sig["i_d"][half:])) <= 0.3
    assert np.mean(sig["i_q"][half:]) == pytest.approx(T_REF / (1.5 * m.p * m.psi_m), abs=0.2)


def test_foc_reaches_the_torque_band(runs):
    env, sig, _ = runs[(TORQUE, "continuous", "foc")]
    h = env.unwrapped.sampling_time
    k = settle_index(np.abs(sig["T_e"] - T_REF) > 0.02 * T_REF)
    assert k is not None and (k + 1) * h <= 2.5e-3


@pytest.mark.parametrize("name,act", [("cs_mpc", "continuous"), ("fs_mpc", "finite")])
def test_delay_compensation(name, act):
    """With delay=1 the compensated controller (3.19) keeps |i⃗| steady in the second half
    (peak-to-peak ≤ 0.01 A CS, ≤ 1.1 A FS) and within the limits above; the same controller
    made for a delay-free env oscillates on the delayed one (peak-to-peak > 0.5 A CS, > 1.5 A FS)."""
    delayed = gym.make(TORQUE, actuation=act, delay=1)
    plain = gym.make(TORQUE, actuation=act)
    sig, term = episode(delayed, baselines.make(name, delayed), {"scenario": "step"})
    bad, _ = episode(delayed, baselines.make(name, plain), {"scenario": "step"})
    half = len(sig["i_mag"]) // 2
    steady, wild = (0.01, 0.5) if act == "continuous" else (1.1, 1.5)
    assert not term and np.ptp(sig["i_mag"][half:]) <= steady < wild < np.ptp(bad["i_mag"][half:])
    assert np.max(sig["i_mag"]) <= 10.0 + (0.05 if act == "continuous" else fs_current_step(delayed))


def _speed_checks(env, sig, finite: bool):
    m, h = env.unwrapped.params, env.unwrapped.sampling_time
    di = DIParams(2 * m.L_q / (3 * m.p * m.psi_m), m.J_m / m.p, env.unwrapped.u_max, T_MAX)
    t_min = di_minimum_time(di, (0.0, 0.0), W_REF)
    k = settle_index(np.abs(sig["omega"] - W_REF) > 2 * math.pi * 0.1)
    assert k is not None and 0.98 <= (k + 1) * h / t_min <= 1.10
    hold = sig["T_e"][int(5e-3 / h):int((t_min - 5e-3) / h)]
    if finite:
        assert abs(np.mean(hold) - T_MAX) <= 0.3
        te = np.convolve(sig["T_e"], np.ones(int(1e-3 / h)) / int(1e-3 / h), mode="same")
    else:
        assert np.mean(hold) >= T_MAX - 0.05 and np.max(sig["T_e"]) <= T_MAX + 0.01
        te = sig["T_e"]
    kt = settle_index(np.abs(te[:-int(1e-3 / h)]) > 0.2)
    assert kt is not None and abs(kt - k) * h <= 2e-3


def test_sqtoc_speed_step_near_the_di_minimum_time(runs):
    env, sig, _ = runs[(SPEED, "continuous", "sqtoc")]
    _speed_checks(env, sig, finite=False)


def test_fs_mpc_speed_step_near_the_di_minimum_time(runs):
    env, sig, _ = runs[(SPEED, "finite", "fs_mpc")]
    _speed_checks(env, sig, finite=True)


def test_sqtoc_speed_step_with_delay():
    env = gym.make(SPEED, actuation="continuous", delay=1)
    sig, term = episode(env, baselines.make("sqtoc", env), {"scenario": "step"})
    assert not term and np.max(sig["i_mag"]) <= 10.05
    _speed_checks(env, sig, finite=False)


def test_pi_speed_reaches_the_reference(runs):
    env, sig, _ = runs[(SPEED, "continuous", "pi_cs_mpc")]
    assert abs(sig["omega"][-1] - W_REF) <= 2 * math.pi * 1.0
    assert np.max(sig["T_e"]) <= T_MAX + 0.01


@pytest.mark.parametrize("name,act", [("sqtoc", "continuous"), ("fs_mpc", "finite")])
def test_load_step_is_rejected_with_the_observed_load(name, act):
    """At ω* = 2π·50, T_l 0 → 5 N m at 5 ms: with T_l in the observation the speed stays
    within 2π·0.1 rad/s and T_e ends at the load (1 ms mean within 0.1 N m)."""
    env = gym.make(SPEED, actuation=act)
    h = env.unwrapped.sampling_time
    sig, term = episode(env, baselines.make(name, env), {"scenario": "load_step"}, int(0.02 / h))
    assert not term
    assert np.max(np.abs(sig["omega"] - 2 * math.pi * 50)) <= 2 * math.pi * 0.1
    assert np.mean(sig["T_e"][-int(1e-3 / h):]) == pytest.approx(5.0, abs=0.1)


def test_registry_names_and_measured_mode():
    fin, cont = gym.make(TORQUE, actuation="finite"), gym.make(SPEED, actuation="continuous")
    assert {"fs_mpc", "fs_mpc_current"} <= set(baselines.available(fin))
    assert {"sqtoc", "pi_cs_mpc"} <= set(baselines.available(cont))
    with pytest.raises(ValueError, match="available") as err:
        baselines.make("cs_mpc", fin)
    assert "fs_mpc_current" in str(err.value)
    # measured mode: declined with a clear error until the EKF adapter (baselines.measured)
    # registers these names; once it does, the policy must act on the measured stream
    measured = gym.make(SPEED, actuation="continuous", observation="measured")
    try:
        policy = baselines.make("pi_cs_mpc", measured)
    except ValueError as err:
        assert "measured" in str(err)
    else:
        obs, _ = measured.reset(seed=0, options={"scenario": "step"})
        assert measured.action_space.contains(policy.predict(obs)[0])


@pytest.mark.parametrize("env_id,act,name", [(TORQUE, "continuous", "foc"), (SPEED, "continuous", "pi_cs_mpc"),
                                             (TORQUE, "finite", "fs_mpc")])
def test_reset_makes_episodes_repeat(env_id, act, name):
    """reset() clears the integrators and the committed action: two episodes agree exactly."""
    env = gym.make(env_id, actuation=act, delay=1)
    policy = baselines.make(name, env)
    a, _ = episode(env, policy, {"scenario": "step"}, 500)
    b, _ = episode(env, policy, {"scenario": "step"}, 500)
    np.testing.assert_array_equal(a["i_alpha"], b["i_alpha"])
