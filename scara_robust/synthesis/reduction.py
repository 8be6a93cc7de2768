"""A compensator fit for a real loop: minimal, balanced, reduced, and checked on every vertex.

The synthesized ``K`` is a stack of per-joint controllers, each carrying the states of its
augmented plant: it is not minimal and badly conditioned (``hsvd`` of the whole realization
returns NaN). :func:`reduce_compensator`

1. splits ``K`` into its decoupled blocks (connected components of the graph of states,
   inputs and outputs: one per joint for a per-joint design),
2. makes each block minimal (SLICOT ``tb01pd`` through ``control.minreal``), re-checked:
   the minimal block's frequency response equals the original's,
3. reduces each block by balanced singular perturbation (``control.balred(method="matchdc")``,
   SLICOT ``ab09nd``: a balanced realization with the DC gain kept exactly, which matters here
   because the two-dof ``K`` cancels large low-frequency gains between its ``r`` and ``q``
   inputs; truncation where it fails) to the lowest order whose relative error
   ``max_ω σ̄(K − K_r) / max_ω σ̄(K)``, measured on a frequency grid, is at most ``rel_tol``,
4. checks the assembled controller on every vertex of the family: closed-loop stability, and
   the change of the closed loop from ``r`` to ``q``, ``max_v max_ω σ̄(T_v,reduced − T_v)``, at
   most ``max_tracking_loss`` times the worst tracking error peak ``max_v max_ω σ̄(M − T_v)``;
   while a check fails, the block with the largest error gets one more state.

Every candidate block's frequency response is computed once, when its error is measured; the
closed loops of an order choice are assembled from those responses (a block-diagonal
compensator's response is the sum of its blocks'), so a check solves no system with the
compensator's states. A choice that changes one block from its full minimal order changes only
that block's rows of ``K``: its closed loops at every vertex follow from those of the full
minimal compensator by the Woodbury identity (an ``m × m`` solve per vertex and frequency, ``m``
the block's outputs). The stability of every vertex is one batched ``eigvals`` of the stacked
closed-loop matrices (split by their zero pattern, :func:`stacked_eigvals`). The assembled
choice (stability and closed-loop change) is checked, and its deviation and tracking peak are
reported, from the reduced compensator's own response. The per-vertex array work runs in
batches of vertices (:func:`_chunks`), whose temporaries stay in the cache, and only at the
vertices of the family's :class:`VertexCover`: when the joints split into groups that neither
the plants nor the compensator couple, every closed loop is block diagonal and the vertices
that hold each distinct block once have the family's largest deviations and peaks (81 of the
SR 60's 243 vertices).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from numpy.typing import NDArray

from ..errors import ParameterError
from ..lti.linearize import Family
from ..model.structure import Compensator
from ..parallel import limit_blas_threads

__all__ = [
    "ReductionResult",
    "ReductionSettings",
    "VertexCover",
    "decoupled_blocks",
    "distinct_rows",
    "joint_groups",
    "plant_responses",
    "reduce_compensator",
    "stacked_eigvals",
    "tracking_peak",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Matrices = tuple[FloatArray, FloatArray, FloatArray, FloatArray]

#: Vertices per batch of the per-vertex array work (:func:`_chunks`).
_CHUNK = 32


@dataclass(frozen=True)
class ReductionSettings:
    """Knobs of :func:`reduce_compensator`.

    Attributes
    ----------
    rel_tol
        Largest relative error ``max_ω σ̄(K − K_r) / max_ω σ̄(K)`` of each block.
    max_tracking_loss
        Largest change of the closed loop ``r → q`` at any vertex and frequency, as a fraction
        of the worst tracking error peak ``σ̄(M − T)`` of the original compensator.
    omega
        Frequency grid [rad/s] of both measures (default 300 points, 1e-3 … 1e4 rad/s).
    minreal_check
        The minimal block's response must match the original's to this relative accuracy
        (else the block is kept as it is).
    stability_tol
        A closed loop is stable when every pole real part is below ``-stability_tol`` [1/s].
    """

    rel_tol: float = 0.01
    max_tracking_loss: float = 0.05
    omega: FloatArray | None = None
    minreal_check: float = 1e-6
    stability_tol: float = 1e-9

    def __post_init__(self) -> None:
        if not (0 < self.rel_tol < 1) or not (0 <= self.max_tracking_loss < 1):
            raise ParameterError(
                f"need 0 < rel_tol < 1 and 0 <= max_tracking_loss < 1, got {self.rel_tol} and "
                f"{self.max_tracking_loss}."
            )

    @property
    def grid(self) -> FloatArray:
        """The frequency grid [rad/s]."""
        if self.omega is None:
            return np.geomspace(1e-3, 1e4, 300)
        return np.asarray(self.omega, dtype=float)


@dataclass(frozen=True, eq=False)
class ReductionResult:
    """The reduced compensator and what it cost.

    Attributes
    ----------
    compensator
        The reduced compensator, split by input like the original.
    order_before, order_minimal, order_after
        Number of states of the original, of its minimal realization, of the result.
    block_orders
        Per decoupled block: ``(before, minimal, after)``.
    relative_error
        Per block: ``max_ω σ̄(K − K_r) / max_ω σ̄(K)`` on the grid.
    cond_before, cond_after
        Condition numbers of the state matrices.
    fastest_pole_before, fastest_pole_after
        Largest ``|pole|`` of the compensator [rad/s].
    tracking_peak_before, tracking_peak_after
        ``max_v max_ω σ̄(M − T_v)`` over the family with each compensator.
    closed_loop_deviation
        ``max_v max_ω σ̄(T_v,reduced − T_v)``: how far the reduced closed loop moved.
    stable_vertices, vertices
        Vertices whose closed loop with the reduced compensator is stable.
    timings
        Seconds spent.
    """

    compensator: Compensator
    order_before: int
    order_minimal: int
    order_after: int
    block_orders: tuple[tuple[int, int, int], ...]
    relative_error: tuple[float, ...]
    cond_before: float
    cond_after: float
    fastest_pole_before: float
    fastest_pole_after: float
    tracking_peak_before: float
    tracking_peak_after: float
    closed_loop_deviation: float
    stable_vertices: int
    vertices: int
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def tracking_loss(self) -> float:
        """Relative growth of the worst tracking peak (negative: an improvement)."""
        return self.tracking_peak_after / self.tracking_peak_before - 1.0

    @property
    def all_stable(self) -> bool:
        """Whether every vertex is stable with the reduced compensator."""
        return self.stable_vertices == self.vertices

    def to_dict(self) -> dict[str, Any]:
        """The record of ``summary.json`` (``controller_order``) and ``design.json``."""
        return {
            "before": self.order_before,
            "minimal": self.order_minimal,
            "after": self.order_after,
            "blocks": [list(b) for b in self.block_orders],
            "relative_error": [float(e) for e in self.relative_error],
            "cond_before": float(self.cond_before),
            "cond_after": float(self.cond_after),
            "fastest_pole_before": float(self.fastest_pole_before),
            "fastest_pole_after": float(self.fastest_pole_after),
            "tracking_peak_before": float(self.tracking_peak_before),
            "tracking_peak_after": float(self.tracking_peak_after),
            "tracking_loss": float(self.tracking_loss),
            "closed_loop_deviation": float(self.closed_loop_deviation),
            "stable_vertices": int(self.stable_vertices),
            "vertices": int(self.vertices),
        }


def _matrices(c: Compensator) -> Matrices:
    B = np.hstack([c.B_r, c.B_q]) if c.structure == "two-dof" else c.B_r
    D = np.hstack([c.D_r, c.D_q]) if c.structure == "two-dof" else c.D_r
    return c.A, B, c.C, D


def decoupled_blocks(
    A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray
) -> list[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]]:
    """``(states, inputs, outputs)`` of each decoupled block of ``(A, B, C, D)``.

    Two signals are in one block when an exactly nonzero entry links them (a state to a state
    through ``A``, an input to a state through ``B``, a state or an input to an output through
    ``C`` or ``D``). Inputs and outputs that touch no state form blocks without states.
    """
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    N = nx + nu + ny
    G = np.zeros((N, N), dtype=bool)
    G[:nx, :nx] = A != 0
    G[:nx, nx : nx + nu] = B != 0
    G[nx + nu :, :nx] = C != 0
    G[nx + nu :, nx : nx + nu] = D != 0
    _, labels = scipy.sparse.csgraph.connected_components(
        scipy.sparse.csr_matrix(G | G.T), directed=False
    )
    out = []
    for lab in np.unique(labels):
        idx = np.flatnonzero(labels == lab)
        states = idx[idx < nx]
        inputs = idx[(idx >= nx) & (idx < nx + nu)] - nx
        outputs = idx[idx >= nx + nu] - nx - nu
        if outputs.size:
            out.append((states, inputs, outputs))
    return out


def stacked_eigvals(mats: FloatArray) -> ComplexArray:
    """Eigenvalues of every matrix of a stack ``(V, N, N)``, ``(V, N)`` (in no set order).

    The stack's common zero pattern (an entry nonzero in any matrix) is split into its
    strongly connected components: permuted to that order every matrix is block upper
    triangular, so its eigenvalues are those of the diagonal blocks (exactly, as LAPACK's own
    balancing isolates them; for a loop that splits, e.g. a joint decoupled from the others or
    a compensator that does not see the plant, ``N³`` work becomes a sum of smaller cubes).
    Each distinct block is solved once (:func:`distinct_rows`: the same bytes give LAPACK's same
    eigenvalues; a grid's vertices that differ only in parameters of another joint share their
    block, e.g. 81 distinct blocks of three joints among 243 vertices).
    """
    mats = np.asarray(mats)
    V, N = mats.shape[0], mats.shape[-1]
    if N == 0:
        return np.zeros((V, 0), dtype=complex)
    pattern = scipy.sparse.csr_matrix(np.any(mats != 0, axis=0))
    count, labels = scipy.sparse.csgraph.connected_components(pattern, connection="strong")
    out = np.empty((V, N), dtype=complex)
    k = 0
    for c in range(count):
        idx = np.flatnonzero(labels == c)
        sub = mats if count == 1 else mats[:, idx[:, None], idx[None, :]]
        first, inverse = distinct_rows(sub)
        out[:, k : k + idx.size] = np.linalg.eigvals(sub[first])[inverse]
        k += idx.size
    return out


def distinct_rows(x: NDArray[Any]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``(first, inverse)``: the index of the first occurrence of each distinct ``x[i]``
    (byte for byte, in increasing order) and, per ``i``, the position in ``first`` of its
    copy: ``x[first][inverse]`` is ``x``."""
    flat = np.ascontiguousarray(x).reshape(x.shape[0], int(np.prod(x.shape[1:])))
    seen: dict[bytes, int] = {}
    first: list[int] = []
    inverse = np.empty(x.shape[0], dtype=np.intp)
    for i, row in enumerate(flat):
        j = seen.setdefault(row.tobytes(), len(first))
        if j == len(first):
            first.append(i)
        inverse[i] = j
    return np.asarray(first, dtype=np.intp), inverse


