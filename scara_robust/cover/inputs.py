"""Checks of what the cover is given: plants, frequency grids, the uncertainty kind.

Every check raises the package's own error with a message that says how to fix the input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import control
import numpy as np
from scipy.linalg import eigvals

from ..errors import CoverError, ParameterError

__all__ = [
    "KINDS",
    "CoverKind",
    "as_omega",
    "as_ss_list",
    "check_kind",
    "check_no_imaginary_zeros",
    "check_order",
    "check_stable",
]

#: Uncertainty structure of a cover (see :func:`scara_robust.cover.fit_cover`).
CoverKind = Literal["output", "input", "additive"]
KINDS: tuple[str, ...] = ("output", "input", "additive")


def check_kind(kind: str) -> CoverKind:
    """``kind`` if it is one of :data:`KINDS`, else :class:`ParameterError`."""
    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {KINDS}, got {kind!r}")
    return kind  # type: ignore[return-value]


def check_order(order: object) -> int:
    """``order`` as an ``int`` if it is a non-negative integer, else :class:`ParameterError`."""
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ParameterError(f"order must be a non-negative integer, got {order!r}")
    return int(order)


def as_ss_list(systems: object, what: str) -> list[control.StateSpace]:
    """Continuous-time state-space systems from one system or a non-empty sequence of them.

    Parameters
    ----------
    systems : control.StateSpace, control.TransferFunction or a sequence of them
        What :func:`control.ss` converts is accepted.
    what : str
        Name of the argument, for the error messages.

    Raises
    ------
    CoverError
        Not a sequence of systems, empty, or discrete-time members.
    """
    if isinstance(systems, (control.StateSpace, control.TransferFunction)):
        items: list[object] = [systems]
    else:
        try:
            items = list(systems)  # type: ignore[call-overload]
        except TypeError as exc:
            raise CoverError(f"{what} must be a sequence of control.StateSpace") from exc
    if not items:
        raise CoverError(
            f"{what} is empty; the cover needs at least one plant (build the family with "
            "the linearization of every grid vertex)"
        )
    out = []
    for i, g in enumerate(items):
        if not isinstance(g, control.StateSpace):
            try:
                g = control.ss(g)
            except Exception as exc:
                raise CoverError(f"{what}[{i}] is not a state-space system: {exc}") from exc
        if not g.isctime():
            raise CoverError(f"{what}[{i}] is discrete-time; the cover works in continuous time")
        out.append(g)
    return out


def as_omega(omega: object, allow_zero: bool) -> np.ndarray:
    """A frequency grid [rad/s] as a flat float array: non-empty, finite, non-negative.

    Raises
    ------
    ParameterError
        Empty, non-finite or negative frequencies (or zero when ``allow_zero`` is false).
    """
    w = np.asarray(omega, dtype=float).reshape(-1)
    if w.size == 0:
        raise ParameterError("the frequency grid is empty")
    if not np.all(np.isfinite(w)):
        raise ParameterError("the frequency grid contains non-finite values")
    if np.any(w < 0) or (not allow_zero and np.any(w == 0)):
        need = "non-negative" if allow_zero else "strictly positive"
        raise ParameterError(f"frequencies must be {need} [rad/s]")
    return w


def check_no_imaginary_zeros(g0: control.StateSpace, rtol: float = 1e-8) -> None:
    """Reject a square ``G0`` with a transmission zero on the imaginary axis.

    The zeros are the finite generalized eigenvalues of the system pencil
    ``([A B; C D], [I 0; 0 0])``; a zero counts as on the axis when its real part is below
    ``rtol`` times its modulus (or the spectral radius of ``A``, whichever is larger).

    Raises
    ------
    CoverError
        ``G0(jω)`` is singular at some real ``ω``: the multiplicative error is unbounded there.
    """
    if g0.noutputs != g0.ninputs or g0.nstates == 0:
        return
    n, k = g0.nstates, g0.ninputs
    A, B, C, D = (np.asarray(M, dtype=float) for M in (g0.A, g0.B, g0.C, g0.D))
    M = np.block([[A, B], [C, D]])
    N = np.block([[np.eye(n), np.zeros((n, k))], [np.zeros((k, n)), np.zeros((k, k))]])
    with np.errstate(all="ignore"):
        z = eigvals(M, N)
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))) if n else 1.0)
    z = z[np.isfinite(z) & (np.abs(z) < 1e8 * scale)]  # drop (numerically) infinite zeros
    on_axis = z[np.abs(z.real) <= rtol * np.maximum(np.abs(z), scale)]
    if on_axis.size:
        w = float(np.abs(on_axis[0].imag))
        raise CoverError(
            f"G0 has a transmission zero on the imaginary axis (s = {on_axis[0]:.6g}, "
            f"omega = {w:.6g} rad/s): G0(jω) is singular there and the multiplicative error "
            "is unbounded; use kind='additive' or a nominal plant without such zeros"
        )


def check_stable(g0: control.StateSpace, fam: Sequence[control.StateSpace]) -> None:
    """Raise :class:`CoverError` if ``G0`` or a member has a pole with ``Re ≥ 0``."""
    for name, systems in (("G0", [g0]), ("family member", list(fam))):
        for i, g in enumerate(systems):
            if g.nstates == 0:
                continue
            re = float(np.max(np.linalg.eigvals(np.asarray(g.A, dtype=float)).real))
            if re >= 0.0:
                label = name if name == "G0" else f"{name} {i}"
                raise CoverError(
                    f"{label} is unstable (largest pole real part {re:.4g}); a cover with a "
                    "stable Δ around a stable G0 contains only stable plants, so it cannot "
                    "represent it. Stabilise the closed loop (gains, payload model) or pass "
                    "CoverSettings(require_stable=False) to fit the frequency-domain bound "
                    "anyway"
                )
