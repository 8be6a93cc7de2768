"""Disk and delay margins of the computed-torque loop, broken at the torque or at the sensors.

The linearized closed loop of :mod:`scara_robust.lti.linearize` hides the physical torque: it
maps ``y_r`` to ``q``. :class:`TorqueLoop` opens it again at the torque ``tau`` of the true plant,

    x' = A_p x + B_p tau,  x = [q; qd]                                   (plant at a vertex)
    tau = J_q q + J_qd qd + J_yr y_r,  y_r = K_r r + K_q(s) q            (controller)

with ``J_*`` the Jacobians of the computed-torque law on the nominal model
(:meth:`~scara_robust.model.ctc.ComputedTorque.jacobians`) and ``K_q`` the feedback part of the
compensator (zero for the prefilter). The plant is recovered exactly from the closed-loop
matrices: ``Minv = B2 J_yr⁻¹``, ``A21_p = A21 − Minv J_q``, ``A22_p = A22 − Minv J_qd``.

Two loop-break points, negative-feedback return ratios:

* torque input: ``L_i = −C_fb P`` (``n × n``), ``C_fb = [J_q + J_yr K_q, J_qd]``;
* measurement: the joint positions, the velocity being the derivative of the same measured
  position, so a sensor gain on ``q_k`` scales ``qd_k`` too: ``L_o = −P_q C_eff`` with
  ``C_eff(s) = J_q + J_yr K_q(s) + s J_qd``.

Balanced disk margins (skew ``σ = 0``, Seiler, Packard and Gahinet 2020): with
``S = (I + L)⁻¹`` a channel alone (the others closed) tolerates every gain in the disk
``f = (1 + δ/2)/(1 − δ/2)``, ``|δ| < α_k``, ``α_k = 1 / max_ω |S_kk − 1/2|``; all channels at once
(independent ``δ_k``) tolerate ``|δ_k| < α``, ``α = 1 / max_ω μ(S − I/2)`` for a diagonal complex
structure. The μ upper bound is SLICOT ``ab13md``, re-verified as ``σ̄(D M D⁻¹)`` with its
scalings; the lower bound comes from a diagonal unitary ``U`` maximizing ``ρ(M U)``, which gives
a destabilizing perturbation ``δ = U / λ`` that is checked (``I + L F`` singular at that
frequency). So the multiloop margin is a bracket ``[α_lower, α_upper]``: every perturbation
inside ``α_lower`` is tolerated (on the frequency grid with refinement at the peaks) and one of
size ``α_upper`` destabilizes. A disk margin ``α`` guarantees the gains
``[(2 − α)/(2 + α), (2 + α)/(2 − α)]`` and the phases ``±2 atan(α/2)``.

The refinement at the peaks is a zooming local grid in ``log ω`` (every peak's points in one
batched evaluation per round), not a continuous search; its final spacing is set by
:class:`MarginSettings`. Where the upper bound needs ``ab13md``, the scalings it returned at
other frequencies bound the neighbours first (:func:`mu_upper_grid`), so it is called only where
those bounds do not settle the peak.

:func:`family_margins` screens every vertex on the grid with the Frobenius norm of ``S − I/2``
(an upper bound of μ, computed for all vertices at once from one ``n × n`` solve per vertex and
frequency, solved at the vertices of the family's
:class:`~scara_robust.synthesis.reduction.VertexCover` and assembled for the others), tightens
the bound of the vertices in its way to the balanced ``σ̄``, and brackets
vertices in decreasing order of the bound until the next bound is below the worst lower μ found.
The ``σ̄`` of a vertex is computed lazily, only at the frequencies whose Frobenius bound exceeds
what the decision at hand needs (the next vertex's bound, or the worst lower μ): the same
vertices in the same order as with the ``σ̄`` of every frequency, at a fraction of the points.

The delay margin is the smallest common delay of every torque channel that destabilizes
(``det(I + L_i(jω) e^{−jωτ}) = 0``), from the eigenvalues of ``L_i`` crossing the unit circle,
and per channel from the loop seen by that channel alone.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.optimize
import slycot
from numpy.typing import NDArray

from ..errors import ParameterError
from ..model.ctc import TorqueJacobians
from ..model.structure import Compensator
from ..parallel import limit_blas_threads
from .reduction import VertexCover, decoupled_blocks

__all__ = [
    "DiskMargin",
    "FamilyMargins",
    "LoopMargins",
    "MarginSettings",
    "TorqueLoop",
    "balanced_sigma",
    "delay_margin",
    "disk_gain_margin",
    "disk_margin",
    "disk_phase_margin_deg",
    "family_margins",
    "loop_margins",
    "mu_diagonal_bracket",
    "mu_upper_grid",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def disk_gain_margin(alpha: float) -> tuple[float, float]:
    """Gain interval ``[(2 − α)/(2 + α), (2 + α)/(2 − α)]`` of a balanced disk margin ``α``."""
    a = float(alpha)
    if a >= 2.0:
        return (2.0 - a) / (2.0 + a), float("inf")
    return (2.0 - a) / (2.0 + a), (2.0 + a) / (2.0 - a)


def disk_phase_margin_deg(alpha: float) -> float:
    """Phase margin [deg] ``2 atan(α/2)`` of a balanced disk margin ``α``."""
    return float(np.degrees(2.0 * np.arctan(float(alpha) / 2.0)))


@dataclass(frozen=True, eq=False)
class TorqueLoop:
    """The linearized loop of one plant, opened at the torque input.

    Attributes
    ----------
    A_p, B_p
        The true plant from ``tau`` to ``x = [q; qd]`` (``2n × 2n``, ``2n × n``).
    J_q, J_qd, J_yr
        Computed-torque Jacobians on the nominal model [N m per rad, per rad/s, per rad].
    compensator
        The compensator split by input; only its feedback part ``(A, B_q, C, D_q)`` is in the
        loop.
    """

    A_p: FloatArray
    B_p: FloatArray
    J_q: FloatArray
    J_qd: FloatArray
    J_yr: FloatArray
    compensator: Compensator
    cache: dict[bytes, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def n(self) -> int:
        """Number of joints (torque channels)."""
        return int(self.B_p.shape[1])

    @classmethod
    def from_closed_loop(
        cls,
        A: FloatArray,
        B: FloatArray,
        jacobians: TorqueJacobians,
        compensator: Compensator,
        *,
        cache: dict[bytes, Any] | None = None,
    ) -> TorqueLoop:
        """Open the linearized closed loop ``(A, B)`` (``y_r → [q; qd]``) at the torque.

        Parameters
        ----------
        A, B
            Closed-loop matrices of :func:`~scara_robust.lti.linearize.closed_loop_jacobians`.
        jacobians
            The nominal computed-torque Jacobians at the same operating point.
        compensator
            The compensator (:func:`~scara_robust.model.structure.coerce_compensator`).
        cache
            A dict shared by loops with the same compensator: its frequency response is then
            computed once per grid.

        Raises
        ------
        ParameterError
            Sizes that do not fit, or a singular ``J_yr``.
        """
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        n = B.shape[1]
        if A.shape != (2 * n, 2 * n) or B.shape != (2 * n, n) or jacobians.dyr.shape != (n, n):
            raise ParameterError(
                f"the closed loop must be 2n x 2n with 2n x n input for n = {n} joints and the "
                f"Jacobians n x n; got A {A.shape}, B {B.shape}, J_yr {jacobians.dyr.shape}."
            )
        if compensator.n != n:
            raise ParameterError(f"the compensator has {compensator.n} outputs, the robot {n}.")
        try:
            minv = np.linalg.solve(jacobians.dyr.T, B[n:].T).T
        except np.linalg.LinAlgError as exc:
            raise ParameterError("the torque Jacobian d tau / d y_r is singular.") from exc
        A_p = A.copy()
        A_p[n:, :n] -= minv @ jacobians.dq
        A_p[n:, n:] -= minv @ jacobians.dqd
        B_p = np.vstack([np.zeros((n, n)), minv])
        shared = {} if cache is None else cache
        return cls(A_p, B_p, jacobians.dq, jacobians.dqd, jacobians.dyr, compensator, shared)

    def plant_response(self, omega: FloatArray) -> ComplexArray:
        """``P(jω)`` from ``tau`` to ``[q; qd]``, shape ``(W, 2n, n)``."""
        return _response(self.A_p, self.B_p, None, None, omega)

    def feedback_response(self, omega: FloatArray) -> ComplexArray:
        """``K_q(jω)`` from ``q`` to ``y_r``, shape ``(W, n, n)`` (zero for the prefilter)."""
        c = self.compensator
        n = self.n
        w = np.ascontiguousarray(omega, dtype=float)
        key = w.tobytes()
        if key not in self.cache:
            if c.order == 0 or not np.any(c.B_q):
                self.cache[key] = np.broadcast_to(c.D_q.astype(complex), (w.size, n, n)).copy()
            else:
                if _BLOCKS not in self.cache:
                    self.cache[_BLOCKS] = _blocks(c.A, c.B_q, c.C)
                self.cache[key] = _block_response(self.cache[_BLOCKS], c.D_q, w)
            if len(self.cache) > 64:  # refinement evaluates other points: keep it bounded
                self.cache.pop(next(k for k in self.cache if k != _BLOCKS))
        return self.cache[key]

    def effective_controller(self, omega: FloatArray) -> ComplexArray:
        """``C_eff(jω) = J_q + J_yr K_q(jω) + jω J_qd`` from the measured ``q`` to ``tau``."""
        w = np.asarray(omega, dtype=float)
        Kq = self.feedback_response(w)
        return self.J_q[None] + self.J_yr[None] @ Kq + 1j * w[:, None, None] * self.J_qd[None]

    def input_loop(self, omega: FloatArray) -> ComplexArray:
        """``L_i(jω) = −C_eff P_q`` at the torque input, shape ``(W, n, n)``."""
        n = self.n
        return -self.effective_controller(omega) @ self.plant_response(omega)[:, :n]

    def output_loop(self, omega: FloatArray) -> ComplexArray:
        """``L_o(jω) = −P_q C_eff`` at the position measurement, shape ``(W, n, n)``."""
        n = self.n
        return -self.plant_response(omega)[:, :n] @ self.effective_controller(omega)

    def closed_loop_matrix(self) -> FloatArray:
        """State matrix of the closed loop (plant states, then compensator states)."""
        c, n = self.compensator, self.n
        Kx = np.hstack([self.J_q + self.J_yr @ c.D_q, self.J_qd])
        top = np.hstack([self.A_p + self.B_p @ Kx, self.B_p @ self.J_yr @ c.C])
        bottom = np.hstack([c.B_q @ np.eye(n, 2 * n), c.A])
        return np.vstack([top, bottom])

    def input_loop_statespace(self) -> control.StateSpace:
        """``L_i`` as a ``control.StateSpace`` (input: injected torque, output: −returned)."""
        c, n = self.compensator, self.n
        nx, nk = self.A_p.shape[0], c.order
        A = np.block(
            [[self.A_p, np.zeros((nx, nk))], [c.B_q @ np.eye(n, 2 * n), c.A]],
        )
        B = np.vstack([self.B_p, np.zeros((nk, n))])
        Cx = np.hstack([self.J_q + self.J_yr @ c.D_q, self.J_qd])
        C = -np.hstack([Cx, self.J_yr @ c.C])
        return control.ss(A, B, C, np.zeros((n, n)))

    def output_loop_statespace(self) -> control.StateSpace:
        """``L_o`` as a ``control.StateSpace`` (two copies of the plant carry ``s J_qd``)."""
        c, n = self.compensator, self.n
        nx, nk = self.A_p.shape[0], c.order
        Z = np.zeros
        A = np.block(
            [
                [c.A, Z((nk, nx)), Z((nk, nx))],
                [self.B_p @ self.J_yr @ c.C, self.A_p, Z((nx, nx))],
                [Z((nx, nk)), Z((nx, nx)), self.A_p],
            ]
        )
        B = np.vstack([c.B_q, self.B_p @ (self.J_q + self.J_yr @ c.D_q), self.B_p @ self.J_qd])
        sel_q, sel_qd = np.eye(n, nx), np.eye(n, nx, k=n)
        C = -np.hstack([Z((n, nk)), sel_q, sel_qd])
        return control.ss(A, B, C, np.zeros((n, n)))


def _response(
    A: FloatArray, B: FloatArray, C: FloatArray | None, D: FloatArray | None, omega: FloatArray
) -> ComplexArray:
    """``C (jωI − A)⁻¹ B + D`` for every ``ω`` (``C = I``, ``D = 0`` when omitted)."""
    w = np.asarray(omega, dtype=float)
    nx = A.shape[0]
    M = 1j * w[:, None, None] * np.eye(nx)[None] - A[None]
    X = np.asarray(
        np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size, *B.shape))), complex
    )
    if C is None:
        return X
    out = C[None] @ X
    if D is not None:
        out = out + D[None]
    return np.asarray(out, dtype=complex)


_BLOCKS = b"blocks"  # the cache entry of the compensator's decoupled blocks (never a grid)
Blocks = list[tuple[FloatArray, FloatArray, FloatArray, NDArray[np.intp], NDArray[np.intp]]]


def _blocks(A: FloatArray, B: FloatArray, C: FloatArray) -> Blocks:
    """``(A_b, B_b, C_b, inputs, outputs)`` of each decoupled block of ``(A, B, C)`` with states
    (:func:`~scara_robust.synthesis.reduction.decoupled_blocks`)."""
    out: Blocks = []
    for st, ins, outs in decoupled_blocks(A, B, C, np.zeros((C.shape[0], B.shape[1]))):
        if st.size:
            out.append((A[np.ix_(st, st)], B[np.ix_(st, ins)], C[np.ix_(outs, st)], ins, outs))
    return out


def _block_response(blocks: Blocks, D: FloatArray, omega: FloatArray) -> ComplexArray:
    """``C (jωI − A)⁻¹ B + D`` summed over the decoupled blocks of ``(A, B, C)``: a per-joint
    compensator's resolvent is block diagonal, so each block is solved alone."""
    w = np.asarray(omega, dtype=float)
    out = np.broadcast_to(D.astype(complex), (w.size, *D.shape)).copy()
    for a, b, c, ins, outs in blocks:
        out[:, outs[:, None], ins[None, :]] += _response(a, b, c, None, w)
    return out


