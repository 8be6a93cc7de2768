"""Uncertainty cover of a family of LTI plants (MATLAB ``ucover``-style).

Given a nominal plant ``G0`` and a family ``{G^i}`` (the closed-loop linearizations at the grid
vertices), find diagonal, stable, minimum-phase weights ``W1``, ``W2`` such that every member is
inside the uncertain set

* ``kind="output"`` (default, the paper's choice): ``G = (I + W2 Δ W1) G0``,
  ``E_i = (G^i − G0) G0⁻¹``;
* ``kind="input"``: ``G = G0 (I + W2 Δ W1)``, ``E_i = G0⁻¹ (G^i − G0)``;
* ``kind="additive"``: ``G = G0 + W2 Δ W1``, ``E_i = G^i − G0``;

with ``||Δ||∞ ≤ 1``, i.e. ``σ̄(W2⁻¹(jω) E_i(jω) W1⁻¹(jω)) ≤ 1`` at every frequency. ``W2`` acts
on the output side of ``Δ`` and ``W1`` on its input side, as in the augmented plant of
``NOTES.md`` (``zΔ = W1 G0 u``, ``y = G0 u + W2 wΔ``). MATLAB's ``ucover`` calls the left factor
``W1``; the paper only ever compares the products ``|W1,kk W2,kk|``, which do not depend on the
naming.

Method (and why)
----------------
1. **Per-frequency optimum.** With ``X1 = |W1|²``, ``X2 = |W2|²`` (diagonal, positive) the cover
   condition is ``E_i^H X2⁻¹ E_i ⪯ X1`` for every vertex, a linear matrix inequality in
   ``(X1, X2)``. Among the (non-unique, by the scaling ``X1 → c X1, X2 → X2/c``) feasible
   pairs we take the one minimising ``tr X1 + tr X2``, exactly the problem of Balas, Packard
   and Seiler (2009) and of dkpy's ``compute_uncertainty_weight_response``. For a scalar plant
   it gives ``|W1| = |W2| = sqrt(max_i |E_i|)``, the tightest product.

   Solving it with one cvxpy/Clarabel SDP per frequency (243 LMIs of size 8) costs seconds per
   frequency on the project's 2-core machine (``benchmarks/bench_cover.py``: 5–7 s), minutes
   for a fit grid, far over the budget. The problem is tiny, though: ``m + p`` (8) unknowns
   and a linear objective. We solve it with a log-barrier (path-following) Newton method
   written for it and vectorised over all frequencies at once in numpy: the barrier
   ``−log det [X1 E^H; E X2]`` is evaluated through the ``m x m`` Schur complement
   ``X1 − E^H X2⁻¹ E`` (unrolled, batched 4x4 Cholesky factorisations and inverses; gradient
   and Hessian in closed form), every frequency follows its own central path with a predictor
   step, and the full Newton step is taken without a line search inside the quadratic region
   of the (self-concordant) barrier. Every iterate is strictly feasible, so the returned bound
   is always a valid cover of the constraints it was given, at most ``gap_tol`` (relative, on
   the trace) above the optimum. An active-set loop keeps the barrier small: it starts from the
   vertices that are extreme in norm, a diagonal entry, a row or a column of ``E_i``, checks all
   vertices (cheap Gram/Gershgorin bounds on ``σ̄``, exact ``σ̄`` only where they straddle 1),
   adds the violators and re-solves the frequencies that had any. At most ``m + p``
   constraints can be active at an optimum, so ~14–26 vertices per frequency suffice. The same
   solver with ``X2`` fixed gives the one-sided problems of step 3.
   ``benchmarks/bench_cover.py`` compares it with the cvxpy/Clarabel formulation (same
   optimal trace to ~1e-6, three orders of magnitude faster).

2. **Rational over-bound per diagonal entry.** For each target magnitude ``d(ω)`` we fit
   ``|W(jω)|² = N(ω²)/D(ω²)`` with ``N, D`` polynomials of degree ``order`` and solve the
   log-Chebyshev problem ``min γ  s.t.  d² ≤ N/D ≤ γ d²`` on the fit grid by bisection on ``γ``,
   each step a small linear program (HiGHS) bracketed by one first LP; among the feasible
   points of a level the LP picks the one with the smallest summed relative over-bound
   ``(N − d² D)/(d² D_ref)``, so the weight is tight in the median and not only at its worst
   frequency; ``N, D > 0`` on a wider grid and at ``ω = 0`` and ``ω → ∞`` makes them
   spectrally factorizable, and the factor with left-half-plane roots
   gives a stable, minimum-phase ``W`` of the chosen order. The asymptotic values of the
   per-frequency optimum at DC and at ``hf_omega`` (numerical infinity) are constraints of the
   same LP, so the weights over-bound the DC and high-frequency gains too.

3. **How the bound is split between ``W1`` and ``W2``.** Only the cover matters, and many
   splits give it; the trace optimum of step 1 splits every frequency *balanced*
   (``|W1| = |W2| = sqrt(max|E|)`` for a scalar plant), so each weight must reproduce the square
   root of the error's shape and a second-order fit of each loses twice. By default
   (``split="left"``) ``W2`` is fitted to the one-sided optimum with ``W1 = I`` (the tightest
   diagonal left scaling, ``E_i E_i^H ⪯ X2``), so that ``W2`` carries the frequency shape; then the
   one-sided optimum of ``W1`` *given the fitted* ``|W2(jω)|`` is computed and ``W1`` fitted to
   it, so ``W1`` absorbs both the fitting error of ``W2`` and what a right scaling gains on
   coupled joints. On the SR 60 family this gives a median gap of ~0.25 dB between
   ``|W1,kk W2,kk|`` and the per-frequency optimum product, against ~6 dB for fitting both
   weights to the balanced optimum (``split="balanced"``). ``passes > 1`` alternates further
   (``W2`` given ``W1``, ``W1`` given ``W2``); it did not help on that family. The two-sided
   optimum is still computed: it is the reference of ``bound_fit`` and ``conservatism_db``.

4. **Verification and refit.** The weights are checked on a grid a decade wider on each side
   and ``check_density`` times denser than the fit grid, plus ``ω = 0`` and ``hf_omega``. If any
   vertex × frequency point is not covered, the failing frequencies are added to the fit grid
   and the margin is raised; after ``max_refits`` rounds both weights are scaled by
   ``sqrt(max_ratio)`` (which covers the check grid by construction) and re-checked. Weights
   that fail are never returned: :class:`~scara_robust.errors.VerificationError`.
   An optional second family (random interior parameter vectors) is checked the same way; if
   it is not covered and ``refit_on_validation`` is true, its uncovered members join the fitted
   family (recorded in ``refit_log``; the validation figure is then no longer independent).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import control
import numpy as np
from scipy.optimize import linprog

from ..errors import CoverError, ParameterError, VerificationError
from ..lti.tf import TFCoeffs, tf_coeffs

__all__ = [
    "CoverCheck",
    "CoverComparison",
    "CoverResponse",
    "CoverResult",
    "batch_freqresp",
    "check_cover",
    "compare_weights",
    "cover_response",
    "default_check_omega",
    "fit_cover",
    "fit_magnitude_overbound",
    "optimal_scalings",
    "relative_errors",
]

CoverKind = Literal["output", "input", "additive"]
_KINDS = ("output", "input", "additive")


# --------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CoverCheck:
    """Coverage of a family by a cover on a frequency grid.

    Attributes
    ----------
    covered_fraction : float
        Share of vertex × frequency points with ``σ̄(W2⁻¹ E W1⁻¹) ≤ 1 + tol``.
    max_ratio : float
        Largest ``σ̄(W2⁻¹ E W1⁻¹)`` over all points (≤ 1 when covered).
    worst_vertex : int
        Index (in the family checked) of the member attaining ``max_ratio``.
    worst_omega : float
        Frequency [rad/s] at which ``max_ratio`` is attained (``0`` is DC).
    n_points : int
        Number of vertex × frequency points checked.
    dc_max_ratio, hf_max_ratio : float
        Largest ratio at ``ω = 0`` (``nan`` if not checked) and at the highest check frequency
        (``hf_omega``, the stand-in for ``ω → ∞``, in :func:`fit_cover`).
    omega : numpy.ndarray
        Check frequencies [rad/s], shape ``(F,)``.
    ratio_per_omega : numpy.ndarray
        Largest ratio over the family at each check frequency, shape ``(F,)``.
    """

    covered_fraction: float
    max_ratio: float
    worst_vertex: int
    worst_omega: float
    n_points: int
    dc_max_ratio: float
    hf_max_ratio: float
    omega: np.ndarray
    ratio_per_omega: np.ndarray

    @property
    def covered(self) -> bool:
        """``True`` when every point is covered (``covered_fraction == 1``)."""
        return self.covered_fraction >= 1.0


@dataclass(frozen=True, eq=False)
class CoverResult:
    """Fitted uncertainty cover and its verification.

    Attributes
    ----------
    kind : str
        ``"output"``, ``"input"`` or ``"additive"`` (see the module docstring).
    W1, W2 : tuple of control.TransferFunction
        Diagonal entries of the weights (stable, minimum phase, proper, of order ``order``).
        ``W2`` is on the output side of ``Δ``, ``W1`` on its input side.
    omega_fit : numpy.ndarray
        Final fit grid [rad/s] (the initial one plus frequencies added by refits), sorted.
    bound_fit : tuple of numpy.ndarray
        Per-frequency optimum on ``omega_fit``: ``(|W1| (F, m), |W2| (F, p))``, the minimiser
        of ``tr|W1|² + tr|W2|²`` under the cover constraint (no rational fit, no margin; to
        the relative duality gap ``reference_gap_tol``, on the safe side).
    covered_fraction, max_ratio : float
        Coverage of the fitted family on the check grid (see :class:`CoverCheck`).
    check : CoverCheck
        Full verification of the fitted family on the check grid.
    validation : CoverCheck or None
        The same on the validation family (random interior parameter vectors), if given.
    conservatism_db : float
        Median over diagonal entries and fit frequencies of
        ``20 log10(|W1,kk W2,kk| / (w1,kk w2,kk))``, the gap between the fitted bound and the
        per-frequency optimum (``nan`` for a non-square additive cover).
    conservatism_db_per_entry : tuple of float
        The same median, per diagonal entry.
    slack_db : float
        Median over check frequencies of ``−20 log10(max_i σ̄(W2⁻¹ E_i W1⁻¹))``: how far the
        product of the weights could shrink uniformly at that frequency.
    order : int
        Order of every diagonal weight entry.
    margin : float
        Final multiplicative margin applied to the per-frequency optimum before fitting.
    refits : int
        Number of refits that were needed.
    refit_log : tuple of str
        What triggered each refit and what was changed.
    timings : dict
        Wall-clock seconds per stage (``freqresp``, ``optimum``, ``rational_fit``, ``check``,
        ``validation``, ``total``).
    """

    kind: str
    W1: tuple[control.TransferFunction, ...]
    W2: tuple[control.TransferFunction, ...]
    omega_fit: np.ndarray
    bound_fit: tuple[np.ndarray, np.ndarray]
    covered_fraction: float
    max_ratio: float
    check: CoverCheck
    validation: CoverCheck | None
    conservatism_db: float
    conservatism_db_per_entry: tuple[float, ...]
    slack_db: float
    order: int
    margin: float
    refits: int
    refit_log: tuple[str, ...]
    timings: dict[str, float] = field(default_factory=dict)

    def coefficients(self) -> dict[str, list[TFCoeffs]]:
        """Weights as ``{"W1": [(num, den), ...], "W2": [...]}``, highest power first.

        This is the per-joint ``num``/``den`` layout of ``design.json``.
        """
        return {
            "W1": [tf_coeffs(w) for w in self.W1],
            "W2": [tf_coeffs(w) for w in self.W2],
        }

    def product_magnitude(self, omega: np.ndarray) -> np.ndarray:
        """``|W1,kk(jω) W2,kk(jω)|`` for square covers, shape ``(F, n)``."""
        omega = np.asarray(omega, dtype=float)
        m1 = _tf_magnitudes(self.W1, omega)
        m2 = _tf_magnitudes(self.W2, omega)
        if m1.shape != m2.shape:
            raise ParameterError(
                "the product |W1,kk W2,kk| needs square weights; this cover has "
                f"{m1.shape[1]} W1 entries and {m2.shape[1]} W2 entries"
            )
        return m1 * m2


# --------------------------------------------------------------------------------------------
# Frequency responses
# --------------------------------------------------------------------------------------------


def batch_freqresp(
    systems: Sequence[control.StateSpace] | control.StateSpace,
    omega: np.ndarray,
    *,
    eig_cond_max: float = 1e8,
    max_chunk_elements: int = 4_000_000,
) -> np.ndarray:
    """Frequency responses of a batch of continuous-time state-space systems.

    Systems with the same number of states are evaluated together through an
    eigendecomposition ``A = T Λ T⁻¹``: ``G(jω) = (C T) diag(1/(jω − λ)) (T⁻¹ B) + D``, one
    ``O(n³)`` factorisation per system and ``O(ny nu n)`` work per frequency. Systems whose
    eigenvector matrix is ill-conditioned (defective or nearly defective ``A``) fall back to
    batched linear solves of ``(jωI − A) X = B``.

    Parameters
    ----------
    systems : sequence of control.StateSpace, or one control.StateSpace
        Continuous-time systems with the same numbers of inputs and outputs (the numbers of
        states may differ). Objects that :func:`control.ss` converts are accepted.
    omega : array_like
        Frequencies [rad/s], shape ``(F,)``; ``0`` gives the DC gain.
    eig_cond_max : float, optional
        Largest condition number of the eigenvector matrix for which the eigendecomposition
        path is used.
    max_chunk_elements : int, optional
        Upper bound on the number of complex intermediate elements held at once (memory).

    Returns
    -------
    numpy.ndarray
        Complex array of shape ``(V, F, ny, nu)``. A pole on the imaginary axis at an
        evaluated frequency gives non-finite entries.

    Raises
    ------
    CoverError
        Empty batch, discrete-time systems, or inconsistent input/output sizes.
    """
    sys_list = _as_ss_list(systems, what="systems")
    omega = _as_omega(omega, allow_zero=True)
    ny, nu = sys_list[0].noutputs, sys_list[0].ninputs
    for i, g in enumerate(sys_list):
        if (g.noutputs, g.ninputs) != (ny, nu):
            raise CoverError(
                f"system {i} has {g.noutputs} outputs and {g.ninputs} inputs, system 0 has "
                f"{ny} and {nu}; every system of a batch must have the same size"
            )
    out = np.empty((len(sys_list), omega.size, ny, nu), dtype=complex)
    s = 1j * omega
    groups: dict[int, list[int]] = {}
    for i, g in enumerate(sys_list):
        groups.setdefault(g.nstates, []).append(i)
    for nx, idx in groups.items():
        D = np.stack([np.asarray(sys_list[i].D, dtype=float) for i in idx])
        if nx == 0:
            out[idx] = D[:, None, :, :]
            continue
        A = np.stack([np.asarray(sys_list[i].A, dtype=float) for i in idx])
        B = np.stack([np.asarray(sys_list[i].B, dtype=float) for i in idx])
        C = np.stack([np.asarray(sys_list[i].C, dtype=float) for i in idx])
        lam, T = np.linalg.eig(A)
        cond = np.linalg.cond(T)
        good = np.isfinite(cond) & (cond < eig_cond_max)
        idx_arr = np.asarray(idx)
        if np.any(good):
            Tg = T[good]
            CT = C[good].astype(complex) @ Tg  # (Vg, ny, nx)
            TiB = np.linalg.solve(Tg, B[good].astype(complex))  # (Vg, nx, nu)
            # residue matrices K[v, k, (i, j)] = CT[v, i, k] TiB[v, k, j]: the response is then
            # one GEMM per system, r (F x nx) @ K (nx x ny nu)
            Kres = np.einsum("vik,vkj->vkij", CT, TiB).reshape(-1, nx, ny * nu)
            lam_g = lam[good]
            Dg = D[good][:, None, :, :]
            vg = int(good.sum())
            chunk = max(1, max_chunk_elements // max(1, vg * max(nx, ny * nu)))
            for f0 in range(0, omega.size, chunk):
                sl = slice(f0, f0 + chunk)
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = 1.0 / (s[None, sl, None] - lam_g[:, None, :])  # (Vg, Fc, nx)
                resp = (r @ Kres).reshape(vg, -1, ny, nu)
                out[idx_arr[good], sl] = resp + Dg
        for j in np.flatnonzero(~good):
            eye = np.eye(nx)
            for f0 in range(0, omega.size, 256):
                sl = slice(f0, f0 + 256)
                M = s[sl, None, None] * eye - A[j][None]
                with np.errstate(all="ignore"):
                    try:
                        X = np.linalg.solve(M, np.broadcast_to(B[j], (M.shape[0], nx, nu)))
                    except np.linalg.LinAlgError:
                        X = np.stack([_solve_or_inf(Mk, B[j]) for Mk in M])
                out[idx_arr[j], sl] = C[j] @ X + D[j]
    return out


def relative_errors(
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    omega: np.ndarray,
    kind: CoverKind = "output",
    *,
    g0_rcond_min: float = 1e-8,
) -> np.ndarray:
    """Per-vertex errors ``E_i(jω)`` of a family with respect to ``G0``.

    Parameters
    ----------
    G0 : control.StateSpace
        Nominal plant (``ny × nu``, square for the multiplicative kinds).
    family : sequence of control.StateSpace
        The perturbed plants, same size as ``G0``.
    omega : array_like
        Frequencies [rad/s], shape ``(F,)``.
    kind : {"output", "input", "additive"}
        ``(G − G0) G0⁻¹``, ``G0⁻¹ (G − G0)`` or ``G − G0``.
    g0_rcond_min : float, optional
        Smallest accepted ``σ_min(G0(jω)) / σ_max(G0(jω))`` for the multiplicative kinds.

    Returns
    -------
    numpy.ndarray
        Complex array of shape ``(V, F, p, m)``.

    Raises
    ------
    CoverError
        Empty family, mismatched sizes, a non-square or (numerically) singular ``G0(jω)``, or
        non-finite responses (pole on the imaginary axis).
    ParameterError
        Unknown ``kind``.
    """
    kind = _check_kind(kind)
    g0 = _as_ss_list([G0], what="G0")[0]
    fam = _as_ss_list(family, what="family")
    for i, g in enumerate(fam):
        if (g.noutputs, g.ninputs) != (g0.noutputs, g0.ninputs):
            raise CoverError(
                f"family member {i} is {g.noutputs}x{g.ninputs} but G0 is "
                f"{g0.noutputs}x{g0.ninputs}; every member must have the size of G0"
            )
    omega = _as_omega(omega, allow_zero=True)
    G0w = batch_freqresp([g0], omega)[0]
    Gw = batch_freqresp(fam, omega)
    if not np.all(np.isfinite(G0w)):
        bad = omega[~np.all(np.isfinite(G0w), axis=(1, 2))]
        raise CoverError(
            f"G0 has a pole on the imaginary axis at omega = {bad[0]:.6g} rad/s; the cover "
            "needs a nominal plant with a finite frequency response on the whole grid"
        )
    if not np.all(np.isfinite(Gw)):
        v, f = np.argwhere(~np.all(np.isfinite(Gw), axis=(2, 3)))[0]
        raise CoverError(
            f"family member {v} has a pole on the imaginary axis at omega = {omega[f]:.6g} "
            "rad/s (marginally stable vertex); check the linearization or the grid"
        )
    dG = Gw - G0w[None]
    if kind == "additive":
        return dG
    if g0.noutputs != g0.ninputs:
        raise CoverError(
            f"G0 is {g0.noutputs}x{g0.ninputs}; multiplicative covers need a square nominal "
            "plant, use kind='additive' for non-square plants"
        )
    _check_invertible(G0w, omega, g0_rcond_min)
    G0inv = np.linalg.inv(G0w)  # F inversions, well conditioned (checked above)
    if kind == "output":
        return dG @ G0inv[None]
    return G0inv[None] @ dG


# --------------------------------------------------------------------------------------------
# Per-frequency optimum
# --------------------------------------------------------------------------------------------


def optimal_scalings(
    E: np.ndarray,
    *,
    w2_fixed: np.ndarray | None = None,
    gap_tol: float = 1e-5,
    feas_tol: float = 1e-9,
    add_per_round: int = 6,
    max_rounds: int = 12,
    newton_tol: float = 1e-5,
    max_newton: int = 50,
    regularization: float = 1e-7,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frequency optimal diagonal scalings of a set of error matrices.

    Solves, at every frequency independently,
    ``min tr X1 + tr X2  s.t.  E_i^H X2⁻¹ E_i ⪯ X1  for all i``, ``X1, X2`` diagonal positive,
    and returns ``|W1| = sqrt(diag X1)``, ``|W2| = sqrt(diag X2)``, so that
    ``σ̄(W2⁻¹ E_i W1⁻¹) ≤ 1``. With ``w2_fixed`` given, ``X2 = diag(w2_fixed²)`` is fixed and
    only ``X1`` is optimised (one-sided problem). See the module docstring for the method.

    Parameters
    ----------
    E : numpy.ndarray
        Complex array ``(V, F, p, m)`` (vertices, frequencies, rows, columns).
    w2_fixed : numpy.ndarray, optional
        Fixed ``|W2|`` magnitudes, shape ``(F, p)``, strictly positive.
    gap_tol : float, optional
        Relative duality gap of the barrier method on ``tr(X1 + X2)``. Every iterate is strictly
        feasible, so the bounds err on the safe side; an entry that is a small share ``r`` of
        the trace is accurate to about ``gap_tol / r`` relative.
    feas_tol : float, optional
        A vertex counts as violated when its ratio exceeds ``1 + feas_tol``.
    add_per_round : int, optional
        Violated vertices added per frequency and active-set round.
    max_rounds : int, optional
        Active-set rounds; if violations remain, ``X1`` is scaled up until they vanish.
    newton_tol : float, optional
        Newton decrement (``λ²/2``) below which a centring step is converged.
    max_newton : int, optional
        Newton iterations per centring step.
    regularization : float, optional
        Relative size of an extra constraint matrix (all entries equal) added at every
        frequency, so that the optimum exists even when a row or column of every ``E_i``
        vanishes (e.g. at DC); its effect on the bounds is of this relative size.

    Returns
    -------
    w1 : numpy.ndarray
        ``|W1|`` per frequency, shape ``(F, m)``.
    w2 : numpy.ndarray
        ``|W2|`` per frequency, shape ``(F, p)`` (``w2_fixed`` when given).
    """
    E = np.asarray(E)
    if E.ndim != 4:
        raise ParameterError(f"E must have shape (V, F, p, m), got {E.shape}")
    V, F, p, m = E.shape
    if V == 0 or F == 0:
        raise CoverError("optimal_scalings needs at least one vertex and one frequency")
    if not np.all(np.isfinite(E)):
        raise CoverError("the error matrices contain non-finite values")
    one_sided = w2_fixed is not None
    if one_sided:
        w2f = np.asarray(w2_fixed, dtype=float)
        if w2f.shape != (F, p) or not np.all(w2f > 0):
            raise ParameterError(f"w2_fixed must be positive with shape {(F, p)}")
        Ew = E / w2f[None, :, :, None]
    else:
        Ew = E
    EwF = np.ascontiguousarray(np.swapaxes(Ew, 0, 1))  # (F, V, p, m)
    fro2 = np.sum(np.abs(EwF) ** 2, axis=(2, 3))  # (F, V)
    scale = fro2.max(axis=1)  # (F,)
    zero = scale <= 0
    scale_safe = np.where(zero, 1.0, scale)
    En = EwF / np.sqrt(scale_safe)[:, None, None, None]

    En[zero] = 0.0
    reg = np.full((F, 1, p, m), regularization / math.sqrt(p * m), dtype=complex)
    En = np.concatenate([En, reg], axis=1)  # the last "vertex" is the regulariser
    idx = np.concatenate([_initial_active_set(En[:, :-1]), np.full((F, 1), V)], axis=1)
    a = np.ones((F, m))
    y = np.ones((F, p))
    todo = ~zero
    warm: tuple[np.ndarray, np.ndarray] | None = None
    for _ in range(max_rounds):
        sel = np.flatnonzero(todo)
        if sel.size == 0:
            break
        Esub = np.take_along_axis(En[sel], idx[sel][:, :, None, None], axis=1)
        start = None
        if warm is not None:  # previous round, scaled up to be strictly feasible again
            start = (warm[0][sel], warm[1][sel])
        a_s, y_s = _barrier_trace(
            Esub,
            one_sided=one_sided,
            gap_tol=gap_tol,
            newton_tol=newton_tol,
            max_newton=max_newton,
            start=start,
        )
        a[sel], y[sel] = a_s, y_s
        ratio = _ratios(En[sel], a_s, y_s)  # (S, V + 1)
        viol = ratio > 1.0 + feas_tol
        bad = viol.any(axis=1)
        todo[:] = False
        todo[sel[bad]] = True
        if not bad.any():
            break
        worst = ratio.max(axis=1)
        a_warm = a.copy()
        a_warm[sel] = a_s * (np.maximum(worst, 1.0) ** 2 * 1.05)[:, None]
        warm = (a_warm, y.copy())
        # re-solve only the frequencies with violations, with their worst violators added
        order = np.argsort(-ratio, axis=1)[:, :add_per_round]
        keep = np.take_along_axis(viol, order, axis=1)
        new_cols = np.repeat(idx[:, :1], add_per_round, axis=1)
        new_cols[sel] = np.where(keep, order, new_cols[sel])
        idx = np.concatenate([idx, new_cols], axis=1)
    if todo.any():  # rounds exhausted: scale X1 until the remaining violations vanish
        sel = np.flatnonzero(todo)
        ratio = _ratios(En[sel], a[sel], y[sel])
        worst = np.maximum(ratio.max(axis=1), 1.0)
        a[sel] = a[sel] * worst[:, None] ** 2 * (1.0 + feas_tol)
    # undo the normalisation E = sqrt(scale) En: one-sided (X2 fixed) X1 = scale An; two-sided
    # the problem is homogeneous, (X1, X2) -> c (X1, X2) for E -> c E, so c = sqrt(scale)
    c = scale[:, None] if one_sided else np.sqrt(scale)[:, None]
    w1 = np.sqrt(a * c)
    w2 = w2f if one_sided else np.sqrt(c / y)
    w1[zero] = 0.0
    if not one_sided:
        w2[zero] = 0.0
    return w1, w2