def _response(m: Matrices, omega: FloatArray) -> ComplexArray:
    A, B, C, D = m
    if A.shape[0] == 0:
        return np.broadcast_to(D.astype(complex), (omega.size, *D.shape)).copy()
    X = np.linalg.solve(1j * omega[:, None, None] * np.eye(A.shape[0]) - A, B.astype(complex))
    return np.asarray(C @ X + D, dtype=complex)


def _row_peaks(F: ComplexArray) -> FloatArray:
    """``max`` over everything but the output of the norm of each output's row: ``(n,)``."""
    out = np.zeros(F.shape[-2])
    for part in _chunks(F.shape[0]):  # the squares' temporaries in cache
        f = F[part]
        sq = (f.real**2 + f.imag**2).sum(axis=-1).reshape(-1, F.shape[-2]).max(axis=0)
        out = np.maximum(out, sq)
    result: FloatArray = np.sqrt(out)
    return result


def _index(idx: NDArray[np.intp]) -> slice | NDArray[np.intp]:
    """``idx`` as a slice when it is a contiguous range (a view, not a copy, of big arrays)."""
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _small_matmul(a: ComplexArray, b: ComplexArray) -> ComplexArray:
    """``a @ b`` of stacks whose inner dimension is 1 as a broadcast product (numpy's stacked
    ``matmul`` of tiny matrices costs more than the product)."""
    if a.shape[-1] == 1:
        return a * b
    return a @ b


