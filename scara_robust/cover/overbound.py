"""Stable, minimum-phase rational over-bounds of a magnitude on a frequency grid.

For a target ``d(ω)`` the weight's squared magnitude ``|W(jω)|² = N(ω²)/D(ω²)`` (``N``, ``D``
polynomials of degree ``order``) solves the log-Chebyshev problem
``min γ  s.t.  d² ≤ N/D ≤ γ d²`` by bisection on ``γ``, each step a linear program (HiGHS).
``N, D > 0`` on a wider grid and at ``ω = 0`` and ``ω → ∞`` make both spectrally factorizable;
the left-half-plane factors give a stable, minimum-phase ``W``.
"""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.optimize import linprog

from ..errors import CoverError, ParameterError
from .inputs import as_omega, check_order
from .magnitudes import tf_eval
from .settings import OverboundSettings

__all__ = ["fit_magnitude_overbound"]


def fit_magnitude_overbound(
    omega: np.ndarray,
    magnitude: np.ndarray,
    order: int = 2,
    *,
    dc_magnitude: float = 0.0,
    hf_magnitude: float = 0.0,
    settings: OverboundSettings | None = None,
) -> control.TransferFunction:
    """Stable, minimum-phase ``W`` of a given order with ``|W(jω)| ≥ magnitude`` (log-Chebyshev).

    Minimises ``max_ω |log|W(jω)| − log magnitude(ω)|`` subject to ``|W(jω)| ≥ magnitude(ω)`` on
    the grid, ``|W(0)| ≥ dc_magnitude`` and ``|W(∞)| ≥ hf_magnitude``, by bisection on the
    level, each step a linear program in the coefficients of ``|W|² = N(ω²)/D(ω²)``, followed
    by spectral factorisation. Among the feasible points of a level the LP picks the one with
    the smallest summed relative over-bound ``(N − d² D)/(d² D_ref)``, so the weight is tight in
    the median and not only at its worst frequency. The result over-bounds the target exactly on
    the grid and at the asymptotes (a final gain absorbs the factorisation's round-off).

    Parameters
    ----------
    omega : array_like
        Positive frequencies [rad/s], shape ``(F,)``.
    magnitude : array_like
        Non-negative lower bound on ``|W(jω)|``, shape ``(F,)``.
    order : int, optional
        Number of poles (and zeros) of ``W``; ``0`` gives a constant.
    dc_magnitude, hf_magnitude : float, optional
        Lower bounds on the DC gain and on the high-frequency gain.
    settings : OverboundSettings, optional
        Bisection tolerance, floor and spectral grid (default
        :class:`~scara_robust.cover.OverboundSettings`).

    Returns
    -------
    control.TransferFunction
        SISO weight with monic denominator.

    Raises
    ------
    ParameterError
        Negative order, bad shapes or values.
    CoverError
        The linear programs fail (numerically) even at the trivially feasible level.
    """
    cfg = OverboundSettings() if settings is None else settings
    r = check_order(order)
    omega = as_omega(omega, allow_zero=False)
    mag = np.asarray(magnitude, dtype=float).reshape(-1)
    if mag.shape != omega.shape or not np.all(np.isfinite(mag)) or np.any(mag < 0):
        raise ParameterError("magnitude must be finite, non-negative and shaped like omega")
    top = max(float(mag.max()), float(dc_magnitude), float(hf_magnitude))
    if top <= 0:
        top = 1.0
    lo_mag = max(cfg.floor, 1e-12) * top
    mag = np.maximum(mag, lo_mag)
    L = mag**2
    L_dc = max(float(dc_magnitude), lo_mag) ** 2
    L_hf = max(float(hf_magnitude), lo_mag) ** 2
    if r == 0:
        k = math.sqrt(max(L.max(), L_dc, L_hf))
        return control.tf([k], [1.0])
    # work with targets normalised to a peak of 1 (LP tolerances are absolute)
    unit = max(float(L.max()), L_dc, L_hf)
    lp = _OverboundLP(omega, L / unit, L_dc / unit, L_hf / unit, r, cfg)
    best = _bisect(lp, cfg.tol_db)
    n_c, d_c = best[: r + 1].copy(), best[r + 1 :]
    # enforce the asymptotic constraints exactly (the LP meets them only to its tolerance);
    # raising n_0 or n_r only raises N(x) for x >= 0, so the over-bound is kept
    n_c[-1] = max(n_c[-1], lp.L_hf * d_c[-1])
    n_c[0] = max(n_c[0], lp.L_dc * d_c[0])
    num = _spectral_factor(n_c, lp.xs) * math.sqrt(unit)
    den = _spectral_factor(d_c, lp.xs)
    return _exact_overbound(num, den, lp.wc, omega, mag, dc_magnitude, hf_magnitude)


