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

Discretization: Tustin (bilinear) by default, zero-order hold as an option. Whether a period
works is decided by the sampled loop itself (:mod:`.sampled`): at load, the discretized
compensator, the computed-torque law and the zero-order-held plant (with a one-sample
computation delay by default) are checked at every vertex of the design's grid, and a period
whose loop is unstable somewhere is refused with the largest stable one. A design made with
``design --dt`` stores the reduced compensator (:mod:`scara_robust.synthesis.reduction`) and its
period, which ``load_controller`` then uses by default.

What a refusal does (every one raises before anything changes):

* ``load_controller`` refuses an unstable or non-finite compensator (``DesignFileError``) and a
  period whose sampled loop is unstable (``ParameterError``).
* ``update`` / ``reference`` refuse measurements or references that are not ``n`` finite numbers
  (``ParameterError``) before the compensator state advances: the next valid call behaves as if
  the refused one had never happened. No torque is returned for a refused call; the caller
  decides what the actuators do (hold the last torque, brake).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import DesignFileError, ParameterError, ScaraRobustError
from ..io.design import ControllerSpec, Design, load_design, load_design_robot
from ..lti.linearize import linearize_family
from ..model.ctc import ComputedTorque, TrackingGains
from ..model.robot import Plant, Robot
from ..model.structure import Compensator, input_count
from ..synthesis.hinf import freqresp
from ..synthesis.margins import TorqueLoop
from .sampled import (
    DiscreteCompensator,
    Discretization,
    SampledSettings,
    check_dt,
    discretize,
    largest_stable_dt,
    sampled_stability,
)

__all__ = [
    "DiscreteCompensator",
    "RobustController",
    "design_loops",
    "discretize",
    "load_controller",
    "run_sampled_loop",
    "stored_controller",
]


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
        self._shape = (n,)
        self._perms: dict[tuple[str, ...], NDArray[np.intp]] = {}

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints in the order of the arrays ``update`` takes and returns by default."""
        return tuple(self.robot.joint_names)

    def _permutation(self, names: Sequence[str]) -> NDArray[np.intp]:
        """Model index of each name in ``names`` (a permutation of :attr:`joint_names`)."""
        key = tuple(names)
        perm = self._perms.get(key)
        if perm is not None:
            return perm
        own = self.joint_names
        missing = [j for j in own if j not in key]
        unknown = [j for j in key if j not in own]
        if missing or unknown or len(set(key)) != len(key):
            raise ParameterError(
                f"names must list each of the controller's joints {list(own)} once; "
                f"missing {missing}, unknown {unknown}"
                + (", repeated names" if len(set(key)) != len(key) else "")
                + " (select the arm's joints of a JointState before the call)."
            )
        perm = np.array([own.index(j) for j in key], dtype=np.intp)
        self._perms[key] = perm
        return perm

    def _by_name(self, name: str, value: Mapping[str, Any]) -> list[Any]:
        """A mapping ``joint name -> value`` in model order."""
        own = self.joint_names
        if set(value) != set(own):
            raise ParameterError(
                f"{name} by name must have exactly the joints {list(own)}; missing "
                f"{[j for j in own if j not in value]}, unknown "
                f"{[j for j in value if j not in own]}."
            )
        return [value[j] for j in own]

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

    def _vector(self, name: str, value: Any) -> NDArray[np.float64]:
        """``value`` as ``n`` finite floats, or a :class:`ParameterError` (state untouched)."""
        if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == self._shape:
            arr = value  # the fast path of a real loop: one reduction checks finiteness
        else:
            if isinstance(value, Mapping):
                value = self._by_name(name, value)
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ParameterError(
                    f"{name} must be {self.n} numbers (one per joint), got {value!r:.80}."
                ) from exc
            if arr.shape != self._shape:
                raise ParameterError(
                    f"{name} must have shape ({self.n},), one entry per joint, got shape "
                    f"{arr.shape}; the controller state was not changed."
                )
        if not math.isfinite(np.add.reduce(arr)):
            raise ParameterError(
                f"{name} holds values that are not finite or absurdly large ({arr.tolist()}); "
                "the call was refused and the controller state was not changed (check the "
                "sensor, then call again)."
            )
        return arr

    def _in_model_order(self, name: str, value: Any, perm: NDArray[np.intp]) -> Any:
        """``value`` given in the order ``perm`` describes, back in model order."""
        if isinstance(value, Mapping):
            return value
        arr = self._vector(name, value)
        out = np.empty_like(arr)
        out[perm] = arr
        return out

    def reference(self, q: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Compute ``y_r`` for this period and advance the compensator state (no torque).

        Raises
        ------
        ParameterError
            ``q`` or ``r`` not ``n`` finite numbers; the state is unchanged.
        """
        y_r = self._output(self._vector("q", q), self._vector("r", r))
        self._step()
        return y_r

    def _output(self, q: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.float64]:
        """``y_r = Cd x + Dd u`` for this period (the state is not advanced)."""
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
        return self._yr

    def _step(self) -> None:
        """``x ← Ad x + Bd u`` with the ``u`` of the last :meth:`_output`."""
        c = self.compensator
        if c is None or not self._x.size:
            return
        np.dot(c.Ad, self._x, out=self._tmp)
        self._tmp += c.Bd @ self._u
        self._x, self._tmp = self._tmp, self._x

    def update(
        self,
        q: Any,
        qd: Any,
        r: Any,
        *,
        names: Sequence[str] | None = None,
    ) -> NDArray[np.float64]:
        """One control period: joint positions, velocities and desired positions → torques.

        Parameters
        ----------
        q, qd
            Measured joint positions [rad or m] and velocities [rad/s or m/s]: ``n`` numbers in
            the order of :attr:`joint_names` (or of ``names``), or mappings joint name → value.
        r
            Desired joint positions [rad or m], the same way.
        names
            The joint order of the arrays given and of the torques returned, e.g. a ROS
            ``JointState``'s ``name`` (``update(msg.position, msg.velocity, r,
            names=msg.name)``): a permutation of :attr:`joint_names`.

        Returns
        -------
        numpy.ndarray
            Joint torques/forces [N m or N], one per joint, in the order of ``names`` when
            given, else of :attr:`joint_names`.

        Raises
        ------
        ParameterError
            An argument is not ``n`` finite numbers, or the torque is not finite. The call is
            refused before the compensator state advances (the state advances only once the
            torque is computed), so the next valid call continues as if this one had not been
            made.
        """
        if names is not None:
            perm = self._permutation(names)
            q, qd, r = (
                self._in_model_order(nm, v, perm) for nm, v in (("q", q), ("qd", qd), ("r", r))
            )
            return self.update(q, qd, r)[perm]
        q = self._vector("q", q)
        qd = self._vector("qd", qd)
        r = self._vector("r", r)
        y_r = self._output(q, r)
        try:
            tau = self.ctc.torque(q, qd, y_r)
        except Exception as exc:  # Pinocchio's (Boost) errors become the package's
            raise ParameterError(f"the computed-torque law failed: {exc}") from exc
        if not math.isfinite(np.add.reduce(tau)):
            raise ParameterError(
                "the computed torque is not finite for this state; the call was refused and "
                "the controller state was not changed."
            )
        self._step()
        return tau


