"""Weights of the H-infinity problem: the reference model ``M`` and the penalties ``We``, ``Wu``.

Per-joint SISO transfer functions (``control.TransferFunction``, SISO ``StateSpace`` or
``(num, den)``), checked for stability and properness where the problem needs it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..errors import ParameterError

__all__ = ["PerformanceWeights"]


def _as_siso_tf(x: Any, what: str, joint: int | None = None) -> control.TransferFunction:
    """Convert ``x`` to a SISO TransferFunction, checking that it is finite and proper."""
    where = f"{what}" + (f" of joint {joint + 1}" if joint is not None else "")
    if isinstance(x, control.StateSpace):
        if x.ninputs != 1 or x.noutputs != 1:
            raise ParameterError(f"{where} must be SISO, got {x.noutputs}x{x.ninputs}")
        if not x.isctime():
            raise ParameterError(f"{where} must be continuous-time (dt = 0)")
        x = control.ss2tf(x)
    if isinstance(x, control.TransferFunction):
        if x.ninputs != 1 or x.noutputs != 1:
            raise ParameterError(f"{where} must be SISO, got {x.noutputs}x{x.ninputs}")
        if not x.isctime():
            raise ParameterError(f"{where} must be continuous-time (dt = 0)")
        num = np.atleast_1d(np.asarray(x.num[0][0], float))
        den = np.atleast_1d(np.asarray(x.den[0][0], float))
    else:
        try:
            num_in, den_in = x
            num = np.atleast_1d(np.asarray(num_in, float))
            den = np.atleast_1d(np.asarray(den_in, float))
        except (TypeError, ValueError) as exc:
            raise ParameterError(
                f"{where} must be a control.TransferFunction, a SISO StateSpace or a "
                f"(num, den) pair of coefficient lists (highest power first); got {x!r}"
            ) from exc
    if (
        num.ndim != 1
        or den.ndim != 1
        or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den)))
    ):
        raise ParameterError(f"{where}: coefficients must be finite 1-D sequences")
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise ParameterError(f"{where}: the denominator is zero")
    if num.size == 0:
        num = np.zeros(1)
    if num.size > den.size:
        raise ParameterError(
            f"{where} is improper (numerator degree {num.size - 1} > denominator degree "
            f"{den.size - 1}); a weight must be proper: add far-away poles, e.g. multiply by "
            "1/(s/p + 1) with p well above the bandwidth"
        )
    return control.tf(num, den)


def _check_stable(tf: control.TransferFunction, where: str, why: str) -> None:
    den = np.asarray(tf.den[0][0], float)
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    if poles.size and poles.real.max() >= 0:
        raise ParameterError(
            f"{where} is not stable (poles {np.array2string(poles, precision=4)}); {why}"
        )


def _is_biproper(tf: control.TransferFunction) -> bool:
    num = np.trim_zeros(np.asarray(tf.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], float), "f")
    return num.size == den.size and num.size > 0


@dataclass(frozen=True)
class PerformanceWeights:
    """Per-joint reference model and performance weights (all SISO, diagonal).

    Attributes
    ----------
    M : tuple of control.TransferFunction
        Reference model ``M_i(s)`` per joint: the desired transfer from ``r`` to ``y``.
    We : tuple of control.TransferFunction
        Error weight on ``M r - y`` (stable, proper).
    Wu : tuple of control.TransferFunction
        Weight on the compensator output ``u = y_r`` (stable, biproper so that ``D12`` has full
        rank).

    Notes
    -----
    Entries may be given as ``control.TransferFunction``, SISO ``control.StateSpace`` or
    ``(num, den)`` coefficient pairs; they are stored as ``TransferFunction``. Construction checks
    sizes, finiteness, properness and stability and raises :class:`ParameterError` otherwise.
    """

    M: tuple[control.TransferFunction, ...]
    We: tuple[control.TransferFunction, ...]
    Wu: tuple[control.TransferFunction, ...]

    def __post_init__(self) -> None:
        for name in ("M", "We", "Wu"):
            entries = getattr(self, name)
            if isinstance(entries, (control.LTI, str)) or not isinstance(entries, Sequence):
                raise ParameterError(
                    f"PerformanceWeights.{name} must be a sequence with one SISO weight per joint"
                )
            tfs = tuple(_as_siso_tf(e, name, j) for j, e in enumerate(entries))
            for j, tf in enumerate(tfs):
                _check_stable(
                    tf,
                    f"{name} of joint {j + 1}",
                    "weights sit outside the feedback loop, so no compensator can stabilize "
                    "them; move the poles into the open left half plane (e.g. an integrator "
                    "1/s becomes 1/(s + eps))",
                )
            object.__setattr__(self, name, tfs)
        sizes = {len(self.M), len(self.We), len(self.Wu)}
        if len(sizes) != 1 or 0 in sizes:
            raise ParameterError(
                f"M, We and Wu need one entry per joint each; got {len(self.M)}, "
                f"{len(self.We)}, {len(self.Wu)}"
            )

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.M)

    def coefficients(self) -> dict[str, list[tuple[list[float], list[float]]]]:
        """Per-joint ``(num, den)`` coefficient lists (highest power first), for saving."""
        return {
            name: [
                (
                    [float(c) for c in np.asarray(tf.num[0][0]).ravel()],
                    [float(c) for c in np.asarray(tf.den[0][0]).ravel()],
                )
                for tf in getattr(self, name)
            ]
            for name in ("M", "We", "Wu")
        }


def _is_per_joint(x: Any) -> bool:
    if isinstance(x, control.LTI):
        return x.ninputs == 1 and x.noutputs == 1
    return isinstance(x, Sequence) and not isinstance(x, str)


def _per_joint_tfs(x: Any, what: str, n: int) -> tuple[control.TransferFunction, ...]:
    if isinstance(x, control.LTI):
        x = [x]
    if len(x) != n:
        raise ParameterError(f"{what} has {len(x)} entries but the weights have {n} joints")
    return tuple(_as_siso_tf(e, what, j) for j, e in enumerate(x))
