"""Closed-loop linearization: true plant at a vertex + computed torque on the nominal model.

The closed loop has state ``x = [q; qd]`` and input ``y_r`` (the computed-torque reference):

    qdd = ABA_true(q, qd, tau(q, qd, y_r) - F_true qd),
    tau = RNEA_nom(q, qd, v) + F_nom qd,   v = lambda0 (y_r - q) - lambda1 qd.

Its Jacobians at an operating point ``(q0, qd0 = 0, y_r0 = q0)`` give ``G^i(s)`` from ``y_r`` to
``q``. Two methods: ``"analytic"`` (Pinocchio's ``computeABADerivatives`` and
``computeRNEADerivatives``, chained by hand) and ``"fd"`` (central finite differences with step
``h = eps^(1/3) max(1, |x_k|)``, the step that balances the O(h^2) truncation error against the
O(eps/h) rounding error, so that the Jacobian is accurate to about ``eps^(2/3) ~ 4e-11`` relative).

Gravity mismatch on the prismatic joint is a constant force at ``qd = 0`` and does not appear in
the Jacobians (:func:`closed_loop_offset` gives it); the nonlinear simulation shows it.

Building the SR 60 family of the paper:

>>> from scara_robust.cases import sr60 as paper
>>> from scara_robust.lti import linearize
>>> arm = paper.sr60_robot()
>>> fam = linearize.linearize_family(arm, paper.table1_box(), levels=3)
>>> len(fam.systems)
243
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ParameterError, UnstableVertexError
from ..model.ctc import BatchedComputedTorque, ComputedTorque, TrackingGains
from ..model.robot import Plant, Robot
from ..model.uncertainty import MAX_GRID_VERTICES, UncertaintyBox
from ..parallel import ParallelSettings, chunk_slices, open_executor, run_chunks, worker_count

__all__ = [
    "Envelope",
    "Family",
    "FamilySettings",
    "closed_loop_jacobians",
    "closed_loop_offset",
    "g0",
    "linearize_distributed",
    "linearize_family",
    "linearize_vertex",
    "residual_bound",
    "to_statespace",
    "unstable_joint",
]

Method = Literal["analytic", "fd"]


def _signal_names(n: int) -> tuple[list[str], list[str], list[str]]:
    inputs = [f"yr{k + 1}" for k in range(n)]
    outputs = [f"q{k + 1}" for k in range(n)]
    states = [f"q{k + 1}" for k in range(n)] + [f"qd{k + 1}" for k in range(n)]
    return inputs, outputs, states


def closed_loop_jacobians(
    plant: Plant,
    nominal_model: pin.Model,
    friction_nominal: NDArray[np.float64],
    gains: TrackingGains,
    q0: NDArray[np.float64] | None = None,
    *,
    method: Method = "analytic",
    data_true: pin.Data | None = None,
    data_nom: pin.Data | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(A, B)`` of the closed loop at ``(q0, qd = 0, y_r = q0)``.

    Parameters
    ----------
    plant
        The true plant (vertex).
    nominal_model, friction_nominal, gains
        What the computed-torque law uses.
    q0
        Operating configuration (default zero: the arm stretched).
    method
        ``"analytic"`` (Pinocchio derivatives) or ``"fd"`` (central differences).
    """
    n = nominal_model.nv
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    if q0.shape != (n,):
        raise ParameterError(f"operating point q has shape {q0.shape}, expected ({n},).")
    data = data_true if data_true is not None else plant.model.createData()
    ctc = ComputedTorque(nominal_model, friction_nominal, gains, data=data_nom)
    Ft = plant.friction
    qd0 = np.zeros(n)
    if method == "analytic":
        jac = ctc.jacobians(q0, qd0, q0)
        pin.computeABADerivatives(plant.model, data, q0, qd0, jac.tau - Ft * qd0)
        Minv = np.array(data.Minv)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        A21 = np.array(data.ddq_dq) + Minv @ jac.dq
        A22 = np.array(data.ddq_dv) + Minv @ (jac.dqd - np.diag(Ft))
        B2 = Minv @ jac.dyr
    elif method == "fd":
        eps = np.finfo(float).eps

        def qdd(x: NDArray[np.float64], yr: NDArray[np.float64]) -> NDArray[np.float64]:
            q, qd = x[:n], x[n:]
            tau = ctc.torque(q, qd, yr)
            return np.asarray(pin.aba(plant.model, data, q, qd, tau - Ft * qd))

        x0 = np.concatenate([q0, qd0])
        z0 = np.concatenate([x0, q0])
        J = np.zeros((n, 3 * n))
        for k in range(3 * n):
            h = eps ** (1.0 / 3.0) * max(1.0, abs(z0[k]))
            zp, zm = z0.copy(), z0.copy()
            zp[k] += h
            zm[k] -= h
            J[:, k] = (qdd(zp[: 2 * n], zp[2 * n :]) - qdd(zm[: 2 * n], zm[2 * n :])) / (2 * h)
        A21, A22, B2 = J[:, :n], J[:, n : 2 * n], J[:, 2 * n :]
    else:
        raise ParameterError(f"unknown linearization method '{method}'; use 'analytic' or 'fd'.")
    A = np.block([[np.zeros((n, n)), np.eye(n)], [A21, A22]])
    B = np.vstack([np.zeros((n, n)), B2])
    return A, B


