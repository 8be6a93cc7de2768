"""Log-barrier Newton method for the per-frequency diagonal-scaling LMI, batched over frequencies.

Solves ``min Σa + Σb  s.t.  [diag(a) E_k^H; E_k diag(b)] ⪰ 0`` for every constraint matrix
``E_k`` of every frequency at once, in numpy. The barrier
``−log det [diag(a) E^H; E diag(b)] = −Σ log b − log det(diag(a) − E^H diag(1/b) E)`` is
evaluated through the ``m × m`` Schur complement with unrolled, batched Cholesky factorisations
(gradient and Hessian in closed form). The barrier is self-concordant, so Newton needs few
steps; every frequency follows its own central path and every iterate is strictly feasible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .settings import ScalingSettings

__all__ = ["barrier_trace"]


def barrier_trace(
    E: np.ndarray,
    *,
    one_sided: bool,
    settings: ScalingSettings,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise ``Σa + Σb`` subject to ``[diag(a) E_k^H; E_k diag(b)] ⪰ 0`` per frequency.

    Every frequency follows its own central path (its own barrier parameter ``t``) and drops out
    of the batch when its duality gap ``K(m + p)/t`` is below ``settings.gap_tol`` times its
    objective. Inside the quadratic-convergence region of the barrier the full Newton step is
    taken; elsewhere a backtracking line search keeps the iterate feasible. Once centred, ``t``
    grows by ``settings.path_growth`` with a predictor step along the central path.

    Parameters
    ----------
    E : numpy.ndarray
        Constraint matrices, complex ``(F, K, p, m)``, normalised so that
        ``max_k ||E_k||_F = 1`` per frequency.
    one_sided : bool
        Fix every ``b`` to 1 and optimise ``a`` only.
    settings : ScalingSettings
        ``gap_tol``, ``newton_tol``, ``max_newton``, ``path_growth``, ``warm_factor`` are used.
    start : tuple of numpy.ndarray, optional
        Strictly feasible warm start ``(a (F, m), y (F, p))`` with ``y = 1/b`` (e.g. a previous
        active-set round, scaled up); the path is then entered at ``warm_factor`` times the
        final ``t`` of a cold start instead of at its beginning.

    Returns
    -------
    tuple of numpy.ndarray
        ``a`` ``(F, m)`` and ``y = 1/b`` ``(F, p)``.
    """
    bar = _Barrier(E, one_sided)
    F = E.shape[0]
    path = _Path(
        a=np.full((F, bar.m), 2.0),
        b=np.ones((F, bar.p)),
        t=np.empty(F),
        done=np.zeros(F, dtype=bool),
        stalled=np.zeros(F, dtype=bool),
        beta=np.full(F, 0.5),  # last accepted predictor length, per frequency
    )
    path.t = bar.m_bar / np.maximum(bar.objective(path.a, path.b), 1e-12)
    if start is not None:
        path.a = np.array(start[0], dtype=float)
        path.b = 1.0 / np.asarray(start[1], dtype=float) if not one_sided else path.b
        warm_t = (
            settings.warm_factor * bar.m_bar / (settings.gap_tol * bar.objective(path.a, path.b))
        )
        path.t = np.maximum(path.t, warm_t)
    for _ in range(60 * settings.max_newton):
        act = np.flatnonzero(~path.done)
        if act.size == 0:
            break
        _advance(bar, path, act, settings)
    return path.a, 1.0 / path.b


@dataclass
class _Path:
    """Iterates of every frequency on its central path (mutated in place)."""

    a: np.ndarray
    b: np.ndarray
    t: np.ndarray
    done: np.ndarray
    stalled: np.ndarray
    beta: np.ndarray


@dataclass(frozen=True)
class _Newton:
    """Newton system at the current iterates of the active frequencies."""

    g: np.ndarray
    H: np.ndarray
    dz: np.ndarray
    lam2: np.ndarray
    barrier: np.ndarray
    objective: np.ndarray


