"""What a simulation returns: the trajectories of every vertex of one family, and run facts."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..model.structure import Family
from .settings import Method

__all__ = ["AccuracyReport", "FamilyResults", "SimulationResult"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Trajectories of every simulated vertex of one family.

    Attributes
    ----------
    t
        ``(T,)`` output times [s].
    q, qd
        ``(V, T, n)`` joint positions [rad or m] and velocities [rad/s or m/s]; NaN from a
        vertex's divergence time on. ``qd`` is ``(V, 0, n)`` when not stored.
    y_r
        ``(V, T, n)`` computed-torque reference (the compensator output; ``r`` without one);
        ``(V, 0, n)`` when not stored.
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
        Integrator and its main step [s].
    n_steps, n_evaluations
        Main-step count over the horizon, and closed-loop evaluations per vertex (each one RNEA
        and one ABA), start-up levels included.
    joint_names, joint_types, urdf
        The robot's joints (``"revolute"``, ``"continuous"``, ``"prismatic"``) and URDF path.
    timings
        Seconds: ``setup_s`` (including the step check), ``step_check_s``, ``integrate_s``
        (summed over chunks), ``pinocchio_s`` (inside the batched RNEA/ABA calls), ``total_s``
        (wall clock). Shared by the families simulated together.
    step_error_estimate
        Estimated error [rad or m] of the chosen step from the step check (NaN when ``dt`` was
        given or the check was skipped).
    q_nominal
        ``(T, n)`` response of the nominal parameter vector in the same family (the reference of
        the uncertainty-only figures), or ``None``.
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
    structure: Family
    method: Method
    dt: float
    n_steps: int
    n_evaluations: int
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    urdf: str
    timings: dict[str, float] = field(default_factory=dict)
    step_error_estimate: float = math.nan
    q_nominal: FloatArray | None = None

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``V``."""
        return int(self.q.shape[0])

    @property
    def n_diverged(self) -> int:
        """Number of diverged vertices."""
        return int(np.count_nonzero(self.diverged))


@dataclass(frozen=True, eq=False)
class FamilyResults(Mapping[str, SimulationResult]):
    """The families simulated together (same vertices, same step schedule), by family name.

    Attributes
    ----------
    results
        ``{family: SimulationResult}`` in the order given.
    floor_s
        The Pinocchio-evaluation floor of the run [s]: what the same number of batched RNEA +
        ABA calls on the same arrays cost, measured in the same process (``NaN`` if not
        measured; see ``SimulationSettings``).
    timings
        Shared timings (see :attr:`SimulationResult.timings`).
    """

    results: dict[str, SimulationResult]
    timings: dict[str, float]
    floor_s: float = math.nan

    def __getitem__(self, key: str) -> SimulationResult:
        return self.results[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.results)

    def __len__(self) -> int:
        return len(self.results)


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
