"""Robust-performance synthesis with a torque-input disk-margin block (``docs/robust_design.md``).

The augmented plant with a :class:`~scara_robust.synthesis.plant.TorqueChannel` has two kinds
of channels: the torque block ``wt → zt`` (closed loop ``alpha (S_i − I/2)``, one complex scalar
``δ_k`` per torque channel: the multiloop disk margin) and the performance block (the paper's
``[wΔ; r (; wdist)] → [zΔ; ze; zu]``). Robust stability *and* robust performance at level
``ρ`` hold when the structured singular value of

    N_ρ = [ N_pp / ρ   N_pt ]        (performance inputs divided by ρ)
          [ N_tp / ρ   N_tt ]

is at most 1: then every torque perturbation in the disk ``|δ_k| ≤ 1`` (disk margin
``alpha``) keeps the loop stable, and the performance norm stays at most ``ρ`` for all of them.
Its D–K upper bound is ``‖diag(I, D) N_ρ diag(I, D⁻¹)‖∞ ≤ 1`` with one ``d_k > 0`` per torque
channel (the performance block is full, its scaling is fixed to 1). This module finds the
smallest ``ρ`` for which a controller achieves that bound (bisection on ``log ρ``; at every
``ρ`` a D–K iteration with the verified solver :func:`~scara_robust.synthesis.hinf.hinfsyn`).
Every returned controller is a verified solution of its scaled problem at a level ``<= 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..errors import InfeasibleSynthesisError, ParameterError
from .hinf import Array, HinfSolution, Matrices, closed_loop, freqresp, hinfsyn, sigma_max_batch

__all__ = [
    "RobustLevel",
    "RobustSettings",
    "TorqueLayout",
    "robust_level",
    "skewed_peak",
    "skewed_plant",
]


@dataclass(frozen=True)
class TorqueLayout:
    """Where the performance and torque channels sit in a plant's inputs and outputs.

    Attributes
    ----------
    n_perf_in, n_perf_out : int
        Leading performance inputs (``wΔ, r (, wdist)``) and outputs (``zΔ, ze, zu``).
    n_torque : int
        Torque channels; their inputs follow the performance inputs, their outputs the
        performance outputs.
    """

    n_perf_in: int
    n_perf_out: int
    n_torque: int

    @property
    def t_in(self) -> slice:
        """Columns of the torque inputs."""
        return slice(self.n_perf_in, self.n_perf_in + self.n_torque)

    @property
    def t_out(self) -> slice:
        """Rows of the torque outputs."""
        return slice(self.n_perf_out, self.n_perf_out + self.n_torque)


def skewed_plant(mats: Matrices, layout: TorqueLayout, level: float, d: Array) -> Matrices:
    """The plant of ``diag(I, D) N_ρ diag(I, D⁻¹)``: performance inputs ``/ ρ``, torque
    outputs ``× d``, torque inputs ``/ d``."""
    A, B, C, D = mats
    B, C, D = B.copy(), C.copy(), D.copy()
    B[:, : layout.n_perf_in] /= level
    D[:, : layout.n_perf_in] /= level
    C[layout.t_out] *= d[:, None]
    D[layout.t_out] *= d[:, None]
    B[:, layout.t_in] /= d[None, :]
    D[:, layout.t_in] /= d[None, :]
    return A, B, C, D


def skewed_peak(
    resp: NDArray[np.complex128], layout: TorqueLayout, level: float, d: Array
) -> float:
    """Peak over the grid of ``σ̄`` of the scaled closed loop, from the unscaled response."""
    R = resp.copy()
    R[:, :, : layout.n_perf_in] /= level
    R[:, layout.t_out, :] *= d[None, :, None]
    R[:, :, layout.t_in] /= d[None, None, :]
    return float(sigma_max_batch(R).max())


@dataclass(frozen=True)
class RobustSettings:
    """Knobs of :func:`robust_level`.

    Attributes
    ----------
    omega : ndarray or None
        Grid of the D step [rad/s]; ``None``: ``logspace(-3, 4, 200)``.
    d_bounds : (float, float)
        Range of every ``d_k``.
    dk_max_iter : int
        D steps per level.
    level_tol : float
        Relative width at which the bisection on ``ρ`` stops.
    level_max : float
        Largest level tried: if even that is not achieved, the torque target alone is out of
        reach (:class:`InfeasibleSynthesisError`).
    hinf_kw : dict or None
        Options of :func:`~.hinf.hinfsyn`.
    """

    omega: Any = None
    d_bounds: tuple[float, float] = (1e-3, 1e3)
    dk_max_iter: int = 3
    level_tol: float = 0.02
    level_max: float = 1e6
    hinf_kw: Any = None

    def __post_init__(self) -> None:
        if not (0 < self.level_tol < 1) or self.level_max <= 1 or self.dk_max_iter < 0:
            raise ParameterError("need 0 < level_tol < 1, level_max > 1 and dk_max_iter >= 0")

    def grid(self) -> Array:
        """The D step's grid [rad/s]."""
        return np.logspace(-3, 4, 200) if self.omega is None else np.asarray(self.omega, float)


