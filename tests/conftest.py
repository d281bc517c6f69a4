"""Shared test fixtures and helpers (test modules import helpers from here, never from each other).

* The bounds cache (``benchmarks.bound_cache``) goes to a temporary folder, so tests neither
  read the shipped thesis bounds nor write into the repository.
* :func:`rollout`: one episode of a policy on a scalar env, the one rollout helper; and
  :func:`run_actions` for a fixed action sequence.
* :func:`settle_index`: where a boolean "outside the band" series stops being True.
* Vector-env equivalence (:func:`run_equivalence`, :func:`assert_same_step`): the vector env
  and the compiled kernel against scalar envs and the NumPy reference.
* Abstract-system SQTOC against the STPM optimum (:func:`sqtoc_vs_stpm`, :func:`lattice_ratios`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import pytest

import baselines
import qtoc_envs  # noqa: F401  (registers the ids)
from baselines import stpm
from qtoc_envs.env import ENV_CLASSES


@pytest.fixture(autouse=True, scope="session")
def _bounds_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("QTOC_BOUNDS_CACHE", str(tmp_path_factory.mktemp("bound_cache")))
    yield
    mp.undo()


# ----------------------------------------------------------------------------- rollouts
@dataclass
class Rollout:
    """One episode: ``states`` (N+1, n_state) from the reset on (SI, ``env.unwrapped.state_names``),
    ``infos`` and ``actions`` per step, ``terminated``/``truncated`` of the last step."""

    states: np.ndarray
    infos: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False

    def signals(self, env) -> dict:
        """The task's signals (T_e, |i|, …) of the states after each step (without the reset's)."""
        core = env.unwrapped.core
        return core.task.signals(self.states[1:], core.params)


def rollout(env, policy, n: int | None = None, *, seed: int = 0, options: dict | None = None,
            stop_on_truncation: bool = False) -> Rollout:
    """Reset ``env`` (``seed``, ``options``) and ``policy``, then step ``policy.predict`` for at
    most ``n`` steps (default the env's ``max_episode_steps``), stopping when the episode
    terminates (or, with ``stop_on_truncation``, truncates)."""
    obs, info = env.reset(seed=seed, options=options)
    policy.reset()
    names = env.unwrapped.state_names
    states = [[info["state"][k] for k in names]]
    out = Rollout(np.empty(0))
    n = env.unwrapped.core.max_episode_steps if n is None else n
    for _ in range(n):
        action, _ = policy.predict(obs)
        obs, _, out.terminated, out.truncated, info = env.step(action)
        states.append([info["state"][k] for k in names])
        out.infos.append(info)
        out.actions.append(action)
        if out.terminated or (stop_on_truncation and out.truncated):
            break
    out.states = np.array(states)
    return out


def episode_returns(env, policy, n: int, seed: int) -> list[tuple[float, int]]:
    """(return, length) of ``n`` whole episodes of ``policy`` on ``env``, the first reset with
    ``seed`` and the others without (as a ``DummyVecEnv`` seeded with ``seed`` resets)."""
    out = []
    for k in range(n):
        obs, _ = env.reset(seed=seed if k == 0 else None)
        policy.reset()
        total, done, length = 0.0, False, 0
        while not done:
            obs, r, term, trunc, _ = env.step(policy.predict(obs)[0])
            total, done, length = total + r, term or trunc, length + 1
        out.append((total, length))
    return out


def run_actions(env, actions) -> list[tuple]:
    """Step ``env`` through ``actions`` until it terminates or truncates; the step tuples."""
    out = []
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def settle_index(outside: np.ndarray) -> int | None:
    """First sample after which ``outside`` is False to the end (None: never)."""
    if outside[-1]:
        return None
    bad = np.nonzero(outside)[0]
    return 0 if bad.size == 0 else int(bad[-1]) + 1


#: Shaft resonance f_c of Table 10.1 [Hz] (the two-mass drive's oscillation to look for).
TWO_MASS_F_C = 52.642


def fc_amplitude(y: np.ndarray, h: float, t0: float, t1: float) -> float:
    """Largest Hann-windowed FFT amplitude of y over [t0, t1) [s] in 0.8–1.2 f_c (units of y)."""
    seg = y[int(round(t0 / h)):int(round(t1 / h))]
    seg = seg - seg.mean()
    w = np.hanning(seg.size)
    amp = np.abs(np.fft.rfft(seg * w)) * 2 / w.sum()
    f = np.fft.rfftfreq(seg.size, h)
    return float(amp[(f > 0.8 * TWO_MASS_F_C) & (f < 1.2 * TWO_MASS_F_C)].max())


# ----------------------------------------------------------------------------- vector equivalence
#: Episode length of the equivalence runs: short, so every run goes through several autoresets.
EQUIVALENCE_STEPS = 12


def random_actions(space, rng, n):
    if isinstance(space, gym.spaces.Discrete):
        return rng.integers(0, space.n, size=n)
    return rng.uniform(-1.0, 1.0, size=(n,) + space.shape).astype(np.float32)


def short_episodes(kwargs):
    """``kwargs`` with ``episode_time`` of :data:`EQUIVALENCE_STEPS` samples at the env's h."""
    from qtoc_envs.core import default_sampling_time

    h = kwargs.get("sampling_time", default_sampling_time(kwargs.get("actuation", "finite")))
    return {**kwargs, "episode_time": EQUIVALENCE_STEPS * h}


def scalar_env(env_id, **kwargs):
    """The scalar env of :func:`run_equivalence`: episodes of EQUIVALENCE_STEPS samples."""
    return ENV_CLASSES[env_id](**short_episodes(kwargs))


def assert_close(a, b):
    assert np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=1e-12, atol=1e-12), (a, b)


