"""Magnitudes ``|W(jω)|`` of the diagonal SISO weights of a cover, on a frequency grid."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from ..lti.tf import TFCoeffs, tf_coeffs

__all__ = ["coeff_magnitudes", "tf_eval", "tf_magnitudes"]


def tf_eval(num: np.ndarray, den: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``num(jω) / den(jω)`` for coefficients highest power first, ``omega`` [rad/s]."""
    s = 1j * omega
    return np.polyval(num, s) / np.polyval(den, s)


def tf_magnitudes(ws: Sequence[control.TransferFunction], omega: np.ndarray) -> np.ndarray:
    """``|W_k(jω)|`` of SISO weights, shape ``(F, len(ws))``; ``omega`` [rad/s]."""
    return coeff_magnitudes([tf_coeffs(w) for w in ws], np.asarray(omega))


def coeff_magnitudes(coeffs: Sequence[TFCoeffs], omega: np.ndarray) -> np.ndarray:
    """``|W_k(jω)|`` of weights given as ``(num, den)`` pairs, shape ``(F, len(coeffs))``."""
    out = np.empty((np.size(omega), len(coeffs)))
    for k, (num, den) in enumerate(coeffs):
        out[:, k] = np.abs(tf_eval(np.array(num), np.array(den), omega))
    return out
