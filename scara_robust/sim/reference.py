"""Joint references ``r(t)`` and the reference model's response ``M r``.

A reference is any callable ``r(t) -> n positions``; :class:`SineReference` (the paper's
``sin t`` on every joint) also samples many times at once. :func:`sample_reference` checks a
reference over a time grid; :func:`reference_model_response` gives ``r`` and ``y_model = M r``,
the curve the tracking errors are measured against.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import control
import numpy as np
import scipy.integrate
from numpy.typing import ArrayLike, NDArray

from ..errors import SimulationError
from ..model.ctc import TrackingGains

__all__ = [
    "ModelResponse",
    "Reference",
    "SineReference",
    "default_reference",
    "reference_model_response",
    "sample_reference",
]

FloatArray = NDArray[np.float64]


class ModelResponse(NamedTuple):
    """The joint reference and the reference model's output at the sample times."""

    r: FloatArray
    """``(T, n)`` joint reference [rad or m]."""
    y_model: FloatArray
    """``(T, n)`` ``M r`` [rad or m]."""


class Reference(Protocol):
    """A joint reference ``r(t)``: time [s] -> array of one position [rad or m] per joint."""

    def __call__(self, t: float) -> ArrayLike: ...


@dataclass(frozen=True)
class SineReference:
    """The reference ``r_j(t) = amplitude_j sin(omega t)`` on every joint.

    Attributes
    ----------
    amplitude
        One amplitude for all joints, or one per joint [rad or m].
    omega
        Angular frequency [rad/s].
    """

    amplitude: float | tuple[float, ...] = 1.0
    omega: float = 1.0

    def __post_init__(self) -> None:
        amp = np.atleast_1d(np.asarray(self.amplitude, dtype=float))
        if not (np.all(np.isfinite(amp)) and math.isfinite(self.omega)):
            raise SimulationError(
                f"sine reference needs finite amplitude and omega, got {self.amplitude}, "
                f"{self.omega}."
            )
        if not isinstance(self.amplitude, (int, float)):
            object.__setattr__(self, "amplitude", tuple(float(a) for a in amp))

    def __call__(self, t: float) -> FloatArray:
        return np.asarray(self.amplitude, dtype=float) * math.sin(self.omega * t)

    def sample(self, times: FloatArray, n: int) -> FloatArray:
        """``(T, n)`` values at ``times`` [s] (the same numbers as calling it at each time)."""
        s = np.array([math.sin(self.omega * float(t)) for t in times])
        amp = np.broadcast_to(np.asarray(self.amplitude, dtype=float), (n,))
        out: FloatArray = s[:, None] * amp[None, :]
        return out


def default_reference(reference: Reference | None) -> Reference:
    """``reference``, or the default ``SineReference()`` (``sin t`` on every joint)."""
    return SineReference() if reference is None else reference


def sample_reference(
    reference: Reference | None, n: int, times: NDArray[np.floating[Any]]
) -> FloatArray:
    """``(T, n)`` values of ``reference`` at ``times`` [s], checked to be finite.

    Raises
    ------
    SimulationError
        Not callable, a wrong number of joint positions, or a non-finite value (with its time).
    """
    ref = default_reference(reference)
    if not callable(ref):
        raise SimulationError("reference must be a callable r(t) -> array of n positions.")
    if isinstance(ref, SineReference):
        if np.size(ref.amplitude) not in (1, n):
            raise SimulationError(
                f"reference r(t) must return a scalar or {n} joint positions: the sine has "
                f"{np.size(ref.amplitude)} amplitudes."
            )
        R = ref.sample(np.asarray(times, dtype=float), n)
    else:
        try:
            R = np.array(
                [np.broadcast_to(np.asarray(ref(float(t)), dtype=float), (n,)) for t in times]
            )
        except (ValueError, TypeError) as exc:
            raise SimulationError(
                f"reference r(t) must return a scalar or {n} joint positions: {exc}."
            ) from exc
        R = R.reshape(len(times), n)
    if not np.all(np.isfinite(R)):
        k = int(np.flatnonzero(~np.isfinite(R).all(axis=1))[0])
        raise SimulationError(
            f"reference r(t) is not finite at t = {times[k]:.6g} s ({R[k].tolist()}); give a "
            "finite reference over the whole horizon."
        )
    return R


