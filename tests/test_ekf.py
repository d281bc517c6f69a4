"""The reduced-order EKF of Appendix A (baselines/ekf.py) and the measured-mode adapter.

Checks, each against something the filter does not compute itself:

* the Taylor/Euler model g, c (A.11)–(A.13) against the plant's RK4 over one period;
* the complex-step Jacobians (A.15)/(A.16) against central finite differences;
* the costate form (A.14)–(A.21) against the textbook predictor-form EKF
  ``p̂⁺ = g(p̂) + H (z − ẑ)`` written out here with numpy;
* convergence on the real env with measured observations and current noise σ = 0.05 A
  (the truth is read from ``info`` in the test only), for the PMSM, the IM and the
  two-mass drive, with load steps;
* the PMSM speed and torque controllers in measured mode (through the EKF) against their
  own full-state runs.
"""
from __future__ import annotations

import math
from functools import lru_cache

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import baselines
import qtoc_envs  # noqa: F401
from baselines.ekf import OBSERVER_MODELS, EncoderAngle, ReducedOrderEKF, linearise
from baselines.measured import MeasuredAdapter, encoder_step
from baselines.predict import committed_voltage
from baselines.registry import EnvModel
from baselines.torsion import OMEGA_L_REF
from baselines import stpm
from conftest import fc_amplitude
from qtoc_envs.physics.minimum_time import di_minimum_time
from qtoc_envs.physics.params import (H_CONTINUOUS, OMEGA_MAX_POSITION, T_MAX_PMSM_SPEED, DIParams, IMParams,
                                      PMSMParams, TIParams, TwoMassParams)
from qtoc_envs.physics.plants import PLANTS

NOISE = 0.05
KERNELS = {"pmsm": PMSMParams().kernel(), "im": IMParams().kernel(), "two_mass": TwoMassParams().kernel()}
# operating points [i⃗, p] at speed, with a voltage near the steady state
POINTS = {
    "pmsm": (np.array([-3.0, 5.0]), np.array([600.0, 0.7, 2.0]), np.array([-80.0, 150.0])),
    "im": (np.array([2.0, 4.0]), np.array([0.45, 0.35, 250.0, 0.3, 1.5]), np.array([-60.0, 90.0])),
    "two_mass": (np.array([-3.0, 5.0]), np.array([500.0, 0.7, 4.0, 480.0, 1.0]), np.array([-70.0, 140.0])),
}


#: Taylor orders N_i of the non-current states of p (2.58), T_l excluded.
ORDERS = {"pmsm": (2, 3), "im": (2, 2, 2, 3), "two_mass": (2, 3, 3, 4)}


def _exact_step(drive, x0, v, load, k, h):
    """The plant's right-hand side integrated by scipy at tight tolerance over one period."""
    row = PLANTS[drive].rhs_row

    def f(_t, x):
        out = np.empty_like(x)
        row(x, v, load, k, out)
        return out

    sol = solve_ivp(f, (0.0, h), x0, method="DOP853", rtol=1e-13, atol=1e-13)
    return sol.y[:, -1]


@pytest.mark.parametrize("drive", ["pmsm", "im", "two_mass"])
def test_model_matches_the_plant_to_its_taylor_order(drive):
    """g (Taylor (2.58)) and c's Euler current against solve_ivp (DOP853, tol 1e-13) over h and h/2.

    The one-step error of an order-N Taylor step is O(h^(N+1)): halving h must divide it by
    about 2^(N+1); the Euler current error (N = 1) by about 4.
    """
    i, p, v = POINTS[drive]
    k = KERNELS[drive]
    x0 = np.concatenate([i, p[:-1]])
    errors = []
    for h in (H_CONTINUOUS, H_CONTINUOUS / 2):
        g, z, _, _ = linearise(drive, p, i, v, k, h)
        x1 = _exact_step(drive, x0, v, p[-1], k, h)
        assert g[-1] == p[-1]                                   # (A.1)
        assert z[0] == p[OBSERVER_MODELS[drive].theta_index]                    # (A.13): θ[n]
        errors.append(np.abs(np.concatenate([g[:-1] - x1[2:], z[1:] - x1[:2]])))
    ratio = errors[0] / errors[1]
    orders = np.array(ORDERS[drive] + (1, 1))
    assert np.all(ratio > 0.6 * 2.0 ** (orders + 1)), (ratio, orders)
    # at h = 46 µs: θ to 2e-9 rad, the Euler current within the 0.02 A of model error R assumes
    assert errors[0][OBSERVER_MODELS[drive].theta_index] < 2e-9
    assert np.max(errors[0][-2:]) < OBSERVER_MODELS[drive].tuning.current_error


