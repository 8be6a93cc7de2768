"""The worst-case gain's frequency-wise bound: the γ fixed D–G scalings prove at one frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scara_robust.synthesis import mu, wcgain

NW, NE = 4, 2  # four real scalars, one full complex 2 x 2 performance block
BLOCKS = ([1] * NW + [NE], [1] * NW + [2])


def _matrix(seed: int, scale: float = 0.2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    n = NW + NE
    return scale * (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n)))


def _bisect(M: np.ndarray, tol: float) -> float:
    """The former method: bisection on γ of the verified ab13md bound of diag(I, I/γ) M."""

    def ok(gamma: float) -> bool:
        S = M.copy()
        S[NW:] /= gamma
        return mu.mu_upper_dg(S, *BLOCKS) <= 1.0

    lo, hi = 0.0, 1.0
    while not ok(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _realized(M: np.ndarray, n: int, seed: int) -> float:
    """Largest σ̄(F_u(M, Δ)) over random real diagonal Δ in the unit box and its corners."""
    rng = np.random.default_rng(seed)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * NW)).reshape(NW, -1).T
    best = 0.0
    for d in np.vstack([corners, rng.uniform(-1, 1, (n, NW))]):
        D = np.diag(d)
        F = M[NW:, NW:] + M[NW:, :NW] @ D @ np.linalg.solve(
            np.eye(NW) - M[:NW, :NW] @ D, M[:NW, NW:]
        )
        best = max(best, float(np.linalg.norm(F, 2)))
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gamma_at_one_frequency_between_realized_gain_and_bisection(seed):
    M = _matrix(seed)
    assert mu.mu_upper_dg(M[:NW, :NW]) < 1  # robustly stable at this frequency
    gamma, sc = wcgain._gamma_at(M, NW, BLOCKS, (0.0, 0.0), 1e-4, [])
    assert sc is not None
    assert _realized(M, 400, seed) <= gamma <= _bisect(M, 1e-4) * (1 + 1e-3)
    # the same scalings, handed back in the pool, prove the same γ without ab13md
    again, _ = wcgain._gamma_at(M, NW, BLOCKS, (gamma, 0.0), 1e-4, [sc])
    assert again == pytest.approx(gamma, rel=1e-12)


def test_gamma_proven_re_checks_the_scalings():
    M = _matrix(3)
    gamma, sc = wcgain._gamma_at(M, NW, BLOCKS, (0.0, 0.0), 1e-4, [])
    psi, g = sc
    # the defining inequality holds at γ and fails just below it
    for factor, sign in ((1.0, -1), (0.99, 1)):
        t = 1 / (factor * gamma) ** 2
        W = np.r_[psi[:NW], t * psi[NW:]]
        F = M.conj().T @ (W[:, None] * M) + 1j * (g[:, None] * M - M.conj().T * g[None, :])
        F = 0.5 * (F + F.conj().T) - np.diag(psi)
        assert sign * np.linalg.eigvalsh(F).max() > 0


def test_without_uncertainty_the_bound_is_the_largest_singular_value():
    M = _matrix(4)[NW:, NW:]
    gamma = wcgain._gamma_proven(M, 0, (np.ones(NE), np.zeros(NE)))
    assert gamma == pytest.approx(np.linalg.norm(M, 2), rel=2e-6)
    assert gamma >= np.linalg.norm(M, 2)


def test_no_gain_is_proven_where_the_box_is_not_robustly_stable():
    M = _matrix(5)
    M[:NW, :NW] = 2.0 * np.eye(NW)  # δ = 0.5 makes I - M Δ singular
    assert wcgain._gamma_proven(M, NW, (np.ones(NW + NE), np.zeros(NW + NE))) == math.inf
    gamma, _ = wcgain._gamma_at(M, NW, BLOCKS, (0.0, 1.0), 1e-3, [])
    assert gamma == math.inf
