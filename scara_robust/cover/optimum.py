"""Per-frequency optimal diagonal scalings of a set of error matrices (the tightest cover).

At every frequency, with ``X1 = |W1|²`` and ``X2 = |W2|²`` diagonal and positive, the cover
condition ``σ̄(W2⁻¹ E_i W1⁻¹) ≤ 1`` is the linear matrix inequality ``E_i^H X2⁻¹ E_i ⪯ X1``.
:func:`optimal_scalings` returns the feasible pair minimising ``tr X1 + tr X2`` (the problem
of Balas, Packard and Seiler, 2009), or the one-sided optimum with ``X2`` fixed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import CoverError, ParameterError
from .barrier import barrier_trace
from .settings import ScalingSettings
from .sigma import sigma_max

__all__ = ["OptimalScalings", "optimal_scalings"]


@dataclass(frozen=True, eq=False)
class OptimalScalings:
    """Per-frequency optimal diagonal scalings (:func:`optimal_scalings`).

    Attributes
    ----------
    w1 : numpy.ndarray
        ``|W1|`` per frequency, shape ``(F, m)`` (the input side of ``Δ``: scales columns).
    w2 : numpy.ndarray
        ``|W2|`` per frequency, shape ``(F, p)`` (the output side: scales rows); the fixed
        magnitudes of a one-sided problem.
    rounds : int
        Active-set rounds that were run.
    timings : dict
        Wall-clock seconds (``total``).
    """

    w1: np.ndarray
    w2: np.ndarray
    rounds: int
    timings: dict[str, float] = field(default_factory=dict)


def optimal_scalings(
    E: np.ndarray,
    *,
    w2_fixed: np.ndarray | None = None,
    settings: ScalingSettings | None = None,
) -> OptimalScalings:
    """Per-frequency optimal diagonal scalings of a set of error matrices.

    Solves, at every frequency independently,
    ``min tr X1 + tr X2  s.t.  E_i^H X2⁻¹ E_i ⪯ X1  for all i``, ``X1, X2`` diagonal positive,
    and returns ``|W1| = sqrt(diag X1)``, ``|W2| = sqrt(diag X2)``, so that
    ``σ̄(W2⁻¹ E_i W1⁻¹) ≤ 1``. With ``w2_fixed`` given, ``X2 = diag(w2_fixed²)`` is fixed and
    only ``X1`` is optimised (one-sided problem).

    An active-set loop keeps the barrier problem small: it starts from the vertices that are
    extreme in norm, a diagonal entry, a row or a column of ``E_i``, solves
    (:func:`~scara_robust.cover.barrier.barrier_trace`), checks every vertex and re-solves the
    frequencies with violators, adding the worst of them. At most ``m + p`` constraints are
    active at an optimum. Every barrier iterate is strictly feasible, so the bound is a valid
    cover of every vertex, at most ``gap_tol`` (relative, on the trace) above the optimum.

    Parameters
    ----------
    E : numpy.ndarray
        Complex array ``(V, F, p, m)`` (vertices, frequencies, rows, columns).
    w2_fixed : numpy.ndarray, optional
        Fixed ``|W2|`` magnitudes, shape ``(F, p)``, strictly positive.
    settings : ScalingSettings, optional
        Tolerances (default :class:`~scara_robust.cover.ScalingSettings`).

    Returns
    -------
    OptimalScalings

    Raises
    ------
    ParameterError
        ``E`` or ``w2_fixed`` of the wrong shape, or ``w2_fixed`` not positive.
    CoverError
        No vertex or frequency, or non-finite error matrices.
    """
    t0 = time.perf_counter()
    cfg = ScalingSettings() if settings is None else settings
    E = np.asarray(E)
    if E.ndim != 4:
        raise ParameterError(f"E must have shape (V, F, p, m), got {E.shape}")
    V, F, p, _ = E.shape
    if V == 0 or F == 0:
        raise CoverError("optimal_scalings needs at least one vertex and one frequency")
    if not np.all(np.isfinite(E)):
        raise CoverError("the error matrices contain non-finite values")
    one_sided = w2_fixed is not None
    w2f = np.empty((F, p))
    if one_sided:
        w2f = np.asarray(w2_fixed, dtype=float)
        if w2f.shape != (F, p) or not np.all(w2f > 0):
            raise ParameterError(f"w2_fixed must be positive with shape {(F, p)}")
        E = E / w2f[None, :, :, None]
    En, scale, zero = _normalised(E, cfg.regularization)
    a, y, rounds = _active_set_solve(En, ~zero, one_sided, cfg)
    # undo the normalisation E = sqrt(scale) En: one-sided (X2 fixed) X1 = scale An; two-sided
    # the problem is homogeneous, (X1, X2) -> c (X1, X2) for E -> c E, so c = sqrt(scale)
    c = scale[:, None] if one_sided else np.sqrt(scale)[:, None]
    w1 = np.sqrt(a * c)
    w2 = w2f if one_sided else np.sqrt(c / y)
    w1[zero] = 0.0
    if not one_sided:
        w2[zero] = 0.0
    return OptimalScalings(w1, w2, rounds, {"total": time.perf_counter() - t0})


def _normalised(E: np.ndarray, regularization: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F, V + 1, p, m)`` matrices with ``max_i ||E_i||_F = 1``, the regulariser last.

    Returns the normalised stack, the squared scale per frequency and the frequencies where
    every ``E_i`` vanishes.
    """
    F, p, m = E.shape[1:]
    EwF = np.ascontiguousarray(np.swapaxes(E, 0, 1))  # (F, V, p, m)
    fro2 = np.sum(np.abs(EwF) ** 2, axis=(2, 3))  # (F, V)
    scale = fro2.max(axis=1)  # (F,)
    zero = scale <= 0
    scale_safe = np.where(zero, 1.0, scale)
    En = EwF / np.sqrt(scale_safe)[:, None, None, None]
    En[zero] = 0.0
    reg = np.full((F, 1, p, m), regularization / math.sqrt(p * m), dtype=complex)
    return np.concatenate([En, reg], axis=1), scale, zero


