"""A stateful robust computed-torque controller for a real control loop.

Usage (with a ``design.json`` from ``scara-robust reproduce`` or ``design``)::

    import scara_robust

    ctrl = scara_robust.load_controller("results/design.json", structure="two-dof", dt=1e-3)
    ctrl.reset()
    tau = ctrl.update(q, qd, r)  # once per period

``update`` advances the discretized compensator ``K`` by one period and returns the
computed-torque command ``tau = H0(q) v + n0(q, qd) + F0 qd`` with
``v = lambda0 (y_r - q) - lambda1 qd`` and ``y_r = K [r; q]`` (``two-dof``) or ``K r``
(``prefilter``). Nothing is allocated per call beyond Pinocchio's own return value; the model and
its ``Data`` are built once.

Discretization: Tustin (bilinear) by default, zero-order hold as an option. The period must be
short against the compensator's fastest pole: ``dt * max|pole(K)| <= max_pole_dt`` (default 1,
a third of the Nyquist frequency, where Tustin's frequency warping of that mode is 9 %; the
closed-loop bandwidth is two orders of magnitude lower).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.signal import cont2discrete

from ..errors import DesignFileError, ParameterError
from ..io.design import ControllerSpec, Design, load_design, load_design_robot
from ..model.ctc import ComputedTorque, TrackingGains
from ..model.robot import Plant, Robot
from ..model.structure import input_count

__all__ = [
    "DiscreteCompensator",
    "RobustController",
    "discretize",
    "load_controller",
    "run_sampled_loop",
]

Discretization = Literal["tustin", "zoh"]


@dataclass(frozen=True, eq=False)
class DiscreteCompensator:
    """``x[k+1] = Ad x[k] + Bd u[k]``, ``y_r[k] = Cd x[k] + Dd u[k]`` at period ``dt`` [s]."""

    Ad: NDArray[np.float64]
    Bd: NDArray[np.float64]
    Cd: NDArray[np.float64]
    Dd: NDArray[np.float64]
    dt: float
    method: Discretization
    structure: str


def discretize(
    spec: ControllerSpec,
    dt: float,
    *,
    method: Discretization = "tustin",
    max_pole_dt: float = 1.0,
) -> DiscreteCompensator:
    """Discretize a stored compensator.

    Parameters
    ----------
    spec
        The continuous-time compensator.
    dt
        Sampling period [s].
    method
        ``"tustin"`` (bilinear) or ``"zoh"``.
    max_pole_dt
        Largest accepted ``dt * max|pole|``; a larger product means the period is too long for
        the compensator's fastest mode.

    Raises
    ------
    ParameterError
        ``dt`` not positive or too long for the fastest pole, or an unknown method.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a positive number of seconds, got {dt}.")
    if method not in ("tustin", "zoh"):
        raise ParameterError(f"unknown discretization '{method}'; use 'tustin' or 'zoh'.")
    nx = spec.A.shape[0]
    if nx:
        fastest = float(np.max(np.abs(np.linalg.eigvals(spec.A))))
        if fastest * dt > max_pole_dt:
            raise ParameterError(
                f"dt = {dt:g} s is too long for the compensator's fastest pole "
                f"({fastest:.4g} rad/s): dt * |pole| = {fastest * dt:.3g} > {max_pole_dt}. "
                f"Use dt <= {max_pole_dt / fastest:.3g} s, or reduce the compensator."
            )
        Ad, Bd, Cd, Dd, _ = cont2discrete(
            (spec.A, spec.B, spec.C, spec.D), dt, method="bilinear" if method == "tustin" else "zoh"
        )
    else:
        Ad, Bd, Cd, Dd = spec.A, spec.B, spec.C, spec.D
    return DiscreteCompensator(
        Ad=np.ascontiguousarray(Ad, dtype=float),
        Bd=np.ascontiguousarray(Bd, dtype=float),
        Cd=np.ascontiguousarray(Cd, dtype=float),
        Dd=np.ascontiguousarray(Dd, dtype=float),
        dt=float(dt),
        method=method,
        structure=spec.structure,
    )