# --------------------------------------------------------------------------------------------
# Rational over-bound
# --------------------------------------------------------------------------------------------


def fit_magnitude_overbound(
    omega: np.ndarray,
    magnitude: np.ndarray,
    order: int = 2,
    *,
    dc_magnitude: float = 0.0,
    hf_magnitude: float = 0.0,
    tol_db: float = 0.1,
    floor: float = 1e-3,
    spectral_points: int = 60,
    spectral_extend_decades: float = 2.0,
) -> control.TransferFunction:
    """Stable, minimum-phase ``W`` of a given order with ``|W(jω)| ≥ magnitude`` (log-Chebyshev).

    Minimises ``max_ω |log|W(jω)| − log magnitude(ω)|`` subject to ``|W(jω)| ≥ magnitude(ω)`` on
    the grid, ``|W(0)| ≥ dc_magnitude`` and ``|W(∞)| ≥ hf_magnitude``, by bisection on the
    level, each step a linear program in the coefficients of ``|W|² = N(ω²)/D(ω²)``, followed
    by spectral factorisation (see the module docstring).

    Parameters
    ----------
    omega : array_like
        Positive frequencies [rad/s], shape ``(F,)``.
    magnitude : array_like
        Non-negative lower bound on ``|W(jω)|``, shape ``(F,)``.
    order : int, optional
        Number of poles (and zeros) of ``W``; ``0`` gives a constant.
    dc_magnitude, hf_magnitude : float, optional
        Lower bounds on the DC gain and on the high-frequency gain.
    tol_db : float, optional
        Bisection tolerance on the log-Chebyshev level [dB of magnitude].
    floor : float, optional
        Targets below ``floor * max(magnitude)`` are raised to it (keeps the dynamic range and
        the LP conditioning finite; only adds conservatism).
    spectral_points : int, optional
        Grid points on which ``N, D > 0`` is imposed.
    spectral_extend_decades : float, optional
        That grid extends this many decades beyond the fit grid on each side.

    Returns
    -------
    control.TransferFunction
        SISO weight with monic denominator.

    Raises
    ------
    ParameterError
        Negative order, bad shapes or values.
    CoverError
        The linear programs fail (numerically) even at the trivially feasible level.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"order must be a non-negative integer, got {order!r}")
    r = int(order)
    omega = _as_omega(omega, allow_zero=False)
    mag = np.asarray(magnitude, dtype=float).reshape(-1)
    if mag.shape != omega.shape or not np.all(np.isfinite(mag)) or np.any(mag < 0):
        raise ParameterError("magnitude must be finite, non-negative and shaped like omega")
    top = max(float(mag.max()), float(dc_magnitude), float(hf_magnitude))
    if top <= 0:
        top = 1.0
    lo_mag = max(floor, 1e-12) * top
    mag = np.maximum(mag, lo_mag)
    L = mag**2
    L_dc = max(float(dc_magnitude), lo_mag) ** 2
    L_hf = max(float(hf_magnitude), lo_mag) ** 2
    if r == 0:
        k = math.sqrt(max(L.max(), L_dc, L_hf))
        return control.tf([k], [1.0])
    # work with targets normalised to a peak of 1 (LP tolerances are absolute)
    unit = max(float(L.max()), L_dc, L_hf)
    L, L_dc, L_hf = L / unit, L_dc / unit, L_hf / unit

    wc = math.sqrt(float(omega.min()) * float(omega.max()))
    x = (omega / wc) ** 2
    ext = 10.0**spectral_extend_decades
    xs = (np.geomspace(omega.min() / ext, omega.max() * ext, spectral_points) / wc) ** 2
    powers = np.arange(r + 1)
    Vx = x[:, None] ** powers  # (F, r+1)
    Vs = xs[:, None] ** powers
    zeros_f = np.zeros_like(Vx)
    zeros_s = np.zeros_like(Vs)
    s_prof = (1.0 + xs) ** r
    e_lead = np.zeros(r + 1)
    e_lead[-1] = 1.0
    e0 = np.zeros(r + 1)
    e0[0] = 1.0
    # variables c = [n_0..n_r, d_0..d_r]
    base_rows = [
        np.hstack([-Vx, L[:, None] * Vx]),  # N >= L D
        np.hstack([-Vs, zeros_s]),  # N >= 0 on the spectral grid
        np.hstack([zeros_s, -Vs]),  # D >= s_prof (normalisation + strict positivity)
        np.hstack([-e_lead, L_hf * e_lead])[None],  # n_r >= L_hf d_r (HF gain)
        np.hstack([-e0, L_dc * e0])[None],  # n_0 >= L_dc d_0 (DC gain)
        np.hstack([-e_lead, 0 * e_lead])[None],  # n_r >= 0
        np.hstack([0 * e_lead, -e_lead])[None],  # d_r >= 0
    ]
    base_b = np.concatenate(
        [np.zeros(x.size), np.zeros(xs.size), -s_prof, np.zeros(4)],
    )
    A_base = np.vstack(base_rows)
    del zeros_f

    L_top = max(L_hf, L[-1])
    # among the feasible points of a level, prefer the one with the smallest relative
    # over-bound (N - L D) / (L s) summed over the grid (tight in the median, not only in the max)
    s_fit = (1.0 + x) ** r
    c_l1 = np.concatenate(
        [(Vx / (L * s_fit)[:, None]).sum(axis=0), -(Vx / s_fit[:, None]).sum(axis=0)]
    )

    # minimal D (relative to its normalisation): bounded, a valid selector of last resort
    c_feas = np.concatenate([np.zeros(r + 1), (Vs / s_prof[:, None]).sum(axis=0)])

    def solve(gamma: float | None, c: np.ndarray = c_l1) -> np.ndarray | None:
        if gamma is None:
            A, b = A_base, base_b
        else:
            A_up = np.vstack(
                [
                    np.hstack([Vx, -gamma * L[:, None] * Vx]),  # N <= gamma L D
                    np.hstack([e_lead, -gamma * L_top * e_lead])[None],
                ]
            )
            A = np.vstack([A_base, A_up])
            b = np.concatenate([base_b, np.zeros(A_up.shape[0])])
        rs = np.abs(A).max(axis=1)
        rs[rs == 0] = 1.0
        for cost in (c, c_feas):  # c_feas: plain feasibility, if HiGHS calls c unbounded
            res = linprog(
                cost,
                A_ub=A / rs[:, None],
                b_ub=b / rs,
                bounds=[(None, None)] * (2 * r + 2),
                method="highs",
            )
            if res.status == 0 and res.x is not None:
                return np.asarray(res.x)
            if res.status != 3:  # infeasible (or failed): the other cost will not help
                return None
        return None

    # bracket: one LP minimising the relative over-bound (N - L D) / (L s) summed over the
    # grid gives a feasible level gamma0 close to the optimum; the constant weight is the
    # fallback (always feasible)
    best = solve(None)
    g_hi = math.inf
    if best is not None:
        Nv, Dv = Vx @ best[: r + 1], Vx @ best[r + 1 :]
        if np.all(Dv > 0) and best[-1] > 0:
            g_hi = max(float(np.max(Nv / (L * Dv))), best[r] / (L_top * best[-1]), 1.0)
            g_hi *= 1.0 + 1e-9
            best = solve(g_hi)
    if best is None or not math.isfinite(g_hi):
        g_hi = max(L.max(), L_hf, L_dc) / min(L.min(), L_hf)
        g_hi = max(g_hi, 1.0) * 1.05
        best = solve(g_hi)
    if best is None:
        best = solve(g_hi * 10.0)
        if best is None:
            raise CoverError(
                "the rational over-bound LP failed at the trivially feasible level; the "
                "target magnitude spans too many decades (raise 'floor') or is ill-scaled"
            )
    lo, hi = 0.0, math.log(g_hi)
    tol = tol_db / 10.0 * math.log(10.0)  # dB of |W| -> natural log of |W|^2
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        sol = solve(math.exp(mid))
        if sol is None:
            lo = mid
        else:
            hi, best = mid, sol
    n_c, d_c = best[: r + 1].copy(), best[r + 1 :]
    # enforce the asymptotic constraints exactly (the LP meets them only to its tolerance);
    # raising n_0 or n_r only raises N(x) for x >= 0, so the over-bound is kept
    n_c[-1] = max(n_c[-1], L_hf * d_c[-1])
    n_c[0] = max(n_c[0], L_dc * d_c[0])
    num = _spectral_factor(n_c, xs) * math.sqrt(unit)
    den = _spectral_factor(d_c, xs)
    # back to s: polynomials in sigma = s / wc, highest power first
    num_s = num / wc ** np.arange(num.size - 1, -1, -1)
    den_s = den / wc ** np.arange(den.size - 1, -1, -1)
    if num_s.size > den_s.size:  # improper after trimming: drop the extra leading terms
        num_s = num_s[num_s.size - den_s.size :]
    lead = den_s[0]
    num_s, den_s = num_s / lead, den_s / lead
    W = control.tf(num_s, den_s)
    # exact over-bound on the grid and at the asymptotes (absorbs factorisation round-off)
    wmag = np.abs(_tf_eval(num_s, den_s, omega))
    need = [float(np.max(mag / wmag))]
    w0 = abs(num_s[-1] / den_s[-1])
    if dc_magnitude > 0:
        need.append(float(dc_magnitude) / w0 if w0 > 0 else math.inf)
    winf = abs(num_s[0] / den_s[0]) if num_s.size == den_s.size else 0.0
    if hf_magnitude > 0:
        need.append(float(hf_magnitude) / winf if winf > 0 else math.inf)
    k = max(need)
    if not math.isfinite(k):
        raise CoverError(
            "the fitted weight has a zero at DC or is strictly proper although the target "
            "does not vanish there; raise the order or the floor"
        )
    if k > 1.0:
        W = control.tf(num_s * k * (1 + 1e-12), den_s)
    return W


# --------------------------------------------------------------------------------------------
# Cover fit and check
# --------------------------------------------------------------------------------------------


def default_check_omega(
    omega_fit: np.ndarray,
    *,
    density: int = 4,
    extend_decades: float = 1.0,
    lower: float = 1e-3,
    upper: float = 1e3,
) -> np.ndarray:
    """Verification grid: wider and denser than the fit grid.

    Log-spaced from ``min(lower, ω_min / 10**extend_decades)`` to
    ``max(upper, ω_max * 10**extend_decades)`` with ``density`` times the fit grid's points
    per decade (never fewer than 20 per decade). ``ω = 0`` and the high-frequency point are
    added by :func:`fit_cover`.
    """
    w = _as_omega(omega_fit, allow_zero=True)
    w = w[w > 0]
    if density < 1:
        raise ParameterError(f"check density must be >= 1, got {density}")
    lo = min(lower, float(w.min()) / 10.0**extend_decades)
    hi = max(upper, float(w.max()) * 10.0**extend_decades)
    decades_fit = max(math.log10(float(w.max()) / float(w.min())), 1e-9)
    per_decade = max(20.0, density * (w.size - 1) / decades_fit if w.size > 1 else 20.0)
    n = math.ceil(per_decade * math.log10(hi / lo)) + 1
    return np.geomspace(lo, hi, n)


def fit_cover(
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    *,
    kind: CoverKind = "output",
    order: int = 2,
    omega: np.ndarray | None = None,
    margin: float = 1.02,
    check_omega: np.ndarray | None = None,
    check_density: int = 4,
    hf_omega: float = 1e6,
    validation_family: Sequence[control.StateSpace] | None = None,
    refit_on_validation: bool = True,
    max_refits: int = 4,
    margin_growth: float = 1.03,
    split: Literal["left", "balanced"] = "left",
    passes: int = 1,
    tol_db: float = 0.1,
    floor: float = 1e-3,
    cover_tol: float = 1e-9,
    gap_tol: float = 1e-4,
    reference_gap_tol: float = 1e-3,
    g0_rcond_min: float = 1e-8,
    require_stable: bool = True,
) -> CoverResult:
    """Fit a diagonal ``ucover``-style uncertainty cover of a family and verify it.

    Parameters
    ----------
    G0 : control.StateSpace
        Nominal plant (square for the multiplicative kinds).
    family : sequence of control.StateSpace
        The perturbed plants (e.g. one closed-loop linearization per grid vertex).
    kind : {"output", "input", "additive"}, optional
        Uncertainty structure (module docstring); default output multiplicative.
    order : int, optional
        Order of each diagonal weight entry (default 2, as in the paper); ``0`` = constants.
    omega : array_like, optional
        Fit grid [rad/s], positive; default 61 points log-spaced over 1e-3 .. 1e3 (10 per
        decade; the check grid, not the fit grid, guarantees the cover between them).
    margin : float, optional
        Factor (≥ 1) on the per-frequency optimum before the rational fit.
    check_omega : array_like, optional
        Verification grid [rad/s]; default :func:`default_check_omega` with ``check_density``.
        ``ω = 0`` and ``hf_omega`` are always added.
    check_density : int, optional
        Check points per fit point (default grid only).
    hf_omega : float, optional
        Frequency [rad/s] standing for ``ω → ∞`` in the fit and the check.
    validation_family : sequence of control.StateSpace, optional
        Second family (random interior parameter vectors) checked on the check grid.
    refit_on_validation : bool, optional
        If the validation family is not covered, add its uncovered members to the fitted family
        and refit (logged in ``refit_log``).
    max_refits : int, optional
        Refits allowed before the final uniform scaling of the weights.
    margin_growth : float, optional
        Factor applied to the margin at each refit.
    split : {"left", "balanced"}, optional
        Target of the first ``W2`` fit: the one-sided optimum with ``W1 = I`` (``"left"``,
        default: ``W2`` carries the frequency shape) or the two-sided trace optimum
        (``"balanced"``). ``W1`` is then always fitted to the one-sided optimum given the
        fitted ``W2`` (module docstring).
    passes : int, optional
        Alternations (``W2`` given ``W1``, then ``W1`` given ``W2``) after the first pair.
    tol_db : float, optional
        Log-Chebyshev bisection tolerance [dB].
    floor : float, optional
        Relative floor of the fit targets (:func:`fit_magnitude_overbound`).
    cover_tol : float, optional
        A point is covered when its ratio is ``≤ 1 + cover_tol``.
    gap_tol : float, optional
        Relative duality gap of the per-frequency optima the weights are fitted to.
    reference_gap_tol : float, optional
        Relative duality gap of the two-sided reference optimum (``bound_fit``,
        ``conservatism_db``) when it is not itself a fit target (``split="left"``).
    g0_rcond_min : float, optional
        Smallest accepted reciprocal condition number of ``G0(jω)`` (multiplicative kinds).
    require_stable : bool, optional
        Reject unstable members (and an unstable ``G0``): with a stable ``Δ`` and a stable
        ``G0`` the uncertain set contains only stable plants, so a bounded ``|E(jω)|`` would not
        mean that an unstable member is covered.

    Returns
    -------
    CoverResult

    Raises
    ------
    CoverError
        Empty family, mismatched sizes, singular ``G0(jω)`` on a grid or a zero of ``G0`` on
        the imaginary axis, non-finite responses, unstable members (``require_stable``).
    ParameterError
        Invalid options (order < 0, margin < 1, unknown kind, bad grids).
    VerificationError
        The weights still fail the check after every refit.
    """
    t_start = time.perf_counter()
    timings = {"freqresp": 0.0, "optimum": 0.0, "rational_fit": 0.0, "check": 0.0}
    kind = _check_kind(kind)
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"order must be a non-negative integer, got {order!r}")
    if not (math.isfinite(margin) and margin >= 1.0):
        raise ParameterError(f"margin must be a finite number >= 1, got {margin!r}")
    if max_refits < 0:
        raise ParameterError(f"max_refits must be >= 0, got {max_refits}")
    if split not in ("left", "balanced"):
        raise ParameterError(f"split must be 'left' or 'balanced', got {split!r}")
    g0 = _as_ss_list([G0], what="G0")[0]
    fam = _as_ss_list(family, what="family")
    if kind != "additive":
        _check_no_imaginary_zeros(g0)
    if require_stable:
        _check_stable(g0, fam)
    w_fit = np.unique(_as_omega(np.geomspace(1e-3, 1e3, 61) if omega is None else omega, False))
    w_chk = (
        default_check_omega(w_fit, density=check_density)
        if check_omega is None
        else _as_omega(check_omega, allow_zero=True)
    )
    w_chk = np.unique(np.concatenate([[0.0], w_chk, [hf_omega]]))
    if hf_omega <= w_fit.max():
        raise ParameterError(f"hf_omega = {hf_omega:g} rad/s must exceed the largest fit frequency")

    t = time.perf_counter()
    w_ext = np.concatenate([[0.0], w_fit, [hf_omega]])
    E_ext = relative_errors(g0, fam, w_ext, kind, g0_rcond_min=g0_rcond_min)
    E_chk = relative_errors(g0, fam, w_chk, kind, g0_rcond_min=g0_rcond_min)
    timings["freqresp"] += time.perf_counter() - t

    val_fam = None if validation_family is None else _as_ss_list(validation_family, "validation")
    E_val = None
    log: list[str] = []
    cur_margin = float(margin)
    refits = 0
    W1: tuple[control.TransferFunction, ...] = ()
    W2: tuple[control.TransferFunction, ...] = ()
    d1 = d2 = np.empty((0, 0))
    chk: CoverCheck | None = None
    val: CoverCheck | None = None
    while True:
        t = time.perf_counter()
        # the two-sided optimum is the reference (bound_fit, conservatism) and, with
        # split="balanced", the first target; 1e-3 relative is ample for a reference
        ref_tol = gap_tol if split == "balanced" else max(gap_tol, reference_gap_tol)
        d1, d2 = optimal_scalings(E_ext, gap_tol=ref_tol)
        timings["optimum"] += time.perf_counter() - t
        W1, W2, t_opt, t_fit = _fit_weights(
            E_ext, w_ext, d1, d2, order, cur_margin, split, passes, tol_db, floor, gap_tol
        )
        timings["optimum"] += t_opt
        timings["rational_fit"] += t_fit
        t = time.perf_counter()
        chk = _check_errors(W1, W2, E_chk, w_chk, cover_tol)
        timings["check"] += time.perf_counter() - t
        failing = chk.ratio_per_omega > 1.0 + cover_tol
        trigger = ""
        new_members: list[control.StateSpace] = []
        if not failing.any() and val_fam is not None:
            t = time.perf_counter()
            if E_val is None:
                E_val = relative_errors(g0, val_fam, w_chk, kind, g0_rcond_min=g0_rcond_min)
            val = _check_errors(W1, W2, E_val, w_chk, cover_tol)
            timings["validation"] = timings.get("validation", 0.0) + time.perf_counter() - t
            if not val.covered and refit_on_validation:
                bad_v = np.flatnonzero(_per_member_max(W1, W2, E_val, w_chk) > 1 + cover_tol)
                new_members = [val_fam[i] for i in bad_v]
                failing = val.ratio_per_omega > 1.0 + cover_tol
                trigger = (
                    f"validation: {bad_v.size} of {len(val_fam)} samples not covered "
                    f"(max ratio {val.max_ratio:.4f}); they join the fitted family"
                )
        if not failing.any():
            break
        if refits >= max_refits:
            # last resort: uniform scaling, covers the check grid by construction
            worst = max(chk.max_ratio, val.max_ratio if (val and new_members) else 0.0)
            c = math.sqrt(worst) * (1.0 + 1e-6)
            W1 = tuple(w * c for w in W1)
            W2 = tuple(w * c for w in W2)
            log.append(f"final: both weights scaled by {c:.4f} (sqrt of max ratio {worst:.4f})")
            chk = _check_errors(W1, W2, E_chk, w_chk, cover_tol)
            if E_val is not None:
                val = _check_errors(W1, W2, E_val, w_chk, cover_tol)
            if not chk.covered or (val is not None and new_members and not val.covered):
                raise VerificationError(
                    f"the cover still fails after {refits} refits and a uniform scaling "
                    f"(max ratio {chk.max_ratio:.4f} at omega = {chk.worst_omega:.4g} rad/s); "
                    "try a higher order, a denser fit grid or a larger margin"
                )
            break
        refits += 1
        fails_w = w_chk[failing]
        fails_w = fails_w[(fails_w > 0) & (fails_w < hf_omega)]
        add = np.setdiff1d(fails_w, w_fit)
        if add.size > 40:
            add = add[np.linspace(0, add.size - 1, 40).round().astype(int)]
        if not trigger:
            trigger = (
                f"check: {int(np.sum(failing))} frequencies not covered "
                f"(max ratio {chk.max_ratio:.4f} at {chk.worst_omega:.4g} rad/s)"
            )
        cur_margin *= margin_growth
        log.append(f"refit {refits}: {trigger}; +{add.size} fit points, margin {cur_margin:.4f}")
        t = time.perf_counter()
        if new_members:
            fam = fam + new_members
            E_chk = relative_errors(g0, fam, w_chk, kind, g0_rcond_min=g0_rcond_min)
        w_fit = np.unique(np.concatenate([w_fit, add]))
        w_ext = np.concatenate([[0.0], w_fit, [hf_omega]])
        E_ext = relative_errors(g0, fam, w_ext, kind, g0_rcond_min=g0_rcond_min)
        timings["freqresp"] += time.perf_counter() - t
    assert chk is not None
    if val_fam is not None and val is None:
        t = time.perf_counter()
        E_val = relative_errors(g0, val_fam, w_chk, kind, g0_rcond_min=g0_rcond_min)
        val = _check_errors(W1, W2, E_val, w_chk, cover_tol)
        timings["validation"] = timings.get("validation", 0.0) + time.perf_counter() - t

    sl = slice(1, -1)  # drop the DC and HF pseudo-points
    b1, b2 = d1[sl], d2[sl]
    cons_entries: tuple[float, ...] = ()
    cons = float("nan")
    if b1.shape == b2.shape:
        prod_fit = _tf_magnitudes(W1, w_fit) * _tf_magnitudes(W2, w_fit)
        prod_opt = b1 * b2
        with np.errstate(divide="ignore", invalid="ignore"):
            gap = 20.0 * np.log10(prod_fit / prod_opt)
        gap = np.where(np.isfinite(gap), gap, np.nan)
        cons_entries = tuple(float(np.nanmedian(gap[:, k])) for k in range(gap.shape[1]))
        cons = float(np.nanmedian(gap))
    r_pos = chk.ratio_per_omega[chk.ratio_per_omega > 0]
    slack = float(np.median(-20.0 * np.log10(r_pos))) if r_pos.size else float("inf")
    timings["total"] = time.perf_counter() - t_start
    return CoverResult(
        kind=kind,
        W1=W1,
        W2=W2,
        omega_fit=w_fit,
        bound_fit=(b1, b2),
        covered_fraction=chk.covered_fraction,
        max_ratio=chk.max_ratio,
        check=chk,
        validation=val,
        conservatism_db=cons,
        conservatism_db_per_entry=cons_entries,
        slack_db=slack,
        order=int(order),
        margin=cur_margin,
        refits=refits,
        refit_log=tuple(log),
        timings=timings,
    )


def check_cover(
    cover: CoverResult,
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    omega: np.ndarray | None = None,
    *,
    cover_tol: float = 1e-9,
    g0_rcond_min: float = 1e-8,
) -> CoverCheck:
    """Check a cover against a family on a frequency grid.

    Parameters
    ----------
    cover : CoverResult
        The cover (its ``kind``, ``W1`` and ``W2`` are used).
    G0 : control.StateSpace
        Nominal plant.
    family : sequence of control.StateSpace
        Plants to check (the vertices, or random interior samples).
    omega : array_like, optional
        Frequencies [rad/s]; default the cover's check grid (which includes DC and the
        high-frequency point).
    cover_tol : float, optional
        A point is covered when ``σ̄(W2⁻¹ E W1⁻¹) ≤ 1 + cover_tol``.
    g0_rcond_min : float, optional
        See :func:`relative_errors`.

    Returns
    -------
    CoverCheck
    """
    w = cover.check.omega if omega is None else _as_omega(omega, allow_zero=True)
    E = relative_errors(G0, family, w, cover.kind, g0_rcond_min=g0_rcond_min)  # type: ignore[arg-type]
    if E.shape[2] != len(cover.W2) or E.shape[3] != len(cover.W1):
        raise CoverError(
            f"the family's errors are {E.shape[2]}x{E.shape[3]} but the cover has "
            f"{len(cover.W2)} W2 and {len(cover.W1)} W1 entries"
        )
    return _check_errors(cover.W1, cover.W2, E, w, cover_tol)


# --------------------------------------------------------------------------------------------
# Comparison with the paper and plot data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CoverComparison:
    """``|W1,kk W2,kk|`` at a few frequencies, ours vs. the paper's printed weights.

    Attributes
    ----------
    omega : numpy.ndarray
        Frequencies [rad/s], shape ``(F,)``.
    ours, paper : numpy.ndarray
        Products per frequency and joint, shape ``(F, n)``.
    """

    omega: np.ndarray
    ours: np.ndarray
    paper: np.ndarray

    def to_markdown(self, digits: int = 3) -> str:
        """Markdown table, one row per frequency, ``ours / paper`` per joint."""
        n = self.ours.shape[1]
        head = "| ω [rad/s] | " + " | ".join(f"joint {k + 1} ours / paper" for k in range(n))
        lines = [head + " |", "|---" * (n + 1) + "|"]
        for i, w in enumerate(self.omega):
            cells = [
                f"{self.ours[i, k]:.{digits}g} / {self.paper[i, k]:.{digits}g}" for k in range(n)
            ]
            lines.append(f"| {w:g} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def compare_weights(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    reference_w1: Sequence[TFCoeffs],
    reference_w2: Sequence[TFCoeffs],
    omega: Sequence[float] = (0.1, 1.0, 10.0, 100.0),
) -> CoverComparison:
    """``|W1,kk W2,kk|`` at ``omega`` [rad/s] for diagonal weights, beside reference weights
    given as ``(num, den)`` per joint (e.g. the paper's printed ones)."""
    w = _as_omega(np.asarray(omega, dtype=float), allow_zero=True)
    ours = _tf_magnitudes(W1, w) * _tf_magnitudes(W2, w)
    paper = _coeff_magnitudes(reference_w1, w) * _coeff_magnitudes(reference_w2, w)
    if paper.shape != ours.shape:
        raise ParameterError(
            f"the reference weights have {paper.shape[1]} entries, this cover {ours.shape[1]}"
        )
    return CoverComparison(omega=w, ours=ours, paper=paper)


@dataclass(frozen=True, eq=False)
class CoverResponse:
    """Data behind ``cover.png`` (computed here, plotted by :mod:`scara_robust.cover_plot`).

    Attributes
    ----------
    omega : numpy.ndarray
        Frequencies [rad/s], shape ``(F,)``.
    error_diag : numpy.ndarray
        ``|E_i,kk(jω)|`` per member, frequency and joint, shape ``(V, F, n)``.
    error_row : numpy.ndarray
        Euclidean norm of row ``k`` of ``E_i(jω)`` (includes the coupling), ``(V, F, n)``.
    bound : numpy.ndarray
        Fitted ``|W1,kk W2,kk|``, shape ``(F, n)``.
    optimum_omega : numpy.ndarray
        Fit frequencies of the per-frequency optimum.
    optimum : numpy.ndarray
        Per-frequency optimum product ``w1,kk w2,kk`` on ``optimum_omega``.
    paper : numpy.ndarray or None
        The paper's ``|W1,kk W2,kk|``, shape ``(F, n)``, or ``None``.
    max_ratio : numpy.ndarray
        ``max_i σ̄(W2⁻¹ E_i W1⁻¹)`` per frequency, shape ``(F,)``.
    """

    omega: np.ndarray
    error_diag: np.ndarray
    error_row: np.ndarray
    bound: np.ndarray
    optimum_omega: np.ndarray
    optimum: np.ndarray
    paper: np.ndarray | None
    max_ratio: np.ndarray


def cover_response(
    cover: CoverResult,
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    omega: np.ndarray | None = None,
    *,
    reference_w1: Sequence[TFCoeffs] | None = None,
    reference_w2: Sequence[TFCoeffs] | None = None,
) -> CoverResponse:
    """Compute what ``cover.png`` shows (see :class:`CoverResponse`)."""
    w = np.geomspace(1e-3, 1e3, 300) if omega is None else _as_omega(omega, allow_zero=False)
    E = relative_errors(G0, family, w, cover.kind)  # type: ignore[arg-type]
    n = min(E.shape[2], E.shape[3])
    diag = np.abs(np.diagonal(E, axis1=2, axis2=3))[..., :n]
    row = np.linalg.norm(E, axis=3)[..., :n]
    chk = _check_errors(cover.W1, cover.W2, E, w, 0.0)
    paper = None
    if reference_w1 is not None and reference_w2 is not None:
        if len(reference_w1) == n and len(reference_w2) == n:
            paper = _coeff_magnitudes(reference_w1, w) * _coeff_magnitudes(reference_w2, w)
    b1, b2 = cover.bound_fit
    return CoverResponse(
        omega=w,
        error_diag=diag,
        error_row=row,
        bound=cover.product_magnitude(w),
        optimum_omega=cover.omega_fit,
        optimum=b1[:, :n] * b2[:, :n],
        paper=paper,
        max_ratio=chk.ratio_per_omega,
    )


# --------------------------------------------------------------------------------------------
# Synthetic SCARA-like family (development and tests)
# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# Private helpers
# --------------------------------------------------------------------------------------------


def _check_kind(kind: str) -> CoverKind:
    if kind not in _KINDS:
        raise ParameterError(f"kind must be one of {_KINDS}, got {kind!r}")
    return kind  # type: ignore[return-value]


def _as_ss_list(systems: object, what: str) -> list[control.StateSpace]:
    if isinstance(systems, (control.StateSpace, control.TransferFunction)):
        items: list[object] = [systems]
    else:
        try:
            items = list(systems)  # type: ignore[call-overload]
        except TypeError as exc:
            raise CoverError(f"{what} must be a sequence of control.StateSpace") from exc
    if not items:
        raise CoverError(
            f"{what} is empty; the cover needs at least one plant (build the family with "
            "the linearization of every grid vertex)"
        )
    out = []
    for i, g in enumerate(items):
        if not isinstance(g, control.StateSpace):
            try:
                g = control.ss(g)
            except Exception as exc:
                raise CoverError(f"{what}[{i}] is not a state-space system: {exc}") from exc
        if not g.isctime():
            raise CoverError(f"{what}[{i}] is discrete-time; the cover works in continuous time")
        out.append(g)
    return out


def _as_omega(omega: object, allow_zero: bool) -> np.ndarray:
    w = np.asarray(omega, dtype=float).reshape(-1)
    if w.size == 0:
        raise ParameterError("the frequency grid is empty")
    if not np.all(np.isfinite(w)):
        raise ParameterError("the frequency grid contains non-finite values")
    if np.any(w < 0) or (not allow_zero and np.any(w == 0)):
        need = "non-negative" if allow_zero else "strictly positive"
        raise ParameterError(f"frequencies must be {need} [rad/s]")
    return w


def _check_invertible(G0w: np.ndarray, omega: np.ndarray, rcond_min: float) -> None:
    sv = np.linalg.svd(G0w, compute_uv=False)
    smax = sv[:, 0]
    rc = np.where(smax > 0, sv[:, -1] / np.where(smax > 0, smax, 1.0), 0.0)
    bad = np.flatnonzero(rc < rcond_min)
    if bad.size:
        raise CoverError(
            f"G0(jω) is singular (reciprocal condition {rc[bad[0]]:.2e} < {rcond_min:g}) at "
            f"omega = {omega[bad[0]]:.6g} rad/s, so the multiplicative error (G - G0) G0^-1 "
            "is undefined there; a nominal plant with a zero on the imaginary axis cannot "
            "carry a multiplicative cover (use kind='additive' or change G0)"
        )


def _check_no_imaginary_zeros(g0: control.StateSpace, rtol: float = 1e-8) -> None:
    """Reject a square ``G0`` with a transmission zero on the imaginary axis."""
    if g0.noutputs != g0.ninputs or g0.nstates == 0:
        return
    n, k = g0.nstates, g0.ninputs
    A, B, C, D = (np.asarray(M, dtype=float) for M in (g0.A, g0.B, g0.C, g0.D))
    M = np.block([[A, B], [C, D]])
    N = np.block([[np.eye(n), np.zeros((n, k))], [np.zeros((k, n)), np.zeros((k, k))]])
    from scipy.linalg import eigvals

    with np.errstate(all="ignore"):
        z = eigvals(M, N)
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))) if n else 1.0)
    z = z[np.isfinite(z) & (np.abs(z) < 1e8 * scale)]  # drop (numerically) infinite zeros
    on_axis = z[np.abs(z.real) <= rtol * np.maximum(np.abs(z), scale)]
    if on_axis.size:
        w = float(np.abs(on_axis[0].imag))
        raise CoverError(
            f"G0 has a transmission zero on the imaginary axis (s = {on_axis[0]:.6g}, "
            f"omega = {w:.6g} rad/s): G0(jω) is singular there and the multiplicative error "
            "is unbounded; use kind='additive' or a nominal plant without such zeros"
        )


