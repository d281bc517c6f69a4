"""Compiled code never sees an unchecked shape (issue 12, B10's class of bug).

Every numba kernel a policy's ``predict`` reaches takes arrays sized by the policy's
constructor, the checked observation (``baselines.registry.check_observation``) or the
guarded assembly of the measured adapter; the kernels that take caller arrays check their
shapes and raise ValueError. The slow test runs every registered policy with numba's bounds
checking switched on (``NUMBA_BOUNDSCHECK=1``, fresh cache), on the env's own trajectories
and on random observations inside the box: an out-of-bounds access would be an IndexError.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from baselines.di import fs_costs
from baselines.ekf import linearise
from baselines.im import speed_flux_cost
from qtoc_envs.physics.params import PMSMParams

ROOT = Path(__file__).resolve().parents[1]


def test_kernels_that_take_caller_arrays_check_their_shapes():
    pred3 = np.zeros((7, 3))
    calls = [lambda: speed_flux_cost(pred3, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 1.0, 1.0, 1.0, 10.0, 10.0, 0.1,
                                     0.9, 2, 0.1, 1e-4),
             lambda: fs_costs(np.zeros(3), np.zeros(2), 1.0, 1.0, 0.0)]
    for call in calls:
        with pytest.raises(ValueError, match="must be|differ in length"):
            call()
    kernel = PMSMParams().kernel()
    for p, y2, v in ((np.zeros(4), np.zeros(2), np.zeros(2)), (np.zeros(3), np.zeros(3), np.zeros(2)),
                     (np.zeros(3), np.zeros(2), np.zeros(1))):
        with pytest.raises(ValueError, match="expected shape"):
            linearise("pmsm", p, y2, v, kernel, 1e-4)


_AUDIT = textwrap.dedent("""
    import numpy as np, gymnasium as gym, qtoc_envs, baselines
    rng = np.random.default_rng(0)
    runs = 0
    for env_id, act, mode, command, name in baselines.registry.combinations():
        env = gym.make(env_id, actuation=act, observation=mode, command=command)
        bound = env.unwrapped.core.obs_bound
        p = baselines.make(name, env)
        obs, _ = env.reset(seed=1)
        for _ in range(40):                       # the env's own trajectory
            a, _ = p.predict(obs)
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
        if name != "optimal_bi":                  # its table size follows the error
            for _ in range(40):                   # anything inside the box
                o = (rng.uniform(-1, 1, bound.shape) * bound).astype(np.float32)
                try:
                    p.predict(o)
                except ValueError as exc:
                    assert str(exc).startswith("reference:"), exc
        runs += 1
    print("audited", runs)
""")


@pytest.mark.slow
def test_every_policy_under_numba_bounds_checking(tmp_path):
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", _AUDIT], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=3000)
    assert done.returncode == 0, done.stderr[-4000:]
    assert done.stdout.startswith("audited ")