def _peak(F: ComplexArray) -> float:
    """Largest singular value over a batch: the Frobenius norm of every matrix bounds its
    ``σ̄``, so ``σ̄`` (eigenvalues of ``Fᴴ F``) is computed only where that bound exceeds the
    largest ``σ̄`` found, in decreasing order of the bound (the same maximum as everywhere)."""
    if not F.size:
        return 0.0
    F = F.reshape(-1, *F.shape[-2:])
    fro = np.empty(F.shape[0])
    for part in _chunks(F.shape[0], 64 * _CHUNK):
        f = F[part]
        fro[part] = np.sqrt((f.real**2 + f.imag**2).sum(axis=(-1, -2)))
    order = np.argsort(-fro)
    best, start, chunk = 0.0, 0, 64
    while start < order.size and fro[order[start]] > best:
        idx = order[start : start + chunk]
        G = np.swapaxes(F[idx], -1, -2).conj() @ F[idx]
        best = max(best, float(np.sqrt(max(float(np.linalg.eigvalsh(G)[..., -1].max()), 0.0))))
        start, chunk = start + chunk, 2 * chunk
    return best


def _ss(m: Matrices) -> Matrices:
    return tuple(np.asarray(x, dtype=float) for x in m)  # type: ignore[return-value]


def _minimal(m: Matrices, omega: FloatArray, check: float) -> Matrices:
    """Minimal realization of one block, kept only if its response matches."""
    if m[0].shape[0] == 0:
        return m
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mm = control.minreal(control.ss(*m), verbose=False)
    cand = _ss((mm.A, mm.B, mm.C, mm.D))
    ref = _response(m, omega)
    err = _peak(_response(cand, omega) - ref) / max(_peak(ref), 1e-300)
    return cand if err <= check else m


def _balanced(m: Matrices, order: int, method: str = "matchdc") -> Matrices | None:
    """Balanced reduction of one block to ``order`` states (``None`` if SLICOT refuses):
    singular perturbation (``"matchdc"``, exact DC gain) or truncation (``"truncate"``)."""
    if order >= m[0].shape[0] and order > 0:
        order = m[0].shape[0]
    if order == 0:
        return (np.zeros((0, 0)), np.zeros((0, m[1].shape[1])), np.zeros((m[2].shape[0], 0)), m[3])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = control.balred(control.ss(*m), order, method=method)
    except Exception:  # slycot's errors (ill-conditioned Gramians): not reducible that far
        return None
    out = _ss((r.A, r.B, r.C, r.D))
    if not np.all([np.all(np.isfinite(x)) for x in out]):
        return None
    return out


