"""The integrators: one chunk of vertices, every family, along a step schedule.

The default is an *exponential Adams-Bashforth* method of order ``p`` (Hochbruck & Ostermann,
Acta Numerica 19, 2010, section 2.5) on ``z' = L z + B_f r + P g``:

    z_{n+1} = exp(hL) z_n + sum_{i<p} W_i g_{n-i} + F_n,

``W_i`` integrating the polynomial through the last ``p`` values of ``g`` exactly against the
linear flow and ``F_n`` the exact response of the linear part to the cubic through ``r`` at
thirds of the step. The compensator (however fast its poles) and the nominal robot loop are
advanced exactly; each step costs one evaluation of ``g``. The first ``p - 1`` points come from
exponential collocation (a fixed count of fixed-point iterations, so that a vertex's result does
not depend on the other vertices) on the finest level of the schedule, whose step then doubles
level by level. Classical RK4 and Cox-Matthews ETDRK4 are kept for comparison.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from math import isfinite
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .batch import ClosedLoopBatch
from .exponential import linear_part, phi_functions, phi_times, quadrature_weights
from .schedule import Level, Schedule

__all__ = ["ChunkOutput", "integrate"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ChunkOutput:
    """Samples of one chunk: per family ``(V, T, n)`` arrays keyed by signal, in input order."""

    signals: tuple[dict[str, FloatArray], ...]
    diverged_at: tuple[FloatArray, ...]
    integrate_s: float
    pinocchio_s: float
    evaluations: int


class _Recorder:
    """Output samples and divergence of every family (rows in batch order).

    Samples are kept time-major (``(T, V, n)``: each record is one contiguous copy) and turned
    into ``(V, T, n)`` once at the end.
    """

    def __init__(
        self, batch: ClosedLoopBatch, sched: Schedule, store: Sequence[str], bound: float
    ) -> None:
        n, V, T = batch.n, batch.V, sched.n_out
        self.batch, self.n, self.bound = batch, n, bound
        self.store = tuple(store)
        self.out = [{k: np.empty((T, V, n)) for k in self.store} for _ in batch.comps]
        self.div_at = [np.full(V, np.nan) for _ in batch.comps]
        self.alive = [np.ones(V, dtype=bool) for _ in batch.comps]
        self.dead = [~a for a in self.alive]
        self.any_dead = False  # a row has died (then dead rows are reset at every point)

    def check(self, zs: list[FloatArray], t: float, z0s: list[FloatArray]) -> list[NDArray[Any]]:
        """Mark rows that left the bound at time ``t`` and reset every dead row to ``z0``.

        A whole-array test first (the largest and smallest of ``q, qd``, the sum of the
        compensator states); rows are only looked at when it fails.
        """
        n2, b = 2 * self.n, self.bound
        for f, z in enumerate(zs):
            x = z[:, :n2]  # NaN fails both comparisons
            if x.max() <= b and x.min() >= -b and (z.shape[1] == n2 or isfinite(z[:, n2:].sum())):
                continue
            ok = np.abs(z[:, :n2]).max(axis=1) <= self.bound
            ok &= np.isfinite(z[:, n2:].sum(axis=1))
            bad = ~ok
            new = bad & self.alive[f]
            self.div_at[f][new] = t
            self.alive[f] &= ~new
            self.dead[f] = ~self.alive[f]
            self.any_dead |= bool(bad.any())
            z[bad] = z0s[f]
        return self.dead

    def record(self, zs: list[FloatArray], k: int, yr0s: list[FloatArray]) -> None:
        n = self.n
        for f, z in enumerate(zs):
            o = self.out[f]
            o["q"][k] = z[:, :n]
            if "qd" in o:
                o["qd"][k] = z[:, n : 2 * n]
            if "y_r" in o:
                o["y_r"][k] = self.batch.output_yr(f, z, yr0s[f])

    def result(self, sched: Schedule) -> tuple[tuple[dict[str, FloatArray], ...], tuple[Any, ...]]:
        inv = self.batch.unsort()
        t = sched.t_out
        sig = []
        for f, o in enumerate(self.out):
            div = self.div_at[f][inv]
            after = t[None, :] >= div[:, None]  # NaN compares False: rows that did not diverge
            d = {}
            for k, arr in o.items():
                out = np.ascontiguousarray(arr.transpose(1, 0, 2)[inv])  # one gather
                if np.isfinite(div).any():
                    out[after] = np.nan
                d[k] = out
            sig.append(d)
        return tuple(sig), tuple(d[inv] for d in self.div_at)


def _stack(weights: Sequence[FloatArray], n: int) -> FloatArray:
    """``[W_0[:, :n], W_1[:, :n], ...]^T`` so that ``hstack(g_i) @ it = sum_i W_i P g_i``."""
    return np.ascontiguousarray(np.hstack([w[:, :n] for w in weights]).T)


@dataclass(frozen=True, eq=False)
class _StepWeights:
    """What a step of length ``h`` needs, whatever the level's span and reference."""

    ET: FloatArray  # exp(hL)^T
    Wr: tuple[FloatArray, ...]  # the reference's quadrature weights at thirds of the step
    W: FloatArray  # Adams weights, stacked (see _stack)
    W_start: tuple[FloatArray, ...]  # the start-up collocation block's weights