@pytest.mark.parametrize("drive", ["pmsm", "im", "two_mass"])
def test_complex_step_jacobians_match_finite_differences(drive):
    i, p, v = POINTS[drive]
    k = KERNELS[drive]
    h = H_CONTINUOUS
    _, _, A, C = linearise(drive, p, i, v, k, h)
    for j in range(p.size):
        d = 1e-6 * max(1.0, abs(p[j]))
        up, dn = p.copy(), p.copy()
        up[j] += d
        dn[j] -= d
        gu, zu, _, _ = linearise(drive, up, i, v, k, h)
        gd, zd, _, _ = linearise(drive, dn, i, v, k, h)
        # tolerance: truncation (rtol) plus the rounding of g, c (≈ 1e-16·|g|/d)
        assert np.all(np.abs(A[:, j] - (gu - gd) / (2 * d)) <= 1e-6 * np.abs(A[:, j]) + 1e-14 * (np.abs(gu) + 1) / d)
        assert np.all(np.abs(C[:, j] - (zu - zd) / (2 * d)) <= 1e-6 * np.abs(C[:, j]) + 1e-14 * (np.abs(zu) + 1) / d)


@pytest.mark.parametrize("drive", ["pmsm", "im", "two_mass"])
def test_costate_form_equals_the_predictor_form_ekf(drive):
    """(A.14)–(A.21) ≡ p̂[n+1|n+1] = g(p̂) + H (z[n] − ẑ[n]), z[n] = [θ[n], i⃗[n+1]]."""
    rng = np.random.default_rng(3)
    i, p, v = POINTS[drive]
    ekf = ReducedOrderEKF(drive, KERNELS[drive], H_CONTINUOUS, encoder_step=1e-3)
    ekf.reset(p)
    th = OBSERVER_MODELS[drive].theta_index
    ref_p, ref_P = p.copy(), ekf.P0.copy()
    y2 = i.copy()
    for _ in range(25):
        y1 = ref_p[th] + rng.normal(0, 1e-3)
        got = ekf.correct(y1, y2)
        np.testing.assert_allclose(got, ref_p, rtol=1e-9, atol=1e-9)
        u = v + rng.normal(0, 20, 2)
        ekf.predict(u)
        g, zhat, A, C = linearise(drive, ref_p, y2, u, KERNELS[drive], H_CONTINUOUS)
        H = A @ ref_P @ C.T @ np.linalg.inv(ekf.R + C @ ref_P @ C.T)
        y2_next = zhat[1:] + rng.normal(0, 0.05, 2)
        z = np.concatenate([[y1], y2_next])
        ref_p = g + H @ (z - zhat)
        ref_P = A @ ref_P @ A.T + ekf.Q - H @ C @ ref_P @ A.T
        np.testing.assert_allclose(ekf.P, ref_P, rtol=1e-9, atol=1e-12)
        y2 = y2_next


def test_encoder_angle_unwraps_and_removes_the_floor_bias():
    step = 2 * math.pi / 20000 * 3
    enc = EncoderAngle(step)
    theta = np.arange(0.0, 20.0, 0.03) + 0.4
    est = []
    for t in theta:
        q = math.floor(t / step) * step
        est.append(enc(math.cos(q), math.sin(q)))
    err = np.array(est) - theta
    assert np.all(np.abs(err) <= step / 2 + 1e-9)
    assert abs(np.mean(err)) < 0.1 * step                      # the half-step bias is gone
    assert enc(1.0, 0.0, absolute=-3.0) == pytest.approx(-3.0 + step / 2)


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="drive"):
        ReducedOrderEKF("dc", KERNELS["pmsm"], 1e-4, encoder_step=1e-3)
    with pytest.raises(ValueError, match="encoder_step"):
        ReducedOrderEKF("pmsm", KERNELS["pmsm"], 1e-4, encoder_step=0.0)
    with pytest.raises(ValueError, match="p0"):
        ReducedOrderEKF("pmsm", KERNELS["pmsm"], 1e-4, encoder_step=1e-3).reset(np.zeros(4))
    with pytest.raises(ValueError, match="observation='measured'"):
        MeasuredAdapter(gym.make("qtoc/PMSMSpeed-v0", actuation="continuous"), "sqtoc")


