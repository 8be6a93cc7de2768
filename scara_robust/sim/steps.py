"""One level's matrices of the exponential Adams method, and each family's step on them.

:class:`AdamsLevel` holds what a level's steps need (``exp(hL)``, the Adams weights of ``g``,
the reference's exact response); :class:`DenseSteps` and :class:`BlockSteps` advance one
family's rows, fused with what Pinocchio reads next. A family whose closed loop falls apart
into one block per joint (a per-joint compensator, diagonal gains: the default design) is
advanced block by block (:func:`joint_blocks`): the SR 60's two-degree-of-freedom compensator
has four blocks of 15 states, a quarter of the dense product's multiplications. Adjacent dense
families of one shape share one batched product (:func:`step_functions`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from .exponential import phi_times, quadrature_weights
from .schedule import Level

__all__ = [
    "AdamsLevel",
    "BlockSteps",
    "DenseSteps",
    "by_blocks",
    "joint_blocks",
    "row_width",
    "step_functions",
    "steps_for",
]

FloatArray = NDArray[np.float64]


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


class AdamsLevel:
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


def _adams_index(p: int) -> NDArray[np.intp]:
    """``(p, p)``: the Adams index ``(r - s) % p`` whose weight slot ``s`` takes in step
    matrix ``r`` (slot ``s`` holds ``g`` at the points ``= s mod p``; step ``i`` uses matrix
    ``i % p``, whose index ``k`` weighs ``g`` at point ``i - k``)."""
    r = np.arange(p)
    return (r[:, None] - r[None, :]) % p


def _reference_v(a: AdamsLevel, lam0: FloatArray, n: int) -> FloatArray:
    """``(steps, 3 n)``: ``[0 | 0 | lambda0 D_r r]`` at every step's new point, what the rows'
    ``[q | qd | v]`` adds to the product of their states."""
    yv = np.zeros((a.F.shape[0], 3 * n))
    yv[:, 2 * n :] = lam0 * a.yr0[1:]
    return yv


class _Steps:
    """What both kinds of steps share: the history loaded into the slots."""

    p: int
    first: int

    def slot(self, j: int) -> FloatArray:  # pragma: no cover  (each kind has its own)
        raise NotImplementedError

    def put_standard(self, z: FloatArray) -> None:  # pragma: no cover
        raise NotImplementedError

    def load(self, z: FloatArray, gs: Sequence[FloatArray]) -> None:
        """The state at point ``first`` and ``g`` at ``first, first - 1, ...`` (newest first)."""
        self.put_standard(z)
        for k in range(self.p):
            self.slot((self.first - k) % self.p)[:] = gs[k]


class DenseSteps(_Steps):
    """One family's exponential Adams steps on one level, fused with its Pinocchio inputs.

    Each row is ``X = [s | g slots | 1]``: ``s = [q | qd | x_k]`` the row's own state, ``g`` at
    point ``j`` in slot ``j % p``. One product ``X @ M[i % p]`` (written to ``out``) gives the
    new point's ``[q | qd | v]`` (what Pinocchio reads: ``v`` including ``lambda0 D_r r``) and
    its new ``x_k`` (``q, qd`` are not computed twice); ``M[r]`` routes each slot to its Adams
    weight and its last row is the step's constant part (the reference's response; a table
    built once per level).

    A compensator that does not read ``q`` (``B_q = 0``, the prefilter) has the same states at
    every vertex (they start at zero and see ``r`` only; ``exp(hL)`` and the Adams weights have
    exact zeros from ``q, qd, g`` to them): they advance once per level, ``x exp(hA)^T + F``,
    and enter every row's product through the constant row; ``s`` is ``q, qd`` only.
    """

    def __init__(
        self,
        a: AdamsLevel,
        it: FloatArray,
        lam0: FloatArray,
        p: int,
        xk: FloatArray | None,
        first: int,
        out: FloatArray,
    ) -> None:
        N, n = a.ET.shape[0], it.shape[1] // 3
        n2, S, k0 = 2 * n, a.F.shape[0], first - a.start
        self.Ns = Ns = N if xk is None else n2
        self.n, self.p, self.start, self.first, self.out = n, p, a.start, first, out
        Fs = np.array(a.F[:, :Ns])
        yv = _reference_v(a, lam0, n)
        self.xs: FloatArray | None = None  # the shared compensator states at first .. end
        if xk is not None:
            EkT = a.ET[n2:, n2:]
            xs = np.empty((S - k0 + 1, N - n2))
            xs[0] = xk
            for j in range(S - k0):
                xs[j + 1] = xs[j] @ EkT + a.F[k0 + j, n2:]
            Fs[k0:] += xs[:-1] @ a.ET[n2:, :n2]
            yv[k0:] += xs[1:] @ it[n2:]
            self.xs = xs
        self.it, self.yv = it[:Ns], yv
        self.C = np.hstack([Fs @ self.it + yv, Fs[:, n2:]])  # the constant row of every step
        Ms = np.zeros((p, Ns + p * n + 1, Ns))  # each r's map to the new state
        Ms[:, :Ns] = a.ET[:Ns, :Ns]
        Ms[:, Ns:-1] = a.W.reshape(p, n, N)[_adams_index(p), :, :Ns].reshape(p, p * n, Ns)
        # [q | qd] of Ms @ it are the columns of Ms themselves (it selects them)
        self.M = list(np.concatenate([Ms @ self.it, Ms[:, :, n2:]], axis=2))
        X = np.empty((out.shape[0], Ns + p * n + 1))
        X[:, -1] = 1.0
        self.use_rows(X)

    def use_rows(self, X: FloatArray) -> None:
        """Keep the rows ``[s | g slots | 1]`` in ``X`` (``s`` and the slots are views of it)."""
        self.X, self.s, self.slots = X, X[:, : self.Ns], X[:, self.Ns : -1]

    def slot(self, j: int) -> FloatArray:
        return self.slots[:, j * self.n : (j + 1) * self.n]

    def step(self, i: int) -> None:
        """Point ``i -> i + 1``: the new state in place, ``[q | qd | v]`` in ``out``."""
        M = self.M[i % self.p]
        M[-1] = self.C[i - self.start]
        np.matmul(self.X, M, out=self.out)
        n2 = 2 * self.n
        self.s[:, :n2] = self.out[:, :n2]
        if self.Ns > n2:
            self.s[:, n2:] = self.out[:, 3 * self.n :]

    def refresh(self, i: int) -> None:
        """``[q | qd | v]`` of the state after step ``i`` again (rows were reset)."""
        np.matmul(self.s, self.it, out=self.out[:, : 3 * self.n])
        self.out[:, : 3 * self.n] += self.yv[i - self.start]

    def output_yr(self, i: int, CzT: FloatArray, yr0: FloatArray) -> FloatArray:
        """``y_r = Cz z + D_r r`` at point ``i`` (``yr0 = D_r r``)."""
        out: FloatArray = self.s @ CzT[: self.Ns] + yr0
        if self.xs is not None:
            out += self.xs[i - self.first] @ CzT[self.Ns :]
        return out

    def shared_end(self) -> FloatArray | None:
        return None if self.xs is None else self.xs[-1]

    def standard(self) -> FloatArray:
        """The rows' own states, ``[q | qd | x_k]`` (``[q | qd]`` when the compensator states
        are shared); a view: writing to it changes them."""
        return self.s

    def put_standard(self, z: FloatArray) -> None:
        """Set the rows' states from ``z`` as :meth:`standard` gives them."""
        if z is not self.s:
            self.s[:] = z[:, : self.Ns]