def _check_stable(g0: control.StateSpace, fam: Sequence[control.StateSpace]) -> None:
    """Raise :class:`CoverError` if ``G0`` or a member has a pole with ``Re ≥ 0``."""
    for name, systems in (("G0", [g0]), ("family member", list(fam))):
        for i, g in enumerate(systems):
            if g.nstates == 0:
                continue
            re = float(np.max(np.linalg.eigvals(np.asarray(g.A, dtype=float)).real))
            if re >= 0.0:
                label = name if name == "G0" else f"{name} {i}"
                raise CoverError(
                    f"{label} is unstable (largest pole real part {re:.4g}); a cover with a "
                    "stable Δ around a stable G0 contains only stable plants, so it cannot "
                    "represent it. Stabilise the closed loop (gains, payload model) or pass "
                    "require_stable=False to fit the frequency-domain bound anyway"
                )


def _solve_or_inf(M: np.ndarray, B: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(M, B)
    except np.linalg.LinAlgError:
        return np.full(B.shape, np.inf + 0j)


def _initial_active_set(En: np.ndarray) -> np.ndarray:
    """Indices (F, K) of the vertices extreme in norm, diagonal entries, rows and columns."""
    absE2 = np.abs(En) ** 2  # (F, V, p, m)
    picks = [
        np.argmax(absE2.sum(axis=(2, 3)), axis=1)[:, None],
        np.argmax(np.diagonal(absE2, axis1=2, axis2=3), axis=1),
        np.argmax(absE2.sum(axis=3), axis=1),
        np.argmax(absE2.sum(axis=2), axis=1),
    ]
    return np.concatenate(picks, axis=1)


def _ratios(En: np.ndarray, a: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``σ̄(diag(√y) E diag(1/√a))`` for every frequency and vertex, shape (F, V).

    Exact wherever it decides ``≤ 1``; elsewhere the Frobenius upper bound (see
    :func:`_sigma_max`).
    """
    Z = En * np.sqrt(y)[:, None, :, None] / np.sqrt(a)[:, None, None, :]
    return _sigma_max(Z)


def _sigma_max(Z: np.ndarray, group_axis: int | None = None) -> np.ndarray:
    """Largest singular value over the last two axes, computed exactly only where needed.

    With the Gram matrix ``G = Z^H Z``: ``max_i G_ii ≤ σ̄² ≤ min(tr G, max_i Σ_j |G_ij|)``.
    The exact value (``eigvalsh``) is computed where these bounds straddle 1 (so the
    "covered" decision is exact) and, with ``group_axis``, wherever the point could attain
    the maximum along that axis (so the maxima are exact). Elsewhere the upper bound is
    returned.
    """
    if Z.shape[-1] == 1 or Z.shape[-2] == 1:
        return np.sqrt((np.abs(Z) ** 2).sum(axis=(-2, -1)))
    if Z.shape[-1] > Z.shape[-2]:
        Z = np.swapaxes(Z, -1, -2)
    G = np.conj(np.swapaxes(Z, -1, -2)) @ Z
    dG = np.diagonal(G, axis1=-2, axis2=-1).real
    upper2 = np.minimum(dG.sum(axis=-1), np.abs(G).sum(axis=-1).max(axis=-1))
    lower2 = dG.max(axis=-1)
    need = (upper2 > 1.0) & (lower2 <= 1.0)
    if group_axis is not None:
        need |= upper2 >= lower2.max(axis=group_axis, keepdims=True)
    out2 = upper2.copy()
    if np.any(need):
        out2[need] = np.linalg.eigvalsh(G[need])[..., -1]
    return np.sqrt(np.maximum(out2, 0.0))


def _cholesky(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unrolled, vectorised Cholesky ``S = L L^H`` of Hermitian matrices ``(..., m, m)``.

    Returns ``L``, ``ok`` (positive definite) and ``log det S``. numpy's batched routines call
    LAPACK once per 4x4 matrix and raise on the first failure; this loop over the (small)
    dimension works on the whole batch at once and reports failures per matrix.
    """
    m = S.shape[-1]
    L = np.zeros_like(S)
    ok = np.ones(S.shape[:-2], dtype=bool)
    logdet = np.zeros(S.shape[:-2])
    for j in range(m):
        Lj = L[..., j, :j]
        d2 = S[..., j, j].real - (np.abs(Lj) ** 2).sum(axis=-1)
        ok &= d2 > 0
        d = np.sqrt(np.where(d2 > 0, d2, 1.0))
        logdet += 2.0 * np.log(d)
        L[..., j, j] = d
        if j < m - 1:
            below = S[..., j + 1 :, j] - (L[..., j + 1 :, :j] * np.conj(Lj)[..., None, :]).sum(-1)
            L[..., j + 1 :, j] = below / d[..., None]
    return L, ok, logdet


def _hpd_inverse(L: np.ndarray) -> np.ndarray:
    """``S⁻¹ = L^-H L⁻¹`` from the Cholesky factor (vectorised forward substitution)."""
    m = L.shape[-1]
    X = np.zeros_like(L)  # X = L⁻¹ (lower triangular)
    eye = np.eye(m)
    for i in range(m):
        acc = eye[i] - (L[..., i, :i, None] * X[..., :i, :]).sum(axis=-2)
        X[..., i, :] = acc / L[..., i, i, None]
    return _mm(np.conj(np.swapaxes(X, -1, -2)), X)


def _mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Batched product of small matrices (faster than ``@`` for 4x4 stacks)."""
    return (A[..., :, :, None] * B[..., None, :, :]).sum(axis=-2)


def _barrier_trace(
    E: np.ndarray,
    *,
    one_sided: bool,
    gap_tol: float,
    newton_tol: float,
    max_newton: int,
    mu: float = 10.0,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    warm_factor: float = 1e-2,
) -> tuple[np.ndarray, np.ndarray]:
    """Log-barrier Newton method for ``min Σa + Σb  s.t.  [diag(a) E^H; E diag(b)] ⪰ 0``.

    ``E`` has shape (F, K, p, m) and is normalised so that ``max_k ||E_k||_F = 1``. The barrier
    ``−log det [diag(a) E^H; E diag(b)] = −Σ log b − log det(diag(a) − E^H diag(1/b) E)`` is
    evaluated through the m×m Schur complement (self-concordant, so Newton needs few steps).
    Every frequency follows its own central path (its own ``t``) and drops out of the batch
    when its duality gap ``K(m + p)/t`` is below ``gap_tol`` times its objective. With
    ``one_sided`` the ``b`` are fixed to 1. ``start = (a, y)`` is a strictly feasible warm
    start (e.g. the previous active-set round, scaled up); the path is then entered at
    ``warm_factor`` times the final ``t`` of a cold start instead of at the beginning.
    Returns ``a`` (F, m) and ``y = 1/b`` (F, p).
    """
    F, K, p, m = E.shape
    EH_all = np.conj(np.swapaxes(E, -1, -2))  # (F, K, m, p)
    # outer products of the rows of E, so that E^H diag(y) E = outer @ y
    outer_all = np.einsum("fkpi,fkpj->fkijp", np.conj(E), E).reshape(F, K * m * m, p)
    a = np.full((F, m), 2.0)
    b = np.ones((F, p))
    nv = m if one_sided else m + p
    m_bar = K * nv
    eye_m = np.eye(m)
    diag_p = np.arange(p)

    def objective(a_: np.ndarray, b_: np.ndarray) -> np.ndarray:
        return a_.sum(axis=1) + (0.0 if one_sided else b_.sum(axis=1))

    def slack(outer_: np.ndarray, a_: np.ndarray, b_: np.ndarray) -> np.ndarray:
        M = (outer_ @ (1.0 / b_)[:, :, None].astype(complex)).reshape(-1, K, m, m)
        return eye_m * a_[:, None, None, :] - M

    def barrier_value(
        outer_: np.ndarray, a_: np.ndarray, b_: np.ndarray, t_: np.ndarray
    ) -> np.ndarray:
        good = (a_.min(axis=1) > 0) & (b_.min(axis=1) > 0)
        b_safe = np.where(good[:, None], b_, 1.0)
        _, ok, ld = _cholesky(slack(outer_, np.where(good[:, None], a_, 1.0), b_safe))
        val = t_ * objective(a_, b_) - ld.sum(axis=1)
        if not one_sided:
            val = val - K * np.log(b_safe).sum(axis=1)
        return np.where(good & ok.all(axis=1), val, np.inf)

    t = m_bar / np.maximum(objective(a, b), 1e-12)
    if start is not None:
        a = np.array(start[0], dtype=float)
        b = 1.0 / np.asarray(start[1], dtype=float) if not one_sided else b
        t = np.maximum(t, warm_factor * m_bar / (gap_tol * objective(a, b)))
    done = np.zeros(F, dtype=bool)
    stalled = np.zeros(F, dtype=bool)
    beta_mem = np.full(F, 0.5)  # last accepted predictor length, per frequency
    for _ in range(60 * max_newton):
        act = np.flatnonzero(~done)
        if act.size == 0:
            break
        Ea, EHa, outer = E[act], EH_all[act], outer_all[act]
        aa, ba, ta = a[act], b[act], t[act]
        n_act = act.size

        Lc, _, ld_cur = _cholesky(slack(outer, aa, ba))
        Q = _hpd_inverse(Lc)  # (n, K, m, m)
        barrier_cur = -ld_cur.sum(axis=1) - (0.0 if one_sided else K * np.log(ba).sum(axis=1))
        obj_cur = objective(aa, ba)
        g = np.empty((n_act, nv))
        H = np.empty((n_act, nv, nv))
        g[:, :m] = ta[:, None] - np.einsum("fkjj->fj", Q).real
        H[:, :m, :m] = (np.abs(Q) ** 2).sum(axis=1)
        if not one_sided:
            ib = 1.0 / ba
            P = _mm(Q, EHa)  # (n, K, m, p)
            R = _mm(Ea, P)  # (n, K, p, p): E Q E^H
            Rd = np.einsum("fkii->fi", R).real
            g[:, m:] = ta[:, None] - K * ib - Rd * ib**2
            Hab = (np.abs(P) ** 2).sum(axis=1) * ib[:, None, :] ** 2
            H[:, :m, m:] = Hab
            H[:, m:, :m] = np.swapaxes(Hab, -1, -2)
            H[:, m:, m:] = (np.abs(R) ** 2).sum(axis=1) * ib[:, :, None] ** 2 * ib[:, None, :] ** 2
            H[:, m + diag_p, m + diag_p] += K * ib**2 + 2.0 * Rd * ib**3
        dz = -np.linalg.solve(H, g[..., None])[..., 0]
        lam2 = -(g * dz).sum(axis=1)
        centred = (lam2 / 2.0 <= newton_tol) | stalled[act]
        gap_ok = m_bar / ta < gap_tol * obj_cur
        done[act[centred & gap_ok]] = True

        # Newton step where not centred: inside the quadratic-convergence region (λ < 1/4) the
        # full step of a self-concordant function stays in the Dikin ellipsoid (feasible) and
        # decreases the barrier, take it as is; elsewhere backtrack (feasibility + Armijo)
        mv = np.flatnonzero(~centred)
        if mv.size:
            lam = np.sqrt(np.maximum(lam2[mv], 0.0))
            alpha = np.ones(mv.size)
            far = lam >= 0.25
            if far.any():
                rows = mv[far]
                dzf = dz[rows]
                val0 = ta[rows] * obj_cur[rows] + barrier_cur[rows]
                slope = (g[rows] * dzf).sum(axis=1)
                # start a few halvings above the guaranteed damped step 1/(1 + λ)
                af = np.minimum(1.0, 4.0 / (1.0 + lam[far]))
                okf = np.zeros(rows.size, dtype=bool)
                for _ in range(40):
                    a_new = aa[rows] + af[:, None] * dzf[:, :m]
                    b_new = ba[rows] if one_sided else ba[rows] + af[:, None] * dzf[:, m:]
                    val = barrier_value(outer[rows], a_new, b_new, ta[rows])
                    okf = val <= val0 + 0.25 * af * slope
                    if okf.all():
                        break
                    af = np.where(okf, af, 0.5 * af)
                stalled[act[rows[~okf]]] = True  # no representable decrease: centred enough
                alpha[far] = np.where(okf, af, 0.0)
            aa[mv] += alpha[:, None] * dz[mv, :m]
            if not one_sided:
                ba[mv] += alpha[:, None] * dz[mv, m:]

        # centred but not accurate enough: raise t, with a predictor step along the central
        # path. Its deviation from the optimum decays like 1/t (x(t) ≈ x* + C/t, so
        # C = −t² dx/dt with dx/dt = −H⁻¹ c), hence x(μt) ≈ x(t) − (1 − 1/μ) t H⁻¹ c; the
        # step is shortened until feasible and not worse
        up = np.flatnonzero(centred & ~gap_ok)
        if up.size:
            dx = -np.linalg.solve(H[up], np.ones((up.size, nv, 1)))[..., 0]
            dx *= ((1.0 - 1.0 / mu) * ta[up])[:, None]
            t_new = ta[up] * mu
            val_c = t_new * obj_cur[up] + barrier_cur[up]
            beta = np.minimum(1.0, 2.0 * beta_mem[act[up]])
            okp = np.zeros(up.size, dtype=bool)
            for _ in range(30):
                a_new = aa[up] + beta[:, None] * dx[:, :m]
                b_new = ba[up] if one_sided else ba[up] + beta[:, None] * dx[:, m:]
                okp = barrier_value(outer[up], a_new, b_new, t_new) <= val_c
                if okp.all():
                    break
                beta = np.where(okp, beta, 0.5 * beta)
            beta = np.where(okp, beta, 0.0)
            beta_mem[act[up]] = np.maximum(beta, 1.0 / 1024.0)
            aa[up] += beta[:, None] * dx[:, :m]
            if not one_sided:
                ba[up] += beta[:, None] * dx[:, m:]
            ta[up] = t_new
            stalled[act[up]] = False
        a[act], b[act], t[act] = aa, ba, ta
    return a, 1.0 / b


def _spectral_factor(c: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Stable, minimum-phase ``q(σ)`` with ``|q(jw)|² = Σ c_j w^(2j)``; highest power first."""
    c = np.asarray(c, dtype=float).copy()
    vals = np.abs(c[None, :] * xs[:, None] ** np.arange(c.size)).max(axis=0)
    keep = np.flatnonzero(vals > 1e-10 * vals.max())
    deg = int(keep.max()) if keep.size else 0
    c = c[: deg + 1]
    if deg == 0:
        return np.array([math.sqrt(max(c[0], 0.0))])
    # P(σ) = Σ c_j (−σ²)^j, coefficients highest power first
    P = np.zeros(2 * deg + 1)
    for j in range(deg + 1):
        P[2 * deg - 2 * j] = c[j] * (-1.0) ** j
    roots = np.roots(P)
    roots = roots[np.argsort(roots.real)][:deg]  # the left half (roots come in ± pairs)
    mag = np.maximum(np.abs(roots), 1e-300)
    near = roots.real > -1e-7 * mag
    roots = np.where(near, roots - 1e-6 * mag, roots)  # push axis roots strictly left
    q = np.real(np.poly(roots))
    # gain from a least-squares match on the spectral grid
    x_ref = np.sqrt(xs)
    qv = np.abs(np.polyval(q, 1j * x_ref)) ** 2
    Nv = np.polyval(c[::-1], xs)
    ok = (qv > 0) & (Nv > 0)
    k2 = float(np.median(Nv[ok] / qv[ok])) if ok.any() else abs(c[-1])
    return math.sqrt(max(k2, 0.0)) * q


def _tf_eval(num: np.ndarray, den: np.ndarray, omega: np.ndarray) -> np.ndarray:
    s = 1j * omega
    return np.polyval(num, s) / np.polyval(den, s)


def _tf_magnitudes(ws: Sequence[control.TransferFunction], omega: np.ndarray) -> np.ndarray:
    """``|W_k(jω)|`` for a tuple of SISO weights; ``ω = ∞`` gives the high-frequency gain."""
    out = np.empty((np.size(omega), len(ws)))
    for k, w in enumerate(ws):
        num, den = tf_coeffs(w)
        out[:, k] = np.abs(_tf_eval(np.array(num), np.array(den), np.asarray(omega)))
    return out


def _coeff_magnitudes(coeffs: Sequence[TFCoeffs], omega: np.ndarray) -> np.ndarray:
    out = np.empty((np.size(omega), len(coeffs)))
    for k, (num, den) in enumerate(coeffs):
        out[:, k] = np.abs(_tf_eval(np.array(num), np.array(den), omega))
    return out


def _fit_entries(
    w_ext: np.ndarray, d: np.ndarray, order: int, margin: float, tol_db: float, floor: float
) -> tuple[control.TransferFunction, ...]:
    """One rational over-bound per column of ``d`` (rows: DC, fit grid..., HF)."""
    w = w_ext[1:-1]
    return tuple(
        fit_magnitude_overbound(
            w,
            margin * d[1:-1, k],
            order,
            dc_magnitude=margin * d[0, k],
            hf_magnitude=margin * d[-1, k],
            tol_db=tol_db,
            floor=floor,
        )
        for k in range(d.shape[1])
    )


def _fit_weights(
    E_ext: np.ndarray,
    w_ext: np.ndarray,
    d1: np.ndarray,
    d2: np.ndarray,
    order: int,
    margin: float,
    split: str,
    passes: int,
    tol_db: float,
    floor: float,
    gap_tol: float,
) -> tuple[
    tuple[control.TransferFunction, ...], tuple[control.TransferFunction, ...], float, float
]:
    """Fit W2, then W1 to the one-sided optimum given the fitted W2 (alternating ``passes``).

    ``w_ext`` = [0, fit grid..., hf]. ``split="left"`` starts from the one-sided optimum of
    ``W2`` with ``W1 = I`` (``W2`` carries the shape, ``W1`` the correction), ``"balanced"`` from
    the two-sided trace optimum ``(d1, d2)``. Returns the weights and the time spent in
    per-frequency optima and in rational fits.
    """
    t_fit = 0.0
    t_opt = 0.0
    EH = np.conj(np.swapaxes(E_ext, -1, -2))
    if split == "left":
        t = time.perf_counter()
        d2, _ = optimal_scalings(EH, w2_fixed=np.ones(d1.shape), gap_tol=gap_tol)
        t_opt += time.perf_counter() - t
    t = time.perf_counter()
    W2 = _fit_entries(w_ext, d2, order, margin, tol_db, floor)
    t_fit += time.perf_counter() - t
    W1: tuple[control.TransferFunction, ...] = ()
    for k in range(max(1, passes)):
        if k > 0:  # W2 again, given the fitted W1
            t = time.perf_counter()
            d2, _ = optimal_scalings(EH, w2_fixed=_tf_magnitudes(W1, w_ext), gap_tol=gap_tol)
            t_opt += time.perf_counter() - t
            t = time.perf_counter()
            W2 = _fit_entries(w_ext, d2, order, margin, tol_db, floor)
            t_fit += time.perf_counter() - t
        t = time.perf_counter()
        d1, _ = optimal_scalings(E_ext, w2_fixed=_tf_magnitudes(W2, w_ext), gap_tol=gap_tol)
        t_opt += time.perf_counter() - t
        t = time.perf_counter()
        W1 = _fit_entries(w_ext, d1, order, margin, tol_db, floor)
        t_fit += time.perf_counter() - t
    return W1, W2, t_opt, t_fit


def _check_errors(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    E: np.ndarray,
    omega: np.ndarray,
    cover_tol: float,
) -> CoverCheck:
    ratio = _ratio_array(W1, W2, E, omega)  # (V, F)
    covered = ratio <= 1.0 + cover_tol
    v, f = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    dc = omega == 0
    hf = omega == omega.max()
    return CoverCheck(
        covered_fraction=float(covered.mean()),
        max_ratio=float(ratio.max()),
        worst_vertex=int(v),
        worst_omega=float(omega[f]),
        n_points=int(ratio.size),
        dc_max_ratio=float(ratio[:, dc].max()) if dc.any() else float("nan"),
        hf_max_ratio=float(ratio[:, hf].max()),
        omega=np.asarray(omega, dtype=float),
        ratio_per_omega=ratio.max(axis=0),
    )


def _ratio_array(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    E: np.ndarray,
    omega: np.ndarray,
) -> np.ndarray:
    m1 = _tf_magnitudes(W1, omega)  # (F, m)
    m2 = _tf_magnitudes(W2, omega)  # (F, p)
    if np.all(np.isfinite(m1) & (m1 > 0)) and np.all(np.isfinite(m2) & (m2 > 0)):
        scale = (1.0 / m2)[:, :, None] * (1.0 / m1)[:, None, :]  # (F, p, m)
        return _sigma_max(E * scale[None], group_axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        Z = E / m2[None, :, :, None] / m1[None, :, None, :]
    Z = np.where(np.isfinite(Z), Z, np.where(E == 0, 0.0, np.inf))
    if not np.all(np.isfinite(Z)):
        r = np.full(Z.shape[:2], np.inf)
        fin = np.all(np.isfinite(Z), axis=(2, 3))
        r[fin] = _sigma_max(Z[fin])
        return r
    return _sigma_max(Z, group_axis=0)


def _per_member_max(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    E: np.ndarray,
    omega: np.ndarray,
) -> np.ndarray:
    return _ratio_array(W1, W2, E, omega).max(axis=1)