def closed_loop_offset(
    plant: Plant,
    nominal_model: pin.Model,
    friction_nominal: NDArray[np.float64],
    gains: TrackingGains,
    q0: NDArray[np.float64] | None = None,
    *,
    data_true: pin.Data | None = None,
    data_nom: pin.Data | None = None,
) -> NDArray[np.float64]:
    """The affine term the linearization drops: ``qdd`` at ``(q0, qd = 0, y_r = q0)``.

    Zero for the nominal plant; for a vertex it is the acceleration caused by the model mismatch
    at rest, i.e. gravity mismatch (``(m_true - m_nom) g / (m3 + m_true)`` on the SR 60's joint 3,
    positive down).
    Through the nominal loop it becomes a constant offset ``offset / lambda0`` of ``q``.
    """
    n = nominal_model.nv
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    data = data_true if data_true is not None else plant.model.createData()
    ctc = ComputedTorque(nominal_model, friction_nominal, gains, data=data_nom)
    zero = np.zeros(n)
    tau = ctc.torque(q0, zero, q0)
    return np.array(pin.aba(plant.model, data, q0, zero, tau - plant.friction * zero))


@dataclass(frozen=True)
class Envelope:
    """The operating envelope over which :func:`residual_bound` samples states.

    ``q ∈ q0 ± q_amplitude``, ``|qd| ≤ qd_amplitude``, ``y_r ∈ q ± q_amplitude``.

    Attributes
    ----------
    q_amplitude, qd_amplitude
        Half-widths [rad or m, rad/s or m/s], scalar or per joint (default: the paper's unit
        sine reference and its initial velocity).
    n_samples, seed
        Random states per parameter vector and their seed.
    """

    q_amplitude: float | Sequence[float] = 1.0
    qd_amplitude: float | Sequence[float] = 1.5
    n_samples: int = 200
    seed: int = 0