def joint_blocks(L: FloatArray, n: int) -> list[NDArray[np.intp]] | None:
    """The states of each joint's block of ``z' = L z + ...``, ``q_j, qd_j`` first, or ``None``.

    The connected components of ``L``'s pattern (both directions); ``None`` unless there are
    exactly ``n``, each holding one joint's ``q_j`` (and so its ``qd_j``, where ``g_j``
    enters). A MIMO compensator, which couples the joints, gives one component.
    """
    count, label = connected_components(csr_matrix((L != 0) | (L.T != 0)), directed=False)
    if count != n or sorted(label[:n]) != list(range(n)):
        return None
    blocks = []
    for j in range(n):
        rest = [int(i) for i in np.flatnonzero(label == label[j]) if i not in (j, n + j)]
        if label[n + j] != label[j]:
            return None
        blocks.append(np.array([j, n + j, *rest], dtype=np.intp))
    return blocks


class _DenseGroup:
    """Adjacent :class:`DenseSteps` of one shape advanced by one batched product.

    The families' rows become slices of one ``(G, V, K)`` array and their step matrices of
    ``(G, K, W)`` ones (each family keeps its views: slots, refresh, states work as before);
    ``out`` is their outputs as one ``(G, V, W)`` view.
    """

    def __init__(self, fams: Sequence[DenseSteps], out: FloatArray) -> None:
        f0 = fams[0]
        self.X = np.stack([f.X for f in fams])
        self.M = [np.stack([f.M[r] for f in fams]) for r in range(f0.p)]
        self.C = np.stack([f.C for f in fams], axis=1)  # (steps, G, W)
        for g, f in enumerate(fams):
            f.use_rows(self.X[g])
            f.M = [M[g] for M in self.M]
        self.out, self.s = out, self.X[:, :, : f0.Ns]
        self.p, self.start = f0.p, f0.start

    def step(self, i: int) -> None:
        """:meth:`DenseSteps.step` of every family of the group."""
        M = self.M[i % self.p]
        M[:, -1] = self.C[i - self.start]
        np.matmul(self.X, M, out=self.out)
        self.s[:] = self.out[:, :, : self.s.shape[2]]