#: Step weights by ``(L, B_f, h, p)``: the step check's runs and the main run share their steps
#: (a halved schedule's levels are the finer levels of the unhalved one).
_WEIGHTS: dict[tuple[bytes, bytes, float, int], _StepWeights] = {}
_WEIGHTS_KEPT = 64


def _step_weights(L: FloatArray, Bf: FloatArray, h: float, p: int) -> _StepWeights:
    key = (L.tobytes() + repr(L.shape).encode(), Bf.tobytes(), h, p)
    hit = _WEIGHTS.get(key)
    if hit is not None:
        return hit
    n = Bf.shape[1]
    N = L.shape[0]
    Pq = np.zeros((N, n))
    Pq[n : 2 * n] = np.eye(n)
    phis = phi_times(h * L, np.hstack([Pq, Bf]), max(p, 4))
    out = _StepWeights(
        ET=np.ascontiguousarray(phis[0].T),
        Wr=tuple(w[:, n:].T for w in quadrature_weights(phis, h, [0, 1 / 3, 2 / 3, 1])),
        W=_stack(quadrature_weights(phis, h, [-i for i in range(p)]), n),
        W_start=tuple(
            _stack(quadrature_weights(phis, h, [i - m for i in range(p)]), n) for m in range(p - 1)
        ),
    )
    if len(_WEIGHTS) >= _WEIGHTS_KEPT:
        _WEIGHTS.pop(next(iter(_WEIGHTS)))
    _WEIGHTS[key] = out
    return out


class _AdamsLevel:
    """Matrices of the exponential Adams method for one family on one level."""

    def __init__(self, L: FloatArray, Bf: FloatArray, D_r: FloatArray, lv: Level, p: int) -> None:
        w = _step_weights(L, Bf, lv.h, p)
        R = lv.R
        S = (R.shape[0] - 1) // 3
        self.F: FloatArray = R[0 : 3 * S : 3] @ w.Wr[0]
        for i in range(1, 4):
            self.F += R[i : i + 3 * S : 3] @ w.Wr[i]
        self.ET = w.ET
        self.W = w.W
        self.W_start = list(w.W_start)
        self.yr0 = R[::3] @ D_r.T  # D_r r at the level's points
        self.start = lv.start

    def ring(self, p: int) -> list[FloatArray]:
        """``M[r]``: ``[z | g slots] @ M[i % p]`` is one step from point ``i``.

        The history of ``g`` lives in ``p`` slots beside the state, ``g`` at point ``j`` in slot
        ``j % p``; ``M[r]`` routes each slot to its Adams weight, so a step is one product.
        """
        N = self.ET.shape[0]
        n = self.W.shape[0] // p
        out = []
        for r in range(p):
            M = np.zeros((N + p * n, N))
            M[:N] = self.ET
            for k in range(p):
                slot = (r - k) % p
                M[N + slot * n : N + (slot + 1) * n] = self.W[k * n : (k + 1) * n]
            out.append(M)
        return out


