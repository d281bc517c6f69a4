"""The inner torque (and flux) loop of ``command="torque"``: the thesis's cascade inside the env.

With ``command="torque"`` the agent of an outer-loop task (:data:`CASCADE_TASKS`) acts on the
inner reference instead of the inverter: a ``Box(-1, 1)`` action a, with
``T_e* = a_0 · T̂_e`` (the task's torque limit ``constants["T_max"]``) and, on the IM tasks,
``|ψ_r|* = 0.6 + 0.55 a_1`` Wb (:data:`FLUX_COMMAND`: 0.05 … 1.15 Wb, the thesis's 0.6 Wb at
a_1 = 0). At every plant sample the thesis's inner controller turns that reference into the
plant input from the plant state at the sample (the drive's own current, angle, speed and
flux measurements; a real drive's inner loop runs on its sensors):

* PMSM speed and position, two-mass drive (on its motor electrics, (10.2)): CS-MPC torque +
  MTPA (§4.3, (4.12)–(4.15) with g = (4.4), |v⃗*| ≤ û_CS, then SVM) for continuous actuation;
  FS-MPC torque + MTPA ((4.4)–(4.6), λ = 3pψ_m/2) for finite actuation, among the switching
  states predicted within |i⃗| ≤ î and |T_e| ≤ T̂_e (two-mass: |i⃗| ≤ 1.05 î, no torque cap:
  :data:`TWO_MASS_FS_CURRENT_MARGIN`, see ``baselines.torsion``). The predictions are rotated
  to dq at θ + ωh (thesis-notes §3.2 [NOTE]). Figs 7.x, 9.1 and 10.1: the inner loops of the
  ``sqtoc`` policies.
* IMFlux, IMSpeed: the torque + flux controllers of chapter 6: SQTOC flux (§5.2 on the flux
  DI (6.14)) → i_d*, then CS-MPC with (6.23) ``g = [(3pk_r/2)|ψ|* i_q − T_e*, i_d − i_d*]``,
  |i_q*| limited to √(î² − i_d*²) (flux priority), for continuous actuation; FS-MPC torque +
  flux (6.16)–(6.22) among the states within |i⃗| ≤ î for finite actuation.

The inner loops hold no state, so one compiled row function per (family, actuation) runs
inside the env's fused step kernel (:mod:`qtoc_envs.kernels`) at every sample of the
decision interval, with no Python per sample. The same compiled pieces
(:mod:`qtoc_envs.control.predict`, :mod:`qtoc_envs.control.mpc`, :mod:`qtoc_envs.control.sqtoc`)
are the inner loops of the ``baselines`` policies, so a thesis outer loop acting through this
interface (``baselines.cascade``) runs the same cascade as the thesis policy.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..physics.formulas import im_torque_constant, pmsm_torque_constant, to_dq
from ..physics.params import SVM_MARGIN, DIParams, u_max
from .mpc import argmin_masked, cs_mpc_voltage, fs_torque_step, torque_flux_cost, torque_flux_errors
from .predict import IM_CANDIDATES, candidate_voltages, pmsm_euler, pmsm_torque_errors
from .sqtoc import K_LINEAR, sqtoc_step

COMMANDS = ("voltage", "torque")
#: The tasks with an outer loop over a torque (and flux) inner loop: ``command="torque"`` fits these.
CASCADE_TASKS = ("qtoc/PMSMSpeed-v0", "qtoc/PMSMPosition-v0", "qtoc/IMFlux-v0", "qtoc/IMSpeed-v0",
                 "qtoc/TwoMassTorsion-v0")
#: |ψ_r|* range of the flux command [Wb]: (centre, half-width); a_1 = 0 is the thesis's 0.6 Wb.
FLUX_COMMAND = (0.6, 0.55)
#: The two-mass drive's FS-MPC torque loop skips candidates predicted beyond this multiple of î
#: (one FS torque increment is ≈ 0.9 A: a strict î at T̂_e = 10.24 N m, 10 A on MTPA, forbids every
#: step up, ``baselines.torsion``).
TWO_MASS_FS_CURRENT_MARGIN = 1.05

# indices into the parameter vector ``ip`` of the row functions
(IP_T_SCALE, IP_PSI_MID, IP_PSI_HALF, IP_H, IP_VDC, IP_UCS, IP_IMAX, IP_TMAX, IP_LAM2,
 IP_A, IP_B, IP_C, IP_D, IP_E, IP_F, IP_G, IP_HELD, IP_V) = range(18)
IP_SIZE = IP_V + 14                     # + the candidate voltages v_0 … v_6 (7 × 2) [V]
IM_CANDIDATES_FREE = IM_CANDIDATES["im"]
IM_CANDIDATES_HELD = IM_CANDIDATES["im_held"]


@njit(cache=True)
def _to_action(v0: float, v1: float, v_dc: float, app) -> None:
    """The env's continuous action of an αβ reference [V]: v*/(2v_dc/3), clipped to [−1, 1]."""
    s = 1.5 / v_dc
    app[0] = min(max(v0 * s, -1.0), 1.0)
    app[1] = min(max(v1 * s, -1.0), 1.0)


