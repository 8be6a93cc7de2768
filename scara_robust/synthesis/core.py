"""H-infinity synthesis of the robustifying compensator (paper section 2, NOTES.md section 3).

Pipeline of this module::

    weights (M, We, Wu)  +  G0, cover (W1, W2)
        └─► build_augmented_plant (per joint, or MIMO)      [wΔ; r; u] → [zΔ; ze; zu; r (; y)]
              └─► hinfsyn (verified γ iteration, ``hinf.py``)       plain, unit-scaled problem
                    └─► D–K iteration (constant D between the uncertainty and performance
                        channels)                                   less conservative γ
                          └─► SynthesisResult (K, γ, verified norms, poles, margins, timings)
    robust_stability(K, vertex family)   mu_analysis(result)   worst_case_pole(p -> plant, K)

Augmented plant (NOTES.md section 3 item 6)::

    zΔ = W1 G0 u,  y = G0 u + W2 wΔ,  ze = We (M r − y),  zu = Wu u,
    measurements: r (prefilter) or [r; y] (two-dof),  control u = y_r,
    minimise ‖[zΔ; ze; zu] / [wΔ; r]‖∞.

When ``G0``, ``W1``, ``W2`` and the weights are all diagonal (given per joint), the problem is a
set of independent per-joint problems: the optimum of the stacked problem is the largest per-joint
optimum and a diagonal controller achieves it, so each joint is solved alone (exact and much
faster than the 4x4 problem). A full ``n x n`` ``G0``, ``W1`` or ``W2`` selects the MIMO problem.

Interconnection convention (public contract): ``K`` has inputs ``r1..rn`` (prefilter) or
``r1..rn, q1..qn`` (two-dof) and outputs ``yr1..yrn``; the real loop is ``q = G(s) y_r``,
``y_r = K [r; q]`` (positive feedback, python-control's ``lft`` convention).

D-scaling: the plain problem weighs the uncertainty channel ``wΔ → zΔ`` and the performance
channel ``r → [ze; zu]`` with unit scaling. With a constant ``d > 0`` the scaled problem
``‖diag(d I, I) N diag(I/d, I)‖∞`` is still an upper bound of the structured singular value of
the closed loop for the block structure (uncertainty block, performance block), so ``d`` is free.
A small D–K iteration alternates the synthesis at fixed ``d`` with the choice of ``d`` that
minimises the scaled peak of the current closed loop on a frequency grid; every step's ``γ`` is
the verified norm of a real controller, and the best iterate is kept. With
``uncertainty="full"`` (default: ``Δ`` is a full ``n x n`` block, as the cover's
``σ̄(W2⁻¹ E W1⁻¹) ≤ 1`` implies) one scalar ``d`` is shared by all joints; with
``uncertainty="diagonal"`` (one scalar ``δ_i`` per joint) every joint has its own ``d_i``.
``dscale=False`` gives the paper's plain formulation.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import scipy.optimize
import slycot
from numpy.typing import NDArray

from ..errors import ParameterError, SynthesisError, VerificationError
from .hinf import (
    Array,
    HinfSolution,
    Matrices,
    closed_loop,
    eigenvalues,
    freqresp,
    hinf_norm,
    hinfsyn,
    sigma_max_batch,
)

__all__ = [
    "STRUCTURES",
    "JointSynthesis",
    "MuResult",
    "PerformanceWeights",
    "RobustStabilityResult",
    "SynthesisResult",
    "SynthesisTimings",
    "WorstCaseResult",
    "build_augmented_plant",
    "build_augmented_plant_mimo",
    "closed_loop_poles",
    "mu_analysis",
    "robust_stability",
    "synthesize",
    "worst_case_pole",
]

Structure = Literal["prefilter", "two-dof"]
#: The two compensator structures (NOTES.md section 3 item 5).
STRUCTURES: tuple[str, ...] = ("prefilter", "two-dof")

# --------------------------------------------------------------------------------------------
# Weights
# --------------------------------------------------------------------------------------------


def _as_siso_tf(x: Any, what: str, joint: int | None = None) -> control.TransferFunction:
    """Convert ``x`` to a SISO TransferFunction, checking that it is finite and proper."""
    where = f"{what}" + (f" of joint {joint + 1}" if joint is not None else "")
    if isinstance(x, control.StateSpace):
        if x.ninputs != 1 or x.noutputs != 1:
            raise ParameterError(f"{where} must be SISO, got {x.noutputs}x{x.ninputs}")
        if not x.isctime():
            raise ParameterError(f"{where} must be continuous-time (dt = 0)")
        x = control.ss2tf(x)
    if isinstance(x, control.TransferFunction):
        if x.ninputs != 1 or x.noutputs != 1:
            raise ParameterError(f"{where} must be SISO, got {x.noutputs}x{x.ninputs}")
        if not x.isctime():
            raise ParameterError(f"{where} must be continuous-time (dt = 0)")
        num = np.atleast_1d(np.asarray(x.num[0][0], float))
        den = np.atleast_1d(np.asarray(x.den[0][0], float))
    else:
        try:
            num_in, den_in = x
            num = np.atleast_1d(np.asarray(num_in, float))
            den = np.atleast_1d(np.asarray(den_in, float))
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"{where} must be a control.TransferFunction, a SISO StateSpace or a "
                f"(num, den) pair of coefficient lists (highest power first); got {x!r}"
            ) from exc
    if (
        num.ndim != 1
        or den.ndim != 1
        or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den)))
    ):
        raise ParameterError(f"{where}: coefficients must be finite 1-D sequences")
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise ParameterError(f"{where}: the denominator is zero")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ParameterError(
            f"{where} is improper (numerator degree {num.size - 1} > denominator degree "
            f"{den.size - 1}); a weight must be proper: add far-away poles, e.g. multiply by "
            "1/(s/p + 1) with p well above the bandwidth"
        )
    return control.tf(num, den)


def _check_stable(tf: control.TransferFunction, where: str, why: str) -> None:
    den = np.asarray(tf.den[0][0], float)
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    if poles.size and poles.real.max() >= 0:
        raise ParameterError(
            f"{where} is not stable (poles {np.array2string(poles, precision=4)}); {why}"
        )


def _is_biproper(tf: control.TransferFunction) -> bool:
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
    return num.size == den.size and num.size > 0


@dataclass(frozen=True)
class PerformanceWeights:
    """Per-joint reference model and performance weights (all SISO, diagonal).

    Attributes
    ----------
    M : tuple of control.TransferFunction
        Reference model ``M_i(s)`` per joint: the desired transfer from ``r`` to ``y``.
    We : tuple of control.TransferFunction
        Error weight on ``M r - y`` (stable, proper).
    Wu : tuple of control.TransferFunction
        Weight on the compensator output ``u = y_r`` (stable, biproper so that ``D12`` has full
        rank).

    Notes
    -----
    Entries may be given as ``control.TransferFunction``, SISO ``control.StateSpace`` or
    ``(num, den)`` coefficient pairs; they are stored as ``TransferFunction``. Construction checks
    sizes, finiteness, properness and stability and raises :class:`ParameterError` otherwise.
    """

    M: tuple[control.TransferFunction, ...]
    We: tuple[control.TransferFunction, ...]
    Wu: tuple[control.TransferFunction, ...]

    def __post_init__(self) -> None:
        for name in ("M", "We", "Wu"):
            entries = getattr(self, name)
            if isinstance(entries, (control.LTI, str)) or not isinstance(entries, Sequence):
                raise ParameterError(
                    f"PerformanceWeights.{name} must be a sequence with one SISO weight per joint"
                )
            tfs = tuple(_as_siso_tf(e, name, j) for j, e in enumerate(entries))
            for j, tf in enumerate(tfs):
                _check_stable(
                    tf,
                    f"{name} of joint {j + 1}",
                    "weights sit outside the feedback loop, so no compensator can stabilize "
                    "them; move the poles into the open left half plane (e.g. an integrator "
                    "1/s becomes 1/(s + eps))",
                )
            object.__setattr__(self, name, tfs)
        sizes = {len(self.M), len(self.We), len(self.Wu)}
        if len(sizes) != 1 or 0 in sizes:
            raise ParameterError(
                f"M, We and Wu need one entry per joint each; got {len(self.M)}, "
                f"{len(self.We)}, {len(self.Wu)}"
            )

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.M)

    def coefficients(self) -> dict[str, list[tuple[list[float], list[float]]]]:
        """Per-joint ``(num, den)`` coefficient lists (highest power first), for saving."""
        return {
            name: [
                (
                    [float(c) for c in np.asarray(tf.num[0][0]).ravel()],
                    [float(c) for c in np.asarray(tf.den[0][0]).ravel()],
                )
                for tf in getattr(self, name)
            ]
            for name in ("M", "We", "Wu")
        }


# --------------------------------------------------------------------------------------------
# Augmented plant
# --------------------------------------------------------------------------------------------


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


def _check_structure(structure: str) -> None:
    if structure not in STRUCTURES:
        raise ParameterError(f"structure must be one of {STRUCTURES}, got {structure!r}")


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
    _check_structure(structure)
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
    from scipy.linalg import block_diag

    n = len(mats)
    m, p = mats[0][1].shape[1], mats[0][2].shape[0]
    A, B, C, D = (block_diag(*[mm[k] for mm in mats]) for k in range(4))
    perm_in = [j * m + c for c in range(m) for j in range(n)]
    perm_out = [j * p + c for c in range(p) for j in range(n)]
    return A, B[:, perm_in], C[perm_out], D[np.ix_(perm_out, perm_in)]


def _blockdiag(systems: Sequence[control.StateSpace]) -> control.StateSpace:
    mats = [_ss_arrays(s) for s in systems]
    from scipy.linalg import block_diag

    return control.ss(*(block_diag(*[m[k] for m in mats]) for k in range(4)))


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
    _check_structure(structure)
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


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class JointSynthesis:
    """Result of one per-joint subproblem (diagonal case).

    Attributes
    ----------
    joint : int
        Joint index (0-based).
    K : control.StateSpace
        Per-joint compensator, inputs ``r`` (or ``r, q``), output ``yr``.
    gamma, gamma_opt : float
        Certified level and bisection optimum of the final (scaled) problem.
    gamma_plain, gamma_plain_opt : float
        The same for the plain, unit-scaled problem.
    verified_norm : float
        Independent (``ab13dd``) norm of the final scaled closed loop.
    plain_norm : float
        Norm of the unscaled closed loop with the final ``K``.
    d : float
        D-scaling of this joint's uncertainty channel (1 for the plain problem).
    order : int
        Number of controller states.
    controller_poles : ndarray
        Poles of ``K``.
    closed_loop_max_real_pole : float
        Largest real part of the closed loop with the augmented plant.
    n_solves : int
        Fixed-gamma syntheses performed for this joint (all D–K steps).
    """

    joint: int
    K: control.StateSpace
    gamma: float
    gamma_opt: float
    gamma_plain: float
    gamma_plain_opt: float
    verified_norm: float
    plain_norm: float
    d: float
    order: int
    controller_poles: NDArray[np.complex128]
    closed_loop_max_real_pole: float
    n_solves: int


@dataclass(frozen=True)
class SynthesisTimings:
    """Wall times of :func:`synthesize` [s]."""

    build_s: float
    plain_s: float
    dscale_s: float
    verify_s: float
    total_s: float


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """The robustifying compensator and its certificates.

    Attributes
    ----------
    structure : str
        ``"prefilter"`` or ``"two-dof"``.
    K : control.StateSpace
        Compensator; inputs ``r1..rn`` (+ ``q1..qn`` for two-dof), outputs ``yr1..yrn``.
    A, B, C, D : ndarray
        ``K``'s realization (plain attributes, for saving).
    input_names, output_names : tuple of str
        ``K``'s signal names.
    gamma : float
        Certified level of the returned controller for the (D-scaled, if ``dscale``) problem:
        the closed loop with the augmented plant is internally stable and its norm is
        ``verified_norm <= gamma (1 + verify_tol)``.
    gamma_opt : float
        Bisection optimum of that problem (``gamma = (1 + gamma_tol) gamma_opt`` up to retries).
    gamma_plain, gamma_plain_opt : float
        The same figures for the paper's plain (unit-scaled) problem; equal to ``gamma``,
        ``gamma_opt`` when ``dscale=False``.
    verified_norm : float
        Closed-loop H-infinity norm recomputed by ``ab13dd`` (scaled problem).
    plain_norm : float
        Norm of the unscaled closed loop ``[wΔ; r] → [zΔ; ze; zu]`` with the returned ``K``.
    uncertainty_margin : float
        ``1 / ‖N11‖∞`` with ``N11`` the closed loop ``wΔ → zΔ``: the closed loop is stable for
        every full-block ``‖Δ‖∞ < uncertainty_margin`` (``inf`` for the prefilter). A value
        ``> 1`` proves robust stability of every plant covered by ``(W1, W2)``.
    dscaling : tuple of float
        D-scaling per joint (one repeated value for ``uncertainty="full"``).
    dk_gammas : tuple of float
        Verified gamma of every D–K iterate (the first one is the plain problem).
    order : int
        Number of states of ``K``.
    controller_poles : ndarray
        Poles of ``K``.
    closed_loop_max_real_pole : float
        Largest real part of the closed loop with the augmented plant.
    per_joint : tuple of JointSynthesis
        Per-joint results (empty when the MIMO problem was solved).
    method : str
        ``"per-joint"`` or ``"mimo"``.
    uncertainty : str
        ``"full"`` or ``"diagonal"`` (structure assumed for ``Δ``).
    plant : control.StateSpace
        The unscaled ``n x n`` augmented plant (inputs ``[wΔ; r; u]``), for :func:`mu_analysis`.
    gamma_tol, verify_tol : float
        Tolerances used.
    timings : SynthesisTimings
        Wall times.
    """

    structure: str
    K: control.StateSpace
    A: Array
    B: Array
    C: Array
    D: Array
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    gamma: float
    gamma_opt: float
    gamma_plain: float
    gamma_plain_opt: float
    verified_norm: float
    plain_norm: float
    uncertainty_margin: float
    dscaling: tuple[float, ...]
    dk_gammas: tuple[float, ...]
    order: int
    controller_poles: NDArray[np.complex128]
    closed_loop_max_real_pole: float
    per_joint: tuple[JointSynthesis, ...]
    method: str
    uncertainty: str
    plant: control.StateSpace = field(repr=False)
    gamma_tol: float
    verify_tol: float
    timings: SynthesisTimings

    def __post_init__(self) -> None:
        # frozen is shallow: keep private read-only copies of the arrays as well
        for name in ("A", "B", "C", "D", "controller_poles"):
            arr = np.array(getattr(self, name), copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.D.shape[0])


# --------------------------------------------------------------------------------------------
# Synthesis
# --------------------------------------------------------------------------------------------


@dataclass
class _Sub:
    """One generalized plant of the (possibly split) problem, with its D-scaling map."""

    mats: Matrices
    nmeas: int
    ncon: int
    n_unc: int
    d_index: NDArray[np.int_]  # which entry of the group's d vector scales each zΔ/wΔ channel
    sol: HinfSolution | None = None
    plain: HinfSolution | None = None
    n_solves: int = 0

    def scaled(self, d: Array) -> Matrices:
        dd = d[self.d_index]
        return _scaled(self.mats, dd, 1.0 / dd)

    def response(self, sol: HinfSolution, omega: Array) -> NDArray[np.complex128]:
        Acl, Bcl, Ccl, Dcl = closed_loop(
            self.mats, (sol.A, sol.B, sol.C, sol.D), self.nmeas, self.ncon
        )
        return freqresp(Acl, Bcl, Ccl, Dcl, omega)


def _scaled_peak(resp: NDArray[np.complex128], n_unc: int, dd: Array) -> float:
    L = np.ones(resp.shape[1])
    R = np.ones(resp.shape[2])
    L[:n_unc] = dd
    R[:n_unc] = 1.0 / dd
    S = resp * L[None, :, None] * R[None, None, :]
    return float(sigma_max_batch(S).max())


def _best_d(
    subs: Sequence[_Sub],
    responses: Sequence[NDArray[np.complex128]],
    n_d: int,
    d_start: Array,
    d_bounds: tuple[float, float],
) -> Array:
    """Constant D minimising the largest scaled peak of the current closed loops on the grid."""
    lo, hi = np.log10(d_bounds[0]), np.log10(d_bounds[1])

    def cost(t: Array) -> float:
        d = 10.0 ** np.clip(t, lo, hi)
        return max(
            _scaled_peak(r, s.n_unc, d[s.d_index]) for s, r in zip(subs, responses, strict=True)
        )

    if n_d == 1:
        grid = np.linspace(lo, hi, 25)
        vals = [cost(np.array([t])) for t in grid]
        k = int(np.argmin(vals))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        res = scipy.optimize.minimize_scalar(
            lambda t: cost(np.array([t])), bounds=(a, b), method="bounded", options={"xatol": 1e-3}
        )
        t_best = float(res.x) if res.fun <= vals[k] else float(grid[k])
        return np.array([10.0**t_best])
    t0 = np.log10(np.clip(d_start, d_bounds[0], d_bounds[1]))
    res = scipy.optimize.minimize(
        cost,
        t0,
        method="Nelder-Mead",
        bounds=[(lo, hi)] * n_d,
        options={"xatol": 1e-3, "fatol": 1e-6, "maxfev": 400 * n_d},
    )
    return np.asarray(10.0 ** np.clip(res.x, lo, hi), float)


def _solve_group(
    subs: Sequence[_Sub],
    n_d: int,
    *,
    dscale: bool,
    omega: Array,
    d_bounds: tuple[float, float],
    dk_max_iter: int,
    dk_tol: float,
    hinf_kw: dict[str, Any],
) -> tuple[Array, list[float], float, float]:
    """Plain solve, then D–K iteration for subproblems sharing one D vector. Returns best d."""
    t0 = time.perf_counter()
    sols: list[HinfSolution] = []
    for s in subs:
        sol = hinfsyn(s.mats, s.nmeas, s.ncon, **hinf_kw)
        s.plain = s.sol = sol
        s.n_solves += sol.n_solves
        sols.append(sol)
    t_plain = time.perf_counter() - t0
    history = [max(sol.gamma for sol in sols)]
    best_gamma, best_d, best_sols = history[0], np.ones(n_d), list(sols)
    for _ in range(dk_max_iter if dscale else 0):
        responses = [s.response(sol, omega) for s, sol in zip(subs, sols, strict=True)]
        d = _best_d(subs, responses, n_d, best_d, d_bounds)
        sols = []
        for s, resp in zip(subs, responses, strict=True):
            hint = _scaled_peak(resp, s.n_unc, d[s.d_index])
            sol = hinfsyn(s.scaled(d), s.nmeas, s.ncon, gamma_hint=hint, **hinf_kw)
            s.n_solves += sol.n_solves
            sols.append(sol)
        gamma = max(sol.gamma for sol in sols)
        history.append(gamma)
        improved = gamma < best_gamma * (1.0 - dk_tol)
        if gamma < best_gamma:
            best_gamma, best_d, best_sols = gamma, d.copy(), list(sols)
        if not improved:
            break
    for s, sol in zip(subs, best_sols, strict=True):
        s.sol = sol
    return best_d, history, t_plain, time.perf_counter() - t0 - t_plain


def _assemble_K(
    sols: Sequence[HinfSolution], structure: str, n: int
) -> tuple[Array, Array, Array, Array]:
    """Block-diagonal K from per-joint controllers, inputs ordered r1..rn, q1..qn."""
    from scipy.linalg import block_diag

    A = block_diag(*[s.A for s in sols]) if sols else np.zeros((0, 0))
    orders = [s.A.shape[0] for s in sols]
    N = int(sum(orders))
    nin = n if structure == "prefilter" else 2 * n
    B = np.zeros((N, nin))
    C = np.zeros((n, N))
    D = np.zeros((n, nin))
    off = 0
    for j, s in enumerate(sols):
        o = orders[j]
        B[off : off + o, j] = s.B[:, 0]
        D[j, j] = s.D[0, 0]
        if structure == "two-dof":
            B[off : off + o, n + j] = s.B[:, 1]
            D[j, n + j] = s.D[0, 1]
        C[j, off : off + o] = s.C[0]
        off += o
    return A, B, C, D


def _k_names(n: int, structure: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    ins = tuple(f"r{i + 1}" for i in range(n))
    if structure == "two-dof":
        ins += tuple(f"q{i + 1}" for i in range(n))
    return ins, tuple(f"yr{i + 1}" for i in range(n))


def _reduce(sol: HinfSolution, order: int) -> Matrices:
    with warnings.catch_warnings():
        # slycot warns when ``order`` exceeds the minimal order and then uses the minimal one
        warnings.simplefilter("ignore", category=UserWarning)
        K = control.balred(sol.as_statespace(), order, method="truncate")
    return _ss_arrays(K)


def synthesize(
    G0: Any,
    W1: Any,
    W2: Any,
    weights: PerformanceWeights,
    structure: str = "two-dof",
    *,
    gamma_tol: float = 0.01,
    bisect_tol: float = 1e-3,
    verify_tol: float = 1e-3,
    stability_tol: float = 1e-10,
    gamma_max: float = 1e12,
    max_retries: int = 4,
    dscale: bool = True,
    uncertainty: str = "full",
    dk_max_iter: int = 6,
    dk_tol: float = 0.01,
    d_bounds: tuple[float, float] = (1e-3, 1e3),
    omega: Array | None = None,
    method: str = "auto",
    reduce_order: int | None = None,
    disturbance: Any = None,
) -> SynthesisResult:
    """Synthesize the robustifying compensator ``K`` (verified, optionally D-scaled).

    Parameters
    ----------
    G0 : sequence of SISO weights, or n x n LTI
        Nominal closed loop from ``y_r`` to ``q`` (stable). Per-joint entries may be
        ``control.TransferFunction``, SISO ``StateSpace`` or ``(num, den)``.
    W1, W2 : sequence of SISO weights, or n x n LTI
        Output multiplicative cover ``G = (I + W2 Δ W1) G0`` (stable; ``W2`` biproper for the
        two-dof structure, since ``wΔ`` is the only disturbance reaching the measured ``y``).
    weights : PerformanceWeights
        ``M``, ``We``, ``Wu`` (the paper's: :func:`scara_robust.cases.sr60.paper_weights`).
    structure : {"prefilter", "two-dof"}, optional
        ``y_r = K r`` or ``y_r = K [r; q]``.
    gamma_tol : float, optional
        Suboptimality of the returned controller: ``gamma = (1 + gamma_tol) gamma_opt`` (1 %
        by default, for well-conditioned Riccati solutions).
    bisect_tol : float, optional
        Relative accuracy of the gamma bisection.
    verify_tol : float, optional
        Relative slack of the independent norm check (``verified_norm <= gamma (1+verify_tol)``).
    stability_tol : float, optional
        Closed-loop poles must have real parts below ``-stability_tol``.
    gamma_max : float, optional
        Levels above this are not tried (:class:`InfeasibleSynthesisError` if none is achieved).
    max_retries : int, optional
        Retries at slightly larger gamma if a final controller fails verification.
    dscale : bool, optional
        Run the D–K iteration after the plain problem; ``False`` gives the paper's plain problem.
    uncertainty : {"full", "diagonal"}, optional
        Structure of ``Δ``: one full block (one shared ``d``) or one scalar per joint (one ``d``
        per joint). Used by the D-scaling only.
    dk_max_iter : int, optional
        Largest number of D–K iterations after the plain solve.
    dk_tol : float, optional
        The iteration stops when gamma improves by less than this fraction.
    d_bounds : (float, float), optional
        Range searched for ``d``.
    omega : ndarray, optional
        Frequency grid [rad/s] of the D step; default ``logspace(-3, 4, 200)``.
    method : {"auto", "per-joint", "mimo"}, optional
        ``"auto"`` splits per joint when ``G0``, ``W1``, ``W2`` are given per joint.
        ``"mimo"`` always solves the stacked ``n x n`` problem.
    reduce_order : int, optional
        Balanced truncation of each per-joint controller (of the MIMO controller for
        ``method="mimo"``) to this order, re-verified.
    disturbance : sequence of SISO weights or n x n LTI, optional
        Beyond the paper: the weighted path ``Dy`` of a disturbance ``wdist`` to the joint
        outputs, ``y = G0 u + W2 wΔ + Dy wdist``, added to the performance inputs
        (``[wΔ; r; wdist] → [zΔ; ze; zu]``). The linearized family has no constant
        disturbance, so without it nothing asks the two-dof feedback to keep the sensitivity
        small at DC, and it may amplify the gravity mismatch the linearization drops. ``None``
        is the paper's formulation.

    Returns
    -------
    SynthesisResult
        Verified compensator and figures.

    Raises
    ------
    ParameterError
        Invalid options, sizes, improper or unstable weights.
    SynthesisError
        ``D12``/``D21`` rank deficient (e.g. ``Wu`` strictly proper, ``W2`` strictly proper
        with the two-dof structure), zeros on the imaginary axis.
    InfeasibleSynthesisError
        No level up to ``gamma_max`` achieved.
    VerificationError
        The final controller fails the independent check (also after order reduction).
    """
    t_start = time.perf_counter()
    _check_structure(structure)
    if uncertainty not in ("full", "diagonal"):
        raise ParameterError(f"uncertainty must be 'full' or 'diagonal', got {uncertainty!r}")
    if method not in ("auto", "per-joint", "mimo"):
        raise ParameterError(f"method must be 'auto', 'per-joint' or 'mimo', got {method!r}")
    if not (0 < d_bounds[0] < 1 < d_bounds[1] and np.isfinite(d_bounds[1])):
        raise ParameterError(f"d_bounds must satisfy 0 < low < 1 < high < inf, got {d_bounds}")
    if dk_max_iter < 0 or not (0 <= dk_tol < 1):
        raise ParameterError("need dk_max_iter >= 0 and 0 <= dk_tol < 1")
    if not isinstance(weights, PerformanceWeights):
        raise ParameterError(
            "weights must be a PerformanceWeights (M, We, Wu per joint); the paper's are "
            "scara_robust.cases.sr60.paper_weights()."
        )
    n = weights.n_joints
    omega_grid = np.logspace(-3, 4, 200) if omega is None else np.asarray(omega, float)
    if omega_grid.ndim != 1 or omega_grid.size < 2 or np.any(omega_grid < 0):
        raise ParameterError("omega must be a 1-D grid of at least 2 non-negative frequencies")
    hinf_kw: dict[str, Any] = {
        "gamma_tol": gamma_tol,
        "bisect_tol": bisect_tol,
        "verify_tol": verify_tol,
        "stability_tol": stability_tol,
        "gamma_max": gamma_max,
        "max_retries": max_retries,
    }

    per_joint_input = all(_is_per_joint(x) for x in (G0, W1, W2)) and (
        disturbance is None or _is_per_joint(disturbance)
    )
    use_mimo = method == "mimo" or not per_joint_input
    if method == "per-joint" and not per_joint_input:
        raise ParameterError("method='per-joint' needs G0, W1, W2 given per joint (diagonal)")

    # Validate and build the subproblems.
    nmeas_j = 1 if structure == "prefilter" else 2
    G0t: tuple[control.TransferFunction, ...] = ()
    W1t: tuple[control.TransferFunction, ...] = ()
    W2t: tuple[control.TransferFunction, ...] = ()
    if per_joint_input:
        G0t = _per_joint_tfs(G0, "G0", n)
        W1t = _per_joint_tfs(W1, "W1", n)
        W2t = _per_joint_tfs(W2, "W2", n)
        _check_diagonal_inputs(G0t, W1t, W2t, weights, structure)
    Dyt: tuple[control.TransferFunction | None, ...] = (None,) * n
    if disturbance is not None and per_joint_input:
        Dyt = _per_joint_tfs(disturbance, "disturbance", n)
        for j, dj in enumerate(Dyt):
            assert dj is not None
            _check_stable(
                dj, f"disturbance path of joint {j + 1}", "the disturbance path must be stable"
            )
    if use_mimo:
        plant_mimo = build_augmented_plant_mimo(G0, W1, W2, weights, structure, disturbance)
        _check_mimo_inputs(plant_mimo, n)
        subs = [
            _Sub(
                _ss_arrays(plant_mimo),
                nmeas_j * n,
                n,
                n,
                np.zeros(n, int) if uncertainty == "full" else np.arange(n),
            )
        ]
        groups = [(subs, 1 if uncertainty == "full" else n)]
    else:
        subs = []
        for j in range(n):
            P = build_augmented_plant(
                G0t[j],
                W1t[j],
                W2t[j],
                weights.M[j],
                weights.We[j],
                weights.Wu[j],
                structure,
                Dyt[j],
            )
            subs.append(_Sub(_ss_arrays(P), nmeas_j, 1, 1, np.zeros(1, int)))
        groups = [(subs, 1)] if uncertainty == "full" else [([s], 1) for s in subs]
        ins, outs = _signal_names(n, structure, disturbance is not None)
        plant_mimo = control.ss(
            *_stack_joints([s.mats for s in subs]),
            inputs=ins,
            outputs=outs,
            name=f"P_{structure}",
        )
    t_build = time.perf_counter() - t_start

    t_plain = t_dk = 0.0
    d_of_sub: list[Array] = []
    histories: list[list[float]] = []
    for group_subs, n_d in groups:
        d, hist, tp, tdk = _solve_group(
            group_subs,
            n_d,
            dscale=dscale,
            omega=omega_grid,
            d_bounds=d_bounds,
            dk_max_iter=dk_max_iter,
            dk_tol=dk_tol,
            hinf_kw=hinf_kw,
        )
        t_plain += tp
        t_dk += tdk
        histories.append(hist)
        d_of_sub.extend(d[s.d_index] for s in group_subs)

    # Final figures, optional reduction, verification.
    t_v = time.perf_counter()
    final: list[HinfSolution] = []
    for s, dd in zip(subs, d_of_sub, strict=True):
        assert s.sol is not None
        sol = s.sol
        if reduce_order is not None:
            sol = _reverify_reduced(s, dd, sol, reduce_order, verify_tol, stability_tol)
        final.append(sol)
    # D-K histories: pad to the longest one with the last value, combine with max over groups.
    length = max(len(h) for h in histories)
    dk_gammas = tuple(max(h[min(i, len(h) - 1)] for h in histories) for i in range(length))
    if use_mimo:
        sol = final[0]
        Ka, Kb, Kc, Kd = sol.A, sol.B, sol.C, sol.D
        dscaling = tuple(float(x) for x in d_of_sub[0])
    else:
        Ka, Kb, Kc, Kd = _assemble_K(final, structure, n)
        dscaling = tuple(float(x[0]) for x in d_of_sub)
    in_names, out_names = _k_names(n, structure)
    K = control.ss(
        Ka, Kb, Kc, Kd, inputs=list(in_names), outputs=list(out_names), name=f"K_{structure}"
    )
    # Unscaled norms per subproblem (the stacked closed loop is block diagonal, so its norms
    # are the largest per-joint ones); stability of the assembled n x n loop is rechecked.
    plain_norms, n11s = [], []
    for s_, sol in zip(subs, final, strict=True):
        cl = closed_loop(s_.mats, (sol.A, sol.B, sol.C, sol.D), s_.nmeas, s_.ncon)
        plain_norms.append(hinf_norm(*cl)[0])
        k = s_.n_unc
        n11s.append(hinf_norm(cl[0], cl[1][:, :k], cl[2][:k], cl[3][:k, :k])[0])
    plain_norm, n11 = max(plain_norms), max(n11s)
    Acl = closed_loop(_ss_arrays(plant_mimo), (Ka, Kb, Kc, Kd), nmeas_j * n, n)[0]
    cl_pole = float(np.linalg.eigvals(Acl).real.max())
    verified = max(sol.verified_norm for sol in final)
    gamma = max(sol.gamma for sol in final)
    if cl_pole >= -stability_tol or not verified <= gamma * (1.0 + verify_tol):
        raise VerificationError(
            f"the assembled {n}x{n} closed loop failed the final check (max pole real part "
            f"{cl_pole:.3g}, norm {verified:.6g} vs gamma {gamma:.6g}); increase gamma_tol"
        )
    per_joint: tuple[JointSynthesis, ...] = ()
    if not use_mimo:
        items = []
        for j, (s, sol, dd) in enumerate(zip(subs, final, d_of_sub, strict=True)):
            assert s.plain is not None
            kin = ["r", "q"] if structure == "two-dof" else ["r"]
            items.append(
                JointSynthesis(
                    joint=j,
                    K=control.ss(sol.A, sol.B, sol.C, sol.D, inputs=kin, outputs=["yr"]),
                    gamma=sol.gamma,
                    gamma_opt=sol.gamma_opt,
                    gamma_plain=s.plain.gamma,
                    gamma_plain_opt=s.plain.gamma_opt,
                    verified_norm=sol.verified_norm,
                    plain_norm=plain_norms[j],
                    d=float(dd[0]),
                    order=sol.order,
                    controller_poles=sol.controller_poles,
                    closed_loop_max_real_pole=sol.closed_loop_max_real_pole,
                    n_solves=s.n_solves,
                )
            )
        per_joint = tuple(items)
    t_verify = time.perf_counter() - t_v
    plain_sols = [s.plain for s in subs if s.plain is not None]
    return SynthesisResult(
        structure=structure,
        K=K,
        A=Ka,
        B=Kb,
        C=Kc,
        D=Kd,
        input_names=in_names,
        output_names=out_names,
        gamma=float(gamma),
        gamma_opt=float(max(s.gamma_opt for s in final)),
        gamma_plain=float(max(p.gamma for p in plain_sols)),
        gamma_plain_opt=float(max(p.gamma_opt for p in plain_sols)),
        verified_norm=float(verified),
        plain_norm=float(plain_norm),
        uncertainty_margin=float(1.0 / n11) if n11 > 0 else float("inf"),
        dscaling=dscaling,
        dk_gammas=dk_gammas,
        order=int(Ka.shape[0]),
        controller_poles=eigenvalues(Ka),
        closed_loop_max_real_pole=cl_pole,
        per_joint=per_joint,
        method="mimo" if use_mimo else "per-joint",
        uncertainty=uncertainty,
        plant=plant_mimo,
        gamma_tol=gamma_tol,
        verify_tol=verify_tol,
        timings=SynthesisTimings(
            build_s=t_build,
            plain_s=t_plain,
            dscale_s=t_dk,
            verify_s=t_verify,
            total_s=time.perf_counter() - t_start,
        ),
    )


def _reverify_reduced(
    s: _Sub, dd: Array, sol: HinfSolution, order: int, verify_tol: float, stability_tol: float
) -> HinfSolution:
    if order < 0:
        raise ParameterError(f"reduce_order must be >= 0, got {order}")
    if order >= sol.order:
        return sol
    Kr = _reduce(sol, order)
    P = _scaled(s.mats, dd, 1.0 / dd)
    Acl, Bcl, Ccl, Dcl = closed_loop(P, Kr, s.nmeas, s.ncon)
    pole = float(np.linalg.eigvals(Acl).real.max())
    norm = hinf_norm(Acl, Bcl, Ccl, Dcl)[0] if pole < -stability_tol else float("inf")
    if not norm <= sol.gamma * (1.0 + verify_tol):
        raise VerificationError(
            f"the controller reduced to order {order} gives a closed-loop norm {norm:.6g} "
            f"(max pole real part {pole:.3g}) above gamma = {sol.gamma:.6g}; use a larger "
            "reduce_order or none"
        )
    return HinfSolution(
        A=Kr[0],
        B=Kr[1],
        C=Kr[2],
        D=Kr[3],
        gamma=sol.gamma,
        gamma_opt=sol.gamma_opt,
        gamma_lower=sol.gamma_lower,
        verified_norm=norm,
        closed_loop_max_real_pole=pole,
        controller_poles=eigenvalues(Kr[0]),
        rcond=sol.rcond,
        n_solves=sol.n_solves,
        solve_time_s=sol.solve_time_s,
    )


def _is_per_joint(x: Any) -> bool:
    if isinstance(x, control.LTI):
        return x.ninputs == 1 and x.noutputs == 1
    return isinstance(x, Sequence) and not isinstance(x, str)


def _per_joint_tfs(x: Any, what: str, n: int) -> tuple[control.TransferFunction, ...]:
    if isinstance(x, control.LTI):
        x = [x]
    if len(x) != n:
        raise ParameterError(f"{what} has {len(x)} entries but the weights have {n} joints")
    return tuple(_as_siso_tf(e, what, j) for j, e in enumerate(x))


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


# --------------------------------------------------------------------------------------------
# Analysis: vertex closed loops, mu, worst case
# --------------------------------------------------------------------------------------------


def _controller_arrays(K: Any) -> Matrices:
    if isinstance(K, SynthesisResult):
        return K.A, K.B, K.C, K.D
    if isinstance(K, control.StateSpace):
        return _ss_arrays(K)
    raise ParameterError(f"K must be a SynthesisResult or a control.StateSpace, got {type(K)}")


def _vertex_plant(G: control.StateSpace, structure: str) -> Matrices:
    """Plant with inputs [r; u], outputs [q; meas] for the real loop q = G y_r."""
    a, b, c, d = _ss_arrays(G)
    n = G.ninputs
    nx = a.shape[0]
    B = np.hstack([np.zeros((nx, n)), b])
    C = [c, np.zeros((n, nx))]
    D = [np.hstack([np.zeros((n, n)), d]), np.hstack([np.eye(n), np.zeros((n, n))])]
    if structure == "two-dof":
        C.append(c)
        D.append(np.hstack([np.zeros((n, n)), d]))
    return a, B, np.vstack(C), np.vstack(D)


def closed_loop_poles(K: Any, G: control.StateSpace, structure: str) -> NDArray[np.complex128]:
    """Poles of the real loop ``q = G y_r``, ``y_r = K [r; q]`` (or ``K r``).

    Parameters
    ----------
    K : SynthesisResult, control.StateSpace or None
        Compensator (``None``: no compensator, ``y_r = r``).
    G : control.StateSpace
        ``n x n`` plant from ``y_r`` to ``q`` (a vertex linearization).
    structure : {"prefilter", "two-dof"}
        Compensator structure (ignored when ``K`` is None).

    Returns
    -------
    ndarray
        Closed-loop poles (plant and compensator states).
    """
    _check_structure(structure)
    if not isinstance(G, control.StateSpace) or G.ninputs != G.noutputs:
        raise ParameterError("each vertex plant must be a square control.StateSpace (y_r -> q)")
    if K is None:
        return eigenvalues(np.asarray(G.A, float))
    n = G.ninputs
    Km = _controller_arrays(K)
    nin = n if structure == "prefilter" else 2 * n
    if Km[1].shape[1] != nin or Km[2].shape[0] != n:
        raise ParameterError(
            f"K has {Km[1].shape[1]} inputs and {Km[2].shape[0]} outputs; the {structure} "
            f"structure with {n} joints needs {nin} inputs and {n} outputs"
        )
    Acl, _, _, _ = closed_loop(_vertex_plant(G, structure), Km, nin, n)
    return eigenvalues(Acl)


@dataclass(frozen=True, eq=False)
class RobustStabilityResult:
    """Stability of the real loop at every vertex of a plant family.

    Attributes
    ----------
    vertices : int
        Number of plants checked.
    stable_vertices : int
        How many closed loops are stable (every pole real part below ``-stability_tol``).
    stable : ndarray of bool
        Per vertex.
    max_real_pole : ndarray
        Largest closed-loop pole real part per vertex.
    worst_pole : ndarray of complex
        The pole with that real part, per vertex.
    worst_vertex : int
        Index of the vertex with the largest pole real part.
    worst_real_part : float
        That real part.
    """

    vertices: int
    stable_vertices: int
    stable: NDArray[np.bool_]
    max_real_pole: Array
    worst_pole: NDArray[np.complex128]
    worst_vertex: int
    worst_real_part: float

    @property
    def all_stable(self) -> bool:
        """True when every vertex closed loop is stable."""
        return self.stable_vertices == self.vertices


def robust_stability(
    K: Any,
    family: Sequence[control.StateSpace],
    structure: str,
    *,
    stability_tol: float = 1e-9,
) -> RobustStabilityResult:
    """Check the compensator against every plant of a family (grid-vertex linearizations).

    Parameters
    ----------
    K : SynthesisResult, control.StateSpace or None
        Compensator (inputs ``[r; q]`` or ``r``, outputs ``y_r``); ``None`` checks computed
        torque alone.
    family : sequence of control.StateSpace
        ``n x n`` plants from ``y_r`` to ``q``.
    structure : {"prefilter", "two-dof"}
        Compensator structure.
    stability_tol : float, optional
        A closed loop counts as stable when every pole real part is below ``-stability_tol``.

    Returns
    -------
    RobustStabilityResult
        Per-vertex worst poles and the stable count.
    """
    if len(family) == 0:
        raise ParameterError("the plant family is empty")
    worst = np.zeros(len(family), complex)
    for i, G in enumerate(family):
        poles = closed_loop_poles(K, G, structure)
        worst[i] = poles[int(np.argmax(poles.real))] if poles.size else -np.inf
    re = worst.real.astype(float)
    stable = re < -stability_tol
    k = int(np.argmax(re))
    return RobustStabilityResult(
        vertices=len(family),
        stable_vertices=int(stable.sum()),
        stable=stable,
        max_real_pole=re,
        worst_pole=worst,
        worst_vertex=k,
        worst_real_part=float(re[k]),
    )


@dataclass(frozen=True, eq=False)
class MuResult:
    """Structured-singular-value upper bounds over frequency.

    Attributes
    ----------
    omega : ndarray
        Frequencies [rad/s].
    rs : ndarray
        Upper bound of ``μ_Δ(N11(jω))`` (robust stability; ``< 1`` everywhere proves stability
        for every ``‖Δ‖∞ ≤ 1`` of the assumed structure).
    rp : ndarray
        Upper bound of ``μ(N(jω))`` for the structure (uncertainty block, full performance block
        from ``[ze; zu]`` to ``r`` and, with a disturbance channel, ``wdist``).
    rs_peak, rp_peak : float
        Their maxima.
    rs_peak_omega, rp_peak_omega : float
        Where they occur [rad/s].
    uncertainty : str
        ``"full"`` or ``"diagonal"``.
    """

    omega: Array
    rs: Array
    rp: Array
    rs_peak: float
    rp_peak: float
    rs_peak_omega: float
    rp_peak_omega: float
    uncertainty: str


def _mu_upper(Z: NDArray[np.complex128], nblock: Array, itype: Array) -> float:
    if len(nblock) == 1:
        return float(np.linalg.norm(Z, 2))
    bound, _, _, _ = slycot.ab13md(np.asarray(Z, complex), nblock, itype)
    return float(bound)


def mu_analysis(
    result: SynthesisResult,
    *,
    omega: Array | None = None,
    uncertainty: str | None = None,
) -> MuResult:
    """Upper bounds of the structured singular value for robust stability and performance.

    Parameters
    ----------
    result : SynthesisResult
        Compensator and its (unscaled) augmented plant.
    omega : ndarray, optional
        Frequencies [rad/s]; default ``logspace(-3, 4, 150)``.
    uncertainty : {"full", "diagonal"}, optional
        Structure of ``Δ`` (default: the one used for the synthesis). ``"full"`` treats ``Δ`` as
        one complex ``n x n`` block (for robust stability the bound is then exact,
        ``σ̄(N11)``), ``"diagonal"`` as ``n`` complex scalars (SLICOT ``ab13md`` bound).

    Returns
    -------
    MuResult
        Bounds per frequency and their peaks.
    """
    unc = result.uncertainty if uncertainty is None else uncertainty
    if unc not in ("full", "diagonal"):
        raise ParameterError(f"uncertainty must be 'full' or 'diagonal', got {unc!r}")
    w = np.logspace(-3, 4, 150) if omega is None else np.asarray(omega, float)
    n = result.n_joints
    nmeas = n if result.structure == "prefilter" else 2 * n
    Acl, Bcl, Ccl, Dcl = closed_loop(
        _ss_arrays(result.plant), (result.A, result.B, result.C, result.D), nmeas, n
    )
    N = freqresp(Acl, Bcl, Ccl, Dcl, w)  # (k, n + 2n, n + n_perf_in)
    n_perf = max(N.shape[1], N.shape[2]) - n  # square performance block (zero padding)
    Z = np.zeros((w.size, n + n_perf, n + n_perf), complex)
    Z[:, : N.shape[1], : N.shape[2]] = N
    if unc == "full":
        rs = sigma_max_batch(N[:, :n, :n])
        nb, it = np.array([n, n_perf]), np.array([2, 2])
    else:
        nb_rs, it_rs = np.ones(n, int), 2 * np.ones(n, int)
        rs = np.array([_mu_upper(N[k, :n, :n], nb_rs, it_rs) for k in range(w.size)])
        nb = np.concatenate([np.ones(n, int), [n_perf]])
        it = 2 * np.ones(n + 1, int)
    rp = np.array([_mu_upper(Z[k], nb, it) for k in range(w.size)])
    ks, kp = int(np.argmax(rs)), int(np.argmax(rp))
    return MuResult(
        omega=w,
        rs=rs,
        rp=rp,
        rs_peak=float(rs[ks]),
        rp_peak=float(rp[kp]),
        rs_peak_omega=float(w[ks]),
        rp_peak_omega=float(w[kp]),
        uncertainty=unc,
    )


@dataclass(frozen=True, eq=False)
class WorstCaseResult:
    """Result of :func:`worst_case_pole`.

    Attributes
    ----------
    p : ndarray
        Parameter vector with the largest closed-loop pole real part found.
    max_real_pole : float
        That real part (``>= 0`` means an unstable closed loop inside the box).
    p0 : ndarray
        Start point.
    start_max_real_pole : float
        Real part at the start point.
    n_evaluations : int
        Plant evaluations.
    success : bool
        Optimizer's convergence flag.
    message : str
        Optimizer's message.
    """

    p: Array
    max_real_pole: float
    p0: Array
    start_max_real_pole: float
    n_evaluations: int
    success: bool
    message: str


def worst_case_pole(
    vertex_plant: Callable[[Array], control.StateSpace],
    K: Any,
    structure: str,
    p0: Sequence[float],
    bounds: Sequence[tuple[float, float]],
    *,
    maxfev: int = 300,
    xatol: float = 1e-4,
    fatol: float = 1e-6,
) -> WorstCaseResult:
    """Maximise the largest closed-loop pole real part over a parameter box (local search).

    Parameters
    ----------
    vertex_plant : callable
        ``p -> G(p)``, the ``n x n`` linearization from ``y_r`` to ``q`` at parameters ``p``.
    K : SynthesisResult, control.StateSpace or None
        Compensator (``None``: computed torque alone).
    structure : {"prefilter", "two-dof"}
        Compensator structure.
    p0 : sequence of float
        Start point (inside the box).
    bounds : sequence of (low, high)
        Parameter box.
    maxfev : int, optional
        Largest number of plant evaluations (bounded Nelder–Mead).
    xatol, fatol : float, optional
        Nelder–Mead stopping tolerances on the parameters and on the real part.

    Returns
    -------
    WorstCaseResult
        Worst point found and its real part (a local maximum: a lower bound of the true worst).
    """
    x0 = np.asarray(p0, float)
    bnds = [(float(lo), float(hi)) for lo, hi in bounds]
    if x0.ndim != 1 or len(bnds) != x0.size or any(lo > hi for lo, hi in bnds):
        raise ParameterError("p0 must be a vector and bounds one (low <= high) pair per entry")
    if np.any(x0 < [b[0] for b in bnds]) or np.any(x0 > [b[1] for b in bnds]):
        raise ParameterError("the start point p0 lies outside the bounds")
    count = [0]

    def f(p: Array) -> float:
        count[0] += 1
        poles = closed_loop_poles(K, vertex_plant(np.asarray(p, float)), structure)
        return -float(poles.real.max())

    f0 = f(x0)
    res = scipy.optimize.minimize(
        f,
        x0,
        method="Nelder-Mead",
        bounds=bnds,
        options={"maxfev": maxfev, "xatol": xatol, "fatol": fatol},
    )
    best_x, best_f = (np.asarray(res.x, float), float(res.fun)) if res.fun < f0 else (x0, f0)
    return WorstCaseResult(
        p=best_x,
        max_real_pole=-best_f,
        p0=x0,
        start_max_real_pole=-f0,
        n_evaluations=count[0],
        success=bool(res.success),
        message=str(res.message),
    )