class _OverboundLP:
    """The linear programs of one over-bound in ``c = [n_0..n_r, d_0..d_r]``.

    Frequencies are scaled by ``wc`` (the grid's geometric centre) and the targets ``L = d²``
    by their peak, so that HiGHS's absolute tolerances are meaningful.
    """

    def __init__(
        self,
        omega: np.ndarray,
        L: np.ndarray,
        L_dc: float,
        L_hf: float,
        r: int,
        cfg: OverboundSettings,
    ) -> None:
        self.r, self.L, self.L_dc, self.L_hf = r, L, L_dc, L_hf
        self.wc = math.sqrt(float(omega.min()) * float(omega.max()))
        x = (omega / self.wc) ** 2
        ext = 10.0**cfg.spectral_extend_decades
        spectral = np.geomspace(omega.min() / ext, omega.max() * ext, cfg.spectral_points)
        self.xs = (spectral / self.wc) ** 2
        powers = np.arange(r + 1)
        self.Vx = x[:, None] ** powers  # (F, r+1)
        Vs = self.xs[:, None] ** powers
        zeros_s = np.zeros_like(Vs)
        s_prof = (1.0 + self.xs) ** r
        self.e_lead = np.zeros(r + 1)
        self.e_lead[-1] = 1.0
        e0 = np.zeros(r + 1)
        e0[0] = 1.0
        rows = [
            np.hstack([-self.Vx, L[:, None] * self.Vx]),  # N >= L D
            np.hstack([-Vs, zeros_s]),  # N >= 0 on the spectral grid
            np.hstack([zeros_s, -Vs]),  # D >= s_prof (normalisation + strict positivity)
            np.hstack([-self.e_lead, L_hf * self.e_lead])[None],  # n_r >= L_hf d_r (HF gain)
            np.hstack([-e0, L_dc * e0])[None],  # n_0 >= L_dc d_0 (DC gain)
            np.hstack([-self.e_lead, 0 * self.e_lead])[None],  # n_r >= 0
            np.hstack([0 * self.e_lead, -self.e_lead])[None],  # d_r >= 0
        ]
        self.A_base = np.vstack(rows)
        self.b_base = np.concatenate(
            [np.zeros(x.size), np.zeros(self.xs.size), -s_prof, np.zeros(4)]
        )
        self.L_top = max(L_hf, L[-1])
        # among the feasible points of a level, prefer the one with the smallest relative
        # over-bound (N - L D) / (L s) summed over the grid (tight in the median, not only in
        # the max)
        s_fit = (1.0 + x) ** r
        self.c_l1 = np.concatenate(
            [(self.Vx / (L * s_fit)[:, None]).sum(axis=0), -(self.Vx / s_fit[:, None]).sum(axis=0)]
        )
        # minimal D (relative to its normalisation): bounded, a valid selector of last resort
        self.c_feas = np.concatenate([np.zeros(r + 1), (Vs / s_prof[:, None]).sum(axis=0)])

    def level(self, c: np.ndarray) -> float:
        """Smallest ``γ`` at which the coefficients ``c`` are feasible (``inf`` if none)."""
        r = self.r
        Nv, Dv = self.Vx @ c[: r + 1], self.Vx @ c[r + 1 :]
        if not (np.all(Dv > 0) and c[-1] > 0):
            return math.inf
        return max(float(np.max(Nv / (self.L * Dv))), c[r] / (self.L_top * c[-1]), 1.0)

    def solve(self, gamma: float | None) -> np.ndarray | None:
        """Coefficients feasible at level ``gamma`` (no upper bound if ``None``), or ``None``."""
        r = self.r
        if gamma is None:
            A, b = self.A_base, self.b_base
        else:
            A_up = np.vstack(
                [
                    np.hstack([self.Vx, -gamma * self.L[:, None] * self.Vx]),  # N <= gamma L D
                    np.hstack([self.e_lead, -gamma * self.L_top * self.e_lead])[None],
                ]
            )
            A = np.vstack([self.A_base, A_up])
            b = np.concatenate([self.b_base, np.zeros(A_up.shape[0])])
        rs = np.abs(A).max(axis=1)
        rs[rs == 0] = 1.0
        for cost in (self.c_l1, self.c_feas):  # c_feas: plain feasibility, if c is unbounded
            res = linprog(
                cost,
                A_ub=A / rs[:, None],
                b_ub=b / rs,
                bounds=[(None, None)] * (2 * r + 2),
                method="highs",
                options={"presolve": False},  # nothing to presolve in 2 r + 2 dense columns
            )
            if res.status == 0 and res.x is not None:
                return np.asarray(res.x)
            if res.status != 3:  # infeasible (or failed): the other cost will not help
                return None
        return None


