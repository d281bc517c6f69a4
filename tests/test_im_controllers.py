"""Induction-motor controllers (baselines.im) on the thesis "step" scenarios.

Every registered (env, actuation, observation) controller runs a full episode of the
env's ``step`` scenario (IMFlux: 3255 steps; IMSpeed: 35801 steps). The plant state used to
judge the run is ``info["state"]`` (the controllers never see it).

Tolerances (documented here, measured values in brackets for the default v_dc = 565 V):

* Current limit î = 10 A: FS-MPC and CS-MPC at most 0.1 % above it (the Euler prediction's
  error) [FS 9.998 A, CS 10.000 01 A]; FOC at most 0.5 % (PI overshoot) [10.003 A].
* IM flux (Figs 6.4, 6.7): i_d runs at its limit — ≥ 9.0 A on 99 % of the samples between
  its first rise above 9.5 A and its last sample above it, for at least 90 % of the flux
  rise — then ψ_d and i_d arrive together: the first sample with ψ_d ≥ |ψ|* − 1 mWb and the
  first sample after the limit arc with i_d ≤ i_d* + 0.6 A (FS ripple ±1 A) or + 0.05 A
  (CS) are at most 0.5 ms apart (≈ 1 % of the ≈ 44 ms rise) [FS 0.22 ms, CS 0.28 ms].
  Steady state (last 40 ms): mean ψ_d within 1 mWb of 0.6 Wb and mean i_d within 0.05 A
  of 1.8868 A; no flux overshoot above 2 mWb.
* IM speed step (Figs 8.3, 8.6): T_e at its limit (6 N m) while accelerating — mean within
  1 %, every 10-sample mean within 10 % (FS) or every sample within 0.5 % (CS); settling
  (|ω − ω*| ≤ 0.3 rad/s, 0.1 % of the step, until the end) within 10 % of the DI minimum
  time from τ_0, τ_1 of (8.8) (:func:`qtoc_envs.physics.minimum_time.di_minimum_time`, 394.55 ms)
  [FS 393.99 ms, CS 394.10 ms]; T_e leaves its limit at most 1 ms from that settling
  ("together") [0.18 ms]; final 100 ms: |mean ω − ω*| ≤ 0.05 rad/s, |mean T_e| ≤ 0.1 N m; |ψ| within
  1 % of 0.6 Wb throughout.
"""
from __future__ import annotations

import math
import re
from functools import lru_cache

import gymnasium as gym
import numpy as np
import pytest

import qtoc_envs  # noqa: F401  (registers the envs)
from baselines.im import IMFluxFSMPC, clipped_switching_term, flux_dq
from baselines.predict import speed_next
from baselines.predict_im import IMEulerModel
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import DIParams, IMParams
from baselines.registry import available, make
from qtoc_envs.physics.plants import PLANTS

FLUX, SPEED = "qtoc/IMFlux-v0", "qtoc/IMSpeed-v0"
M = IMParams()
PSI_REF = 0.6
ID_REF = PSI_REF / M.L_m
W_REF = 2 * math.pi * 50
I_MAX = 10.0


@lru_cache(maxsize=None)
def episode(env_id: str, actuation: str, name: str, observation: str = "full", delay: int = 0,
            sampling_time: float | None = None):
    """Run the step scenario to its end; arrays of t, i_d, i_q, ψ_d, ω, T_e, |i| after each step."""
    env = gym.make(env_id, actuation=actuation, observation=observation, delay=delay,
                   sampling_time=sampling_time)
    policy = make(name, env)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    rows, terminated, truncated = [], False, False
    while not (terminated or truncated):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        s = info["state"]
        i_d, i_q, psi = flux_dq(s["i_alpha"], s["i_beta"], s["psi_alpha"], s["psi_beta"])
        rows.append((info["time"], i_d, i_q, psi, s["omega"], 1.5 * M.p * M.k_r * psi * i_q,
                     math.hypot(s["i_alpha"], s["i_beta"])))
    out = np.array(rows)
    return {"terminated": terminated, "steps": len(out), "max_steps": env.unwrapped.core.max_episode_steps,
            **{k: out[:, j] for j, k in enumerate(("t", "i_d", "i_q", "psi", "omega", "T_e", "i_mag"))}}


