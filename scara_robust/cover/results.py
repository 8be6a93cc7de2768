"""The results of the cover: its check on a frequency grid and the fitted cover itself."""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from ..errors import ParameterError
from ..lti.tf import TFCoeffs, tf_coeffs
from .magnitudes import tf_magnitudes

__all__ = ["CoverCheck", "CoverResult"]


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
        (``hf_omega``, the stand-in for ``ω → ∞``, in :func:`~scara_robust.cover.fit_cover`).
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
        ``"output"``, ``"input"`` or ``"additive"`` (see :func:`~scara_robust.cover.fit_cover`).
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
        """``|W1,kk(jω) W2,kk(jω)|`` for square covers, shape ``(F, n)``; ``omega`` [rad/s]."""
        omega = np.asarray(omega, dtype=float)
        m1 = tf_magnitudes(self.W1, omega)
        m2 = tf_magnitudes(self.W2, omega)
        if m1.shape != m2.shape:
            raise ParameterError(
                "the product |W1,kk W2,kk| needs square weights; this cover has "
                f"{m1.shape[1]} W1 entries and {m2.shape[1]} W2 entries"
            )
        return m1 * m2