def _candidates(m: Matrices, omega: FloatArray) -> list[tuple[Matrices, float, ComplexArray]]:
    """Balanced truncations of every order ``0 … n`` with their relative errors and their
    frequency responses on ``omega``."""
    ref = _response(m, omega)
    scale = max(_peak(ref), 1e-300)
    out: list[tuple[Matrices, float, ComplexArray]] = []
    for r in range(m[0].shape[0] + 1):
        cand = _balanced(m, r, "matchdc")
        if cand is None:
            cand = _balanced(m, r, "truncate")
        if cand is None:
            continue
        resp = _response(cand, omega)
        out.append((cand, _peak(resp - ref) / scale, resp))
    if not out or out[-1][0][0].shape[0] < m[0].shape[0]:
        out.append((m, 0.0, ref))
    return out


def _assemble(
    blocks: Sequence[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]],
    parts: Sequence[Matrices],
    nu: int,
    ny: int,
) -> Matrices:
    n = sum(p[0].shape[0] for p in parts)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n)), np.zeros((ny, nu))
    k = 0
    for (_, ins, outs), (a, b, c, d) in zip(blocks, parts, strict=True):
        o = a.shape[0]
        A[k : k + o, k : k + o] = a
        B[np.ix_(np.arange(k, k + o), ins)] = b
        C[np.ix_(outs, np.arange(k, k + o))] = c
        D[np.ix_(outs, ins)] = d
        k += o
    return A, B, C, D


def joint_groups(
    A: FloatArray, B: FloatArray, coupling: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.intp], ...]:
    """The joints of the plants ``A`` ``(V, 2n, 2n)``, ``B`` ``(V, 2n, n)`` (states
    ``[q; qd]``) in groups that no exactly nonzero entry of any plant, nor ``coupling``
    ``(n, n)`` (a controller's, ``None``: none), links (joint indices, increasing)."""
    n = B.shape[-1]
    pa, pb = np.any(A != 0, axis=0), np.any(B != 0, axis=0)
    link = pa[:n, :n] | pa[:n, n:] | pa[n:, :n] | pa[n:, n:] | pb[:n] | pb[n:]
    if coupling is not None:
        link = link | coupling
    _, labels = scipy.sparse.csgraph.connected_components(
        scipy.sparse.csr_matrix(link | link.T), directed=False
    )
    return tuple(np.flatnonzero(labels == g) for g in np.unique(labels))


@dataclass(frozen=True, eq=False)
class VertexCover:
    """Vertices that hold every distinct block of a family whose joints split into groups that
    no matrix couples (the SCARA's vertical joint is such a group).

    The plants ``(A_v, B_v)`` (states ``[q; qd]``) and the controller then are block diagonal
    by group, and so is every frequency response of the loop; the block of a group depends on
    the plant's block of that group only, bit for bit (the exact zeros outside the blocks add
    nothing to a sum and are never a pivot). Computed at the covering vertices, the response
    of any vertex is assembled from the blocks of the covering vertices that share its blocks
    (:meth:`expand`, :meth:`take`), and the largest value over the vertices of a quantity of
    each block is the largest over the cover (a row's norm bit for bit; a largest singular
    value, computed with the other blocks present, to rounding). A grid whose
    parameters act on one group each has many vertices that share a block: at the SR 60's 243
    vertices the joints 1, 2, 4 have 81 distinct blocks and the joint 3 nine, covered by 81
    vertices.

    Attributes
    ----------
    groups
        Joint indices of each group (increasing).
    vertices
        ``(C,)`` the covering vertices (increasing).
    carrier
        ``(V, G)`` per vertex and group, the position in ``vertices`` of a vertex with the same
        block of that group.
    """

    groups: tuple[NDArray[np.intp], ...]
    vertices: NDArray[np.intp]
    carrier: NDArray[np.intp]

    @classmethod
    def of(
        cls, A: FloatArray, B: FloatArray, coupling: NDArray[np.bool_] | None = None
    ) -> VertexCover:
        """The cover of the plants ``A`` ``(V, 2n, 2n)``, ``B`` ``(V, 2n, n)`` closed by a
        controller whose joints ``i, j`` are coupled where ``coupling`` ``(n, n)`` is true
        (``None``: each joint alone)."""
        V, n = B.shape[0], B.shape[-1]
        groups = joint_groups(A, B, coupling)
        blocks = []  # per group, which distinct block each vertex has
        for J in groups:
            st = np.concatenate([J, J + n])
            key = np.concatenate(
                [A[:, st[:, None], st].reshape(V, -1), B[:, st[:, None], J].reshape(V, -1)], axis=1
            )
            blocks.append(distinct_rows(key)[1])
        held: list[dict[int, int]] = [{} for _ in groups]  # block -> position in the cover
        vertices: list[int] = []
        for need in (all, any):  # first the vertices all of whose blocks are new, then the rest
            for v in range(V):
                if need(int(b[v]) not in h for b, h in zip(blocks, held, strict=True)):
                    for b, h in zip(blocks, held, strict=True):
                        h.setdefault(int(b[v]), len(vertices))
                    vertices.append(v)
        order = np.argsort(vertices)  # the cover in increasing order
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        carrier = [[h[int(b[v])] for b, h in zip(blocks, held, strict=True)] for v in range(V)]
        return cls(
            groups,
            np.sort(np.asarray(vertices, dtype=np.intp)),
            rank[np.asarray(carrier, dtype=np.intp).reshape(V, len(groups))],
        )

    @property
    def trivial(self) -> bool:
        """Whether every vertex covers itself (nothing to gain)."""
        return self.vertices.size == self.carrier.shape[0]

    def expand(self, X: NDArray[Any], *, diagonal: bool = False) -> NDArray[Any]:
        """Per vertex, ``(V, ..., n, n)``, the blocks of ``X`` ``(C, ..., n, n)`` computed at
        the covering vertices (zero outside the blocks); with ``diagonal``, the diagonals
        ``(C, ..., n)`` give ``(V, ..., n)``."""
        if self.trivial:
            return X
        return self.take(X, np.arange(self.carrier.shape[0]), diagonal=diagonal)

    def take(
        self,
        X: NDArray[Any],
        vertices: NDArray[np.intp],
        points: NDArray[np.intp] | None = None,
        *,
        diagonal: bool = False,
    ) -> NDArray[Any]:
        """:meth:`expand`'s ``[vertices]`` (or ``[vertices, points]``, index arrays of one
        shape ``(K,)``: a point of the second axis per vertex), assembled for those only."""
        v = np.asarray(vertices, dtype=np.intp)
        if self.trivial:
            return X[v] if points is None else X[v, points]
        lead = 1 if points is None else 2
        out = np.zeros((v.size, *X.shape[lead:]), dtype=X.dtype)
        for g, J in enumerate(self.groups):
            at = self.carrier[v, g]
            idx = (..., J) if diagonal else (..., J[:, None], J)
            if points is not None:  # the points, then their blocks
                out[idx] = X[at, points][idx]
            elif v.size > len(X):  # the group's block of every covering vertex, then the rows
                out[idx] = X[idx][at]
            else:
                out[idx] = X[at][idx]
        return out