# ----------------------------------------------------------------------------- convergence on the env
def _run_filter(env_id, scenario, excitation, prior, seconds, **make_kw):
    """Drive the measured env with ``excitation(decoded obs, t) -> v⃗ [V]`` (continuous actuation)
    and filter; returns times and the estimate errors p̂[n|n] − p[n] (truth from ``info``)."""
    env = gym.make(env_id, actuation="continuous", observation="measured", current_noise=NOISE,
                   episode_time=10.0, **make_kw)
    md = EnvModel.of(env)
    step = encoder_step(md)
    ekf = ReducedOrderEKF(md.plant, md.params.kernel(), md.h, encoder_step=step, current_noise=NOISE)
    enc = EncoderAngle(step)
    obs, info = env.reset(seed=7, options={"scenario": scenario})
    t, err = [], []
    for n in range(int(seconds / md.h)):
        o = md.decode(obs)
        theta = enc(o["cos_theta"], o["sin_theta"])
        if n == 0:
            ekf.reset(prior(o, theta, md.params))
        p = ekf.correct(theta, (o["i_alpha"], o["i_beta"]))
        truth = dict(info["state"], **info["load"])
        t.append(info["time"])
        err.append([p[j] - truth[name] for j, name in enumerate(ekf.names)])
        a = np.clip(excitation(o, info["time"]) / (2 * md.v_dc / 3), -1, 1).astype(np.float32)
        ekf.predict(committed_voltage(a, "continuous", md.v_dc))
        obs, _, terminated, _, info = env.step(a)
        assert not terminated, info
    return np.array(t), np.array(err), ekf.names


def _rotor_voltage(v_q_of_t):
    """v⃗ = T(θ_enc)[0, v_q]: a q-axis voltage on the measured angle (a plain excitation)."""
    def excite(o, t):
        v_q = v_q_of_t(t)
        return np.array([-o["sin_theta"] * v_q, o["cos_theta"] * v_q])
    return excite


def _worst(t, err, names, name, t0, t1=np.inf):
    """max |error| of ``name`` over t0 ≤ t ≤ t1."""
    sel = (t >= t0) & (t <= t1)
    return float(np.max(np.abs(err[sel, names.index(name)])))


def test_pmsm_speed_angle_and_load_converge():
    """PMSM at ω = 2π·50 rad/s, prior ω̂ = 0 (314 rad/s off); load 0 → 5 N m at 5 ms.

    Excitation: v_q = ψ_m·2π·50 + 5 V on the encoder angle. Bounds: |ω̂ − ω| ≤ 2 rad/s from
    2 ms on; |θ̂ − θ| ≤ 2e-3 rad el.; |T̂_l − T_l| ≤ 0.5 N m from 20 ms after the step.
    """
    v_q = PMSMParams().psi_m * 2 * math.pi * 50 + 5.0
    t, err, names = _run_filter("qtoc/PMSMSpeed-v0", "load_step", _rotor_voltage(lambda t: v_q),
                                lambda o, th, m: np.array([0.0, th, 0.0]), 0.04)
    assert abs(err[0, names.index("omega")]) > 300
    assert _worst(t, err, names, "omega", 2e-3) < 2.0
    assert _worst(t, err, names, "theta", 2e-3) < 2e-3
    assert _worst(t, err, names, "T_l", 0.005, 0.006) > 3.0     # the step is not known in advance…
    assert _worst(t, err, names, "T_l", 0.025) < 0.5             # …and is found within 20 ms


def test_im_flux_speed_and_load_converge():
    """IM magnetised to 0.6 Wb at rest, prior ψ̂ = 0, ω̂ = 0; V/f excitation (ramp to 2π·10 Hz in
    0.15 s); load 0 → 2 N m at 0.2 s. Flux is weakly observable at standstill, so it converges
    over tens of ms. Bounds (per component): |ψ̂ − ψ| ≤ 0.025 Wb from 50 ms, ≤ 0.005 Wb from
    150 ms; |ω̂ − ω| ≤ 1 rad/s from 30 ms; |T̂_l − T_l| ≤ 0.8 N m over 50–200 ms (the ramp) and
    ≤ 0.3 N m from 30 ms after the step.
    """
    m = IMParams()
    state = {"phase": 0.0}

    def v_f(o, t):
        w = min(2 * math.pi * 10, 2 * math.pi * 10 * t / 0.15)
        state["phase"] += w * H_CONTINUOUS
        mag = m.r_s * 1.9 + w * m.L_s * 1.9
        return mag * np.array([-math.sin(state["phase"]), math.cos(state["phase"])])

    t, err, names = _run_filter("qtoc/IMSpeed-v0", "step", v_f,
                                lambda o, th, m: np.array([0.0, 0.0, 0.0, th, 0.0]), 0.26,
                                load_step=(0.2, 2.0))
    assert abs(err[0, names.index("psi_alpha")]) > 0.5
    for name in ("psi_alpha", "psi_beta"):
        assert _worst(t, err, names, name, 0.05) < 0.025
        assert _worst(t, err, names, name, 0.15) < 0.005
    assert _worst(t, err, names, "omega", 0.03) < 1.0
    assert _worst(t, err, names, "T_l", 0.05, 0.2) < 0.8
    assert _worst(t, err, names, "T_l", 0.23) < 0.3