def step_functions(
    fams: Sequence[DenseSteps | BlockSteps], Y: FloatArray
) -> list[Callable[[int], None]]:
    """Each family's ``step`` (point ``i -> i + 1``); adjacent dense families whose states are
    ``q, qd`` only and whose rows and products have one shape (the SR 60's computed torque
    alone and prefilter) share one batched product (:class:`_DenseGroup`).

    Family ``f``'s output must be rows ``f V .. (f + 1) V`` of ``Y``. Call before the
    families are loaded (their rows move).
    """
    out: list[Callable[[int], None]] = []
    V = fams[0].out.shape[0]
    f = 0
    while f < len(fams):
        e = f + 1
        while e < len(fams) and _stackable(fams[f], fams[e]):
            e += 1
        group = [x for x in fams[f:e] if isinstance(x, DenseSteps)]
        if len(group) > 1:
            view = Y[f * V : e * V, : group[0].out.shape[1]].view()
            view.shape = (e - f, V, group[0].out.shape[1])  # never a copy (raises)
            out.append(_DenseGroup(group, view).step)
        else:
            out.append(fams[f].step)
        f = e
    return out


def _stackable(a: DenseSteps | BlockSteps, b: DenseSteps | BlockSteps) -> bool:
    """Whether ``b`` can join ``a``'s :class:`_DenseGroup`."""
    if not (isinstance(a, DenseSteps) and isinstance(b, DenseSteps)):
        return False
    return (
        a.Ns == b.Ns == 2 * a.n
        and a.X.shape == b.X.shape
        and a.out.shape == b.out.shape
        and a.C.shape == b.C.shape
        and a.start == b.start
    )


def _block_columns(m: int) -> NDArray[np.intp]:
    """Columns in :class:`BlockSteps`' rows of a block's ``m`` states (``v_j`` at 2)."""
    return np.concatenate([[0, 1], np.arange(3, m + 1)]).astype(np.intp)


