"""What a case is: the complete setting of an experiment on one arm.

A :class:`Case` fixes what the method needs beyond the URDF: the payload, the uncertainty box,
the tracking gains, the performance weights (the reference model ``M`` follows the gains unless
the case fixes it), the simulation's reference, initial state and horizon, and, for a published
experiment, the cover weights it printed (drawn only for that case).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..lti.tf import TFCoeffs
from ..model.ctc import TrackingGains
from ..model.payload import Payload
from ..model.uncertainty import UncertaintyBox
from ..synthesis.weights import PerformanceWeights

__all__ = ["Case", "OffsetSineReference", "reference_model"]


@dataclass(frozen=True)
class OffsetSineReference:
    """The reference ``r_j(t) = offset_j + amplitude_j sin(omega t)`` per joint.

    Attributes
    ----------
    offset, amplitude
        Per joint [rad or m].
    omega
        Angular frequency [rad/s].
    """

    offset: tuple[float, ...]
    amplitude: tuple[float, ...]
    omega: float = 1.0

    def __post_init__(self) -> None:
        off = np.asarray(self.offset, dtype=float)
        amp = np.asarray(self.amplitude, dtype=float)
        if off.shape != amp.shape or not (np.all(np.isfinite(off)) and np.all(np.isfinite(amp))):
            raise ParameterError("reference offset and amplitude must be finite, one per joint.")
        if not (math.isfinite(self.omega) and self.omega > 0):
            raise ParameterError(f"reference omega must be > 0 rad/s, got {self.omega}.")

    def __call__(self, t: float) -> NDArray[np.float64]:
        off = np.asarray(self.offset, dtype=float)
        return off + np.asarray(self.amplitude, dtype=float) * math.sin(self.omega * t)

    def x0(self) -> tuple[float, ...]:
        """The state on the reference at ``t = 0``: ``q = offset``, ``qd = omega amplitude``."""
        return (*map(float, self.offset), *(float(a) * self.omega for a in self.amplitude))


def reference_model(gains: TrackingGains) -> tuple[TFCoeffs, ...]:
    """``M = G0``: per joint ``lambda0 / (s^2 + lambda1 s + lambda0)`` (the paper's choice)."""
    return tuple(
        ((float(l0),), (1.0, float(l1), float(l0)))
        for l0, l1 in zip(gains.lambda0, gains.lambda1, strict=True)
    )


@dataclass(frozen=True, eq=False)
class Case:
    """A complete setting of the method on one arm.

    Attributes
    ----------
    name
        Identifier, e.g. ``"sr60-ismcr2018"`` (``"generic"`` for an arm no case describes).
    title
        One line for people.
    payload
        The payload attached to the arm, or ``None`` for the robot's default.
    box
        The uncertainty box.
    gains
        The tracking gains.
    We, Wu
        Performance weights per joint as ``(num, den)``.
    M
        Reference model per joint; ``None``: ``G0`` of the gains in use (:func:`reference_model`).
    reference
        The simulation's reference ``r(t)`` (a callable of time).
    x0
        The simulation's initial state ``[q; qd]``.
    horizon_s
        The simulation's horizon [s].
    cover_reference
        Published cover weights ``(W1, W2)`` per joint to draw beside the fitted ones, or ``None``.
    notes
        Sentences on how the setting was chosen (shown to the user).
    robust_joint_emphasis, robust_disturbance_emphasis
        The robust design's choices for this arm (``DesignSettings.joint_emphasis`` and
        ``disturbance_emphasis``, used with a torque-margin target when the user gives none);
        ``None``: neutral (1).
    """

    name: str
    title: str
    payload: Payload | None
    box: UncertaintyBox
    gains: TrackingGains
    We: tuple[TFCoeffs, ...]
    Wu: tuple[TFCoeffs, ...]
    reference: OffsetSineReference
    x0: tuple[float, ...]
    horizon_s: float
    M: tuple[TFCoeffs, ...] | None = None
    cover_reference: tuple[tuple[TFCoeffs, ...], tuple[TFCoeffs, ...]] | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
    robust_joint_emphasis: tuple[float, ...] | None = None
    robust_disturbance_emphasis: float | None = None

    def weights(
        self, gains: TrackingGains | None = None, M: Sequence[TFCoeffs] | None = None
    ) -> PerformanceWeights:
        """``M``, ``We``, ``Wu`` for ``gains`` (default the case's): ``M`` follows the gains
        unless given here or fixed by the case."""
        g = self.gains if gains is None else gains
        if g.n != len(self.We):
            raise ParameterError(
                f"case '{self.name}' has weights for {len(self.We)} joints, the gains {g.n}."
            )
        chosen = M if M is not None else (self.M if self.M is not None else reference_model(g))
        return PerformanceWeights(
            M=tuple(control.tf(*e) for e in chosen),
            We=tuple(control.tf(*e) for e in self.We),
            Wu=tuple(control.tf(*e) for e in self.Wu),
        )