class RobustController:
    """Computed torque on the nominal model behind a discretized robustifying compensator.

    Build it with :func:`load_controller`. ``update`` is meant to be called once per period.

    Parameters
    ----------
    robot
        The arm with its nominal payload and friction.
    gains
        Tracking gains of the computed-torque law.
    compensator
        The discretized compensator, or ``None`` for plain computed torque (``y_r = r``).
    """

    def __init__(
        self,
        robot: Robot,
        gains: TrackingGains,
        compensator: DiscreteCompensator | None,
    ) -> None:
        self.robot = robot
        self.n = robot.n
        self.ctc = ComputedTorque(robot.nominal_model, robot.friction_nominal, gains)
        self.model = self.ctc.model
        self.data = self.ctc.data
        self.friction = self.ctc.friction
        self.lambda0 = self.ctc.gains.lambda0
        self.lambda1 = self.ctc.gains.lambda1
        self.compensator = compensator
        n = self.n
        if compensator is not None:
            nu = compensator.Bd.shape[1] if compensator.Bd.size else compensator.Dd.shape[1]
            expected = input_count(compensator.structure, n)
            if nu != expected or compensator.Dd.shape[0] != n:
                raise DesignFileError(
                    f"the '{compensator.structure}' compensator has {nu} inputs and "
                    f"{compensator.Dd.shape[0]} outputs; expected {expected} and {n} for a "
                    f"{n}-joint robot."
                )
            self._x = np.zeros(compensator.Ad.shape[0])
            self._u = np.zeros(nu)
            self._two_dof = compensator.structure == "two-dof"
        else:
            self._x = np.zeros(0)
            self._u = np.zeros(n)
            self._two_dof = False
        self._yr = np.zeros(n)
        self._tmp = np.zeros(self._x.size)

    @property
    def dt(self) -> float | None:
        """Sampling period [s] (``None`` without compensator)."""
        return None if self.compensator is None else self.compensator.dt

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the compensator state."""
        return self._x.copy()

    def reset(self) -> None:
        """Set the compensator state to zero."""
        self._x[:] = 0.0

    def reference(self, q: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Compute ``y_r`` for this period and advance the compensator state (no torque)."""
        n = self.n
        u = self._u
        u[:n] = r
        if self._two_dof:
            u[n:] = q
        c = self.compensator
        if c is None:
            self._yr[:] = r
            return self._yr
        np.dot(c.Dd, u, out=self._yr)
        if self._x.size:
            self._yr += c.Cd @ self._x
            np.dot(c.Ad, self._x, out=self._tmp)
            self._tmp += c.Bd @ u
            self._x, self._tmp = self._tmp, self._x
        return self._yr

    def update(
        self, q: NDArray[np.float64], qd: NDArray[np.float64], r: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """One control period: joint positions, velocities and desired positions → torques.

        Parameters
        ----------
        q, qd
            Measured joint positions [rad or m] and velocities [rad/s or m/s].
        r
            Desired joint positions [rad or m].

        Returns
        -------
        numpy.ndarray
            Joint torques/forces [N m or N], one per joint.
        """
        return self.ctc.torque(q, qd, self.reference(q, r))


def robot_from_design(design: Design, design_path: Path, *, check_hash: bool = True) -> Robot:
    """Reload the arm a design was made for (URDF, lock, packages, friction, payload)."""
    return load_design_robot(design, design_path, check_hash=check_hash)


def load_controller(
    design_path: str | Path,
    structure: str | None = "two-dof",
    dt: float = 1e-3,
    *,
    method: Discretization = "tustin",
    max_pole_dt: float = 1.0,
    check_hash: bool = True,
) -> RobustController:
    """Build the real-time controller of a ``design.json``.

    Parameters
    ----------
    design_path
        Path of the design file.
    structure
        ``"two-dof"`` (default), ``"prefilter"``, or ``None`` for computed torque alone.
    dt
        Control period [s].
    method
        ``"tustin"`` or ``"zoh"`` discretization of the compensator.
    max_pole_dt
        See :func:`discretize`.
    check_hash
        Refuse a URDF whose sha256 differs from the one recorded in the design.
    """
    path = Path(design_path)
    design = load_design(path)
    robot = robot_from_design(design, path, check_hash=check_hash)
    gains = TrackingGains(np.array(design.lambda0), np.array(design.lambda1))
    comp = None
    if structure is not None:
        comp = discretize(design.controller(structure), dt, method=method, max_pole_dt=max_pole_dt)
    return RobustController(robot, gains, comp)


def run_sampled_loop(
    controller: RobustController,
    plant: Plant,
    horizon: float,
    x0: NDArray[np.float64] | None = None,
    reference: Callable[[float], NDArray[np.float64]] | None = None,
    *,
    dt: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Run the controller at its period on a simulated plant, as on the real robot.

    The torque is held over each period (zero-order hold) and the plant is advanced with one
    classical RK4 step per period, ``qdd = ABA(q, qd, tau - F qd)``.

    Parameters
    ----------
    controller
        The controller (its state is reset first).
    plant
        The true plant (e.g. ``robot.plant(box, p)`` at a vertex).
    horizon
        Duration [s].
    x0
        Initial ``[q; qd]`` (default: at rest at ``q = 0``).
    reference
        ``t -> r(t)`` desired joint positions (default ``sin(t)`` on every joint).
    dt
        Period [s] when the controller has no compensator (default 1 ms).

    Returns
    -------
    (t, q)
        Sample times ``(T,)`` [s] and joint positions ``(T, n)``.
    """
    period = controller.dt if controller.dt is not None else (1e-3 if dt is None else dt)
    model, data, F = plant.model, plant.model.createData(), plant.friction
    n = model.nv
    if x0 is None:
        x0 = np.zeros(2 * n)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (2 * n,):
        raise ParameterError(f"x0 must have {2 * n} entries ([q; qd]), got {x0.shape}.")
    if not (np.isfinite(horizon) and horizon > 0):
        raise ParameterError(f"horizon must be a positive number of seconds, got {horizon}.")
    ref = reference if reference is not None else (lambda t: np.full(n, np.sin(t)))
    q, qd = x0[:n].copy(), x0[n:].copy()
    steps = round(horizon / period)
    out = np.zeros((steps + 1, n))
    out[0] = q

    def f(q_: NDArray[np.float64], qd_: NDArray[np.float64], tau: NDArray[np.float64]) -> Any:
        return qd_, pin.aba(model, data, q_, qd_, tau - F * qd_)

    controller.reset()
    h = period
    for k in range(steps):
        tau = controller.update(q, qd, ref(k * h)).copy()
        k1 = f(q, qd, tau)
        k2 = f(q + h / 2 * k1[0], qd + h / 2 * k1[1], tau)
        k3 = f(q + h / 2 * k2[0], qd + h / 2 * k2[1], tau)
        k4 = f(q + h * k3[0], qd + h * k3[1], tau)
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out[k + 1] = q
    return np.arange(steps + 1, dtype=float) * float(h), out