def _settle_time(t: np.ndarray, inside: np.ndarray) -> float:
    """First time after which ``inside`` holds to the end (nan if the last sample is outside)."""
    if not inside[-1]:
        return math.nan
    bad = np.nonzero(~inside)[0]
    return float(t[0] if len(bad) == 0 else t[bad[-1] + 1])


# ----------------------------------------------------------------------------- registry
@pytest.mark.parametrize("env_id, actuation, names", [
    (FLUX, "finite", {"fs_mpc"}), (FLUX, "continuous", {"sqtoc", "foc"}),
    (SPEED, "finite", {"fs_mpc", "pi_fs_mpc"}), (SPEED, "continuous", {"sqtoc", "pi_cs_mpc"}),
])
@pytest.mark.parametrize("observation", ["full", "measured"])
def test_registered_names(env_id, actuation, names, observation):
    env = gym.make(env_id, actuation=actuation, observation=observation)
    assert names <= set(available(env))
    for name in names:
        assert make(name, env).model.env_id == env_id


@pytest.mark.parametrize("kwargs,error,text", [
    ({"speed_method": "x"}, ValueError, r"^speed_method: expected one of \('tracking', 'difference'\)"),
    ({"speed_method": 1}, TypeError, r"^speed_method: expected one of"),
    ({"speed_bandwidth": "x"}, TypeError, r"^speed_bandwidth: expected a real number"),
    ({"speed_bandwidth": -1.0}, ValueError, r"^speed_bandwidth: expected ω_o \[rad/s\] with 0 < ω_o h < 0.5"),
    ({"speed_bandwidth": 1e300}, ValueError, r"^speed_bandwidth: expected ω_o \[rad/s\] with 0 < ω_o h < 0.5"),
    ({"speed_window": 0}, ValueError, r"^speed_window: expected an integer in \[1, "),
    ({"speed_window": 2.0}, TypeError, r"^speed_window: expected an integer"),
    ({"observer_rotation": "x"}, ValueError, r"^observer_rotation: expected one of \('exact', 'euler'\)"),
])
def test_measured_mode_observer_arguments_name_themselves(kwargs, error, text):
    """The measured-mode observer arguments of the IM controllers were checked by the observers
    under their own names: ``speed_bandwidth=-1`` was "bandwidth: …", ``observer_rotation="x"``
    "rotation: …", and ``speed_bandwidth="x"`` a ValueError. Now each error names the
    controller's argument, a wrong type a TypeError."""
    env = gym.make(SPEED, actuation="finite", observation="measured")
    with pytest.raises(error, match=text):
        make("fs_mpc", env, **kwargs)


@pytest.mark.parametrize("env_kwargs,name,kwargs,text", [
    ({"actuation": "finite"}, "fs_mpc", {"speed_bandwidth": 100.0}, "speed_bandwidth: no encoder speed is estimated here"),
    ({"actuation": "continuous"}, "sqtoc", {"speed_method": "difference"}, "speed_method: no encoder speed"),
    ({"actuation": "finite", "observation": "measured"}, "fs_mpc_ekf", {"speed_window": 8},
     "speed_window: no encoder speed is estimated here (observation='full'"),
    ({"actuation": "continuous", "observation": "measured"}, "sqtoc_ekf", {"speed_method": "tracking"},
     "speed_method: no encoder speed"),
    ({"actuation": "finite"}, "fs_mpc", {"observer_rotation": "euler"}, "observer_rotation: the flux observer does not run"),
])
def test_observer_arguments_where_nothing_uses_them_are_refused(env_kwargs, name, kwargs, text):
    """The encoder speed arguments were accepted and unused with a full observation and in the
    EKF variants (their ω̂ is the EKF's), ``observer_rotation`` without the flux observer: a
    setting that changes nothing is refused, naming it. Where they are used they still work."""
    env = gym.make(SPEED, **env_kwargs)
    with pytest.raises(ValueError, match=re.escape(text)):
        make(name, env, **kwargs)
    make("fs_mpc", gym.make(SPEED, actuation="finite", observation="measured"), speed_method="difference",
         speed_window=8, observer_rotation="euler")
    make("fs_mpc", gym.make(SPEED, actuation="finite"), flux_observer=True, observer_rotation="euler")


