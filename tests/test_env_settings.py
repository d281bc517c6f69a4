"""Settings the env accepts beyond its defaults: v_dc below the back-emf, another sampling
period (band floor, episode length).

The steady-state voltage (``qtoc_envs.physics.steady_state``) is checked against the plants'
own right-hand sides: at the computed voltage the dq currents (and the IM's rotor flux) stand
still in their rotating frame.
"""
from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import qtoc_envs
from qtoc_envs.core import registered_steps
from qtoc_envs.physics import params as P
from qtoc_envs.physics.plants import PLANTS
from qtoc_envs.physics.steady_state import im_line, pmsm_line, pmsm_mtpa_for_torque, top_speed
from qtoc_envs.tasks import FS_TORQUE_STEP, TASKS

TWO_PI = 2 * math.pi


def _rot(th: float, d: float, q: float) -> np.ndarray:
    return np.array([math.cos(th) * d - math.sin(th) * q, math.sin(th) * d + math.cos(th) * q])


@pytest.mark.parametrize("omega,torque", [(TWO_PI * 150, 2.4), (TWO_PI * 100, 10.24), (-TWO_PI * 80, -5.0),
                                          (300.0, 0.0)])
def test_pmsm_steady_voltage_holds_the_currents(omega, torque):
    """At v⃗ of the steady-state line the plant's di⃗/dt is the pure rotation ωJi⃗ (dq currents
    constant), and the currents give the torque by (2.30)."""
    m = P.PMSMParams()
    i_d, i_q = pmsm_mtpa_for_torque(m, torque)
    assert m.torque(i_d, i_q) == pytest.approx(torque, abs=1e-9)
    line = pmsm_line(m, torque)
    th = 0.7
    w_k = omega + line.slip
    v = _rot(th, line.a0 + line.a1 * w_k, line.b0 + line.b1 * w_k)
    i = _rot(th, i_d, i_q)
    x = np.array([[i[0], i[1], omega, th]])
    dx = PLANTS["pmsm_held"].rhs(x, v[None], np.zeros(1), m.kernel())[0]
    np.testing.assert_allclose(dx[:2], omega * np.array([-i[1], i[0]]), atol=1e-9 * (1 + abs(omega)))
    assert line.voltage(omega) == pytest.approx(float(np.hypot(*v)), rel=1e-12)


@pytest.mark.parametrize("omega,psi,torque", [(TWO_PI * 50, 0.6, 1.5), (TWO_PI * 25, 0.9, 3.0), (-100.0, 0.4, -2.0)])
def test_im_steady_voltage_holds_currents_and_flux(omega, psi, torque):
    """At v⃗ of the IM line, i⃗_s and ψ⃗_r both rotate at ω_k = ω_r + slip with constant length."""
    m = P.IMParams()
    line = im_line(m, psi, torque)
    i_d, i_q = psi / m.L_m, torque / (1.5 * m.p * m.k_r * psi)
    th = -1.1
    w_k = omega + line.slip
    v = _rot(th, line.a0 + line.a1 * w_k, line.b0 + line.b1 * w_k)
    i, f = _rot(th, i_d, i_q), _rot(th, psi, 0.0)
    x = np.array([[i[0], i[1], f[0], f[1], omega, 0.0]])
    dx = PLANTS["im_held"].rhs(x, v[None], np.zeros(1), m.kernel())[0]
    np.testing.assert_allclose(dx[:2], w_k * np.array([-i[1], i[0]]), atol=1e-8 * (1 + abs(w_k)))
    np.testing.assert_allclose(dx[2:4], w_k * np.array([-f[1], f[0]]), atol=1e-8 * (1 + abs(w_k)))
    # the IM torque (2.55) of those currents
    assert 1.5 * m.p * m.k_r * (f[0] * i[1] - f[1] * i[0]) == pytest.approx(torque, rel=1e-12)


def test_top_speed_is_where_the_voltage_meets_u_max():
    m = P.PMSMParams()
    line = pmsm_line(m, 2.4)
    for u in (50.0, 207.8, 400.0):
        w = top_speed(line, u)
        assert line.voltage(w) == pytest.approx(u, rel=1e-10)
        assert line.voltage(w * 1.001) > u
    assert top_speed(line, 1.0) == -math.inf            # r_s i alone needs more than 1 V


