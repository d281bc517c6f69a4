"""PMSMTorque full-model bounds (benchmarks.pmsm_bounds): the relaxation's certified lower
bound never exceeds the nonlinear upper estimate, the upper estimate's voltages replayed in
the env reach the band when it says, and no reference controller beats the lower bound."""
import math

import numpy as np
import pytest

from benchmarks import pmsm_bounds as pb
from benchmarks.admissibility import tolerance
from benchmarks.bounds import CERTIFIED
from benchmarks.episode import _start, case_bound, case_steps, make_env, run_case
from benchmarks.scenarios import cases

POLICIES = {"finite": ("fs_mpc", "fs_mpc_current", "random"), "continuous": ("cs_mpc", "foc", "random")}


def _torque_case(case, excess_pct: float | None = None) -> pb.TorqueCase:
    """The relaxation's case of ``case``; ``excess_pct`` default: the admissibility tolerance."""
    env = make_env(case)
    core = env.unwrapped.core
    sig, ref, bands, _, _ = _start(env, case)
    env.close()
    if excess_pct is None:
        excess_pct = tolerance(case.actuation, case.env_id)
    return pb.TorqueCase(core.params, sig["omega"], sig["theta"], (sig["i_alpha"], sig["i_beta"]), core.h,
                         case_steps(case, core.h), ref["T_e"], bands["T_e"], excess_pct)


def test_the_lower_bound_admits_the_admissible_current_excess():
    """The relaxation bounds every admissible run: on the thesis finite step, with the current
    circle widened by the finite tolerance (10 %, a run of FS-MPC lands up to 6.1 % past î) the
    band can be entered in 11 samples; within î itself it takes 12, the time fs_mpc_current
    reaches. The bound never rises with the admitted excess, and it is the figure the benchmark
    uses."""
    (case,) = cases("thesis", ["PMSMTorque"], ["finite"])
    assert tolerance("finite", case.env_id) == 10.0
    strict, admitted = pb.lower_bound(_torque_case(case, 0.0)), pb.lower_bound(_torque_case(case))
    assert (strict.samples, admitted.samples) == (12, 11)
    assert case_bound(case, "lp")["t_min_band"] == pytest.approx(admitted.time, rel=1e-12)
    assert pb.lower_bound(_torque_case(case, 2.0)).samples in (11, 12)
    with pytest.raises(ValueError, match="excess_pct"):
        _torque_case(case, -1.0)


@pytest.mark.parametrize("field, value, message", [
    ("band", -0.1, "band: expected a positive number"),       # was the bound of band 0.1
    ("band", 0.0, "band: expected a positive number"),
    ("band", math.inf, "band: expected a finite number"),     # was 0
    ("T_ref", math.nan, "T_ref: expected a finite number"),   # was "no bound"
    ("h", 0.0, "h: expected a positive number"),
    ("h", math.nan, "h: expected a finite number"),           # was linprog's "A_eq must not contain"
    ("steps", -3, "steps: expected an integer in [1, "),      # was numpy's "negative dimensions"
    ("omega", math.nan, "omega: expected a finite number"),
    ("theta0", math.inf, "theta0: expected a finite number"),  # was "math domain error"
    ("i0", (0.0,), "i0: expected (i_alpha, i_beta)"),
    ("i0", (math.nan, 0.0), "i0: expected (i_alpha, i_beta)"),
])
def test_a_torque_case_that_is_not_a_case_is_refused_naming_the_field(field, value, message):
    from qtoc_envs.physics.params import PMSMParams

    args = dict(m=PMSMParams(), omega=0.0, theta0=0.0, i0=(0.0, 0.0), h=30.725e-6, steps=20, T_ref=5.0, band=0.1,
                excess_pct=10.0)
    with pytest.raises((ValueError, TypeError)) as e:
        pb.TorqueCase(**{**args, field: value})
    assert message in str(e.value)