def test_wrong_env_or_name_is_a_clear_error():
    env = gym.make(FLUX, actuation="finite")
    with pytest.raises(ValueError, match="available"):
        make("sqtoc", env)                     # continuous only
    with pytest.raises(ValueError, match="induction-motor"):
        IMFluxFSMPC(gym.make("qtoc/PMSMTorque-v0", actuation="finite"))
    with pytest.raises(TypeError, match="gain"):
        make("fs_mpc", env, gain=2.0)
    with pytest.raises(ValueError, match="flux_observer"):
        make("fs_mpc", gym.make(FLUX, actuation="finite", observation="measured"), flux_observer=False)
    assert make("foc", gym.make(FLUX, actuation="continuous")).observer is not None   # Fig 3.2's CM
    assert make("fs_mpc", env).observer is None and make("fs_mpc", env, flux_observer=True).observer
    policy = make("fs_mpc", env)
    obs, _ = env.reset(options={"scenario": "step", "reference": {"psi": 0.0}})
    with pytest.raises(ValueError, match="positive flux reference"):
        policy.predict(obs)


# ----------------------------------------------------------------------------- model pieces
def test_euler_model_is_the_affine_euler_step_of_the_plant():
    """One Euler step equals x + h f(x, v) of the plant's (2.56); v enters as (h/(σL_s)) v;
    against the plant's RK4 over one period the currents and flux are within 1 % of their
    increments, and ω is with the N = 2 step the speed controllers use."""
    h = 30.725e-6
    model = IMEulerModel(M, h, "im")
    x = (3.0, -2.0, 0.5, 0.2, 150.0)
    v = (200.0, -120.0)
    pred = np.array(model.step(*x, *v, 1.0))
    f = PLANTS["im"].rhs(np.array([[*x, 0.0]]), np.array([v]), np.array([1.0]), M.kernel())[0]
    np.testing.assert_allclose(pred, np.array(x) + h * f[:5], rtol=0, atol=1e-12)
    free = np.array(model.free(*x, 1.0))
    np.testing.assert_allclose(pred[:2] - free[:2], np.array(v) * h / (M.sigma * M.L_s), rtol=1e-12)
    exact = PLANTS["im"].integrate(np.array([[*x, 0.0]]), np.array([v]), np.array([1.0]), M.kernel(), h, 8)[0]
    incr = np.abs(exact[:5] - np.array(x))
    assert np.all(np.abs(pred[:4] - exact[:4]) <= 0.01 * incr[:4])
    # ω: u reaches it through T_e, so N = 2 (2.58): the trapezoid of baselines.predict.speed_next
    te = [1.5 * M.p * M.k_r * (z[2] * z[1] - z[3] * z[0]) for z in (x, pred)]
    w_next = speed_next(x[4], te[0], te[1], 1.0, M.p, M.J_m, h)
    assert abs(pred[4] - exact[4]) > 0.05 * incr[4]          # Euler (N = 1) misses the torque change
    assert abs(w_next - exact[4]) <= 0.01 * incr[4]
    with pytest.raises(ValueError, match="plant"):
        IMEulerModel(M, h, "pmsm")
    with pytest.raises(ValueError, match="h"):
        IMEulerModel(M, 0.0)


