"""Fit a diagonal ``ucover``-style uncertainty cover of a family of plants, and verify it.

:func:`fit_cover` computes the per-frequency optimum, fits a rational ``W2`` then ``W1`` to it,
checks the weights on a wider and denser grid (and on an optional validation family) and refits
until every point is covered. Weights that fail are never returned.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace

import control
import numpy as np

from ..errors import ParameterError, VerificationError
from .check import (
    Ratios,
    cover_ratios,
    coverage,
    coverage_of_ratios,
    covered_points,
    default_check_omega,
)
from .freqresp import relative_errors
from .inputs import as_omega, as_ss_list, check_kind, check_no_imaginary_zeros, check_stable
from .magnitudes import tf_magnitudes
from .optimum import OptimalScalings, optimal_scalings
from .overbound import fit_magnitude_overbound
from .results import CoverCheck, CoverResult
from .settings import CoverSettings

__all__ = ["fit_cover"]

#: Fit grid [rad/s] when none is given: 10 points per decade over 1e-3 .. 1e3.
DEFAULT_FIT_OMEGA = np.geomspace(1e-3, 1e3, 61)

Weights = tuple[control.TransferFunction, ...]


def fit_cover(
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    *,
    kind: str = "output",
    omega: np.ndarray | None = None,
    check_omega: np.ndarray | None = None,
    validation_family: Sequence[control.StateSpace] | None = None,
    settings: CoverSettings | None = None,
    **deprecated_options: object,
) -> CoverResult:
    """Fit a diagonal ``ucover``-style uncertainty cover of a family and verify it.

    Finds diagonal, stable, minimum-phase weights ``W1``, ``W2`` such that every member is in

    * ``kind="output"`` (default, the paper's choice): ``G = (I + W2 Δ W1) G0``,
      ``E_i = (G^i − G0) G0⁻¹``;
    * ``kind="input"``: ``G = G0 (I + W2 Δ W1)``, ``E_i = G0⁻¹ (G^i − G0)``;
    * ``kind="additive"``: ``G = G0 + W2 Δ W1``, ``E_i = G^i − G0``;

    with ``||Δ||∞ ≤ 1``, i.e. ``σ̄(W2⁻¹(jω) E_i(jω) W1⁻¹(jω)) ≤ 1`` at every frequency.
    ``W2`` acts on the output side of ``Δ`` and ``W1`` on its input side. The method is
    described in ``docs/cover.md``: ``W2`` is fitted to the one-sided optimum with ``W1 = I``,
    ``W1`` to the one-sided optimum given the fitted ``W2``; the check grid is a decade wider
    on each side and ``check_density`` times denser than the fit grid, plus ``ω = 0`` and
    ``hf_omega``; failing frequencies join the fit grid and the margin grows; after
    ``max_refits`` both weights are scaled by ``sqrt(max_ratio)``.

    Parameters
    ----------
    G0 : control.StateSpace
        Nominal plant (square for the multiplicative kinds).
    family : sequence of control.StateSpace
        The perturbed plants (e.g. one closed-loop linearization per grid vertex).
    kind : {"output", "input", "additive"}, optional
        Uncertainty structure; default output multiplicative.
    omega : array_like, optional
        Fit grid [rad/s], positive; default 61 points log-spaced over 1e-3 .. 1e3 (10 per
        decade; the check grid, not the fit grid, guarantees the cover between them).
    check_omega : array_like, optional
        Verification grid [rad/s]; default :func:`~scara_robust.cover.default_check_omega`
        with ``settings.check_density``. ``ω = 0`` and ``settings.hf_omega`` are always added.
    validation_family : sequence of control.StateSpace, optional
        Second family (random interior parameter vectors) checked on the check grid. If it is
        not covered and ``settings.refit_on_validation``, its uncovered members join the fitted
        family (recorded in ``refit_log``; the validation figure is then no longer independent).
    settings : CoverSettings, optional
        Order, margins, tolerances (default :class:`~scara_robust.cover.CoverSettings`).
    **deprecated_options
        The fields of :class:`~scara_robust.cover.CoverSettings` as keywords (``order=2``,
        ``margin=1.02``, ...), the 0.1 signature: deprecated, they override ``settings``.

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
    cfg = _resolve_settings(settings, deprecated_options)
    timer = _Timer({"freqresp": 0.0, "optimum": 0.0, "rational_fit": 0.0, "check": 0.0})
    prob = _prepare(G0, family, check_kind(kind), omega, check_omega, cfg, timer)
    val_fam = None if validation_family is None else as_ss_list(validation_family, "validation")
    out = _fit_and_refit(prob, val_fam, timer)
    if val_fam is not None and out.validation is None:
        with timer("validation"):
            E_val = prob.errors(val_fam, prob.w_chk)
            out = replace(
                out, validation=coverage(out.W1, out.W2, E_val, prob.w_chk, cfg.cover_tol)
            )
    with timer("optimum"):
        reference = prob.reference(prob.E_ext, prob.w_ext)
    return _assemble(prob, out, reference, timer, t_start)


_SETTING_NAMES = frozenset(f.name for f in fields(CoverSettings))


def _resolve_settings(settings: CoverSettings | None, options: dict[str, object]) -> CoverSettings:
    """``settings`` (default :class:`CoverSettings`) with the deprecated keywords applied."""
    cfg = CoverSettings() if settings is None else settings
    if not isinstance(cfg, CoverSettings):
        raise ParameterError(f"settings must be a CoverSettings, got {type(cfg).__name__}")
    if not options:
        return cfg
    unknown = sorted(set(options) - _SETTING_NAMES)
    if unknown:
        raise TypeError(f"fit_cover() got unexpected keyword arguments: {', '.join(unknown)}")
    warnings.warn(
        f"fit_cover({', '.join(f'{k}=...' for k in options)}) is deprecated; pass "
        "settings=CoverSettings(...) with those fields instead",
        DeprecationWarning,
        stacklevel=3,
    )
    return replace(cfg, **options)  # type: ignore[arg-type]


class _Timer:
    """Wall-clock seconds per named stage, accumulated."""

    def __init__(self, initial: dict[str, float]) -> None:
        self.seconds = dict(initial)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] = self.seconds.get(stage, 0.0) + time.perf_counter() - t


