"""Former single module of the cover; its names now live in :mod:`scara_robust.cover`.

``from scara_robust.cover.core import fit_cover`` still works, with a ``DeprecationWarning``,
for code written against it; import from ``scara_robust.cover`` instead.
"""

from __future__ import annotations

import warnings
from typing import Any

from .. import cover

#: The names this module used to define.
MOVED = (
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
)


def __getattr__(name: str) -> Any:
    if name not in MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(
        f"scara_robust.cover.core.{name} is deprecated; import it from scara_robust.cover",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(cover, name)