class BlockSteps(_Steps):
    """One family's steps block by block: every joint's block in one stacked product.

    Joint ``j``'s rows are ``X[j] = [q_j, qd_j, v_j, x_j | g_j slots | 1]`` (``x_j`` its block's
    compensator states, padded with zeros to the largest block; ``v_j`` is there so that the
    product's output ``[q_j, qd_j, v_j, x_j]`` is the rows' first columns: its row of ``M`` is
    zero). ``X[j] @ M[i % p][j]`` gives the same numbers as :class:`DenseSteps`'s product up to
    rounding (the blocks' couplings are exact zeros of ``exp(hL)`` and of the Adams weights,
    checked when the level is built: :meth:`fits`). ``[q | qd | v]`` is copied to ``out`` in
    the usual column order.
    """

    def __init__(
        self,
        a: AdamsLevel,
        it: FloatArray,
        lam0: FloatArray,
        p: int,
        blocks: list[NDArray[np.intp]],
        first: int,
        out: FloatArray,
    ) -> None:
        N, n, V = a.ET.shape[0], it.shape[1] // 3, out.shape[0]
        w = max(b.size for b in blocks) + 1  # [q_j, qd_j, v_j, x_j]
        self.n, self.p, self.w, self.start, self.first, self.Ns = n, p, w, a.start, first, N
        win = w + p + 1
        # the joint and the column in X of every state (q_j, qd_j first), and the state
        self.joint = np.concatenate([np.full(b.size, j) for j, b in enumerate(blocks)])
        self.col = np.concatenate([_block_columns(b.size) for b in blocks])
        self.src = np.concatenate(blocks)
        self.it, self.yv = it, (yv := _reference_v(a, lam0, n))
        M = np.zeros((p, n, win, w))
        self.C = np.zeros((a.F.shape[0], n, w))
        for j, b in enumerate(blocks):
            m = b.size
            Q = np.zeros((m, w))  # the block's states -> [q_j, qd_j, v_j, x_j]
            jc = np.array([j, n + j, 2 * n + j])  # q_j, qd_j, v_j in [q | qd | v]
            Q[:, :3] = it[np.ix_(b, jc)]
            Q[np.arange(2, m), np.arange(3, m + 1)] = 1.0
            Ms = np.zeros((p, win, m))  # each r's map to the block's new states
            Ms[:, _block_columns(m)] = a.ET[np.ix_(b, b)]
            Ms[:, w : w + p] = a.W[j::n][:, b][_adams_index(p)]  # g_j's weight, by slot
            M[:, j] = Ms @ Q
            self.C[:, j] = a.F[:, b] @ Q
            self.C[:, j, :3] += yv[:, jc]
        self.M = list(M)
        self.X = np.zeros((n, V, win))
        self.X[:, :, -1] = 1.0
        self.O = np.empty((n, V, w))
        self.slots = self.X[:, :, w : w + p].transpose(1, 0, 2)  # (V, n, p)
        self.out = out
        self.y3 = out[:, : 3 * n].view()
        self.y3.shape = (V, 3, n)  # a view of out, never a copy (raises if it cannot be)

    @staticmethod
    def fits(a: AdamsLevel, blocks: list[NDArray[np.intp]], it: FloatArray) -> bool:
        """Whether ``exp(hL)``, the Adams weights and the input map ``it`` (``z @ it =
        [q | qd | v]``) have exact zeros between the blocks."""
        N, n = a.ET.shape[0], len(blocks)
        own = np.zeros((n, N), dtype=bool)  # own[j, i]: state i is in joint j's block
        for j, b in enumerate(blocks):
            own[j, b] = True
        Y = it.reshape(N, 3, n).transpose(2, 0, 1)  # (joint, state, [q, qd, v]) of it
        inside = (own[:, :, None] & own[:, None, :]).any(axis=0)  # (state, state)
        W = a.W.reshape(-1, n, N)  # (p, n, N): Adams index, joint, state
        return not (np.any(Y[~own]) or np.any(a.ET[~inside]) or np.any(W[:, ~own]))

    def slot(self, j: int) -> FloatArray:
        return self.slots[:, :, j]

    def step(self, i: int) -> None:
        """Point ``i -> i + 1``: the new state in place, ``[q | qd | v]`` in ``out``."""
        M = self.M[i % self.p]
        M[:, -1] = self.C[i - self.start]
        np.matmul(self.X, M, out=self.O)
        self.X[:, :, : self.w] = self.O
        self.y3[:] = self.O[:, :, :3].transpose(1, 2, 0)

    def refresh(self, i: int) -> None:
        """``[q | qd | v]`` of the state after step ``i`` again (rows were reset)."""
        y = self.out[:, : 3 * self.n]
        np.matmul(self.standard(), self.it, out=y)
        y += self.yv[i - self.start]
        self.X[:, :, 2] = y[:, 2 * self.n :].T

    def output_yr(self, i: int, CzT: FloatArray, yr0: FloatArray) -> FloatArray:
        """``y_r = Cz z + D_r r`` at point ``i`` (``yr0 = D_r r``)."""
        out: FloatArray = self.standard() @ CzT + yr0
        return out

    def shared_end(self) -> None:
        return None

    def standard(self) -> FloatArray:
        """The rows' states ``[q | qd | x_k]`` (a copy: see :meth:`put_standard`)."""
        z = np.empty((self.X.shape[1], self.Ns))
        z[:, self.src] = self.X[self.joint, :, self.col].T
        return z

    def put_standard(self, z: FloatArray) -> None:
        """Set the rows' states from ``z`` as :meth:`standard` gives them (``v`` and the
        padding become zero: not read by the product, but kept finite)."""
        self.X[:, :, : self.w] = 0.0
        self.X[self.joint, :, self.col] = z[:, self.src].T


