"""``render_mode="rgb_array"``: the episode so far as a picture (matplotlib Agg, no display).

Left: each controlled quantity with its reference over time, and the operating limits
(current magnitude i_max, torque or speed bound) as dashed lines. Right: the phase plane the
thesis draws for the task:

* PMSM torque (ch 4): the i_d–i_q plane with the MTPA curve (2.35), the current circle
  |i| = î and the constant-torque curve of the reference (2.30).
* PMSM speed (ch 7), IM speed (ch 8), double integrator (ch 5): (x_0 = T_e, x_1 = ω) with the
  switching curve (5.8) through the target (T_l, ω*), τ = τ_0/(2τ_1û) of (7.13)/(8.8).
* IM flux (ch 6): (i_d, ψ_d) in the rotor-flux frame with the switching curve of the
  flux DI (6.14) through the target (ψ*/L_m, ψ*).
* PMSM position (ch 9), triple integrator: (ω, θ) with the corrected Γ_12 curve (9.15)
  through the target and the speed bound ±ω̂.
* Two-mass drive and abstract two-mass (ch 10): (x_2 = ω_m − ω_l, x_3 = T_s).
"""
from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg

from .physics.formulas import PY
from matplotlib.figure import Figure

from .physics import params as P
from .physics import switching_curves

#: Most points drawn per line (longer histories are decimated evenly).
MAX_POINTS = 4000
_LABELS = {"T_e": "T_e [N m]", "omega": "ω [rad/s el.]", "theta": "θ [rad el.]", "psi": "|ψ_r| [Wb]",
           "T_s": "T_s [N m]", "i_mag": "|i_s| [A]", "x0": "x_0", "x1": "x_1", "x2": "x_2", "x3": "x_3",
           "omega_m": "ω_m [rad/s el.]", "omega_l": "ω_l [rad/s el.]"}


def _series(history: list[dict], key: str, name: str) -> np.ndarray:
    return np.array([h[key].get(name, np.nan) for h in history], dtype=float)


def _switching_curve(ax, tau: float, x0_target: float, x1_target: float, x0_span: float) -> None:
    """(5.8) about the target: x_1 − x_1* = −sgn(e_0) τ e_0², e_0 = x_0 − x_0*."""
    e0 = np.linspace(-x0_span, x0_span, 401)
    ax.plot(x0_target + e0, x1_target - np.sign(e0) * tau * e0 ** 2, color="tab:red", lw=1.0,
            label="switching curve (5.8)")


def _gamma12(x1: np.ndarray, ti: P.TIParams, x0_max: float) -> np.ndarray:
    """Γ_12 (9.15) as corrected in thesis-notes erratum 24 (no load): x_2 on the curve for each x_1."""
    return np.array([switching_curves.PY.gamma12(float(v), ti.tau0, ti.tau1, ti.tau2, ti.u_max, -x0_max, x0_max)
                     for v in x1])


