"""PMSMPosition (Fig 9.1): TI SQTOC → CS-MPC / FS-MPC torque. The −3 → 3 rad step against the
STPM minimum for the TI approximation (9.5), the limits ω̂ and T̂_e, the load step (Fig 9.6)."""
import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401
from baselines import stpm
from qtoc_envs.physics.params import OMEGA_MAX_POSITION, T_MAX_PMSM_SPEED, TIParams


def _run(actuation, scenario, seconds):
    env = gym.make("qtoc/PMSMPosition-v0", actuation=actuation)
    u = env.unwrapped
    core = u.core
    policy = baselines.make("sqtoc", env)
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    band = info["band"]["theta"]                          # the env's band
    rows = []
    for _ in range(int(seconds / core.h)):
        obs, _, term, _, _ = env.step(policy.predict(obs)[0])
        assert not term
        sig = core.task.signals(u._batch.x, core.params)
        rows.append((sig["theta"][0] - u._batch.ref[0, 0], sig["omega"][0], sig["T_e"][0], sig["i_mag"][0],
                     policy.last_torque_ref - core.load_now(u._batch)[0]))
    return core, band, np.array(rows)


@pytest.mark.parametrize("actuation", ["continuous", "finite"])
def test_step_within_10_percent_of_stpm(actuation):
    core, band, r = _run(actuation, "step", 0.11)
    t = core.h * np.arange(1, len(r) + 1)
    t_sq = stpm.settle_time(t, r[:, 0], band)
    ti = TIParams.from_pmsm_position(core.params, T_MAX_PMSM_SPEED, OMEGA_MAX_POSITION, actuation)
    t_star = stpm.solve(ti, (0.0, 0.0, -3.0), 3.0).band_time(2, 3.0, band)
    assert abs(t_sq / t_star - 1) <= 0.10, (t_sq, t_star)
    assert np.max(np.abs(r[:, 1])) <= OMEGA_MAX_POSITION
    assert np.max(np.abs(r[:, 2])) <= T_MAX_PMSM_SPEED * (1 + 1e-3)
    assert np.max(r[:, 3]) <= 10.0
    # no chattering after band entry: sign changes of the torque reference (relative to the
    # load, dead zone 2 % of T̂_e)
    k = int(round(t_sq / core.h))
    lev = np.sign(r[k:, 4]) * (np.abs(r[k:, 4]) > 0.02 * T_MAX_PMSM_SPEED)
    nz = lev[lev != 0]
    assert int(np.sum(nz[1:] != nz[:-1])) <= 6


def test_load_step_rejected():
    """Held at θ* = 3 rad, T_l 0 → 5 N m at 5 ms: θ stays within its band (0.05 rad)."""
    core, band, r = _run("continuous", "load_step", 0.03)
    assert np.max(np.abs(r[:, 0])) <= band
    assert abs(r[-1, 0]) <= 0.1 * band
