"""Computed torque with the nominal model.

``tau = H0(q) v + n0(q, qd) + F0 qd`` with ``v = lambda0 (y_r - q) - lambda1 qd``, every hat
quantity from Pinocchio's RNEA on the *nominal* model. On the nominal plant the closed loop is
``qdd = v``: per joint ``q = lambda0 / (s^2 + lambda1 s + lambda0) y_r`` (``G0``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = ["DEFAULT_LAMBDA0", "DEFAULT_LAMBDA1", "ComputedTorque", "TrackingGains"]

#: Default position gain [1/s^2] of the tracking law: natural frequency 2 rad/s.
DEFAULT_LAMBDA0 = 4.0
#: Default velocity gain [1/s] of the tracking law: damping ratio 0.8 with ``DEFAULT_LAMBDA0``.
DEFAULT_LAMBDA1 = 3.2


@dataclass(frozen=True, eq=False)
class TrackingGains:
    """Per-joint gains of the linear tracking law ``v = lambda0 (y_r - q) - lambda1 qd``.

    Both must be > 0 so that ``s^2 + lambda1 s + lambda0`` is Hurwitz.

    Attributes
    ----------
    lambda0
        Position gains [1/s^2], one per joint.
    lambda1
        Velocity gains [1/s], one per joint.
    """

    lambda0: NDArray[np.float64]
    lambda1: NDArray[np.float64]

    def __post_init__(self) -> None:
        l0 = np.array(self.lambda0, dtype=float).reshape(-1)
        l1 = np.array(self.lambda1, dtype=float).reshape(-1)
        if l0.shape != l1.shape:
            raise ParameterError(
                f"lambda0 has {l0.size} entries and lambda1 {l1.size}; give one of each per joint."
            )
        if not (np.all(np.isfinite(l0)) and np.all(np.isfinite(l1))):
            raise ParameterError("tracking gains must be finite.")
        if np.any(l0 <= 0) or np.any(l1 <= 0):
            raise ParameterError(
                f"tracking gains must be > 0 for s^2 + lambda1 s + lambda0 to be Hurwitz, got "
                f"lambda0={l0.tolist()}, lambda1={l1.tolist()}."
            )
        l0.setflags(write=False)
        l1.setflags(write=False)
        object.__setattr__(self, "lambda0", l0)
        object.__setattr__(self, "lambda1", l1)

    @classmethod
    def uniform(
        cls, n: int, lambda0: float | None = None, lambda1: float | None = None
    ) -> TrackingGains:
        """The same gains on ``n`` joints (default ``lambda0 = 4``, ``lambda1 = 3.2``)."""
        l0 = DEFAULT_LAMBDA0 if lambda0 is None else lambda0
        l1 = DEFAULT_LAMBDA1 if lambda1 is None else lambda1
        return cls(np.full(n, float(l0)), np.full(n, float(l1)))

    @classmethod
    def coerce(
        cls, gains: TrackingGains | Sequence[Sequence[float]] | None, n: int
    ) -> TrackingGains:
        """Accept ``None`` (the defaults), a ``TrackingGains`` or ``(lambda0, lambda1)``."""
        if gains is None:
            return cls.uniform(n)
        if isinstance(gains, TrackingGains):
            out = gains
        else:
            l0, l1 = gains
            out = cls(np.asarray(l0, dtype=float), np.asarray(l1, dtype=float))
        if out.lambda0.size != n:
            raise ParameterError(
                f"tracking gains have {out.lambda0.size} entries, the robot {n} joints."
            )
        return out

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.lambda0.size)


class ComputedTorque:
    """The computed-torque law on a nominal model; owns its own ``pin.Data``.

    Parameters
    ----------
    model
        Nominal Pinocchio model (with the nominal payload). Not modified.
    friction
        Nominal viscous friction per joint.
    gains
        Tracking gains (default :meth:`TrackingGains.uniform`).
    """

    def __init__(
        self,
        model: pin.Model,
        friction: NDArray[np.float64],
        gains: TrackingGains | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.friction = np.array(friction, dtype=float)
        if self.friction.shape != (model.nv,):
            raise ParameterError(
                f"friction has {self.friction.size} entries, the model {model.nv} joints."
            )
        self.gains = TrackingGains.coerce(gains, model.nv)

    def outer_loop(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], y_r: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The commanded acceleration ``v = lambda0 (y_r - q) - lambda1 qd``."""
        return self.gains.lambda0 * (y_r - q) - self.gains.lambda1 * qd

    def torque(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], y_r: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Joint torques/forces [N m or N] for positions ``q``, velocities ``qd``, reference ``y_r``."""
        v = self.outer_loop(q, qd, y_r)
        return np.asarray(pin.rnea(self.model, self.data, q, qd, v)) + self.friction * qd