class _Run:
    """State of one chunk's integration: the batch, its families' states and the recorder."""

    def __init__(
        self, batch: ClosedLoopBatch, sched: Schedule, x0: FloatArray, rec: _Recorder
    ) -> None:
        self.batch, self.sched, self.rec = batch, sched, rec
        n = batch.n
        self.z0s = []
        for N in batch.sizes:
            z0 = np.zeros(N)
            z0[: 2 * n] = x0
            self.z0s.append(z0)
        l0, l1 = batch.gains.lambda0, batch.gains.lambda1
        self.lin = [linear_part(c, l0, l1) for c in batch.comps]

    def point(
        self, zs: list[FloatArray], lv: Level, i: int, yr0s: list[FloatArray]
    ) -> list[NDArray[np.bool_]]:
        """Divergence check and output of the new point ``i`` of level ``lv``; dead rows."""
        dead = self.rec.check(zs, i * lv.h, self.z0s)
        if i % lv.out_every == 0:
            self.rec.record(zs, i // lv.out_every, yr0s)
        return dead


def _zero_dead(gs: list[FloatArray], dead: list[NDArray[np.bool_]]) -> list[FloatArray]:
    for g, d in zip(gs, dead, strict=True):
        if d.any():
            g[d] = 0.0
    return gs


def _collocation(
    run: _Run, mats: list[_AdamsLevel], zs: list[FloatArray]
) -> tuple[list[FloatArray], deque[list[FloatArray]]]:
    """Points ``0 .. p-1`` of the finest level by exponential collocation (fixed-point)."""
    batch, p = run.batch, run.sched.order
    lv = run.sched.levels[0]
    yr = [[m.yr0[i] for m in mats] for i in range(p)]
    run.point(zs, lv, 0, yr[0])
    g0 = batch.g(zs, yr[0])
    gs = [g0] * p
    pts = [zs] * p
    for _ in range(run.sched.iterations):
        H = [np.hstack([g[f] for g in gs]) for f in range(len(zs))]
        pts = [zs]
        for m in range(p - 1):
            pts.append(
                [
                    z @ a.ET + Hf @ a.W_start[m] + a.F[m]
                    for z, a, Hf in zip(pts[m], mats, H, strict=True)
                ]
            )
        gs = [g0] + [batch.g(pts[m], yr[m]) for m in range(1, p)]
    for m in range(1, p):
        dead = run.point(pts[m], lv, m, yr[m])
        _zero_dead(gs[m], dead)
    return pts[-1], deque(gs, maxlen=2 * p - 1)


class _Stepper:
    """One family's steps on one level: ``[z | g slots] @ M[i % p] + F_i``.

    A compensator that does not read ``q`` (``B_q = 0``, the prefilter) has the same states at
    every vertex (they start at zero and see ``r`` only; ``exp(hL)`` and the Adams weights have
    exact zeros from ``q, qd, g`` to them): they advance once, ``x_k exp(h A)^T + F``, and are
    copied to every row, and the products give only ``q, qd``.
    """

    def __init__(self, a: _AdamsLevel, p: int, n2: int, xk: FloatArray | None) -> None:
        self.p, self.n2, self.start = p, n2, a.start
        self.rings = a.ring(p)
        self.F = a.F
        self.xk = xk
        if xk is not None:
            self.rings = [np.ascontiguousarray(M[:, :n2]) for M in self.rings]
            self.Fq = np.ascontiguousarray(a.F[:, :n2])
            self.Fk = np.ascontiguousarray(a.F[:, n2:])
            self.EkT = np.ascontiguousarray(a.ET[n2:, n2:])
        self.buf: FloatArray | None = None  # the product, before F is added

    @staticmethod
    def shared_start(a: _AdamsLevel, z0: FloatArray, n2: int, points: int) -> FloatArray:
        """The shared compensator states at point ``points`` of the finest level."""
        xk = z0[n2:]
        for m in range(points):
            xk = xk @ a.ET[n2:, n2:] + a.F[m, n2:]
        return xk

    def advance(self, Xf: FloatArray, i: int, N: int) -> None:
        """Step ``i -> i + 1`` of ``Xf = [z | g slots]`` in place (``N`` state columns)."""
        M, k = self.rings[i % self.p], i - self.start
        if self.buf is None:
            self.buf = np.empty((Xf.shape[0], M.shape[1]))
        np.matmul(Xf, M, out=self.buf)
        if self.xk is None:
            np.add(self.buf, self.F[k], out=Xf[:, :N])
            return
        xk = self.xk @ self.EkT + self.Fk[k]
        np.add(self.buf, self.Fq[k], out=Xf[:, : self.n2])
        Xf[:, self.n2 : N] = xk
        self.xk = xk


def _adams(run: _Run, tick: Callable[[int], None]) -> None:
    """The exponential Adams method along every level of the schedule."""
    batch, sched = run.batch, run.sched
    p, n = sched.order, batch.n
    zs = [np.tile(z0, (batch.V, 1)) for z0 in run.z0s]
    hist: deque[list[FloatArray]] = deque()
    shared = [c.order > 0 and not np.any(c.B_q) for c in batch.comps]
    xks: list[FloatArray | None] = [None] * len(zs)
    for li, lv in enumerate(sched.levels):
        mats = [
            _AdamsLevel(L, Bf, c.D_r, lv, p)
            for (L, Bf), c in zip(run.lin, batch.comps, strict=True)
        ]
        first = lv.start
        if li == 0:
            zs, hist = _collocation(run, mats, zs)
            first = p - 1
            xks = [
                _Stepper.shared_start(a, z0, 2 * n, p - 1) if sh else None
                for a, z0, sh in zip(mats, run.z0s, shared, strict=True)
            ]
        else:  # every other point of the finer level: its step doubled
            hist = deque(list(hist)[::-2][:p][::-1], maxlen=2 * p - 1)
        steppers = [_Stepper(a, p, 2 * n, xk) for a, xk in zip(mats, xks, strict=True)]
        X = []  # per family [z | g slots], g at point j in slot j % p
        for f, z in enumerate(zs):
            N = z.shape[1]
            Xf = np.empty((batch.V, N + p * n))
            Xf[:, :N] = z
            for k in range(p):
                slot = (first - k) % p
                Xf[:, N + slot * n : N + (slot + 1) * n] = hist[-1 - k][f]
            X.append(Xf)
        sizes = [z.shape[1] for z in zs]
        zs = [Xf[:, :N] for Xf, N in zip(X, sizes, strict=True)]  # views, advanced in place
        yr0 = np.stack([a.yr0 for a in mats], axis=1)  # (points, families, n)
        final = lv is sched.levels[-1]
        for i in range(first, lv.end):
            for Xf, N, st in zip(X, sizes, steppers, strict=True):
                st.advance(Xf, i, N)
            yr0s = yr0[i + 1 - lv.start]
            dead = run.point(zs, lv, i + 1, yr0s)
            if run.rec.any_dead:
                for g in hist:
                    _zero_dead(g, dead)
                for Xf, N, d in zip(X, sizes, dead, strict=True):
                    Xf[d, N:] = 0.0
            if not (final and i + 1 == lv.end):
                g = batch.g(zs, yr0s)
                if run.rec.any_dead:
                    _zero_dead(g, dead)
                hist.append(g)
                slot = (i + 1) % p
                for Xf, N, gf in zip(X, sizes, g, strict=True):
                    Xf[:, N + slot * n : N + (slot + 1) * n] = gf
            tick(1)
        xks = [st.xk for st in steppers]
        zs = [np.ascontiguousarray(z) for z in zs]


class _RungeKutta:
    """Matrices of RK4 (``"rk4"``) or ETDRK4 (``"etdrk4"``) for one family, main level only."""

    def __init__(self, L: FloatArray, Bf: FloatArray, D_r: FloatArray, lv: Level, method: str):
        n = Bf.shape[1]
        h, R = lv.h, lv.R
        self.n, self.h, self.method = n, h, method
        self.yr0 = R @ D_r.T  # at every half step
        if method == "rk4":
            self.LT = np.ascontiguousarray(L.T)
            self.FL = R @ Bf.T
            return
        E, p1, p2, p3 = phi_functions(h * L)
        E2, q1, _, _ = phi_functions(0.5 * h * L)
        Q2 = 0.5 * h * q1
        f1 = h * (p1 - 3.0 * p2 + 4.0 * p3)
        f2 = h * (2.0 * p2 - 4.0 * p3)
        f3 = h * (4.0 * p3 - p2)
        sl = slice(n, 2 * n)
        self.ET = np.ascontiguousarray(E.T)
        self.E2T = np.ascontiguousarray(E2.T)
        self.Q2PT = np.ascontiguousarray(Q2[:, sl].T)
        self.FPT = np.ascontiguousarray(np.hstack([f1[:, sl], f2[:, sl], f3[:, sl]]).T)
        self.FQ = R @ (Q2 @ Bf).T
        self.FQc = 2.0 * self.FQ[1::2] - self.FQ[0:-1:2]
        self.Fstep = R[0:-1:2] @ (f1 @ Bf).T + 2.0 * R[1::2] @ (f2 @ Bf).T + R[2::2] @ (f3 @ Bf).T


def _runge_kutta(run: _Run, tick: Callable[[int], None]) -> None:
    """Classical RK4 or ETDRK4 on the main level (four evaluations per step)."""
    batch, lv = run.batch, run.sched.levels[0]
    mats = [
        _RungeKutta(L, Bf, c.D_r, lv, run.sched.method)
        for (L, Bf), c in zip(run.lin, batch.comps, strict=True)
    ]
    n = batch.n
    zs = [np.tile(z0, (batch.V, 1)) for z0 in run.z0s]
    run.point(zs, lv, 0, [m.yr0[0] for m in mats])

    def g(states: list[FloatArray], k: int) -> list[FloatArray]:
        return batch.g(states, [m.yr0[k] for m in mats])

    def f(states: list[FloatArray], k: int) -> list[FloatArray]:
        out = [z @ m.LT + m.FL[k] for z, m in zip(states, mats, strict=True)]
        for d, gg in zip(out, g(states, k), strict=True):
            d[:, n : 2 * n] += gg
        return out

    h = lv.h
    for j in range(lv.end):
        k = 2 * j
        if run.sched.method == "rk4":
            k1 = f(zs, k)
            k2 = f([z + 0.5 * h * a for z, a in zip(zs, k1, strict=True)], k + 1)
            k3 = f([z + 0.5 * h * a for z, a in zip(zs, k2, strict=True)], k + 1)
            k4 = f([z + h * a for z, a in zip(zs, k3, strict=True)], k + 2)
            zs = [
                z + (h / 6.0) * (a + 2.0 * (b + c) + d)
                for z, a, b, c, d in zip(zs, k1, k2, k3, k4, strict=True)
            ]
        else:
            gu = g(zs, k)
            Eu = [z @ m.E2T for z, m in zip(zs, mats, strict=True)]
            a = [e + x @ m.Q2PT + m.FQ[k] for e, x, m in zip(Eu, gu, mats, strict=True)]
            ga = g(a, k + 1)
            b = [e + x @ m.Q2PT + m.FQ[k + 1] for e, x, m in zip(Eu, ga, mats, strict=True)]
            gb = g(b, k + 1)
            c = [
                x @ m.E2T + (2.0 * y - u) @ m.Q2PT + m.FQc[j]
                for x, y, u, m in zip(a, gb, gu, mats, strict=True)
            ]
            gc = g(c, k + 2)
            zs = [
                z @ m.ET + np.hstack([u, x + y, w]) @ m.FPT + m.Fstep[j]
                for z, u, x, y, w, m in zip(zs, gu, ga, gb, gc, mats, strict=True)
            ]
        run.point(zs, lv, j + 1, [m.yr0[k + 2] for m in mats])
        tick(1)


def integrate(
    batch: ClosedLoopBatch,
    sched: Schedule,
    x0: FloatArray,
    *,
    store: Sequence[str] = ("q", "qd", "y_r"),
    divergence_bound: float = 1e3,
    tick: Callable[[int], None] | None = None,
) -> ChunkOutput:
    """Integrate every family of ``batch`` along ``sched`` from ``[q; qd] = x0``.

    ``tick(k)`` is called after each step (progress). Samples after a row's divergence time are
    NaN; the rows come back in the order of the batch's input vertices.
    """
    t0 = time.perf_counter()
    rec = _Recorder(batch, sched, store, divergence_bound)
    run = _Run(batch, sched, np.asarray(x0, dtype=float), rec)
    step_cb = tick if tick is not None else (lambda k: None)
    with np.errstate(over="ignore", invalid="ignore"):
        if sched.method == "etdab":
            _adams(run, step_cb)
        else:
            _runge_kutta(run, step_cb)
    signals, div = rec.result(sched)
    return ChunkOutput(
        signals=signals,
        diverged_at=div,
        integrate_s=time.perf_counter() - t0,
        pinocchio_s=batch.pin_time,
        evaluations=batch.evaluations,
    )