def plant_responses(family: Family, omega: FloatArray) -> ComplexArray:
    """``G_v(jω)`` from ``y_r`` to ``q`` of every vertex, ``(V, W, n, n)``.

    A linearization is second order, ``A = [[0, I], [A21, A22]]``, ``B = [0; B2]``: then
    ``G = (s² I − s A22 − A21)⁻¹ B2`` (one ``n × n`` solve per vertex and frequency); other
    families go through the ``2n × 2n`` resolvent. Computed at the vertices of the family's
    :class:`VertexCover` and assembled from their blocks.

    Parameters
    ----------
    family
        The vertex family (``y_r → [q; qd]`` state matrices ``A``, ``B``).
    omega
        Frequencies [rad/s].
    """
    cover = VertexCover.of(family.A, family.B)
    at = cover.vertices
    return cover.expand(_plant_responses(family.A[at], family.B[at], omega))


def _plant_responses(A: FloatArray, B: FloatArray, omega: FloatArray) -> ComplexArray:
    """:func:`plant_responses` of the plants ``(A, B)`` ``(V, 2n, 2n)``, ``(V, 2n, n)``."""
    n = B.shape[2]
    s = 1j * omega[None, :, None, None]
    second = not (np.any(A[:, :n, :n]) or np.any(B[:, :n])) and np.array_equal(
        A[:, :n, n:], np.broadcast_to(np.eye(n), (A.shape[0], n, n))
    )
    out = np.empty((A.shape[0], omega.size, n, n), dtype=complex)
    for part in _chunks(A.shape[0]):
        a, b = A[part, None], B[part, None]
        if second:
            D = s * s * np.eye(n) - s * a[..., n:, n:] - a[..., n:, :n]
            out[part] = np.linalg.solve(D, np.broadcast_to(b[..., n:, :].astype(complex), D.shape))
        else:
            out[part] = np.linalg.solve(s * np.eye(2 * n) - a, b.astype(complex))[..., :n, :]
    return out


def _chunks(V: int, size: int = _CHUNK) -> list[slice]:
    """Slices of ``size`` vertices: the per-vertex arrays' work in batches whose temporaries
    stay in the cache (one batch of ``(V, W, n, n)`` at 3,125 vertices is 240 MB)."""
    return [slice(k, min(k + size, V)) for k in range(0, V, size)]