@dataclass(frozen=True)
class MarginSettings:
    """Knobs of the margin analysis.

    Attributes
    ----------
    omega
        Frequency grid [rad/s] (default 400 points from 1e-3 to 1e4 rad/s); the largest peaks
        are refined between grid points.
    refine_peaks
        How many local maxima of the grid are refined (a zooming local grid in ``log ω``).
    refine_points, refine_rounds
        Points per zoom round and rounds of that refinement: the final spacing is
        ``(2 / (refine_points − 1))**refine_rounds`` of the grid step (``2.4e-4`` with the
        defaults, ``4e-6`` decades on the default grid; the bounded scalar search it replaces
        stopped at ``1e-6`` decades).
    tight
        The μ lower bound's phase search stops once it is within this fraction of the upper
        bound (the bracket is then closed; the first start, from the upper bound's singular
        vectors, usually gets there).
    lower_starts
        Random starts of the phase search of the μ lower bound (plus the power-iteration-like
        start from the eigenvector of ``M``).
    seed
        Seed of those starts.
    max_candidates
        Vertices bracketed in full by :func:`family_margins` at most (screened by ``σ̄``).
    residual_tol
        The destabilizing perturbation must make ``σ_min(I + L F) ≤ residual_tol max(1, σ̄(L F))``.
    """

    omega: FloatArray | None = None
    refine_peaks: int = 3
    lower_starts: int = 3
    seed: int = 0
    max_candidates: int = 12
    residual_tol: float = 1e-6
    refine_points: int = 9
    refine_rounds: int = 6
    tight: float = 1e-6

    @property
    def grid(self) -> FloatArray:
        """The frequency grid [rad/s]."""
        if self.omega is None:
            return np.geomspace(1e-3, 1e4, 400)
        w = np.asarray(self.omega, dtype=float)
        if w.ndim != 1 or w.size < 3 or np.any(~np.isfinite(w)) or np.any(w <= 0):
            raise ParameterError("omega must be a 1-D grid of at least 3 positive frequencies.")
        return np.sort(w)


