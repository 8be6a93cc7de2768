"""Nonlinear closed-loop simulation of every grid vertex, batched over the vertices.

The closed loop at vertex ``i`` (true plant: payload mass and viscous friction ``F_i`` of that
vertex; computed torque on the *nominal* model with nominal friction ``F_0``) is

    y_r  = C_k x_k + D_kr r + D_kq q          (compensator K; y_r = r without it)
    x_k' = A_k x_k + B_kr r + B_kq q
    v    = lambda0 (y_r - q) - lambda1 qd
    tau  = RNEA_nom(q, qd, v) + F_0 qd
    qdd  = ABA_i(q, qd, tau - F_i qd)

with state ``z = [q; qd; x_k]``. The compensator's input is ``[r; q]`` for ``"two-dof"`` and ``r``
for ``"prefilter"`` (``D_kq = B_kq = 0``); it starts at zero state.

Integrator (``method="etdab"``, the default)
----------------------------------------------
On the nominal plant the closed loop is *linear*: ``qdd = v``. Write ``z' = L z + N(z, t)`` with
``L`` that nominal linear closed loop (robot loop and compensator) and
``N = B_f r(t) + P g(z, t)``, ``g = ABA_i(...) - v`` the model mismatch of the vertex (it enters
the ``qd`` rows only, ``P``). The default is an *exponential Adams-Bashforth* method of order
``order = 6`` (Hochbruck & Ostermann, Acta Numerica 19, 2010, section 2.5):

    z_{n+1} = exp(hL) z_n + sum_{i<p} W_i g_{n-i} + F_n,

where ``W_i = h int_0^1 exp((1-s) hL) l_i(s) ds P`` integrate the polynomial through the last
``p`` values of ``g`` exactly against the linear flow (``l_i`` the Lagrange basis at
``s = 0, -1, .., 1-p``; written with ``phi_k(hL)``, which come from one ``scipy.linalg.expm`` of
an augmented matrix, computed once), and ``F_n`` is the exact response of the linear part over
the step to the cubic interpolating ``r`` at thirds of the step. So:

* the compensator (however fast its poles: an H-infinity K typically has poles at the input
  weight's 400 rad/s or faster) and the nominal robot loop are advanced exactly; only the
  mismatch is explicit, and the step is set by the robot loop;
* each step costs **one** evaluation of ``g`` (one RNEA + one ABA per vertex), against four for
  RK4 or exponential RK4; multistep exponential methods show no order reduction on stiff
  linear parts, unlike exponential Runge-Kutta stages (measured: Cox-Matthews ETDRK4,
  ``method="etdrk4"``, loses two orders with a 500 rad/s compensator pole).

Start: the first ``p - 1`` steps are found by exponential collocation (fixed-point iteration,
``startup_iterations``) on a fine step ``h / 2^k`` with ``k`` such that ``h/2^k * rho(L) <=
startup_resolution`` (0.1), and the step is doubled every ``startup_grading / 2`` steps until it
reaches ``h``: a fast compensator transient at ``t = 0`` (a K state that lags the ``sin``
ramp) is resolved for some tens of extra evaluations.

Step size: ``dt = step_factor / omega_max`` (default ``step_factor = 0.07``, capped at
``max_dt``), where ``omega_max`` [rad/s] is the largest pole modulus of the linearized robot
loops (true vertex plant + nominal computed torque, at ``q = 0``) over the simulated vertices (and
the reference's frequency when it is a :class:`SineReference`); the step is then shrunk so that it
divides the output interval. The fastest robot-loop pole is where the mismatch acts (on the
paper's grid, -6.3 rad/s at low payload and high joint-4 friction, against -2 rad/s nominal), and
it bounds ``h * |dg/dz|``, which explicit Adams methods need small for stability (order 8 at
``h = 20 ms`` is unstable there). On the paper's case this gives ``dt = 10 ms`` and a deviation
from a ``solve_ivp`` reference at ``rtol = 1e-10`` of about ``1e-9`` rad (``1e-6`` is tested), with
and without compensator. ``check_accuracy`` repeats that check for a given compensator.

``method="rk4"`` (classical RK4 on the full state, step also limited by RK4's stability bound on
``L``) and ``method="etdrk4"`` are kept for comparison.

Batching
--------
One call per evaluation works on the whole batch: ``pin.rneaInParallel`` on the nominal model for
every vertex, then ``pin.abaInParallel`` once per distinct payload mass (vertices with the same
mass share one ``pin.ModelPool``; the vertices are sorted by mass so that each group is a
contiguous column block). Friction, the tracking law and the compensator are numpy operations on
``(V, .)`` arrays. There is no Python loop over vertices inside a step.

A vertex whose state becomes non-finite, or whose ``|q|`` or ``|qd|`` exceeds
``divergence_bound``, is marked diverged at that time; its samples after that time are NaN in the
result (and flagged in ``diverged``); the other vertices finish normally.

Example
-------
>>> from scara_robust.cases import sr60 as paper
>>> from scara_robust.sim import core as simulate
>>> arm, box = paper.sr60_robot(), paper.table1_box()
>>> res = simulate.simulate_grid(arm, box, box.grid(2)[:2], horizon=1.0)
>>> res.q.shape
(2, 51, 4)
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import control
import numpy as np
import pinocchio as pin
import scipy.integrate
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ..errors import DivergenceError, SimulationError
from ..lti.linearize import closed_loop_jacobians
from ..model.ctc import TrackingGains
from ..model.robot import Plant, Robot
from ..model.uncertainty import UncertaintyBox

__all__ = [
    "AccuracyReport",
    "Compensator",
    "JointMetrics",
    "Reduction",
    "Reference",
    "SimulationResult",
    "SineReference",
    "TrackingMetrics",
    "check_accuracy",
    "coerce_compensator",
    "compare",
    "example_compensator",
    "format_summary_table",
    "format_table",
    "reference_model_response",
    "simulate_grid",
    "simulate_reference",
    "simulation_summary",
    "tracking_metrics",
]

Structure = Literal["without", "prefilter", "two-dof"]
Method = Literal["etdab", "etdrk4", "rk4"]
FloatArray = NDArray[np.float64]
_STRUCTURES = ("without", "prefilter", "two-dof")

#: Batches are padded to a multiple of this many vertices (bit-identical results per vertex).
_ROW_BLOCK = 16

#: RK4's stability interval on the negative real axis, |h lambda| < 2.785.
_RK4_STABILITY = 2.785


class Reference(Protocol):
    """A joint reference ``r(t)``: time [s] -> array of one position [rad or m] per joint."""

    def __call__(self, t: float) -> ArrayLike: ...


class Executor(Protocol):
    """Anything with ``concurrent.futures``' ``submit`` (a process pool, a dask ``Client``)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any: ...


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


# ----------------------------------------------------------------------------------------------
# Compensator
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Compensator:
    """A continuous-time compensator split by input: ``y_r = C x + D_r r + D_q q``.

    ``x' = A x + B_r r + B_q q``; ``B_q = D_q = 0`` for the ``"prefilter"`` structure and the
    state is empty for ``"without"`` (``y_r = r``). Build with :func:`coerce_compensator`.
    """

    structure: Structure
    A: FloatArray
    B_r: FloatArray
    B_q: FloatArray
    C: FloatArray
    D_r: FloatArray
    D_q: FloatArray

    @property
    def order(self) -> int:
        """Number of compensator states."""
        return int(self.A.shape[0])


