"""``wcgain``-grade worst-case gain of the tracking channel ``r -> e = M r - q`` over the box.

* **Upper bound**, frequency by frequency: with the tracking error rows scaled by ``1/γ``, a μ
  upper bound below 1 for the structure (the box's real scalars, one full complex performance
  block) proves ``σ̄(F_u(N(jω), Δ)) ≤ γ`` for every ``Δ`` in the box (main loop theorem); SLICOT
  ``ab13md`` per decoupled joint group, re-checked on its D, G, and a bisection on ``γ``. The
  peak over the grid (worst frequencies first, one test per frequency once the peak is known)
  is the bound. Frozen configuration ``q0``.
* **Lower bound**: the H∞ norm (SLICOT ``ab13dd``) of concrete loops: the box corners and
  random points ranked by their gain on a frequency grid, the best few measured with
  ``ab13dd``, refined by a bounded local search from the worst (measured again): a real
  parameter with that gain.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
import slycot
from numpy.typing import NDArray

from ..errors import ParameterError, VerificationError
from ..lti.lft import UncertainLoop
from .hinf import freqresp, hinf_norm, sigma_max_batch

__all__ = ["WorstCaseGain", "worst_case_gain"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class WorstCaseGain:
    """A bracket on the worst-case H∞ gain of ``r -> M r - q`` over the box.

    Attributes
    ----------
    lower, upper
        The gain of a concrete loop in the box, and the frequency-wise μ bound.
    omega_upper
        Frequency of the upper bound's peak [rad/s].
    worst_parameters
        Physical parameters of the loop giving ``lower`` (name -> value).
    worst_delta
        Their normalized vector.
    nominal
        H∞ gain of the nominal loop.
    omega, upper_curve
        Frequencies [rad/s] and the bound proven at each (tight near the peak; elsewhere the
        bound that earlier scalings prove, at most the peak).
    timings
        Seconds per bound.
    """

    lower: float
    upper: float
    omega_upper: float
    worst_parameters: dict[str, float]
    worst_delta: FloatArray
    nominal: float
    omega: FloatArray
    upper_curve: FloatArray
    timings: dict[str, float] = field(default_factory=dict)


def _n_out(loop: UncertainLoop) -> int:
    n = len(loop.joint_names)
    if loop.Cy.shape[0] != 2 * n:
        raise ParameterError(
            "the worst-case gain needs the tracking error output: build the loop with "
            "reference_model=M (uncertain_loop(..., reference_model=weights.M))."
        )
    return n


def _group_matrix(loop: UncertainLoop, N: NDArray[np.complex128], g: int) -> Any:
    """``[[M_zw, M_zr]; [M_ew, M_er]]`` of group ``g`` and its block structure."""
    n = len(loop.joint_names)
    ch = loop.group_channels(g)
    joints = np.asarray(loop.groups[g], dtype=np.intp)
    nz = loop.n_channels
    rows = np.r_[ch, nz + n + joints]
    cols = np.r_[ch, nz + joints]
    Ng = N[:, rows][:, :, cols]
    nblock = [1] * ch.size + [joints.size]
    itype = [1] * ch.size + [2]
    return Ng, ch.size, nblock, itype


Scalings = tuple[FloatArray, FloatArray]


def _dg_scalings(S: NDArray[np.complex128], nblock: list[int], itype: list[int]) -> Scalings:
    """``(ψ, g)`` of SLICOT ``ab13md`` on ``S``: ``Ψ = diag(ψ) = D²`` and ``G = diag(g)``, ``G``
    zeroed on the full complex block (where it is not a valid scaling)."""
    n = S.shape[0]
    if len(nblock) == 1:
        return np.ones(n), np.zeros(n)
    _, d, g, _ = slycot.ab13md(S, np.asarray(nblock, np.int64), np.asarray(itype, np.int64))
    d = np.asarray(d, float)
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise VerificationError("ab13md returned non-positive D scalings.")
    g = np.asarray(g, float).copy()
    g[n - nblock[-1] :] = 0.0
    return d**2, g


def _gamma_proven(M: NDArray[np.complex128], nw: int, sc: Scalings) -> float:
    """The smallest ``γ`` that fixed scalings prove at one frequency, re-checked.

    With ``Ψ = diag(ψ)``, ``G = diag(g)`` (zero on the performance block) and ``t = 1/γ²`` the
    test ``μ(diag(I, I/γ) M) ≤ 1`` reads ``F(t) = F0 + t H ⪯ 0``, ``F0 = Mᴴ diag(ψ_w, 0) M +
    j(G M − Mᴴ G) − Ψ``, ``H = M_eᴴ diag(ψ_e) M_e ⪰ 0``: affine in ``t``. With ``−F0 = L Lᴴ``
    (which also proves robust stability, ``μ(M_ww) < 1``, there) the largest ``t`` is
    ``1/λmax(L⁻¹ H L⁻ᴴ)``. ``inf`` when ``F0`` is not negative definite.
    """
    psi, g = sc
    Mw, Me = M[:nw], M[nw:]
    Mh = M.conj().T
    F0 = Mw.conj().T @ (psi[:nw, None] * Mw) + 1j * (g[:, None] * M - Mh * g[None, :])
    F0 = 0.5 * (F0 + F0.conj().T) - np.diag(psi)
    H = Me.conj().T @ (psi[nw:, None] * Me)
    try:
        L = np.linalg.cholesky(-F0)
    except np.linalg.LinAlgError:
        return math.inf
    X = np.linalg.solve(L, H)  # (scipy's complex solve_triangular is far slower here)
    Y = np.linalg.solve(L, X.conj().T)
    lam = float(np.linalg.eigvalsh(0.5 * (Y + Y.conj().T)).max())
    if lam <= 0.0:
        return 0.0
    gamma = math.sqrt(lam) * (1.0 + 1e-6)
    if np.linalg.eigvalsh(F0 + H / gamma**2).max() > 0.0:  # re-check in numpy
        return math.inf
    return gamma


def _gamma_at(
    M: NDArray[np.complex128],
    nw: int,
    blocks: tuple[list[int], list[int]],
    start: tuple[float, float],
    tol: float,
    pool: list[Scalings],
) -> tuple[float, Scalings | None]:
    """A proven ``γ`` at one frequency and the scalings proving it.

    ``start = (peak, γ0)``: scalings already found (``pool``, newest first) are tried in numpy
    and accepted when they prove ``γ ≤ peak`` (the running peak; this frequency does not raise
    it). Otherwise ``ab13md`` at ``γ0`` and then at the ``γ`` its scalings prove, until that
    ``γ`` moves by less than ``tol`` (relative) or falls below the peak; the smallest ``γ``
    proven is returned (``inf``: nothing proven, not even robust stability).
    """
    peak, gamma = start
    best, best_sc = math.inf, None
    for sc in pool[::-1]:
        gk = _gamma_proven(M, nw, sc)
        if gk < best:
            best, best_sc = gk, sc
        if best <= peak:
            return best, best_sc
    gamma = max(gamma, peak, 1e-9)
    for _ in range(40):
        S = M.copy()
        S[nw:] /= gamma
        sc = _dg_scalings(S, *blocks)
        gk = _gamma_proven(M, nw, sc)
        if gk < best:
            best, best_sc = gk, sc
        if best <= peak or (math.isfinite(gk) and abs(gk - gamma) <= tol * gamma):
            break
        gamma = gk if math.isfinite(gk) else 4.0 * gamma
        if gamma > 1e8:
            break
    return best, best_sc


def _upper(
    loop: UncertainLoop, omega: FloatArray, tol: float, order: NDArray[np.complex128]
) -> tuple[float, float, FloatArray]:
    """The frequency-wise bound: per group, frequencies in decreasing gain of the group's
    joints in ``order`` (the frequency response of the worst loop found, a lower estimate),
    each proven by earlier scalings when they suffice."""
    N = loop.transfer(omega)
    curve = np.zeros(omega.size)
    best, w_best = 0.0, math.nan
    for g in range(len(loop.groups)):
        Ng, nw, nb, it = _group_matrix(loop, N, g)
        pool: list[Scalings] = []
        peak = 0.0
        joints = np.asarray(loop.groups[g], dtype=np.intp)
        low = sigma_max_batch(order[:, joints][:, :, joints])
        for k in np.argsort(-low):
            gk, sc = _gamma_at(Ng[k], nw, (nb, it), (peak, float(low[k])), tol, pool)
            if not math.isfinite(gk):
                return math.inf, math.nan, np.full(omega.size, np.inf)
            if sc is not None and all(sc is not p for p in pool):
                pool.append(sc)
                del pool[:-4]
            curve[k] = max(curve[k], gk)
            peak = max(peak, gk)
            if gk > best:
                best, w_best = gk, float(omega[k])
    return best, w_best, curve


def _hinf(loop: UncertainLoop, delta: FloatArray) -> float:
    n = len(loop.joint_names)
    try:
        A, B, C, D = loop.sample(delta)
    except ParameterError:
        return math.inf
    if np.linalg.eigvals(A).real.max() >= 0:
        return math.inf
    return float(hinf_norm(A, B, C[n:], D[n:])[0])


def _grid_gain(loop: UncertainLoop, delta: FloatArray, omega: FloatArray) -> float:
    """Largest ``σ̄`` of ``r -> e`` over ``omega`` at ``δ`` (``inf`` where the loop is unstable
    or not well posed): from the modal form (one eigendecomposition, then ``O(n)`` per
    frequency) when its eigenvectors are well conditioned. Ranks and steers the search only:
    the gains reported are ``ab13dd``'s."""
    n = len(loop.joint_names)
    try:
        A, B, C, D = loop.sample(delta)
    except ParameterError:
        return math.inf
    lam, V = np.linalg.eig(A)
    if lam.real.max() >= 0:
        return math.inf
    if np.linalg.cond(V) > 1e8:
        return float(sigma_max_batch(freqresp(A, B, C[n:], D[n:], omega)).max())
    CV, VB = C[n:] @ V, np.linalg.solve(V, B)
    F = (CV[None] / (1j * omega[:, None, None] - lam[None, None, :])) @ VB[None] + D[n:][None]
    return float(sigma_max_batch(F).max())