def check_vector_info(vinfo, sinfo, i):
    """Sub-env i's part of a vector info equals the scalar info (keys and values)."""
    for key, value in sinfo.items():
        assert vinfo["_" + key][i], key
        if isinstance(value, dict):
            check_vector_info(vinfo[key], value, i)
        elif value is None or isinstance(value, str):
            assert vinfo[key][i] == value, key
        else:
            assert_close(vinfo[key][i], value)
    for key in vinfo:
        if not key.startswith("_") and key not in ("final_obs", "final_info"):
            assert vinfo["_" + key][i] == (key in sinfo), key


def run_equivalence(env_id, n, steps, mode="next_step", **kwargs):
    venv = gym.make_vec(env_id, num_envs=n, autoreset_mode=mode, **short_episodes(kwargs))
    envs = [scalar_env(env_id, **kwargs) for _ in range(n)]
    seed = 100
    vobs, vinfo = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        obs, info = env.reset(seed=seed + i)
        np.testing.assert_array_equal(vobs[i], obs)
        check_vector_info(vinfo, info, i)
    rng = np.random.default_rng(7)
    pending_reset = np.zeros(n, dtype=bool)
    resets = 0
    for _ in range(steps):
        actions = random_actions(venv.single_action_space, rng, n)
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions)
        for i, env in enumerate(envs):
            if pending_reset[i]:                      # NEXT_STEP: this step is sub-env i's reset
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
                pending_reset[i] = False
                resets += 1
            else:
                obs, rew, term, trunc, info = env.step(actions[i])
                if mode == "same_step" and (term or trunc):
                    np.testing.assert_allclose(vinfo["final_obs"][i], obs, rtol=0, atol=1e-6)
                    check_vector_info(vinfo["final_info"], info, i)
                    obs, info = env.reset()
                    resets += 1
                elif term or trunc:
                    pending_reset[i] = True
            np.testing.assert_allclose(vobs[i], obs, rtol=0, atol=1e-6)
            assert_close(vrew[i], rew)
            assert vterm[i] == term and vtrunc[i] == trunc
            check_vector_info(vinfo, info, i)
    assert resets >= n, "the run should go through autoresets"
    return venv


def assert_same_step(o1: dict, o2: dict, fast, ref, cfg) -> None:
    """The compiled step's outputs ``o1`` and batch ``fast`` equal the NumPy reference's."""
    assert o1.keys() == o2.keys()
    for key in o1:
        if o2[key] is None:
            assert o1[key] is None, key
            continue
        v1 = np.asarray(o1[key], dtype=float)
        v2 = np.asarray(o2[key], dtype=float).reshape(v1.shape)
        assert np.allclose(v1, v2, rtol=1e-12, atol=1e-9 if key == "obs" else 1e-12), (cfg, key)
    for field in ("x", "t", "steps", "pending", "dwell"):
        assert np.allclose(getattr(fast, field), getattr(ref, field), rtol=1e-12, atol=1e-12), field