#: a family is advanced block by block when that saves at least this many multiply-adds per
#: row and step (the stacked product and its two copies cost about as much as the dense
#: product of a family without compensator states; measured on the SR 60)
BLOCK_SAVING = 2000
#: ... and the batch has at least this many rows (below, building the blocks costs more than
#: they save: the step check's few pilot vertices)
BLOCK_MIN_ROWS = 32


def by_blocks(
    a: AdamsLevel,
    it: FloatArray,
    p: int,
    xk: FloatArray | None,
    blocks: list[NDArray[np.intp]] | None,
    V: int,
) -> bool:
    """Whether a family of ``V`` rows is advanced by its joint ``blocks`` on this level: they
    pay (:data:`BLOCK_SAVING`, :data:`BLOCK_MIN_ROWS`) and fit (:meth:`BlockSteps.fits`)."""
    if xk is not None or blocks is None or V < BLOCK_MIN_ROWS:
        return False
    N, n = a.ET.shape[0], len(blocks)
    w = max(b.size for b in blocks)
    dense = (N + p * n + 1) * (n + N)
    return dense - n * (w + p + 2) * (w + 1) >= BLOCK_SAVING and BlockSteps.fits(a, blocks, it)


def row_width(a: AdamsLevel, n: int, xk: FloatArray | None, blocks: bool) -> int:
    """Columns of the family's product output: ``[q | qd | v]`` and, dense, its new
    compensator states (none when they are shared)."""
    return 3 * n + (0 if blocks or xk is not None else a.ET.shape[0] - 2 * n)


def steps_for(
    a: AdamsLevel,
    it: FloatArray,
    lam0: FloatArray,
    p: int,
    xk: FloatArray | None,
    blocks: list[NDArray[np.intp]] | None,
    first: int,
    out: FloatArray,
) -> DenseSteps | BlockSteps:
    """The family's steps on this level; by ``blocks`` unless ``None`` (see
    :func:`by_blocks`), writing :func:`row_width` columns of ``out``."""
    n = it.shape[1] // 3
    if blocks is not None:
        return BlockSteps(a, it, lam0, p, blocks, first, out[:, : 3 * n])
    return DenseSteps(a, it, lam0, p, xk, first, out[:, : row_width(a, n, xk, False)])
