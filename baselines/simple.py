"""Trivial policies for every env: zero voltage and uniform random actions."""
from __future__ import annotations

import copy

import numpy as np

from qtoc_envs import checks

from .registry import Policy, register


class ZeroPolicy(Policy):
    """Zero voltage: v_0 (finite drives), u = 0 (index 1, finite abstract), zeros (continuous);
    with ``command="torque"`` the zero command (T_e* = 0, |ψ|* = 0.6 Wb)."""

    name = "zero"

    def act(self, obs):
        if self.model.actuation == "finite" and self.model.command == "voltage":
            return 1 if self.model.is_abstract else 0
        return np.zeros(self.action_space.shape, dtype=np.float32)


class RandomPolicy(Policy):
    """Uniform random actions from the action space, seeded by ``seed`` (None or an integer
    ≥ 0, as the envs' reset seed; None: fresh entropy at each :meth:`reset`).

    It samples from its own copy of the space: two random policies on one env (or anything
    else sampling the env's space) do not share, or advance, each other's generator.
    """

    name = "random"

    def __init__(self, env, seed: int = 0) -> None:
        super().__init__(env)
        self._seed = checks.seed("seed", seed)
        self._space = copy.deepcopy(env.action_space)
        self.reset()

    def reset(self) -> None:
        self._space.seed(self._seed)

    def act(self, obs):
        return self._space.sample()


register("zero", ZeroPolicy, observations=("full", "measured"), commands=("voltage", "torque"),
         description="zero voltage (v_0 or u = 0), or the zero command", any_decision_interval=True)
register("random", RandomPolicy, observations=("full", "measured"), commands=("voltage", "torque"),
         description="uniform random actions (seeded)", any_decision_interval=True)