class _Barrier:
    """The constraint data of one batch and the barrier's value, gradient and Hessian."""

    def __init__(self, E: np.ndarray, one_sided: bool) -> None:
        F, K, p, m = E.shape
        self.E = E
        self.EH = np.conj(np.swapaxes(E, -1, -2))  # (F, K, m, p)
        # outer products of the rows of E, so that E^H diag(y) E = outer @ y
        self.outer = np.einsum("fkpi,fkpj->fkijp", np.conj(E), E).reshape(F, K * m * m, p)
        self.one_sided = one_sided
        # with b = 1 fixed, E^H diag(1/b) E is a constant
        ones = np.ones((F, p, 1), dtype=complex)
        self.EHE = (self.outer @ ones).reshape(F, K, m, m) if one_sided else None
        self.K, self.p, self.m = K, p, m
        self.nv = m if one_sided else m + p
        self.m_bar = K * self.nv
        self.eye_m = np.eye(m)

    def objective(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return a.sum(axis=1) + (0.0 if self.one_sided else b.sum(axis=1))

    def slack(self, rows: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Schur complements ``diag(a) − E^H diag(1/b) E`` of the frequencies ``rows``.

        Shape ``(n, K, m, m)``.
        """
        if self.EHE is not None:
            M = self.EHE[rows]
        else:
            inv_b = (1.0 / b)[:, :, None].astype(complex)
            M = (self.outer[rows] @ inv_b).reshape(-1, self.K, self.m, self.m)
        return self.eye_m * a[:, None, None, :] - M

    def value(self, rows: np.ndarray, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``t (Σa + Σb) + barrier`` of the frequencies ``rows``; ``inf`` where infeasible."""
        good = (a.min(axis=1) > 0) & (b.min(axis=1) > 0)
        b_safe = np.where(good[:, None], b, 1.0)
        ok, ld = _logdet(self.slack(rows, np.where(good[:, None], a, 1.0), b_safe))
        val = t * self.objective(a, b) - ld.sum(axis=1)
        if not self.one_sided:
            val = val - self.K * np.log(b_safe).sum(axis=1)
        return np.where(good & ok.all(axis=1), val, np.inf)

    def newton(self, act: np.ndarray, a: np.ndarray, b: np.ndarray, t: np.ndarray) -> _Newton:
        """Gradient, Hessian and Newton step at ``(a, b)`` of the frequencies ``act``."""
        K, m = self.K, self.m
        Q, ld_cur = _inverse_logdet(self.slack(act, a, b))  # (n, K, m, m), (n, K)
        barrier = -ld_cur.sum(axis=1) - (0.0 if self.one_sided else K * np.log(b).sum(axis=1))
        g = np.empty((act.size, self.nv))
        H = np.empty((act.size, self.nv, self.nv))
        g[:, :m] = t[:, None] - np.einsum("fkjj->fj", Q).real
        H[:, :m, :m] = _abs2(Q).sum(axis=1)
        if not self.one_sided:
            ib = 1.0 / b
            P = _small_matmul(Q, self.EH[act])  # (n, K, m, p)
            R = _small_matmul(self.E[act], P)  # (n, K, p, p): E Q E^H
            Rd = np.einsum("fkii->fi", R).real
            g[:, m:] = t[:, None] - K * ib - Rd * ib**2
            Hab = _abs2(P).sum(axis=1) * ib[:, None, :] ** 2
            H[:, :m, m:] = Hab
            H[:, m:, :m] = np.swapaxes(Hab, -1, -2)
            H[:, m:, m:] = _abs2(R).sum(axis=1) * ib[:, :, None] ** 2 * ib[:, None, :] ** 2
            diag = m + np.arange(self.p)
            H[:, diag, diag] += K * ib**2 + 2.0 * Rd * ib**3
        dz = -np.linalg.solve(H, g[..., None])[..., 0]
        lam2 = -(g * dz).sum(axis=1)
        return _Newton(g, H, dz, lam2, barrier, self.objective(a, b))


def _advance(bar: _Barrier, path: _Path, act: np.ndarray, settings: ScalingSettings) -> None:
    """One Newton (or predictor) iteration of the active frequencies ``act``."""
    aa, ba, ta = path.a[act], path.b[act], path.t[act]
    nt = bar.newton(act, aa, ba, ta)
    centred = (nt.lam2 / 2.0 <= settings.newton_tol) | path.stalled[act]
    gap_ok = bar.m_bar / ta < settings.gap_tol * nt.objective
    path.done[act[centred & gap_ok]] = True
    mv = np.flatnonzero(~centred)
    if mv.size:
        _newton_update(bar, path, act, mv, aa, ba, ta, nt)
    up = np.flatnonzero(centred & ~gap_ok)
    if up.size:
        _predictor_update(bar, path, act, up, aa, ba, ta, nt, settings.path_growth)
    path.a[act], path.b[act], path.t[act] = aa, ba, ta


def _newton_update(
    bar: _Barrier,
    path: _Path,
    act: np.ndarray,
    mv: np.ndarray,
    aa: np.ndarray,
    ba: np.ndarray,
    ta: np.ndarray,
    nt: _Newton,
) -> None:
    """Newton step of the rows ``mv`` (not centred) of the active batch, in place.

    Inside the quadratic-convergence region (``λ < 1/4``) the full step of a self-concordant
    function stays in the Dikin ellipsoid (feasible) and decreases the barrier: it is taken as
    is. Elsewhere the step backtracks (feasibility and Armijo), starting a few halvings above the
    guaranteed damped step ``1/(1 + λ)``; a row with no representable decrease is marked
    stalled (centred enough).
    """
    m = bar.m
    lam = np.sqrt(np.maximum(nt.lam2[mv], 0.0))
    alpha = np.ones(mv.size)
    far = lam >= 0.25
    if far.any():
        rows = mv[far]
        dzf = nt.dz[rows]
        val0 = ta[rows] * nt.objective[rows] + nt.barrier[rows]
        slope = (nt.g[rows] * dzf).sum(axis=1)
        af = np.minimum(1.0, 4.0 / (1.0 + lam[far]))
        okf = np.zeros(rows.size, dtype=bool)
        for _ in range(40):
            a_new = aa[rows] + af[:, None] * dzf[:, :m]
            b_new = ba[rows] if bar.one_sided else ba[rows] + af[:, None] * dzf[:, m:]
            val = bar.value(act[rows], a_new, b_new, ta[rows])
            okf = val <= val0 + 0.25 * af * slope
            if okf.all():
                break
            af = np.where(okf, af, 0.5 * af)
        path.stalled[act[rows[~okf]]] = True
        alpha[far] = np.where(okf, af, 0.0)
    aa[mv] += alpha[:, None] * nt.dz[mv, :m]
    if not bar.one_sided:
        ba[mv] += alpha[:, None] * nt.dz[mv, m:]


def _predictor_update(
    bar: _Barrier,
    path: _Path,
    act: np.ndarray,
    up: np.ndarray,
    aa: np.ndarray,
    ba: np.ndarray,
    ta: np.ndarray,
    nt: _Newton,
    growth: float,
) -> None:
    """Raise ``t`` of the centred rows ``up`` by ``growth``, with a predictor step, in place.

    The deviation of the central path from the optimum decays like ``1/t``
    (``x(t) ≈ x* + C/t``, so ``C = −t² dx/dt`` with ``dx/dt = −H⁻¹ c``), hence
    ``x(μt) ≈ x(t) − (1 − 1/μ) t H⁻¹ c``; the step is shortened until feasible and not worse.
    """
    m = bar.m
    dx = -np.linalg.solve(nt.H[up], np.ones((up.size, bar.nv, 1)))[..., 0]
    dx *= ((1.0 - 1.0 / growth) * ta[up])[:, None]
    t_new = ta[up] * growth
    val_c = t_new * nt.objective[up] + nt.barrier[up]
    beta = np.minimum(1.0, 2.0 * path.beta[act[up]])
    okp = np.zeros(up.size, dtype=bool)
    for _ in range(30):
        a_new = aa[up] + beta[:, None] * dx[:, :m]
        b_new = ba[up] if bar.one_sided else ba[up] + beta[:, None] * dx[:, m:]
        okp = bar.value(act[up], a_new, b_new, t_new) <= val_c
        if okp.all():
            break
        beta = np.where(okp, beta, 0.5 * beta)
    beta = np.where(okp, beta, 0.0)
    path.beta[act[up]] = np.maximum(beta, 1.0 / 1024.0)
    aa[up] += beta[:, None] * dx[:, :m]
    if not bar.one_sided:
        ba[up] += beta[:, None] * dx[:, m:]
    ta[up] = t_new
    path.stalled[act[up]] = False


def _inverse_logdet(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``S⁻¹`` and ``log det S`` of Hermitian positive definite matrices ``(..., m, m)``.

    LAPACK (batched Cholesky for the determinant, LU for the inverse) when every matrix is
    numerically positive definite, as the iterates of the barrier are; the unrolled
    factorisation otherwise.
    """
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        Lc, _, logdet = _cholesky(S)
        return _hpd_inverse(Lc), logdet
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1).real).sum(axis=-1)
    return np.linalg.inv(S), logdet


def _logdet(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``ok`` (positive definite) and ``log det S`` of Hermitian matrices ``(..., m, m)``.

    LAPACK's batched Cholesky when every matrix is positive definite (it raises otherwise); the
    unrolled factorisation, which reports failures per matrix, when one is not.
    """
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        _, ok, logdet = _cholesky(S)
        return ok, logdet
    logdet = 2.0 * np.log(np.diagonal(L, axis1=-2, axis2=-1).real).sum(axis=-1)
    return np.ones(S.shape[:-2], dtype=bool), logdet


def _cholesky(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unrolled, vectorised Cholesky ``S = L L^H`` of Hermitian matrices ``(..., m, m)``.

    Returns ``L``, ``ok`` (positive definite) and ``log det S``. numpy's batched routines call
    LAPACK once per small matrix and raise on the first failure; this loop over the (small)
    dimension works on the whole batch at once and reports failures per matrix.
    """
    m = S.shape[-1]
    L = np.zeros_like(S)
    ok = np.ones(S.shape[:-2], dtype=bool)
    logdet = np.zeros(S.shape[:-2])
    for j in range(m):
        Lj = L[..., j, :j]
        d2 = S[..., j, j].real - _abs2(Lj).sum(axis=-1)
        ok &= d2 > 0
        d = np.sqrt(np.where(d2 > 0, d2, 1.0))
        logdet += 2.0 * np.log(d)
        L[..., j, j] = d
        if j < m - 1:
            below = S[..., j + 1 :, j] - (L[..., j + 1 :, :j] * np.conj(Lj)[..., None, :]).sum(-1)
            L[..., j + 1 :, j] = below / d[..., None]
    return L, ok, logdet


def _hpd_inverse(L: np.ndarray) -> np.ndarray:
    """``S⁻¹ = L^-H L⁻¹`` from the Cholesky factor (vectorised forward substitution)."""
    m = L.shape[-1]
    X = np.zeros_like(L)  # X = L⁻¹ (lower triangular)
    eye = np.eye(m)
    for i in range(m):
        acc = eye[i] - (L[..., i, :i, None] * X[..., :i, :]).sum(axis=-2)
        X[..., i, :] = acc / L[..., i, i, None]
    return _small_matmul(np.conj(np.swapaxes(X, -1, -2)), X)


def _abs2(Z: np.ndarray) -> np.ndarray:
    """``|Z|²`` elementwise without the square root of ``abs``."""
    return Z.real**2 + Z.imag**2


def _small_matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Batched product of small matrices (faster than ``@`` for stacks of 4x4 matrices)."""
    return (A[..., :, :, None] * B[..., None, :, :]).sum(axis=-2)