def _model_system(
    n: int, M: control.StateSpace | control.TransferFunction | Sequence[Any] | None
) -> control.StateSpace:
    """``M`` as one ``n x n`` state-space system (see :func:`reference_model_response`)."""
    if M is None:
        g = TrackingGains.uniform(n)
        M = [control.tf([l0], [1.0, l1, l0]) for l0, l1 in zip(g.lambda0, g.lambda1, strict=True)]
    if isinstance(M, (control.StateSpace, control.TransferFunction)):
        sys = control.ss(M)
        if sys.ninputs == 1 and sys.noutputs == 1 and n > 1:
            sys = control.append(*([sys] * n))
    else:
        entries = list(M)
        if len(entries) != n:
            raise SimulationError(f"M has {len(entries)} entries, expected one per joint ({n}).")
        parts = []
        for entry in entries:
            if isinstance(entry, (control.StateSpace, control.TransferFunction)):
                part = control.ss(entry)
                if part.ninputs != 1 or part.noutputs != 1:
                    raise SimulationError("each per-joint entry of M must be SISO.")
                parts.append(part)
            else:
                num, den = entry
                parts.append(control.ss(control.tf(list(num), list(den))))
        sys = control.append(*parts)
    if sys.ninputs != n or sys.noutputs != n:
        raise SimulationError(f"M must be {n} x {n} (or SISO), got {sys.noutputs} x {sys.ninputs}.")
    return sys


def reference_model_response(
    t: ArrayLike,
    n: int,
    *,
    reference: Reference | None = None,
    M: control.StateSpace | control.TransferFunction | Sequence[Any] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> ModelResponse:
    """``r(t)`` and ``y_model = M r`` from zero initial state, at times ``t``.

    Parameters
    ----------
    t
        Output times [s], increasing, starting at 0.
    n
        Number of joints.
    reference
        ``r(t)`` (default ``sin(t)`` on every joint).
    M
        Reference model: ``None`` (``G0`` of the default tracking gains), a SISO
        system applied to every joint, an ``n x n`` system, or one SISO system or ``(num, den)``
        per joint.
    rtol, atol
        Tolerances of the ``solve_ivp`` (DOP853) integration of ``M``'s states.

    Returns
    -------
    ModelResponse
        ``r`` and ``y_model``, ``(T, n)`` each (unpacks as ``r, y_model``).
    """
    times = np.asarray(t, dtype=float)
    if times.ndim != 1 or times.size < 1 or not np.all(np.isfinite(times)):
        raise SimulationError("t must be a 1-D array of finite times [s].")
    ref = default_reference(reference)
    R = sample_reference(ref, n, times)
    sys = _model_system(n, M)
    A, B, C, D = (np.array(X, dtype=float) for X in (sys.A, sys.B, sys.C, sys.D))

    def rhs(time_s: float, x: FloatArray) -> FloatArray:
        r = np.broadcast_to(np.asarray(ref(time_s), dtype=float), (n,))
        out: FloatArray = A @ x + B @ r
        return out

    if A.shape[0] == 0 or times[-1] == times[0]:
        X = np.zeros((times.size, A.shape[0]))
    else:
        sol = scipy.integrate.solve_ivp(
            rhs,
            (float(times[0]), float(times[-1])),
            np.zeros(A.shape[0]),
            method="DOP853",
            t_eval=times,
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:
            raise SimulationError(f"integrating the reference model failed: {sol.message}")
        X = sol.y.T
    return ModelResponse(R, X @ C.T + R @ D.T)
