"""App. B current-model flux observer and the encoder speed (baselines.flux_observer).

The references are independent of the observer code: the closed-form fixed point of the
discrete recursion (complex phasors), and the simulated plant's state ``info["state"]``
(used only here, never by a controller).
"""
from __future__ import annotations

import cmath
import math

import gymnasium as gym
import numpy as np
import pytest

import qtoc_envs  # noqa: F401  (registers the envs)
from baselines.flux_observer import CurrentModelFluxObserver, EncoderSpeed
from baselines.registry import make
from qtoc_envs.physics.params import H_CONTINUOUS, H_FINITE, IMParams

M = IMParams()
W50 = 2 * math.pi * 50
COUNT = 2 * math.pi / 4096            # one quadrature count of the 1024-line encoder [rad el.], p = 1


def _steady_run(rotation: str, h: float, n: int) -> complex:
    """Observer fed the zero-slip steady state at ω = 2π·50 (|ψ| = 0.6 Wb, i⃗ = ψ⃗/L_m)."""
    obs = CurrentModelFluxObserver(M, h, rotation)
    obs.reset(0.6, 0.0)
    i_mag = 0.6 / M.L_m
    for k in range(n):
        th = W50 * h * k
        obs.update(i_mag * math.cos(th), i_mag * math.sin(th), W50 * h)
    return complex(obs.psi_alpha, obs.psi_beta) * cmath.exp(-1j * W50 * h * n)


@pytest.mark.parametrize("h", [H_FINITE, H_CONTINUOUS])
def test_rotor_frame_euler_holds_the_flux_at_speed_and_the_literal_b2_does_not(h):
    """At 2π·50 rad/s the stationary-frame Euler (B.2) settles to the recursion's fixed point
    a L_m I/(e^{jωh} − (1 − a) − jωh) (a = h/τ_r): 1.46× (30.725 µs), 1.89× (46.088 µs) the true
    0.6 Wb; the rotor-frame Euler with the exact rotation stays on 0.6 Wb."""
    a, w = h / M.tau_r, W50 * h
    n = int(10 / (a - w * w / 2))                          # 10 time constants of the (B.2) recursion
    exact = _steady_run("exact", h, n)
    assert abs(exact - 0.6) <= 1e-6
    euler = _steady_run("euler", h, n)
    fixed = a * 0.6 / (cmath.exp(1j * w) - (1 - a) - 1j * w)
    assert abs(euler - fixed) <= 1e-3 * abs(fixed)         # what the literal (B.2) computes
    assert abs(fixed) / 0.6 - 1 >= 0.4                     # ≥ 40 % too high


@pytest.fixture(scope="module")
def speed_run():
    """IMSpeed step, measured mode, SQTOC with its observer; a second, standalone observer
    starts from ψ̂ = 0 (0.6 Wb wrong) and one runs the literal (B.2). Returns arrays."""
    env = gym.make("qtoc/IMSpeed-v0", actuation="continuous", observation="measured")
    policy = make("sqtoc", env)
    names = env.unwrapped.observation_names
    scale = env.unwrapped.core.obs_scale
    j = {n: names.index(n) for n in ("i_alpha", "i_beta", "cos_theta", "sin_theta")}
    obs, info = env.reset(seed=0, options={"scenario": "step"})
    policy.reset()
    cold = CurrentModelFluxObserver(M, env.unwrapped.sampling_time)
    literal = CurrentModelFluxObserver(M, env.unwrapped.sampling_time, "euler")
    enc = EncoderSpeed(M, env.unwrapped.sampling_time)
    rows, prev, done = [], None, False
    while not done:
        o = obs * scale
        enc.update(o[j["cos_theta"]], o[j["sin_theta"]])
        if prev is None:
            literal.reset_steady(o[j["i_alpha"]], o[j["i_beta"]])
        else:
            cold.update(*prev, enc.dtheta)
            literal.update(*prev, enc.dtheta)
        prev = (o[j["i_alpha"]], o[j["i_beta"]])
        action, _ = policy.predict(obs)                     # its observer now holds ψ̂[n], ω̂[n]
        s = info["state"]
        true = complex(s["psi_alpha"], s["psi_beta"])
        inner = complex(policy.observer.psi_alpha, policy.observer.psi_beta)
        rows.append((info["time"], abs(true), abs(complex(cold.psi_alpha, cold.psi_beta) - true),
                     abs(complex(literal.psi_alpha, literal.psi_beta) - true), s["omega"],
                     policy.encoder.omega, abs(inner - true)))
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return np.array(rows)


def test_observer_converges_to_the_true_flux_in_simulation(speed_run):
    """Error dynamics of (B.1) in rotor coordinates: |ψ̂ − ψ| decays as e^{−t/τ_r} whatever the
    speed (the run accelerates 0 → 2π·50 rad/s); the controller's own observer, started from
    the standstill steady state, stays within 0.5 % of the flux."""
    t, err_cold = speed_run[:, 0], speed_run[:, 2]
    bound = 0.6 * np.exp(-t / M.tau_r) * 1.01 + 2e-3
    assert np.all(err_cold <= bound)
    assert err_cold[-1] <= 0.6 * math.exp(-t[-1] / M.tau_r) * 1.01 + 1e-3
    assert err_cold[-1] < 0.02 * err_cold[0]
    assert np.all(speed_run[:, 6] <= 0.005 * 0.6)