def _phase_plane(ax, env, history: list[dict]) -> None:
    core = env.core
    params = env.episode_params                  # the episode's plant (a params_range draw)
    task = core.task
    tid = task.id.split("/")[1].split("-")[0]
    sig = lambda n: _series(history, "signals", n)          # noqa: E731
    ref = history[-1]["reference"] if history else {}
    load = float(history[-1].get("load", 0.0)) if history else 0.0
    const = task.constants
    u_hat = core.u_max
    if tid == "PMSMTorque":
        m = params
        i_max = const["i_max"]
        ax.plot(sig("i_d"), sig("i_q"), color="tab:blue", lw=0.8, label="trajectory")
        phi = np.linspace(0, 2 * math.pi, 361)
        ax.plot(i_max * np.cos(phi), i_max * np.sin(phi), "k--", lw=0.8, label="|i| = i_max")
        # (2.35) as (4.2)-(4.3) give it per current magnitude (the i_q axis when L_d = L_q), to the box's corner
        i_d, i_q = np.array([m.mtpa_currents(i_n) for i_n in np.linspace(0.0, 1.8 * i_max, 400)]).T
        ax.plot(i_d, i_q, color="tab:red", lw=1.0, label="MTPA (2.35)")
        ax.plot(i_d, -i_q, color="tab:red", lw=1.0)
        t_ref = ref.get("T_e", 0.0)
        if t_ref:
            i_dd = np.linspace(-1.2 * i_max, 1.2 * i_max, 400)
            iq_t = t_ref / PY.pmsm_torque_constant(m.p, m.psi_m, m.L_d, m.L_q, i_dd)
            ax.plot(i_dd, iq_t, color="tab:green", lw=0.8, label="T_e = T_e* (2.30)")
        lim = 1.25 * i_max
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), xlabel="i_d [A]", ylabel="i_q [A]", aspect="equal")
    elif tid in ("PMSMSpeed", "IMSpeed", "DoubleIntegrator"):
        if tid == "DoubleIntegrator":
            di, x0n, x1n, t_max = params, "x0", "x1", params.x0_max
        elif tid == "PMSMSpeed":
            t_max = const["T_max"]
            di, x0n, x1n = P.DIParams.from_pmsm_speed(params, t_max, core.actuation), "T_e", "omega"
        else:
            t_max = const["T_max"]
            di = P.DIParams.from_im_speed(params, const["psi_ref"], t_max, core.actuation)
            x0n, x1n = "T_e", "omega"
        x1_ref = ref.get(x1n, 0.0)
        ax.plot(sig(x0n), sig(x1n), color="tab:blue", lw=0.8, label="trajectory")
        _switching_curve(ax, switching_curves.PY.di_tau(di.tau0, di.tau1, u_hat), load, x1_ref, 1.5 * t_max)
        for s in (-1, 1):
            ax.axvline(s * t_max, color="k", ls="--", lw=0.8)
        ax.plot([load], [x1_ref], "k*", ms=9, label="target")
        ax.set(xlabel=_LABELS.get(x0n, x0n) if tid == "DoubleIntegrator" else "x_0 = T_e [N m]",
               ylabel="x_1 = ω [rad/s el.]" if tid != "DoubleIntegrator" else "x_1",
               xlim=(-1.6 * t_max, 1.6 * t_max))
    elif tid == "IMFlux":
        m = params
        psi_a, psi_b, psi = sig("psi_alpha"), sig("psi_beta"), sig("psi")
        safe = np.where(psi > 1e-9, psi, 1.0)
        i_d = np.where(psi > 1e-9, (sig("i_alpha") * psi_a + sig("i_beta") * psi_b) / safe, sig("i_alpha"))
        ax.plot(i_d, psi, color="tab:blue", lw=0.8, label="trajectory")
        di = P.DIParams.from_im_flux(m, core.actuation)
        psi_ref = ref.get("psi", P.IM_TABLE_2_2.L_m)
        _switching_curve(ax, switching_curves.PY.di_tau(di.tau0, di.tau1, u_hat), psi_ref / m.L_m, psi_ref, const["i_max"])
        ax.axvline(const["i_max"], color="k", ls="--", lw=0.8, label="i_max")
        ax.plot([psi_ref / m.L_m], [psi_ref], "k*", ms=9, label="target")
        ax.set(xlabel="i_d [A] (flux frame)", ylabel="ψ_d = |ψ_r| [Wb]", ylim=(-0.05, 1.3 * max(psi_ref, 0.1)))
    elif tid in ("PMSMPosition", "TripleIntegrator"):
        if tid == "TripleIntegrator":
            ti, x1n, x2n, w_max, t_max = params, "x1", "x2", params.x1_max, params.x0_max
        else:
            w_max, t_max = const["omega_max"], const["T_max"]
            ti, x1n, x2n = P.TIParams.from_pmsm_position(params, t_max, w_max, core.actuation), "omega", "theta"
        x2_ref = ref.get(x2n, 0.0)
        ax.plot(sig(x1n), sig(x2n), color="tab:blue", lw=0.8, label="trajectory")
        x1 = np.linspace(-w_max, w_max, 801)
        ax.plot(x1, x2_ref + _gamma12(x1, ti, t_max), color="tab:red", lw=1.0, label="Γ_12 (9.15)")
        for s in (-1, 1):
            ax.axvline(s * w_max, color="k", ls="--", lw=0.8)
        ax.plot([0.0], [x2_ref], "k*", ms=9, label="target")
        ax.set(xlabel="x_1 = ω [rad/s el.]" if tid != "TripleIntegrator" else "x_1",
               ylabel="x_2 = θ [rad el.]" if tid != "TripleIntegrator" else "x_2",
               xlim=(-1.2 * w_max, 1.2 * w_max), ylim=(x2_ref - 8, x2_ref + 8))
    else:                                                    # two-mass drive / abstract two-mass
        if tid == "AbstractTwoMass":
            x2, x3, x3_ref = sig("x2"), sig("x3"), ref.get("x3", 0.0)
        else:
            x2, x3, x3_ref = sig("omega_m") - sig("omega_l"), sig("T_s"), ref.get("T_s", 0.0)
        ax.plot(x2, x3, color="tab:blue", lw=0.8, label="trajectory")
        ax.axhline(x3_ref, color="tab:green", lw=0.8, label="T_s*")
        ax.plot([0.0], [x3_ref], "k*", ms=9, label="target")
        ax.set(xlabel="x_2 = ω_m − ω_l [rad/s el.]", ylabel="x_3 = T_s [N m]")
    if history:
        ax.plot([ax.lines[0].get_xdata()[0]], [ax.lines[0].get_ydata()[0]], "o", color="tab:blue", ms=4)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    ax.set_title("phase plane", fontsize=9)