@dataclass(frozen=True, eq=False)
class RobustLevel:
    """The result of :func:`robust_level` for one generalized plant.

    Attributes
    ----------
    solution : HinfSolution
        Verified controller of the scaled problem at ``level`` (its ``gamma <= 1``).
    level : float
        Robust-performance level ``ρ``: the performance norm is at most ``ρ`` for every
        torque perturbation inside the disk margin.
    d : ndarray
        D-scaling of every torque channel.
    torque_peak : float
        Peak of ``σ̄(N_tt)`` with the D-scaling, the scaled torque block alone, on the grid
        (``<= 1``: the disk margin ``alpha`` holds for the nominal loop).
    levels_tried : tuple of (float, bool)
        Every level of the bisection and whether it was achieved.
    n_solves : int
        Fixed-γ syntheses performed.
    """

    solution: HinfSolution
    level: float
    d: Array
    torque_peak: float
    levels_tried: tuple[tuple[float, bool], ...]
    n_solves: int


@dataclass
class _Search:
    mats: Matrices
    nmeas: int
    ncon: int
    layout: TorqueLayout
    omega: Array
    d_bounds: tuple[float, float]
    dk_max_iter: int
    hinf_kw: dict[str, Any]
    n_solves: int = 0

    def response(self, sol: HinfSolution) -> NDArray[np.complex128]:
        cl = closed_loop(self.mats, (sol.A, sol.B, sol.C, sol.D), self.nmeas, self.ncon)
        return freqresp(*cl, self.omega)

    def best_d(self, resp: NDArray[np.complex128], level: float, d0: Array) -> tuple[Array, float]:
        lo, hi = np.log10(self.d_bounds[0]), np.log10(self.d_bounds[1])

        def cost(t: Array) -> float:
            return skewed_peak(resp, self.layout, level, 10.0 ** np.clip(t, lo, hi))

        t0 = np.log10(np.clip(d0, *self.d_bounds))
        if t0.size == 1:
            grid = np.linspace(lo, hi, 25)
            vals = [cost(np.array([t])) for t in grid]
            k = int(np.argmin(vals))
            res = scipy.optimize.minimize_scalar(
                lambda t: cost(np.array([t])),
                bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]),
                method="bounded",
                options={"xatol": 1e-3},
            )
            t_best = np.array([res.x if res.fun <= vals[k] else grid[k]])
        else:
            res = scipy.optimize.minimize(
                cost, t0, method="Nelder-Mead", bounds=[(lo, hi)] * t0.size,
                options={"xatol": 1e-3, "fatol": 1e-5, "maxfev": 200 * t0.size},
            )  # fmt: skip
            t_best = np.asarray(res.x, float)
        d = 10.0 ** np.clip(t_best, lo, hi)
        return d, cost(np.log10(d))

    def solve(self, level: float, d: Array, gamma: float | None) -> HinfSolution | None:
        """Verified controller of the scaled plant at ``gamma`` (``None``: the optimum)."""
        plant = skewed_plant(self.mats, self.layout, level, d)
        try:
            if gamma is None:
                sol = hinfsyn(plant, self.nmeas, self.ncon, gamma_hint=1.0, **self.hinf_kw)
            else:
                sol = hinfsyn(plant, self.nmeas, self.ncon, gamma=gamma, **self.hinf_kw)
        except InfeasibleSynthesisError:
            return None
        self.n_solves += sol.n_solves
        return sol

    def attempt(self, level: float, d: Array) -> tuple[HinfSolution | None, Array]:
        """D–K at a fixed level: a verified controller with ``gamma <= 1`` or ``None``.

        Each step first asks for the level 1 directly (one Riccati solve and its check); only
        when that fails is the optimum computed, to take the D step from its closed loop.
        """
        for _ in range(self.dk_max_iter + 1):
            sol = self.solve(level, d, 1.0)
            if sol is not None:
                return sol, d
            opt = self.solve(level, d, None)
            if opt is None:
                return None, d
            if opt.gamma <= 1.0:
                return opt, d
            d_new, peak = self.best_d(self.response(opt), level, d)
            if peak > 0.99 * opt.gamma or peak > 1.5:
                break  # the D step cannot bring this level within reach
            d = d_new
        return None, d