# ----------------------------------------------------------------------------- abstract SQTOC vs STPM
def finite_lattice_limits(core, x0: float) -> tuple[float, float]:
    """(lo, hi): the extreme x_0 levels x_0 + jδ inside ±x̂_0 that finite steps δ = hû/τ_0 reach."""
    p = core.params
    dl = core.h * p.u_max / p.tau0
    return (x0 - math.floor((p.x0_max + x0) / dl + 1e-9) * dl,
            x0 + math.floor((p.x0_max - x0) / dl + 1e-9) * dl)


def sqtoc_vs_stpm(env_id: str, actuation: str, seeds, index: int, lattice: bool = False):
    """Closed loop of the registered "sqtoc" over seeded random resets of an abstract env.

    Returns (ratios, changes): the time-to-target (the env's band) over the STPM optimum's
    band time per reset that starts outside its band, and the sign changes of the actuation
    after band entry (dead zone 1 % of û).  ``lattice``: the STPM on the finite actuation's
    own x_0 limits (:func:`finite_lattice_limits`) instead of ±x̂_0.
    """
    env = gym.make(env_id, actuation=actuation)
    core = env.unwrapped.core
    policy = baselines.make("sqtoc", env)
    um, name = core.u_max, f"x{index}"
    ratios, changes = [], []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        band = info["band"][name]                            # the env's band
        o = core.decode_observation(obs)
        if abs(o[name] - o[name + "_ref"]) <= band:
            continue                                        # starts inside its band
        limits = finite_lattice_limits(core, float(o["x0"])) if lattice else None
        res = stpm.solve(core.params, [o[f"x{i}"] for i in range(index + 1)], o[name + "_ref"], o["d"],
                         x0_limits=limits)
        t_star = res.band_time(index, o[name + "_ref"], band)
        policy.reset()
        n = int(1.3 * res.time / core.h) + 300
        err, u = [], []
        for _ in range(n):
            a = policy.predict(obs)[0]
            obs, _, term, _, _ = env.step(a)
            o = core.decode_observation(obs)
            err.append(o[name] - o[name + "_ref"])
            u.append(float(a[0]) * um if actuation == "continuous" else (int(a) - 1) * um)
            assert not term and abs(o["x0"]) <= core.params.x0_max + 1e-6
        t_sq = stpm.settle_time(core.h * np.arange(1, n + 1), np.array(err), band)
        ratios.append(t_sq / t_star)
        lev = np.array(u[int(round(t_sq / core.h)) - 1:] if np.isfinite(t_sq) else [])   # inf: never settled
        lev = np.sign(lev) * (np.abs(lev) > 0.01 * um)
        nz = lev[lev != 0]
        changes.append(int(np.sum(nz[1:] != nz[:-1])))
    return ratios, changes


def lattice_ratios(env_id: str, seed: int, index: int) -> tuple[float, float]:
    """Finite actuation moves x_0 by δ = hû/τ_0 per step, so from a reset x_0 can only hold the
    lattice levels x_0 + jδ inside ±x̂_0: lo and hi. Returns two STPM band times over the STPM
    band time with ±x̂_0, for the env's reset ``seed``:

    * relaxed: the optimistic x̂_0' = max(hi, −lo) on both sides;
    * lattice: the reachable limits (lo, hi) themselves.
    """
    env = gym.make(env_id, actuation="finite")
    core = env.unwrapped.core
    p = core.params
    obs, info = env.reset(seed=seed)
    o = core.decode_observation(obs)
    name = f"x{index}"
    ref, band = o[name + "_ref"], info["band"][name]
    x = [o[f"x{i}"] for i in range(index + 1)]
    lo, hi = finite_lattice_limits(core, float(o["x0"]))
    t_free = stpm.solve(p, x, ref, o["d"]).band_time(index, ref, band)
    relaxed = stpm.solve(dataclasses.replace(p, x0_max=max(hi, -lo)), x, ref, o["d"])
    lattice = stpm.solve(p, x, ref, o["d"], x0_limits=(lo, hi))
    assert relaxed.feasible and lattice.feasible
    return relaxed.band_time(index, ref, band) / t_free, lattice.band_time(index, ref, band) / t_free