def _mu_upper(M: ComplexArray) -> float:
    """Upper bound of complex diagonal μ: ``ab13md``'s scalings, re-verified as ``σ̄(D M D⁻¹)``."""
    return _mu_upper_scaled(M)[0]


def _mu_upper_scaled(M: ComplexArray) -> tuple[float, FloatArray | None]:
    """:func:`_mu_upper` and ``ab13md``'s scaling ``d`` (``None`` when it was not usable)."""
    n = M.shape[0]
    sig = float(np.linalg.norm(M, 2))
    if n == 1:
        return float(abs(M[0, 0])), None
    try:
        _, d, _, _ = slycot.ab13md(np.asarray(M, complex), np.ones(n, int), 2 * np.ones(n, int))
    except Exception:  # slycot's arithmetic errors: fall back to the unstructured bound
        return sig, None
    d = np.asarray(d, dtype=float)
    if d.shape != (n,) or not np.all(np.isfinite(d)) or np.any(d <= 0):
        return sig, None
    return min(sig, float(np.linalg.norm((d[:, None] * M) / d[None, :], 2))), d


def balanced_sigma(M: ComplexArray, iterations: int = 25) -> FloatArray:
    """``σ̄(D M D⁻¹)`` with ``D`` from Osborne's balancing of ``|M|``, for a batch ``(..., n, n)``.

    Any positive diagonal ``D`` gives an upper bound of complex diagonal μ; Osborne's ``D``
    (rows and columns of equal norm) is a cheap one, usually close to the optimum.
    """
    M = np.asarray(M)
    n = M.shape[-1]
    A2 = np.abs(M) ** 2 * (1.0 - np.eye(n))
    A2T = np.swapaxes(A2, -1, -2)
    e = np.ones((*M.shape[:-2], n, 1))  # e = d**2
    for _ in range(iterations):
        rows = e * (A2 @ (1.0 / e))
        cols = (A2T @ e) / e
        ok = (rows > 0) & (cols > 0)
        e = e * np.sqrt(np.where(ok, cols, 1.0) / np.where(ok, rows, 1.0))
        e = e / e[..., :1, :]
    d = np.sqrt(e)
    scaled = d * M / np.swapaxes(d, -1, -2)
    return _sigma_max(scaled)


def _sigma_max(M: ComplexArray) -> FloatArray:
    """Largest singular value of every matrix of a batch (eigenvalues of ``Mᴴ M``)."""
    G = np.swapaxes(M, -1, -2).conj() @ M
    out: FloatArray = np.sqrt(np.maximum(np.linalg.eigvalsh(G)[..., -1], 0.0))
    return out


def mu_upper_grid(M: ComplexArray, scalings: list[FloatArray] | None = None) -> FloatArray:
    """Upper bounds of complex diagonal μ of every ``M[k]``; at their maximum, ``ab13md``'s.

    Balanced ``σ̄`` everywhere, tightened by ``σ̄(D M D⁻¹)`` with every ``ab13md`` scaling found
    (any positive diagonal ``D`` bounds μ; a scaling found at one frequency is close to the
    best one at its neighbours); ``ab13md`` (re-verified) at the largest bound not yet checked
    until no unchecked bound exceeds the largest checked one. So the peak is the peak of an
    ``ab13md`` sweep of the whole grid (or below it where another scaling does better) at a
    fraction of the calls. ``scalings`` (updated in place) carries them between calls.
    """
    M = np.asarray(M)
    ub = balanced_sigma(M)
    found: list[FloatArray] = [] if scalings is None else scalings
    for d in found:
        ub = np.minimum(ub, _scaled_sigma(M, d))
    checked = np.zeros(ub.shape, dtype=bool)
    best = 0.0
    while not checked.all():
        k = int(np.argmax(np.where(checked, -np.inf, ub)))
        if ub[k] <= best:
            break
        val, dk = _mu_upper_scaled(M[k])
        ub[k] = min(ub[k], val)
        checked[k] = True
        best = max(best, float(ub[k]))
        if dk is not None:
            found.append(dk)
            ub = np.minimum(ub, np.where(checked, ub, _scaled_sigma(M, dk)))
    return ub