def robust_level(
    mats: Matrices,
    nmeas: int,
    ncon: int,
    layout: TorqueLayout,
    settings: RobustSettings | None = None,
) -> RobustLevel:
    """Smallest robust-performance level ``ρ`` with a verified controller (bisection on ``log ρ``).

    Parameters
    ----------
    mats : tuple of ndarray
        Generalized plant with a torque block (:func:`~.plant.build_augmented_plant_mimo` with
        ``torque=``).
    nmeas, ncon : int
        Measurements and controls (the last outputs and inputs).
    layout : TorqueLayout
        Where the channels are.
    settings : RobustSettings, optional
        Grid, bounds and tolerances.

    Returns
    -------
    RobustLevel

    Raises
    ------
    InfeasibleSynthesisError
        Not even ``level_max`` is achieved with the torque block.
    """
    st = RobustSettings() if settings is None else settings
    level_max, level_tol = st.level_max, st.level_tol
    search = _Search(mats, nmeas, ncon, layout, st.grid(), st.d_bounds, st.dk_max_iter,
                     dict(st.hinf_kw or {}))  # fmt: skip
    d = np.ones(layout.n_torque)
    tried: list[tuple[float, bool]] = []
    lo, hi, kept = 0.0, 10.0, None
    while kept is None:  # bracket from above
        sol, d = search.attempt(hi, d)
        tried.append((hi, sol is not None))
        if sol is not None:
            kept = (sol, hi, d.copy())
        elif hi >= level_max:
            raise InfeasibleSynthesisError(
                f"no controller reaches the torque disk margin with any performance level up to "
                f"{level_max:g}; lower the torque target (torque_disk_margin)"
            )
        else:
            lo, hi = hi, min(hi * 10.0, level_max)
    if lo == 0.0:  # bracket from below
        lo = hi
        while True:
            lo /= 10.0
            sol, d2 = search.attempt(lo, kept[2])
            tried.append((lo, sol is not None))
            if sol is None or lo < 1e-6:
                break
            kept, hi = (sol, lo, d2.copy()), lo
    while hi / lo > 1.0 + level_tol:
        mid = float(np.sqrt(lo * hi))
        sol, d2 = search.attempt(mid, kept[2])
        tried.append((mid, sol is not None))
        if sol is not None:
            kept, hi = (sol, mid, d2.copy()), mid
        else:
            lo = mid
    sol, level, d = kept
    resp = search.response(sol)
    t = layout.t_out, layout.t_in
    torque = resp[:, t[0], t[1]] * d[None, :, None] / d[None, None, :]
    return RobustLevel(
        solution=sol,
        level=float(level),
        d=d,
        torque_peak=float(sigma_max_batch(torque).max()),
        levels_tried=tuple(tried),
        n_solves=search.n_solves,
    )
