"""Largest singular values of stacks of small matrices, exact where a decision needs them."""

from __future__ import annotations

import numpy as np

__all__ = ["sigma_max"]


def sigma_max(Z: np.ndarray, group_axis: int | None = None) -> np.ndarray:
    """Largest singular value over the last two axes, computed exactly only where needed.

    With the Gram matrix ``G = Z^H Z``: ``max_i G_ii ≤ σ̄² ≤ min(tr G, max_i Σ_j |G_ij|)``.
    The exact value (``eigvalsh``) is computed where these bounds straddle 1 (so the
    "covered" decision ``σ̄ ≤ 1`` is exact) and, with ``group_axis``, wherever the point could
    attain the maximum along that axis (so the maxima along it are exact). Elsewhere the upper
    bound is returned.

    Parameters
    ----------
    Z : numpy.ndarray
        Complex array ``(..., p, m)``.
    group_axis : int, optional
        Axis of the leading dimensions along which maxima must be exact.

    Returns
    -------
    numpy.ndarray
        Shape ``Z.shape[:-2]``.
    """
    if Z.shape[-1] == 1 or Z.shape[-2] == 1:
        return np.sqrt((np.abs(Z) ** 2).sum(axis=(-2, -1)))
    if Z.shape[-1] > Z.shape[-2]:
        Z = np.swapaxes(Z, -1, -2)
    G = np.conj(np.swapaxes(Z, -1, -2)) @ Z
    dG = np.diagonal(G, axis1=-2, axis2=-1).real
    upper2 = np.minimum(dG.sum(axis=-1), np.abs(G).sum(axis=-1).max(axis=-1))
    lower2 = dG.max(axis=-1)
    need = (upper2 > 1.0) & (lower2 <= 1.0)
    if group_axis is not None:
        need |= upper2 >= lower2.max(axis=group_axis, keepdims=True)
    out2 = upper2.copy()
    if np.any(need):
        out2[need] = np.linalg.eigvalsh(G[need])[..., -1]
    return np.sqrt(np.maximum(out2, 0.0))