def coerce_compensator(
    K: control.StateSpace | control.TransferFunction | None,
    n: int,
    structure: Structure | None = None,
) -> Compensator:
    """Check a compensator against ``n`` joints and split its inputs into ``r`` and ``q``.

    Parameters
    ----------
    K
        ``None`` (no compensator: ``y_r = r``) or a continuous-time ``control.StateSpace`` /
        ``TransferFunction`` with ``n`` outputs (``y_r``) and ``n`` (``r``, prefilter) or ``2 n``
        (``[r; q]``, two-dof) inputs.
    n
        Number of joints.
    structure
        ``"without"``, ``"prefilter"`` or ``"two-dof"``; inferred from ``K``'s input count when
        omitted.

    Raises
    ------
    SimulationError
        Sizes that do not match, a discrete-time ``K``, a structure that contradicts ``K``.
    """
    if structure is not None and structure not in _STRUCTURES:
        raise SimulationError(
            f"unknown compensator structure '{structure}'; use one of {', '.join(_STRUCTURES)}."
        )
    if K is None:
        if structure not in (None, "without"):
            raise SimulationError(
                f"structure '{structure}' needs a compensator K; pass K=... or structure=None."
            )
        z = np.zeros((0, 0))
        return Compensator(
            "without",
            z,
            np.zeros((0, n)),
            np.zeros((0, n)),
            np.zeros((n, 0)),
            np.eye(n),
            np.zeros((n, n)),
        )
    if structure == "without":
        raise SimulationError("structure 'without' takes no compensator; pass K=None.")
    if isinstance(K, control.TransferFunction):
        K = control.ss(K)
    if not isinstance(K, control.StateSpace):
        raise SimulationError(
            f"K must be a control.StateSpace (or TransferFunction), got {type(K).__name__}."
        )
    if K.dt not in (0, None):
        raise SimulationError(
            f"K is discrete-time (dt={K.dt}); the simulator needs the continuous-time "
            "compensator (the controller module discretizes it for real loops)."
        )
    A, B, C, D = (np.array(M, dtype=float) for M in (K.A, K.B, K.C, K.D))
    if K.noutputs != n:
        raise SimulationError(
            f"K has {K.noutputs} outputs, the robot {n} joints: K's output must be y_r (one "
            "entry per joint)."
        )
    if structure is None:
        if K.ninputs == n:
            structure = "prefilter"
        elif K.ninputs == 2 * n:
            structure = "two-dof"
        else:
            raise SimulationError(
                f"K has {K.ninputs} inputs; expected {n} (r, prefilter) or {2 * n} ([r; q], "
                "two-dof) for this robot."
            )
    expected = n if structure == "prefilter" else 2 * n
    if K.ninputs != expected:
        raise SimulationError(
            f"structure '{structure}' needs K with {expected} inputs "
            f"({'r' if structure == 'prefilter' else '[r; q]'}), got {K.ninputs}."
        )
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise SimulationError("K has non-finite entries in its state-space matrices.")
    nk = A.shape[0]
    if structure == "prefilter":
        B_r, B_q, D_r, D_q = B, np.zeros((nk, n)), D, np.zeros((n, n))
    else:
        B_r, B_q, D_r, D_q = B[:, :n], B[:, n:], D[:, :n], D[:, n:]
    return Compensator(structure, A, B_r, B_q, C, D_r, D_q)


def example_compensator(
    structure: Literal["prefilter", "two-dof"],
    n: int,
    *,
    kp: float = 1.0,
    ki: float = 2.0,
    fast_pole: float = 500.0,
    omega_m: float = 2.0,
    xi: float = 0.8,
) -> control.StateSpace:
    """A simple stabilizing compensator for tests, demos and benchmarks (not the H-infinity K).

    Per joint, ``u = r + kp (M r - q) + ki integral(M r - q)`` (two-dof: PI action on the
    model-following error, which removes the gravity offset) or ``u = r`` (prefilter), then a
    first-order roll-off ``y_r = fast_pole / (s + fast_pole) u`` [rad/s]. The fast pole makes the
    loop stiff for explicit schemes, as an H-infinity compensator usually is. Inputs ``[r; q]``
    (two-dof) or ``r``, output ``y_r``.
    """
    if structure not in ("prefilter", "two-dof"):
        raise SimulationError(f"structure must be 'prefilter' or 'two-dof', got '{structure}'.")
    p = float(fast_pole)
    wm2 = omega_m**2
    if structure == "prefilter":
        A1, Br1, Bq1, C1 = (np.array([[-p]]), np.array([[p]]), np.zeros((1, 1)), np.array([[1.0]]))
    else:
        # states: M's (x1, x2) with y_m = wm^2 x1, integrator xi, filter xf
        A1 = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-wm2, -2.0 * xi * omega_m, 0.0, 0.0],
                [wm2, 0.0, 0.0, 0.0],
                [p * kp * wm2, 0.0, p * ki, -p],
            ]
        )
        Br1 = np.array([[0.0], [1.0], [0.0], [p]])
        Bq1 = np.array([[0.0], [0.0], [-1.0], [-p * kp]])
        C1 = np.array([[0.0, 0.0, 0.0, 1.0]])
    k = A1.shape[0]
    A = np.kron(np.eye(n), A1)
    Br = np.kron(np.eye(n), Br1)
    Bq = np.kron(np.eye(n), Bq1)
    C = np.kron(np.eye(n), C1)
    B = Br if structure == "prefilter" else np.hstack([Br, Bq])
    D = np.zeros((n, B.shape[1]))
    inputs = [f"r{j + 1}" for j in range(n)]
    if structure == "two-dof":
        inputs += [f"q{j + 1}" for j in range(n)]
    del k
    return control.ss(A, B, C, D, inputs=inputs, outputs=[f"yr{j + 1}" for j in range(n)])


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Trajectories of every simulated vertex.

    Attributes
    ----------
    t
        ``(T,)`` output times [s].
    q, qd
        ``(V, T, n)`` joint positions [rad or m] and velocities [rad/s or m/s]; NaN after a
        vertex's divergence time.
    y_r
        ``(V, T, n)`` computed-torque reference (the compensator output; ``r`` without one).
    r
        ``(T, n)`` joint reference at the output times.
    params
        ``(V, P)`` parameter vectors; ``param_names`` their names.
    payload_mass
        ``(V,)`` payload mass [kg] of each vertex (to rebuild the robot, e.g. for animation).
    diverged, diverged_at
        ``(V,)`` whether each vertex diverged, and when [s] (NaN if it did not).
    structure
        ``"without"``, ``"prefilter"`` or ``"two-dof"``.
    method, dt
        Integrator and its step [s].
    n_steps, n_evaluations
        Integrator steps, and closed-loop right-hand-side evaluations per vertex (each one RNEA
        and one ABA).
    joint_names, joint_types, urdf
        The robot's joints (``"revolute"``, ``"continuous"``, ``"prismatic"``) and URDF path.
    timings
        Seconds: ``setup_s`` (including the step check), ``integrate_s`` (summed over chunks),
        ``pinocchio_s`` (inside the batched RNEA/ABA calls), ``total_s`` (wall clock).
    step_error_estimate
        Estimated error [rad or m] of the chosen step from the step check (NaN when ``dt`` was
        given or the check was skipped).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    y_r: FloatArray
    r: FloatArray
    params: FloatArray
    param_names: tuple[str, ...]
    payload_mass: FloatArray
    diverged: NDArray[np.bool_]
    diverged_at: FloatArray
    structure: Structure
    method: Method
    dt: float
    n_steps: int
    n_evaluations: int
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    urdf: str
    timings: dict[str, float] = field(default_factory=dict)
    step_error_estimate: float = math.nan

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``V``."""
        return int(self.q.shape[0])

    @property
    def n_diverged(self) -> int:
        """Number of diverged vertices."""
        return int(np.count_nonzero(self.diverged))


@dataclass(frozen=True)
class JointMetrics:
    """Tracking figures of one joint over the vertices (error = ``q - y_model``).

    Attributes
    ----------
    joint, unit
        Joint name and the unit of the figures (``"rad"`` or ``"m"``).
    worst_rms_error
        Largest RMS error over time among the vertices.
    max_spread
        Largest distance between vertices, ``max_t (max_i q_i - min_i q_i)``.
    final_offset
        Error at the final time of the vertex where it is largest in magnitude (signed); joint 3's
        gravity offset shows here.
    worst_vertex
        Index of the vertex with the worst RMS error.
    """

    joint: str
    unit: str
    worst_rms_error: float
    max_spread: float
    final_offset: float
    worst_vertex: int

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the ``summary.json`` ``per_joint[]`` entry)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrackingMetrics:
    """Per-joint tracking figures of one family (one structure) against ``M r``."""

    structure: Structure
    per_joint: tuple[JointMetrics, ...]
    vertices: int
    diverged_vertices: tuple[int, ...]
    diverged_at: tuple[float, ...]

    @property
    def diverged(self) -> int:
        """Number of diverged vertices (excluded from the figures)."""
        return len(self.diverged_vertices)

    def to_dict(self) -> dict[str, Any]:
        """The ``summary.json`` ``simulation.<structure>`` section."""
        return {
            "vertices": self.vertices,
            "diverged": self.diverged,
            "diverged_vertices": list(self.diverged_vertices),
            "diverged_at_s": list(self.diverged_at),
            "per_joint": [m.to_dict() for m in self.per_joint],
        }


@dataclass(frozen=True)
class Reduction:
    """How much a compensator reduces each figure: ``without / with`` per joint (> 1 is better)."""

    structure: Structure
    joints: tuple[str, ...]
    worst_rms_error: tuple[float, ...]
    max_spread: tuple[float, ...]
    final_offset: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (``simulation.<structure>.reduction``)."""
        return {
            "joints": list(self.joints),
            "worst_rms_error": list(self.worst_rms_error),
            "max_spread": list(self.max_spread),
            "final_offset": list(self.final_offset),
        }


