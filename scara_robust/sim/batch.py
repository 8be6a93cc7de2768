"""The closed loops of a batch of vertices, for several compensator families at once.

Rows are family blocks; within a block the vertices are sorted by payload mass, so that each
mass is a contiguous column block for Pinocchio. One evaluation of the model mismatch ``g`` of
every row costs one ``pin.rneaInParallel`` (the computed torque on the nominal model, with the
pool of :class:`~scara_robust.model.ctc.BatchedComputedTorque`) and one ``pin.abaInParallel`` per
payload mass block; the tracking law is one product per family (``[q | qd | v]`` from the
state), both frictions one product. No Python loop runs over vertices.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import SimulationError
from ..model.ctc import BatchedComputedTorque, TrackingGains
from ..model.robot import Robot
from ..model.structure import Compensator
from ..model.uncertainty import UncertaintyBox
from .exponential import output_matrix

__all__ = ["ROW_BLOCK", "BatchSpec", "ClosedLoopBatch", "fingerprint", "vertex_frictions"]

FloatArray = NDArray[np.float64]

#: Each family block is padded to a multiple of this many rows (copies of the last vertex): BLAS
#: kernels treat left-over rows with other summation orders, so without padding a vertex's last
#: bits would depend on the size of the chunk it is simulated in.
ROW_BLOCK = 16


def fingerprint(robot: Robot) -> FloatArray:
    """RNEA of the nominal model at a fixed state: detects a robot that did not survive pickling."""
    model = robot.nominal_model
    k = np.arange(1, model.nv + 1, dtype=float)
    return np.array(pin.rnea(model, model.createData(), 0.3 * k, -0.2 * k, 0.1 * k))


def vertex_frictions(robot: Robot, box: UncertaintyBox, params: FloatArray) -> FloatArray:
    """``(V, n)`` viscous friction of each vertex (what ``robot.plant(box, p).friction`` gives)."""
    out = np.tile(np.asarray(robot.friction_nominal, dtype=float), (params.shape[0], 1))
    for k, par in enumerate(box.parameters):
        if par.kind == "friction" and par.joint is not None:
            out[:, par.joint] = params[:, k]
    return out


@dataclass(frozen=True, eq=False)
class BatchSpec:
    """What a batch needs besides its vertices (picklable: robot without visuals, arrays)."""

    robot: Robot
    box: UncertaintyBox
    comps: tuple[Compensator, ...]
    gains: TrackingGains
    num_threads: int | None  # None: chosen by measurement (1 or 2)
    fingerprint: FloatArray


class _ThreadChoice:
    """Pinocchio's OpenMP thread count, chosen by measurement and re-checked now and then.

    OpenMP's barriers stall when another process holds a core (measured: 27x slower with 2
    threads on a loaded 2-core machine, 1.6x faster on an idle one). After ``warmup`` calls the
    candidates are timed alternately for ``probe`` calls each and the faster (median) is kept;
    the probe is repeated after ``period`` calls, twice as late each time one thread stays the
    faster and eight times as late each time several threads win (a probe costs ``probe``
    one-thread calls; a load that comes later is the watchdog's to see, not the probe's).
    ``streak`` multi-threaded calls in a row, each 2.5 times slower than the one-thread median,
    fall back to one thread and push the next probe four times further: a lasting load, not
    one call the operating system preempted (seen: one 3 ms call among 0.4 ms ones sent a
    whole run to one thread, 1.3 s instead of 0.8 s). Batches of fewer than ``min_columns``
    columns always use one thread. Results do not depend on the choice (every column is
    computed alone).
    """

    def __init__(
        self,
        requested: int | None,
        columns: int,
        *,
        min_columns: int = 128,
        warmup: int = 3,
        probe: int = 4,
        period: int = 256,
        streak: int = 3,
    ) -> None:
        cores = os.cpu_count() or 1
        if requested is not None:
            self.candidates: tuple[int, ...] = (requested,)
        elif columns < min_columns or cores < 2:
            self.candidates = (1,)
        else:
            self.candidates = (1, 2)
        self.best = self.candidates[0]
        self.single = float("inf")  # median seconds of a one-thread call at the last probe
        self.probe, self.period, self.streak = probe, period, streak
        self.slow = 0  # multi-threaded calls in a row far slower than one thread was
        self.next_probe = warmup
        self.calls = 0
        self.samples: dict[int, list[float]] = {c: [] for c in self.candidates}

    @property
    def max_threads(self) -> int:
        return max(self.candidates)

    def _phase(self) -> int:
        return self.calls - self.next_probe

    def pick(self) -> int:
        k = self._phase()
        if len(self.candidates) > 1 and 0 <= k < self.probe * len(self.candidates):
            return self.candidates[k % len(self.candidates)]
        return self.best

    def record(self, threads: int, seconds: float) -> None:
        k = self._phase()
        self.calls += 1
        n_probe = self.probe * len(self.candidates)
        if len(self.candidates) == 1:
            return
        if not 0 <= k < n_probe:
            # watchdog: multi-threaded calls far slower than one thread was, several in a row,
            # mean another process took a core: back to one thread, and probe again much later
            self.slow = self.slow + 1 if threads > 1 and seconds > 2.5 * self.single else 0
            if self.slow >= self.streak:
                self.best, self.period, self.slow = 1, self.period * 4, 0
                self.next_probe = self.calls + self.period
            return
        self.samples[threads].append(seconds)
        if k == n_probe - 1:
            medians = {c: float(np.median(self.samples[c])) for c in self.candidates}
            self.single = medians[1]
            best = min(self.candidates, key=medians.__getitem__)
            if best > 1:
                self.period *= 8
            elif best == self.best:
                self.period *= 2
            self.best = best
            self.next_probe = self.calls + self.period
            for v in self.samples.values():
                v.clear()


class ClosedLoopBatch:
    """The closed loops of ``params`` for every compensator of ``spec``; owns its Pinocchio data.

    Columns of the Pinocchio arrays are mass-major: for each payload mass, the vertices of that
    mass for every family in turn, so that one ``abaInParallel`` per mass serves all families.
    The padding rows (after the real ones) have no column: each takes the mismatch of the
    vertex it copies.

    Parameters
    ----------
    spec
        Robot, box, compensators (one per family), gains, threads.
    params
        ``(V, P)`` parameter vectors of the vertices (the same for every family).
    pad
        Pad to a multiple of :data:`ROW_BLOCK` rows.
    """

    def __init__(self, spec: BatchSpec, params: FloatArray, pad: bool = True) -> None:
        if not np.array_equal(fingerprint(spec.robot), spec.fingerprint):
            raise SimulationError(
                "the robot model changed on its way to the worker (its dynamics differ from "
                "the parent's); run without an executor or use a pickle-exact transport."
            )
        robot, box = spec.robot, spec.box
        self.n = n = robot.n
        self.V_real = params.shape[0]
        n_pad = (-self.V_real) % ROW_BLOCK if pad else 0
        mass_idx = box.mass_index
        masses = params[:, mass_idx] if mass_idx is not None else np.zeros(self.V_real)
        # real rows sorted by mass, then the padding rows (copies of the last vertex)
        self.order = np.concatenate(
            [np.argsort(masses, kind="stable"), self.V_real + np.arange(n_pad)]
        )
        if n_pad:
            params = np.concatenate([params, np.repeat(params[-1:], n_pad, axis=0)])
        self.V = params.shape[0]
        self.params = params[self.order]
        self.comps = spec.comps
        self.gains = spec.gains
        F = len(spec.comps)
        self.threads = _ThreadChoice(spec.num_threads, F * self.V_real)
        nominal = robot.plant(box)
        self.ctc = BatchedComputedTorque(
            nominal.model, nominal.friction, spec.gains, self.threads.max_threads
        )
        self.cols, self.groups = self._layout(robot, box, masses[self.order[: self.V_real]], F)
        # a padding row takes the mismatch of the vertex it copies (Pinocchio skips it)
        last = int(np.flatnonzero(self.order == self.V_real - 1)[0])
        self.source = np.concatenate([np.arange(self.V_real), np.full(n_pad, last)])
        self.cols_out = [c[self.source] for c in self.cols]  # every row's column
        fr = vertex_frictions(robot, box, self.params[: self.V_real])  # (V_real, n)
        # tau = RNEA_nom(q, qd, v) + (F_nom - F_i) qd: one product for both frictions
        self.dfriction_T = np.zeros((n, F * self.V_real), order="F")
        for c in self.cols:
            self.dfriction_T[:, c] = (nominal.friction[None, :] - fr).T
        self.CzT = [np.ascontiguousarray(output_matrix(c).T) for c in spec.comps]
        self.inputT = [self._input_matrix(c) for c in spec.comps]
        # [q | qd | v] of every row (family blocks of V rows), and of every column: a row
        # gather of it; q, qd, v are (n, columns) views with outer stride 3 n for Pinocchio
        self.Y = np.empty((F * self.V, 3 * n))
        self.Yf = [self.Y[f * self.V : (f + 1) * self.V] for f in range(F)]
        self.Yv = self.Y.reshape(F, self.V, 3 * n)[:, :, 2 * n :]  # v - lambda0 D_r r
        self.take_in = np.empty(F * self.V_real, dtype=np.intp)
        for f, c in enumerate(self.cols):
            self.take_in[c] = f * self.V + np.arange(self.V_real)
        self.qqv = np.zeros((F * self.V_real, 3 * n))
        self.qT, self.qdT, self.vT = (self.qqv[:, k * n : (k + 1) * n].T for k in range(3))
        self.take_out = np.concatenate(self.cols_out)  # the column of every row, family-major
        shape = (n, F * self.V_real)
        self.tauT, self.qddT, self.gT, self.work = (np.zeros(shape, order="F") for _ in range(4))
        # each payload mass's ABA arguments, views made once (not sliced again at every call)
        self.aba_args = [
            (pool, self.qT[:, a:b], self.qdT[:, a:b], self.tauT[:, a:b], self.qddT[:, a:b])
            for a, b, pool in self.groups
        ]
        self.pin_time = 0.0
        self.evaluations = 0

    def _layout(
        self, robot: Robot, box: UncertaintyBox, sorted_masses: FloatArray, F: int
    ) -> tuple[list[NDArray[np.intp]], list[tuple[int, int, pin.ModelPool]]]:
        """Columns of each family's rows, and ``(first, end, pool)`` per payload mass."""
        V = sorted_masses.size  # the real rows only
        th = self.threads.max_threads
        cols = [np.empty(V, dtype=np.intp) for _ in range(F)]
        groups: list[tuple[int, int, pin.ModelPool]] = []
        start = 0
        for i in range(1, V + 1):
            if i == V or sorted_masses[i] != sorted_masses[start]:
                width = i - start
                for f in range(F):
                    cols[f][start:i] = F * start + f * width + np.arange(width)
                pool = pin.ModelPool(robot.plant(box, self.params[start]).model, th)
                groups.append((F * start, F * i, pool))
                start = i
        return cols, groups

    @property
    def sizes(self) -> list[int]:
        """State size ``N = 2 n + compensator order`` of each family."""
        return [2 * self.n + c.order for c in self.comps]

    def output_yr(self, f: int, z: FloatArray, yr0: FloatArray) -> FloatArray:
        """``y_r = Cz z + D_r r`` of family ``f`` (``yr0 = D_r r``, ``(n,)``)."""
        out: FloatArray = z @ self.CzT[f] + yr0
        return out

    def g(self, zs: list[FloatArray], yr0s: list[FloatArray] | FloatArray) -> list[FloatArray]:
        """Model mismatch ``ABA_i(q, qd, tau - F_i qd) - v`` of every row, per family ``(V, n)``.

        ``zs[f]`` is family ``f``'s state ``(V, N_f)``, ``yr0s[f]`` its ``D_r r`` at that time
        (a list of ``(n,)`` or an ``(F, n)`` array). The returned arrays are new at every call.
        """
        for z, it, Yf in zip(zs, self.inputT, self.Yf, strict=True):
            # [q | qd | v] in one product over the padded rows (each row's last bits kept)
            np.matmul(z, it, out=Yf)
        self.Yv += (self.gains.lambda0 * np.asarray(yr0s))[:, None, :]
        self.gather(self.Y)
        G = np.take(self.mismatch().T, self.take_out, axis=0)
        V = self.V
        return [G[f * V : (f + 1) * V] for f in range(len(self.comps))]

    def gather(self, Y: FloatArray) -> FloatArray:
        """Pinocchio's ``[q | qd | v]`` of every column (the batch's own array, what
        :meth:`mismatch` reads) from the rows' ``Y``.

        ``Y`` is ``(F V, 3 n)``, family blocks of ``V`` rows (a view with any row stride);
        ``v`` includes ``lambda0 D_r r``.
        """
        Y.take(self.take_in, 0, self.qqv)  # the method: no Python wrapper per step
        return self.qqv

    def mismatch(self) -> FloatArray:
        """``(n, columns)`` mismatch of every column from the last :meth:`gather`.

        Row ``j`` of family ``f`` is column ``cols_out[f][j]``; the batch's own array
        (overwritten by the next call).
        """
        th = self.threads.pick()
        t0 = time.perf_counter()
        tau = self.tauT
        pin.rneaInParallel(th, self.ctc.pool, self.qT, self.qdT, self.vT, tau)
        t1 = time.perf_counter()  # the frictions are not Pinocchio's time
        np.multiply(self.dfriction_T, self.qdT, out=self.work)
        tau += self.work
        t2 = time.perf_counter()
        for pool, q, qd, tau_m, qdd in self.aba_args:
            pin.abaInParallel(th, pool, q, qd, tau_m, qdd)
        dt = time.perf_counter() - t2 + (t1 - t0)
        self.threads.record(th, dt)
        self.pin_time += dt
        self.evaluations += 1
        np.subtract(self.qddT, self.vT, out=self.gT)
        return self.gT

    def _input_matrix(self, comp: Compensator) -> FloatArray:
        """``(N, 3 n)``: ``z @ it = [q | qd | v - lambda0 D_r r]`` with
        ``v = lambda0 (Cz z + D_r r - q) - lambda1 qd`` (:func:`~scara_robust.model.ctc.outer_loop`)."""
        n = self.n
        N = 2 * n + comp.order
        Iq, Iqd = np.eye(n, N), np.eye(n, N, n)
        l0, l1 = self.gains.lambda0[:, None], self.gains.lambda1[:, None]
        V = l0 * (output_matrix(comp) - Iq) - l1 * Iqd
        return np.ascontiguousarray(np.vstack([Iq, Iqd, V]).T)

    def unsort(self) -> NDArray[np.intp]:
        """Row index of each input vertex (undo the mass sort and the padding)."""
        inv = np.empty(self.V, dtype=int)
        inv[self.order] = np.arange(self.V)
        return inv[: self.V_real]
