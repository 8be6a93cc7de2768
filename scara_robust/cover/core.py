"""Former single module of the cover; its names now live in :mod:`scara_robust.cover`.

Importing ``scara_robust.cover.core`` still works (with a ``DeprecationWarning``) for code
written against it; import from ``scara_robust.cover`` instead.
"""

from __future__ import annotations

import warnings

from . import (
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

warnings.warn(
    "scara_robust.cover.core is deprecated; import these names from scara_robust.cover",
    DeprecationWarning,
    stacklevel=2,
)