def _closed_loops(
    compensator: Compensator,
    family: Family,
    M: Sequence[Any],
    omega: FloatArray,
    G: ComplexArray | None = None,
) -> tuple[ComplexArray, ComplexArray]:
    """``(T, M)``: ``T_v(jω)`` from ``r`` to ``q`` per vertex ``(V, W, n, n)`` and ``M(jω)``
    (``G``: the vertices' responses when already computed)."""
    w = np.asarray(omega, dtype=float)
    n = compensator.n
    c = compensator
    Kr = _response((c.A, c.B_r, c.C, c.D_r), w)
    Kq = _response((c.A, c.B_q, c.C, c.D_q), w)
    Mw = _model_response(M, w, n)
    Gv = plant_responses(family, w) if G is None else G
    if not (np.any(c.B_q) or np.any(c.D_q)):  # nothing fed back (the prefilter): T = G K_r
        return np.asarray(Gv @ Kr[None], dtype=complex), Mw
    T = np.linalg.solve(np.eye(n) - Gv @ Kq[None], Gv @ Kr[None])
    return np.asarray(T, dtype=complex), Mw


def _model_response(M: Sequence[Any], omega: FloatArray, n: int) -> ComplexArray:
    """``M(jω)``, the diagonal of the per-joint reference models, ``(W, n, n)``."""
    Mw = np.zeros((omega.size, n, n), complex)
    for j, m in enumerate(M):
        Mw[:, j, j] = np.asarray(control.tf(m)(1j * omega)).reshape(-1)
    return Mw


def tracking_peak(
    compensator: Compensator,
    family: Family,
    M: Sequence[Any],
    omega: FloatArray,
) -> float:
    """``max_v max_ω σ̄(M(jω) − T_v(jω))``, ``T_v`` the closed loop from ``r`` to ``q``.

    ``q = G_v y_r``, ``y_r = K_r r + K_q q``: ``T_v = (I − G_v K_q)⁻¹ G_v K_r``.
    """
    T, Mw = _closed_loops(compensator, family, M, omega)
    return _peak(Mw[None] - T)


def _stable_count(c: Compensator, family: Family, tol: float) -> int:
    """Vertices whose loop ``q = G_v y_r``, ``y_r = K [r; q]`` is stable: the eigenvalues of
    every vertex's closed-loop matrix (plant states, then the compensator's; ``G_v = (A_v, B_v,
    [I 0], 0)``) in one batch."""
    n, nk = c.n, c.order
    A, B = family.A, family.B
    V, nx = A.shape[0], A.shape[1]
    Acl = np.zeros((V, nx + nk, nx + nk))
    Acl[:, :nx, :nx] = A
    Acl[:, :nx, :n] += B @ c.D_q
    if nk:
        Acl[:, :nx, nx:] = B @ c.C
        Acl[:, nx:, :n] = c.B_q
        Acl[:, nx:, nx:] = c.A
    return int(np.sum(stacked_eigvals(Acl).real.max(axis=1) < -tol))


def _tracking_loops(K: ComplexArray, structure: str, G: ComplexArray) -> ComplexArray:
    """``T_v(jω)`` from ``r`` to ``q`` per vertex ``(V, W, n, n)`` from the compensator's
    response ``K`` ``(W, n, n or 2n)`` (inputs ``r`` or ``[r; q]``) and the vertices' ``G``."""
    n = G.shape[-1]
    Kr = np.ascontiguousarray(K[None, :, :, :n])
    out = np.empty(G.shape, dtype=complex)
    if structure != "two-dof":
        for part in _chunks(G.shape[0]):
            out[part] = G[part] @ Kr
        return out
    Kq = np.ascontiguousarray(K[None, :, :, n:])
    for part in _chunks(G.shape[0]):
        g = G[part]
        out[part] = np.linalg.solve(np.eye(n) - g @ Kq, g @ Kr)
    return out


def _assembled_response(
    blocks: Sequence[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]],
    parts: Sequence[ComplexArray],
    nu: int,
    ny: int,
) -> ComplexArray:
    """The response of the compensator assembled from decoupled blocks, from theirs."""
    W = parts[0].shape[0]
    out = np.zeros((W, ny, nu), dtype=complex)
    for (_, ins, outs), r in zip(blocks, parts, strict=True):
        out[:, outs[:, None], ins[None, :]] += r
    return out


def _joint_coupling(
    blocks: Sequence[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]], n: int
) -> NDArray[np.bool_]:
    """``(n, n)``: the joints that a compensator block links (its outputs and the joints of its
    inputs ``r`` or ``[r; q]``)."""
    out = np.zeros((n, n), dtype=bool)
    for _, ins, outs in blocks:
        joints = np.union1d(outs, ins % n)
        out[np.ix_(joints, joints)] = True
    return out


def _cond_and_fastest(A: FloatArray) -> tuple[float, float]:
    if A.shape[0] == 0:
        return 1.0, 0.0
    return float(np.linalg.cond(A)), float(np.abs(np.linalg.eigvals(A)).max())


