"""Uncertainty covers of a family of linear models (``ucover``-style), and their check."""

from __future__ import annotations

from .core import (
    CoverCheck,
    CoverComparison,
    CoverResponse,
    CoverResult,
    batch_freqresp,
    check_cover,
    compare_weights,
    cover_response,
    default_check_omega,
    fit_cover,
    fit_magnitude_overbound,
    optimal_scalings,
    relative_errors,
)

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
