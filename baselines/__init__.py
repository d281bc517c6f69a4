"""Reference policies: the thesis controllers, FOC+PI, observers and solvers.

Every policy answers ``predict(obs, deterministic=True) -> (action, None)`` like an SB3
model and has ``reset()``. It acts on the observation and on what :class:`EnvModel`
exposes (the model parameters, the sampling period, the limits), never on hidden
simulator state.

    >>> import gymnasium as gym, qtoc_envs, baselines
    >>> env = gym.make("qtoc/PMSMSpeed-v0", actuation="continuous")
    >>> baselines.available(env)            # names that fit this env and actuation
    >>> policy = baselines.make("sqtoc", env)
"""
from __future__ import annotations

from .registry import EnvModel, Policy, available, combinations, make, model_parameters, register

__all__ = ["EnvModel", "Policy", "available", "combinations", "make", "model_parameters", "register"]

from . import simple  # noqa: E402,F401  (registers "zero" and "random")
from . import im  # noqa: E402,F401  (the induction-motor controllers)
from . import di, pmsm  # noqa: E402,F401  (the DI and PMSM controllers, ch. 3–5, 7)
from . import ti, two_mass  # noqa: E402,F401  (TI and abstract two-mass SQTOC, §9.3, §10.3)
from . import position  # noqa: E402,F401  (PMSMPosition: TI SQTOC → torque, Fig 9.1)
from . import torsion  # noqa: E402,F401  (TwoMassTorsion drive: SQTOC → CS/FS-MPC torque, PI load speed, ch. 10)
from . import measured  # noqa: E402,F401  (measured-mode variants on the reduced-order EKF, App. A)
from . import cascade  # noqa: E402,F401  (the sqtoc outer loops on command="torque" envs)