def test_literal_b2_drifts_away_at_speed(speed_run):
    t, err_literal, w = speed_run[:, 0], speed_run[:, 3], speed_run[:, 4]
    assert np.all(err_literal[w < 1.0] <= 2e-3)              # exact at standstill
    assert err_literal[-1] >= 0.3                            # ≥ 50 % off at 2π·50 rad/s


def test_speed_estimate_tracks_the_true_speed(speed_run):
    """The tracking estimate from the encoder (no lag under the 800 rad/s² acceleration)."""
    t, w, w_hat = speed_run[:, 0], speed_run[:, 4], speed_run[:, 5]
    after = t > 0.02
    assert np.max(np.abs(w_hat[after] - w[after])) <= 0.5
    assert np.mean(np.abs(w_hat[t > 0.5] - w[t > 0.5])) <= 0.02


# ----------------------------------------------------------------------------- synthetic encoder
def _encoder_samples(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.floor(theta / COUNT) * COUNT
    return np.cos(q), np.sin(q)


def test_tracking_observer_estimates_speed_and_load_from_counts():
    """θ under constant torque 4 N m and load 1.5 N m, quantised to encoder counts."""
    h, T_e, T_l = H_FINITE, 4.0, 1.5
    n = int(0.3 / h)
    t = np.arange(n) * h
    accel = M.p / M.J_m * (T_e - T_l)
    omega = 20.0 + accel * t
    c, s = _encoder_samples(0.3 + 20.0 * t + 0.5 * accel * t * t)
    enc = EncoderSpeed(M, h)
    est = np.array([enc.update(c[k], s[k], T_e) for k in range(n)])
    late = t > 0.2
    assert np.max(np.abs(est[late] - omega[late])) <= 0.05
    assert enc.load == pytest.approx(T_l, abs=0.05)


def test_difference_quotient_is_within_one_count_per_window():
    h, window = H_CONTINUOUS, 32
    n = 500
    t = np.arange(n) * h
    c, s = _encoder_samples(-1.0 + 100.0 * t)
    enc = EncoderSpeed(M, h, "difference", window=window)
    for k in range(n):
        w = enc.update(c[k], s[k])
    assert abs(w - 100.0) <= COUNT / (window * h) + 1e-9
    assert enc.theta == pytest.approx(-1.0 + 100.0 * t[-1], abs=COUNT)     # unwrapped through ±π


def test_frame_helpers_and_bad_arguments():
    obs = CurrentModelFluxObserver(M, H_FINITE)
    obs.reset_steady(0.0, 2.0)
    assert obs.magnitude == pytest.approx(2.0 * M.L_m)
    assert obs.angle == pytest.approx(math.pi / 2)
    assert obs.to_dq(0.0, 3.0) == pytest.approx((3.0, 0.0))          # (B.4): along the flux = d
    with pytest.raises(ValueError, match="rotation"):
        CurrentModelFluxObserver(M, H_FINITE, "trapezoid")
    with pytest.raises(ValueError, match="h"):
        CurrentModelFluxObserver(M, -1.0)
    with pytest.raises(ValueError, match="params"):
        CurrentModelFluxObserver("IM", H_FINITE)
    with pytest.raises(ValueError, match="method"):
        EncoderSpeed(M, H_FINITE, "pll")
    with pytest.raises(ValueError, match="window"):
        EncoderSpeed(M, H_FINITE, "difference", window=0)
    with pytest.raises(ValueError, match="bandwidth"):
        EncoderSpeed(M, H_FINITE, bandwidth=1e6)


@pytest.mark.parametrize("rotation", ["exact", "euler"])
def test_peek_is_the_next_update_without_taking_it(rotation):
    """``peek`` (the delay compensation's ψ̂[n+1]) returns what ``update`` then gives, and leaves
    the estimate where it was; the reference is the closed form of the rotor-frame Euler step
    ψ̂⁺ = e^{jΔθ}((1 − a)ψ̂ + aL_m i⃗) (complex phasors) for ``exact``."""
    obs = CurrentModelFluxObserver(M, H_FINITE, rotation)
    obs.reset(0.31, -0.12)
    i_a, i_b, dth = 7.5, 2.25, W50 * H_FINITE
    got = obs.peek(i_a, i_b, dth)
    assert (obs.psi_alpha, obs.psi_beta) == (0.31, -0.12)
    if rotation == "exact":
        a = H_FINITE / M.tau_r
        ref = cmath.exp(1j * dth) * ((1 - a) * complex(0.31, -0.12) + a * M.L_m * complex(i_a, i_b))
        assert got == pytest.approx((ref.real, ref.imag), rel=1e-12)
    assert obs.update(i_a, i_b, dth) == got