def _lower(
    loop: UncertainLoop, n_random: int, seed: int, maxfev: int, n_exact: int = 3
) -> tuple[float, FloatArray]:
    """The corners and random points ranked by their gain on a frequency grid, the ``n_exact``
    best measured with ``ab13dd``, a bounded Nelder–Mead from the worst on the gain over a
    band about its peak, and the result measured with ``ab13dd`` again."""
    P = len(loop.parameters)
    scaled = np.array([p.scaled for p in loop.parameters])
    if not scaled.all():
        raise ParameterError("the worst-case gain is computed on a frozen-configuration loop.")
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * P, indexing="ij")).reshape(P, -1).T
    rng = np.random.default_rng(seed)
    pts = np.vstack([corners, rng.uniform(-1.0, 1.0, (n_random, P))])
    alpha = loop.max_real_poles(pts)[0]
    if np.any(alpha >= 0):
        i = int(np.argmax(alpha >= 0))
        raise VerificationError(
            f"a loop in the box is unstable at {loop.physical(pts[i])}: no finite worst-case gain."
        )
    grid = np.geomspace(1e-2, 1e3, 80)
    estimate = np.array([_grid_gain(loop, d, grid) for d in pts])
    top = np.argsort(-estimate)[:n_exact]
    exact = np.array([_hinf(loop, pts[i]) for i in top])
    i = int(top[int(np.argmax(exact))])
    g_i = float(exact.max())
    A, B, C, D = loop.sample(pts[i])
    w_peak = _peak_frequency(A, B, C, D, len(loop.joint_names))
    band = w_peak * np.geomspace(0.5, 2.0, 25) if 0 < w_peak < math.inf else grid
    res = scipy.optimize.minimize(
        lambda d: -_grid_gain(loop, np.clip(d, -1.0, 1.0), band),
        pts[i],
        method="Nelder-Mead",
        bounds=[(-1.0, 1.0)] * P,
        options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-5},
    )
    x = np.clip(np.asarray(res.x, float), -1.0, 1.0)
    g = _hinf(loop, x)
    return (g, x) if g > g_i else (g_i, pts[i])