def _envelope_states(
    n: int, x0q: NDArray[np.float64], env: Envelope
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    qa = np.broadcast_to(np.asarray(env.q_amplitude, dtype=float), (n,))
    va = np.broadcast_to(np.asarray(env.qd_amplitude, dtype=float), (n,))
    if np.any(qa < 0) or np.any(va < 0) or env.n_samples < 1:
        raise ParameterError("envelope amplitudes must be >= 0 and n_samples >= 1.")
    rng = np.random.default_rng(env.seed)
    q = x0q + rng.uniform(-1.0, 1.0, (env.n_samples, n)) * qa
    qd = rng.uniform(-1.0, 1.0, (env.n_samples, n)) * va
    yr = q + rng.uniform(-1.0, 1.0, (env.n_samples, n)) * qa
    return q, qd, yr


def residual_bound(
    robot: Robot,
    box: UncertaintyBox,
    params: NDArray[np.float64],
    *,
    gains: TrackingGains | None = None,
    q0: Sequence[float] | None = None,
    envelope: Envelope | None = None,
    **overrides: Any,
) -> NDArray[np.float64]:
    """Largest acceleration the linearization misses, per joint, over an operating envelope.

    For every parameter vector and every random state of the envelope the residual
    ``f(x, y_r) − A (x − x0) − B (y_r − q0)`` of the closed loop is evaluated (it contains the
    constant offset of :func:`closed_loop_offset` and the configuration and velocity dependence
    of the model mismatch). Its largest magnitude per joint [rad/s^2 or m/s^2] bounds the
    disturbance a linear design must reject to hold on the nonlinear plant along motions inside
    the envelope. Zero for the nominal plant, whose computed-torque closed loop is exactly linear.

    Parameters
    ----------
    robot, box, params
        The arm, the box and the ``(V, P)`` parameter vectors (e.g. the grid corners).
    gains
        Tracking gains (default: the paper's).
    q0
        Operating point of the linearization (default zero).
    envelope
        The sampled states (:class:`Envelope`); its fields may also be given directly
        (``n_samples=50``, ``q_amplitude=0.1``, ...).
    """
    env = dataclasses.replace(envelope or Envelope(), **overrides)
    gains = TrackingGains.coerce(gains, robot.n)
    n = robot.n
    x0q = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    q, qd, yr = _envelope_states(n, x0q, env)
    nominal = robot.plant(box)
    ctc = BatchedComputedTorque(nominal.model, nominal.friction, gains)
    tau = ctc.torque(np.asfortranarray(q.T), np.asfortranarray(qd.T), np.asfortranarray(yr.T)).T
    bound = np.zeros(n)
    for p in np.atleast_2d(np.asarray(params, dtype=float)):
        plant = robot.plant(box, p)
        data = plant.model.createData()
        A, B = closed_loop_jacobians(plant, nominal.model, nominal.friction, gains, x0q)
        f = np.array(
            [
                pin.aba(plant.model, data, q[k], qd[k], tau[k] - plant.friction * qd[k])
                for k in range(env.n_samples)
            ]
        )
        lin = (q - x0q) @ A[n:, :n].T + qd @ A[n:, n:].T + (yr - x0q) @ B[n:].T
        bound = np.maximum(bound, np.abs(f - lin).max(axis=0))
    return bound


def to_statespace(A: NDArray[np.float64], B: NDArray[np.float64]) -> control.StateSpace:
    """``control.StateSpace`` from ``y_r`` to ``q`` with named signals."""
    n = B.shape[1]
    inputs, outputs, states = _signal_names(n)
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    return control.ss(A, B, C, np.zeros((n, n)), inputs=inputs, outputs=outputs, states=states)


def g0(gains: TrackingGains) -> control.StateSpace:
    """The nominal closed loop ``G0 = diag(lambda0 / (s^2 + lambda1 s + lambda0))``."""
    n = gains.n
    A = np.block(
        [[np.zeros((n, n)), np.eye(n)], [-np.diag(gains.lambda0), -np.diag(gains.lambda1)]]
    )
    B = np.vstack([np.zeros((n, n)), np.diag(gains.lambda0)])
    return to_statespace(A, B)


def linearize_vertex(
    robot: Robot,
    box: UncertaintyBox | None = None,
    params: Sequence[float] | NDArray[np.float64] | None = None,
    *,
    gains: TrackingGains | None = None,
    q0: Sequence[float] | NDArray[np.float64] | None = None,
    method: Method = "analytic",
) -> control.StateSpace:
    """Linearized closed loop at one parameter vector (nominal when omitted)."""
    gains = TrackingGains.coerce(gains, robot.n)
    plant = robot.plant(box, params)
    nominal = robot.plant(box)  # the box's nominal vector (the robot's own without a box)
    A, B = closed_loop_jacobians(
        plant,
        nominal.model,
        nominal.friction,
        gains,
        None if q0 is None else np.asarray(q0, dtype=float),
        method=method,
    )
    return to_statespace(A, B)


@dataclass(frozen=True, eq=False)
class Family:
    """The linearized closed loops over a set of parameter vectors and operating points.

    Attributes
    ----------
    params
        ``(V, P)`` parameter vectors (repeated once per operating point).
    q0
        ``(V, n)`` operating configuration of each member.
    A, B
        ``(V, 2n, 2n)`` and ``(V, 2n, n)`` stacked state matrices (``C = [I 0]``, ``D = 0``).
    systems
        One ``control.StateSpace`` per member.
    G0
        The nominal closed loop.
    max_real_pole
        ``(V,)`` largest real part of each member's poles [1/s].
    accel_offset
        ``(V, n)`` affine term of each member at its operating point (:func:`closed_loop_offset`)
        [rad/s^2 or m/s^2]: the constant disturbance the linear plants do not contain.
    timings
        Seconds spent per stage.
    """

    params: NDArray[np.float64]
    param_names: tuple[str, ...]
    q0: NDArray[np.float64]
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    systems: tuple[control.StateSpace, ...]
    G0: control.StateSpace
    max_real_pole: NDArray[np.float64]
    accel_offset: NDArray[np.float64]
    timings: dict[str, float] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.systems)