@njit(cache=True)
def pmsm_cs_row(xr, command, p, ip, app) -> None:
    """CS-MPC torque + MTPA of T_e* = command[0]·T̂_e on the PMSM state row (i_α, i_β, ω, θ, …)."""
    volts = ip[IP_V:IP_V + 14].reshape(7, 2)
    w, th, h = xr[2], xr[3], ip[IP_H]
    r_s, psi_m, L_d, L_q, pp = ip[IP_A], ip[IP_B], ip[IP_C], ip[IP_D], ip[IP_E]
    pred = pmsm_euler(xr[0], xr[1], w, th, volts, r_s, psi_m, L_d, L_q, h, th + w * h)
    e = pmsm_torque_errors(pred, command[0] * ip[IP_T_SCALE], pp, psi_m, L_d, L_q)
    v = cs_mpc_voltage(e, volts, ip[IP_UCS])
    _to_action(v[0], v[1], ip[IP_VDC], app)


@njit(cache=True)
def pmsm_fs_row(xr, command, p, ip, app) -> None:
    """FS-MPC torque + MTPA of T_e* = command[0]·T̂_e within |i⃗| ≤ ip[IP_IMAX], |T_e| ≤ ip[IP_TMAX]."""
    volts = ip[IP_V:IP_V + 14].reshape(7, 2)
    w, th, h = xr[2], xr[3], ip[IP_H]
    k, _ = fs_torque_step(xr[0], xr[1], w, th, volts, ip[IP_A], ip[IP_B], ip[IP_C], ip[IP_D], ip[IP_E], h,
                          th + w * h, command[0] * ip[IP_T_SCALE], ip[IP_LAM2], ip[IP_IMAX], ip[IP_TMAX])
    app[0] = k


@njit(cache=True)
def _im_predictions(xr, p, ip):
    """Euler predictions (K, 4), ψ_d[n+1] of the IM state row (i_α, i_β, ψ_α, ψ_β, ω, θ)."""
    volts = ip[IP_V:IP_V + 14].reshape(7, 2)
    if ip[IP_HELD] != 0.0:
        pred, psi_d, _ = IM_CANDIDATES_HELD(xr[0], xr[1], xr[2], xr[3], xr[4], 0.0, p, ip[IP_H], volts, ip[IP_A])
    else:
        pred, psi_d, _ = IM_CANDIDATES_FREE(xr[0], xr[1], xr[2], xr[3], xr[4], 0.0, p, ip[IP_H], volts, ip[IP_A])
    return pred, psi_d, volts


@njit(cache=True)
def _flux_reference(command, ip) -> float:
    return ip[IP_PSI_MID] + ip[IP_PSI_HALF] * command[1]


@njit(cache=True)
def im_cs_row(xr, command, p, ip, app) -> None:
    """SQTOC flux → i_d*, CS-MPC of (6.23) for T_e* = command[0]·T̂_e, |ψ|* of command[1]."""
    psi_ref = _flux_reference(command, ip)
    L_m, kt = ip[IP_B], ip[IP_C] * psi_ref
    th = math.atan2(xr[3], xr[2])                                   # the rotor-flux frame (B.3)–(B.4)
    i_d = to_dq(math.cos(th), math.sin(th), xr[0], xr[1])[0]
    psi_d = math.hypot(xr[2], xr[3])
    i_max = ip[IP_IMAX]
    id_ref = sqtoc_step(i_d, psi_d, psi_ref, psi_ref / L_m, ip[IP_D], ip[IP_E], ip[IP_F], i_max, ip[IP_H],
                        K_LINEAR)[0]
    iq_max = math.sqrt(max(i_max * i_max - id_ref * id_ref, 0.0))
    T_ref = min(max(command[0] * ip[IP_T_SCALE], -kt * iq_max), kt * iq_max)
    pred, _, volts = _im_predictions(xr, p, ip)
    e = torque_flux_errors(pred, kt, T_ref, id_ref)
    v = cs_mpc_voltage(e, volts, ip[IP_UCS])
    _to_action(v[0], v[1], ip[IP_VDC], app)


