"""The computed-torque law with the nominal model, scalar and batched over vertices.

``tau = RNEA_nom(q, qd, v) + F_nom qd`` with ``v = lambda0 (y_r - q) - lambda1 qd``: everything
from Pinocchio's RNEA on the *nominal* model, so that on the nominal plant the closed loop is
``qdd = v``, per joint ``q = lambda0 / (s^2 + lambda1 s + lambda0) y_r`` (``G0``). This module is
the one implementation of the law: :class:`ComputedTorque` for one state (with the Jacobians the
linearization needs), :class:`BatchedComputedTorque` for many states at once (one
``pin.rneaInParallel`` on a ``pin.ModelPool``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = [
    "DEFAULT_LAMBDA0",
    "DEFAULT_LAMBDA1",
    "BatchedComputedTorque",
    "ComputedTorque",
    "TorqueJacobians",
    "TrackingGains",
    "outer_loop",
]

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


def outer_loop(
    gains: TrackingGains,
    q: NDArray[np.float64],
    qd: NDArray[np.float64],
    y_r: NDArray[np.float64],
) -> NDArray[np.float64]:
    """The commanded acceleration ``v = lambda0 (y_r - q) - lambda1 qd``.

    ``q``, ``qd``, ``y_r`` are ``(n,)`` or ``(V, n)`` (one row per state) [rad or m, rad/s or m/s].
    """
    out: NDArray[np.float64] = gains.lambda0 * (y_r - q) - gains.lambda1 * qd
    return out


@dataclass(frozen=True)
class TorqueJacobians:
    """Derivatives of the computed torque at one state [N m or N per unit of each input].

    Attributes
    ----------
    tau
        The torque at that state.
    dq, dqd, dyr
        ``d tau / d q``, ``d tau / d qd`` and ``d tau / d y_r``, each ``(n, n)``.
    """

    tau: NDArray[np.float64]
    dq: NDArray[np.float64]
    dqd: NDArray[np.float64]
    dyr: NDArray[np.float64]


class ComputedTorque:
    """The computed-torque law on a nominal model, for one state; owns its own ``pin.Data``.

    Parameters
    ----------
    model
        Nominal Pinocchio model (with the nominal payload). Not modified.
    friction
        Nominal viscous friction per joint [N m s/rad or N s/m].
    gains
        Tracking gains (default :meth:`TrackingGains.uniform`).
    data
        A ``pin.Data`` of ``model`` to use (default: a new one, owned by this object).
    """

    def __init__(
        self,
        model: pin.Model,
        friction: NDArray[np.float64],
        gains: TrackingGains | None = None,
        data: pin.Data | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData() if data is None else data
        self.friction = np.array(friction, dtype=float)
        if self.friction.shape != (model.nv,):
            raise ParameterError(
                f"friction has {self.friction.size} entries, the model {model.nv} joints."
            )
        self.gains = TrackingGains.coerce(gains, model.nv)
        self._v = np.zeros(model.nv)

    def outer_loop(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], y_r: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The commanded acceleration ``v = lambda0 (y_r - q) - lambda1 qd`` [rad/s^2 or m/s^2]."""
        return outer_loop(self.gains, q, qd, y_r)

    def torque_for(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], v: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``RNEA_nom(q, qd, v) + F_nom qd`` [N m or N] for a commanded acceleration ``v``."""
        tau = pin.rnea(self.model, self.data, q, qd, v)
        tau += self.friction * qd
        return np.asarray(tau)

    def torque(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], y_r: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Joint torques/forces [N m or N] for positions ``q``, velocities ``qd``, reference ``y_r``.

        Allocation-free apart from Pinocchio's return value (the real-time controller calls it
        once per period).
        """
        v = self._v
        np.subtract(y_r, q, out=v)
        v *= self.gains.lambda0
        v -= self.gains.lambda1 * qd
        return self.torque_for(q, qd, v)

    def jacobians(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64] | None = None,
        y_r: NDArray[np.float64] | None = None,
    ) -> TorqueJacobians:
        """The torque and its derivatives at ``(q, qd, y_r)`` (default ``qd = 0``, ``y_r = q``).

        From Pinocchio's ``computeRNEADerivatives`` chained with the outer loop:
        ``dq = dRNEA/dq - M lambda0``, ``dqd = dRNEA/dqd - M lambda1 + F_nom``,
        ``dyr = M lambda0`` (``M`` the nominal mass matrix).
        """
        n = self.model.nv
        q = np.asarray(q, dtype=float)
        qd = np.zeros(n) if qd is None else np.asarray(qd, dtype=float)
        y_r = q if y_r is None else np.asarray(y_r, dtype=float)
        v = self.outer_loop(q, qd, y_r)
        pin.computeRNEADerivatives(self.model, self.data, q, qd, v)
        M = np.array(self.data.M)
        M = np.triu(M) + np.triu(M, 1).T
        l0, l1 = self.gains.lambda0, self.gains.lambda1
        return TorqueJacobians(
            tau=self.torque_for(q, qd, v),
            dq=np.array(self.data.dtau_dq) - M * l0[None, :],
            dqd=np.array(self.data.dtau_dv) - M * l1[None, :] + np.diag(self.friction),
            dyr=M * l0[None, :],
        )


class BatchedComputedTorque:
    """The computed-torque law for many states at once (one ``pin.rneaInParallel`` call).

    States are columns: ``q``, ``qd``, ``v`` are ``(n, V)`` arrays (Pinocchio's batch layout).

    Parameters
    ----------
    model, friction, gains
        As for :class:`ComputedTorque`.
    num_threads
        OpenMP threads of the batch call (the pool holds one ``Data`` per thread).
    """

    def __init__(
        self,
        model: pin.Model,
        friction: NDArray[np.float64],
        gains: TrackingGains | None = None,
        num_threads: int = 1,
    ) -> None:
        self.scalar = ComputedTorque(model, friction, gains)
        self.num_threads = max(1, int(num_threads))
        self.pool = pin.ModelPool(model, self.num_threads)
        self.friction_column = self.scalar.friction[:, None]

    @property
    def gains(self) -> TrackingGains:
        """The tracking gains."""
        return self.scalar.gains

    def torque_for(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        v: NDArray[np.float64],
        out: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """``RNEA_nom(q, qd, v) + F_nom qd`` column by column into ``out`` (``(n, V)``)."""
        pin.rneaInParallel(self.num_threads, self.pool, q, qd, v, out)
        out += self.friction_column * qd
        return out

    def torque(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        y_r: NDArray[np.float64],
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """Torques ``(n, V)`` [N m or N] for the columns of ``q``, ``qd``, ``y_r``."""
        g = self.gains
        v = np.asfortranarray(g.lambda0[:, None] * (y_r - q) - g.lambda1[:, None] * qd)
        tau = np.zeros(q.shape, order="F") if out is None else out
        return self.torque_for(q, qd, v, tau)
