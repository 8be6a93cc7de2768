"""Uncertainty covers of a family of linear models (``ucover``-style), and their check.

One concept per module: :mod:`~.freqresp` (frequency responses and relative errors),
:mod:`~.optimum` and :mod:`~.barrier` (the per-frequency optimal scalings), :mod:`~.overbound`
(rational over-bounds), :mod:`~.fit` (the fit and refit loop), :mod:`~.check` (what "covered"
means), :mod:`~.settings`, :mod:`~.results`, :mod:`~.compare` and :mod:`~.response` (figure
data). The method is described in ``docs/cover.md``.
"""

from __future__ import annotations

from .check import check_cover, default_check_omega
from .compare import CoverComparison, compare_weights
from .fit import fit_cover
from .freqresp import batch_freqresp, relative_errors
from .inputs import CoverKind
from .optimum import OptimalScalings, optimal_scalings
from .overbound import fit_magnitude_overbound
from .response import CoverResponse, cover_response
from .results import CoverCheck, CoverResult
from .settings import CoverSettings, OverboundSettings, ScalingSettings

__all__ = [
    "CoverCheck",
    "CoverComparison",
    "CoverKind",
    "CoverResponse",
    "CoverResult",
    "CoverSettings",
    "OptimalScalings",
    "OverboundSettings",
    "ScalingSettings",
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
