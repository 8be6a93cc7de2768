"""The cover check: ``σ̄(W2⁻¹(jω) E_i(jω) W1⁻¹(jω)) ≤ 1`` at every member and check frequency.

The one place that decides what "covered" means (:func:`covered_points`); the fit, the
validation and :func:`check_cover` all use it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import control
import numpy as np

from ..errors import CoverError, ParameterError
from .freqresp import relative_errors
from .inputs import as_omega
from .magnitudes import tf_magnitudes
from .results import CoverCheck, CoverResult
from .sigma import SigmaMax, sigma_max

__all__ = [
    "Ratios",
    "check_cover",
    "cover_ratios",
    "coverage",
    "coverage_of_ratios",
    "covered_points",
    "default_check_omega",
]


def covered_points(ratio: np.ndarray, cover_tol: float) -> np.ndarray:
    """``ratio ≤ 1 + cover_tol`` elementwise: the points a cover covers."""
    return ratio <= 1.0 + cover_tol


def default_check_omega(
    omega_fit: np.ndarray,
    *,
    density: int = 4,
    extend_decades: float = 1.0,
    lower: float = 1e-3,
    upper: float = 1e3,
) -> np.ndarray:
    """Verification grid [rad/s]: wider and denser than the fit grid.

    Log-spaced from ``min(lower, ω_min / 10**extend_decades)`` to
    ``max(upper, ω_max * 10**extend_decades)`` with ``density`` times the fit grid's points
    per decade (never fewer than 20 per decade). ``ω = 0`` and the high-frequency point are
    added by :func:`~scara_robust.cover.fit_cover`.

    Parameters
    ----------
    omega_fit : array_like
        Fit grid [rad/s]; its zero entries are ignored.
    density : int, optional
        Check points per fit point.
    extend_decades : float, optional
        Decades beyond the fit grid on each side.
    lower, upper : float, optional
        The grid spans at least ``lower .. upper`` [rad/s].
    """
    w = as_omega(omega_fit, allow_zero=True)
    w = w[w > 0]
    if density < 1:
        raise ParameterError(f"check density must be >= 1, got {density}")
    lo = min(lower, float(w.min()) / 10.0**extend_decades)
    hi = max(upper, float(w.max()) * 10.0**extend_decades)
    decades_fit = max(math.log10(float(w.max()) / float(w.min())), 1e-9)
    per_decade = max(20.0, density * (w.size - 1) / decades_fit if w.size > 1 else 20.0)
    n = math.ceil(per_decade * math.log10(hi / lo)) + 1
    return np.geomspace(lo, hi, n)


def cover_ratios(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    E: np.ndarray,
    omega: np.ndarray,
) -> np.ndarray:
    """``σ̄(W2⁻¹(jω) E_i(jω) W1⁻¹(jω))`` per member and frequency, shape ``(V, F)``.

    ``W2`` scales the rows (output side of ``Δ``), ``W1`` the columns (input side). Exact
    wherever it decides "covered" and at each frequency's maximum over the members
    (:func:`~scara_robust.cover.sigma.sigma_max`); a zero weight gives ``inf`` unless the
    error vanishes there too.
    """
    return Ratios(W1, W2, E, omega).per_frequency()


class Ratios:
    """The ratios of :func:`cover_ratios`, with the exact maxima computed on demand.

    :meth:`overall` is exact where "covered" is decided and at the overall maximum only, which
    is all a failing check needs; :meth:`per_frequency` adds each frequency's maximum.
    """

    def __init__(
        self,
        W1: Sequence[control.TransferFunction],
        W2: Sequence[control.TransferFunction],
        E: np.ndarray,
        omega: np.ndarray,
    ) -> None:
        m1 = tf_magnitudes(W1, omega)  # (F, m)
        m2 = tf_magnitudes(W2, omega)  # (F, p)
        self._fixed: np.ndarray | None = None
        if np.all(np.isfinite(m1) & (m1 > 0)) and np.all(np.isfinite(m2) & (m2 > 0)):
            scale = (1.0 / m2)[:, :, None] * (1.0 / m1)[:, None, :]  # (F, p, m)
            self._sigma = SigmaMax(E * scale[None])
            return
        with np.errstate(divide="ignore", invalid="ignore"):
            Z = E / m2[None, :, :, None] / m1[None, :, None, :]
        Z = np.where(np.isfinite(Z), Z, np.where(E == 0, 0.0, np.inf))
        if not np.all(np.isfinite(Z)):
            r = np.full(Z.shape[:2], np.inf)
            fin = np.all(np.isfinite(Z), axis=(2, 3))
            r[fin] = sigma_max(Z[fin])
            self._fixed = r
            return
        self._sigma = SigmaMax(Z)

    def overall(self) -> np.ndarray:
        """Ratios ``(V, F)`` exact where they decide "covered" and at their overall maximum."""
        if self._fixed is not None:
            return self._fixed
        return self._sigma.exact_maxima(None).values

    def per_frequency(self) -> np.ndarray:
        """Ratios ``(V, F)`` exact also at each frequency's maximum over the members."""
        if self._fixed is not None:
            return self._fixed
        return self._sigma.exact_maxima(0).values


def coverage(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    E: np.ndarray,
    omega: np.ndarray,
    cover_tol: float,
) -> CoverCheck:
    """Check weights against error matrices ``E`` ``(V, F, p, m)`` on ``omega`` [rad/s]."""
    return coverage_of_ratios(cover_ratios(W1, W2, E, omega), omega, cover_tol)


def coverage_of_ratios(ratio: np.ndarray, omega: np.ndarray, cover_tol: float) -> CoverCheck:
    """The :class:`CoverCheck` of ratios ``(V, F)`` from :func:`cover_ratios` on ``omega``."""
    covered = covered_points(ratio, cover_tol)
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
        See :func:`~scara_robust.cover.relative_errors`.

    Returns
    -------
    CoverCheck
    """
    w = cover.check.omega if omega is None else as_omega(omega, allow_zero=True)
    E = relative_errors(G0, family, w, cover.kind, g0_rcond_min=g0_rcond_min)  # type: ignore[arg-type]
    if E.shape[2] != len(cover.W2) or E.shape[3] != len(cover.W1):
        raise CoverError(
            f"the family's errors are {E.shape[2]}x{E.shape[3]} but the cover has "
            f"{len(cover.W2)} W2 and {len(cover.W1)} W1 entries"
        )
    return coverage(cover.W1, cover.W2, E, w, cover_tol)
