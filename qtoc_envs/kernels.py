"""Compiled (numba) hot path of :class:`~qtoc_envs.core.DriveCore`: one fused step kernel.

One call advances a whole batch by one sampling period: action check → inverter input
(switching vector, SVM duty cycles or the seven centre-aligned PWM segments, thesis-notes §2.1)
→ load and friction → the plant's RK4 integrator (``Plant.integrate_row`` over the ONE
right-hand side of ``qtoc_envs.physics.plants``) → signals → trips → reward → observation.
It computes exactly what :meth:`DriveCore.step_numpy` (the readable NumPy path, the
reference) computes, operation for operation; ``tests/test_vector.py`` checks the two
agree to 1e-12. The task's configuration (observation sources, limits, scales) is data,
packed into two arrays by :class:`StepKernel`, so one compiled kernel serves every task
of a plant. An env with ``params_range`` runs a second build of the same template in which
every row takes its own plant kernel tuple (and inner-loop parameters) from the batch's
per-row arrays (``Batch.kernel``, ``Batch.inner``): the episode's draw.

Signals are the compiled per-row form of :mod:`qtoc_envs.signals` (same formulas, same
operation order), the family record's ``signal_row`` and ``slots`` (:mod:`qtoc_envs.families`),
the drives' last slot being the encoder angle of the measured mode.
"""
from __future__ import annotations

import hashlib
import inspect
import math
from pathlib import Path

import numpy as np
from numba import get_num_threads, njit, prange

from .families import FAMILIES
from .physics.inverter import CLARKE, HEXAGON_ORDER, SWITCH_STATES, VECTORS

_HEX = np.array(HEXAGON_ORDER, dtype=np.int64)
_SW = SWITCH_STATES.copy()
_CL = CLARKE.copy()
_VEC = VECTORS.copy()
_SQRT3 = math.sqrt(3.0)

# action modes
FINITE_DRIVE, FINITE_ABSTRACT, SVM_AVERAGE, SVM_SWITCHED, CONT_ABSTRACT = range(5)
# columns of the per-row output array: REACHED (the target's dwell completed), SAMPLES (plant
# samples taken in this step, 1 … decision_interval), POTENTIAL (the shaping potential Φ at the
# last sample)
REWARD, TERMINATED, BLOWUP, TRIPPED, IN_BAND, LOAD_PERIOD, LOAD_AFTER, REACHED, SAMPLES, POTENTIAL, U0 = range(11)
# header of the integer configuration
(_MODE, _DELAY, _FRIC, _RWD, _MEAS, _SUB, _NACT, _K, _L, _S, _R, _IA, _IB, _COS, _SIN, _TH, _THE,
 _NOISE, _INTERVAL, _TARGET, _DWELL, _CMD, _NAPP) = range(23)
_IHEAD = 23
(_H, _VDC, _UMAX, _FRICTION, _LPEN, _MAXSTEPS, _ENC) = range(7)
_FHEAD = 7


# ----------------------------------------------------------------------------- inverter per row
@njit(cache=True, inline="always")
def svm_row(v0, v1, v_dc, duty):
    """inverter.svm_duty_cycles for one reference [V] into ``duty`` (3,): projection onto the
    hexagon, then d_x = δ_a s_x(v_a) + δ_b s_x(v_b) + δ_0/2 (thesis-notes §2.1, erratum 5).

    The sector (60° wide, from 0°) by comparisons with the sector edges instead of the angle,
    and δ_a, δ_b solving v = δ_a v_a + δ_b v_b: (2.8)'s law-of-sines form without its atan2 and
    sines (equal to rounding, < 1e-15; on an edge either sector gives the same duty cycles).
    """
    r = _SQRT3 * v0
    if v1 >= 0.0:
        sector = 0 if v1 < r else (1 if v1 > -r else 2)
    else:
        sector = 3 if v1 > r else (4 if v1 < -r else 5)
    ka = _HEX[sector]
    kb = _HEX[(sector + 1) % 6]
    a0, a1 = v_dc * _VEC[ka, 0], v_dc * _VEC[ka, 1]
    b0, b1 = v_dc * _VEC[kb, 0], v_dc * _VEC[kb, 1]
    det = a0 * b1 - a1 * b0
    da = (v0 * b1 - v1 * b0) / det
    db = (a0 * v1 - a1 * v0) / det
    scale = max(da + db, 1.0)
    da = da / scale
    db = db / scale
    d0 = min(max(1.0 - da - db, 0.0), 1.0)
    for j in range(3):
        duty[j] = min(max(da * _SW[ka, j] + db * _SW[kb, j] + 0.5 * d0, 0.0), 1.0)


