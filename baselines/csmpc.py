"""CS-MPC, Fig 4.5 and (4.12)–(4.15): a linear combination of predictions in the error plane.

The compiled pair selection (4.12)–(4.13), scaling (4.15) and voltage (4.14) with its
|v⃗*| ≤ û_CS bound are :mod:`qtoc_envs.control.mpc` (``cs_mpc_duties``, ``cs_mpc_voltage``; the
env's ``command="torque"`` inner loop uses them too), re-exported here; this module adds the
env action of a voltage reference.
"""
from __future__ import annotations

import numpy as np

# the compiled pair selection and voltage live with the env's inner loop (qtoc_envs.control)
from qtoc_envs.control.mpc import HEXAGON_PAIRS, cs_mpc_duties, cs_mpc_voltage  # noqa: F401


def voltage_to_action(v: np.ndarray, v_dc: float) -> np.ndarray:
    """The env's continuous action of an αβ voltage reference [V]: v*/(2v_dc/3), float32 in [-1, 1]."""
    s = 1.5 / v_dc
    return np.array([min(max(float(v[0]) * s, -1.0), 1.0), min(max(float(v[1]) * s, -1.0), 1.0)],
                    dtype=np.float32)
