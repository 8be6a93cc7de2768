"""``wcgain``-grade worst-case gain of the tracking channel ``r -> e = M r - q`` over the box.

* **Upper bound**, frequency by frequency: with the tracking error rows scaled by ``1/γ``, a μ
  upper bound below 1 for the structure (the box's real scalars, one full complex performance
  block) proves ``σ̄(F_u(N(jω), Δ)) ≤ γ`` for every ``Δ`` in the box (main loop theorem); SLICOT
  ``ab13md`` per decoupled joint group, re-checked on its D, G, and a bisection on ``γ``. The
  peak over the grid (worst frequencies first, one test per frequency once the peak is known)
  is the bound. Frozen configuration ``q0``.
* **Lower bound**: the H∞ norm (SLICOT ``ab13dd``) of concrete loops at the box corners and
  random points, refined by a bounded local search from the worst: a real parameter with that
  gain.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..errors import ParameterError, VerificationError
from ..lti.lft import UncertainLoop
from .hinf import hinf_norm
from .mu import mu_upper_dg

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
        Frequencies [rad/s] and the bound proven at each (worst frequencies are bisected, the
        others only checked against the running peak: there the curve holds the peak).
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


def _gamma_at(
    M: NDArray[np.complex128],
    nw: int,
    blocks: tuple[list[int], list[int]],
    gamma0: float,
    tol: float,
) -> float:
    """Smallest ``γ >= gamma0`` (to ``tol``) with ``μ(diag(I, I/γ) M) ≤ 1``."""

    def ok(gamma: float) -> bool:
        S = M.copy()
        S[nw:] /= gamma
        return mu_upper_dg(S, *blocks) <= 1.0

    if ok(gamma0):
        return gamma0
    lo, hi = gamma0, max(2.0 * gamma0, 1e-6)
    while not ok(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e8:
            return math.inf
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _upper(loop: UncertainLoop, omega: FloatArray, tol: float) -> tuple[float, float, FloatArray]:
    N = loop.transfer(omega)
    nz = loop.n_channels
    n = len(loop.joint_names)
    nominal = np.linalg.norm(N[:, nz + n :, nz:], ord=2, axis=(1, 2))
    curve = np.zeros(omega.size)
    best, w_best = 0.0, math.nan
    for g in range(len(loop.groups)):
        Ng, nw, nb, it = _group_matrix(loop, N, g)
        rs = max(mu_upper_dg(Ng[k, :nw, :nw]) for k in range(omega.size)) if nw else 0.0
        if rs >= 1.0:
            return math.inf, math.nan, np.full(omega.size, np.inf)
        peak = 0.0
        for k in np.argsort(-nominal):
            gk = _gamma_at(Ng[k], nw, (nb, it), max(peak, 1e-9), tol)
            curve[k] = max(curve[k], gk)
            if gk > peak:
                peak = gk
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


def _lower(loop: UncertainLoop, n_random: int, seed: int, maxfev: int) -> tuple[float, FloatArray]:
    P = len(loop.parameters)
    scaled = np.array([p.scaled for p in loop.parameters])
    if not scaled.all():
        raise ParameterError("the worst-case gain is computed on a frozen-configuration loop.")
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * P, indexing="ij")).reshape(P, -1).T
    rng = np.random.default_rng(seed)
    pts = np.vstack([corners, rng.uniform(-1.0, 1.0, (n_random, P))])
    gains = np.array([_hinf(loop, d) for d in pts])
    if np.isinf(gains).any():
        i = int(np.argmax(np.isinf(gains)))
        raise VerificationError(
            f"a loop in the box is unstable at {loop.physical(pts[i])}: no finite worst-case gain."
        )
    i = int(np.argmax(gains))
    res = scipy.optimize.minimize(
        lambda d: -_hinf(loop, np.clip(d, -1.0, 1.0)),
        pts[i],
        method="Nelder-Mead",
        bounds=[(-1.0, 1.0)] * P,
        options={"maxfev": maxfev, "xatol": 1e-3, "fatol": 1e-5},
    )
    x = np.clip(np.asarray(res.x, float), -1.0, 1.0)
    g = _hinf(loop, x)
    return (g, x) if g > gains[i] else (float(gains[i]), pts[i])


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
        Relative tolerance of the bisections on ``γ``.
    n_random, seed, maxfev
        Random points beside the corners, their seed, and the local search's evaluations.

    Raises
    ------
    VerificationError
        The bounds contradict each other, or a loop in the box is unstable.
    """
    _n_out(loop)
    w = np.geomspace(1e-2, 1e3, 41) if omega is None else np.sort(np.asarray(omega, float))
    t0 = time.perf_counter()
    lower, delta = _lower(loop, n_random, seed, maxfev)
    t1 = time.perf_counter()
    upper, w_peak, curve = _upper(loop, w, tol)
    t2 = time.perf_counter()
    if upper < lower and omega is None:
        # the grid missed the worst loop's peak: add it and bound again
        A, B, C, D = loop.sample(delta)
        w = np.unique(np.append(w, _peak_frequency(A, B, C, D, len(loop.joint_names))))
        upper, w_peak, curve = _upper(loop, w, tol)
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