@njit(cache=True, inline="always")
def _clarke_volts(w0, w1, w2, v_dc, out):
    """v_dc · (w @ CLARKE.T) for one phase vector w."""
    for j in range(2):
        out[j] = v_dc * (w0 * _CL[j, 0] + w1 * _CL[j, 1] + w2 * _CL[j, 2])


@njit(cache=True, inline="always")
def pwm_row(duty, v_dc, frac, volts):
    """inverter.pwm_segments for one period: ``frac`` (7,) shares, ``volts`` (7, 2) [V]."""
    on = np.empty(3)
    edges = np.empty(8)
    edges[0] = 0.0
    for j in range(3):
        on[j] = 0.5 * (1.0 - duty[j])
        edges[1 + j] = on[j]
        edges[4 + j] = 1.0 - on[j]
    edges[7] = 1.0
    edges[1:7] = np.sort(edges[1:7])
    st = np.empty(3)
    for s in range(7):
        frac[s] = edges[s + 1] - edges[s]
        mid = 0.5 * (edges[s] + edges[s + 1])
        for j in range(3):
            st[j] = 1.0 if (mid >= on[j] and mid <= 1.0 - on[j]) else 0.0
        _clarke_volts(st[0], st[1], st[2], v_dc, volts[s])


# ----------------------------------------------------------------------------- the fused step
def _fused_step(x, ref, load, step_time, step_to, band, t, steps, pending, dwell, a, noise, p, ip, rows_p, rows_ip,
                ci, cf, obs, out, n_chunks):
    """The fused batch step; a template compiled once per plant by :func:`compiled_step`, with
    the globals ``_INTEGRATE_ROW`` (the plant's RK4 row step, ``Plant.integrate_row``),
    ``_SIGNALS_ROW`` (its family's signal row), ``_INNER_ROW`` (the inner torque loop of
    ``command="torque"``, :mod:`qtoc_envs.control.inner`; parameters ``ip``) and ``_ROW_PARAMS``,
    ``_ROW_INNER`` (each row's plant kernel tuple and inner-loop parameters: ``p`` and ``ip``
    themselves, or with ``params_range`` built from the row's line of ``rows_p``, ``rows_ip``) bound.

    One call is one agent step: ``ci[_INTERVAL]`` = K plant samples per row with the row's
    action held (with ``command="torque"`` the inner loop turns it into a plant input at every
    sample), the rewards of the samples summed; a row stops early on a trip, a blow-up, the
    target's dwell (``ci[_TARGET]``: ``dwell`` counts the consecutive in-band samples, the
    target is reached when it reaches ``ci[_DWELL]``) or the sample budget ``cf[_MAXSTEPS]``.
    Updates the batch arrays in place, writes observations (N, k) float32 (of the last
    sample) and the per-row outputs (columns REWARD … U0…) and returns 0, or 1 without
    touching anything when an action is invalid (the caller then raises the descriptive
    error). Rows are split into ``n_chunks`` blocks (``prange``: threads in the parallel
    build, a plain loop otherwise).
    """
    n_rows, n = x.shape
    mode = ci[_MODE]
    na = a.shape[1]
    cascade = ci[_CMD] != 0
    finite = mode == FINITE_DRIVE or mode == FINITE_ABSTRACT
    finite_action = finite and not cascade
    for r in range(n_rows):                      # validate everything first
        for j in range(na):
            v = a[r, j]
            if not np.isfinite(v):
                return 1
            if finite_action:
                if v != np.floor(v) or v < 0 or v >= ci[_NACT]:
                    return 1
            elif abs(v) > 1.0 + 1e-6:
                return 1
    h = cf[_H]
    v_dc = cf[_VDC]
    u_max = cf[_UMAX]
    friction = cf[_FRICTION]
    max_steps = cf[_MAXSTEPS]
    fi = ci[_FRIC]
    n_app = ci[_NAPP]
    n_interval = ci[_INTERVAL]
    target = ci[_TARGET] != 0
    n_dwell = ci[_DWELL]
    k_obs, n_lim, n_soft, n_ref = ci[_K], ci[_L], ci[_S], ci[_R]
    o_src = _IHEAD
    o_lim = o_src + k_obs
    o_soft = o_lim + n_lim
    o_ctrl = o_soft + n_soft
    f_scale = _FHEAD
    f_bound = f_scale + k_obs
    f_trip = f_bound + k_obs
    f_soft = f_trip + n_lim
    f_ctrl = f_soft + n_soft
    n_sig = 16
    m = 1 if (mode == FINITE_ABSTRACT or mode == CONT_ABSTRACT) else 2
    duty0 = U0 + m
    app0 = duty0 + (3 if m == 2 else 0)
    c23 = 2.0 * v_dc / 3.0
    for c in prange(n_chunks):
        lo = c * n_rows // n_chunks
        hi = (c + 1) * n_rows // n_chunks
        sg = np.empty(n_sig)
        so = np.empty(n_sig)
        u_seg = np.zeros((7, m))
        frac = np.ones(7)
        duty = np.zeros(3)
        app = np.empty(n_app)
        k1 = np.empty(n)
        k2 = np.empty(n)
        k3 = np.empty(n)
        k4 = np.empty(n)
        tmp = np.empty(n)
        for r in range(lo, hi):
            xr = x[r]
            pr = _ROW_PARAMS(rows_p, r, p)
            ipr = _ROW_INNER(rows_ip, r, ip)
            rw_sum = 0.0
            blow = False
            tripped = -1
            term = False
            reached = False
            in_band = True
            acc = 0.0
            n_done = 0
            for _s in range(n_interval):
                # ---- the applied action (inner loop, or the one-sample delay) and the plant input
                if cascade:
                    _INNER_ROW(xr, a[r], pr, ipr, app)
                else:
                    for j in range(na):
                        v = a[r, j]
                        if not finite:
                            v = min(max(v, -1.0), 1.0)
                        if ci[_DELAY]:
                            app[j] = pending[r, j]
                            pending[r, j] = v
                        else:
                            app[j] = v
                n_seg = 1
                frac[0] = 1.0
                if mode == FINITE_DRIVE:
                    kk = int(app[0])
                    u_seg[0, 0] = v_dc * _VEC[kk, 0]
                    u_seg[0, 1] = v_dc * _VEC[kk, 1]
                elif mode == FINITE_ABSTRACT:
                    u_seg[0, 0] = (app[0] - 1.0) * u_max
                elif mode == CONT_ABSTRACT:
                    u_seg[0, 0] = app[0] * u_max
                else:
                    svm_row(app[0] * c23, app[1] * c23, v_dc, duty)
                    for j in range(3):
                        out[r, duty0 + j] = duty[j]
                    if mode == SVM_SWITCHED:
                        pwm_row(duty, v_dc, frac, u_seg)
                        n_seg = 7
                    else:
                        _clarke_volts(duty[0], duty[1], duty[2], v_dc, u_seg[0])
                if mode == SVM_SWITCHED:
                    _clarke_volts(duty[0], duty[1], duty[2], v_dc, out[r, U0:U0 + 2])
                else:
                    for j in range(m):
                        out[r, U0 + j] = u_seg[0, j]
                for j in range(n_app):
                    out[r, app0 + j] = app[j]
                # ---- load over the period, then integrate
                d = step_to[r] if t[r] >= step_time[r] - 1e-12 else load[r]
                if fi >= 0:
                    d = d + friction * np.sign(xr[fi])
                out[r, LOAD_PERIOD] = d
                _INTEGRATE_ROW(xr, u_seg[:n_seg], frac[:n_seg], d, pr, h, ci[_SUB], k1, k2, k3, k4, tmp)
                for j in range(n):
                    if not np.isfinite(xr[j]):
                        blow = True
                if blow:
                    for j in range(n):
                        v = xr[j]
                        if np.isnan(v):
                            xr[j] = 0.0
                        elif v == np.inf:
                            xr[j] = 1e300
                        elif v == -np.inf:
                            xr[j] = -1e300
                t[r] = t[r] + h
                steps[r] = steps[r] + 1
                n_done += 1
                # ---- signals, trips, reward
                _SIGNALS_ROW(xr, pr, sg)
                for k in range(n_lim):
                    if tripped < 0 and abs(sg[ci[o_lim + k]]) > cf[f_trip + k]:
                        tripped = k
                term = blow or tripped >= 0
                in_band = True
                acc = 0.0
                for j in range(n_ref):
                    e = abs(sg[ci[o_ctrl + j]] - ref[r, j])
                    if not e <= band[r, j]:
                        in_band = False
                    acc += e / cf[f_ctrl + j]
                if ci[_RWD] == 0:
                    rw = -(acc / n_ref)
                else:
                    rw = -(0.0 if in_band else 1.0)
                for k in range(n_soft):
                    rw = rw - cf[_LPEN] * np.maximum(abs(sg[ci[o_soft + k]]) / cf[f_soft + k] - 1.0, 0.0)
                if term:
                    rw = rw - max(max_steps - steps[r], 0.0)
                if np.isnan(rw) or np.isinf(rw):
                    rw = -1e6
                rw_sum += rw
                if target:
                    dwell[r] = dwell[r] + 1 if in_band else 0
                    reached = not term and dwell[r] >= n_dwell
                if term or reached or steps[r] >= max_steps:
                    break
            if np.isnan(rw_sum) or np.isinf(rw_sum):
                rw_sum = -1e6
            out[r, REWARD] = rw_sum
            out[r, TERMINATED] = 1.0 if (term or reached) else 0.0
            out[r, BLOWUP] = 1.0 if blow else 0.0
            out[r, TRIPPED] = tripped
            out[r, IN_BAND] = 1.0 if in_band else 0.0
            out[r, REACHED] = 1.0 if reached else 0.0
            out[r, SAMPLES] = n_done
            pot = -(acc / n_ref)
            out[r, POTENTIAL] = pot if np.isfinite(pot) else -1e6
            # ---- observation
            d_after = step_to[r] if t[r] >= step_time[r] - 1e-12 else load[r]
            if fi >= 0:
                d_after = d_after + friction * np.sign(xr[fi])
            out[r, LOAD_AFTER] = d_after
            if ci[_MEAS]:                               # encoder angle, noisy currents
                for j in range(n_sig):
                    so[j] = sg[j]
                step = cf[_ENC]
                q = np.floor(sg[ci[_TH]] / step) * step
                so[ci[_COS]] = np.cos(q)
                so[ci[_SIN]] = np.sin(q)
                so[ci[_THE]] = q
                if ci[_NOISE]:
                    so[ci[_IA]] = sg[ci[_IA]] + noise[r, 0]
                    so[ci[_IB]] = sg[ci[_IB]] + noise[r, 1]
            for i in range(k_obs):
                src = ci[o_src + i]
                if src >= 0:
                    v = so[src] if ci[_MEAS] else sg[src]
                elif src == -1:
                    v = d_after
                else:
                    v = ref[r, -2 - src]
                v = v / cf[f_scale + i]
                if np.isnan(v):
                    v = 0.0
                elif v == np.inf:
                    v = 1e3
                elif v == -np.inf:
                    v = -1e3
                b = cf[f_bound + i]
                obs[r, i] = np.float32(min(max(v, -b), b))
    return 0