def _scaled_sigma(M: ComplexArray, d: FloatArray) -> FloatArray:
    """``σ̄(D M D⁻¹)`` of every matrix of a batch ``(..., n, n)``, ``D = diag(d)``."""
    return _sigma_max(d[:, None] * M / d[None, :])


def _mu_lower(
    M: ComplexArray,
    starts: int,
    rng: np.random.Generator,
    upper: float = np.inf,
    scaling: FloatArray | None = None,
    tight: float = 0.0,
) -> tuple[float, ComplexArray]:
    """``max ρ(M U)`` over diagonal unitary ``U``; returns it and the best ``U``'s diagonal.

    The first start comes from the singular vectors of ``D M D⁻¹`` at the upper bound's scaling
    (``D M D⁻¹ v = σ̄ u`` gives ``M Δ x = x`` for ``Δ = diag(v/u) / σ̄``, of size ``1/σ̄`` when
    ``|u| = |v|``, which holds at the optimal scaling of a simple ``σ̄``). When a start reaches
    ``(1 − tight) upper`` the bracket is closed and the phase search stops there.
    """
    n = M.shape[0]
    if n == 1:
        return float(abs(M[0, 0])), np.ones(1, complex)

    def rho(theta: FloatArray) -> float:
        u = np.exp(1j * np.concatenate([[0.0], theta]))
        return float(np.max(np.abs(np.linalg.eigvals(M * u[None, :]))))

    w, V = np.linalg.eig(M)
    k = int(np.argmax(np.abs(w)))
    # a start aligned with the dominant eigenvector: U = phase of (v* / (M v)) (power step)
    v = V[:, k]
    mv = M @ v
    first = np.angle(np.where(np.abs(mv) > 0, v / np.where(mv == 0, 1, mv), 1.0))
    x0s = [first[1:] - first[0], np.zeros(n - 1)]
    if scaling is not None:
        Us, _, Vh = np.linalg.svd(scaling[:, None] * M / scaling[None, :])
        ph = np.angle(Vh[0].conj() / np.where(Us[:, 0] == 0, 1, Us[:, 0]))
        x0s.insert(0, ph[1:] - ph[0])
    x0s += [rng.uniform(-np.pi, np.pi, n - 1) for _ in range(starts)]
    best_val, best_x = -1.0, np.zeros(n - 1)
    for x0 in x0s:
        val = rho(x0)
        if val < upper * (1.0 - tight):
            res = scipy.optimize.minimize(
                lambda t: -rho(t), x0, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-12}
            )
            val, x0 = float(-res.fun), np.asarray(res.x, float)
        if val > best_val:
            best_val, best_x = float(val), np.asarray(x0, float)
        if best_val >= upper * (1.0 - tight):
            break
    return best_val, np.exp(1j * np.concatenate([[0.0], best_x]))


def mu_diagonal_bracket(
    M: ComplexArray, *, starts: int = 6, seed: int = 0, tight: float = 0.0
) -> tuple[float, float, ComplexArray]:
    """``(lower, upper, delta)`` of μ of ``M`` for a diagonal complex structure.

    ``delta`` (``|δ_k| = 1/lower``) makes ``I − M diag(δ)`` singular: a destabilizing
    perturbation of that size. The phase search of the lower bound stops once it is within
    ``tight`` (relative) of the upper bound (``0``: every start is searched).
    """
    M = np.asarray(M, dtype=complex)
    upper, d = _mu_upper_scaled(M)
    lower, u = _mu_lower(M, starts, np.random.default_rng(seed), upper, d, tight)
    lam = np.linalg.eigvals(M * u[None, :])
    lam_k = lam[int(np.argmax(np.abs(lam)))]
    delta = u / lam_k if abs(lam_k) > 0 else np.zeros_like(u)
    return lower, max(upper, lower), delta