@dataclass(frozen=True)
class AccuracyReport:
    """Deviation of the batched integrator from a tight ``solve_ivp`` reference.

    Attributes
    ----------
    vertices
        Indices (into the ``params`` given) of the vertices checked.
    max_error
        ``(len(vertices), n)`` largest ``|q_batched - q_reference|`` over time per joint
        [rad or m].
    tolerance
        The bound that was required.
    ok
        Whether every error is below ``tolerance``.
    """

    vertices: tuple[int, ...]
    max_error: FloatArray
    tolerance: float
    ok: bool


# ----------------------------------------------------------------------------------------------
# Batched integrator
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Problem:
    """Everything a chunk needs (picklable: robot without visuals, plain arrays)."""

    robot: Robot
    box: UncertaintyBox
    comp: Compensator
    lambda0: FloatArray
    lambda1: FloatArray
    x0: FloatArray
    ref_grid: FloatArray  # (sub * S + 1, n) reference at every 1/sub of a step
    sub: int
    startup_iterations: int
    blas_threads: int | None
    order: int
    startup_grading: int
    ref_start: tuple[FloatArray, ...]  # per start-up level, r at thirds of its steps on [0, 6 h_l]
    dt: float
    n_steps: int
    out_every: int
    method: Method
    divergence_bound: float
    num_threads: int
    fingerprint: FloatArray


def _fingerprint(robot: Robot) -> FloatArray:
    """RNEA of the nominal model at a fixed state: detects a robot that did not survive pickling."""
    model = robot.nominal_model
    n = model.nv
    k = np.arange(1, n + 1, dtype=float)
    return np.array(pin.rnea(model, model.createData(), 0.3 * k, -0.2 * k, 0.1 * k))