def test_two_mass_shaft_load_speed_and_load_converge():
    """Two-mass drive from rest, v_q 30 V then 60 V at 20 ms; load 0 → 3 N m at 30 ms; the prior
    is off by 5 rad/s (ω_m), 1 N m (T_s), 10 rad/s (ω_l) and 1 N m (T_l) (within P_0).

    Bounds from 15 ms on: |ω̂_m − ω_m| ≤ 1.5 rad/s, |T̂_s − T_s| ≤ 0.9 N m,
    |ω̂_l − ω_l| ≤ 5 rad/s; |T̂_l − T_l| ≤ 0.5 N m before the step and from 15 ms after it,
    ≤ 0.4 N m from 25 ms after it (the load is four integrators from the encoder, and its Q
    is kept small so that shaft transients do not leak into T̂_l; see baselines.ekf).
    Measured: 0.85 rad/s, 0.72 N m, 3.9 rad/s; 0.29, 0.25, 0.20 N m (with the earlier
    σ_Ts = 0.05 N m: 0.92, 1.01, 6.6; 0.45, 1.96, 1.08).
    """
    t, err, names = _run_filter("qtoc/TwoMassTorsion-v0", "step",
                                _rotor_voltage(lambda t: 30.0 if t < 0.02 else 60.0),
                                lambda o, th, m: np.array([5.0, th, 1.0, 10.0, 1.0]), 0.06,
                                load_step=(0.03, 3.0))
    np.testing.assert_allclose(err[0, [0, 2, 3, 4]], [5.0, 1.0, 10.0, 1.0])   # a wrong prior
    assert _worst(t, err, names, "omega_m", 0.015) < 1.5
    assert _worst(t, err, names, "T_s", 0.015) < 0.9
    assert _worst(t, err, names, "omega_l", 0.015) < 5.0
    assert _worst(t, err, names, "T_l", 0.015, 0.03) < 0.5
    assert _worst(t, err, names, "T_l", 0.045) < 0.5
    assert _worst(t, err, names, "T_l", 0.055) < 0.4


# ----------------------------------------------------------------------------- controllers in measured mode
def _episode(env_id, name, actuation, observation, scenario, seconds, **kw):
    """Run policy ``name``; returns (time-to-target [s] — entering the band for good — or None,
    the control errors per step, the policy)."""
    if observation == "measured":
        kw = dict(kw, current_noise=NOISE)
    env = gym.make(env_id, actuation=actuation, observation=observation, episode_time=10.0, **kw)
    core = env.unwrapped.core
    policy = baselines.make(name, env)
    obs, info = env.reset(seed=11, options={"scenario": scenario})
    policy.reset()
    ref_name = core.ref_names[0]
    signal = core.task.controlled[ref_name].signal
    in_band, errors = [], []
    for _ in range(int(seconds / core.h)):
        action, _ = policy.predict(obs)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated, info
        in_band.append(info["in_band"])
        x = np.array([[info["state"][n] for n in core.state_names]])
        errors.append(core.task.signals(x, core.params)[signal][0] - info["reference"][ref_name])
    out = np.flatnonzero(~np.array(in_band))
    ttt = 0.0 if out.size == 0 else None if out[-1] == len(in_band) - 1 else (out[-1] + 1) * core.h
    return ttt, np.array(errors), policy


def _settled(err, tol, h):
    """Time [s] after which |err| ≤ tol to the end (None: not settled)."""
    out = np.flatnonzero(np.abs(err) > tol)
    return 0.0 if out.size == 0 else None if out[-1] == err.size - 1 else (out[-1] + 1) * h


@pytest.mark.parametrize("name, actuation", [("sqtoc", "continuous"), ("fs_mpc", "finite")])
def test_pmsm_speed_step_in_measured_mode(name, actuation):
    """ω 0 → 2π·150 rad/s (Figs 7.3, 7.6) on the EKF with σ_i = 0.05 A, judged as the full-state
    test does (tests/test_pmsm_controllers.py): settled to |ω − ω*| ≤ 2π·0.1 rad/s within
    0.98–1.10 × the DI minimum time, and within 1 ms of the full-state run."""
    env_id = "qtoc/PMSMSpeed-v0"
    _, e_full, _ = _episode(env_id, name, actuation, "full", "step", 0.32)
    _, e_meas, policy = _episode(env_id, name, actuation, "measured", "step", 0.32)
    assert isinstance(policy, MeasuredAdapter)
    md = policy.model
    m = md.params
    di = DIParams(2 * m.L_q / (3 * m.p * m.psi_m), m.J_m / m.p, md.u_max, md.constants["T_max"])
    t_min = di_minimum_time(di, (0.0, 0.0), 2 * math.pi * 150)
    t_full = _settled(e_full, 2 * math.pi * 0.1, md.h)
    t_meas = _settled(e_meas, 2 * math.pi * 0.1, md.h)
    assert t_meas is not None and 0.98 <= t_meas / t_min <= 1.10, (t_meas, t_min)
    assert abs(t_meas - t_full) < 1e-3, (t_meas, t_full)