def worst_case_gain(
    loop: UncertainLoop,
    *,
    omega: FloatArray | None = None,
    tol: float = 1e-3,
    n_random: int = 32,
    seed: int = 0,
    maxfev: int = 60,
) -> WorstCaseGain:
    """Bracket the worst-case gain of ``r -> M r - q`` over the box (``k = 1``).

    Parameters
    ----------
    loop
        A frozen-configuration loop with the tracking error output
        (``uncertain_loop(..., reference_model=M)``).
    omega
        Frequency grid of the upper bound [rad/s] (default ``geomspace(1e-2, 1e3, 41)``).
    tol
        Relative change of ``γ`` at which the ``ab13md`` iteration at one frequency stops.
    n_random, seed, maxfev
        Random points beside the corners, their seed, and the local search's evaluations.

    Raises
    ------
    VerificationError
        The bounds contradict each other, or a loop in the box is unstable.
    """
    n = _n_out(loop)
    w = np.geomspace(1e-2, 1e3, 41) if omega is None else np.sort(np.asarray(omega, float))
    t0 = time.perf_counter()
    lower, delta = _lower(loop, n_random, seed, maxfev)
    t1 = time.perf_counter()
    A, B, C, D = loop.sample(delta)
    w_worst = _peak_frequency(A, B, C, D, n)
    if omega is None and 0.0 < w_worst < math.inf:  # the worst loop's own peak joins the grid
        w = np.unique(np.append(w, w_worst))
    order = freqresp(A, B, C[n:], D[n:], w)
    upper, w_peak, curve = _upper(loop, w, tol, order)
    t2 = time.perf_counter()
    if upper < lower * (1 - 1e-3):
        raise VerificationError(
            f"worst-case gain: upper bound {upper:.6g} below a realized gain {lower:.6g}; "
            "refine omega."
        )
    return WorstCaseGain(
        lower=lower,
        upper=upper,
        omega_upper=w_peak,
        worst_parameters=loop.physical(delta),
        worst_delta=delta,
        nominal=_hinf(loop, np.zeros(len(loop.parameters))),
        omega=w,
        upper_curve=curve,
        timings={"lower_s": t1 - t0, "upper_s": t2 - t1},
    )


def _peak_frequency(A: FloatArray, B: FloatArray, C: FloatArray, D: FloatArray, n: int) -> float:
    return float(hinf_norm(A, B, C[n:], D[n:])[1])
