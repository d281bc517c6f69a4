"""The thesis's outer loops acting through the envs' ``command="torque"`` interface.

With ``gym.make(id, command="torque")`` an outer-loop env (``qtoc_envs.control.inner.CASCADE_TASKS``)
takes the inner torque (and flux) reference as its action and tracks it at every sample with the
thesis's inner loop (CS-MPC for continuous, FS-MPC for finite actuation;
:mod:`qtoc_envs.control.inner`). The policies here are the outer laws of the ``sqtoc`` policies,
unchanged, with the inner loop left to the env: the same cascade on the same problem a learned
outer loop faces. Each one is its voltage-mode policy class whose last stage, the inner loop, is
replaced by the command ``a = (reference − centre)/half-width`` (``EnvModel.command_ranges``;
float32, as the env's Box):

* PMSMSpeed: the DI SQTOC (§5.2 on (7.13)) → T_e* (:class:`baselines.pmsm.SQTOCSpeed`).
* PMSMPosition: the TI SQTOC (§9.3) → T_e* (:class:`baselines.position.PositionSQTOC`).
* TwoMassTorsion: the two-mass SQTOC (§10.3) → T_e* (:class:`baselines.torsion.TwoMassSQTOC`;
  the finite-set quantisation feedback of its voltage-mode FS loop belongs to the inner loop
  and is not part of the env's, so compare with ``sigma_delta=False``).
* IMSpeed: the speed SQTOC on (8.8) → T_e*, |ψ|* = the observed reference
  (:class:`baselines.im.IMSpeedSQTOC`); the flux SQTOC → i_d* is part of the env's inner loop.
* IMFlux: the task's references are the inner loop's: T_e* and |ψ|* from the observation.

The finite-actuation PMSMSpeed, IMFlux and IMSpeed variants have no thesis counterpart in
voltage mode (the thesis runs FS-MPC speed/flux costs there); they are the same outer laws over
the FS-MPC inner loop.
"""
from __future__ import annotations

import numpy as np

from .im import IMPolicy, IMSpeedSQTOC
from .pmsm import SQTOCSpeed
from .position import PositionSQTOC
from .registry import register
from .torsion import TwoMassSQTOC


class CommandOutput:
    """The env action of inner references: ``(reference − centre)/half-width`` per command channel."""

    model: object

    def command_action(self, references: dict[str, float]) -> np.ndarray:
        """float32 action in [−1, 1] of the references [SI] keyed by command name (T_e, psi)."""
        ranges = self.model.command_ranges
        if set(references) != set(ranges):
            raise ValueError(f"references: expected the command channels {tuple(ranges)}, got {tuple(references)}")
        return np.array([min(max((references[n] - c) / h, -1.0), 1.0) for n, (c, h) in ranges.items()],
                        dtype=np.float32)


def _check_torque_env(policy) -> None:
    if policy.model.command != "torque":
        raise ValueError(f"env: {type(policy).__name__} acts on command='torque' envs; got command="
                         f"{policy.model.command!r}")


class SpeedSQTOCOuter(CommandOutput, SQTOCSpeed):
    """PMSMSpeed: the DI SQTOC's T_e* as the env's torque command."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        _check_torque_env(self)

    def decide(self, o):
        return self.command_action({"T_e": self.torque_reference(o, self._state(o))})


class PositionSQTOCOuter(CommandOutput, PositionSQTOC):
    """PMSMPosition: the TI SQTOC's T_e* as the env's torque command."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        _check_torque_env(self)

    def decide(self, o):
        t_ref = self.torque_reference(o, self._state(o))
        self.last_torque_ref = t_ref
        return self.command_action({"T_e": t_ref})


class TwoMassSQTOCOuter(CommandOutput, TwoMassSQTOC):
    """TwoMassTorsion: the two-mass SQTOC's T_e* as the env's torque command."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        _check_torque_env(self)

    def decide(self, o):
        _, t_ref = self.shaft_torque_reference(o, o[self._index["T_s_ref"]])
        return self.command_action({"T_e": t_ref})


class IMSpeedSQTOCOuter(CommandOutput, IMSpeedSQTOC):
    """IMSpeed: the speed SQTOC's T_e* and the observed |ψ|* as the env's command."""

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        _check_torque_env(self)

    def _decide(self, x, o, T_l):
        return self.command_action({"T_e": self.torque_reference(x, o, T_l), "psi": self._get(o, "psi_ref")}), \
            (0.0, 0.0)


class IMFluxReferences(CommandOutput, IMPolicy):
    """IMFlux: the observed references T_e* and |ψ|* as the env's command (the task is the inner loop's)."""

    name = "sqtoc"

    def __init__(self, env, **kwargs) -> None:
        super().__init__(env, **kwargs)
        _check_torque_env(self)

    def _decide(self, x, o, T_l):
        return self.command_action({"T_e": self._get(o, "T_e_ref"), "psi": self._get(o, "psi_ref")}), (0.0, 0.0)


_BOTH = ("continuous", "finite")
_TORQUE = ("torque",)
register("sqtoc", SpeedSQTOCOuter, envs=("qtoc/PMSMSpeed-v0",), actuations=_BOTH, commands=_TORQUE,
         description="SQTOC (§5.2) speed law → T_e* command (the env's inner CS-/FS-MPC torque loop)")
register("sqtoc", PositionSQTOCOuter, envs=("qtoc/PMSMPosition-v0",), actuations=_BOTH, commands=_TORQUE,
         description="TI SQTOC (§9.3) → T_e* command (the env's inner torque loop, Fig 9.1)")
register("sqtoc", TwoMassSQTOCOuter, envs=("qtoc/TwoMassTorsion-v0",), actuations=_BOTH, commands=_TORQUE,
         description="two-mass SQTOC (§10.3) → T_e* command (the env's inner torque loop, Fig 10.1)")
register("sqtoc", IMSpeedSQTOCOuter, envs=("qtoc/IMSpeed-v0",), actuations=_BOTH, commands=_TORQUE,
         description="speed SQTOC (8.8) → T_e*, |ψ|* command (the env's inner flux SQTOC + CS-MPC / FS-MPC)")
register("sqtoc", IMFluxReferences, envs=("qtoc/IMFlux-v0",), actuations=_BOTH, commands=_TORQUE,
         description="the task's T_e*, |ψ|* as the command (the env's inner torque/flux loop, ch. 6)")