def robot_from_design(design: Design, design_path: Path, *, check_hash: bool = True) -> Robot:
    """Reload the arm a design was made for (URDF, lock, packages, friction, payload)."""
    return load_design_robot(design, design_path, check_hash=check_hash)


def stored_controller(
    design: Design, structure: str, reduced: bool | None = None
) -> ControllerSpec:
    """The compensator of ``structure`` a design stores: the reduced one when there is one
    (``reduced=None``) or when asked (``True``), else the synthesized one.

    Raises
    ------
    DesignFileError
        No such structure, a reduced compensator asked for but not stored, or a malformed one.
    """
    spec = design.controller(structure)
    rec = spec.extra.get("reduced")
    if reduced is False or (reduced is None and not isinstance(rec, dict)):
        return spec
    if not isinstance(rec, dict):
        raise DesignFileError(
            f"the design stores no reduced '{structure}' compensator; re-run 'scara-robust "
            "design --dt DT' or pass reduced=False."
        )
    doc = {**rec, "inputs": list(spec.inputs), "outputs": list(spec.outputs)}
    doc.setdefault("gamma", spec.gamma)
    doc.setdefault("verified_norm", spec.verified_norm)
    try:
        return ControllerSpec.from_dict(structure, doc, what="the reduced compensator")
    except (KeyError, TypeError) as exc:
        raise DesignFileError(f"the reduced '{structure}' compensator is malformed: {exc}") from exc


def _check_compensator(spec: ControllerSpec) -> None:
    """Refuse an unstable feedforward compensator (its state would grow without bound).

    A two-dof compensator sits inside the loop: an H∞ controller need not be stable itself,
    only the closed loop must be, and that is checked at every vertex of the design's grid
    (:func:`_check_period`)."""
    if spec.A.shape[0] == 0 or spec.structure == "two-dof":
        return
    try:
        poles = np.linalg.eigvals(spec.A)
    except np.linalg.LinAlgError as exc:
        raise DesignFileError(f"the '{spec.structure}' compensator's A is unusable: {exc}") from exc
    worst = poles[int(np.argmax(poles.real))]
    if not worst.real < 0:
        raise DesignFileError(
            f"the '{spec.structure}' compensator is unstable (pole {worst:.4g}): its state would "
            "grow without bound whatever the robot does. The design file was edited or is "
            "corrupt; re-run 'scara-robust design'."
        )


