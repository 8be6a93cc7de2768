"""The sampled loop: a discretized compensator on a zero-order-held plant, at every vertex.

A real controller samples ``q, qd`` at ``t_k``, advances the discretized compensator, computes
the torque and holds it until ``t_{k+1}`` (optionally one period later: the computation delay).
Linearized at the operating point, per vertex (plant from the torque, :class:`TorqueLoop`):

    x[k+1]  = Φ x[k] + Γ u[k]                 (Φ, Γ: exact ZOH of the plant over dt)
    xK[k+1] = Ad xK[k] + Bd_q q[k] (+ Bd_r r)
    tau[k]  = (J_q + J_yr Dd_q) q[k] + J_qd qd[k] + J_yr Cd xK[k]
    u[k]    = tau[k]   or   tau[k−1] (one-sample delay)

The loop is stable when the spectral radius of its matrix is below one. :func:`sampled_stability`
checks one period on every vertex; :func:`largest_stable_dt` scans a grid of periods upwards
from 1 ms (``SampledSettings.scan_from``; from the grid's first when 1 ms is unstable) and bisects
the first unstable one: every period on the grid from the start up to the reported one is
stable at every vertex. This replaces a rule of thumb on the compensator's fastest pole.

The vertices are checked together: one batched ZOH of the stacked plants (by joint group, each
distinct block once; the scanned periods' shared by the structures of a design,
:class:`PlantSteps`) and one batched ``eigvals`` of the
stacked loop matrices per period, split into the blocks of their common zero pattern
(:func:`~scara_robust.synthesis.reduction.stacked_eigvals`: a joint decoupled from the others is
its own block, and each distinct block is solved once). A compensator that does not see ``q``
(the prefilter) leaves ``Ad`` as a diagonal block of the loop matrix, so its states are split
off exactly (the loop's eigenvalues are ``Ad``'s and those of the smaller rest). The
bisection decides on the vertices found unstable so far (the suspects): one of them unstable
decides a period; its stable end is then checked on every vertex, and a vertex unstable there
joins the suspects and the bisection is run again. So ``dt`` is stable at every vertex and
``first_unstable_dt`` unstable at one; the periods in between are, as before, not all checked
(for a vertex whose radius grows with the period, the same bisection as one that checks every
vertex at every step).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.signal import cont2discrete

from ..errors import ParameterError
from ..model.structure import Compensator
from ..parallel import limit_blas_threads
from ..synthesis.margins import TorqueLoop
from ..synthesis.reduction import distinct_rows, joint_groups, stacked_eigvals

__all__ = [
    "DiscreteCompensator",
    "LargestStableDt",
    "PlantSteps",
    "SampledSettings",
    "SampledStability",
    "check_dt",
    "discretize",
    "largest_stable_dt",
    "sampled_closed_loop",
    "sampled_stability",
]

Discretization = Literal["tustin", "zoh"]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DiscreteCompensator:
    """``x[k+1] = Ad x[k] + Bd u[k]``, ``y_r[k] = Cd x[k] + Dd u[k]`` at period ``dt`` [s]."""

    Ad: FloatArray
    Bd: FloatArray
    Cd: FloatArray
    Dd: FloatArray
    dt: float
    method: Discretization
    structure: str

    @property
    def spectral_radius(self) -> float:
        """Largest ``|eigenvalue|`` of ``Ad`` (0 without states)."""
        if self.Ad.shape[0] == 0:
            return 0.0
        return float(np.abs(np.linalg.eigvals(self.Ad)).max())


def check_dt(dt: Any) -> float:
    """``dt`` as a positive, finite number of seconds, or a :class:`ParameterError`."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt!r}.")
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt}.")
    return float(dt)


