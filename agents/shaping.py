"""Potential-based shaping with the double integrator's analytic minimum time (a training wrapper).

With ``reward="time"`` (−1 per sample outside the band) and ``episode_end="target"`` the return
of an episode is −t_target/h: the time-optimal problem. Its value function is known in closed
form for the double integrator (5.1): the minimum time t*(e_0, e_1) of the constrained DI to the
target, :func:`qtoc_envs.physics.minimum_time.di_time` (the benchmark's bound). :class:`DITimeToGo` adds the potential-based shaping
term F = γ_s Φ(s′) − Φ(s) (Ng, Harada & Russell 1999) with Φ = −``weight``·t*/h [samples] to each
agent step's reward, Φ(s′) = 0 when the episode terminates (trip or target), Φ of the last
observation on truncation. With γ_s = 1 a terminated episode's shaping terms sum to −Φ(s_0), so
the undiscounted return changes by a constant per start state and the time-optimal policies stay
optimal; each step's shaped reward is minus the time that step loses against the optimum, so the
learner needs no long horizon (the agent's own γ can be short).

Φ is read from the observation (the policy's own inputs: x_0, x_1, x_1*, d and their scales,
``qtoc_envs.tasks``), e_0 = x_0 − d and e_1 = x_1 − x_1*, with the soft limit |x_0| ≤ x̂_0 of
the bound: a state beyond it is charged t* from the limit plus twice the time to return to it
(so the shaping never pays for breaking the limit; the env's ``limit_penalty`` still applies).

In a hyperparameter entry (rl-zoo3's ``vec_env_wrapper`` key, applied under ``VecNormalize``)::

    vec_env_wrapper:
      - agents.shaping.DITimeToGo: {gamma: 1.0, weight: 1.0}
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from qtoc_envs.physics.minimum_time import di_time

#: The env this shaping applies to (its bound is analytic).
ENV_ID = "qtoc/DoubleIntegrator-v0"


class DITimeToGo(VecEnvWrapper):
    """``venv`` (a qtoc/DoubleIntegrator-v0 vector env) with the time-to-go shaping term added to
    its rewards (module docstring). ``actuation``: the env's (sets û and h); ``gamma`` ∈ (0, 1]
    the shaping discount γ_s; ``weight`` ≥ 0 the weight of Φ."""

    def __init__(self, venv: VecEnv, actuation: str = "continuous", gamma: float = 1.0, weight: float = 1.0) -> None:
        for name, v in (("gamma", gamma), ("weight", weight)):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"{name}: expected a number, got {type(v).__name__}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma: expected the shaping discount in (0, 1], got {gamma!r}")
        if not (np.isfinite(weight) and weight >= 0.0):
            raise ValueError(f"weight: expected a finite number ≥ 0, got {weight!r}")
        super().__init__(venv)
        probe = gym.make(ENV_ID, actuation=actuation)
        desc = probe.unwrapped.description
        probe.close()
        names = list(desc.observation_names)
        if venv.observation_space.shape != (len(names),):
            raise ValueError(f"venv: expected the {ENV_ID} observation {names}, got the space {venv.observation_space}")
        scales = dict(zip(names, desc.obs_scale))
        self._cols = [names.index(n) for n in ("x0", "x1", "x1_ref", "d")]
        self._scales = np.array([scales[n] for n in ("x0", "x1", "x1_ref", "d")])
        p = desc.params
        self.k, self.tau1, self.x0_max, self.h = p.u_max / p.tau0, p.tau1, p.x0_max, desc.h
        self.gamma, self.weight = float(gamma), float(weight)
        self._phi = np.zeros(venv.num_envs)

    def time_to_go(self, obs: np.ndarray) -> np.ndarray:
        """t* [s] per row of ``obs`` (N, 4) (module docstring)."""
        x0, x1, ref, d = (np.asarray(obs, dtype=np.float64)[:, self._cols] * self._scales).T
        out = np.empty(len(x0))
        for i in range(len(x0)):
            lo, hi = -self.x0_max - d[i], self.x0_max - d[i]
            p = x0[i] - d[i]
            pc = min(max(p, lo), hi)
            out[i] = di_time(pc, x1[i] - ref[i], 0.0, 0.0, self.k, self.tau1, lo, hi) \
                + 2.0 * abs(p - pc) / self.k
        return out

    def potential(self, obs: np.ndarray) -> np.ndarray:
        """Φ = −weight·t*/h per row [samples]."""
        return -self.weight * self.time_to_go(obs) / self.h

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._phi = self.potential(obs)
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi_next = self.potential(obs)
        after = phi_next.copy()              # Φ of the state the step ended in
        for i in np.flatnonzero(dones):
            truncated = bool(infos[i].get("TimeLimit.truncated", False))
            after[i] = self.potential(infos[i]["terminal_observation"][None])[0] if truncated else 0.0
        rewards = rewards + self.gamma * after - self._phi
        self._phi = phi_next                 # after a done: the new episode's first state
        return obs, rewards, dones, infos
