"""Transfer-function coefficients: the one conversion between python-control and ``(num, den)``.

Files and presets store SISO transfer functions as ``(num, den)`` coefficient tuples, highest
power of ``s`` first.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TFCoeffs", "tf_coeffs"]

#: A SISO transfer function as ``(num, den)`` coefficients, highest power of ``s`` first.
TFCoeffs = tuple[tuple[float, ...], tuple[float, ...]]


def tf_coeffs(sys: Any) -> TFCoeffs:
    """``(num, den)`` of a SISO ``control.TransferFunction`` (or of a ``(num, den)`` pair).

    Examples
    --------
    >>> import control
    >>> tf_coeffs(control.tf([4.0], [1.0, 3.2, 4.0]))
    ((4.0,), (1.0, 3.2, 4.0))
    """
    if isinstance(sys, tuple) and len(sys) == 2:
        num, den = sys
    else:
        num = np.squeeze(np.asarray(sys.num[0][0], dtype=float))
        den = np.squeeze(np.asarray(sys.den[0][0], dtype=float))
    return (
        tuple(float(v) for v in np.atleast_1d(num)),
        tuple(float(v) for v in np.atleast_1d(den)),
    )