@pytest.mark.parametrize("name, actuation", [("sqtoc", "continuous"), ("fs_mpc", "finite")])
def test_pmsm_speed_load_step_in_measured_mode(name, actuation):
    """T_l 0 → 5 N m at 5 ms at ω* = 2π·50. The full-state test sees T_l and keeps the speed
    within 2π·0.1 rad/s; here the EKF has to find the load first (≈ 5 ms), so the documented
    bounds are looser: the dip stays below 2π·0.5 rad/s, the speed is back within 2π·0.1 rad/s
    within 10 ms of the step, and T̂_l ends within 0.3 N m of the load."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation=actuation)
    h = env.unwrapped.core.h
    _, err, policy = _episode("qtoc/PMSMSpeed-v0", name, actuation, "measured", "load_step", 0.04)
    assert np.max(np.abs(err)) < 2 * math.pi * 0.5
    back = _settled(err, 2 * math.pi * 0.1, h)
    assert back is not None and back < 0.015, back
    assert abs(policy.estimate["T_l"] - 5.0) < 0.3


def test_pmsm_pi_speed_in_measured_mode():
    """PI speed over CS-MPC (Fig 4.8) on the EKF: at the end of the 0.4 s step episode
    |ω − ω*| ≤ 2π·1 rad/s, as in the full-state test. T_e stays below T̂_e + 0.25 N m instead of
    + 0.01 N m: the deadbeat CS-MPC copies the current noise into the true current (torque
    noise (3/2)pψ_m·σ_i ≈ 0.05 N m rms, ≈ 3.8σ over the episode's 8,700 samples)."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured", current_noise=NOISE)
    policy = baselines.make("pi_cs_mpc", env)
    assert isinstance(policy, MeasuredAdapter)
    obs, info = env.reset(seed=11, options={"scenario": "step"})
    policy.reset()
    core = env.unwrapped.core
    t_e = []
    for _ in range(int(0.4 / core.h)):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        assert not terminated
        x = np.array([[info["state"][n] for n in core.state_names]])
        t_e.append(core.task.signals(x, core.params)["T_e"][0])
    assert abs(info["state"]["omega"] - 2 * math.pi * 150) <= 2 * math.pi * 1.0
    assert max(t_e) <= core.task.constants["T_max"] + 0.25


@pytest.mark.parametrize("name, actuation, delay", [("cs_mpc", "continuous", 0), ("cs_mpc", "continuous", 1),
                                                   ("foc", "continuous", 0), ("fs_mpc", "finite", 0),
                                                   ("fs_mpc_current", "finite", 0)])
def test_pmsm_torque_step_in_measured_mode(name, actuation, delay):
    """T_e 0 → 10.24 N m at ω = 2π·30 (held), the EKF starting from ω̂ = 0 (with delay = 1 the
    adapter predicts with the previous action and the controller compensates from x̂): the same
    time-to-target (± 0.1 ms) where the full-state run has one, and the same mean error over
    the last millisecond (± 0.05 N m)."""
    env_id = "qtoc/PMSMTorque-v0"
    t_full, e_full, _ = _episode(env_id, name, actuation, "full", "step", 0.003, delay=delay)
    t_meas, e_meas, _ = _episode(env_id, name, actuation, "measured", "step", 0.003, delay=delay)
    if t_full is not None:
        assert t_meas is not None and abs(t_meas - t_full) < 1e-4, (t_meas, t_full)
    last = int(1e-3 / (H_CONTINUOUS if actuation == "continuous" else 30.725e-6))
    assert abs(np.mean(e_meas[-last:]) - np.mean(e_full[-last:])) < 0.05


def test_measured_variants_are_registered():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured")
    assert {"sqtoc", "pi_cs_mpc"} <= set(baselines.available(env))
    est = baselines.make("sqtoc", env)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    est.predict(obs)
    assert set(est.estimate) == {"i_alpha", "i_beta", "omega", "theta", "T_l"}


@pytest.mark.parametrize("name, actuation", [("fs_mpc_ekf", "finite"), ("sqtoc_ekf", "continuous")])
def test_im_speed_step_on_the_ekf(name, actuation):
    """IM ω 0 → 2π·50 rad/s (Figs 8.3, 8.6) on the EKF's ψ̂, ω̂, T̂_l with σ_i = 0.05 A, judged
    as tests/test_im_controllers.py does: settled (|ω − ω*| ≤ 0.3 rad/s to the end) within
    10 % of the DI minimum time of (8.8), and within 3 % of the full-state run (the estimate
    noise slows the last approach into the 0.3 rad/s band by a few ms)."""
    env_id = "qtoc/IMSpeed-v0"
    _, e_full, _ = _episode(env_id, name[:-4], actuation, "full", "step", 0.6)
    _, e_meas, policy = _episode(env_id, name, actuation, "measured", "step", 0.6)
    assert isinstance(policy, MeasuredAdapter)
    md = policy.model
    t_min = di_minimum_time(DIParams.from_im_speed(md.params, 0.6, md.constants["T_max"], actuation),
                            (0.0, 0.0), 2 * math.pi * 50)
    t_full, t_meas = _settled(e_full, 0.3, md.h), _settled(e_meas, 0.3, md.h)
    assert t_meas is not None and abs(t_meas / t_min - 1.0) <= 0.10, (t_meas, t_min)
    assert abs(t_meas - t_full) <= 0.03 * t_full, (t_meas, t_full)


def test_im_speed_load_step_on_the_ekf():
    """At ω* = 2π·25, T_l 0 → 3 N m at 10 ms: the speed stays within 1 rad/s and T̂_l ends
    within 0.2 N m of the load."""
    _, err, policy = _episode("qtoc/IMSpeed-v0", "sqtoc_ekf", "continuous", "measured", "load_step", 0.05)
    assert np.max(np.abs(err)) < 1.0
    assert abs(policy.estimate["T_l"] - 3.0) < 0.2


class _QVoltage(baselines.Policy):
    """A test-only full-state policy: v⃗ = T(θ)[0, −20 V] from the full observation's cos/sin θ."""

    def act(self, obs):
        o = self.model.decode(obs)
        v = -20.0 * np.array([-o["sin_theta"], o["cos_theta"]]) / (2 * self.model.v_dc / 3)
        return v.astype(np.float32)


@pytest.mark.parametrize("env_id, state", [("qtoc/PMSMPosition-v0", "theta"), ("qtoc/TwoMassTorsion-v0", "theta_m")])
def test_adapter_builds_the_full_observation_from_the_estimate(env_id, state):
    """MeasuredAdapter on any full-state policy: the full observation it hands over is the env's
    full observation of x̂ (A.22); on PMSMPosition the absolute angle θ_enc is used (no 2π
    ambiguity across ±π), and the inner policy sees the same layout as in full mode."""
    env = gym.make(env_id, actuation="continuous", observation="measured", current_noise=NOISE,
                   episode_time=10.0)
    full_env = gym.make(env_id, actuation="continuous")
    adapter = MeasuredAdapter(env, _QVoltage)
    assert adapter.inner.model.observation_names == EnvModel.of(full_env).observation_names
    obs, info = env.reset(seed=5, options={"scenario": "step", "state": {state: -3.0}})
    adapter.reset()
    for _ in range(int(0.06 / EnvModel.of(env).h)):
        full = adapter.full_observation(obs)
        truth = EnvModel.of(full_env).decode(full)
        est = adapter.estimate
        assert abs(est[state] - info["state"][state]) < 5e-3
        assert full_env.observation_space.contains(full)
        if "theta" in truth:                               # the position env shows θ itself
            assert truth["theta"] == pytest.approx(est["theta"], abs=1e-5)
        for name in set(truth) & set(est) - {"theta"}:     # every estimated element, T̂_l too
            assert truth[name] == pytest.approx(est[name], rel=1e-6, abs=1e-6), name
        action = adapter.inner.act(full)
        adapter.ekf.predict(committed_voltage(action, "continuous", adapter.model.v_dc))
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
    assert info["state"][state] < -math.pi - 1.0                 # it turned through −π


def test_a_diverged_filter_restarts_instead_of_passing_nan():
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured")
    policy = baselines.make("sqtoc", env)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    obs, *_ = env.step(policy.predict(obs)[0])
    policy.ekf.P[:] = np.nan                                  # as if the filter had blown up
    for _ in range(3):
        full = policy.full_observation(obs)
        assert np.all(np.isfinite(full))
        obs, *_ = env.step(policy.inner.act(full))
        policy.ekf.predict(np.zeros(2))
    assert np.all(np.isfinite(policy.ekf.P))


def _position_run(actuation, scenario, seconds):
    """PMSMPosition sqtoc on the EKF; rows of θ − θ*, ω, T_e, |i⃗|, T_e* − T_l (as tests/test_position.py)."""
    env = gym.make("qtoc/PMSMPosition-v0", actuation=actuation, observation="measured", current_noise=NOISE)
    u = env.unwrapped
    core = u.core
    policy = baselines.make("sqtoc", env)
    assert isinstance(policy, MeasuredAdapter)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    policy.reset()
    band = info["band"]["theta"]                          # the env's band
    rows = []
    for _ in range(int(seconds / core.h)):
        obs, _, terminated, _, info = env.step(policy.predict(obs)[0])
        assert not terminated
        x = np.array([[info["state"][n] for n in core.state_names]])
        sig = core.task.signals(x, core.params)
        rows.append((sig["theta"][0] - info["reference"]["theta"], sig["omega"][0], sig["T_e"][0],
                     sig["i_mag"][0], policy.inner.last_torque_ref - info["load"]["T_l"]))
    return core, band, np.array(rows)


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_position_step_in_measured_mode(actuation):
    """θ −3 → 3 rad (Fig 9.4) on the EKF (θ from the absolute encoder angle), judged as
    tests/test_position.py does: band time within 10 % of the STPM optimum of the TI (9.5),
    |ω| ≤ ω̂, |i⃗| ≤ î. Documented looser: |T_e| ≤ T̂_e + 0.25 N m (the current noise passes
    into the true current, see the PI test) and ≤ 20 sign changes of T_e* − T_l after band
    entry (full state: ≤ 6; the measured runs give 14 continuous, 11 finite)."""
    core, band, r = _position_run(actuation, "step", 0.11)
    t = core.h * np.arange(1, len(r) + 1)
    t_sq = stpm.settle_time(t, r[:, 0], band)
    ti = TIParams.from_pmsm_position(core.params, T_MAX_PMSM_SPEED, OMEGA_MAX_POSITION, actuation)
    t_star = stpm.solve(ti, (0.0, 0.0, -3.0), 3.0).band_time(2, 3.0, band)
    assert t_sq is not None and abs(t_sq / t_star - 1) <= 0.10, (t_sq, t_star)
    assert np.max(np.abs(r[:, 1])) <= OMEGA_MAX_POSITION
    assert np.max(np.abs(r[:, 2])) <= T_MAX_PMSM_SPEED + 0.25
    assert np.max(r[:, 3]) <= 10.0
    k = int(round(t_sq / core.h))
    lev = np.sign(r[k:, 4]) * (np.abs(r[k:, 4]) > 0.02 * T_MAX_PMSM_SPEED)
    nz = lev[lev != 0]
    assert int(np.sum(nz[1:] != nz[:-1])) <= 20


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_position_load_step_in_measured_mode(actuation):
    """Held at θ* = 3 rad, T_l 0 → 5 N m at 5 ms (Fig 9.6), the load found by the EKF: θ stays
    within its band (0.05 rad) and ends within 0.1 of it, as with the observed load."""
    _, band, r = _position_run(actuation, "load_step", 0.03)
    assert np.max(np.abs(r[:, 0])) <= band
    assert abs(r[-1, 0]) <= 0.1 * band


# ----------------------------------------------------------------------------- two-mass drive in measured mode
#: (scenario, seed) of the measured-mode shaft-torque runs: the env's step (Fig 10.5) under three
#: noise seeds and six random resets (T_s* ~ U(±), random starting shaft state).
SHAFT_CASES = [("step", 11), ("step", 1), ("step", 2)] + [(None, s) for s in range(6)]


@lru_cache(maxsize=None)
def _shaft_runs(actuation: str, seconds: float = 0.04) -> list[dict]:
    """``sqtoc`` on the EKF (σ_i = 0.05 A) per case: time-to-target [s] (None: not settled),
    max |T_s − T_s*| over the last 10 ms [N m], the env's band [N m] and max |i_s| [A]."""
    env = gym.make("qtoc/TwoMassTorsion-v0", actuation=actuation, observation="measured",
                   current_noise=NOISE, episode_time=10.0)
    policy = baselines.make("sqtoc", env)
    assert isinstance(policy, MeasuredAdapter)
    h = env.unwrapped.core.h
    out = []
    for scenario, seed in SHAFT_CASES:
        obs, info = env.reset(seed=seed, options={"scenario": scenario} if scenario else None)
        policy.reset()
        in_band, err, i_mag = [], [], []
        for _ in range(int(seconds / h)):
            obs, _, terminated, _, info = env.step(policy.predict(obs)[0])
            assert not terminated, info["tripped"]
            in_band.append(info["in_band"])
            err.append(info["state"]["T_s"] - info["reference"]["T_s"])
            i_mag.append(math.hypot(info["state"]["i_alpha"], info["state"]["i_beta"]))
        outside = np.flatnonzero(~np.array(in_band))
        ttt = 0.0 if outside.size == 0 else None if outside[-1] == len(in_band) - 1 else (outside[-1] + 1) * h
        out.append({"ttt": ttt, "late": float(np.max(np.abs(err[-int(0.01 / h):]))),
                    "band": info["band"]["T_s"], "i_max": max(i_mag)})
    return out


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_two_mass_shaft_torque_in_measured_mode(actuation):
    """TwoMassTorsion ``sqtoc`` on the EKF (only currents and the 5000-line encoder of the
    motor; T_s, ω_l, T_l estimated), over :data:`SHAFT_CASES`, 40 ms each. The full-state step
    enters its band at 5.2 ms; through the EKF the shaft-torque estimate has to settle first
    (the thesis's own experiment, Fig 10.5, hands over to its LQR ≈ 16 ms after the step).

    Bounds: every case settles in its band, within 25 ms (continuous; measured 7.7–17.7 ms)
    or 32 ms (finite; 4.9–15.6 ms), and stays within 0.1 N m over the last 10 ms (measured
    ≤ 0.014 / 0.017 N m); |i_s| ≤ 1.03 î continuous (measured 1.014), 1.08 î finite (measured
    1.061: the FS candidates are checked against 1.05 î on the noisy measured current).
    Before the measured-mode LQR region (baselines.torsion.MEASURED_TUNING) and the slower T_s
    random walk of the EKF, 8 of 9 cases still swung by 0.4–1.0 N m (the angle noise of
    baselines.measured.TWO_MASS_CLOSED_LOOP_TUNING: see there).
    """
    runs = _shaft_runs(actuation)
    limit = 0.025 if actuation == "continuous" else 0.032
    assert all(r["ttt"] is not None and r["ttt"] <= limit for r in runs), [r["ttt"] for r in runs]
    assert all(r["late"] <= min(0.1, r["band"]) for r in runs), [(r["late"], r["band"]) for r in runs]
    tol = 1.03 if actuation == "continuous" else 1.08
    assert max(r["i_max"] for r in runs) <= 10.0 * tol


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_two_mass_load_speed_pi_in_measured_mode(actuation):
    """Fig 10.8 on the EKF: ``pi_sqtoc`` takes ω_l 0 → 2π·50 rad/s el., load 0 → 5 N m at
    0.2 s. Same bounds as the full-state test (tests/test_torsion.py) on speed and f_c:
    ω_l overshoot ≤ 5 % (measured 2.2 %), within 1 % at 0.35 s (0.007 / 0.009 %), T_s amplitude in
    0.8–1.2 f_c over the last 50 ms ≤ 0.01 N m and ≤ 0.1 × the start-up's (measured 0.0068 vs
    0.21 N m continuous, 0.0012 vs 0.160 N m finite)."""
    T_end, t_load = 0.35, 0.2
    env = gym.make("qtoc/TwoMassTorsion-v0", actuation=actuation, observation="measured",
                   current_noise=NOISE, load_step=(t_load, 5.0), episode_time=10.0)
    policy = baselines.make("pi_sqtoc", env)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    h = env.unwrapped.core.h
    w_l, T_s = [], []
    for _ in range(int(round(T_end / h))):
        obs, _, terminated, _, info = env.step(policy.predict(obs)[0])
        assert not terminated, info["tripped"]
        w_l.append(info["state"]["omega_l"])
        T_s.append(info["state"]["T_s"])
    w_l, T_s = np.array(w_l), np.array(T_s)
    assert w_l[:int(t_load / h)].max() <= 1.05 * OMEGA_L_REF
    assert abs(w_l[-1] - OMEGA_L_REF) <= 0.01 * OMEGA_L_REF
    transient, last = fc_amplitude(T_s, h, 0.10, 0.15), fc_amplitude(T_s, h, T_end - 0.05, T_end)
    assert last <= 0.01 and last <= 0.1 * transient, (last, transient)


@pytest.mark.parametrize("noise,error,text", [
    ("x", TypeError, r"^current_noise: expected a real number"),
    (True, TypeError, r"^current_noise: expected a real number"),
    (-1.0, ValueError, r"^current_noise: expected a number in \[0, 10\]"),
    (float("nan"), ValueError, r"^current_noise: expected a finite number"),
    (1e300, ValueError, r"^current_noise: expected a number in \[0, 10\]"),
])
def test_the_filters_current_noise_is_checked_as_the_envs(noise, error, text):
    """The EKF's assumed current noise (``baselines.make(..., current_noise=σ)`` on a measured
    env): "x" was a TypeError of a comparison ("'>=' not supported …"), 1e300 an OverflowError
    of σ², True was σ = 1 A. Now it is checked as the env's ``current_noise`` (0 … 10 A)."""
    env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous", observation="measured")
    with pytest.raises(error, match=text):
        baselines.make("sqtoc", env, current_noise=noise)
    baselines.make("sqtoc", env, current_noise=np.float32(0.1))
