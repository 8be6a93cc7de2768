"""The closed loops of a batch of vertices, for several compensator families at once.

Rows are family blocks; within a block the vertices are sorted by payload mass, so that each
mass is a contiguous column block for Pinocchio. One evaluation of the model mismatch ``g`` of
every row costs one ``pin.rneaInParallel`` (the computed torque on the nominal model, through
:class:`~scara_robust.model.ctc.BatchedComputedTorque`) and one ``pin.abaInParallel`` per
(family, payload mass) block; friction, the tracking law and the compensators are numpy
operations on whole arrays. No Python loop runs over vertices.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import SimulationError
from ..model.ctc import BatchedComputedTorque, TrackingGains, outer_loop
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
    num_threads: int
    fingerprint: FloatArray


class ClosedLoopBatch:
    """The closed loops of ``params`` for every compensator of ``spec``; owns its Pinocchio data.

    Parameters
    ----------
    spec
        Robot, box, compensators (one per family), gains, threads.
    params
        ``(V, P)`` parameter vectors of the vertices (the same for every family).
    pad
        Pad each family block to a multiple of :data:`ROW_BLOCK` rows.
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
        if n_pad:
            params = np.concatenate([params, np.repeat(params[-1:], n_pad, axis=0)])
        self.V = V = params.shape[0]
        mass_idx = box.mass_index
        masses = params[:, mass_idx] if mass_idx is not None else np.zeros(V)
        self.order = np.argsort(masses, kind="stable")
        self.params = params[self.order]
        self.comps = spec.comps
        self.gains = spec.gains
        F = len(spec.comps)
        self.rows = [slice(f * V, (f + 1) * V) for f in range(F)]
        nominal = robot.plant(box)
        th = spec.num_threads
        self.num_threads = th
        self.ctc = BatchedComputedTorque(nominal.model, nominal.friction, spec.gains, th)
        self.groups = self._mass_groups(robot, box, masses[self.order], th, F)
        fr = vertex_frictions(robot, box, self.params)  # (V, n)
        self.friction_T = np.asfortranarray(np.tile(fr.T, (1, F)))  # (n, F V) true friction
        self.CzT = [np.ascontiguousarray(output_matrix(c).T) for c in spec.comps]
        shape = (n, F * V)
        self.qT, self.qdT, self.vT, self.tauT, self.qddT = (
            np.zeros(shape, order="F") for _ in range(5)
        )
        self.pin_time = 0.0
        self.evaluations = 0

    def _mass_groups(
        self, robot: Robot, box: UncertaintyBox, sorted_masses: FloatArray, th: int, F: int
    ) -> list[tuple[int, int, pin.ModelPool]]:
        """``(first column, end column, pool)`` per (family, payload mass) block."""
        V = sorted_masses.size
        blocks: list[tuple[int, int, pin.ModelPool]] = []
        start = 0
        for i in range(1, V + 1):
            if i == V or sorted_masses[i] != sorted_masses[start]:
                pool = pin.ModelPool(robot.plant(box, self.params[start]).model, th)
                blocks.append((start, i, pool))
                start = i
        return [(a + f * V, b + f * V, pool) for f in range(F) for a, b, pool in blocks]

    @property
    def sizes(self) -> list[int]:
        """State size ``N = 2 n + compensator order`` of each family."""
        return [2 * self.n + c.order for c in self.comps]

    def output_yr(self, f: int, z: FloatArray, yr0: FloatArray) -> FloatArray:
        """``y_r = Cz z + D_r r`` of family ``f`` (``yr0 = D_r r``, ``(n,)``)."""
        out: FloatArray = z @ self.CzT[f] + yr0
        return out

    def g(self, zs: list[FloatArray], yr0s: list[FloatArray]) -> list[FloatArray]:
        """Model mismatch ``ABA_i(q, qd, tau - F_i qd) - v`` of every row, per family ``(V, n)``.

        ``zs[f]`` is family ``f``'s state ``(V, N_f)``, ``yr0s[f]`` its ``D_r r`` at that time.
        """
        n = self.n
        vs = []
        for f, z in enumerate(zs):
            rows = self.rows[f]
            q = z[:, :n]
            qd = z[:, n : 2 * n]
            v = outer_loop(self.gains, q, qd, self.output_yr(f, z, yr0s[f]))
            self.qT[:, rows] = q.T
            self.qdT[:, rows] = qd.T
            self.vT[:, rows] = v.T
            vs.append(v)
        th = self.num_threads
        t0 = time.perf_counter()
        tau = self.ctc.torque_for(self.qT, self.qdT, self.vT, self.tauT)
        tau -= self.friction_T * self.qdT
        for a, b, pool in self.groups:
            pin.abaInParallel(
                th, pool, self.qT[:, a:b], self.qdT[:, a:b], tau[:, a:b], self.qddT[:, a:b]
            )
        self.pin_time += time.perf_counter() - t0
        self.evaluations += 1
        return [self.qddT[:, self.rows[f]].T - v for f, v in enumerate(vs)]

    def unsort(self) -> NDArray[np.intp]:
        """Row index of each input vertex (undo the mass sort and the padding)."""
        inv = np.empty(self.V, dtype=int)
        inv[self.order] = np.arange(self.V)
        return inv[: self.V_real]