def _active_set_solve(
    En: np.ndarray, todo: np.ndarray, one_sided: bool, cfg: ScalingSettings
) -> tuple[np.ndarray, np.ndarray, int]:
    """``a (F, m)``, ``y (F, p)`` feasible for every vertex of ``En``, and the rounds run.

    ``todo`` marks the frequencies to solve (the others keep ``a = y = 1``).
    """
    F, V1, p, m = En.shape
    V = V1 - 1
    idx = np.concatenate([_initial_active_set(En[:, :-1]), np.full((F, 1), V)], axis=1)
    a = np.ones((F, m))
    y = np.ones((F, p))
    todo = todo.copy()
    warm: tuple[np.ndarray, np.ndarray] | None = None
    rounds = 0
    for _ in range(cfg.max_rounds):
        sel = np.flatnonzero(todo)
        if sel.size == 0:
            break
        rounds += 1
        Esub = np.take_along_axis(En[sel], idx[sel][:, :, None, None], axis=1)
        start = None if warm is None else (warm[0][sel], warm[1][sel])
        a_s, y_s = barrier_trace(Esub, one_sided=one_sided, settings=cfg, start=start)
        a[sel], y[sel] = a_s, y_s
        ratio = _ratios(En[sel], a_s, y_s)  # (S, V + 1)
        viol = ratio > 1.0 + cfg.feas_tol
        bad = viol.any(axis=1)
        todo[:] = False
        todo[sel[bad]] = True
        if not bad.any():
            break
        # warm start: this round, scaled up to be strictly feasible again
        worst = ratio.max(axis=1)
        a_warm = a.copy()
        a_warm[sel] = a_s * (np.maximum(worst, 1.0) ** 2 * 1.05)[:, None]
        warm = (a_warm, y.copy())
        # re-solve only the frequencies with violations, with their worst violators added
        order = np.argsort(-ratio, axis=1)[:, : cfg.add_per_round]
        keep = np.take_along_axis(viol, order, axis=1)
        new_cols = np.repeat(idx[:, :1], cfg.add_per_round, axis=1)
        new_cols[sel] = np.where(keep, order, new_cols[sel])
        idx = np.concatenate([idx, new_cols], axis=1)
    if todo.any():  # rounds exhausted: scale X1 until the remaining violations vanish
        sel = np.flatnonzero(todo)
        ratio = _ratios(En[sel], a[sel], y[sel])
        worst = np.maximum(ratio.max(axis=1), 1.0)
        a[sel] = a[sel] * worst[:, None] ** 2 * (1.0 + cfg.feas_tol)
    return a, y, rounds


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

    Exact wherever it decides ``≤ 1``; elsewhere an upper bound
    (:func:`~scara_robust.cover.sigma.sigma_max`).
    """
    Z = En * np.sqrt(y)[:, None, :, None] / np.sqrt(a)[:, None, None, :]
    return sigma_max(Z)
