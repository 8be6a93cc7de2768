"""``|W1,kk W2,kk|`` of a cover beside reference weights (e.g. a paper's printed ones)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from ..errors import ParameterError
from ..lti.tf import TFCoeffs
from .inputs import as_omega
from .magnitudes import coeff_magnitudes, tf_magnitudes

__all__ = ["CoverComparison", "compare_weights"]


@dataclass(frozen=True, eq=False)
class CoverComparison:
    """``|W1,kk W2,kk|`` at a few frequencies, ours vs. reference weights.

    Attributes
    ----------
    omega : numpy.ndarray
        Frequencies [rad/s], shape ``(F,)``.
    ours, paper : numpy.ndarray
        Products per frequency and joint, shape ``(F, n)``.
    """

    omega: np.ndarray
    ours: np.ndarray
    paper: np.ndarray

    def to_markdown(self, digits: int = 3) -> str:
        """Markdown table, one row per frequency, ``ours / paper`` per joint."""
        n = self.ours.shape[1]
        head = "| ω [rad/s] | " + " | ".join(f"joint {k + 1} ours / paper" for k in range(n))
        lines = [head + " |", "|---" * (n + 1) + "|"]
        for i, w in enumerate(self.omega):
            cells = [
                f"{self.ours[i, k]:.{digits}g} / {self.paper[i, k]:.{digits}g}" for k in range(n)
            ]
            lines.append(f"| {w:g} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def compare_weights(
    W1: Sequence[control.TransferFunction],
    W2: Sequence[control.TransferFunction],
    reference_w1: Sequence[TFCoeffs],
    reference_w2: Sequence[TFCoeffs],
    omega: Sequence[float] = (0.1, 1.0, 10.0, 100.0),
) -> CoverComparison:
    """``|W1,kk W2,kk|`` at ``omega`` [rad/s] beside reference weights given as ``(num, den)``.

    Parameters
    ----------
    W1, W2 : sequence of control.TransferFunction
        Diagonal entries of the cover's weights.
    reference_w1, reference_w2 : sequence of (num, den)
        Reference weights per joint, highest power first.
    omega : sequence of float, optional
        Frequencies [rad/s].

    Raises
    ------
    ParameterError
        The reference has another number of entries than the cover.
    """
    w = as_omega(np.asarray(omega, dtype=float), allow_zero=True)
    ours = tf_magnitudes(W1, w) * tf_magnitudes(W2, w)
    paper = coeff_magnitudes(reference_w1, w) * coeff_magnitudes(reference_w2, w)
    if paper.shape != ours.shape:
        raise ParameterError(
            f"the reference weights have {paper.shape[1]} entries, this cover {ours.shape[1]}"
        )
    return CoverComparison(omega=w, ours=ours, paper=paper)
