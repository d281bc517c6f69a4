"""One record per drive family: what the env package knows about a family besides its plants.

A family groups the plants that share a state layout and signals (``pmsm``: the PMSM and its
held-speed variant; ``im``: the induction motor and its held-speed variant; ``two_mass``: the
PMSM on an elastic shaft; ``abstract``: the abstract systems). Its :class:`Family` record names

* its signals, NumPy over a batch and the same as a compiled row with its slot names
  (:mod:`qtoc_envs.signals`);
* its quadrature encoder (lines per revolution, and whose pole pairs turn the mechanical
  resolution into electrical rad) for the measured mode, and the state the Coulomb friction
  acts on; None for the abstract systems, which have neither;
* the signals that are constant at an equilibrium (the collocation bound's rest condition).

A task names its family (``qtoc_envs.tasks.Task.family``) and its plant
(``qtoc_envs.physics.plants.PLANTS``); the observer model of the measured mode is the family's
record in ``baselines.ekf`` (the env package does not import the policies).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from . import signals as S


@dataclass(frozen=True)
class Family:
    """A drive family's record (module docstring)."""

    name: str
    #: NumPy signals of a batch of states: ``signals(x, params)`` → dict of (N,) arrays, SI.
    signals: Callable
    #: the same signals for one state row into a slot array, compiled: ``signal_row(x, kernel, s)``.
    signal_row: Callable
    #: the compiled row's slot names; None: the states themselves (x0, x1, …).
    signal_slots: tuple[str, ...] | None
    #: quadrature-encoder lines per mechanical revolution (measured mode); None: no encoder.
    encoder_lines: int | None = None
    #: the parameter dataclass's motor (``params.motor`` for the two-mass drive) holding p.
    motor_field: str | None = None
    #: the state the Coulomb friction acts on (its sign); None: no friction.
    friction_speed_state: str | None = None
    #: signals that are constant at an equilibrium besides the controlled ones (the collocation
    #: bound's rest condition, ``benchmarks.collocation``); None: the states themselves.
    rest_signals: tuple[str, ...] | None = None

    def slots(self, n_state: int) -> tuple[str, ...]:
        """The compiled signal row's slot names for a plant of ``n_state`` states."""
        return tuple(f"x{j}" for j in range(n_state)) if self.signal_slots is None else self.signal_slots

    def encoder_step(self, params) -> float:
        """Resolution [electrical rad] of the family's quadrature encoder: 2π/(4·lines)·p
        (4 counts a line, p the motor's pole pairs in ``params``)."""
        if self.encoder_lines is None:
            raise ValueError(f"family: {self.name!r} has no encoder")
        motor = params if self.motor_field is None else getattr(params, self.motor_field)
        return 2 * math.pi / (4 * self.encoder_lines) * motor.p


FAMILIES: dict[str, Family] = {
    "pmsm": Family("pmsm", S.pmsm_signals, S.pmsm_signals_row, S.PMSM_SLOTS, encoder_lines=5000,
                   friction_speed_state="omega", rest_signals=("i_d", "i_q", "omega")),
    "im": Family("im", S.im_signals, S.im_signals_row, S.IM_SLOTS, encoder_lines=1024,
                 friction_speed_state="omega", rest_signals=("i_mag", "psi", "T_e", "omega")),
    "two_mass": Family("two_mass", S.two_mass_signals, S.two_mass_signals_row, S.TWO_MASS_SLOTS,
                       encoder_lines=5000, motor_field="motor", friction_speed_state="omega_l",
                       rest_signals=("i_d", "i_q", "omega_m", "T_s", "omega_l")),
    "abstract": Family("abstract", S.abstract_signals, S.abstract_signals_row, None),
}