_TEMPLATE = inspect.getsource(_fused_step)
_TEMPLATE_LINE = inspect.getsourcelines(_fused_step)[1]
_KERNELS: dict = {}


def _plant_key(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


@njit(cache=True, inline="always")
def no_inner_row(xr, command, p, ip, app):
    """The inner loop of ``command="voltage"``: none (the kernel applies the action itself)."""


@njit(cache=True, inline="always")
def shared_row_parameters(rows, r, own):
    """Every row on the env's own parameters (no ``params_range``): ``own`` itself."""
    return own


@njit(cache=True, inline="always")
def inner_row_parameters(rows, r, own):
    """Row r's inner-loop parameters with ``params_range``: its line of ``rows``."""
    return rows[r]


_KERNEL_MAKERS: dict = {}


def kernel_row_parameters(kernel_type):
    """A compiled ``(rows, r, own) -> kernel_type(*rows[r])``: row r's plant kernel tuple with
    ``params_range`` (``rows`` (N, fields) floats; ``own``, the env's tuple, unused)."""
    if kernel_type not in _KERNEL_MAKERS:
        n = len(kernel_type._fields)
        src = (f"def {kernel_type.__name__}_row(rows, r, own):\n    v = rows[r]\n"
               f"    return _K({', '.join(f'v[{j}]' for j in range(n))})\n")
        scope = {"_K": kernel_type}
        exec(src, scope)
        _KERNEL_MAKERS[kernel_type] = njit(inline="always")(scope[f"{kernel_type.__name__}_row"])
    return _KERNEL_MAKERS[kernel_type]


def compiled_step(plant, family: str, parallel: bool = False, inner: str | None = None, row_kernel=None):
    """The compiled fused step of ``plant`` (a ``Plant``) and signal ``family``; ``parallel``:
    the multi-threaded build (``prange`` over row blocks), compiled on first use; ``inner``:
    the name of the inner torque loop of ``command="torque"`` (``qtoc_envs.control.inner.INNER_ROWS``),
    None for ``command="voltage"``; ``row_kernel``: None (every row on the env's parameters) or,
    with ``params_range``, the plant's kernel ``NamedTuple`` type, each row then on its own line of
    the per-row parameter arrays.

    The template's source is compiled per plant (and inner loop) under its own name and file
    position, so numba's on-disk cache (``cache=True``) keeps one entry per build across processes.
    """
    key = (plant.name, family, parallel, inner, row_kernel)
    if key not in _KERNELS:
        _check_dependency_stamp()
        name = (f"_fused_step_{_plant_key(plant.name)}_{family}" + ("" if inner is None else f"_{inner}")
                + ("" if row_kernel is None else "_rows") + ("_parallel" if parallel else ""))
        src = "\n" * (_TEMPLATE_LINE - 1) + _TEMPLATE.replace("def _fused_step(", f"def {name}(", 1)
        if inner is None:
            inner_row = no_inner_row
        else:
            from .control.inner import INNER_ROWS
            inner_row = INNER_ROWS[inner]
        per_row = row_kernel is not None
        scope = dict(globals(), _INTEGRATE_ROW=plant.integrate_row, _SIGNALS_ROW=FAMILIES[family].signal_row,
                     _INNER_ROW=inner_row,
                     _ROW_PARAMS=kernel_row_parameters(row_kernel) if per_row else shared_row_parameters,
                     _ROW_INNER=inner_row_parameters if per_row else shared_row_parameters)
        exec(compile(src, __file__, "exec"), scope)
        _KERNELS[key] = njit(cache=True, parallel=parallel)(scope[name])
    return _KERNELS[key]


#: Batches of at least this many rows run the multi-threaded kernel on numba's threads
#: (``numba.set_num_threads``); None (default): always one thread. Opt in on a machine with
#: idle cores: on a shared or busy one the threads contend and a step gets slower.
PARALLEL_MIN_ROWS: int | None = None


#: Sources compiled into the cached kernels besides this file (numba only watches this one).
_DEPENDENCIES = tuple(Path(__file__).parent / f for f in (
    "physics/plants.py", "physics/formulas.py", "physics/inverter.py", "control/inner.py", "control/mpc.py",
    "control/predict.py", "control/sqtoc.py", "signals.py"))
_stamp_checked = False


def _check_dependency_stamp() -> None:
    """Drop this module's numba cache when plants.py or inverter.py changed since it was built."""
    global _stamp_checked
    if _stamp_checked:
        return
    _stamp_checked = True
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in _DEPENDENCIES)).hexdigest()
    cache_dir = Path(__file__).parent / "__pycache__"
    stamp = cache_dir / "kernels.dependencies"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return
        for f in cache_dir.glob("kernels._fused_step_*"):
            f.unlink(missing_ok=True)
        cache_dir.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass


class StepKernel:
    """A core's packed configuration, work buffers per batch size, and its compiled kernel."""

    def __init__(self, core) -> None:
        task = core.task
        self.core = core
        self.inner = core.inner_name
        #: the kernel tuple type when each row has its own parameters (``params_range``), else None
        self.row_kernel = None if core.params_range is None else type(core.kernel)
        self.kernel = compiled_step(core.plant, task.family, inner=self.inner, row_kernel=self.row_kernel)
        self._parallel_kernel = None
        names = FAMILIES[task.family].slots(core.plant.n_state)
        slot = {nm: j for j, nm in enumerate(names)}
        if core.task.is_abstract:
            self.mode = FINITE_ABSTRACT if core.actuation == "finite" else CONT_ABSTRACT
        elif core.actuation == "finite":
            self.mode = FINITE_DRIVE
        else:
            self.mode = SVM_SWITCHED if core.pwm == "switched" else SVM_AVERAGE
        self.m = 1 if task.is_abstract else 2
        self.duty0 = U0 + self.m
        self.applied0 = self.duty0 + (0 if task.is_abstract else 3)
        self.n_applied = 1 if core.actuation == "finite" else core.input_dim
        self.width = self.applied0 + self.n_applied
        src = []
        for o in core.obs_spec:
            if o.source.startswith("ref:"):
                src.append(-2 - core._ref_index[o.source[4:]])
            elif o.source == "load":
                src.append(-1)
            else:
                src.append(slot[o.source])
        lim_sig = [slot[nm] for nm, _ in core._limits]
        soft_sig = [slot[nm] for nm, _ in core._limit_soft]
        ctrl = [task.controlled[nm] for nm in core.ref_names]
        fi = -1 if core._friction_index is None else core._friction_index
        head = [self.mode, core.delay, fi, 0 if core.reward_kind == "tracking" else 1,
                1 if core.observation == "measured" else 0, core.substeps, core.n_actions,
                len(src), len(lim_sig), len(soft_sig), len(ctrl)]
        head += [slot.get(nm, -1) for nm in ("i_alpha", "i_beta", "cos_theta", "sin_theta", "theta",
                                             "theta_encoder")]
        self.noisy = core.observation == "measured" and core.current_noise > 0
        head.append(1 if self.noisy else 0)
        head += [core.decision_interval, 1 if core.episode_end == "target" else 0, core.dwell_samples,
                 0 if self.inner is None else 1, self.n_applied]
        assert len(head) == _IHEAD
        self.ci = np.array(head + src + lim_sig + soft_sig + [slot[c.signal] for c in ctrl], dtype=np.int64)
        fhead = [core.h, core.v_dc, core.u_max, core.friction, core.limit_penalty,
                 float(core.max_episode_steps), getattr(core, "_encoder_step", 1.0)]
        self.cf = np.array(fhead + list(core.obs_scale) + [float(b) for b in core.obs_bound]
                           + [tr for _, tr in core._limits] + [s for _, s in core._limit_soft]
                           + [c.scale for c in ctrl], dtype=np.float64)
        self._work: dict[int, tuple] = {}
        #: the env's kernel tuple (with ``params_range`` unused by the kernel: its floats, so one build
        #: serves every env of the plant)
        self._own_kernel = core.kernel if self.row_kernel is None else self.row_kernel(*map(float, core.kernel))

    def work(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(action (N, a), noise (N, 2), obs (N, k) float32, out (N, width)) buffers for N rows."""
        w = self._work.get(n)
        if w is None:
            a_dim = self.core.action_dim
            w = (np.zeros((n, a_dim)), np.zeros((n, 2)), np.zeros((n, len(self.core.obs_spec)), np.float32),
                 np.zeros((n, self.width)))
            self._work[n] = w
        return w

    def run(self, batch, a: np.ndarray, noise: np.ndarray, obs: np.ndarray, out: np.ndarray) -> int:
        """One fused step of ``batch`` with actions ``a`` (N, a) float64; 0, or 1 if invalid."""
        n = batch.x.shape[0]
        threads = get_num_threads() if PARALLEL_MIN_ROWS is not None and n >= PARALLEL_MIN_ROWS else 1
        kernel = self.kernel
        if threads > 1:
            if self._parallel_kernel is None:
                self._parallel_kernel = compiled_step(self.core.plant, self.core.task.family, parallel=True,
                                                      inner=self.inner, row_kernel=self.row_kernel)
            kernel = self._parallel_kernel
        return kernel(batch.x, batch.ref, batch.load, batch.step_time, batch.step_to, batch.band,
                      batch.t, batch.steps, batch.pending, batch.dwell, a, noise, self._own_kernel,
                      self.core.inner_params, batch.kernel, batch.inner, self.ci, self.cf, obs, out, threads)
