"""The augmented (generalized) plant of the H-infinity problem, per joint or MIMO.

Augmented plant (``docs/paper.md`` section 3, item 6)::

    zΔ = W1 G0 u,  y = G0 u + W2 wΔ,  ze = We (M r − y),  zu = Wu u,
    measurements: r (prefilter) or [r; y] (two-dof),  control u = y_r,
    minimise ‖[zΔ; ze; zu] / [wΔ; r]‖∞.

With a disturbance path ``Dy`` the performance inputs gain ``wdist``:
``y = G0 u + W2 wΔ + Dy wdist``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from ..errors import ParameterError, SynthesisError
from ..model.structure import check_structure
from .hinf import (
    Array,
    Matrices,
)
from .weights import PerformanceWeights, _as_siso_tf, _check_stable, _is_biproper

__all__ = ["build_augmented_plant", "build_augmented_plant_mimo"]


def _ss_arrays(sys: control.StateSpace) -> Matrices:
    return (
        np.asarray(sys.A, float).reshape(sys.nstates, sys.nstates),
        np.asarray(sys.B, float).reshape(sys.nstates, sys.ninputs),
        np.asarray(sys.C, float).reshape(sys.noutputs, sys.nstates),
        np.asarray(sys.D, float).reshape(sys.noutputs, sys.ninputs),
    )


def _to_ss(x: Any, what: str) -> control.StateSpace:
    if isinstance(x, control.StateSpace):
        return x
    if isinstance(x, control.TransferFunction):
        try:
            return control.ss(x)
        except ValueError as exc:
            raise ParameterError(f"{what} cannot be realized ({exc}); it must be proper") from exc
    raise ParameterError(f"{what} must be a control.StateSpace or TransferFunction, got {x!r}")


def _augmented_matrices(systems: Sequence[control.StateSpace], structure: str) -> Matrices:
    """Matrices of the augmented plant from (G0, W1, W2, M, We, Wu[, Dy]), all n x n or 1 x 1.

    With the optional seventh block ``Dy`` a disturbance input ``wdist`` is added after ``r``:
    ``y = G0 u + W2 wΔ + Dy wdist``.
    """
    mats = [_ss_arrays(s) for s in systems]
    ns = [m[0].shape[0] for m in mats]
    off = np.concatenate([[0], np.cumsum(ns)]).astype(int)
    N = int(off[-1])
    n = systems[0].ninputs
    has_dist = len(systems) == 7
    n_in = (4 if has_dist else 3) * n  # [wΔ; r (; wdist); u]
    A = np.zeros((N, N))
    B = np.zeros((N, n_in))

    def inp(k: int) -> tuple[Array, Array]:
        Dx = np.zeros((n, n_in))
        Dx[:, k * n : (k + 1) * n] = np.eye(n)
        return np.zeros((n, N)), Dx

    def sel(i: int) -> Array:
        S = np.zeros((ns[i], N))
        S[:, off[i] : off[i + 1]] = np.eye(ns[i])
        return S

    def feed(i: int, sig: tuple[Array, Array]) -> tuple[Array, Array]:
        """Subsystem ``i`` driven by signal ``sig``: add its dynamics, return its output."""
        a, b, c, d = mats[i]
        A[off[i] : off[i + 1]] += a @ sel(i) + b @ sig[0]
        B[off[i] : off[i + 1]] += b @ sig[1]
        return c @ sel(i) + d @ sig[0], d @ sig[1]

    def add(
        x: tuple[Array, Array], y: tuple[Array, Array], sign: float = 1.0
    ) -> tuple[Array, Array]:
        return x[0] + sign * y[0], x[1] + sign * y[1]

    wd, r, u = inp(0), inp(1), inp(3 if has_dist else 2)
    y0 = feed(0, u)  # G0 u
    zd = feed(1, y0)  # W1 G0 u
    y = add(y0, feed(2, wd))  # G0 u + W2 wΔ
    if has_dist:
        y = add(y, feed(6, inp(2)))  # + Dy wdist
    e = add(feed(3, r), y, -1.0)  # M r - y
    ze = feed(4, e)  # We (M r - y)
    zu = feed(5, u)  # Wu u
    outs = [zd, ze, zu, r] + ([y] if structure == "two-dof" else [])
    C = np.vstack([o[0] for o in outs])
    D = np.vstack([o[1] for o in outs])
    return A, B, C, D


def _signal_names(n: int, structure: str, disturbance: bool = False) -> tuple[list[str], list[str]]:
    def idx(base: str) -> list[str]:
        return [base] if n == 1 else [f"{base}{i + 1}" for i in range(n)]

    inputs = idx("wd") + idx("r") + (idx("wdist") if disturbance else []) + idx("u")
    outputs = idx("zd") + idx("ze") + idx("zu") + idx("r_meas")
    if structure == "two-dof":
        outputs += idx("y")
    return inputs, outputs


def build_augmented_plant(
    G0: Any,
    W1: Any,
    W2: Any,
    M: Any,
    We: Any,
    Wu: Any,
    structure: str = "two-dof",
    Dy: Any = None,
) -> control.StateSpace:
    """Generalized plant of the mixed-sensitivity problem with the uncertainty channel.

    ``zΔ = W1 G0 u``, ``y = G0 u + W2 wΔ (+ Dy wdist)``, ``ze = We (M r − y)``, ``zu = Wu u``.

    Parameters
    ----------
    G0, W1, W2, M, We, Wu : control.TransferFunction, control.StateSpace or (num, den)
        All SISO (one joint) or all ``n x n`` LTI objects (MIMO; ``(num, den)`` only for SISO).
    structure : {"prefilter", "two-dof"}, optional
        Measurements ``r`` (prefilter) or ``[r; y]`` (two-dof).
    Dy : same kind as the other blocks, optional
        Path of a (weighted) disturbance ``wdist`` to the joint output ``y``; adds the input
        ``wdist`` after ``r``. ``None`` (default) is the paper's formulation.

    Returns
    -------
    control.StateSpace
        Inputs ``[wΔ; r; u]`` (names ``wd``, ``r``, ``u``, numbered for MIMO), outputs
        ``[zΔ; ze; zu; r_meas (; y)]``. The last ``n`` inputs are the control, the last ``n``
        (prefilter) or ``2 n`` (two-dof) outputs the measurements.
    """
    check_structure(structure)
    names: tuple[str, ...] = ("G0", "W1", "W2", "M", "We", "Wu")
    raw: tuple[Any, ...] = (G0, W1, W2, M, We, Wu)
    if Dy is not None:
        names, raw = (*names, "Dy"), (*raw, Dy)
    systems = []
    for name, x in zip(names, raw, strict=True):
        if isinstance(x, control.LTI) and (x.ninputs > 1 or x.noutputs > 1):
            systems.append(_to_ss(x, name))
        else:
            systems.append(control.ss(_as_siso_tf(x, name)))
    n = systems[0].ninputs
    for name, s in zip(names, systems, strict=True):
        if s.ninputs != n or s.noutputs != n:
            raise ParameterError(
                f"{name} is {s.noutputs}x{s.ninputs} but G0 is {n}x{n}; all blocks must have the "
                "same square size"
            )
    A, B, C, D = _augmented_matrices(systems, structure)
    inputs, outputs = _signal_names(n, structure, Dy is not None)
    return control.ss(A, B, C, D, inputs=inputs, outputs=outputs, name=f"P_{structure}")


def _stack_joints(mats: Sequence[Matrices]) -> Matrices:
    """Block-diagonal stack of per-joint plants with signals grouped by kind.

    Joint ``j``'s input (output) ``c`` becomes input (output) ``c * n + j``, so that the stacked
    plant has the ordering of :func:`build_augmented_plant_mimo`.
    """

    n = len(mats)
    m, p = mats[0][1].shape[1], mats[0][2].shape[0]
    A, B, C, D = (scipy.linalg.block_diag(*[mm[k] for mm in mats]) for k in range(4))
    perm_in = [j * m + c for c in range(m) for j in range(n)]
    perm_out = [j * p + c for c in range(p) for j in range(n)]
    return A, B[:, perm_in], C[perm_out], D[np.ix_(perm_out, perm_in)]


def _blockdiag(systems: Sequence[control.StateSpace]) -> control.StateSpace:
    mats = [_ss_arrays(s) for s in systems]

    return control.ss(*(scipy.linalg.block_diag(*[m[k] for m in mats]) for k in range(4)))


def _as_mimo(x: Any, n: int, what: str) -> control.StateSpace:
    """Per-joint sequence or n x n LTI -> n x n StateSpace."""
    if isinstance(x, control.LTI) and (x.ninputs > 1 or x.noutputs > 1 or n == 1):
        s = _to_ss(x, what)
        if s.ninputs != n or s.noutputs != n:
            raise ParameterError(f"{what} must be {n}x{n}, got {s.noutputs}x{s.ninputs}")
        return s
    if isinstance(x, control.LTI) or not isinstance(x, Sequence) or len(x) != n:
        raise ParameterError(f"{what} must be an {n}x{n} LTI object or a sequence of {n} SISO")
    return _blockdiag([control.ss(_as_siso_tf(e, what, j)) for j, e in enumerate(x)])


def build_augmented_plant_mimo(
    G0: Any,
    W1: Any,
    W2: Any,
    weights: PerformanceWeights,
    structure: str = "two-dof",
    disturbance: Any = None,
) -> control.StateSpace:
    """The full ``n x n`` augmented plant (all joints stacked), as one StateSpace.

    Parameters
    ----------
    G0, W1, W2 : sequence of SISO weights or n x n LTI
        Nominal closed loop and cover weights.
    weights : PerformanceWeights
        ``M``, ``We``, ``Wu`` per joint.
    structure : {"prefilter", "two-dof"}, optional
        Compensator structure.
    disturbance : sequence of SISO weights or n x n LTI, optional
        Path of a disturbance ``wdist`` to ``y`` (see :func:`build_augmented_plant`).

    Returns
    -------
    control.StateSpace
        Inputs ``[wd1..wdn, r1..rn, (wdist1..n,) u1..un]``, outputs ``[zd1..n, ze1..n,
        zu1..n, r_meas1..n (, y1..yn)]``.
    """
    check_structure(structure)
    n = weights.n_joints
    systems = [
        _as_mimo(G0, n, "G0"),
        _as_mimo(W1, n, "W1"),
        _as_mimo(W2, n, "W2"),
        _blockdiag([control.ss(t) for t in weights.M]),
        _blockdiag([control.ss(t) for t in weights.We]),
        _blockdiag([control.ss(t) for t in weights.Wu]),
    ]
    if disturbance is not None:
        systems.append(_as_mimo(disturbance, n, "disturbance"))
    A, B, C, D = _augmented_matrices(systems, structure)
    inputs, outputs = _signal_names(n, structure, disturbance is not None)
    return control.ss(A, B, C, D, inputs=inputs, outputs=outputs, name=f"P_{structure}")


def _scaled(mats: Matrices, row_scale: Array, col_scale: Array) -> Matrices:
    """``diag(row_scale) P diag(col_scale)`` on the leading outputs / inputs of a plant."""
    A, B, C, D = mats
    k, m = row_scale.size, col_scale.size
    B, C, D = B.copy(), C.copy(), D.copy()
    C[:k] *= row_scale[:, None]
    D[:k] *= row_scale[:, None]
    B[:, :m] *= col_scale[None, :]
    D[:, :m] *= col_scale[None, :]
    return A, B, C, D


def _check_diagonal_inputs(
    G0: Sequence[control.TransferFunction],
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    weights: PerformanceWeights,
    structure: str,
) -> None:
    for j in range(weights.n_joints):
        _check_stable(
            G0[j],
            f"G0 of joint {j + 1}",
            "G0 is the nominal computed-torque closed loop; choose Hurwitz tracking gains "
            "(lambda0, lambda1 > 0)",
        )
        for name, w in (("W1", W1[j]), ("W2", W2[j])):
            _check_stable(
                w,
                f"{name} of joint {j + 1}",
                "the cover weights must be stable (and minimum phase); refit the cover",
            )
        if not _is_biproper(weights.Wu[j]):
            raise SynthesisError(
                f"Wu of joint {j + 1} is strictly proper, so D12 (feedthrough from u = y_r to "
                "[zΔ; ze; zu]) is rank deficient and the H-infinity problem is singular; make Wu "
                "biproper (non-zero high-frequency gain), e.g. add a small constant"
            )
        if structure == "two-dof" and not _is_biproper(W2[j]):
            raise SynthesisError(
                f"W2 of joint {j + 1} is strictly proper, so D21 (feedthrough from [wΔ; r] to "
                "the measurements [r; y]) is rank deficient: the measured q is noise-free at "
                "high frequency and the two-dof problem is singular; make W2 biproper or use "
                "structure='prefilter'"
            )


def _check_mimo_inputs(plant: control.StateSpace, n: int) -> None:
    A = np.asarray(plant.A, float)
    ev = np.linalg.eigvals(A)
    if ev.size and ev.real.max() >= 0:
        raise ParameterError(
            "the augmented plant has unstable or imaginary-axis poles "
            f"(max real part {ev.real.max():.3g}): G0, W1, W2 and the weights must all be stable"
        )
