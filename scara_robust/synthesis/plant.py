"""The augmented (generalized) plant of the H-infinity problem, per joint or MIMO.

Augmented plant (``docs/paper.md`` section 3, item 6)::

    zΔ = W1 G0 u,  y = G0 u + W2 wΔ,  ze = We (M r − y),  zu = Wu u,
    measurements: r (prefilter) or [r; y] (two-dof),  control u = y_r,
    minimise ‖[zΔ; ze; zu] / [wΔ; r]‖∞.

With a disturbance path ``Dy`` the performance inputs gain ``wdist``:
``y = G0 u + W2 wΔ + Dy wdist``.

With a torque channel (:class:`TorqueChannel`, ``docs/robust_design.md``) the plant gains the
input ``wt`` and the output ``zt`` of a perturbation at the torque input of the nominal
computed-torque loop of every joint (``q'' = a + wt``, ``a = lambda0 (u - q) - lambda1 q'``):
``y += wt / (s^2 + lambda1 s + lambda0)`` and ``zt = alpha (a + wt / 2)``, so that the closed
loop ``wt → zt`` is ``alpha (S_i - 1/2)`` with ``S_i`` the sensitivity at the torque input and
``‖alpha (S_i - 1/2)‖∞ <= 1`` is the balanced disk margin ``>= alpha`` of that loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from ..errors import ParameterError, SynthesisError
from ..model.ctc import TorqueJacobians, TrackingGains
from ..model.structure import check_structure
from .hinf import (
    Array,
    Matrices,
)
from .weights import PerformanceWeights, _as_siso_tf, _check_stable, _is_biproper

__all__ = ["TorqueChannel", "build_augmented_plant", "build_augmented_plant_mimo"]


@dataclass(frozen=True, eq=False)
class TorqueChannel:
    """The torque-input perturbation channel of the nominal computed-torque loop.

    Computed torque on the nominal model, ``tau = J_yr y_r + J_q q + J_qd q'``, turns the
    nominal arm (``M̂ q'' + F̂ q' + K̂ q = tau``) into ``q'' + lambda1 q' + lambda0 q = lambda0
    y_r`` per joint, with ``J_yr = M̂ lambda0``, ``J_q = K̂ − M̂ lambda0``, ``J_qd = F̂ − M̂
    lambda1``. A perturbation ``w`` at the torque input (``tau → tau + w``) reaches the joints
    through ``Lt = diag(1 / (s^2 + lambda1 s + lambda0)) lambda0 J_yr⁻¹``. The channel output
    ``zt = alpha (tau + w / 2)`` makes the closed loop ``w → zt`` equal to ``alpha (S_i − I/2)``
    with ``S_i = (I + L_i)⁻¹`` the sensitivity at the torque input: its norm is at most 1 (its
    diagonally scaled norm, for independent channels) exactly when the balanced disk margin
    (skew 0) of the loop broken at the torque is at least ``alpha`` (Seiler, Packard and
    Gahinet 2020: ``α = 1 / ‖S − I/2‖∞`` for one loop, ``1 / μ(S − I/2)`` for all at once).

    Attributes
    ----------
    lambda0 : sequence of float
        Position gain per joint [1/s^2].
    lambda1 : sequence of float
        Velocity gain per joint [1/s].
    alpha : float
        Disk margin the channel normalizes to (``0 < alpha < 2``).
    jacobians : (J_q, J_qd, J_yr), optional
        The computed-torque Jacobians on the nominal model [N m per rad, per rad/s, per rad]
        (:meth:`~scara_robust.model.ctc.ComputedTorque.jacobians`), ``n x n`` each. Default:
        unit inertia and no friction (``J_yr = lambda0``, ``J_q = −lambda0``, ``J_qd =
        −lambda1``), the loop ``L = (lambda0 (1 − K_q) + lambda1 s) / s^2`` of every joint.
        With the Jacobians, friction compensation (``J_qd ≠ −M̂ lambda1``) and the inertia
        coupling are in the channel exactly.
    """

    lambda0: Any
    lambda1: Any
    alpha: float = 0.4
    jacobians: Any = None

    def __post_init__(self) -> None:
        l0 = np.atleast_1d(np.asarray(self.lambda0, float))
        l1 = np.atleast_1d(np.asarray(self.lambda1, float))
        if l0.ndim != 1 or l0.shape != l1.shape or not (np.all(l0 > 0) and np.all(l1 > 0)):
            raise ParameterError(
                "TorqueChannel needs one lambda0 > 0 and one lambda1 > 0 per joint (the "
                f"tracking gains), got lambda0={l0.tolist()}, lambda1={l1.tolist()}"
            )
        if not (np.isfinite(self.alpha) and 0.0 < self.alpha < 2.0):
            raise ParameterError(
                f"the torque disk margin alpha must be in (0, 2), got {self.alpha}; a balanced "
                "disk margin of 2 is an infinite gain margin and cannot be asked for"
            )
        n = l0.size
        jac: tuple[Array, ...]
        if self.jacobians is None:
            jac = (-np.diag(l0), -np.diag(l1), np.diag(l0))
        else:
            jac = tuple(np.atleast_2d(np.asarray(x, float)) for x in self.jacobians)
            if len(jac) != 3 or any(x.shape != (n, n) or not np.all(np.isfinite(x)) for x in jac):
                raise ParameterError(
                    f"TorqueChannel.jacobians must be three finite {n}x{n} matrices "
                    "(J_q, J_qd, J_yr)"
                )
            if np.linalg.cond(jac[2]) > 1e12:
                raise ParameterError("the torque Jacobian J_yr of the torque channel is singular")
        object.__setattr__(self, "lambda0", l0)
        object.__setattr__(self, "lambda1", l1)
        object.__setattr__(self, "jacobians", jac)

    @classmethod
    def from_jacobians(
        cls, gains: TrackingGains, jacobians: TorqueJacobians, alpha: float = 0.4
    ) -> TorqueChannel:
        """The channel of computed torque with ``gains`` linearized as ``jacobians``
        (:meth:`~scara_robust.model.ctc.ComputedTorque.jacobians` at the operating point)."""
        return cls(
            gains.lambda0, gains.lambda1, alpha, (jacobians.dq, jacobians.dqd, jacobians.dyr)
        )

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.lambda0.size)

    @property
    def coupled(self) -> bool:
        """Whether the Jacobians couple the joints (then only the MIMO problem is exact)."""
        return any(np.count_nonzero(x - np.diag(np.diag(x))) for x in self.jacobians)

    def joint(self, j: int) -> TorqueChannel:
        """The channel of joint ``j`` alone (the diagonal entries of the Jacobians)."""
        jq, jqd, jyr = (x[j : j + 1, j : j + 1] for x in self.jacobians)
        return TorqueChannel(
            self.lambda0[j : j + 1], self.lambda1[j : j + 1], self.alpha, (jq, jqd, jyr)
        )

    def check_nominal(self, G0: control.StateSpace, *, rtol: float = 1e-6) -> None:
        """Raise unless ``G0 = diag(lambda0 / (s^2 + lambda1 s + lambda0))`` (the premise)."""
        n = self.n_joints
        if G0.ninputs != n or G0.noutputs != n:
            raise ParameterError(
                f"the torque channel has {n} joints but G0 is {G0.noutputs}x{G0.ninputs}"
            )
        for wk in (0.0, 0.3, 1.0, 3.0, 10.0):
            s = 1j * wk
            want = np.diag(self.lambda0 / (s * s + self.lambda1 * s + self.lambda0))
            got = np.asarray(G0(s), complex).reshape(n, n)
            if not np.allclose(got, want, rtol=rtol, atol=rtol):
                raise ParameterError(
                    "G0 is not the nominal computed-torque loop lambda0 / (s^2 + lambda1 s + "
                    f"lambda0) of the torque channel's gains (at omega = {wk} rad/s G0 is "
                    f"{np.diag(got)} instead of {np.diag(want)}); pass the tracking gains G0 "
                    "was built from"
                )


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


def _torque_block(torque: TorqueChannel) -> control.StateSpace:
    """``wt → q``: ``1 / (s^2 + lambda1 s + lambda0)`` per joint, states ``[q; q']`` per joint."""
    blocks = []
    for l0, l1 in zip(torque.lambda0, torque.lambda1, strict=True):
        blocks.append(control.ss([[0.0, 1.0], [-l0, -l1]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]))
    return _blockdiag(blocks)


def _augmented_matrices(
    systems: Sequence[control.StateSpace], structure: str, torque: TorqueChannel | None = None
) -> Matrices:
    """Matrices of the augmented plant from (G0, W1, W2, M, We, Wu[, Dy]), all n x n or 1 x 1.

    With the optional seventh block ``Dy`` a disturbance input ``wdist`` is added after ``r``:
    ``y = G0 u + W2 wΔ + Dy wdist``. With ``torque`` the input ``wt`` (after the performance
    inputs, before ``u``) and the output ``zt`` (after ``zu``) of :class:`TorqueChannel` are
    added; ``G0`` must then be strictly proper (it is ``lambda0 / (s^2 + lambda1 s + lambda0)``).
    """
    has_dist = len(systems) == 7
    if torque is not None:
        systems = [*systems, _torque_block(torque)]
    mats = [_ss_arrays(s) for s in systems]
    ns = [m[0].shape[0] for m in mats]
    off = np.concatenate([[0], np.cumsum(ns)]).astype(int)
    N = int(off[-1])
    n = systems[0].ninputs
    n_perf = 3 if has_dist else 2  # wΔ, r (, wdist)
    n_in = (n_perf + (1 if torque is not None else 0) + 1) * n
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

    wd, r, u = inp(0), inp(1), inp(n_in // n - 1)
    y0 = feed(0, u)  # G0 u
    zd = feed(1, y0)  # W1 G0 u
    y = add(y0, feed(2, wd))  # G0 u + W2 wΔ
    if has_dist:
        y = add(y, feed(6, inp(2)))  # + Dy wdist
    zt = None
    if torque is not None:
        wt = inp(n_perf)
        minv = np.diag(torque.lambda0) @ np.linalg.inv(torque.jacobians[2])  # M̂⁻¹
        vt = (minv @ wt[0], minv @ wt[1])  # what drives the Lt block
        y = add(y, feed(len(systems) - 1, vt))  # + Lt M̂⁻¹ wt
        zt = _torque_output(torque, mats[0], sel(0), mats[-1], sel(len(systems) - 1), u, vt)
        zt = (zt[0], zt[1] + 0.5 * torque.alpha * wt[1])
    e = add(feed(3, r), y, -1.0)  # M r - y
    ze = feed(4, e)  # We (M r - y)
    zu = feed(5, u)  # Wu u
    outs = [zd, ze, zu] + ([] if zt is None else [zt]) + [r]
    outs += [y] if structure == "two-dof" else []
    C = np.vstack([o[0] for o in outs])
    D = np.vstack([o[1] for o in outs])
    return A, B, C, D


def _torque_output(
    torque: TorqueChannel,
    g0: Matrices,
    sel_g0: Array,
    lt: Matrices,
    sel_lt: Array,
    u: tuple[Array, Array],
    vt: tuple[Array, Array],
) -> tuple[Array, Array]:
    """``alpha tau`` with ``tau = J_yr u + J_q q_nom + J_qd s q_nom`` (the caller adds ``wt/2``).

    ``q_nom = G0 u + Lt vt`` is the nominal joint without the cover and disturbance terms
    (``vt = M̂⁻¹ wt`` drives the ``Lt`` block), and ``s q_nom`` is taken from the realizations:
    ``d/dt (c x) = c a x + c b v`` for a strictly proper block driven by ``v``.
    """
    a0, b0, c0, d0 = g0
    if np.any(d0 != 0.0):
        raise ParameterError("the torque channel needs a strictly proper G0 (no feedthrough)")
    jq, jqd, jyr = torque.jacobians
    at, bt, ct, _ = lt
    q_x = c0 @ sel_g0 + ct @ sel_lt
    dq_x = c0 @ a0 @ sel_g0 + ct @ at @ sel_lt + c0 @ b0 @ u[0] + ct @ bt @ vt[0]
    dq_u = c0 @ b0 @ u[1] + ct @ bt @ vt[1]
    zx = jq @ q_x + jqd @ dq_x + jyr @ u[0]
    zu = jyr @ u[1] + jqd @ dq_u
    return torque.alpha * zx, torque.alpha * zu


def _signal_names(
    n: int, structure: str, disturbance: bool = False, torque: bool = False
) -> tuple[list[str], list[str]]:
    def idx(base: str) -> list[str]:
        return [base] if n == 1 else [f"{base}{i + 1}" for i in range(n)]

    inputs = idx("wd") + idx("r") + (idx("wdist") if disturbance else [])
    inputs += (idx("wt") if torque else []) + idx("u")
    outputs = idx("zd") + idx("ze") + idx("zu") + (idx("zt") if torque else []) + idx("r_meas")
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
    (:func:`build_augmented_plant_mimo` with ``torque=`` adds the torque channel.)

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
    return _augmented_plant(G0, W1, W2, M, We, Wu, structure, Dy)


def _augmented_plant(
    G0: Any,
    W1: Any,
    W2: Any,
    M: Any,
    We: Any,
    Wu: Any,
    structure: str = "two-dof",
    Dy: Any = None,
    torque: TorqueChannel | None = None,
) -> control.StateSpace:
    """:func:`build_augmented_plant`, optionally with the torque-input channel.

    ``torque`` adds ``wt → zt`` (input before ``u``, output after ``zu``); ``G0`` must then be
    the channel's ``lambda0 / (s^2 + lambda1 s + lambda0)``. Inputs
    ``[wΔ; r (; wdist) (; wt); u]``, outputs ``[zΔ; ze; zu (; zt); r_meas (; y)]``.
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
    if torque is not None:
        torque.check_nominal(systems[0])
    A, B, C, D = _augmented_matrices(systems, structure, torque)
    inputs, outputs = _signal_names(n, structure, Dy is not None, torque is not None)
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


def blockdiag_arrays(systems: Sequence[control.StateSpace]) -> Matrices:
    """``(A, B, C, D)`` of the block-diagonal stack of ``systems`` (inputs and outputs in turn)."""
    mats = [_ss_arrays(s) for s in systems]
    A, B, C, D = (scipy.linalg.block_diag(*[m[k] for m in mats]) for k in range(4))
    return A, B, C, D


def _blockdiag(systems: Sequence[control.StateSpace]) -> control.StateSpace:
    return control.ss(*blockdiag_arrays(systems))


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
    torque: TorqueChannel | None = None,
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
    torque : TorqueChannel, optional
        The torque-input channel of every joint (:class:`TorqueChannel`; input ``wt`` before
        ``u``, output ``zt`` after ``zu``).

    Returns
    -------
    control.StateSpace
        Inputs ``[wd1..wdn, r1..rn, (wdist1..n,) (wt1..n,) u1..un]``, outputs ``[zd1..n,
        ze1..n, zu1..n, (zt1..n,) r_meas1..n (, y1..yn)]``.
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
    if torque is not None:
        torque.check_nominal(systems[0])
    A, B, C, D = _augmented_matrices(systems, structure, torque)
    inputs, outputs = _signal_names(n, structure, disturbance is not None, torque is not None)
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