def test_clipped_switching_term_is_5_15_with_corrected_limits():
    tau, x0_max, d = 2e-3, 10.0, 1.5
    assert clipped_switching_term(0.01, 2.0, tau, x0_max, d) == pytest.approx(0.01 + tau * 4.0)
    assert clipped_switching_term(-0.01, -2.0, tau, x0_max, d) == pytest.approx(-0.01 - tau * 4.0)
    # e_1 beyond the limits saturates at ê = τ(x̂_0 + d)², ě = −τ(x̂_0 − d)² (erratum 13)
    assert clipped_switching_term(5.0, 0.0, tau, x0_max, d) == pytest.approx(tau * (x0_max + d) ** 2)
    assert clipped_switching_term(-5.0, 0.0, tau, x0_max, d) == pytest.approx(-tau * (x0_max - d) ** 2)
    # on the accelerating branch the term vanishes exactly at e_0 = x̂_0 − d (x_0 on its limit)
    assert clipped_switching_term(-5.0, x0_max - d, tau, x0_max, d) == pytest.approx(0.0, abs=1e-15)


# ----------------------------------------------------------------------------- IMFlux
FLUX_CASES = [("finite", "fs_mpc"), ("continuous", "sqtoc"), ("continuous", "foc")]


@pytest.mark.parametrize("observation", ["full", "measured"])
@pytest.mark.parametrize("actuation, name", FLUX_CASES)
def test_flux_episode_runs_within_the_current_limit(actuation, name, observation):
    r = episode(FLUX, actuation, name, observation)
    assert not r["terminated"] and r["steps"] == r["max_steps"]
    assert r["i_mag"].max() <= I_MAX * (1.005 if name == "foc" else 1.001)
    last = r["t"] > r["t"][-1] - 0.02
    assert abs(r["psi"][last].mean() - PSI_REF) <= 0.006        # 1 % band at the end
    assert np.all(np.abs(r["T_e"][r["t"] > 2e-3]) <= 0.6)       # T_e* = 0 held (FS ripple)


@pytest.mark.parametrize("observation", ["full", "measured"])
@pytest.mark.parametrize("actuation, name, id_tol", [("finite", "fs_mpc", 0.6), ("continuous", "sqtoc", 0.05)])
def test_flux_step_id_on_its_limit_then_both_arrive_together(actuation, name, id_tol, observation):
    """Figs 6.4 and 6.7: i_d runs at î, then ψ_d and i_d reach 0.6 Wb and 1.89 A together."""
    r = episode(FLUX, actuation, name, observation)
    t, i_d, psi = r["t"], r["i_d"], r["psi"]
    high = np.nonzero(i_d >= 9.5)[0]
    on, off = high[0], high[-1]
    assert np.mean(i_d[on:off + 1] >= 9.0) >= 0.99
    t_psi = t[np.argmax(psi >= PSI_REF - 1e-3)]
    assert t[off] - t[on] >= 0.9 * t_psi                         # the limit arc is the transient
    t_id = t[off + np.argmax(i_d[off:] <= ID_REF + id_tol)]
    assert abs(t_id - t_psi) <= 0.5e-3
    assert psi.max() <= PSI_REF + 2e-3
    last = t > t[-1] - 0.04
    assert abs(psi[last].mean() - PSI_REF) <= 1e-3
    assert abs(i_d[last].mean() - ID_REF) <= 0.05


@pytest.mark.parametrize("actuation, name, delay, h", [
    ("finite", "fs_mpc", 1, None), ("continuous", "sqtoc", 1, None),
    ("continuous", "sqtoc", 0, 61.5e-6),          # the period of the thesis's Figs 6.7/6.8
])
def test_flux_step_with_delay_or_the_thesis_period(actuation, name, delay, h):
    """§3.2.2: with delay=1 the controllers predict x̂[n+1] with the committed voltage first."""
    r = episode(FLUX, actuation, name, "full", delay, h)
    assert not r["terminated"]
    assert r["i_mag"].max() <= I_MAX * 1.01
    last = r["t"] > r["t"][-1] - 0.04
    assert abs(r["psi"][last].mean() - PSI_REF) <= 1e-3
    assert abs(r["i_d"][last].mean() - ID_REF) <= 0.05


