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
import pytest

import baselines
import qtoc_envs
from benchmarks.episode import run_case
from benchmarks.scenarios import cases
from qtoc_envs.core import default_sampling_time

DELAY_FACTOR = 1.05

#: (env short name, actuation, observation, policy, setting) that cannot meet the criterion.
KNOWN = {
    ("PMSMTorque", "finite", "full", "fs_mpc_current", "delay"):
        "the 12-sample step (0.369 ms) becomes 14 samples (0.430 ms > 0.418 ms): the pending v_0 "
        "of the first period loses 0.12 N m to the back-emf and the FS current path lands 0.1 N m "
        "short of the band edge at sample 13; the torque FS-MPC (fs_mpc) makes it in 13",
    ("PMSMTorque", "finite", "measured", "fs_mpc_current", "delay"):
        "as with the full observation (the same 12 → 14 samples on the EKF)",
    ("IMFlux", "finite", "measured", "fs_mpc", "delay"):
        "on the App. B flux observer and the encoder speed observer: 49.93 ms against 1.05 × 46.67 "
        "+ h = 49.04 ms (with the full observation 47.10 against 47.07 ms)",
    ("TwoMassTorsion", "finite", "measured", "sqtoc", "delay"):
        "on the EKF: 15.18 ms against 1.05 × 14.38 + h = 15.13 ms",
    ("TwoMassTorsion", "finite", "measured", "sqtoc", "h/2"):
        "on the EKF the step takes 14.4 ms of the 20 ms episode at the default h; at h/2 its band "
        "is held from 36.8 ms, after the episode",
    ("TwoMassTorsion", "continuous", "measured", "sqtoc", "h/2"):
        "on the EKF the step takes 18.2 ms of the 20 ms episode at the default h; at h/2 its band "
        "is held from 20.3 ms (0.18 N m off at the episode's end)",
    ("TwoMassTorsion", "continuous", "measured", "sqtoc", "2h"):
        "on the EKF the step takes 18.2 ms of the 20 ms episode at the default h; at 2h its band "
        "is held from 20.5 ms",
    ("AbstractTwoMass", "finite", "full", "sqtoc", "2h"):
        "at 2h the finite steps move x_0 by δ = 2hû/τ_0 = 1.84 N m: the lattice levels 5δ = 9.18 and "
        "6δ = 11.02 straddle x̂_0 = 10.24, so x_0^ss = σx_3* = 9.6 cannot be held (nor dithered "
        "around) inside |x_0| ≤ x̂_0",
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