def test_dq_step_matches_the_env_integrator():
    """One period of the exact dq step against the env's RK4 αβ integration (held speed)."""
    import gymnasium as gym
    env = gym.make("qtoc/PMSMTorque-v0", actuation="continuous")
    _, info = env.reset(seed=5)
    u = env.unwrapped
    x = np.array([info["state"][n] for n in u.core.state_names])
    m, h = u.core.params, u.core.h
    i_a, i_b, w, th = x
    Phi, Gam, g = pb.dq_step(m, w, h)
    a = np.array([0.3, -0.4])
    _, _, _, _, info2 = env.step(a)
    v = a * 2 * m.v_dc / 3
    R = lambda t: np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])   # noqa: E731
    i_dq = R(-th) @ [i_a, i_b]
    nxt = Phi @ i_dq + Gam @ (R(-th) @ v) + g
    got = R(-(th + w * h)) @ [info2["state"]["i_alpha"], info2["state"]["i_beta"]]
    assert np.allclose(nxt, got, atol=1e-9)


def test_band_polygon_contains_the_band_set():
    """Every point of S = {|i| ≤ i_max, |T_e − T*| ≤ band} on a fine grid lies in the polygon."""
    from qtoc_envs.physics import params as P
    m = P.PMSMParams()
    for T_ref, band in ((10.24, 0.918), (-4.0, 0.918), (0.5, 0.918)):
        C, b = pb.band_polygon(m, T_ref - band, T_ref + band, m.i_max)
        g = np.linspace(-m.i_max, m.i_max, 801)
        d, q = np.meshgrid(g, g)
        pts = np.c_[d.ravel(), q.ravel()]
        T = pb.torque(m, pts[:, 0], pts[:, 1])
        inside = (np.hypot(pts[:, 0], pts[:, 1]) <= m.i_max) & (np.abs(T - T_ref) <= band)
        assert inside.any()
        assert np.all(pts[inside] @ C.T <= b + 1e-12)


def test_upper_estimate_replayed_in_the_env(monkeypatch):
    """The thesis step (continuous): the upper estimate's voltages, replayed as actions
    v_αβ/(2v_dc/3), give t_target = the upper estimate in the env's own metric."""
    (case,) = [c for c in cases("thesis", ["PMSMTorque"], ["continuous"])]
    c = _torque_case(case)
    lo = pb.lower_bound(c)
    up = pb.upper_estimate(c, lo)
    assert lo.time <= up.time
    actions = up.voltages / (2 * c.m.v_dc / 3)

    class Replay:
        def __init__(self):
            self.k = 0

        def reset(self):
            self.k = 0

        def predict(self, obs, deterministic=True):
            a = actions[min(self.k, len(actions) - 1)]
            self.k += 1
            return a.astype(np.float32), None

    import benchmarks.policies as policies
    replay = Replay()
    monkeypatch.setattr(policies, "build", lambda spec, env: replay)
    row = run_case(case, "replay")
    assert row["status"] == "ok", row.get("traceback")
    assert row["t_target"] == pytest.approx(up.time, abs=1e-12)
    assert row["violations"] == 0


def _check(case) -> int:
    b = case_bound(case, "lp")
    assert b["band_kind"] == CERTIFIED
    assert b["t_min_model"] <= b["t_min_model_upper"]
    compared = 0
    for spec in POLICIES[case.actuation]:
        row = run_case(case, spec)
        assert row["status"] == "ok", row.get("traceback")
        t = row["t_target"]
        if t is not None and math.isfinite(t):
            assert t >= b["t_min_band"] - 1e-12, (case.key, spec, t, b["t_min_band"])
            compared += 1
    return compared


@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_no_controller_beats_the_lower_bound(actuation):
    """Thesis step and random seeds 0–2: lower ≤ upper, no policy below the lower bound."""
    todo = cases("thesis", ["PMSMTorque"], [actuation]) + cases("random", ["PMSMTorque"], [actuation], 3)
    assert sum(_check(c) for c in todo) >= 4


@pytest.mark.slow
@pytest.mark.parametrize("actuation", ["finite", "continuous"])
def test_no_controller_beats_the_lower_bound_sweep(actuation):
    assert sum(_check(c) for c in cases("random", ["PMSMTorque"], [actuation], 20, 3)) >= 20
