"""The batched two-full-block μ bound of mu_analysis against SLICOT ab13md and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import slycot

from scara_robust.synthesis import robustness


def _stack(seed: int, k: int = 12, n: int = 3, m: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.standard_normal((k, n + m, n + m)) + 1j * rng.standard_normal((k, n + m, n + m))


@pytest.mark.parametrize("seed", [0, 1])
def test_two_block_bound_matches_ab13md(seed):
    Z = _stack(seed)
    ours = robustness._two_block_mu(Z, 3)
    ref = np.array([slycot.ab13md(z, np.array([3, 4]), np.array([2, 2]))[0] for z in Z])
    # both are D-scaled norms: ours is the minimum over d (convex), ab13md's its own optimum
    assert ours == pytest.approx(ref, rel=1e-5)
    # and never below the lower bound max(σ̄ of the diagonal blocks) that every d keeps
    lower = np.maximum(
        np.linalg.norm(Z[:, :3, :3], 2, axis=(1, 2)), np.linalg.norm(Z[:, 3:, 3:], 2, axis=(1, 2))
    )
    assert np.all(ours >= lower * (1 - 1e-12))


def test_two_block_bound_closed_form_of_a_rank_one_coupling():
    """[[0, a], [b, 0]] blocks of size 1: min_d max(|a| d, |b| / d) = sqrt(|a b|)."""
    Z = np.zeros((3, 2, 2), complex)
    Z[:, 0, 1] = [4.0, 1e-3, 2j]
    Z[:, 1, 0] = [1.0, 1e3, 8.0]
    assert robustness._two_block_mu(Z, 1) == pytest.approx([2.0, 1.0, 4.0], rel=1e-7)


def test_two_block_bound_of_a_decoupled_matrix_is_the_larger_block():
    Z = np.zeros((1, 3, 3), complex)
    Z[0, 0, 0], Z[0, 1:, 1:] = 0.3, [[1.0, 2.0], [0.0, 1.0]]
    assert robustness._two_block_mu(Z, 1)[0] == pytest.approx(np.linalg.norm(Z[0, 1:, 1:], 2))