@dataclass(frozen=True)
class FamilySettings:
    """How :func:`linearize_family` builds the family.

    Attributes
    ----------
    levels
        Grid levels per axis when no explicit parameter vectors are given (3 = the paper's 243
        vertices).
    gains
        Tracking gains (default: the paper's).
    operating_points
        Configurations ``q0`` to linearize at (default: only ``q = 0``); every vertex is
        linearized at each of them and all plants join the family.
    method
        ``"analytic"`` or ``"fd"``.
    stability_margin
        Require every pole's real part to be below ``-stability_margin`` [1/s].
    check_stability
        Raise :class:`UnstableVertexError` for an unstable member (a cover with stable ``Δ``
        cannot contain it).
    max_vertices
        Refuse, before building anything, a family with more members than this (grid vertices
        times operating points).
    """

    levels: int | Sequence[int] = 3
    gains: TrackingGains | None = None
    operating_points: Sequence[Sequence[float]] | None = None
    method: Method = "analytic"
    stability_margin: float = 0.0
    check_stability: bool = True
    max_vertices: int = MAX_GRID_VERTICES


def _family_inputs(
    robot: Robot, box: UncertaintyBox, settings: FamilySettings, params: Any
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """The parameter vectors and operating points, checked and sized before any work."""
    ops = (
        [np.zeros(robot.n)]
        if settings.operating_points is None
        else [np.asarray(q, float) for q in settings.operating_points]
    )
    for q in ops:
        if q.shape != (robot.n,) or not np.all(np.isfinite(q)):
            raise ParameterError(
                f"operating point {q.tolist()} must have {robot.n} entries, all finite."
            )
    if params is None:
        limit = max(1, settings.max_vertices // len(ops))
        P = box.grid(settings.levels, max_vertices=limit)
    else:
        P = np.atleast_2d(np.asarray(params, dtype=float))
        if P.ndim != 2 or P.shape[1] != len(box):
            raise ParameterError(f"params must have shape (V, {len(box)}), got {P.shape}.")
        if P.shape[0] * len(ops) > settings.max_vertices:
            raise ParameterError(
                f"{P.shape[0] * len(ops)} family members are more than the limit of "
                f"{settings.max_vertices} (max_vertices)."
            )
    return P, ops


def _linearize_members(
    robot: Robot,
    box: UncertaintyBox,
    P: NDArray[np.float64],
    ops: list[NDArray[np.float64]],
    settings: FamilySettings,
) -> dict[str, list[NDArray[np.float64]]]:
    """A, B, q0, params and offset of every member (one model and Data per payload mass)."""
    gains = TrackingGains.coerce(settings.gains, robot.n)
    nominal = robot.plant(box)
    data_nom = nominal.model.createData()
    mass_idx = box.mass_index
    models: dict[float, tuple[pin.Model, pin.Data]] = {}
    out: dict[str, list[NDArray[np.float64]]] = {k: [] for k in ("A", "B", "q0", "p", "off")}
    for p in P:
        p = box.validate_vector(p)
        key = float(p[mass_idx]) if mass_idx is not None else 0.0
        plant = robot.plant(box, p)
        if key not in models:
            models[key] = (plant.model, plant.model.createData())
        shared = Plant(models[key][0], plant.friction, plant.params)
        data = {"data_true": models[key][1], "data_nom": data_nom}
        for q0 in ops:
            args = (shared, nominal.model, nominal.friction, gains, q0)
            A, B = closed_loop_jacobians(*args, method=settings.method, **data)
            out["off"].append(closed_loop_offset(*args, **data))
            out["A"].append(A)
            out["B"].append(B)
            out["q0"].append(q0)
            out["p"].append(p)
    return out


def unstable_joint(A: NDArray[np.float64], n: int) -> int:
    """Index of the joint whose coordinates carry most of the least stable mode of ``A``."""
    w, V = np.linalg.eig(A)
    k = int(np.argmax(w.real))
    mode = np.abs(V[:, k])
    return int(np.argmax(mode[:n] + mode[n:]))


def _raise_unstable(
    robot: Robot,
    box: UncertaintyBox,
    members: Mapping[str, list[NDArray[np.float64]]],
    poles: NDArray[Any],
    bad: NDArray[np.intp],
    max_re: NDArray[np.float64],
) -> None:
    i = int(bad[np.argmax(max_re[bad])])
    p, q0 = members["p"][i], members["q0"][i]
    named = ", ".join(f"{nm}={v:.6g}" for nm, v in zip(box.names, p, strict=True))
    worst = poles[i][np.argsort(-poles[i].real)][:3]
    joint = robot.joint_names[unstable_joint(members["A"][i], robot.n)]
    raise UnstableVertexError(
        f"computed torque alone is unstable at {bad.size} of {len(max_re)} vertices; the worst is "
        f"vertex {i} ({named}, q0={q0.tolist()}) with poles "
        f"{', '.join(f'{z:.4g}' for z in worst)}, a mode of joint '{joint}'. A cover with stable "
        "uncertainty cannot contain it: raise that joint's tracking gains (--gains auto finds "
        "the smallest that work), shrink the box, or fix the model's inertia.",
        vertex=p,
        poles=poles[i],
        joint=joint,
    )


def linearize_family(
    robot: Robot,
    box: UncertaintyBox,
    settings: FamilySettings | None = None,
    *,
    params: NDArray[np.float64] | None = None,
    **overrides: Any,
) -> Family:
    """Linearize the closed loop at every vertex of a grid (or at given parameter vectors).

    Parameters
    ----------
    robot, box
        The arm and the uncertainty box.
    settings
        Grid, gains, operating points, method and checks (:class:`FamilySettings`); its fields
        may also be given directly (``levels=3``, ``gains=...``).
    params
        Explicit ``(V, P)`` parameter vectors (e.g. random interior samples) instead of a grid.

    Raises
    ------
    UnstableVertexError
        A member is unstable (``check_stability``), naming the vertex and the joint.
    ParameterError
        Bad operating points or parameter vectors, or a family above ``max_vertices``.
    """
    t_start = time.perf_counter()
    settings = dataclasses.replace(settings or FamilySettings(), **overrides)
    robot.check_box(box)
    gains = TrackingGains.coerce(settings.gains, robot.n)
    P, ops = _family_inputs(robot, box, settings, params)
    members = _linearize_members(robot, box, P, ops, settings)
    A_all = np.array(members["A"])
    B_all = np.array(members["B"])
    t_lin = time.perf_counter()
    poles = np.linalg.eigvals(A_all)
    max_re = poles.real.max(axis=1)
    if settings.check_stability:
        bad = np.flatnonzero(max_re >= -settings.stability_margin)
        if bad.size:
            _raise_unstable(robot, box, members, poles, bad, max_re)
    systems = tuple(to_statespace(A, B) for A, B in zip(A_all, B_all, strict=True))
    t_end = time.perf_counter()
    return Family(
        params=np.array(members["p"]),
        param_names=box.names,
        q0=np.array(members["q0"]),
        A=A_all,
        B=B_all,
        systems=systems,
        G0=g0(gains),
        max_real_pole=max_re,
        accel_offset=np.array(members["off"]),
        timings={"linearize_s": t_lin - t_start, "statespace_s": t_end - t_lin},
    )


def _linearize_chunk(
    robot: Robot,
    box: UncertaintyBox,
    params: NDArray[np.float64],
    gains: TrackingGains,
    operating_points: Sequence[Sequence[float]] | None,
    method: Method,
) -> Family:
    """One chunk of :func:`linearize_distributed` (module level: executors pickle it)."""
    return linearize_family(
        robot,
        box,
        params=params,
        gains=gains,
        operating_points=operating_points,
        method=method,
        check_stability=False,
    )


def linearize_distributed(
    robot: Robot,
    box: UncertaintyBox,
    params: NDArray[np.float64],
    parallel: ParallelSettings,
    *,
    gains: TrackingGains | None = None,
    operating_points: Sequence[Sequence[float]] | None = None,
    method: Method = "analytic",
    stability_margin: float | None = 0.0,
) -> Family:
    """:func:`linearize_family` of ``params`` in chunks on the executor of ``parallel``.

    Every member is linearized alone, so the family is bit-identical to the in-process one;
    ``stability_margin=None`` skips the stability check.
    """
    t_start = time.perf_counter()
    P = np.atleast_2d(np.asarray(params, dtype=float))
    g = TrackingGains.coerce(gains, robot.n)
    send = dataclasses.replace(robot, visual_model=None)
    with open_executor(parallel) as executor:
        workers = 1 if executor is None else worker_count(executor)
        tasks = [
            (send, box, P[s], g, operating_points, method)
            for s in chunk_slices(len(P), parallel.chunk_size, workers)
        ]
        parts = run_chunks(executor, _linearize_chunk, tasks)
    # members are vertex-major within a chunk, as in the in-process family
    fam = Family(
        params=np.concatenate([f.params for f in parts]),
        param_names=box.names,
        q0=np.concatenate([f.q0 for f in parts]),
        A=np.concatenate([f.A for f in parts]),
        B=np.concatenate([f.B for f in parts]),
        systems=tuple(s for f in parts for s in f.systems),
        G0=g0(g),
        max_real_pole=np.concatenate([f.max_real_pole for f in parts]),
        accel_offset=np.concatenate([f.accel_offset for f in parts]),
        timings={"linearize_s": time.perf_counter() - t_start, "statespace_s": 0.0},
    )
    if stability_margin is not None:
        bad = np.flatnonzero(fam.max_real_pole >= -stability_margin)
        if bad.size:
            members = {"p": list(fam.params), "q0": list(fam.q0), "A": list(fam.A)}
            _raise_unstable(robot, box, members, np.linalg.eigvals(fam.A), bad, fam.max_real_pole)
    return fam