def _linear_part(
    comp: Compensator, l0: FloatArray, l1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``(L, B_f)`` of the nominal closed loop ``z' = L z + B_f r`` (plant = nominal model)."""
    n = l0.size
    nk = comp.order
    N = 2 * n + nk
    L = np.zeros((N, N))
    L[:n, n : 2 * n] = np.eye(n)
    L[n : 2 * n, :n] = np.diag(l0) @ (comp.D_q - np.eye(n))
    L[n : 2 * n, n : 2 * n] = -np.diag(l1)
    L[n : 2 * n, 2 * n :] = np.diag(l0) @ comp.C
    L[2 * n :, :n] = comp.B_q
    L[2 * n :, 2 * n :] = comp.A
    Bf = np.zeros((N, n))
    Bf[n : 2 * n] = np.diag(l0) @ comp.D_r
    Bf[2 * n :] = comp.B_r
    return L, Bf


def _phi_functions(hL: FloatArray, k_max: int = 3) -> list[FloatArray]:
    """``[exp(hL), phi_1(hL), ..., phi_kmax(hL)]`` from one exponential of an augmented matrix.

    ``exp([[hL, I, 0..], [0, 0, I, ..], ..., [0, ..., 0]])`` has ``phi_k(hL)`` in its first block
    row (Higham, Functions of Matrices, 2008, section 10.7.4); no division by ``hL``.
    """
    N = hL.shape[0]
    m = k_max + 1
    W = np.zeros((m * N, m * N))
    W[:N, :N] = hL
    for k in range(k_max):
        W[k * N : (k + 1) * N, (k + 1) * N : (k + 2) * N] = np.eye(N)
    E = scipy.linalg.expm(W)
    return [E[:N, k * N : (k + 1) * N] for k in range(m)]


def _phi_times(hL: FloatArray, B: FloatArray, k_max: int) -> list[FloatArray]:
    """``[exp(hL), phi_1(hL) B, ..., phi_kmax(hL) B]`` from the exponential of a smaller matrix.

    ``exp([[hL, B, 0, ..], [0, 0, I, ..], ..., [0, ..., 0]])`` (identity blocks of ``B``'s width
    ``m``) has these in its first block row; size ``N + k_max m`` instead of ``(k_max + 1) N``.
    """
    N, m = B.shape
    size = N + k_max * m
    W = np.zeros((size, size))
    W[:N, :N] = hL
    W[:N, N : N + m] = B
    for k in range(1, k_max):
        r0 = N + (k - 1) * m
        W[r0 : r0 + m, r0 + m : r0 + 2 * m] = np.eye(m)
    E = scipy.linalg.expm(W)
    return [E[:N, :N]] + [E[:N, N + k * m : N + (k + 1) * m] for k in range(k_max)]


def _lagrange_monomials(nodes: Sequence[float]) -> FloatArray:
    """``A[i, k]``: coefficient of ``theta^k`` in the Lagrange basis polynomial of ``nodes[i]``."""
    x = np.asarray(nodes, dtype=float)
    V = np.vander(x, increasing=True)  # V[j, k] = x_j^k
    out: FloatArray = np.linalg.inv(V).T
    return out


def _quadrature_weights(
    phis: Sequence[FloatArray], h: float, nodes: Sequence[float]
) -> list[FloatArray]:
    """``W_i = h sum_k k! phi_{k+1}(hL) A[i, k]``: ``int_0^1 exp((1-s) hL) l_i(s) ds * h``.

    With these, ``z(t + h) = exp(hL) z(t) + sum_i W_i N_i`` is exact when ``N`` is the polynomial
    interpolating the values ``N_i`` at times ``t + nodes[i] h``.
    """
    A = _lagrange_monomials(nodes)
    deg = A.shape[1]
    return [
        h * sum(math.factorial(k) * A[i, k] * phis[k + 1] for k in range(deg))
        for i in range(len(nodes))
    ]


def _frictions(robot: Robot, box: UncertaintyBox, params: FloatArray) -> FloatArray:
    """``(V, n)`` viscous friction of each vertex (what ``robot.plant(box, p).friction`` gives)."""
    out = np.tile(np.asarray(robot.friction_nominal, dtype=float), (params.shape[0], 1))
    for k, par in enumerate(box.parameters):
        if par.kind == "friction" and par.joint is not None:
            out[:, par.joint] = params[:, k]
    return out


class _Batch:
    """The closed loops of a batch of vertices, sorted by payload mass; owns its Pinocchio data."""

    def __init__(self, prob: _Problem, params: FloatArray) -> None:
        robot, box = prob.robot, prob.box
        self.prob = prob
        n = robot.n
        self.n = n
        V = params.shape[0]
        mass_idx = box.mass_index
        masses = params[:, mass_idx] if mass_idx is not None else np.zeros(V)
        self.order = np.argsort(masses, kind="stable")
        self.params = params[self.order]
        nominal = robot.plant(box)
        th = prob.num_threads
        self.pool_nom = pin.ModelPool(nominal.model, th)
        self.groups: list[tuple[int, int, pin.ModelPool]] = []
        frictions = np.empty((V, n))
        sorted_masses = masses[self.order]
        start = 0
        for i in range(V + 1):
            if i == V or (i > start and sorted_masses[i] != sorted_masses[start]):
                plant = robot.plant(box, self.params[start])
                self.groups.append((start, i, pin.ModelPool(plant.model, th)))
                start = i
        frictions[:] = _frictions(robot, box, self.params)
        # F_0 - F_i as (n, V) column-major, multiplied with qd^T in the torque.
        self.dF_T = np.asfortranarray((nominal.friction[None, :] - frictions).T)
        self.l0 = prob.lambda0
        self.l1 = prob.lambda1
        comp = prob.comp
        N = 2 * n + comp.order
        self.N = N
        # y_r = z @ Cz^T + D_r r
        Cz = np.zeros((n, N))
        Cz[:, :n] = comp.D_q
        Cz[:, 2 * n :] = comp.C
        self.CzT = np.ascontiguousarray(Cz.T)
        self.yr_ref = prob.ref_grid @ comp.D_r.T  # (sub S + 1, n)
        self.sub = prob.sub
        self.tau_T = np.zeros((n, V), order="F")
        self.qdd_T = np.zeros((n, V), order="F")
        self.V = V
        self.pin_time = 0.0
        L, Bf = _linear_part(comp, self.l0, self.l1)
        h = prob.dt
        R = prob.ref_grid
        S = prob.n_steps
        sl = slice(n, 2 * n)  # N(z) enters the qd rows only (plus the forcing B_f r)
        if prob.method == "etdab":
            # One level per step size: the start-up levels h / 2^k, ..., h / 2 (each covering
            # [0, 6 h_l] with the reference table of that level), then the main step h.
            self.levels: list[dict[str, Any]] = []
            for R_l in (*prob.ref_start, R):
                k = len(prob.ref_start) - len(self.levels)
                self.levels.append(self._ab_level(L, Bf, h / 2.0**k, R_l, comp.D_r, sl))
            main = self.levels[-1]
            self.ET, self.W_ab, self.Fstep = main["ET"], main["W_ab"], main["F"]
        elif prob.method == "etdrk4":
            E, p1, p2, p3 = _phi_functions(h * L)
            E2, q1, _, _ = _phi_functions(0.5 * h * L)
            Q2 = 0.5 * h * q1
            f1 = h * (p1 - 3.0 * p2 + 4.0 * p3)
            f2 = h * (2.0 * p2 - 4.0 * p3)
            f3 = h * (4.0 * p3 - p2)
            self.ET = np.ascontiguousarray(E.T)
            self.E2T = np.ascontiguousarray(E2.T)
            self.Q2PT = np.ascontiguousarray(Q2[:, sl].T)
            self.FPT = np.ascontiguousarray(np.hstack([f1[:, sl], f2[:, sl], f3[:, sl]]).T)
            FQ = R @ (Q2 @ Bf).T  # (2S+1, N)
            self.FQ = FQ
            self.FQc = 2.0 * FQ[1::2] - FQ[0:-1:2]  # forcing of stage c, per step
            self.Fstep = (
                R[0:-1:2] @ (f1 @ Bf).T + 2.0 * R[1::2] @ (f2 @ Bf).T + R[2::2] @ (f3 @ Bf).T
            )
        else:
            self.LT = np.ascontiguousarray(L.T)
            self.FL = R @ Bf.T  # (2S+1, N)
        assert self.yr_ref.shape[0] == self.sub * S + 1

    def _ab_level(
        self,
        L: FloatArray,
        Bf: FloatArray,
        h: float,
        R: FloatArray,
        D_r: FloatArray,
        sl: slice,
    ) -> dict[str, Any]:
        """Matrices of the exponential Adams method at step ``h`` with reference table ``R``.

        ``R`` holds ``r`` at every third of a step from ``t = 0``. ``W_ab``: history weights for
        ``g`` at ``t_n, t_n - h, t_n - 2h, t_n - 3h``; ``W_start[m]``: collocation weights of the
        start-up block (nodes ``0..3`` seen from step ``m``); ``F[i]``: exact response of the linear
        part over step ``i`` to the cubic interpolating ``r`` at thirds of the step.
        """
        p = self.prob.order
        n = Bf.shape[1]
        # phi_k(hL) applied to [P, B_f] only (P selects the qd rows that g enters)
        Pq = np.zeros((L.shape[0], n))
        Pq[sl] = np.eye(n)
        phis = _phi_times(h * L, np.hstack([Pq, Bf]), max(p, 4))
        S = (R.shape[0] - 1) // 3
        Wr = _quadrature_weights(phis, h, [0, 1 / 3, 2 / 3, 1])
        F = sum(R[i : i + 3 * S : 3] @ Wr[i][:, n:].T for i in range(4))
        sl = slice(0, n)
        return {
            "ET": np.ascontiguousarray(phis[0].T),
            "W_ab": self._stack(_quadrature_weights(phis, h, [-i for i in range(p)]), sl),
            "W_start": [
                self._stack(_quadrature_weights(phis, h, [i - m for i in range(p)]), sl)
                for m in range(p - 1)
            ],
            "F": F,
            "yr": R[::3] @ D_r.T,
        }

    @staticmethod
    def _stack(weights: Sequence[FloatArray], sl: slice) -> FloatArray:
        """``[W_0[:, sl], W_1[:, sl], ...]^T`` so that ``hstack(g_i) @ it = sum_i W_i P g_i``."""
        return np.ascontiguousarray(np.hstack([w[:, sl] for w in weights]).T)

    def g(self, z: FloatArray, k: int) -> FloatArray:
        """Model mismatch ``ABA_i(q, qd, tau - F_i qd) - v`` at reference index ``k``, ``(V, n)``."""
        return self.g_at(z, self.yr_ref[k])

    def g_at(self, z: FloatArray, yr0: FloatArray) -> FloatArray:
        """Model mismatch with the reference's share of ``y_r`` given (``D_r r``, ``(n,)``)."""
        n = self.n
        q = z[:, :n]
        qd = z[:, n : 2 * n]
        yr = z @ self.CzT + yr0
        v = self.l0 * (yr - q) - self.l1 * qd
        qT = np.asfortranarray(q.T)
        qdT = np.asfortranarray(qd.T)
        vT = np.asfortranarray(v.T)
        th = self.prob.num_threads
        t0 = time.perf_counter()
        pin.rneaInParallel(th, self.pool_nom, qT, qdT, vT, self.tau_T)
        tau = self.tau_T
        tau += self.dF_T * qdT
        for a, b, pool in self.groups:
            pin.abaInParallel(th, pool, qT[:, a:b], qdT[:, a:b], tau[:, a:b], self.qdd_T[:, a:b])
        self.pin_time += time.perf_counter() - t0
        return self.qdd_T.T - v

    def step_etd(self, z: FloatArray, j: int) -> FloatArray:
        """One ETDRK4 step from step index ``j``."""
        k = 2 * j
        gu = self.g(z, k)
        Eu = z @ self.E2T
        a = Eu + gu @ self.Q2PT + self.FQ[k]
        ga = self.g(a, k + 1)
        b = Eu + ga @ self.Q2PT + self.FQ[k + 1]
        gb = self.g(b, k + 1)
        c = a @ self.E2T + (2.0 * gb - gu) @ self.Q2PT + self.FQc[j]
        gc = self.g(c, k + 2)
        out: FloatArray = z @ self.ET + np.hstack([gu, ga + gb, gc]) @ self.FPT + self.Fstep[j]
        return out

    def start_ab(self, z0: FloatArray) -> tuple[list[FloatArray], list[FloatArray]]:
        """Graded start of the Adams method.

        On the finest level, exponential collocation on ``[0, 3 h_0]``: ``g`` is interpolated by
        the cubic through its values at ``0, h_0, 2 h_0, 3 h_0`` and the three states are found
        by a fixed number of fixed-point (Picard) iterations (a count, not a convergence test, so
        that a vertex's result does not depend on the other vertices of its batch). Each level
        then takes Adams steps up to ``c h_l`` (``c = startup_grading``) and hands every other
        point to the next level (``h_{l+1} = 2 h_l``), so that the step never exceeds ``t / (c/2)``
        during the start: fast transients of the compensator at ``t = 0`` are resolved at a cost
        of about ``c / 2`` evaluations per level.

        Returns ``z`` at main steps ``1..J`` and ``g`` at main steps ``J, J-1, J-2, J-3``, with
        ``J = c / 2`` (``J = 3`` without start-up levels).
        """
        c = self.prob.startup_grading
        p = self.prob.order
        lev = self.levels[0]
        g0 = self.g_at(z0, lev["yr"][0])
        gs = [g0] * p
        zs = [z0] * p
        for _ in range(self.prob.startup_iterations):
            hist = np.hstack(gs)
            zs = [z0]
            for m in range(p - 1):
                zs.append(zs[m] @ lev["ET"] + hist @ lev["W_start"][m] + lev["F"][m])
            gs = [g0] + [self.g_at(zs[m], lev["yr"][m]) for m in range(1, p)]
        for lev in self.levels[:-1]:
            # points 0..len-1 of this level are known; advance to point c
            for i in range(len(zs) - 1, c):
                hist = np.hstack(gs[i - p + 1 : i + 1][::-1])
                zs.append(zs[i] @ lev["ET"] + hist @ lev["W_ab"] + lev["F"][i])
                gs.append(self.g_at(zs[i + 1], lev["yr"][i + 1]))
            zs, gs = zs[::2], gs[::2]
        J = len(zs) - 1
        return zs[1:], gs[J - p + 1 : J + 1][::-1]

    def step_ab(self, z: FloatArray, j: int, hist: FloatArray) -> FloatArray:
        """One exponential Adams-Bashforth step from step ``j`` (``hist = [g_j .. g_j-3]``)."""
        out: FloatArray = z @ self.ET + hist @ self.W_ab + self.Fstep[j]
        return out

    def f(self, z: FloatArray, k: int) -> FloatArray:
        """Full right-hand side ``L z + B_f r + [0; g; 0]`` at half-step index ``k``."""
        dz = z @ self.LT + self.FL[k]
        dz[:, self.n : 2 * self.n] += self.g(z, k)
        return dz

    def step_rk4(self, z: FloatArray, j: int) -> FloatArray:
        """One classical RK4 step from step index ``j``."""
        h = self.prob.dt
        k = 2 * j
        k1 = self.f(z, k)
        k2 = self.f(z + 0.5 * h * k1, k + 1)
        k3 = self.f(z + 0.5 * h * k2, k + 1)
        k4 = self.f(z + h * k3, k + 2)
        out: FloatArray = z + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        return out

    def output_yr(self, z: FloatArray, k: int) -> FloatArray:
        out: FloatArray = z @ self.CzT + self.yr_ref[k]
        return out


@dataclass(frozen=True)
class _ChunkOut:
    q: FloatArray
    qd: FloatArray
    y_r: FloatArray
    diverged_at: FloatArray
    integrate_s: float
    pinocchio_s: float


_BLAS_SET = (
    "scipy_openblas_set_num_threads64_",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)
_BLAS_GET = (
    "scipy_openblas_get_num_threads64_",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)


@contextlib.contextmanager
def _blas_threads(count: int | None) -> Iterator[None]:
    """Limit the loaded OpenBLAS libraries to ``count`` threads inside the block (Linux).

    The integrator's matrix products are small ((V, N) x (N, N) with N a few tens); a
    multithreaded BLAS gains nothing on them and its spinning threads take the cores from
    Pinocchio (measured: 3.6x slower at 3125 vertices on 2 cores). This calls OpenBLAS's own
    ``openblas_set_num_threads`` (what ``threadpoolctl`` does) and restores the previous count.
    A no-op when ``count`` is None or no OpenBLAS is found.
    """
    restore: list[tuple[Any, int]] = []
    if count is not None:
        try:
            with open("/proc/self/maps") as fh:
                paths = {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and "/" in ln}
        except OSError:
            paths = set()
        for path in sorted(paths):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            setter = next((getattr(lib, nm) for nm in _BLAS_SET if hasattr(lib, nm)), None)
            getter = next((getattr(lib, nm) for nm in _BLAS_GET if hasattr(lib, nm)), None)
            if setter is None or getter is None:
                continue
            restore.append((setter, int(getter())))
            setter(int(count))
    try:
        yield
    finally:
        for setter, previous in restore:
            setter(previous)


def _run_chunk(
    prob: _Problem, params: FloatArray, progress: bool = False, pad: bool = True
) -> _ChunkOut:
    """Integrate one batch of vertices (top-level so that executors can pickle it)."""
    with _blas_threads(prob.blas_threads):
        return _run_chunk_inner(prob, params, progress, pad)


def _run_chunk_inner(prob: _Problem, params: FloatArray, progress: bool, pad: bool) -> _ChunkOut:
    t_start = time.perf_counter()
    if not np.array_equal(_fingerprint(prob.robot), prob.fingerprint):
        raise SimulationError(
            "the robot model changed on its way to the worker (its dynamics differ from the "
            "parent's); run without an executor or use a pickle-exact transport."
        )
    # Pad the batch to a multiple of _ROW_BLOCK rows (copies of the last vertex): BLAS kernels
    # treat left-over rows (and single rows, via gemv) with other summation orders, so without
    # padding a vertex's last bits would depend on the size of the chunk it is simulated in.
    V_real = params.shape[0]
    n_pad = (-V_real) % _ROW_BLOCK if pad else 0
    padded = np.concatenate([params, np.repeat(params[-1:], n_pad, axis=0)]) if n_pad else params
    batch = _Batch(prob, padded)
    n, V, N = batch.n, batch.V, batch.N
    S, every = prob.n_steps, prob.out_every
    T = S // every + 1
    z0 = np.zeros(N)
    z0[: 2 * n] = prob.x0
    z = np.tile(z0, (V, 1))
    Q = np.full((V, T, n), np.nan)
    QD = np.full((V, T, n), np.nan)
    YR = np.full((V, T, n), np.nan)
    div_at = np.full(V, np.nan)
    alive = np.ones(V, dtype=bool)
    Q[:, 0], QD[:, 0], YR[:, 0] = z[:, :n], z[:, n : 2 * n], batch.output_yr(z, 0)
    bound = prob.divergence_bound
    sub = prob.sub
    iterator: Any = range(S)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc=f"simulate {prob.comp.structure}", unit="step")
    ab = prob.method == "etdab"
    start: list[FloatArray] = []
    hist: list[FloatArray] = []
    with np.errstate(over="ignore", invalid="ignore"):
        if ab:
            start, hist = batch.start_ab(z)
        for j in iterator:
            if not ab:
                z = batch.step_etd(z, j) if prob.method == "etdrk4" else batch.step_rk4(z, j)
            elif j < len(start):
                z = start[j]
            else:
                if j > len(start):
                    hist = [batch.g(z, sub * j), *hist[:-1]]
                z = batch.step_ab(z, j, np.hstack(hist))
            bad = ~np.isfinite(z).all(axis=1) | (np.abs(z[:, : 2 * n]) > bound).any(axis=1)
            bad &= alive
            if bad.any():
                div_at[bad] = (j + 1) * prob.dt
                alive &= ~bad
            if (~alive).any():
                z[~alive] = z0  # keep the batch finite; these rows are ignored from now on
                for hst in hist:
                    hst[~alive] = 0.0
            if (j + 1) % every == 0:
                i = (j + 1) // every
                Q[alive, i] = z[alive, :n]
                QD[alive, i] = z[alive, n : 2 * n]
                YR[alive, i] = batch.output_yr(z, sub * (j + 1))[alive]
    inv = np.empty(V, dtype=int)
    inv[batch.order] = np.arange(V)
    inv = inv[:V_real]
    return _ChunkOut(
        q=Q[inv],
        qd=QD[inv],
        y_r=YR[inv],
        diverged_at=div_at[inv],
        integrate_s=time.perf_counter() - t_start,
        pinocchio_s=batch.pin_time,
    )