@njit(cache=True)
def im_fs_row(xr, command, p, ip, app) -> None:
    """FS-MPC torque + flux (6.16)–(6.22) for T_e* = command[0]·T̂_e, |ψ|* of command[1]."""
    psi_ref = _flux_reference(command, ip)
    pred, psi_d, _ = _im_predictions(xr, p, ip)
    cost, ok = torque_flux_cost(pred, psi_d, command[0] * ip[IP_T_SCALE], psi_ref, ip[IP_C] * psi_ref,
                                ip[IP_G], ip[IP_IMAX], ip[IP_B])
    app[0] = argmin_masked(cost, ok)


#: The compiled row functions by name: ``_INNER_ROW(x_row, command_row, plant_kernel, ip, applied)``.
INNER_ROWS = {"pmsm_cs": pmsm_cs_row, "pmsm_fs": pmsm_fs_row, "im_cs": im_cs_row, "im_fs": im_fs_row}


def command_names(task) -> tuple[str, ...]:
    """The command channels of ``task`` with ``command="torque"``: (T_e,) or (T_e, psi)."""
    return ("T_e", "psi") if task.family == "im" else ("T_e",)


def command_ranges(task) -> dict[str, tuple[float, float]]:
    """(centre, half-width) per command channel, SI: reference = centre + half-width · a."""
    out = {"T_e": (0.0, float(task.constants["T_max"]))}
    if task.family == "im":
        out["psi"] = FLUX_COMMAND
    return out


def inner_loop(task, params, actuation: str, h: float, v_dc: float) -> tuple[str, np.ndarray]:
    """(name in :data:`INNER_ROWS`, parameter vector ``ip``) of ``task``'s inner loop."""
    ip = np.zeros(IP_SIZE)
    ip[IP_T_SCALE] = task.constants["T_max"]
    ip[IP_PSI_MID], ip[IP_PSI_HALF] = FLUX_COMMAND
    ip[IP_H], ip[IP_VDC] = h, v_dc
    ip[IP_UCS] = SVM_MARGIN * u_max(v_dc, "finite")                 # û_CS (6.5)/(7.15)
    ip[IP_IMAX] = task.constants["i_max"]
    ip[IP_V:] = candidate_voltages(v_dc).reshape(-1)
    finite = actuation == "finite"
    if task.family in ("pmsm", "two_mass"):
        m = params.motor if task.family == "two_mass" else params
        ip[IP_A:IP_E + 1] = (m.r_s, m.psi_m, m.L_d, m.L_q, float(m.p))
        ip[IP_LAM2] = pmsm_torque_constant(m.p, m.psi_m, m.L_d, m.L_q, 0.0) ** 2  # λ² (4.6)
        ip[IP_TMAX] = task.constants["T_max"]
        if task.family == "two_mass":
            ip[IP_IMAX] *= TWO_MASS_FS_CURRENT_MARGIN
            ip[IP_TMAX] = math.inf
        return ("pmsm_fs" if finite else "pmsm_cs"), ip
    m = params
    flux = DIParams.from_im_flux(m, actuation)                        # (6.14)
    ip[IP_A] = h / (m.sigma * m.L_s)                                  # ∂i⃗[n+1]/∂v⃗
    ip[IP_B] = m.L_m
    ip[IP_C] = im_torque_constant(m.p, m.k_r, 1.0)                    # T_e per A of i_q per Wb (2.55)
    ip[IP_D], ip[IP_E], ip[IP_F] = flux.tau0, flux.tau1, flux.u_max
    ip[IP_G] = DIParams.from_im_flux(m, "finite").tau                 # τ of (6.21)
    ip[IP_HELD] = 1.0 if task.plant == "im_held" else 0.0
    return ("im_fs" if finite else "im_cs"), ip