@pytest.mark.parametrize("env_id", qtoc_envs.ENV_IDS)
@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_no_voltage_warning_at_the_defaults(env_id, actuation):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make(env_id, actuation=actuation).close()


def test_v_dc_400_warns_for_the_pmsm_speed_range():
    """The issue's case: û = 207.8 V (continuous, v_dc = 400 V) is below the back-emf at
    2π·150 rad/s; the warning names v_dc, û, the reference range and the speed û reaches."""
    with pytest.warns(UserWarning, match=r"v_dc = 400 V.*û = 207\.8 V.*ω\* = 2π·150 rad/s.*û reaches ω = 8\d\d rad/s"):
        gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", v_dc=400.0)
    with pytest.warns(UserWarning, match="v_dc = 400 V"):
        gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, actuation="continuous", v_dc=400.0)
    with warnings.catch_warnings():                      # finite û = 230.9 V holds the range
        warnings.simplefilter("error")
        gym.make("qtoc/PMSMSpeed-v0", actuation="finite", v_dc=400.0)


@pytest.mark.parametrize("env_id,v_dc", [("qtoc/PMSMPosition-v0", 300.0), ("qtoc/IMSpeed-v0", 300.0),
                                         ("qtoc/TwoMassTorsion-v0", 50.0), ("qtoc/PMSMTorque-v0", 300.0),
                                         ("qtoc/IMFlux-v0", 250.0)])
def test_each_drive_task_warns_below_its_steady_voltage(env_id, v_dc):
    with pytest.warns(UserWarning, match=f"v_dc = {v_dc:g} V: the reference range of {env_id}"):
        gym.make(env_id, actuation="continuous", v_dc=v_dc)