# ----------------------------------------------------------------------------- IMSpeed
@pytest.mark.parametrize("observation", ["full", "measured"])
@pytest.mark.parametrize("actuation, name", [("finite", "fs_mpc"), ("continuous", "sqtoc")])
def test_speed_step_torque_at_limit_and_settling_near_di_minimum_time(actuation, name, observation):
    """Figs 8.3, 8.6: T_e at T̂_e until ω_r and T_e reach their targets together, within 10 %
    of the DI minimum time of (8.8)."""
    r = episode(SPEED, actuation, name, observation)
    assert not r["terminated"] and r["steps"] == r["max_steps"]
    t, w, te = r["t"], r["omega"], r["T_e"]
    assert r["i_mag"].max() <= I_MAX * 1.001
    t_min = di_minimum_time(DIParams.from_im_speed(M, PSI_REF, 6.0, actuation), (0.0, 0.0), W_REF)
    t_s = _settle_time(t, np.abs(w - W_REF) <= 0.3)
    assert abs(t_s / t_min - 1.0) <= 0.10
    acc = (t > 5e-3) & (t < t_s - 5e-3)
    assert abs(te[acc].mean() - 6.0) <= 0.06
    if actuation == "finite":
        te10 = np.convolve(te, np.ones(10) / 10, mode="same")
        assert np.all(np.abs(te10[acc] - 6.0) <= 0.6)
        t_off = t[np.nonzero(te10 >= 0.9 * 6.0)[0][-1]]
    else:
        assert np.all(np.abs(te[acc] - 6.0) <= 0.03)
        t_off = t[np.nonzero(te >= 0.9 * 6.0)[0][-1]]
    assert abs(t_off - t_s) <= 1e-3
    last = t > t[-1] - 0.1
    assert abs(w[last].mean() - W_REF) <= 0.05
    assert abs(te[last].mean()) <= 0.1
    assert np.all(np.abs(r["psi"] - PSI_REF) <= 0.006)


@pytest.mark.parametrize("observation", ["full", "measured"])
@pytest.mark.parametrize("actuation, name", [("finite", "pi_fs_mpc"), ("continuous", "pi_cs_mpc")])
def test_speed_step_pi_over_torque_flux_controller(actuation, name, observation):
    """Fig 6.5: the PI saturates at T̂_e, then settles without winding up (overshoot < 1 %)."""
    r = episode(SPEED, actuation, name, observation)
    assert not r["terminated"] and r["steps"] == r["max_steps"]
    t, w, te = r["t"], r["omega"], r["T_e"]
    assert r["i_mag"].max() <= I_MAX * 1.001
    assert abs(te[(t > 5e-3) & (t < 0.3)].mean() - 6.0) <= 0.06
    assert w.max() <= W_REF * 1.01
    assert abs(w[t > t[-1] - 0.05].mean() - W_REF) <= 0.3
    assert np.all(np.abs(r["psi"] - PSI_REF) <= 0.006)


def test_t_max_option_sets_the_speed_loops_torque_limit_and_checks_it():
    """``T_max`` replaces the task's configured 6 N m (the full-model NLP's IMSpeed warm start
    uses the current circle's torque); a non-number or a non-positive one is refused."""
    env = gym.make("qtoc/IMSpeed-v0", actuation="continuous")
    assert make("sqtoc", env).T_max == 6.0
    assert make("sqtoc", env, T_max=8.5).T_max == 8.5
    with pytest.raises(ValueError, match="T_max"):
        make("sqtoc", env, T_max=0.0)
    with pytest.raises(TypeError, match="T_max"):
        make("sqtoc", env, T_max="8")
    env.close()