def _matrices(spec: Any) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(A, B, C, D)`` of a :class:`~scara_robust.io.design.ControllerSpec` or of a
    :class:`~scara_robust.model.structure.Compensator` (inputs ``[r; q]`` or ``r``)."""
    if isinstance(spec, Compensator):
        two = spec.structure == "two-dof"
        B = np.hstack([spec.B_r, spec.B_q]) if two else spec.B_r
        D = np.hstack([spec.D_r, spec.D_q]) if two else spec.D_r
        return spec.A, B, spec.C, D
    A, B, C, D = (np.asarray(getattr(spec, k), dtype=float) for k in "ABCD")
    return A, B, C, D


def discretize(
    spec: Any,
    dt: float,
    *,
    method: Discretization = "tustin",
    max_pole_dt: float | None = None,
) -> DiscreteCompensator:
    """Discretize a continuous-time compensator.

    Parameters
    ----------
    spec
        The compensator: a :class:`~scara_robust.io.design.ControllerSpec` (``A, B, C, D`` with
        input ``[r; q]`` or ``r``, and ``structure``) or a
        :class:`~scara_robust.model.structure.Compensator`.
    dt
        Sampling period [s].
    method
        ``"tustin"`` (bilinear) or ``"zoh"``.
    max_pole_dt
        Optional rule of thumb: refuse ``dt * max|pole| > max_pole_dt``. Off by default: whether
        a period works is a property of the sampled loop (:func:`sampled_stability`).

    Raises
    ------
    ParameterError
        ``dt`` not a positive number, an unknown method, or the rule of thumb violated.
    """
    dt = check_dt(dt)
    if method not in ("tustin", "zoh"):
        raise ParameterError(f"unknown discretization '{method}'; use 'tustin' or 'zoh'.")
    A, B, C, D = _matrices(spec)
    if A.shape[0]:
        fastest = float(np.max(np.abs(np.linalg.eigvals(A))))
        if max_pole_dt is not None and fastest * dt > max_pole_dt:
            raise ParameterError(
                f"dt = {dt:g} s is too long for the compensator's fastest pole "
                f"({fastest:.4g} rad/s): dt * |pole| = {fastest * dt:.3g} > {max_pole_dt}."
            )
        Ad, Bd, Cd, Dd, _ = cont2discrete(
            (A, B, C, D), dt, method="bilinear" if method == "tustin" else "zoh"
        )
    else:
        Ad, Bd, Cd, Dd = A, B, C, D
    return DiscreteCompensator(
        Ad=np.ascontiguousarray(Ad, dtype=float),
        Bd=np.ascontiguousarray(Bd, dtype=float),
        Cd=np.ascontiguousarray(Cd, dtype=float),
        Dd=np.ascontiguousarray(Dd, dtype=float),
        dt=dt,
        method=method,
        structure=str(spec.structure),
    )


def _zoh(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold discretization ``(Φ, Γ)`` of a batch ``(..., nx, nx)``."""
    nx, nu = A.shape[-1], B.shape[-1]
    E = np.zeros((*A.shape[:-2], nx + nu, nx + nu))
    E[..., :nx, :nx] = A * dt
    E[..., :nx, nx:] = B * dt
    X = scipy.linalg.expm(E)
    return X[..., :nx, :nx], X[..., :nx, nx:]