# ----------------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------------


def _robot_loop_poles(
    robot: Robot, box: UncertaintyBox, params: FloatArray, gains: TrackingGains
) -> tuple[FloatArray, FloatArray]:
    """Per vertex: largest pole modulus [rad/s] and largest real part [1/s] of the linearized
    robot loop (``y_r -> q``, true plant + nominal computed torque) at ``q = 0``.

    Batched: the Jacobians are computed once per distinct payload mass; a vertex's friction
    enters ``A22`` as ``-M_i^-1 (F_i - F_ref)``.
    """
    n = robot.n
    nominal = robot.plant(box)
    mass_idx = box.mass_index
    masses = params[:, mass_idx] if mass_idx is not None else np.zeros(len(params))
    q0 = np.zeros(n)
    modulus = np.empty(len(params))
    real = np.empty(len(params))
    fr_all = _frictions(robot, box, params)
    for m in np.unique(masses):
        idx = np.flatnonzero(masses == m)
        ref = robot.plant(box, params[idx[0]])
        A, _ = closed_loop_jacobians(ref, nominal.model, nominal.friction, gains, q0)
        data = ref.model.createData()
        Minv = np.array(pin.computeMinverse(ref.model, data, q0))
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        dF = fr_all[idx] - ref.friction[None, :]
        Ab = np.repeat(A[None], len(idx), axis=0)
        Ab[:, n:, n:] -= Minv[None] * dF[:, None, :]
        poles = np.linalg.eigvals(Ab)
        modulus[idx] = np.abs(poles).max(axis=1)
        real[idx] = poles.real.max(axis=1)
    return modulus, real


def _pilot_vertices(
    box: UncertaintyBox, params: FloatArray, modulus: FloatArray, real: FloatArray
) -> list[int]:
    """Vertices for the step check: fastest and least damped robot loop, the two extreme corners."""
    width = np.where(box.high > box.low, box.high - box.low, 1.0)
    dev = ((params - box.nominal) / width).sum(axis=1)
    cand = [int(np.argmax(modulus)), int(np.argmax(real)), int(np.argmin(dev)), int(np.argmax(dev))]
    return sorted(set(cand))