def _check_consistent(full: ControllerSpec, reduced: ControllerSpec, tol: float = 0.1) -> None:
    """The reduced compensator must stay close to the synthesized one (both are stored): a
    file where they disagree was edited or is corrupt, and is refused whole."""
    if full is reduced or full.A.shape[0] == 0 or reduced.A.shape[0] == 0:
        return
    w = np.geomspace(1e-2, 1e3, 31)
    try:
        Kf = freqresp(full.A, full.B, full.C, full.D, w)
        Kr = freqresp(reduced.A, reduced.B, reduced.C, reduced.D, w)
    except np.linalg.LinAlgError as exc:
        raise DesignFileError(f"the '{full.structure}' compensator is unusable: {exc}") from exc
    scale = max(float(np.abs(Kf).max()), 1e-12)
    err = float(np.abs(Kf - Kr).max()) / scale
    if not err <= tol:
        raise DesignFileError(
            f"the reduced '{full.structure}' compensator differs from the synthesized one by "
            f"{err:.3g} (relative, over 0.01-1000 rad/s): the design file was edited or is "
            "corrupt; re-run 'scara-robust design'."
        )


def design_loops(design: Design, robot: Robot, spec: ControllerSpec) -> list[TorqueLoop]:
    """The linearized loops of the design's grid, opened at the torque, with ``spec``'s
    compensator (what the sampled-loop check runs on)."""
    box = design.box
    gains = TrackingGains(np.array(design.lambda0), np.array(design.lambda1))
    q0 = np.array(design.operating_point_q)
    fam = linearize_family(
        robot, box, levels=design.levels, gains=gains, operating_points=[q0], check_stability=False
    )
    nominal = robot.plant(box)
    jac = ComputedTorque(nominal.model, nominal.friction, gains).jacobians(q0)
    comp = Compensator.from_matrices(spec.structure, spec.A, spec.B, spec.C, spec.D)
    cache: dict[bytes, Any] = {}
    return [
        TorqueLoop.from_closed_loop(A, B, jac, comp, cache=cache)
        for A, B in zip(fam.A, fam.B, strict=True)
    ]


def _check_period(
    design: Design, robot: Robot, spec: ControllerSpec, dt: float, settings: SampledSettings
) -> None:
    """Refuse a period whose sampled loop is unstable at some vertex of the design's grid."""
    loops = design_loops(design, robot, spec)
    res = sampled_stability(loops, spec, dt, settings)
    if res.stable:
        return
    best = largest_stable_dt(loops, spec, settings).dt
    where = ", ".join(
        f"{n}={v:.4g}"
        for n, v in zip(
            design.box.names, design.box.grid(design.levels)[res.worst_vertex], strict=True
        )
    )
    raise ParameterError(
        f"dt = {dt:g} s is too long: the sampled loop ({settings.method} compensator, "
        f"zero-order-held plant{', one-sample delay' if settings.delay else ''}) is unstable at "
        f"the vertex {where} (spectral radius {res.max_radius:.4g}). The largest stable period "
        f"of this design is {best:.4g} s; use a shorter dt."
    )


def _design_dt(spec: ControllerSpec) -> float | None:
    rec = spec.extra.get("sampled")
    if isinstance(rec, dict) and isinstance(rec.get("dt"), (int, float)) and rec["dt"] > 0:
        return float(rec["dt"])
    return None


def load_controller(
    design_path: str | Path,
    structure: str | None = "two-dof",
    dt: float | None = None,
    *,
    method: Discretization = "tustin",
    reduced: bool | None = None,
    delay: bool = True,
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
        Control period [s]; default: the period the design was made for (``design --dt``),
        else 1 ms.
    method
        ``"tustin"`` or ``"zoh"`` discretization of the compensator.
    reduced
        Use the reduced compensator the design stores (default: when there is one).
    delay
        Check the period with a one-sample computation delay (the torque computed from the
        sample at ``t_k`` applied at ``t_{k+1}``); ``False`` for a loop that applies it at once.
    check_hash
        Refuse a URDF whose sha256 differs from the one recorded in the design.

    Raises
    ------
    DesignFileError
        A missing or malformed design, an unknown structure, an unstable compensator.
    ParameterError
        ``dt`` not a positive number, or a period whose sampled loop is unstable at some vertex
        of the design's grid (the message gives the largest stable one).
    """
    path = Path(design_path)
    design = load_design(path)
    if dt is not None:
        dt = check_dt(dt)
    robot = robot_from_design(design, path, check_hash=check_hash)
    gains = TrackingGains(np.array(design.lambda0), np.array(design.lambda1))
    if structure is None:
        return RobustController(robot, gains, None)
    spec = stored_controller(design, structure, reduced)
    period = dt if dt is not None else (_design_dt(design.controller(structure)) or 1e-3)
    _check_compensator(design.controller(structure))  # a corrupt design is refused whole
    _check_compensator(spec)
    _check_consistent(design.controller(structure), spec)
    try:
        comp = discretize(spec, period, method=method)
        if structure == "prefilter" and comp.spectral_radius >= 1.0:
            raise DesignFileError(
                f"the discretized '{structure}' compensator is unstable (spectral radius "
                f"{comp.spectral_radius:.6g} at dt = {period:g} s)."
            )
        _check_period(design, robot, spec, period, SampledSettings(method=method, delay=delay))
        return RobustController(robot, gains, comp)
    except ScaraRobustError:
        raise
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        raise DesignFileError(f"cannot build the '{structure}' controller: {exc}") from exc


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