def _time_rows(env) -> list[tuple[str, str | None, float | None]]:
    """(signal, reference name or None, soft limit or None) per left-hand panel."""
    task = env.core.task
    soft = {lim.signal: lim.soft for lim in task.limits if lim.soft is not None}
    rows = [(c.signal, name, soft.get(c.signal)) for name, c in task.controlled.items()]
    rows += [(s, None, v) for s, v in soft.items() if s not in {r[0] for r in rows}]
    return rows


def render_history(env, history: list[dict]) -> np.ndarray:
    """The episode ``history`` (the env's list of {"time", "signals", "reference"[, "load"]})
    as an (H, W, 3) uint8 RGB image; ``env`` is the (unwrapped) :class:`~qtoc_envs.env.DriveEnv`."""
    env = env.unwrapped
    rows = _time_rows(env)
    fig = Figure(figsize=(11, 1.9 * max(len(rows), 2) + 0.6), dpi=80)
    canvas = FigureCanvasAgg(fig)
    grid = fig.add_gridspec(len(rows), 2, width_ratios=(1.5, 1.0), wspace=0.25, hspace=0.35)
    step = max(1, len(history) // MAX_POINTS)
    hist = history[::step] + ([history[-1]] if history and (len(history) - 1) % step else [])
    t = np.array([h["time"] for h in hist]) * 1e3
    for k, (signal, ref_name, soft) in enumerate(rows):
        ax = fig.add_subplot(grid[k, 0])
        if hist:
            ax.plot(t, _series(hist, "signals", signal), color="tab:blue", lw=0.9, label=signal)
            if ref_name is not None:
                ax.plot(t, _series(hist, "reference", ref_name), color="tab:green", ls="-.", lw=0.9,
                        label="reference")
        if soft is not None:
            for s in ((1,) if signal in ("i_mag", "psi") else (-1, 1)):
                ax.axhline(s * soft, color="tab:red", ls="--", lw=0.8, label="limit" if s > 0 else None)
        ax.set_ylabel(_LABELS.get(signal, signal), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
        if k == len(rows) - 1:
            ax.set_xlabel("t [ms]", fontsize=8)
        if k == 0:
            ax.set_title(f"{env.core.task.id} ({env.core.actuation})", fontsize=9)
    pax = fig.add_subplot(grid[:, 1])
    pax.tick_params(labelsize=7)
    _phase_plane(pax, env, hist)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