@dataclass(frozen=True, eq=False)
class _PlantBlocks:
    """Stacked plants ``(V, 2n, 2n)``, ``(V, 2n, n)`` split by joint group
    (:func:`~scara_robust.synthesis.reduction.joint_groups`): per group its states, its joints,
    its distinct blocks and which one each vertex has. The ZOH of a block-diagonal plant is
    block diagonal, that of each block: each distinct block is discretized once (81 and 9
    blocks for the SR 60's 243 vertices)."""

    shape: tuple[int, int, int]
    parts: tuple[tuple[NDArray[np.intp], NDArray[np.intp], FloatArray, FloatArray, Any], ...]

    @classmethod
    def of(cls, A: FloatArray, B: FloatArray) -> _PlantBlocks:
        V, nx, n = B.shape
        if nx == 2 * n:
            groups = joint_groups(A, B)
            states = [np.concatenate([J, J + n]) for J in groups]
        else:  # not [q; qd]: the whole plant, each distinct one once
            groups, states = (np.arange(n),), [np.arange(nx)]
        parts = []
        for J, S in zip(groups, states, strict=True):
            a, b = A[:, S[:, None], S], B[:, S[:, None], J]
            first, inverse = distinct_rows(np.concatenate([a.reshape(V, -1), b.reshape(V, -1)], 1))
            parts.append((S, J, a[first], b[first], inverse))
        return cls((V, nx, n), tuple(parts))

    def zoh(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """:func:`_zoh` of every plant over ``dt`` [s], assembled from the blocks'."""
        V, nx, n = self.shape
        Phi, Gam = np.zeros((V, nx, nx)), np.zeros((V, nx, n))
        for S, J, a, b, inverse in self.parts:
            P, G = _zoh(a, b, dt)
            Phi[:, S[:, None], S] = P[inverse]
            Gam[:, S[:, None], J] = G[inverse]
        return Phi, Gam


class PlantSteps:
    """The exact ZOH ``(Φ, Γ)`` of a family's plants per period, for the analyses of several
    compensators on the same plants (the structures of one design): pass the same instance to
    :func:`largest_stable_dt` and each scanned period's plants are discretized once.

    The plants are compared with the ones the steps were computed for at every use (another
    family starts afresh).
    """

    def __init__(self) -> None:
        self._plants: tuple[FloatArray, FloatArray] | None = None
        self._blocks: _PlantBlocks | None = None
        self._steps: dict[float, tuple[FloatArray, FloatArray]] = {}

    def zoh(self, A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """:func:`_zoh` of the stacked plants ``(A, B)`` over ``dt`` [s], computed once (by
        joint group, :class:`_PlantBlocks`)."""
        known = self._plants
        if known is None or not (np.array_equal(known[0], A) and np.array_equal(known[1], B)):
            self._plants, self._steps = (A.copy(), B.copy()), {}
            self._blocks = _PlantBlocks.of(A, B)
        if dt not in self._steps:
            assert self._blocks is not None
            self._steps[dt] = self._blocks.zoh(dt)
        return self._steps[dt]


def _feedback(disc: DiscreteCompensator, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Bd_q, Cd, Dd_q)``: the part of the discrete compensator that sees ``q``."""
    if disc.structure == "two-dof":
        return disc.Bd[:, n:], disc.Cd, disc.Dd[:, n:]
    nk = disc.Ad.shape[0]
    return np.zeros((nk, n)), disc.Cd, np.zeros((n, n))


def sampled_closed_loop(
    loop: TorqueLoop, disc: DiscreteCompensator, *, delay: bool = False
) -> FloatArray:
    """State matrix of the sampled loop of one vertex (see the module docstring)."""
    Phi, Gam = _zoh(loop.A_p, loop.B_p, disc.dt)
    return _assemble(Phi, Gam, loop, disc, delay)


def _assemble(
    Phi: FloatArray, Gam: FloatArray, loop: TorqueLoop, disc: DiscreteCompensator, delay: bool
) -> FloatArray:
    stack = _LoopStack.of([loop])
    return _assemble_batch(Phi[None], Gam[None], stack, disc, delay, split=False)[0][0]


@dataclass(frozen=True, eq=False)
class _LoopStack:
    """The vertices' plants and computed-torque Jacobians, stacked once for every period."""

    A_p: FloatArray  # (V, nx, nx)
    B_p: FloatArray  # (V, nx, n)
    J_q: FloatArray  # (V, n, n)
    J_qd: FloatArray
    J_yr: FloatArray

    @classmethod
    def of(cls, loops: Sequence[TorqueLoop]) -> _LoopStack:
        return cls(*(np.stack([getattr(lp, k) for lp in loops]) for k in _STACKED))

    def take(self, vertices: NDArray[np.intp]) -> _LoopStack:
        return _LoopStack(*(getattr(self, k)[vertices] for k in _STACKED))


_STACKED = ("A_p", "B_p", "J_q", "J_qd", "J_yr")


def _assemble_batch(
    Phi: FloatArray,
    Gam: FloatArray,
    stack: _LoopStack,
    disc: DiscreteCompensator,
    delay: bool,
    *,
    split: bool,
) -> tuple[FloatArray, bool]:
    """``(V, N, N)`` state matrices of the sampled loops of every vertex, and whether the
    compensator's states were left out.

    With ``split`` and a compensator that does not see ``q`` (``Bd_q = 0``, the prefilter), the
    loop matrix is block triangular with ``Ad`` as a diagonal block: its eigenvalues are those of
    ``Ad`` and those of the loop without the compensator's states, which is then returned alone
    (the caller adds ``Ad``'s spectral radius).
    """
    n = stack.B_p.shape[-1]
    V, nx = Phi.shape[0], Phi.shape[-1]
    Bq, Cd, Dq = _feedback(disc, n)
    drop = split and not np.any(Bq)
    nk = 0 if drop else disc.Ad.shape[0]
    Kx = np.concatenate([stack.J_q + stack.J_yr @ Dq, stack.J_qd], axis=-1)  # tau from x
    N = nx + nk + (n if delay else 0)
    out = np.zeros((V, N, N))
    Kk = None
    if nk:
        out[:, nx : nx + nk, :n] = Bq  # xK from q
        out[:, nx : nx + nk, nx : nx + nk] = disc.Ad
        Kk = stack.J_yr @ Cd  # tau from xK
    if not delay:
        out[:, :nx, :nx] = Phi + Gam @ Kx
        if Kk is not None:
            out[:, :nx, nx:] = Gam @ Kk
        return out, drop
    out[:, :nx, :nx] = Phi
    out[:, :nx, nx + nk :] = Gam
    out[:, nx + nk :, :nx] = Kx
    if Kk is not None:
        out[:, nx + nk :, nx : nx + nk] = Kk
    return out, drop


@dataclass(frozen=True)
class SampledSettings:
    """How the sampled loop is analysed.

    Attributes
    ----------
    method
        Discretization of the compensator (``"tustin"`` or ``"zoh"``).
    delay
        Apply the torque one period after the sample (the computation delay of a real loop).
    dt_grid
        Periods [s] scanned by :func:`largest_stable_dt` (default 17 from 0.1 ms to 1 s, a
        factor 1.78 apart; the boundary is then bisected).
    scan_from
        The scan starts at the first grid period at or above ``scan_from`` [s] (default 1 ms:
        a real-time loop's periods; ``None``: the grid's first); the periods below it are
        scanned, from the grid's first, only when that one is unstable. A design period of
        its own is checked by :func:`sampled_stability` whatever its size.
    bisect_steps
        Bisection steps between the last stable and the first unstable period of the grid.
    radius_margin
        A loop counts as stable when its spectral radius is below ``1 − radius_margin``.
    """

    method: Discretization = "tustin"
    delay: bool = True
    dt_grid: FloatArray | None = None
    bisect_steps: int = 10
    radius_margin: float = 1e-9
    scan_from: float | None = 1e-3

    @property
    def grid(self) -> FloatArray:
        """The scanned periods [s]."""
        if self.dt_grid is None:
            return np.geomspace(1e-4, 1.0, 17)
        g = np.sort(np.asarray(self.dt_grid, dtype=float))
        if g.ndim != 1 or g.size < 1 or np.any(~np.isfinite(g)) or np.any(g <= 0):
            raise ParameterError("dt_grid must hold positive, finite periods [s].")
        return g

    @property
    def scan_start(self) -> int:
        """Index in :attr:`grid` of the first period scanned."""
        if self.scan_from is None:
            return 0
        return min(int(np.searchsorted(self.grid, float(self.scan_from))), self.grid.size - 1)


@dataclass(frozen=True, eq=False)
class SampledStability:
    """The sampled loop at one period on every vertex.

    Attributes
    ----------
    dt
        Period [s].
    radius
        ``(V,)`` spectral radius of each vertex's sampled loop.
    stable
        Whether every radius is below ``1 − radius_margin``.
    worst_vertex
        Index of the largest radius (of the lowest index among radii equal to ``1e-12``).
    compensator_radius
        Spectral radius of the discretized compensator alone.
    method, delay
        How it was discretized and whether the one-sample delay was included.
    """

    dt: float
    radius: FloatArray
    stable: bool
    worst_vertex: int
    compensator_radius: float
    method: str
    delay: bool

    @property
    def max_radius(self) -> float:
        """The largest spectral radius over the vertices."""
        return float(self.radius.max())


def sampled_stability(
    loops: Sequence[TorqueLoop],
    spec: Any,
    dt: float,
    settings: SampledSettings | None = None,
) -> SampledStability:
    """Spectral radius of the sampled loop of every vertex at period ``dt``.

    Parameters
    ----------
    loops
        One :class:`~scara_robust.synthesis.margins.TorqueLoop` per vertex.
    spec
        The continuous-time compensator (``A, B, C, D, structure``).
    dt
        Period [s].
    settings
        Discretization, delay, tolerance (:class:`SampledSettings`).
    """
    if len(loops) == 0:
        raise ParameterError("no vertex to check the sampled loop on.")
    settings = settings or SampledSettings()
    disc = discretize(spec, dt, method=settings.method)
    with limit_blas_threads(1):  # many small matrices: BLAS threads only contend
        return _stability(loops, disc, settings)


def _stability(
    loops: Sequence[TorqueLoop], disc: DiscreteCompensator, settings: SampledSettings
) -> SampledStability:
    radius = _radii(_LoopStack.of(loops), disc, settings.delay)
    return SampledStability(
        dt=disc.dt,
        radius=radius,
        stable=bool(radius.max() < 1.0 - settings.radius_margin),
        worst_vertex=_argmax(radius),
        compensator_radius=disc.spectral_radius,
        method=settings.method,
        delay=settings.delay,
    )


def _argmax(radius: FloatArray) -> int:
    """Index of the largest radius; vertices tied to rounding (``1e-12`` relative, e.g. ones
    that differ only in a parameter the unstable mode does not see) go to the lowest index."""
    return int(np.flatnonzero(radius >= radius.max() * (1.0 - 1e-12))[0])


def _radii(
    stack: _LoopStack,
    disc: DiscreteCompensator,
    delay: bool,
    vertices: NDArray[np.intp] | None = None,
    steps: PlantSteps | None = None,
) -> FloatArray:
    """Spectral radius of the sampled loop of every vertex (or of ``vertices``): one batched
    ZOH of the plants (kept in ``steps``) and one batched ``eigvals`` of the stacked loop
    matrices."""
    if vertices is not None:
        stack = stack.take(vertices)
    if steps is None or vertices is not None:
        Phi, Gam = _PlantBlocks.of(stack.A_p, stack.B_p).zoh(disc.dt)
    else:
        Phi, Gam = steps.zoh(stack.A_p, stack.B_p, disc.dt)
    mats, dropped = _assemble_batch(Phi, Gam, stack, disc, delay, split=True)
    radius: FloatArray = np.abs(stacked_eigvals(mats)).max(axis=1)
    if dropped:  # Ad is a diagonal block of the loop matrix: its eigenvalues are the loop's
        radius = np.maximum(radius, disc.spectral_radius)
    return radius


@dataclass(frozen=True, eq=False)
class LargestStableDt:
    """Result of :func:`largest_stable_dt`.

    Attributes
    ----------
    dt
        Largest period [s] such that every scanned period up to it (from the scan's start,
        ``SampledSettings.scan_from``) is stable at every vertex (``nan`` if the grid's
        smallest period is already unstable).
    first_unstable_dt
        The smallest unstable period found [s] (``inf`` if none on the grid).
    worst_vertex
        The vertex that loses stability first: the largest radius at ``first_unstable_dt``
        (the lowest index among radii equal to ``1e-12``).
    grid, max_radius
        The grid [s] and the largest spectral radius at each of its periods (``nan`` where
        not scanned).
    method, delay
        The analysis' discretization and delay.
    timings
        Seconds spent.
    """

    dt: float
    first_unstable_dt: float
    worst_vertex: int
    grid: FloatArray
    max_radius: FloatArray
    method: str
    delay: bool
    timings: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The record of ``summary.json`` (``largest_stable_dt``) and ``design.json``."""
        return {
            "dt": float(self.dt) if np.isfinite(self.dt) else None,
            "first_unstable_dt": (
                float(self.first_unstable_dt) if np.isfinite(self.first_unstable_dt) else None
            ),
            "worst_vertex": int(self.worst_vertex),
            "method": self.method,
            "delay": bool(self.delay),
        }


def largest_stable_dt(
    loops: Sequence[TorqueLoop],
    spec: Any,
    settings: SampledSettings | None = None,
    *,
    steps: PlantSteps | None = None,
) -> LargestStableDt:
    """The longest period for which the sampled loop stays stable at every vertex.

    The grid of ``settings.dt_grid`` is scanned upwards from ``settings.scan_from`` (from its
    first period when that one is unstable); between the last stable and the first unstable
    period the boundary is bisected.

    Parameters
    ----------
    loops
        One :class:`~scara_robust.synthesis.margins.TorqueLoop` per vertex.
    spec
        The continuous-time compensator (``A, B, C, D, structure``).
    settings
        Discretization, delay, grid, tolerance (:class:`SampledSettings`).
    steps
        The plants' discretizations at the scanned periods, shared with other calls on the
        same plants (:class:`PlantSteps`); ``None``: computed here.
    """
    settings = settings or SampledSettings()
    if len(loops) == 0:
        raise ParameterError("no vertex to check the sampled loop on.")
    with limit_blas_threads(1):
        return _largest(loops, spec, settings, steps)


def _largest(
    loops: Sequence[TorqueLoop], spec: Any, settings: SampledSettings, steps: PlantSteps | None
) -> LargestStableDt:
    t0 = time.perf_counter()
    grid = settings.grid
    stack = _LoopStack.of(loops)
    limit = 1.0 - settings.radius_margin
    suspects: list[int] = []  # vertices found unstable at some period

    def full(dt: float, scanned: bool = False) -> tuple[bool, float, int]:
        """``(stable, largest radius, worst vertex)`` at ``dt`` over every vertex (the plants'
        steps of the ``scanned`` periods kept)."""
        disc = discretize(spec, dt, method=settings.method)
        r = _radii(stack, disc, settings.delay, steps=steps if scanned else None)
        suspects.extend(int(i) for i in np.flatnonzero(r >= limit)[:8] if int(i) not in suspects)
        return bool(r.max() < limit), float(r.max()), _argmax(r)

    def suspect_stable(dt: float) -> bool:
        disc = discretize(spec, dt, method=settings.method)
        return bool(_radii(stack, disc, settings.delay, np.asarray(suspects)).max() < limit)

    radii = np.full(grid.size, np.nan)
    for start in dict.fromkeys((settings.scan_start, 0)):  # from 0 if the start is unstable
        last_ok, first_bad, worst = float("nan"), float("inf"), -1
        for k in range(start, grid.size):
            stable, radii[k], worst = full(float(grid[k]), scanned=True)
            if not stable:
                first_bad = float(grid[k])
                break
            last_ok = float(grid[k])
        if np.isfinite(last_ok) or not np.isfinite(first_bad):
            break
    if np.isfinite(first_bad) and np.isfinite(last_ok):
        while True:  # bisect on the suspects; the stable end is then checked on every vertex
            lo, hi = last_ok, first_bad
            for _ in range(settings.bisect_steps):
                mid = float(np.sqrt(lo * hi))
                lo, hi = (mid, hi) if suspect_stable(mid) else (lo, mid)
            if lo == last_ok or full(lo)[0]:
                break  # else a vertex unstable at lo joined the suspects: bisect again
        last_ok, first_bad = lo, hi
        # the vertex that loses stability first: the largest radius of all at first_bad
        worst = _argmax(_radii(stack, discretize(spec, hi, method=settings.method), settings.delay))
    return LargestStableDt(
        dt=last_ok,
        first_unstable_dt=first_bad,
        worst_vertex=worst,
        grid=grid,
        max_radius=radii,
        method=settings.method,
        delay=settings.delay,
        timings={"total_s": time.perf_counter() - t0},
    )
