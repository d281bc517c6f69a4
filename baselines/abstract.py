"""Shared front end of the abstract-system policies (DI ch. 5, TI §9.3, two-mass §10.3).

Delay compensation (§3.2.2): with the env's ``delay=1`` (``EnvModel.delay``) the action
decided at sample n is applied over [n+1, n+2], while [n, n+1] runs the action committed at
n−1. The policy therefore first predicts the state one sample ahead under that committed
input, x̂[n+1] = Φ(h) x[n] + Γ(h) u[n−1] with the system's exact ZOH step (the abstract
models are linear; each policy's own step: (5.3), (9.18), (10.16)–(10.20)), and decides from
x̂[n+1] as if it were the sample. Before the first decision the env holds the zero input.
"""
from __future__ import annotations

import numpy as np

from .registry import Policy


def abstract_input(action, actuation: str, u_max: float) -> float:
    """The input u (abstract units, |u| ≤ û) an env action applies: index k ∈ {0, 1, 2} →
    (k − 1)û (finite), u/û → u (continuous), as ``DriveCore.inputs``."""
    if actuation == "finite":
        return (int(action) - 1) * u_max
    return float(np.asarray(action, dtype=np.float64).reshape(-1)[0]) * u_max


class AbstractPolicy(Policy):
    """An abstract-system policy: :meth:`state` decodes the observation, :meth:`advance` is the
    exact one-period step under an input, :meth:`decide` chooses the action; :meth:`act`
    chains them with delay compensation (module docstring)."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        self._committed = 0.0

    def reset(self) -> None:
        """Forget the committed input (the env starts with the zero input pending)."""
        self._committed = 0.0

    def state(self, obs):
        raise NotImplementedError

    def advance(self, x, u: float):
        """x after one period h with the input u held (the decision state's own exact step)."""
        raise NotImplementedError

    def decide(self, x):
        raise NotImplementedError

    def act(self, obs):
        x = self.state(obs)
        if self.model.delay:
            x = self.advance(x, self._committed)
        a = self.decide(x)
        self._committed = abstract_input(a, self.model.actuation, self.model.u_max)
        return a