class _PerFrequency:
    """Per-frequency optima of one family, each frequency solved once.

    The optimum at a frequency depends on that frequency's error matrices only (the active set
    and the barrier path are per frequency), so a refit that adds fit frequencies solves only
    those, with the same result as solving the whole grid again.
    """

    def __init__(self, solve: Callable[[np.ndarray], OptimalScalings]) -> None:
        self._solve = solve
        self._rows: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def __call__(self, E: np.ndarray, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(w1 (F, m), w2 (F, p))`` of the errors ``E`` ``(V, F, p, m)`` on ``omega``."""
        new = [i for i, w in enumerate(omega) if float(w) not in self._rows]
        if new:
            res = self._solve(E[:, new])
            for j, i in enumerate(new):
                self._rows[float(omega[i])] = (res.w1[j], res.w2[j])
        rows = [self._rows[float(w)] for w in omega]
        return np.stack([r[0] for r in rows]), np.stack([r[1] for r in rows])


@dataclass
class _Problem:
    """What is being covered: the fitted family, its grids and errors (grow with refits)."""

    kind: str
    g0: control.StateSpace
    fam: list[control.StateSpace]
    w_fit: np.ndarray
    w_chk: np.ndarray
    E_ext: np.ndarray  # on w_ext = [0, w_fit..., hf_omega]
    E_chk: np.ndarray
    cfg: CoverSettings
    reference: _PerFrequency  # two-sided trace optimum (bound_fit, conservatism)
    left: _PerFrequency  # one-sided optimum of W2 with W1 = I (split="left")

    @property
    def w_ext(self) -> np.ndarray:
        return np.concatenate([[0.0], self.w_fit, [self.cfg.hf_omega]])

    def errors(self, fam: Sequence[control.StateSpace], omega: np.ndarray) -> np.ndarray:
        return relative_errors(
            self.g0,
            fam,
            omega,
            self.kind,  # type: ignore[arg-type]
            g0_rcond_min=self.cfg.g0_rcond_min,
        )

    def add_fit_frequencies(self, add: np.ndarray, refresh: bool) -> None:
        """Fit at ``add`` [rad/s] too; only the new errors are computed unless ``refresh``.

        The errors at one frequency do not depend on the others, so the merged array equals
        the errors computed on the whole new grid.
        """
        w_old = self.w_ext
        self.w_fit = np.unique(np.concatenate([self.w_fit, add]))
        w_new = self.w_ext
        if refresh or add.size == 0:
            self.E_ext = self.errors(self.fam, w_new)
            return
        E = np.empty((self.E_ext.shape[0], w_new.size, *self.E_ext.shape[2:]), dtype=complex)
        old = np.isin(w_new, w_old)
        E[:, old] = self.E_ext
        E[:, ~old] = self.errors(self.fam, w_new[~old])
        self.E_ext = E

    def new_family(self, fam: list[control.StateSpace]) -> None:
        """Fit ``fam`` from now on (its optima are solved afresh)."""
        self.fam = fam
        self.E_chk = self.errors(fam, self.w_chk)
        self.reference, self.left = _optima(self.cfg)


def _optima(cfg: CoverSettings) -> tuple[_PerFrequency, _PerFrequency]:
    """Fresh per-frequency caches of the two-sided reference and of the left one-sided optimum."""
    # 1e-3 relative is ample for a reference; with split="balanced" it is also a fit target
    ref_tol = cfg.gap_tol if cfg.split == "balanced" else max(cfg.gap_tol, cfg.reference_gap_tol)
    reference = _PerFrequency(lambda E: optimal_scalings(E, settings=cfg.scaling(ref_tol)))

    def left(E: np.ndarray) -> OptimalScalings:
        EH = np.conj(np.swapaxes(E, -1, -2))
        ones = np.ones((E.shape[1], E.shape[3]))
        return optimal_scalings(EH, w2_fixed=ones, settings=cfg.scaling(cfg.gap_tol))

    return reference, _PerFrequency(left)


def _prepare(
    G0: control.StateSpace,
    family: Sequence[control.StateSpace],
    kind: str,
    omega: np.ndarray | None,
    check_omega: np.ndarray | None,
    cfg: CoverSettings,
    timer: _Timer,
) -> _Problem:
    """Check the plants and the grids; the errors on the fit and check grids."""
    g0 = as_ss_list([G0], what="G0")[0]
    fam = as_ss_list(family, what="family")
    if kind != "additive":
        check_no_imaginary_zeros(g0)
    if cfg.require_stable:
        check_stable(g0, fam)
    w_fit = np.unique(as_omega(DEFAULT_FIT_OMEGA if omega is None else omega, False))
    w_chk = (
        default_check_omega(w_fit, density=cfg.check_density)
        if check_omega is None
        else as_omega(check_omega, allow_zero=True)
    )
    w_chk = np.unique(np.concatenate([[0.0], w_chk, [cfg.hf_omega]]))
    if cfg.hf_omega <= w_fit.max():
        raise ParameterError(
            f"hf_omega = {cfg.hf_omega:g} rad/s must exceed the largest fit frequency"
        )
    empty = np.empty((0, 0, 0, 0), dtype=complex)
    prob = _Problem(kind, g0, fam, w_fit, w_chk, empty, empty, cfg, *_optima(cfg))
    with timer("freqresp"):
        prob.E_ext = prob.errors(fam, prob.w_ext)
        prob.E_chk = prob.errors(fam, w_chk)
    return prob


@dataclass(frozen=True)
class _Fitted:
    """The weights of the last round and their checks."""

    W1: Weights
    W2: Weights
    check: CoverCheck
    validation: CoverCheck | None
    margin: float
    refits: int
    log: tuple[str, ...]


def _fit_and_refit(
    prob: _Problem, val_fam: list[control.StateSpace] | None, timer: _Timer
) -> _Fitted:
    """Fit, check, and refit until the check grid (and the validation family) is covered."""
    cfg = prob.cfg
    margin = float(cfg.margin)
    log: list[str] = []
    E_val: np.ndarray | None = None
    val: CoverCheck | None = None
    for refits in range(cfg.max_refits + 1):
        W1, W2 = _fit_weights(prob, margin, timer)
        with timer("check"):
            chk, failing = _check_round(W1, W2, prob, cfg.cover_tol)
        trigger = ""
        new_members: list[control.StateSpace] = []
        if not failing.any() and val_fam is not None:
            with timer("validation"):
                if E_val is None:
                    E_val = prob.errors(val_fam, prob.w_chk)
                val, bad_v = _validate(W1, W2, E_val, prob.w_chk, cfg.cover_tol)
            if bad_v.size and cfg.refit_on_validation:
                new_members = [val_fam[i] for i in bad_v]
                failing = ~covered_points(val.ratio_per_omega, cfg.cover_tol)
                trigger = (
                    f"validation: {bad_v.size} of {len(val_fam)} samples not covered "
                    f"(max ratio {val.max_ratio:.4f}); they join the fitted family"
                )
        if not failing.any():
            return _Fitted(W1, W2, chk, val, margin, refits, tuple(log))
        if refits == cfg.max_refits:
            break
        add = _frequencies_to_add(prob, failing)
        trigger = trigger or (
            f"check: {int(np.sum(failing))} frequencies not covered "
            f"(max ratio {chk.max_ratio:.4f} at {chk.worst_omega:.4g} rad/s)"
        )
        margin *= cfg.margin_growth
        log.append(f"refit {refits + 1}: {trigger}; +{add.size} fit points, margin {margin:.4f}")
        with timer("freqresp"):
            if new_members:
                prob.new_family(prob.fam + new_members)
            prob.add_fit_frequencies(add, refresh=bool(new_members))
    # last resort: uniform scaling, covers the check grid by construction
    worst = max(chk.max_ratio, val.max_ratio if (val and new_members) else 0.0)
    return _scale_uniformly(prob, W1, W2, worst, bool(new_members), E_val, margin, log)


def _check_round(
    W1: Weights, W2: Weights, prob: _Problem, cover_tol: float
) -> tuple[CoverCheck, np.ndarray]:
    """The check on the check grid and its failing frequencies.

    A failing check needs the exact overall maximum only (for the log and the last resort);
    the exact maximum of every frequency is computed when the check passes.
    """
    ratios = Ratios(W1, W2, prob.E_chk, prob.w_chk)
    quick = ratios.overall()
    failing = ~covered_points(quick.max(axis=0), cover_tol)
    if failing.any():
        return coverage_of_ratios(quick, prob.w_chk, cover_tol), failing
    return coverage_of_ratios(ratios.per_frequency(), prob.w_chk, cover_tol), failing


def _validate(
    W1: Weights, W2: Weights, E_val: np.ndarray, omega: np.ndarray, cover_tol: float
) -> tuple[CoverCheck, np.ndarray]:
    """The check of the validation family and the indices of its uncovered members."""
    ratio = cover_ratios(W1, W2, E_val, omega)
    bad = np.flatnonzero(~covered_points(ratio.max(axis=1), cover_tol))
    return coverage_of_ratios(ratio, omega, cover_tol), bad


def _frequencies_to_add(prob: _Problem, failing: np.ndarray) -> np.ndarray:
    """Failing check frequencies (finite, positive, not yet fitted), at most ``max_added``."""
    fails_w = prob.w_chk[failing]
    fails_w = fails_w[(fails_w > 0) & (fails_w < prob.cfg.hf_omega)]
    add = np.setdiff1d(fails_w, prob.w_fit)
    cap = prob.cfg.max_added_per_refit
    if add.size > cap:
        add = add[np.linspace(0, add.size - 1, cap).round().astype(int)]
    return add


def _scale_uniformly(
    prob: _Problem,
    W1: Weights,
    W2: Weights,
    worst: float,
    members_joined: bool,
    E_val: np.ndarray | None,
    margin: float,
    log: list[str],
) -> _Fitted:
    """Both weights scaled by ``sqrt(worst)``, re-checked; :class:`VerificationError` if not."""
    cfg = prob.cfg
    c = math.sqrt(worst) * (1.0 + 1e-6)
    W1 = tuple(w * c for w in W1)
    W2 = tuple(w * c for w in W2)
    log.append(f"final: both weights scaled by {c:.4f} (sqrt of max ratio {worst:.4f})")
    chk = coverage(W1, W2, prob.E_chk, prob.w_chk, cfg.cover_tol)
    val = None if E_val is None else coverage(W1, W2, E_val, prob.w_chk, cfg.cover_tol)
    if not chk.covered or (val is not None and members_joined and not val.covered):
        raise VerificationError(
            f"the cover still fails after {cfg.max_refits} refits and a uniform scaling "
            f"(max ratio {chk.max_ratio:.4f} at omega = {chk.worst_omega:.4g} rad/s); "
            "try a higher order, a denser fit grid or a larger margin"
        )
    return _Fitted(W1, W2, chk, val, margin, cfg.max_refits, tuple(log))


def _fit_weights(prob: _Problem, margin: float, timer: _Timer) -> tuple[Weights, Weights]:
    """Fit ``W2``, then ``W1`` to the one-sided optimum given the fitted ``W2``.

    ``split="left"`` starts from the one-sided optimum of ``W2`` with ``W1 = I`` (``W2``
    carries the shape, ``W1`` the correction), ``"balanced"`` from the two-sided trace
    optimum. ``passes > 1`` alternates further (``W2`` given ``W1``, ``W1`` given ``W2``).
    """
    cfg = prob.cfg
    E_ext, w_ext = prob.E_ext, prob.w_ext
    settings = cfg.scaling(cfg.gap_tol)
    with timer("optimum"):
        if cfg.split == "left":
            d2 = prob.left(E_ext, w_ext)[0]
        else:
            d2 = prob.reference(E_ext, w_ext)[1]
    W2 = _fit_diagonal(w_ext, d2, margin, cfg, timer)
    W1: Weights = ()
    for k in range(max(1, cfg.passes)):
        if k > 0:  # W2 again, given the fitted W1
            with timer("optimum"):
                EH = np.conj(np.swapaxes(E_ext, -1, -2))
                w1_mag = tf_magnitudes(W1, w_ext)
                d2 = optimal_scalings(EH, w2_fixed=w1_mag, settings=settings).w1
            W2 = _fit_diagonal(w_ext, d2, margin, cfg, timer)
        with timer("optimum"):
            w2_mag = tf_magnitudes(W2, w_ext)
            d1 = optimal_scalings(E_ext, w2_fixed=w2_mag, settings=settings).w1
        W1 = _fit_diagonal(w_ext, d1, margin, cfg, timer)
    return W1, W2


def _fit_diagonal(
    w_ext: np.ndarray, d: np.ndarray, margin: float, cfg: CoverSettings, timer: _Timer
) -> Weights:
    """One rational over-bound of ``margin * d`` per column of ``d`` (rows: DC, fit grid, HF)."""
    w = w_ext[1:-1]
    with timer("rational_fit"):
        return tuple(
            fit_magnitude_overbound(
                w,
                margin * d[1:-1, k],
                cfg.order,
                dc_magnitude=margin * d[0, k],
                hf_magnitude=margin * d[-1, k],
                settings=cfg.overbound(),
            )
            for k in range(d.shape[1])
        )


def _assemble(
    prob: _Problem,
    out: _Fitted,
    reference: tuple[np.ndarray, np.ndarray],
    timer: _Timer,
    t_start: float,
) -> CoverResult:
    """The :class:`CoverResult`, with the conservatism against the per-frequency optimum."""
    b1, b2 = reference[0][1:-1], reference[1][1:-1]  # drop the DC and HF pseudo-points
    cons_entries: tuple[float, ...] = ()
    cons = float("nan")
    if b1.shape == b2.shape:
        prod_fit = tf_magnitudes(out.W1, prob.w_fit) * tf_magnitudes(out.W2, prob.w_fit)
        with np.errstate(divide="ignore", invalid="ignore"):
            gap = 20.0 * np.log10(prod_fit / (b1 * b2))
        gap = np.where(np.isfinite(gap), gap, np.nan)
        cons_entries = tuple(float(np.nanmedian(gap[:, k])) for k in range(gap.shape[1]))
        cons = float(np.nanmedian(gap))
    r_pos = out.check.ratio_per_omega[out.check.ratio_per_omega > 0]
    slack = float(np.median(-20.0 * np.log10(r_pos))) if r_pos.size else float("inf")
    timings = timer.seconds
    timings["total"] = time.perf_counter() - t_start
    return CoverResult(
        kind=prob.kind,
        W1=out.W1,
        W2=out.W2,
        omega_fit=prob.w_fit,
        bound_fit=(b1, b2),
        covered_fraction=out.check.covered_fraction,
        max_ratio=out.check.max_ratio,
        check=out.check,
        validation=out.validation,
        conservatism_db=cons,
        conservatism_db_per_entry=cons_entries,
        slack_db=slack,
        order=int(prob.cfg.order),
        margin=out.margin,
        refits=out.refits,
        refit_log=out.log,
        timings=timings,
    )
