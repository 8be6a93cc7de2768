"""Largest singular values of stacks of small matrices, exact where a decision needs them."""

from __future__ import annotations

import numpy as np

__all__ = ["SigmaMax", "sigma_max"]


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
    sig = SigmaMax(Z)
    if group_axis is not None:
        sig.exact_maxima(group_axis)
    return sig.values


class SigmaMax:
    """Bounds on ``σ̄`` of a stack of small matrices, exact where decisions need it.

    Made exact where the bounds straddle 1; :meth:`exact_maxima` makes the maxima along an axis
    (or the overall maximum) exact too, reusing the Gram matrices.
    """

    def __init__(self, Z: np.ndarray) -> None:
        if Z.shape[-1] == 1 or Z.shape[-2] == 1:
            self._G = None
            self._out2 = (np.abs(Z) ** 2).sum(axis=(-2, -1))
            return
        if Z.shape[-1] > Z.shape[-2]:
            Z = np.swapaxes(Z, -1, -2)
        self._G = np.conj(np.swapaxes(Z, -1, -2)) @ Z
        dG = np.diagonal(self._G, axis1=-2, axis2=-1).real
        self._upper2 = np.minimum(dG.sum(axis=-1), np.abs(self._G).sum(axis=-1).max(axis=-1))
        self._lower2 = dG.max(axis=-1)
        self._out2 = self._upper2.copy()
        self._exact = np.zeros(self._out2.shape, dtype=bool)
        self._solve((self._upper2 > 1.0) & (self._lower2 <= 1.0))

    def _solve(self, need: np.ndarray) -> None:
        need = need & ~self._exact
        if np.any(need):
            self._out2[need] = np.linalg.eigvalsh(self._G[need])[..., -1]  # type: ignore[index]
            self._exact |= need

    def exact_maxima(self, axis: int | None) -> SigmaMax:
        """Make the maxima along ``axis`` (the overall maximum for ``None``) exact."""
        if self._G is not None:
            self._solve(self._upper2 >= self._lower2.max(axis=axis, keepdims=True))
        return self

    @property
    def values(self) -> np.ndarray:
        """``σ̄`` where exact, its upper bound elsewhere; shape of the leading dimensions."""
        return np.sqrt(np.maximum(self._out2, 0.0))