def reduce_compensator(
    compensator: Compensator,
    family: Family,
    M: Sequence[Any],
    settings: ReductionSettings | None = None,
    *,
    responses: ComplexArray | None = None,
) -> ReductionResult:
    """Minimal, balanced, reduced compensator that keeps every vertex stable and the tracking.

    Parameters
    ----------
    compensator
        The continuous-time compensator (``"prefilter"`` or ``"two-dof"``).
    family
        The vertex family it must stabilize (``y_r → q`` linearizations).
    M
        The reference model per joint (SISO, what the tracking error is measured against).
    settings
        :class:`ReductionSettings`.
    responses
        The vertices' ``G_v(jω)`` on ``settings.grid`` (:func:`plant_responses`) when already
        computed (one family reduces several compensators), else computed here.

    Raises
    ------
    ParameterError
        A compensator without structure, or sizes that do not fit.
    """
    if compensator.structure not in ("prefilter", "two-dof"):
        raise ParameterError("only a 'prefilter' or 'two-dof' compensator can be reduced.")
    if len(M) != compensator.n:
        raise ParameterError(f"M has {len(M)} entries, the compensator {compensator.n} joints.")
    settings = settings or ReductionSettings()
    n = compensator.n
    if responses is not None and responses.shape != (len(family), settings.grid.size, n, n):
        raise ParameterError("responses must be (V, W, n, n): the family's on settings.grid.")
    with limit_blas_threads(1):  # many small matrices: BLAS threads only contend
        return _reduce(compensator, family, M, settings, responses)


@dataclass(eq=False)
class _Checks:
    """The closed-loop checks of an order choice (one index into each block's candidates).

    A choice that differs from ``top`` (every block at its full minimal order) in one block
    only changes the compensator's rows of that block's outputs: ``K' = K + E Δ``, ``E`` the
    ``m`` selected outputs, ``Δ = [Δ_r, Δ_q]``. With ``S = (I − G K_q)⁻¹``, ``T = S G K_r``
    and ``U = S G E`` of ``top`` (computed once), the Woodbury identity gives the closed loop
    of the choice at every vertex from an ``m × m`` solve: ``T' = T + U (I − Δ_q U)⁻¹ (Δ_q T
    + Δ_r)`` (the prefilter: ``S = I``, ``Δ_q = 0``).
    """

    blocks: Sequence[tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]]
    cands: Sequence[list[tuple[Matrices, float, ComplexArray]]]
    structure: str
    nu: int
    ny: int
    G: ComplexArray
    T_full: ComplexArray
    family: Family
    stability_tol: float
    top: list[int] = field(init=False)
    SG: ComplexArray = field(init=False)
    T_top: ComplexArray = field(init=False)
    _parts: tuple[Any, ...] = field(init=False, default=(-1,))

    def __post_init__(self) -> None:
        self.top = [len(c) - 1 for c in self.cands]
        parts = [c[k][2] for c, k in zip(self.cands, self.top, strict=True)]
        K = _assembled_response(self.blocks, parts, self.nu, self.ny)
        n = self.G.shape[-1]
        Kr, Kq = (np.ascontiguousarray(K[None, :, :, k]) for k in (slice(n), slice(n, None)))
        self.SG = self.G
        if self.structure == "two-dof":
            self.SG = np.empty(self.G.shape, dtype=complex)
            for part in _chunks(self.G.shape[0]):
                g = self.G[part]
                self.SG[part] = np.linalg.inv(np.eye(n) - g @ Kq) @ g
        self.T_top = np.empty(self.G.shape, dtype=complex)
        for part in _chunks(self.G.shape[0]):
            self.T_top[part] = self.SG[part] @ Kr

    def _block_parts(self, j: int) -> tuple[ComplexArray, ...]:
        """``U`` at block ``j``'s outputs and ``q`` inputs, ``T`` of ``top`` at its ``q`` inputs
        and how far ``top`` moved its outputs' rows (kept for the block being scanned)."""
        if self._parts[0] != j:
            _, ins, outs = self.blocks[j]
            n = self.G.shape[-1]
            o = _index(outs)
            q = _index(ins[ins >= n] - n if self.structure == "two-dof" else ins[:0])
            U = self.SG[..., :, o]  # (V, W, n, m)
            self._parts = (j, U[..., o, :], U[..., q, :], self.T_top[..., q, :])
            self._parts += (self.T_top[..., o, :] - self.T_full[..., o, :],)
        return self._parts[1:]

    def block_rows(self, j: int, k: int) -> FloatArray:
        """Per output of block ``j``, how far the closed loop moves from the full compensator's
        at any vertex and frequency, with block ``j`` at candidate ``k`` and the others at
        ``top``. Only the block's own inputs enter: ``Δ_q T = Δ_q[:, q_in] T[q_in, :]``."""
        _, ins, outs = self.blocks[j]
        n = self.G.shape[-1]
        U_out, U_q, T_q, moved = self._block_parts(j)
        delta = np.zeros((self.G.shape[1], outs.size, self.nu), dtype=complex)
        delta[:, :, ins] = self.cands[j][k][2] - self.cands[j][self.top[j]][2]
        dr, dq = delta[None, :, :, :n], delta[None, :, :, ins[ins >= n]]
        out = np.zeros(outs.size)
        for part in _chunks(self.G.shape[0], 8 * _CHUNK):  # the temporaries in cache
            rhs = dr
            if T_q.shape[-2]:  # the block sees q: the loop closes through it
                rhs = _small_matmul(dq, T_q[part]) + dr
                Z = np.eye(outs.size) - _small_matmul(dq, U_q[part])
                rhs = (
                    rhs / Z if outs.size == 1 else np.linalg.solve(Z, rhs)
                )  # one output: a division
            rows = _row_peaks(moved[part] + _small_matmul(U_out[part], rhs))
            out = np.maximum(out, rows)
        return out

    def evaluate(
        self, choice: Sequence[int], omega: FloatArray
    ) -> tuple[Compensator, int, FloatArray, ComplexArray]:
        """The compensator of ``choice``, its number of stable vertices, its rows and its
        closed loops, these from the assembled compensator's own response."""
        parts = [c[k][0] for c, k in zip(self.cands, choice, strict=True)]
        red = Compensator.from_matrices(
            self.structure, *_assemble(self.blocks, parts, self.nu, self.ny)
        )
        stable = _stable_count(red, self.family, self.stability_tol)
        T = _tracking_loops(_response(_matrices(red), omega), self.structure, self.G)
        rows = np.zeros(T.shape[-2])
        for part in _chunks(T.shape[0], 8 * _CHUNK):  # the difference's temporaries in cache
            rows = np.maximum(rows, _row_peaks(T[part] - self.T_full[part]))
        return red, stable, rows, T