def _bisect(lp: _OverboundLP, tol_db: float) -> np.ndarray:
    """Coefficients at the lowest feasible level, to ``tol_db`` [dB of magnitude].

    The bracket comes from one LP minimising the summed relative over-bound, which gives a
    feasible level close to the optimum: its solution is feasible at its own level, hence also
    the optimum of the LP at that level. The constant weight's level is the fallback (always
    feasible).
    """
    best = lp.solve(None)
    g_hi = math.inf
    if best is not None:
        g_hi = lp.level(best) * (1.0 + 1e-9)
    if best is None or not math.isfinite(g_hi):
        g_hi = max(lp.L.max(), lp.L_hf, lp.L_dc) / min(lp.L.min(), lp.L_hf)
        g_hi = max(g_hi, 1.0) * 1.05
        best = lp.solve(g_hi)
    if best is None:
        best = lp.solve(g_hi * 10.0)
        if best is None:
            raise CoverError(
                "the rational over-bound LP failed at the trivially feasible level; the "
                "target magnitude spans too many decades (raise 'floor') or is ill-scaled"
            )
    lo, hi = 0.0, math.log(g_hi)
    tol = tol_db / 10.0 * math.log(10.0)  # dB of |W| -> natural log of |W|^2
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        sol = lp.solve(math.exp(mid))
        if sol is None:
            lo = mid
        else:
            hi, best = mid, sol
    return best


def _exact_overbound(
    num: np.ndarray,
    den: np.ndarray,
    wc: float,
    omega: np.ndarray,
    mag: np.ndarray,
    dc_magnitude: float,
    hf_magnitude: float,
) -> control.TransferFunction:
    """``W(s)`` from factors in ``σ = s / wc``, scaled to over-bound ``mag`` and the asymptotes."""
    num_s = num / wc ** np.arange(num.size - 1, -1, -1)
    den_s = den / wc ** np.arange(den.size - 1, -1, -1)
    if num_s.size > den_s.size:  # improper after trimming: drop the extra leading terms
        num_s = num_s[num_s.size - den_s.size :]
    lead = den_s[0]
    num_s, den_s = num_s / lead, den_s / lead
    W = control.tf(num_s, den_s)
    wmag = np.abs(tf_eval(num_s, den_s, omega))
    need = [float(np.max(mag / wmag))]
    w0 = abs(num_s[-1] / den_s[-1])
    if dc_magnitude > 0:
        need.append(float(dc_magnitude) / w0 if w0 > 0 else math.inf)
    winf = abs(num_s[0] / den_s[0]) if num_s.size == den_s.size else 0.0
    if hf_magnitude > 0:
        need.append(float(hf_magnitude) / winf if winf > 0 else math.inf)
    k = max(need)
    if not math.isfinite(k):
        raise CoverError(
            "the fitted weight has a zero at DC or is strictly proper although the target "
            "does not vanish there; raise the order or the floor"
        )
    if k > 1.0:
        W = control.tf(num_s * k * (1 + 1e-12), den_s)
    return W


def _spectral_factor(c: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Stable, minimum-phase ``q(σ)`` with ``|q(jw)|² = Σ c_j w^(2j)``; highest power first."""
    c = np.asarray(c, dtype=float).copy()
    vals = np.abs(c[None, :] * xs[:, None] ** np.arange(c.size)).max(axis=0)
    keep = np.flatnonzero(vals > 1e-10 * vals.max())
    deg = int(keep.max()) if keep.size else 0
    c = c[: deg + 1]
    if deg == 0:
        return np.array([math.sqrt(max(c[0], 0.0))])
    # P(σ) = Σ c_j (−σ²)^j, coefficients highest power first
    P = np.zeros(2 * deg + 1)
    for j in range(deg + 1):
        P[2 * deg - 2 * j] = c[j] * (-1.0) ** j
    roots = np.roots(P)
    roots = roots[np.argsort(roots.real)][:deg]  # the left half (roots come in ± pairs)
    mag = np.maximum(np.abs(roots), 1e-300)
    near = roots.real > -1e-7 * mag
    roots = np.where(near, roots - 1e-6 * mag, roots)  # push axis roots strictly left
    q = np.real(np.poly(roots))
    # gain from a least-squares match on the spectral grid
    x_ref = np.sqrt(xs)
    qv = np.abs(np.polyval(q, 1j * x_ref)) ** 2
    Nv = np.polyval(c[::-1], xs)
    ok = (qv > 0) & (Nv > 0)
    k2 = float(np.median(Nv[ok] / qv[ok])) if ok.any() else abs(c[-1])
    return math.sqrt(max(k2, 0.0)) * q
