"""Double-integrator controllers (ch. 5): backward induction (§3.3.1), the FS cost (5.15), SQTOC.

The DI with load and reference (5.11)–(5.12) in error coordinates ``e_0 = x_0 − d``,
``e_1 = x_1 − x_1*`` is ``e_0⁺ = e_0 + (h/τ_0)u``, ``e_1⁺ = e_1 + (h/τ_1)e_0 + (h²/(2τ_0τ_1))u``
(5.3, exact), u ∈ {−û, 0, û} (finite) or [−û, û] (continuous), |x_0| ≤ x̂_0.

**The lattice (5.7).** With ``q_0 = hû/τ_0`` and ``q_1 = h²û/(2τ_0τ_1)``, the points
``e = (j q_0, k q_1)`` with integers j, k map to lattice points: ``j⁺ = j + s``,
``k⁺ = k + 2j + s`` for u = sû. Those that reach the origin exactly are the ones with
``k + j`` even, i.e. ``e_1 ± τe_0² + (h²û/(τ_0τ_1)) i = 0`` (5.7, û restored, thesis-notes
erratum 11). Backward induction is a breadth-first search from the origin over the
inverse map ``j = j⁺ − s``, ``k = k⁺ − 2j⁺ + s`` on integer keys, discarding |x_0| > x̂_0.

Finite-actuation action indices are the env's: 0 → −û, 1 → 0, 2 → +û.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from qtoc_envs import checks
from qtoc_envs.physics import switching_curves

from .abstract import AbstractPolicy
from .fsmpc import fs_mpc_select
from .predict import di_next
from .registry import register
from .sqtoc import K_LINEAR, sqtoc_di

DOUBLE_INTEGRATOR = ("qtoc/DoubleIntegrator-v0",)


# ----------------------------------------------------------------------------- FS cost
@njit(cache=True)
def fs_cost(e0: float, e1: float, tau: float, x0_max: float, d: float) -> float:
    """The FS cost (5.15)–(5.16) with the corrected limits (5.13)/(5.14) (thesis-notes erratum 13).

    ``F_c = |ẽ_1 + sgn(e_0) τ e_0²|``, ``ẽ_1 = clip(e_1, ě_1, ê_1)``,
    ``ê_1 = τ(x̂_0 + d)²`` (decelerating branch), ``ě_1 = −τ(x̂_0 − d)²`` (accelerating).
    """
    e1c = min(max(e1, -tau * (x0_max - d) ** 2), tau * (x0_max + d) ** 2)
    return abs(e1c + np.sign(e0) * tau * e0 * e0)


@njit(cache=True)
def fs_costs(e0: np.ndarray, e1: np.ndarray, tau: float, x0_max: float, d: float) -> np.ndarray:
    """:func:`fs_cost` over arrays of predicted errors (the candidates)."""
    if e1.shape[0] != e0.shape[0]:
        raise ValueError("fs_costs: e0 and e1 differ in length")
    out = np.empty(e0.shape[0])
    for j in range(e0.shape[0]):
        out[j] = fs_cost(e0[j], e1[j], tau, x0_max, d)
    return out


# ----------------------------------------------------------------------------- backward induction
@njit(cache=True)
def _bfs(j_lo: int, j_hi: int, k_max: int):
    nj = j_hi - j_lo + 1
    nk = 2 * k_max + 1
    value = np.full((nj, nk), -1, dtype=np.int32)
    action = np.zeros((nj, nk), dtype=np.int8)
    queue_j = np.empty(nj * nk, dtype=np.int64)
    queue_k = np.empty(nj * nk, dtype=np.int64)
    value[-j_lo, k_max] = 0
    queue_j[0] = 0
    queue_k[0] = 0
    head, tail = 0, 1
    while head < tail:
        jp = queue_j[head]
        kp = queue_k[head]
        head += 1
        v = value[jp - j_lo, kp + k_max]
        for s in (0, -1, 1):
            j = jp - s
            k = kp - 2 * jp + s
            if j < j_lo or j > j_hi or k < -k_max or k > k_max:
                continue
            if value[j - j_lo, k + k_max] >= 0:
                continue
            value[j - j_lo, k + k_max] = v + 1
            action[j - j_lo, k + k_max] = s
            queue_j[tail] = j
            queue_k[tail] = k
            tail += 1
    return value, action


class BackwardInductionTable:
    """Minimum step counts and optimal inputs of the finite DI on the lattice (5.7).

    Args:
        tau0, tau1, u_max, x0_max: the DI (5.1). h: period [s]. d: the load (shifts the
            x_0 window: ``|e_0 + d| ≤ x̂_0``). k_max: the table covers |k| ≤ k_max; values
            are exact for |k| ≤ k_max − 2·(j span)² (trajectories leave the start's k by
            less than that).

    Attributes:
        q0, q1: lattice spacings of e_0 and e_1. j_lo, j_hi: the x_0 window in lattice
        units. value: (nj, 2k_max+1) int32 steps to the origin (−1: unreachable).
        action: int8 s ∈ {−1, 0, 1} of the first optimal step (u = sû).
    """

    def __init__(self, tau0: float, tau1: float, u_max: float, x0_max: float, h: float, d: float,
                 k_max: int) -> None:
        if k_max < 1:
            raise ValueError(f"k_max: expected a positive integer, got {k_max!r}")
        self.q0 = h * u_max / tau0
        self.q1 = h * h * u_max / (2.0 * tau0 * tau1)
        self.d = d
        self.j_lo = int(math.ceil((-x0_max - d) / self.q0 - 1e-9))
        self.j_hi = int(math.floor((x0_max - d) / self.q0 + 1e-9))
        if not self.j_lo <= 0 <= self.j_hi:
            raise ValueError(f"d: |d| = {abs(d)!r} leaves no x_0 window around e_0 = 0")
        self.k_max = int(k_max)
        self.value, self.action = _bfs(self.j_lo, self.j_hi, self.k_max)

    @property
    def trusted_k(self) -> int:
        """|k| up to which the values are exact (module doc)."""
        return self.k_max - 2 * (self.j_hi - self.j_lo) ** 2

    def key(self, e0: float, e1: float) -> tuple[int, int]:
        """The nearest lattice point (j, k) with k + j even (reachable parity)."""
        j = min(max(int(round(e0 / self.q0)), self.j_lo), self.j_hi)
        y = e1 / self.q1
        k = int(round(y))
        if (k + j) % 2:
            k = k + 1 if y > k else k - 1
        return j, k

    def covers(self, j: int, k: int) -> bool:
        return self.j_lo <= j <= self.j_hi and abs(k) <= self.trusted_k

    def steps(self, j: int, k: int) -> int:
        return int(self.value[j - self.j_lo, k + self.k_max])

    def first_input(self, j: int, k: int) -> int:
        """s ∈ {−1, 0, 1} of the optimal first step (0 at the origin)."""
        return int(self.action[j - self.j_lo, k + self.k_max])


# ----------------------------------------------------------------------------- policies
class DIPolicy(AbstractPolicy):
    """Shared decoding for the DI env: x_0, x_1, x_1*, d from the observation; the exact step
    (5.3) for delay compensation (:mod:`baselines.abstract`)."""

    def __init__(self, env) -> None:
        super().__init__(env)
        p = self.model.params
        self.tau0, self.tau1, self.u_max, self.x0_max = p.tau0, p.tau1, self.model.u_max, p.x0_max
        self.tau = switching_curves.PY.di_tau(self.tau0, self.tau1, self.u_max)
        self.h = self.model.h
        self._names = self.model.observation_names
        self._scale = self.model.obs_scale

    def state(self, obs) -> tuple[float, float, float, float]:
        """(x_0, x_1, x_1*, d) from the observation."""
        o = dict(zip(self._names, (np.asarray(obs).reshape(-1) * self._scale).tolist()))
        return o["x0"], o["x1"], o["x1_ref"], o["d"]

    def advance(self, x, u: float) -> tuple[float, float, float, float]:
        x0, x1, x1_ref, d = x
        x0n, x1n = di_next(x0, x1, u, d, self.tau0, self.tau1, self.h)
        return float(x0n), float(x1n), x1_ref, d


#: The largest backward-induction table :class:`OptimalBI` builds [cells; 5 bytes each, about
#: 0.4 s of compiled search per 10⁷]: the thesis step at the default h takes 9.6·10⁶ cells. The
#: table grows as 1/h³ (and with τ_0³/û³): h = 10 µs would take 2.8 GB for that step.
MAX_TABLE_CELLS = 10 ** 8


class OptimalBI(DIPolicy):
    """The time-optimal policy of the finite DI by backward induction (§3.3.1, Figs 5.1–5.3).

    The table is built on first use (and rebuilt when the load changes or the state leaves
    it) for the x_0 window of the current load. Off-lattice states act as their nearest
    lattice point (:meth:`BackwardInductionTable.key`). Its size is bounded by
    :data:`MAX_TABLE_CELLS`.

    Raises:
        ValueError: (at construction) the settings (h, û, the model's τ_0, τ_1, x̂_0) leave no
            table within :data:`MAX_TABLE_CELLS` for any error; (in ``predict``) the error
            |x_1 − x_1*| of the observation needs a larger table than that.
    """

    name = "optimal_bi"

    def __init__(self, env) -> None:
        super().__init__(env)
        self.table: BackwardInductionTable | None = None
        self._span = int(math.ceil(2 * self.x0_max / (self.h * self.u_max / self.tau0))) + 1
        self._q1 = self.h ** 2 * self.u_max / (2 * self.tau0 * self.tau1)
        self._check_size(10 + 2 * self._span ** 2, "sampling_time, v_dc or model")

    def _check_size(self, k_max: int, what: str) -> None:
        cells = (self._span + 1) * (2 * k_max + 1)
        if cells > MAX_TABLE_CELLS:
            raise ValueError(f"{what}: optimal_bi's backward-induction table would take {cells:.3g} cells "
                             f"(> MAX_TABLE_CELLS = {MAX_TABLE_CELLS:.0e}) at h = {self.h:.4g} s, û = {self.u_max:.4g}, "
                             f"τ_0 = {self.tau0:.4g} s, τ_1 = {self.tau1:.4g} s, x̂_0 = {self.x0_max:.4g}: it grows as "
                             "1/h³; expected a longer sampling_time, a larger û or a smaller error")

    def table_for(self, e1: float, d: float) -> BackwardInductionTable:
        t = self.table
        if t is None or t.d != d or abs(e1) / t.q1 > t.trusted_k:
            k_max = int(1.2 * abs(e1) / self._q1) + 10 + 2 * self._span ** 2
            self._check_size(k_max, f"observation: |x_1 − x_1*| = {abs(e1):.4g}")
            self.table = t = BackwardInductionTable(self.tau0, self.tau1, self.u_max, self.x0_max, self.h, d, k_max)
        return t

    def decide(self, x):
        x0, x1, x1_ref, d = x
        e0, e1 = x0 - d, x1 - x1_ref
        t = self.table_for(e1, d)
        j, k = t.key(e0, e1)
        return t.first_input(j, k) + 1


class FSCostDI(DIPolicy):
    """The FS cost-function controller (5.15): horizon 1 over {−û, 0, û} through (5.3),
    cost :func:`fs_cost` with the corrected (5.13)/(5.14); candidates breaking |x_0| ≤ x̂_0
    are skipped (thesis-notes §5.1)."""

    name = "fs_cost"

    def __init__(self, env) -> None:
        super().__init__(env)
        self.candidates = np.array([-self.u_max, 0.0, self.u_max])

    def decide(self, x):
        x0, x1, x1_ref, d = x
        tau, x0_max = self.tau, self.x0_max

        def predict(u):
            return di_next(x0, x1, u, d, self.tau0, self.tau1, self.h)

        def cost(pred):
            return fs_costs(pred[0] - d, pred[1] - x1_ref, tau, x0_max, d)

        return fs_mpc_select(predict, cost, self.candidates, lambda pred: np.abs(pred[0]) <= x0_max * (1 + 1e-12))


class SQTOCDI(DIPolicy):
    """SQTOC (5.19)–(5.27) on the continuous DI; action u/û.

    Args:
        k: the linear-law gain of (5.24) (0.24498: ζ = 1/√2).
    """

    name = "sqtoc"

    def __init__(self, env, k: float = K_LINEAR) -> None:
        super().__init__(env)
        self.k = checks.real("k", k, positive=True)

    def decide(self, x):
        x0, x1, x1_ref, d = x
        out = sqtoc_di(x0, x1, x1_ref, d, self.tau0, self.tau1, self.u_max, self.x0_max, self.h, self.k)
        return np.array([out.u / self.u_max], dtype=np.float32)


register("optimal_bi", OptimalBI, envs=DOUBLE_INTEGRATOR, actuations=("finite",),
         description="time-optimal policy by backward induction on the lattice (5.7)")
register("fs_cost", FSCostDI, envs=DOUBLE_INTEGRATOR, actuations=("finite",),
         description="FS cost-function controller (5.15) with corrected (5.13)/(5.14)")
register("sqtoc", SQTOCDI, envs=DOUBLE_INTEGRATOR, actuations=("continuous",),
         description="SQTOC (5.19)–(5.27)")