def _check_reference(
    reference: Reference | None, n: int, times: NDArray[np.floating[Any]]
) -> tuple[Reference, FloatArray]:
    ref: Reference = SineReference() if reference is None else reference
    if not callable(ref):
        raise SimulationError("reference must be a callable r(t) -> array of n positions.")
    try:
        R = np.array([np.broadcast_to(np.asarray(ref(float(t)), dtype=float), (n,)) for t in times])
    except (ValueError, TypeError) as exc:
        raise SimulationError(
            f"reference r(t) must return a scalar or {n} joint positions: {exc}."
        ) from exc
    if not np.all(np.isfinite(R)):
        k = int(np.flatnonzero(~np.isfinite(R).all(axis=1))[0])
        raise SimulationError(
            f"reference r(t) is not finite at t = {times[k]:.6g} s ({R[k].tolist()}); give a "
            "finite reference over the whole horizon."
        )
    return ref, R


def _resolve_steps(
    horizon: float,
    output_dt: float,
    dt: float | None,
    omega: float,
    step_factor: float,
    max_dt: float,
) -> tuple[float, int, int]:
    """``(dt, n_steps, out_every)``: ``dt`` divides the output interval, which divides the horizon."""
    n_out = max(1, math.ceil(horizon / output_dt - 1e-9))
    out_dt = horizon / n_out
    dt_max = dt if dt is not None else min(max_dt, step_factor / max(omega, 1e-12))
    every = max(1, math.ceil(out_dt / dt_max - 1e-9))
    return out_dt / every, n_out * every, every


