"""The controllers' tuned constants: one frozen dataclass each, the default the controller's own
behaviour, another value a different closed loop, a wrong type a TypeError naming ``tuning``."""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401
from baselines.foc import SpeedPITuning
from baselines.im import IMFOCTuning
from baselines.pmsm import PMSMFOCTuning
from baselines.ti import TITuning
from baselines.torsion import TwoMassDriveTuning, TwoMassPISpeedTuning

CASES = [
    # (policy, env id, actuation, tuning class, a changed field)
    ("sqtoc", "qtoc/TripleIntegrator-v0", "continuous", TITuning, {"lqr_horizon": 6.0}),
    ("foc", "qtoc/IMFlux-v0", "continuous", IMFOCTuning, {"flux_bandwidth": 2 * np.pi * 5}),
    ("pi_cs_mpc", "qtoc/IMSpeed-v0", "continuous", SpeedPITuning, {"omega_n": 2 * np.pi * 3}),
    ("foc", "qtoc/PMSMTorque-v0", "continuous", PMSMFOCTuning, {"current_bandwidth": 2 * np.pi * 200}),
    ("pi_cs_mpc", "qtoc/PMSMSpeed-v0", "continuous", SpeedPITuning, {"omega_n": 2 * np.pi * 3}),
    ("sqtoc", "qtoc/TwoMassTorsion-v0", "finite", TwoMassDriveTuning, {"lqr_exit": 1.0}),
    ("pi_sqtoc", "qtoc/TwoMassTorsion-v0", "finite", TwoMassPISpeedTuning, {"pi_margin": 0.5}),
]


def _actions(name, env_id, actuation, **kwargs):
    """The actions of the thesis step's whole episode."""
    env = gym.make(env_id, actuation=actuation)
    policy = baselines.make(name, env, **kwargs)
    obs, _ = env.reset(seed=0, options={"scenario": "step"})
    out = []
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        out.append(np.array(action, dtype=np.float64).copy())
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    return np.array(out)


@pytest.mark.parametrize("name,env_id,actuation,cls,change", CASES, ids=[f"{c[1].split('/')[1]}-{c[0]}" for c in CASES])
def test_tuning_dataclass_is_the_controllers_own(name, env_id, actuation, cls, change):
    default = _actions(name, env_id, actuation)
    assert np.array_equal(_actions(name, env_id, actuation, tuning=cls()), default)
    changed = _actions(name, env_id, actuation, tuning=dataclasses.replace(cls(), **change))
    assert changed.shape == default.shape and not np.array_equal(changed, default)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(cls(), next(iter(change)), 1.0)
    with pytest.raises(TypeError, match="tuning"):
        baselines.make(name, gym.make(env_id, actuation=actuation), tuning={"omega_n": 1.0})



@pytest.mark.parametrize("name,env_id,actuation,cls,change", CASES, ids=[f"{c[1].split('/')[1]}-{c[0]}" for c in CASES])
def test_every_tuned_constant_is_a_positive_finite_number(name, env_id, actuation, cls, change):
    """The tuned constants were taken as given: ``IMFOCTuning(slip_flux_floor=0)`` (a floor
    turned off) was built and its first decision a ZeroDivisionError (the slip divides by the
    floored flux, zero at the start), NaN likewise, ``True`` was 1. Every field of every
    tuning is a positive finite number (each also has its own range where it has one)."""
    env = gym.make(env_id, actuation=actuation)
    for f in dataclasses.fields(cls):
        for value, error, text in [(0.0, ValueError, "expected a positive number"),
                                   (float("nan"), ValueError, "expected a finite number"),
                                   (True, TypeError, "expected a real number"), ("1", TypeError, "expected a real number")]:
            with pytest.raises(error, match=rf"^tuning\.{f.name}: {text}"):
                baselines.make(name, env, tuning=dataclasses.replace(cls(), **{f.name: value}))
    baselines.make(name, env, tuning=dataclasses.replace(cls(), **{k: np.float32(v) for k, v in change.items()}))
