"""Knobs of the cover, as frozen settings with documented defaults.

:class:`CoverSettings` configures :func:`~scara_robust.cover.fit_cover`; it builds the
:class:`ScalingSettings` of the per-frequency optimum and the :class:`OverboundSettings` of the
rational fits it runs. Invalid values raise :class:`~scara_robust.errors.ParameterError` when
the settings are made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ..errors import ParameterError
from .inputs import check_order

__all__ = ["CoverSettings", "OverboundSettings", "ScalingSettings"]


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")


def _at_least(name: str, value: int, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ParameterError(f"{name} must be an integer >= {low}, got {value!r}")


@dataclass(frozen=True)
class ScalingSettings:
    """Tolerances of the per-frequency optimum (:func:`~scara_robust.cover.optimal_scalings`).

    Attributes
    ----------
    gap_tol : float
        Relative duality gap of the barrier method on ``tr(X1 + X2)`` (default ``1e-5``).
        Every iterate is strictly feasible, so the bounds err on the safe side; an entry that is
        a small share ``r`` of the trace is accurate to about ``gap_tol / r`` relative.
    feas_tol : float
        A vertex counts as violated when its ratio exceeds ``1 + feas_tol`` (``1e-9``).
    add_per_round : int
        Violated vertices added per frequency and active-set round (6).
    max_rounds : int
        Active-set rounds (12); if violations remain, ``X1`` is scaled up until they vanish.
    newton_tol : float
        Newton decrement (``λ²/2``) below which a centring step is converged (``1e-5``).
    max_newton : int
        Newton iterations per centring step (50); the whole path gets ``60 * max_newton``.
    regularization : float
        Relative size of an extra constraint matrix (all entries equal) added at every
        frequency, so that the optimum exists even when a row or column of every ``E_i``
        vanishes (e.g. at DC); its effect on the bounds is of this relative size (``1e-7``).
    path_growth : float
        Factor on the barrier parameter ``t`` between centring steps (10).
    warm_factor : float
        A warm start enters the central path at this factor times the final ``t`` of a cold
        start (``1e-2``).
    """

    gap_tol: float = 1e-5
    feas_tol: float = 1e-9
    add_per_round: int = 6
    max_rounds: int = 12
    newton_tol: float = 1e-5
    max_newton: int = 50
    regularization: float = 1e-7
    path_growth: float = 10.0
    warm_factor: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("gap_tol", "feas_tol", "newton_tol", "regularization", "warm_factor"):
            _positive(name, getattr(self, name))
        for name in ("add_per_round", "max_rounds", "max_newton"):
            _at_least(name, getattr(self, name), 1)
        if not (math.isfinite(self.path_growth) and self.path_growth > 1):
            raise ParameterError(
                f"path_growth must be a finite number > 1, got {self.path_growth!r}"
            )


@dataclass(frozen=True)
class OverboundSettings:
    """Tolerances of a rational over-bound (:func:`~scara_robust.cover.fit_magnitude_overbound`).

    Attributes
    ----------
    tol_db : float
        Bisection tolerance on the log-Chebyshev level [dB of magnitude] (default 0.1).
    floor : float
        Targets below ``floor * max(magnitude)`` are raised to it (default ``1e-3``); keeps the
        dynamic range and the LP conditioning finite and only adds conservatism.
    spectral_points : int
        Grid points on which ``N, D > 0`` is imposed (60).
    spectral_extend_decades : float
        That grid extends this many decades beyond the fit grid on each side (2).
    """

    tol_db: float = 0.1
    floor: float = 1e-3
    spectral_points: int = 60
    spectral_extend_decades: float = 2.0

    def __post_init__(self) -> None:
        _positive("tol_db", self.tol_db)
        _positive("floor", self.floor)
        _at_least("spectral_points", self.spectral_points, 2)
        if not (math.isfinite(self.spectral_extend_decades) and self.spectral_extend_decades >= 0):
            raise ParameterError(
                "spectral_extend_decades must be a finite number >= 0, got "
                f"{self.spectral_extend_decades!r}"
            )


@dataclass(frozen=True)
class CoverSettings:
    """Knobs of :func:`~scara_robust.cover.fit_cover`, with the defaults of ``reproduce``.

    Attributes
    ----------
    order : int
        Order of each diagonal weight entry (default 2, as in the paper); ``0`` = constants.
    margin : float
        Factor (≥ 1) on the per-frequency optimum before the rational fit (1.02).
    check_density : int
        Check points per fit point on the default check grid (4).
    hf_omega : float
        Frequency [rad/s] standing for ``ω → ∞`` in the fit and the check (``1e6``).
    refit_on_validation : bool
        If the validation family is not covered, add its uncovered members to the fitted family
        and refit (logged in ``refit_log``; default true).
    max_refits : int
        Refits allowed before the final uniform scaling of the weights (4).
    margin_growth : float
        Factor (≥ 1) applied to the margin at each refit (1.03).
    max_added_per_refit : int
        Failing check frequencies added to the fit grid per refit, at most (40).
    split : {"left", "balanced"}
        Target of the first ``W2`` fit: the one-sided optimum with ``W1 = I`` (``"left"``,
        default: ``W2`` carries the frequency shape) or the two-sided trace optimum
        (``"balanced"``). ``W1`` is then always fitted to the one-sided optimum given the
        fitted ``W2``.
    passes : int
        Alternations (``W2`` given ``W1``, then ``W1`` given ``W2``) after the first pair (1).
    tol_db : float
        Log-Chebyshev bisection tolerance of the rational fits [dB] (0.1).
    floor : float
        Relative floor of the fit targets (``1e-3``, see :class:`OverboundSettings`).
    cover_tol : float
        A point is covered when its ratio is ``≤ 1 + cover_tol`` (``1e-9``).
    gap_tol : float
        Relative duality gap of the per-frequency optima the weights are fitted to (``1e-4``).
    reference_gap_tol : float
        Relative duality gap of the two-sided reference optimum (``bound_fit``,
        ``conservatism_db``) when it is not itself a fit target (``split="left"``; ``1e-3``).
    g0_rcond_min : float
        Smallest accepted reciprocal condition number of ``G0(jω)`` (multiplicative kinds,
        ``1e-8``).
    require_stable : bool
        Reject unstable members (and an unstable ``G0``; default true): with a stable ``Δ``
        and a stable ``G0`` the uncertain set contains only stable plants, so a bounded
        ``|E(jω)|`` would not mean that an unstable member is covered.
    """

    order: int = 2
    margin: float = 1.02
    check_density: int = 4
    hf_omega: float = 1e6
    refit_on_validation: bool = True
    max_refits: int = 4
    margin_growth: float = 1.03
    max_added_per_refit: int = 40
    split: Literal["left", "balanced"] = "left"
    passes: int = 1
    tol_db: float = 0.1
    floor: float = 1e-3
    cover_tol: float = 1e-9
    gap_tol: float = 1e-4
    reference_gap_tol: float = 1e-3
    g0_rcond_min: float = 1e-8
    require_stable: bool = True

    def __post_init__(self) -> None:
        check_order(self.order)
        if not (math.isfinite(self.margin) and self.margin >= 1.0):
            raise ParameterError(f"margin must be a finite number >= 1, got {self.margin!r}")
        if not (math.isfinite(self.margin_growth) and self.margin_growth >= 1.0):
            raise ParameterError(
                f"margin_growth must be a finite number >= 1, got {self.margin_growth!r}"
            )
        if isinstance(self.max_refits, bool) or self.max_refits < 0:
            raise ParameterError(f"max_refits must be >= 0, got {self.max_refits}")
        if self.split not in ("left", "balanced"):
            raise ParameterError(f"split must be 'left' or 'balanced', got {self.split!r}")
        _at_least("check_density", self.check_density, 1)
        _at_least("max_added_per_refit", self.max_added_per_refit, 1)
        _at_least("passes", self.passes, 0)
        _positive("hf_omega", self.hf_omega)
        if not (math.isfinite(self.cover_tol) and self.cover_tol >= 0):
            raise ParameterError(f"cover_tol must be a finite number >= 0, got {self.cover_tol!r}")
        for name in ("gap_tol", "reference_gap_tol", "g0_rcond_min"):
            _positive(name, getattr(self, name))
        OverboundSettings(tol_db=self.tol_db, floor=self.floor)  # checks those two

    def overbound(self) -> OverboundSettings:
        """The settings of every rational fit of this cover."""
        return OverboundSettings(tol_db=self.tol_db, floor=self.floor)

    def scaling(self, gap_tol: float) -> ScalingSettings:
        """The settings of a per-frequency optimum with the given duality gap."""
        return ScalingSettings(gap_tol=gap_tol)