def test_load_torque_counts_in_the_steady_voltage():
    """IMSpeed at 400 V continuous holds the range with its random loads (199.5 V ≤ 207.8 V),
    not with a further 4 N m of load_torque."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("qtoc/IMSpeed-v0", actuation="continuous", v_dc=400.0)
    with pytest.warns(UserWarning, match="T_l = 5.5 N m"):
        gym.make("qtoc/IMSpeed-v0", actuation="continuous", v_dc=400.0, load_torque=4.0)


# ----------------------------------------------------------------------------- band floor
@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_torque_band_floor_follows_h_and_v_dc(actuation):
    """The PMSMTorque floor is the per-sample torque step hû/τ_0: exactly FS_TORQUE_STEP at the
    default h and v_dc, scaled by h/h_default and v_dc/565 V otherwise."""
    h0 = P.H_FINITE if actuation == "finite" else P.H_CONTINUOUS
    env = gym.make("qtoc/PMSMTorque-v0", actuation=actuation)
    assert env.unwrapped.core.band_floors["T_e"] == FS_TORQUE_STEP
    for h, v_dc in ((h0 / 2, 565.0), (2 * h0, 565.0), (1e-4, 565.0), (h0, 500.0)):
        env = gym.make("qtoc/PMSMTorque-v0", actuation=actuation, sampling_time=h, v_dc=v_dc)
        floor = FS_TORQUE_STEP * h / h0 * v_dc / 565.0
        assert env.unwrapped.core.band_floors["T_e"] == pytest.approx(floor, rel=1e-12)
        _, info = env.reset(options={"scenario": "step"})
        assert info["band"]["T_e"] == pytest.approx(max(0.02 * 10.24, floor), rel=1e-12)
    # a floor that is not a per-sample step does not move
    env = gym.make("qtoc/TwoMassTorsion-v0", sampling_time=1e-4)
    assert env.unwrapped.core.band_floors["T_s"] == TASKS["qtoc/TwoMassTorsion-v0"].controlled["T_s"].band_floor


# ----------------------------------------------------------------------------- episode length
@pytest.mark.parametrize("env_id", qtoc_envs.ENV_IDS)
def test_episode_keeps_its_duration_at_another_h(env_id):
    """The episode's samples at the default h are the README's (registered_steps); at another h
    the env, the vector env (both truncating themselves, no TimeLimit registered) and
    qtoc_envs.episode_steps agree on the same duration; episode_time sets another."""
    n0 = registered_steps(TASKS[env_id])
    assert gym.spec(env_id).max_episode_steps is None
    for actuation, h0 in (("finite", P.H_FINITE), ("continuous", P.H_CONTINUOUS)):
        assert gym.make(env_id, actuation=actuation).unwrapped.core.max_episode_steps == n0
        assert qtoc_envs.episode_steps(env_id, actuation) == n0
        for h in (h0 / 2, 2 * h0, 15e-6):
            n = qtoc_envs.episode_steps(env_id, actuation, h)
            assert abs(n * h - n0 * h0) <= h / 2 * (1 + 1e-9)
            assert gym.make(env_id, actuation=actuation, sampling_time=h).unwrapped.core.max_episode_steps == n
            venv = gym.make_vec(env_id, num_envs=2, actuation=actuation, sampling_time=h)
            assert venv.core.max_episode_steps == n and venv.max_episode_steps is None
        # max_episode_steps is Gymnasium's agent-step limit in both; episode_time the duration
        venv = gym.make_vec(env_id, num_envs=2, actuation=actuation, sampling_time=h0 / 2, max_episode_steps=7)
        assert venv.max_episode_steps == 7
        env = gym.make(env_id, actuation=actuation, episode_time=20 * h0)
        assert env.unwrapped.core.max_episode_steps == 20


def test_imflux_at_15_us_runs_its_whole_episode():
    """The issue's case: IMFlux continuous at h = 15 µs lasts the 150 ms of the default h's
    3255 steps (48.8 ms before), in the vector env and with gym.make, without any argument."""
    n = qtoc_envs.episode_steps("qtoc/IMFlux-v0", "continuous", 15e-6)
    assert n == 10001
    venv = gym.make_vec("qtoc/IMFlux-v0", num_envs=1, actuation="continuous", sampling_time=15e-6)
    env = gym.make("qtoc/IMFlux-v0", actuation="continuous", sampling_time=15e-6)
    for e in (venv, env):
        e.reset(seed=0, options={"scenario": "step"})
        for k in range(n):
            out = e.step(np.zeros((1, 2) if e is venv else 2, dtype=np.float32))
            term, trunc = np.any(out[2]), np.any(out[3])
            assert not term
            if trunc:
                break
        assert k + 1 == n


@pytest.mark.parametrize("vectorization_mode", ["vector_entry_point", "sync"])
def test_max_episode_steps_counts_agent_steps_in_every_mode(vectorization_mode):
    """The same kwargs give the same truncation in gym.make and in gym.make_vec's modes (the
    vector env took max_episode_steps as samples: with K = 5 it ended after 20 steps, gym.make
    after 100): agent steps, Gymnasium's TimeLimit meaning, on top of the episode's duration."""
    kw = dict(actuation="finite", decision_interval=5, max_episode_steps=9)
    env = gym.make("qtoc/PMSMSpeed-v0", **kw)
    venv = gym.make_vec("qtoc/PMSMSpeed-v0", num_envs=2, vectorization_mode=vectorization_mode, **kw)
    env.reset(seed=0)
    venv.reset(seed=0)
    for k in range(9):
        trunc = env.step(0)[3]
        vtrunc = venv.step(np.zeros(2, dtype=np.int64))[3]
        assert trunc == bool(vtrunc[0]) == bool(vtrunc[1]) == (k == 8)
    with pytest.raises(ValueError, match="^episode_time: expected a positive number"):
        gym.make("qtoc/PMSMSpeed-v0", episode_time=0.0)


def test_episode_steps_rejects_bad_arguments():
    with pytest.raises(ValueError, match="env_id"):
        qtoc_envs.episode_steps("qtoc/Nope-v0")
    with pytest.raises(ValueError, match="actuation"):
        qtoc_envs.episode_steps("qtoc/IMFlux-v0", "analog")
    with pytest.raises(ValueError, match="sampling_time"):
        qtoc_envs.episode_steps("qtoc/IMFlux-v0", "finite", -1.0)
