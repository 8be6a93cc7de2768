"""The data behind ``cover.png``: errors of a family, the cover's bound and its ratio.

Computed here; :mod:`scara_robust.render.cover_plot` draws it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from ..lti.tf import TFCoeffs
from .check import coverage
from .freqresp import relative_errors
from .inputs import as_omega
from .magnitudes import coeff_magnitudes
from .results import CoverResult

__all__ = ["CoverResponse", "cover_response"]


@dataclass(frozen=True, eq=False)
class CoverResponse:
    """Data behind ``cover.png`` (plotted by :mod:`scara_robust.render.cover_plot`).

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
        The reference's ``|W1,kk W2,kk|``, shape ``(F, n)``, or ``None``.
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
    """Compute what ``cover.png`` shows (see :class:`CoverResponse`).

    Parameters
    ----------
    cover : CoverResult
        The fitted cover.
    G0 : control.StateSpace
        Nominal plant.
    family : sequence of control.StateSpace
        The members to draw (usually the grid vertices).
    omega : array_like, optional
        Frequencies [rad/s], positive; default 300 points over 1e-3 .. 1e3.
    reference_w1, reference_w2 : sequence of (num, den), optional
        Reference weights whose ``|W1,kk W2,kk|`` is drawn too (e.g. the paper's printed ones);
        ignored unless both have one entry per joint.
    """
    w = np.geomspace(1e-3, 1e3, 300) if omega is None else as_omega(omega, allow_zero=False)
    E = relative_errors(G0, family, w, cover.kind)  # type: ignore[arg-type]
    n = min(E.shape[2], E.shape[3])
    diag = np.abs(np.diagonal(E, axis1=2, axis2=3))[..., :n]
    row = np.linalg.norm(E, axis=3)[..., :n]
    chk = coverage(cover.W1, cover.W2, E, w, 0.0)
    paper = None
    if reference_w1 is not None and reference_w2 is not None:
        if len(reference_w1) == n and len(reference_w2) == n:
            paper = coeff_magnitudes(reference_w1, w) * coeff_magnitudes(reference_w2, w)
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