@dataclass(frozen=True, eq=False)
class DiskMargin:
    """Balanced disk margins at one loop-break point.

    Attributes
    ----------
    point
        ``"torque"`` or ``"measurement"``.
    loop_at_a_time
        ``(n,)`` disk margin ``α_k`` of each channel alone (the others closed).
    loop_at_a_time_omega
        ``(n,)`` frequencies where they are attained [rad/s].
    multiloop_lower, multiloop_upper
        The multiloop margin bracket: every simultaneous perturbation with ``|δ_k| <
        multiloop_lower`` is tolerated; the perturbation ``destabilizing_gains`` of size
        ``multiloop_upper`` destabilizes.
    multiloop_omega
        Frequency of the μ peak [rad/s].
    destabilizing_gains
        ``(n,)`` complex channel gains ``f_k`` of that perturbation.
    destabilizing_residual
        ``σ_min(I + L F) / max(1, σ̄(L F))`` at ``multiloop_omega`` (≈ 0: checked).
    omega, mu_upper, mu_lower_peak
        Grid [rad/s] and the μ upper bound of ``S − I/2`` on it (for the figures), and the peak
        lower bound.
    """

    point: str
    loop_at_a_time: FloatArray
    loop_at_a_time_omega: FloatArray
    multiloop_lower: float
    multiloop_upper: float
    multiloop_omega: float
    destabilizing_gains: ComplexArray
    destabilizing_residual: float
    omega: FloatArray
    mu_upper: FloatArray
    loop_at_a_time_curves: FloatArray

    @property
    def gain_margin(self) -> tuple[float, float]:
        """Guaranteed simultaneous gain interval (from ``multiloop_lower``)."""
        return disk_gain_margin(self.multiloop_lower)

    @property
    def phase_margin_deg(self) -> float:
        """Guaranteed simultaneous phase margin [deg] (from ``multiloop_lower``)."""
        return disk_phase_margin_deg(self.multiloop_lower)

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` record."""
        lo, hi = self.gain_margin
        return {
            "loop_at_a_time": {
                "alpha": [float(a) for a in self.loop_at_a_time],
                "gain_margin_db": [
                    float(20 * np.log10(disk_gain_margin(a)[1])) for a in self.loop_at_a_time
                ],
                "phase_margin_deg": [disk_phase_margin_deg(a) for a in self.loop_at_a_time],
                "omega": [float(w) for w in self.loop_at_a_time_omega],
            },
            "multiloop": {
                "alpha": [float(self.multiloop_lower), float(self.multiloop_upper)],
                "gain_margin": [float(lo), float(hi)],
                "gain_margin_db": float(20 * np.log10(hi)) if np.isfinite(hi) else None,
                "phase_margin_deg": self.phase_margin_deg,
                "omega": float(self.multiloop_omega),
                "destabilizing_gain_abs": [float(abs(f)) for f in self.destabilizing_gains],
                "destabilizing_gain_phase_deg": [
                    float(np.degrees(np.angle(f))) for f in self.destabilizing_gains
                ],
            },
        }


@dataclass(frozen=True, eq=False)
class LoopMargins:
    """Disk margins at both break points and delay margins of one plant.

    Attributes
    ----------
    torque, measurement
        :class:`DiskMargin` at the torque input and at the position measurement.
    delay_margin_s
        Smallest common delay of all torque channels that destabilizes [s].
    delay_margin_omega
        Frequency of that crossing [rad/s].
    delay_per_channel_s
        ``(n,)`` delay margin of each torque channel alone [s].
    max_real_pole
        Largest real part of the closed-loop poles [1/s] (the margins assume ``< 0``).
    timings
        Seconds spent.
    """

    torque: DiskMargin
    measurement: DiskMargin
    delay_margin_s: float
    delay_margin_omega: float
    delay_per_channel_s: FloatArray
    max_real_pole: float
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """Whether the nominal closed loop of this plant is stable."""
        return self.max_real_pole < 0

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` record."""
        return {
            "torque": self.torque.to_dict(),
            "measurement": self.measurement.to_dict(),
            "delay_margin_s": _finite_or_none(self.delay_margin_s),
            "delay_margin_omega": _finite_or_none(self.delay_margin_omega),
            "delay_per_channel_s": [_finite_or_none(d) for d in self.delay_per_channel_s],
            "max_real_pole": float(self.max_real_pole),
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _sensitivity(L: ComplexArray) -> ComplexArray:
    n = L.shape[-1]
    return np.asarray(np.linalg.inv(np.eye(n)[None] + L), dtype=complex)


def _refine(
    f: Any, omega: FloatArray, values: FloatArray, settings: MarginSettings
) -> tuple[FloatArray, FloatArray]:
    """Per column of ``values`` ``(W, C)``, the largest value of ``f`` near its
    ``settings.refine_peaks`` largest local maxima on ``omega``: ``(omega, value)``, each ``(C,)``.

    ``f`` maps frequencies ``(m,)`` to values ``(m, C)``. Each peak is bracketed by its two grid
    neighbours and zoomed in ``refine_rounds`` rounds of ``refine_points`` evenly spaced points
    in ``log ω`` (every bracket of every column in one call of ``f`` per round), each round
    keeping one spacing either side of the best point: a local grid search whose final spacing
    is ``(2 / (refine_points − 1))**refine_rounds`` of the grid step. Never below the grid's
    own maximum.
    """
    values = values.reshape(omega.size, -1)
    best_w = omega[np.argmax(values, axis=0)].astype(float)
    best_v = values.max(axis=0).astype(float)
    cols, lo, hi = [], [], []
    for c in range(values.shape[1]):
        v = values[:, c]
        interior = np.flatnonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:])) + 1
        for k in interior[np.argsort(-v[interior])][: settings.refine_peaks]:
            cols.append(c)
            lo.append(np.log10(omega[k - 1]))
            hi.append(np.log10(omega[k + 1]))
    if not cols:
        return best_w, best_v
    col, t_lo, t_hi = np.asarray(cols), np.asarray(lo), np.asarray(hi)
    rows = np.arange(col.size)
    frac = np.linspace(0.0, 1.0, settings.refine_points)
    for _ in range(settings.refine_rounds):
        t = t_lo[:, None] + (t_hi - t_lo)[:, None] * frac[None, :]
        vals = np.asarray(f(10.0 ** t.ravel())).reshape(col.size, frac.size, -1)[rows, :, col]
        j = np.argmax(vals, axis=1)
        t_best, v_best = t[rows, j], vals[rows, j]
        for r in rows:
            if v_best[r] > best_v[col[r]]:
                best_w[col[r]], best_v[col[r]] = 10.0 ** t_best[r], v_best[r]
        step = (t_hi - t_lo) / (frac.size - 1)
        t_lo, t_hi = np.maximum(t_lo, t_best - step), np.minimum(t_hi, t_best + step)
    return best_w, best_v


def _disk(
    loop_fn: Any, point: str, settings: MarginSettings, rng_seed: int, *, per_channel: bool = True
) -> DiskMargin:
    """Disk margins of the return ratio ``loop_fn(omega)`` (loop-at-a-time ones when
    ``per_channel``, else NaN)."""
    w = settings.grid
    S = _sensitivity(loop_fn(w))
    n = S.shape[-1]
    half = 0.5 * np.eye(n)
    M = S - half[None]
    diag = np.abs(np.diagonal(M, axis1=1, axis2=2))  # (W, n)
    lat, lat_w = np.full(n, np.nan), np.full(n, np.nan)
    if per_channel:

        def channels(x: FloatArray) -> FloatArray:
            return np.abs(np.diagonal(_sensitivity(loop_fn(x)), axis1=1, axis2=2) - 0.5)

        lat_w, peaks = _refine(channels, w, diag, settings)
        lat = 1.0 / peaks
    scalings: list[FloatArray] = []
    ub = mu_upper_grid(M, scalings)

    def mu_at(x: FloatArray) -> FloatArray:
        return mu_upper_grid(_sensitivity(loop_fn(x)) - half[None], scalings)[:, None]

    w_pk, ub_pk = _refine(mu_at, w, ub, settings)
    w_peak, ub_peak = float(w_pk[0]), float(ub_pk[0])
    M_peak = _sensitivity(loop_fn(np.array([w_peak])))[0] - half
    lower, _, delta = mu_diagonal_bracket(
        M_peak, starts=settings.lower_starts, seed=rng_seed, tight=settings.tight
    )
    # the destabilizing perturbation, checked on the loop itself: I + L F singular
    F = (1.0 + delta / 2.0) / (1.0 - delta / 2.0)
    Lp = loop_fn(np.array([w_peak]))[0]
    LF = Lp * F[None, :]
    sv = np.linalg.svd(np.eye(n) + LF, compute_uv=False)
    residual = float(sv[-1] / max(1.0, float(np.linalg.norm(LF, 2))))
    if residual > settings.residual_tol or lower <= 0:
        lower, F = 0.0, np.full(n, np.nan + 0j)  # no checked destabilizing point: no upper α
    return DiskMargin(
        point=point,
        loop_at_a_time=lat,
        loop_at_a_time_omega=lat_w,
        multiloop_lower=1.0 / max(ub_peak, lower),
        multiloop_upper=1.0 / lower if lower > 0 else float("inf"),
        multiloop_omega=w_peak,
        destabilizing_gains=F,
        destabilizing_residual=residual,
        omega=w,
        mu_upper=ub,
        loop_at_a_time_curves=diag,
    )


def _unit_crossings(mag: FloatArray, omega: FloatArray) -> list[tuple[int, int]]:
    """``(grid index, rank)`` where the ``rank``-th smallest eigenvalue magnitude crosses 1."""
    s = np.sort(mag, axis=1) - 1.0
    out = []
    for r in range(s.shape[1]):
        idx = np.flatnonzero(np.sign(s[:-1, r]) * np.sign(s[1:, r]) < 0)
        out += [(int(i), r) for i in idx]
    return out


def _delay_of(lam: complex, w: float) -> float:
    """Delay that rotates the unit-modulus eigenvalue ``lam`` at ``w`` onto ``−1`` [s]."""
    phase = float(np.mod(np.angle(lam) - np.pi, 2.0 * np.pi))  # e^{−jωτ} λ = −1
    return phase / w


def _delay_margin(loop_fn: Any, omega: FloatArray) -> tuple[float, float]:
    """Smallest common delay (and its frequency) making ``det(I + L e^{−jωτ})`` vanish."""
    lam = np.linalg.eigvals(loop_fn(omega))
    mag = np.abs(lam)
    best, best_w = float("inf"), float("nan")
    for i, r in _unit_crossings(mag, omega):

        def g(t: float, r: int = r) -> float:
            m = np.sort(np.abs(np.linalg.eigvals(loop_fn(np.array([10.0**t]))[0])))
            return float(m[r] - 1.0)

        t = scipy.optimize.brentq(g, np.log10(omega[i]), np.log10(omega[i + 1]), xtol=1e-12)
        wc = 10.0**t
        ev = np.linalg.eigvals(loop_fn(np.array([wc]))[0])
        lam_c = ev[int(np.argmin(np.abs(np.abs(ev) - 1.0)))]
        tau = _delay_of(lam_c, wc)
        if tau < best:
            best, best_w = tau, wc
    return best, best_w


def _channel_delays(loop_fn: Any, omega: FloatArray) -> FloatArray:
    """Delay margin of each channel alone: the loop it sees is ``l_k = 1/S_kk − 1``."""
    S = _sensitivity(loop_fn(omega))
    n = S.shape[-1]
    out = np.full(n, np.inf)
    for k in range(n):

        def lk(w: FloatArray, k: int = k) -> ComplexArray:
            s = (S if w is omega else _sensitivity(loop_fn(w)))[:, k, k]  # the grid's once
            res: ComplexArray = (1.0 / s - 1.0)[:, None, None]
            return res

        out[k] = _delay_margin(lk, omega)[0]
    return out


def _loop_function(L: Any) -> Any:
    """``omega -> L(jω)`` of shape ``(W, n, n)`` for a square LTI or such a callable."""
    if callable(L) and not isinstance(L, control.LTI):
        return L
    if not isinstance(L, control.LTI) or L.ninputs != L.noutputs:
        raise ParameterError("L must be a square control.StateSpace/TransferFunction.")
    if not L.isctime():
        raise ParameterError("L must be continuous-time.")
    ss = control.ss(L)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    if A.shape[0] == 0:
        return lambda w: np.broadcast_to(D.astype(complex), (len(w), *D.shape)).copy()
    return lambda w: _response(A, B, C, D, np.asarray(w, dtype=float))


def disk_margin(
    L: Any, settings: MarginSettings | None = None, *, point: str = "loop"
) -> DiskMargin:
    """Balanced disk margins (loop-at-a-time and multiloop bracket) of a return ratio ``L``.

    Parameters
    ----------
    L
        Square continuous-time ``control`` LTI (negative-feedback convention, ``S = (I + L)⁻¹``)
        or a callable ``omega -> L(jω)`` of shape ``(W, n, n)``. The closed loop must be
        stable (not checked here: :func:`loop_margins` checks it for the robot's loop).
    settings
        Grid and search knobs.
    point
        Label stored in the result.
    """
    settings = settings or MarginSettings()
    return _disk(_loop_function(L), point, settings, settings.seed)


def delay_margin(L: Any, settings: MarginSettings | None = None) -> tuple[float, float]:
    """Smallest common delay of every channel that destabilizes ``L`` [s], and its frequency.

    ``inf`` when no eigenvalue of ``L(jω)`` crosses the unit circle on the grid.
    """
    settings = settings or MarginSettings()
    return _delay_margin(_loop_function(L), settings.grid)


def loop_margins(loop: TorqueLoop, settings: MarginSettings | None = None) -> LoopMargins:
    """Disk margins at the torque input and at the measurement, and delay margins, of one plant.

    Parameters
    ----------
    loop
        The loop opened at the torque (:meth:`TorqueLoop.from_closed_loop`).
    settings
        Grid and search knobs (:class:`MarginSettings`).
    """
    return _loop_margins(loop, settings or MarginSettings())


def _on_grid(loop_fn: Any, grid: FloatArray) -> Any:
    """``loop_fn`` with its value on ``grid`` computed once (a loop's disk and delay margins
    all start from it)."""
    at = loop_fn(grid)

    def fn(w: FloatArray) -> ComplexArray:
        w = np.asarray(w, dtype=float)
        out: ComplexArray = at if np.array_equal(w, grid) else loop_fn(w)
        return out

    return fn


def _loop_margins(
    loop: TorqueLoop, settings: MarginSettings, torque: DiskMargin | None = None
) -> LoopMargins:
    """:func:`loop_margins`, with the torque's disk margins when already computed (by the same
    :func:`_disk` call)."""
    t0 = time.perf_counter()
    pole = float(np.linalg.eigvals(loop.closed_loop_matrix()).real.max())
    grid = settings.grid
    input_loop = _on_grid(loop.input_loop, grid)
    if torque is None:
        torque = _disk(input_loop, "torque", settings, settings.seed)
    meas = _disk(loop.output_loop, "measurement", settings, settings.seed + 1)
    t1 = time.perf_counter()
    dm, dm_w = _delay_margin(input_loop, grid)
    per = _channel_delays(input_loop, grid)
    return LoopMargins(
        torque=torque,
        measurement=meas,
        delay_margin_s=dm,
        delay_margin_omega=dm_w,
        delay_per_channel_s=per,
        max_real_pole=pole,
        timings={"disk_s": t1 - t0, "delay_s": time.perf_counter() - t1},
    )


@dataclass(frozen=True, eq=False)
class FamilyMargins:
    """Margins of the nominal plant and of the worst grid vertex.

    Attributes
    ----------
    nominal, worst
        :class:`LoopMargins` of the nominal plant and of the vertex with the smallest
        guaranteed multiloop disk margin at the torque input.
    worst_index
        Index of that vertex in the family (the lowest among margins equal to ``1e-9``).
    worst_params
        Its parameter vector.
    loop_at_a_time_min
        Per break point, ``(n,)`` smallest loop-at-a-time margin of each channel over every
        vertex (exact on the grid).
    bracketed
        Vertices whose multiloop margin was bracketed in full.
    worst_proven
        Whether every vertex not bracketed has an upper bound of μ of ``S − I/2`` (Frobenius
        or balanced ``σ̄``) below the worst lower μ bound found, on the grid (so none of them
        can be worse).
    timings
        Seconds spent.
    """

    nominal: LoopMargins
    worst: LoopMargins
    worst_index: int
    worst_params: FloatArray
    loop_at_a_time_min: dict[str, FloatArray]
    bracketed: int
    worst_proven: bool
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self, param_names: Sequence[str] = ()) -> dict[str, Any]:
        """The ``summary.json`` record (``disk_margins``)."""
        names = list(param_names) or [f"p{k}" for k in range(len(self.worst_params))]
        return {
            "nominal": self.nominal.to_dict(),
            "worst_vertex": {
                **self.worst.to_dict(),
                "index": int(self.worst_index),
                "params": dict(zip(names, map(float, self.worst_params), strict=True)),
                "proven_worst_on_grid": bool(self.worst_proven),
                "bracketed_vertices": int(self.bracketed),
            },
            "loop_at_a_time_min_over_grid": {
                k: [float(a) for a in v] for k, v in self.loop_at_a_time_min.items()
            },
            "skew": 0.0,
        }


def _second_order(loop: TorqueLoop) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """``(A21, A22, Minv)`` when the plant is ``q' = qd``, ``qd' = A21 q + A22 qd + Minv tau``
    exactly (what :meth:`TorqueLoop.from_closed_loop` recovers from a linearization), else
    ``None``."""
    n = loop.n
    A, B = loop.A_p, loop.B_p
    if A.shape != (2 * n, 2 * n) or np.any(A[:n, :n]) or np.any(B[:n]):
        return None
    if not np.array_equal(A[:n, n:], np.eye(n)):
        return None
    return A[n:, :n], A[n:, n:], B[n:]


def _screen_sensitivities(
    loops: Sequence[TorqueLoop], omega: FloatArray, C: ComplexArray
) -> tuple[ComplexArray, ComplexArray]:
    """``S_i − I/2`` at the torque ``(c, W, n, n)`` and ``diag(S_o)`` at the measurement
    ``(c, W, n)`` of a batch of vertices, ``C = C_eff(jω)`` their common controller.

    With ``P_q = D⁻¹ Minv``, ``D(s) = s² I − s A22 − A21`` (a second-order plant) and
    ``Q = D − Minv C``: ``S_i = (I − C D⁻¹ Minv)⁻¹ = I + C X`` and ``S_o = (I − D⁻¹ Minv C)⁻¹
    = I + X C`` with ``X = Q⁻¹ Minv``: one ``n × n`` solve per vertex and frequency. Other
    plants go through the ``2n × 2n`` resolvent and two inverses.
    """
    n = C.shape[-1]
    eye = np.eye(n)
    s = 1j * omega[None, :, None, None]
    parts = [_second_order(lp) for lp in loops]
    if all(p is not None for p in parts):
        A21, A22, Minv = (np.stack([p[k] for p in parts])[:, None] for k in range(3))  # type: ignore[index]
        Q = s * s * eye - s * A22 - A21 - Minv @ C[None]
        X = np.linalg.solve(Q, np.broadcast_to(Minv.astype(complex), Q.shape))
        Mi = np.asarray(C[None] @ X + 0.5 * eye, dtype=complex)
        So = 1.0 + np.sum(X * np.swapaxes(C, -1, -2)[None], axis=-1)
        return Mi, np.asarray(So, dtype=complex)
    nx = loops[0].A_p.shape[0]
    Ap = np.stack([lp.A_p for lp in loops])[:, None]
    Bp = np.stack([lp.B_p for lp in loops])[:, None].astype(complex)
    X = np.linalg.solve(s * np.eye(nx) - Ap, np.broadcast_to(Bp, (len(loops), omega.size, nx, n)))
    Pq = X[..., :n, :]
    Mi = np.asarray(np.linalg.inv(eye + (-C[None] @ Pq)) - 0.5 * eye, dtype=complex)
    So = np.diagonal(np.linalg.inv(eye - Pq @ C[None]), axis1=-2, axis2=-1)
    return Mi, np.asarray(So, dtype=complex)


def _screen(
    loops: Sequence[TorqueLoop], omega: FloatArray, chunk: int = 64
) -> tuple[FloatArray, dict[str, FloatArray], _Assembled]:
    """Per vertex and frequency a cheap upper bound of μ of ``S − I/2`` at the torque (its
    Frobenius norm) ``(V, W)``, the smallest loop-at-a-time margins at both points over every
    vertex, and ``S − I/2`` itself (for :func:`balanced_sigma` where a tighter bound is needed:
    ``[vertices, points]`` gives those matrices); vertices in batches of ``chunk``.

    The sensitivities are solved at the vertices of the loops'
    :class:`~scara_robust.synthesis.reduction.VertexCover` only (the joint groups that neither
    the plants nor the controller couple: every other vertex has the same blocks, bit for
    bit): the smallest margins over them are the family's, and a vertex's matrices are
    assembled from the blocks when they are needed (the Frobenius norms, summed as over the
    vertex's own matrix)."""
    n = loops[0].n
    C = loops[0].effective_controller(omega)  # the same controller for every vertex
    cover = VertexCover.of(
        np.stack([lp.A_p for lp in loops]),
        np.stack([lp.B_p for lp in loops]),
        np.any(C != 0, axis=0),
    )
    at = [loops[int(v)] for v in cover.vertices]
    Mi = np.empty((len(at), omega.size, n, n), dtype=complex)
    So = np.empty((len(at), omega.size, n), dtype=complex)
    for start in range(0, len(at), chunk):
        part = slice(start, min(start + chunk, len(at)))
        Mi[part], So[part] = _screen_sensitivities(at[part], omega, C)
    lat = {
        point: (1.0 / d.max(axis=1)).min(axis=0)
        for point, d in (
            ("torque", np.abs(np.diagonal(Mi, axis1=-2, axis2=-1))),
            ("measurement", np.abs(So - 0.5)),
        )
    }
    squares = Mi.real**2 + Mi.imag**2
    fro = np.zeros((len(loops), omega.size))
    for start in range(0, len(loops), chunk):
        rows = np.arange(start, min(start + chunk, len(loops)))
        fro[rows] = np.sqrt(cover.take(squares, rows).sum(axis=(-1, -2)))
    return fro, lat, _Assembled(cover, Mi)


@dataclass(frozen=True, eq=False)
class _Assembled:
    """Every vertex's ``(W, n, n)`` matrices held as their cover's ``X`` ``(C, W, n, n)``:
    ``[vertices, points]`` assembles the matrices of those (vertex, point) pairs."""

    cover: VertexCover
    X: ComplexArray

    def __getitem__(self, index: tuple[NDArray[np.intp], NDArray[np.intp]]) -> ComplexArray:
        return self.cover.take(self.X, index[0], index[1])


@dataclass(eq=False)
class _Peaks:
    """Upper bounds of each vertex's balanced ``σ̄`` peak of ``S − I/2``, made exact lazily.

    Vertex ``i`` has its ``σ̄`` computed at the grid points whose Frobenius bound exceeds
    ``floor[i]`` (none at first: ``floor`` is the Frobenius peak); ``peak[i]`` is their
    largest ``σ̄``. Every other point has ``σ̄ ≤ fro ≤ floor``, so ``max(peak, floor)`` bounds
    the vertex's ``σ̄`` peak, and equals it when ``peak > floor``. :meth:`tighten` lowers a
    floor and computes only the points between the two floors (none twice).
    """

    fro: FloatArray  # (V, W) Frobenius norms
    M: Any  # (V, W, n, n) S − I/2: an array, or :class:`_Assembled`
    floor: FloatArray = field(init=False)
    peak: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.floor = self.fro.max(axis=1)
        self.peak = np.full(self.floor.size, -np.inf)

    @property
    def bound(self) -> FloatArray:
        """``(V,)`` upper bounds of the ``σ̄`` peaks."""
        out: FloatArray = np.maximum(self.peak, self.floor)
        return out

    @property
    def exact(self) -> NDArray[np.bool_]:
        """``(V,)`` whether the bound is the ``σ̄`` peak itself."""
        out: NDArray[np.bool_] = self.peak > self.floor
        return out

    def tighten(self, vertices: NDArray[np.intp], floor: float) -> None:
        """``σ̄`` of ``vertices`` at their points with ``floor < fro ≤ floor[i]`` (in one
        :func:`balanced_sigma` call); their floors become ``floor`` (when lower)."""
        vertices = vertices[self.floor[vertices] > floor]
        v, w = np.nonzero(
            (self.fro[vertices] > floor) & (self.fro[vertices] <= self.floor[vertices, None])
        )
        if v.size:
            np.maximum.at(self.peak, vertices[v], balanced_sigma(self.M[vertices[v], w]))
        self.floor[vertices] = floor


def family_margins(
    loops: Sequence[TorqueLoop],
    nominal: TorqueLoop,
    params: FloatArray,
    settings: MarginSettings | None = None,
) -> FamilyMargins:
    """Margins of the nominal plant and of the worst vertex of a family.

    Every vertex is screened on the grid by an upper bound of μ of ``S − I/2`` at the torque
    input (the Frobenius norm, tightened to the balanced ``σ̄`` for every vertex that comes up);
    vertices are bracketed in full in decreasing order of that bound until the next bound is
    below the largest μ lower bound found (``worst_proven``), or ``max_candidates`` is reached.

    Parameters
    ----------
    loops
        One :class:`TorqueLoop` per vertex.
    nominal
        The nominal plant's loop.
    params
        ``(V, P)`` parameter vectors of the vertices.
    settings
        :class:`MarginSettings`.
    """
    if len(loops) == 0:
        raise ParameterError("the family is empty.")
    settings = settings or MarginSettings()
    with limit_blas_threads(1):  # many small matrices: BLAS threads only contend
        return _family_margins(loops, nominal, params, settings)


def _family_margins(
    loops: Sequence[TorqueLoop],
    nominal: TorqueLoop,
    params: FloatArray,
    settings: MarginSettings,
    batch: int = 8,
    shrink: float = 0.9,
) -> FamilyMargins:
    t0 = time.perf_counter()
    fro, lat, M = _screen(loops, settings.grid)
    peaks = _Peaks(fro, M)
    open_ = np.ones(len(loops), dtype=bool)  # not bracketed yet
    results: dict[int, DiskMargin] = {}
    best_lower_mu = 0.0
    proven = True
    while True:
        bound = np.where(open_, peaks.bound, -np.inf)
        top = float(bound.max())
        if not top > best_lower_mu:
            break
        tied = np.flatnonzero(bound == top)
        if not peaks.exact[tied].all():  # tighten before deciding: every vertex above a floor
            # below the largest bound (the next ones' bounds, at most a step ``shrink`` down)
            k = min(batch, bound.size - 1)
            below = -float(np.partition(-bound, k)[k]) if k > 0 else -np.inf
            floor = max(best_lower_mu, min(below, shrink * top))
            peaks.tighten(np.flatnonzero((bound > floor) & ~peaks.exact), floor)
            continue
        i = int(tied[0])  # the largest bound, exact (the lowest index among equal ones)
        if len(results) >= settings.max_candidates:
            proven = False  # a vertex whose bound exceeds the worst lower μ is left unbracketed
            break
        open_[i] = False
        r = _disk(loops[i].input_loop, "torque", settings, settings.seed)  # as loop_margins
        results[i] = r
        best_lower_mu = max(best_lower_mu, 1.0 / r.multiloop_upper)
    low = min(r.multiloop_lower for r in results.values())
    # vertices tied to rounding (e.g. differing only in a parameter the loop does not see) go
    # to the lowest index
    worst = min(i for i, r in results.items() if r.multiloop_lower <= low * (1.0 + 1e-9))
    return FamilyMargins(
        nominal=_loop_margins(nominal, settings),
        worst=_loop_margins(loops[worst], settings, results[worst]),
        worst_index=worst,
        worst_params=np.asarray(params, dtype=float)[worst],
        loop_at_a_time_min=lat,
        bracketed=len(results),
        worst_proven=bool(proven),
        timings={"total_s": time.perf_counter() - t0},
    )