def simulate_grid(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    *,
    K: control.StateSpace | control.TransferFunction | None = None,
    structure: Structure | None = None,
    gains: TrackingGains | None = None,
    x0: Sequence[float] | None = None,
    horizon: float = 20.0,
    reference: Reference | None = None,
    dt: float | None = None,
    output_dt: float = 0.02,
    method: Method = "etdab",
    step_factor: float = 0.07,
    max_dt: float = 0.02,
    divergence_bound: float = 1e3,
    step_tolerance: float | None = 3e-7,
    step_check_horizon: float | None = 5.0,
    max_halvings: int = 6,
    order: int = 6,
    startup_iterations: int = 12,
    startup_levels: int | None = None,
    startup_grading: int = 24,
    startup_resolution: float = 0.1,
    executor: Executor | None = None,
    chunk_size: int | None = None,
    num_threads: int | None = None,
    blas_threads: int | None = 1,
    progress: bool = False,
) -> SimulationResult:
    """Simulate the nonlinear closed loop at every parameter vector, batched.

    Parameters
    ----------
    robot, box
        The arm and the uncertainty box that names the parameters.
    params
        ``(V, P)`` parameter vectors (e.g. ``box.grid(3)``).
    K
        Compensator (``control.StateSpace``, continuous time) with output ``y_r`` and input
        ``[r; q]`` (two-dof) or ``r`` (prefilter); ``None`` simulates computed torque alone
        (``y_r = r``). Starts at zero state.
    structure
        ``"without"``, ``"prefilter"`` or ``"two-dof"``; inferred from ``K`` when omitted.
    gains
        Tracking gains of ``v = lambda0 (y_r - q) - lambda1 qd`` (default :meth:`TrackingGains.uniform`).
    x0
        Initial state ``[q(0); qd(0)]`` (length ``2 n``; default: at rest at ``q = 0``).
    horizon
        Simulated time [s], > 0.
    reference
        ``r(t)`` returning ``n`` joint positions (or a scalar for all); default
        ``SineReference()`` = ``sin(t)`` on every joint. Evaluated once per half step, in this
        process (so it need not pickle).
    dt
        Integrator step [s]; default from ``step_factor`` (see the module docstring). Rounded down
        so that it divides the output interval.
    output_dt
        Output sampling interval [s]; rounded so that it divides ``horizon``.
    method
        ``"etdab"`` (exponential Adams-Bashforth of order ``order``, the default; compensator
        and nominal loop exact, one evaluation per step), ``"etdrk4"`` (Cox-Matthews
        exponential RK4, four evaluations per step) or ``"rk4"`` (classical, on the full state).
    step_factor
        ``dt = step_factor / omega_max`` [rad] with ``omega_max`` the fastest robot-loop pole.
    max_dt
        Upper bound of the automatic step [s].
    divergence_bound
        A vertex with ``|q|`` or ``|qd|`` above this [rad, m, rad/s, m/s], or a non-finite
        state, is marked diverged.
    step_tolerance
        Step check of the automatic step (``etdab`` only; ``None`` skips it): the fastest and
        least damped robot-loop vertices and the two extreme corners are first simulated at
        ``dt`` and ``dt / 2``; while the largest difference [rad or m] (an estimate of the error
        at ``dt``) exceeds this, ``dt`` is halved. The estimate is ``step_error_estimate``.
    step_check_horizon
        Length [s] of the step check's runs (default 5 s: the start, where a compensator's
        transients make the error; ``None``: the whole horizon, which costs about two thirds of
        a run of 16 vertices more).
    max_halvings
        At most this many halvings in the step check.
    order
        Order of the exponential Adams method (2..10; 6 by default, 8 is unstable at 20 ms).
    startup_iterations
        Fixed-point iterations of the start-up collocation block.
    startup_levels
        Number of step halvings for the start (default: enough that the finest step times the
        spectral radius of the linear part is at most ``startup_resolution``).
    startup_grading
        Steps per start-up level (even, >= 8 and >= 2 (order - 1)); the step is doubled each
        time ``startup_grading / 2`` steps have been taken at it.
    startup_resolution
        See ``startup_levels``.
    executor
        Optional ``concurrent.futures``-like executor (``submit``); the vertices are split into
        chunks of ``chunk_size`` and integrated by its workers. Results are identical to the
        single-process run.
    chunk_size
        Vertices per chunk with an executor (default: ``ceil(V / cpu_count)``).
    num_threads
        OpenMP threads of the Pinocchio batch calls (default 1: on a shared machine two threads
        were up to 13x slower than one, measured; scale out with ``executor`` instead).
    blas_threads
        OpenBLAS threads during the integration (default 1, see ``_blas_threads``); ``None``
        leaves BLAS alone. Results do not depend on it.
    progress
        Show a tqdm progress bar (single-process run only).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        Bad sizes (initial state, parameters, compensator), horizon or steps <= 0, non-finite
        reference or initial state.
    DivergenceError
        Every vertex diverged.
    """
    t_start = time.perf_counter()
    n = robot.n
    robot.check_box(box)
    comp = coerce_compensator(K, n, structure)
    gains_ = TrackingGains.coerce(gains, n)
    P = np.atleast_2d(np.asarray(params, dtype=float))
    if P.ndim != 2 or P.shape[1] != len(box) or P.shape[0] == 0:
        raise SimulationError(
            f"params must have shape (V, {len(box)}) with V >= 1 for parameters {box.names}, "
            f"got {np.shape(params)}."
        )
    for p in P:
        box.validate_vector(p)
    x0_ = np.zeros(2 * n) if x0 is None else np.asarray(x0, dtype=float).reshape(-1)
    if x0_.shape != (2 * n,):
        raise SimulationError(
            f"initial state x0 has {x0_.size} entries; it must be [q(0); qd(0)] with 2 n = "
            f"{2 * n} entries for this robot."
        )
    if not np.all(np.isfinite(x0_)):
        raise SimulationError(f"initial state x0 = {x0_.tolist()} has non-finite entries.")
    for name, val in (("horizon", horizon), ("output_dt", output_dt), ("max_dt", max_dt)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise SimulationError(f"{name} must be a finite number > 0 [s], got {val}.")
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise SimulationError(f"dt must be a finite number > 0 [s], got {dt}.")
    if not (math.isfinite(step_factor) and step_factor > 0):
        raise SimulationError(f"step_factor must be > 0, got {step_factor}.")
    if not divergence_bound > 0:
        raise SimulationError(f"divergence_bound must be > 0, got {divergence_bound}.")
    if method not in ("etdab", "etdrk4", "rk4"):
        raise SimulationError(f"unknown method '{method}'; use 'etdab', 'etdrk4' or 'rk4'.")
    if not (isinstance(order, int) and 2 <= order <= 10):
        raise SimulationError(
            f"order of the Adams method must be an integer in [2, 10], got {order}."
        )
    if startup_iterations < 1:
        raise SimulationError(f"startup_iterations must be >= 1, got {startup_iterations}.")

    modulus, real = _robot_loop_poles(robot, box, P, gains_)
    omega = float(modulus.max())
    if isinstance(reference, SineReference) or reference is None:
        omega = max(omega, abs(SineReference().omega if reference is None else reference.omega))
    L, _ = _linear_part(comp, gains_.lambda0, gains_.lambda1)
    rho = float(np.abs(np.linalg.eigvals(L)).max())
    if method == "rk4" and dt is None:
        max_dt = min(max_dt, 0.5 * _RK4_STABILITY / max(rho, 1e-12))
    send = dataclasses.replace(robot, visual_model=None) if executor is not None else robot
    threads = 1 if num_threads is None else num_threads
    fingerprint = _fingerprint(robot)

    def build(dt_request: float | None, span: float = float(horizon)) -> tuple[_Problem, int]:
        dt_, n_steps, every = _resolve_steps(
            float(horizon), output_dt, dt_request, omega, step_factor, max_dt
        )
        if span < horizon:  # the step check's shorter run, on the same step grid
            n_steps = max(every, math.ceil(span / dt_ / every - 1e-9) * every)
        sub = 3 if method == "etdab" else 2
        ref_times = np.arange(sub * n_steps + 1) * (dt_ / sub)
        _, R = _check_reference(reference, n, ref_times)
        if method == "etdab":
            if startup_levels is None:
                ratio = dt_ * rho / startup_resolution
                levels = max(0, math.ceil(math.log2(ratio))) if ratio > 1 else 0
            else:
                levels = int(startup_levels)
            if not 0 <= levels <= 60:
                raise SimulationError(f"startup_levels must be in [0, 60], got {levels}.")
            c = int(startup_grading)
            if c < 8 or c % 2:
                raise SimulationError(f"startup_grading must be an even integer >= 8, got {c}.")
            ref_start = tuple(
                _check_reference(
                    reference, n, np.arange(3 * c + 1) * (dt_ / 2.0 ** (levels - lev) / 3.0)
                )[1]
                for lev in range(levels)
            )
            if c // 2 < order - 1:
                raise SimulationError(
                    f"startup_grading must be >= 2 (order - 1) = {2 * order - 2}."
                )
            J = c // 2 if levels else order - 1
            if n_steps <= J:
                raise SimulationError(
                    f"the Adams method's start needs more than {J} steps, got {n_steps}; lower dt or "
                    "use method='etdrk4'."
                )
            n_evals = 1 + (order - 1) * startup_iterations + (n_steps - J - 1)
            if levels:
                n_evals += (c - order + 1) + (levels - 1) * (c // 2)
        else:
            ref_start = ()
            n_evals = 4 * n_steps

        prob = _Problem(
            robot=send,
            box=box,
            comp=comp,
            lambda0=gains_.lambda0,
            lambda1=gains_.lambda1,
            x0=x0_,
            ref_grid=R,
            sub=sub,
            startup_iterations=int(startup_iterations),
            blas_threads=blas_threads,
            order=int(order),
            startup_grading=int(startup_grading),
            ref_start=ref_start,
            dt=dt_,
            n_steps=n_steps,
            out_every=every,
            method=method,
            divergence_bound=float(divergence_bound),
            num_threads=max(1, int(threads)),
            fingerprint=fingerprint,
        )
        return prob, n_evals

    prob, n_evals = build(dt)
    t_check = time.perf_counter()
    step_estimate = math.nan
    if dt is None and method == "etdab" and step_tolerance is not None:
        # Step check: on a few extreme vertices, compare the run at dt with one at dt / 2 (the
        # difference estimates dt's error, order 6: err(dt) ~ 64/63 * difference); halve until
        # it is below step_tolerance.
        pilot = P[_pilot_vertices(box, P, modulus, real)]
        span = float(horizon) if step_check_horizon is None else min(horizon, step_check_horizon)
        coarse = _run_chunk(build(prob.dt, span)[0], pilot, pad=False)
        for _ in range(max_halvings):
            fine = _run_chunk(build(prob.dt / 2.0, span)[0], pilot, pad=False)
            both = np.isfinite(coarse.diverged_at) & np.isfinite(fine.diverged_at)
            one = np.isfinite(coarse.diverged_at) ^ np.isfinite(fine.diverged_at)
            if one.any():
                step_estimate = math.inf
            else:
                keep = ~both
                diff = np.abs(coarse.q[keep] - fine.q[keep])
                step_estimate = float(np.nanmax(diff)) if diff.size else 0.0
            if step_estimate <= step_tolerance:
                break
            prob, n_evals = build(prob.dt / 2.0)
            coarse = fine
    t_check = time.perf_counter() - t_check
    t_setup = time.perf_counter()
    V = P.shape[0]
    if executor is None:
        outs = [_run_chunk(prob, P, progress)]
    else:
        size = chunk_size or max(1, math.ceil(V / (os.cpu_count() or 1)))
        if size < 1:
            raise SimulationError(f"chunk_size must be >= 1, got {chunk_size}.")
        futures = [executor.submit(_run_chunk, prob, P[i : i + size]) for i in range(0, V, size)]
        outs = [fut.result() for fut in futures]
    q = np.concatenate([o.q for o in outs])
    div_at = np.concatenate([o.diverged_at for o in outs])
    diverged = np.isfinite(div_at)
    if diverged.all():
        raise DivergenceError(
            f"every one of the {V} vertices diverged (first at t = {np.nanmin(div_at):.4g} s); "
            "check the gains, the compensator's stability and the divergence_bound."
        )
    mass_idx = box.mass_index
    if mass_idx is not None:
        payload_mass = P[:, mass_idx].copy()
    else:
        nominal_mass = robot.payload.mass_nominal if robot.payload is not None else math.nan
        payload_mass = np.full(V, nominal_mass)
    every = prob.out_every
    t_out: FloatArray = np.arange(prob.n_steps // every + 1, dtype=float) * (every * prob.dt)
    t_end = time.perf_counter()
    return SimulationResult(
        t=t_out,
        q=q,
        qd=np.concatenate([o.qd for o in outs]),
        y_r=np.concatenate([o.y_r for o in outs]),
        r=prob.ref_grid[:: prob.sub * every].copy(),
        params=P.copy(),
        param_names=box.names,
        payload_mass=payload_mass,
        diverged=diverged,
        diverged_at=div_at,
        structure=comp.structure,
        method=method,
        dt=prob.dt,
        n_steps=prob.n_steps,
        n_evaluations=n_evals,
        joint_names=robot.joint_names,
        joint_types=tuple(j.type for j in robot.joints),
        urdf=str(robot.urdf_path),
        timings={
            "setup_s": t_setup - t_start,
            "step_check_s": t_check,
            "integrate_s": float(sum(o.integrate_s for o in outs)),
            "pinocchio_s": float(sum(o.pinocchio_s for o in outs)),
            "total_s": t_end - t_start,
        },
        step_error_estimate=step_estimate,
    )


def simulate_reference(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    t_eval: ArrayLike,
    *,
    K: control.StateSpace | control.TransferFunction | None = None,
    structure: Structure | None = None,
    gains: TrackingGains | None = None,
    x0: Sequence[float] | None = None,
    reference: Reference | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    solver: str = "DOP853",
) -> tuple[FloatArray, FloatArray]:
    """Reference solution: one ``scipy.integrate.solve_ivp`` per vertex, Python right-hand side.

    Slow by design (per-vertex loop, one ``pin.rnea`` and one ``pin.aba`` call per evaluation);
    used to check :func:`simulate_grid` and as the naive baseline of the benchmark.

    Parameters
    ----------
    t_eval
        Output times [s], starting at 0.
    rtol, atol, solver
        ``solve_ivp`` tolerances and method.

    Returns
    -------
    q, n_evaluations
        ``(V, T, n)`` joint positions and ``(V,)`` right-hand-side evaluation counts.
    """
    n = robot.n
    comp = coerce_compensator(K, n, structure)
    gains_ = TrackingGains.coerce(gains, n)
    ref: Reference = SineReference() if reference is None else reference
    t = np.asarray(t_eval, dtype=float)
    P = np.atleast_2d(np.asarray(params, dtype=float))
    nominal = robot.plant(box)
    data_nom = nominal.model.createData()
    l0, l1, F0 = gains_.lambda0, gains_.lambda1, nominal.friction
    out = np.empty((P.shape[0], t.size, n))
    nfev = np.zeros(P.shape[0], dtype=int)
    for i, p in enumerate(P):
        plant: Plant = robot.plant(box, p)
        data = plant.model.createData()

        def rhs(
            time_s: float, z: FloatArray, plant: Plant = plant, data: pin.Data = data
        ) -> FloatArray:
            q, qd, xk = z[:n], z[n : 2 * n], z[2 * n :]
            r = np.broadcast_to(np.asarray(ref(time_s), dtype=float), (n,))
            yr = comp.C @ xk + comp.D_r @ r + comp.D_q @ q
            v = l0 * (yr - q) - l1 * qd
            tau = np.asarray(pin.rnea(nominal.model, data_nom, q, qd, v)) + F0 * qd
            qdd = plant.forward_dynamics(q, qd, tau, data)
            dxk = comp.A @ xk + comp.B_r @ r + comp.B_q @ q
            return np.concatenate([qd, qdd, dxk])

        x0_ = np.zeros(2 * n) if x0 is None else np.asarray(x0, dtype=float)
        z0 = np.concatenate([x0_, np.zeros(comp.order)])
        sol = scipy.integrate.solve_ivp(
            rhs, (float(t[0]), float(t[-1])), z0, method=solver, t_eval=t, rtol=rtol, atol=atol
        )
        if not sol.success:
            raise SimulationError(f"reference solve_ivp failed at vertex {i}: {sol.message}")
        out[i] = sol.y[:n].T
        nfev[i] = sol.nfev
    return out, nfev


def check_accuracy(
    result: SimulationResult,
    robot: Robot,
    box: UncertaintyBox,
    vertices: Sequence[int],
    *,
    K: control.StateSpace | control.TransferFunction | None = None,
    gains: TrackingGains | None = None,
    x0: Sequence[float] | None = None,
    reference: Reference | None = None,
    tolerance: float = 1e-6,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> AccuracyReport:
    """Compare some vertices of a batched result with :func:`simulate_reference`.

    Pass the same ``K``, ``gains``, ``x0`` and ``reference`` as to :func:`simulate_grid`.
    ``tolerance`` [rad or m] is the bound on ``|q - q_reference|`` over time.
    """
    idx = tuple(int(i) for i in vertices)
    q_ref, _ = simulate_reference(
        robot,
        box,
        result.params[list(idx)],
        result.t,
        K=K,
        structure=None if K is None else result.structure,
        gains=gains,
        x0=x0,
        reference=reference,
        rtol=rtol,
        atol=atol,
    )
    err = np.abs(result.q[list(idx)] - q_ref).max(axis=1)
    return AccuracyReport(idx, err, tolerance, bool(np.all(err <= tolerance)))


def _coeff_ss(num: Sequence[float], den: Sequence[float]) -> control.StateSpace:
    return control.ss(control.tf(list(num), list(den)))


def reference_model_response(
    t: ArrayLike,
    n: int,
    *,
    reference: Reference | None = None,
    M: control.StateSpace | control.TransferFunction | Sequence[Any] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-14,
) -> tuple[FloatArray, FloatArray]:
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
    r, y_model
        ``(T, n)`` each.
    """
    times = np.asarray(t, dtype=float)
    if times.ndim != 1 or times.size < 1 or not np.all(np.isfinite(times)):
        raise SimulationError("t must be a 1-D array of finite times [s].")
    ref, R = _check_reference(reference, n, times)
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
                parts.append(_coeff_ss(num, den))
        sys = control.append(*parts)
    if sys.ninputs != n or sys.noutputs != n:
        raise SimulationError(f"M must be {n} x {n} (or SISO), got {sys.noutputs} x {sys.ninputs}.")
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
    return R, X @ C.T + R @ D.T


# ----------------------------------------------------------------------------------------------
# Figures of merit
# ----------------------------------------------------------------------------------------------


def _unit(joint_type: str) -> str:
    return "m" if joint_type == "prismatic" else "rad"


def tracking_metrics(result: SimulationResult, y_model: ArrayLike) -> TrackingMetrics:
    """Per-joint worst-vertex RMS error against ``y_model``, largest spread and final offset.

    Diverged vertices are excluded from the figures and listed in the result.

    Parameters
    ----------
    result
        A simulated family.
    y_model
        ``(T, n)`` reference-model output ``M r`` at ``result.t``.
    """
    ym = np.asarray(y_model, dtype=float)
    if ym.shape != result.q.shape[1:]:
        raise SimulationError(
            f"y_model has shape {ym.shape}, expected {result.q.shape[1:]} (T, n) at result.t."
        )
    ok = ~result.diverged
    q = result.q[ok]
    idx = np.flatnonzero(ok)
    err = q - ym[None]
    rms = np.sqrt(np.mean(err**2, axis=1))  # (V_ok, n)
    spread = (q.max(axis=0) - q.min(axis=0)).max(axis=0)
    final = err[:, -1, :]
    per = []
    for j, name in enumerate(result.joint_names):
        w = int(np.argmax(rms[:, j]))
        f = int(np.argmax(np.abs(final[:, j])))
        per.append(
            JointMetrics(
                joint=name,
                unit=_unit(result.joint_types[j]),
                worst_rms_error=float(rms[w, j]),
                max_spread=float(spread[j]),
                final_offset=float(final[f, j]),
                worst_vertex=int(idx[w]),
            )
        )
    bad = np.flatnonzero(result.diverged)
    return TrackingMetrics(
        structure=result.structure,
        per_joint=tuple(per),
        vertices=result.n_vertices,
        diverged_vertices=tuple(int(i) for i in bad),
        diverged_at=tuple(float(result.diverged_at[i]) for i in bad),
    )


def _ratio(a: float, b: float) -> float:
    return math.inf if b == 0 and a > 0 else (1.0 if b == 0 else a / b)


def compare(without: TrackingMetrics, with_: TrackingMetrics) -> Reduction:
    """Reduction ratios ``without / with`` per joint (> 1: the compensator helps)."""
    if without.structure != "without":
        raise SimulationError(
            f"first argument must be the family without compensator, got '{without.structure}'."
        )
    a, b = without.per_joint, with_.per_joint
    if [m.joint for m in a] != [m.joint for m in b]:
        raise SimulationError("the two metrics are for different joints.")
    return Reduction(
        structure=with_.structure,
        joints=tuple(m.joint for m in a),
        worst_rms_error=tuple(
            _ratio(x.worst_rms_error, y.worst_rms_error) for x, y in zip(a, b, strict=True)
        ),
        max_spread=tuple(_ratio(x.max_spread, y.max_spread) for x, y in zip(a, b, strict=True)),
        final_offset=tuple(
            _ratio(abs(x.final_offset), abs(y.final_offset)) for x, y in zip(a, b, strict=True)
        ),
    )


def simulation_summary(metrics: Mapping[str, TrackingMetrics]) -> dict[str, Any]:
    """The ``summary.json`` ``simulation`` section from metrics keyed by structure.

    ``simulation.<without|structure>`` holds :meth:`TrackingMetrics.to_dict`; when the
    ``"without"`` family is present, ``simulation.reduction.<structure>`` holds the ratios of
    :func:`compare` (``without / with`` per joint).
    """
    out: dict[str, Any] = {key: m.to_dict() for key, m in metrics.items()}
    base = metrics.get("without")
    if base is not None:
        out["reduction"] = {
            key: compare(base, m).to_dict() for key, m in metrics.items() if key != "without"
        }
    return out


def format_summary_table(simulation: Mapping[str, Any]) -> str:
    """:func:`format_table` from a ``simulation`` section (:func:`simulation_summary` output)."""
    metrics = {}
    for key, d in simulation.items():
        if not (isinstance(d, Mapping) and "per_joint" in d):
            continue
        metrics[key] = TrackingMetrics(
            structure=key,  # type: ignore[arg-type]
            per_joint=tuple(JointMetrics(**jm) for jm in d["per_joint"]),
            vertices=int(d.get("vertices", 0)),
            diverged_vertices=tuple(d.get("diverged_vertices", ())),
            diverged_at=tuple(d.get("diverged_at_s", ())),
        )
    return format_table(metrics)


def format_table(metrics: Mapping[str, TrackingMetrics]) -> str:
    """A plain-text table of the figures per structure and joint (with reduction ratios)."""
    base = metrics.get("without")
    lines = [
        f"{'structure':<10} {'joint':<8} {'unit':<4} {'worst RMS err':>14} {'max spread':>12} "
        f"{'final offset':>13} {'RMS red.':>9} {'spread red.':>11}",
    ]
    lines.append("-" * len(lines[0]))
    for key, m in metrics.items():
        red = compare(base, m) if base is not None and key != "without" else None
        for j, jm in enumerate(m.per_joint):
            r1 = f"{red.worst_rms_error[j]:9.2f}" if red else f"{'':9}"
            r2 = f"{red.max_spread[j]:11.2f}" if red else f"{'':11}"
            lines.append(
                f"{key:<10} {jm.joint:<8} {jm.unit:<4} {jm.worst_rms_error:14.4e} "
                f"{jm.max_spread:12.4e} {jm.final_offset:13.4e} {r1} {r2}"
            )
        if m.diverged:
            lines.append(f"{key:<10} {m.diverged} of {m.vertices} vertices diverged (excluded)")
    return "\n".join(lines)