def _reduce(
    compensator: Compensator,
    family: Family,
    M: Sequence[Any],
    settings: ReductionSettings,
    responses: ComplexArray | None,
) -> ReductionResult:
    t0 = time.perf_counter()
    w = settings.grid
    full = _matrices(compensator)
    blocks = decoupled_blocks(*full)
    originals = [
        (full[0][np.ix_(s, s)], full[1][np.ix_(s, i)], full[2][np.ix_(o, s)], full[3][np.ix_(o, i)])
        for s, i, o in blocks
    ]
    minimal = [_minimal(m, w, settings.minreal_check) for m in originals]
    cands = [_candidates(m, w) for m in minimal]
    pick = [next(k for k, (_, e, _) in enumerate(c) if e <= settings.rel_tol) for c in cands]
    nu, ny = full[1].shape[1], full[2].shape[0]
    structure = compensator.structure
    # the closed loops are block diagonal like the plants and K: at the vertices that hold
    # every distinct block (the maxima over them are the family's; the stability is the family's)
    at = VertexCover.of(family.A, family.B, _joint_coupling(blocks, compensator.n)).vertices
    G = _plant_responses(family.A[at], family.B[at], w) if responses is None else responses[at]
    # every response from the blocks' own (each computed once): the closed loops need no solve
    # with the compensator's states
    K_full = _assembled_response(blocks, [_response(m, w) for m in originals], nu, ny)
    T_full = _tracking_loops(K_full, structure, G)
    Mw = _model_response(M, w, compensator.n)
    base_peak = _peak(Mw[None] - T_full)
    t1 = time.perf_counter()
    limit = settings.max_tracking_loss * base_peak

    chk = _Checks(blocks, cands, structure, nu, ny, G, T_full, family, settings.stability_tol)
    evaluate = chk.evaluate
    # each block alone (the others minimal): the lowest order whose outputs' rows of the
    # closed loop move by at most the limit
    top = chk.top
    for j in range(len(blocks)):
        while pick[j] < top[j] and chk.block_rows(j, pick[j]).max() > limit:
            pick[j] += 1
    red, stable, rows, T_red = evaluate(pick, w)
    while not (stable == len(family) and rows.max() <= limit):
        # together they may add up: one more state on the block of the worst row
        worst = int(np.argmax(rows))
        growable = [j for j, (_, _, o) in enumerate(blocks) if pick[j] < top[j] and worst in o] or [
            j for j in range(len(blocks)) if pick[j] < top[j]
        ]
        if not growable:
            break
        pick[growable[0]] += 1
        red, stable, rows, T_red = evaluate(pick, w)
    deviation = float(rows.max())
    peak = _peak(Mw[None] - T_red)
    cb, fb = _cond_and_fastest(full[0])
    ca, fa = _cond_and_fastest(red.A)
    return ReductionResult(
        compensator=red,
        order_before=compensator.order,
        order_minimal=sum(m[0].shape[0] for m in minimal),
        order_after=red.order,
        block_orders=tuple(
            (o[0].shape[0], m[0].shape[0], c[k][0][0].shape[0])
            for o, m, c, k in zip(originals, minimal, cands, pick, strict=True)
        ),
        relative_error=tuple(c[k][1] for c, k in zip(cands, pick, strict=True)),
        cond_before=cb,
        cond_after=ca,
        fastest_pole_before=fb,
        fastest_pole_after=fa,
        tracking_peak_before=base_peak,
        tracking_peak_after=peak,
        closed_loop_deviation=deviation,
        stable_vertices=stable,
        vertices=len(family),
        timings={"blocks_s": t1 - t0, "checks_s": time.perf_counter() - t1},
    )
