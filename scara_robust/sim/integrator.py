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
from .exponential import linear_part, phi_functions
from .schedule import Level, Schedule
from .steps import AdamsLevel, by_blocks, joint_blocks, row_width, step_functions, steps_for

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

    Samples are kept time-major (``(T, F, V, n)``: a record of every family's ``q`` is one
    copy from the fused products' ``[q | qd | v]``, :meth:`record_rows`) and turned into
    ``(V, T, n)`` per family once at the end.
    """

    def __init__(
        self, batch: ClosedLoopBatch, sched: Schedule, store: Sequence[str], bound: float
    ) -> None:
        n, V, T, F = batch.n, batch.V, sched.n_out, len(batch.comps)
        self.batch, self.n, self.bound = batch, n, bound
        self.store = tuple(store)
        self.all = {k: np.empty((T, F, V, n)) for k in self.store}
        self.out = [{k: a[:, f] for k, a in self.all.items()} for f in range(F)]
        self.div_at = [np.full(V, np.nan) for _ in batch.comps]
        self.alive = [np.ones(V, dtype=bool) for _ in batch.comps]
        self.dead = [~a for a in self.alive]
        self.any_dead = False  # a row has died (then dead rows are reset at every point)

    def whole_ok(self, Y: FloatArray) -> bool:
        """Whether every row of ``Y = [q | qd | v]`` (all families, as the fused products give
        them) has ``q, qd`` within the bound and ``v`` finite: then no row needs a look (a
        compensator state that is not finite makes ``v`` NaN: the product multiplies it, even
        by zero)."""
        n2, b = 2 * self.n, self.bound
        x = Y[:, :n2]  # NaN fails both comparisons
        return bool(x.max() <= b and x.min() >= -b and isfinite(Y[:, n2:].sum()))

    def columns_ok(self, qqv: FloatArray) -> bool:
        """:meth:`whole_ok` on Pinocchio's columns (every real row once, contiguous): first
        whether every value, ``v`` too, is within the bound (two passes over one block of
        memory); only when not, ``q, qd`` and ``v`` on their own."""
        b = self.bound
        if qqv.max() <= b and qqv.min() >= -b:
            return True
        return self.whole_ok(qqv)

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

    def record(self, zs: list[FloatArray], k: int, yr: Callable[[int], FloatArray]) -> None:
        n = self.n
        for f, z in enumerate(zs):
            o = self.out[f]
            o["q"][k] = z[:, :n]
            if "qd" in o:
                o["qd"][k] = z[:, n : 2 * n]
            if "y_r" in o:
                o["y_r"][k] = yr(f)

    def record_rows(self, Y: FloatArray, k: int, yr: Callable[[int], FloatArray]) -> None:
        """:meth:`record` from ``Y``, every family's rows ``[q | qd | ...]`` one block after
        the other (``(F V, >= 2 n)``)."""
        n = self.n
        for key, a in self.all.items():
            if key == "y_r":
                for f in range(a.shape[1]):
                    a[k, f] = yr(f)
            else:
                lo = 0 if key == "q" else n
                a[k].reshape(-1, n)[:] = Y[:, lo : lo + n]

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
        self.blocks = [joint_blocks(L, n) for L, _ in self.lin]

    def point(
        self, zs: list[FloatArray], lv: Level, i: int, yr: Callable[[int], FloatArray]
    ) -> list[NDArray[np.bool_]]:
        """Divergence check and output of the new point ``i`` of level ``lv``; dead rows.

        ``yr(f)`` is family ``f``'s ``y_r`` at the point.
        """
        dead = self.rec.check(zs, i * lv.h, self.z0s)
        if i % lv.out_every == 0:
            self.rec.record(zs, i // lv.out_every, yr)
        return dead

    def yr_of(self, zs: list[FloatArray], yr0s: list[FloatArray]) -> Callable[[int], FloatArray]:
        """``yr(f)`` of :meth:`point` for full states ``zs`` and ``D_r r`` values ``yr0s``."""
        return lambda f: self.batch.output_yr(f, zs[f], yr0s[f])


def _zero_dead(gs: list[FloatArray], dead: list[NDArray[np.bool_]]) -> list[FloatArray]:
    for g, d in zip(gs, dead, strict=True):
        if d.any():
            g[d] = 0.0
    return gs


def _collocation(
    run: _Run, mats: list[AdamsLevel], zs: list[FloatArray]
) -> tuple[list[FloatArray], deque[list[FloatArray]]]:
    """Points ``0 .. p-1`` of the finest level by exponential collocation (fixed-point)."""
    batch, p = run.batch, run.sched.order
    lv = run.sched.levels[0]
    yr = [[m.yr0[i] for m in mats] for i in range(p)]
    run.point(zs, lv, 0, run.yr_of(zs, yr[0]))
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
        dead = run.point(pts[m], lv, m, run.yr_of(pts[m], yr[m]))
        _zero_dead(gs[m], dead)
    return pts[-1], deque(gs, maxlen=2 * p - 1)


def _shared_start(a: AdamsLevel, z0: FloatArray, n2: int, points: int) -> FloatArray:
    """The shared compensator states at point ``points`` of the finest level."""
    xk = z0[n2:]
    for m in range(points):
        xk = xk @ a.ET[n2:, n2:] + a.F[m, n2:]
    return xk


def _level_steps(
    run: _Run,
    mats: list[AdamsLevel],
    lv: Level,
    first: int,
    zs: list[FloatArray],
    hist: deque[list[FloatArray]],
    xks: list[FloatArray | None],
    tick: Callable[[int], None],
) -> tuple[list[FloatArray], deque[list[FloatArray]], list[FloatArray | None]]:
    """Points ``first + 1 .. lv.end`` of every family; the states, ``g`` history and shared
    compensator states at the level's end (what the next level starts from)."""
    batch, p, n = run.batch, run.sched.order, run.batch.n
    V, n3 = batch.V, 3 * n
    blocks = [
        b if by_blocks(a, it, p, xk, b, V) else None
        for a, it, xk, b in zip(mats, batch.inputT, xks, run.blocks, strict=True)
    ]
    widths = [
        row_width(a, n, xk, b is not None) for a, xk, b in zip(mats, xks, blocks, strict=True)
    ]
    Y = np.empty((len(mats) * V, max(widths)))  # [q | qd | v] in the first 3 n columns
    lam0 = batch.gains.lambda0
    fams = [
        steps_for(a, it, lam0, p, xk, b, first, Y[f * V : (f + 1) * V])
        for f, (a, it, xk, b) in enumerate(zip(mats, batch.inputT, xks, blocks, strict=True))
    ]
    steps = step_functions(fams, Y)  # before the loads: rows of grouped families move
    for f, fam in enumerate(fams):
        fam.load(zs[f], [h[f] for h in reversed(hist)])
    z0s = [z0[: fam.Ns] for z0, fam in zip(run.z0s, fams, strict=True)]
    tail = deque(hist, maxlen=2 * p - 1)  # g at the last points: the next level's history
    keep = lv.end - (2 * p - 2)
    final = lv is run.sched.levels[-1]
    rec = run.rec
    Yq = Y[:, :n3]
    slots = [[fam.slot(j) for j in range(p)] for fam in fams]  # views, written in place
    takes = list(zip(batch.cols_out, slots, strict=True))
    at = [first]  # the point whose y_r the recorder asks for

    def yr(f: int) -> FloatArray:
        return fams[f].output_yr(at[0], batch.CzT[f], mats[f].yr0[at[0] - lv.start])

    for i in range(first, lv.end):
        for step in steps:
            step(i)
        last = final and i + 1 == lv.end  # no evaluation after the last point
        if rec.whole_ok(Yq) if last else rec.columns_ok(batch.gather(Yq)):
            dead = rec.dead
        else:
            zst = [fam.standard() for fam in fams]
            dead = rec.check(zst, (i + 1) * lv.h, z0s)
            for fam, z in zip(fams, zst, strict=True):
                fam.put_standard(z)
        if (i + 1) % lv.out_every == 0:
            at[0] = i + 1
            rec.record_rows(Y, (i + 1) // lv.out_every, yr)
        if not last:
            if rec.any_dead:
                for fam, d in zip(fams, dead, strict=True):
                    if d.any():
                        fam.refresh(i)
                batch.gather(Yq)
            gT = batch.mismatch().T
            j = (i + 1) % p
            for cols, sl in takes:
                gT.take(cols, 0, sl[j])
            if rec.any_dead:
                for fam, d in zip(fams, dead, strict=True):
                    fam.slots[d] = 0.0
            if i + 1 >= keep:
                tail.append([sl[j].copy() for sl in slots])
        tick(1)
    if rec.any_dead:
        for g in tail:
            _zero_dead(g, rec.dead)
    return [fam.standard().copy() for fam in fams], tail, [fam.shared_end() for fam in fams]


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
            AdamsLevel(L, Bf, c.D_r, lv, p) for (L, Bf), c in zip(run.lin, batch.comps, strict=True)
        ]
        first = lv.start
        if li == 0:
            zs, hist = _collocation(run, mats, zs)
            first = p - 1
            xks = [
                _shared_start(a, z0, 2 * n, p - 1) if sh else None
                for a, z0, sh in zip(mats, run.z0s, shared, strict=True)
            ]
        else:  # every other point of the finer level: its step doubled
            hist = deque(list(hist)[::-2][:p][::-1], maxlen=2 * p - 1)
        zs, hist, xks = _level_steps(run, mats, lv, first, zs, hist, xks, tick)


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
    run.point(zs, lv, 0, run.yr_of(zs, [m.yr0[0] for m in mats]))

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
        run.point(zs, lv, j + 1, run.yr_of(zs, [m.yr0[k + 2] for m in mats]))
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
