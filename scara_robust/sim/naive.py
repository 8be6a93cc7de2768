"""The naive reference: one ``scipy.integrate.solve_ivp`` per vertex with a Python right-hand side.

Slow by design; it checks the batched integrator (:func:`check_accuracy`) and is the baseline of
the benchmark. It shares nothing with the batched path but the computed-torque law.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import control
import numpy as np
import scipy.integrate
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError, SimulationError
from ..model.ctc import ComputedTorque, TrackingGains
from ..model.robot import Plant, Robot
from ..model.structure import coerce_compensator
from ..model.uncertainty import UncertaintyBox
from .reference import default_reference
from .results import AccuracyReport, SimulationResult
from .settings import SimulationSettings, split_keywords

__all__ = ["ReferenceSolution", "SolveIvpSettings", "check_accuracy", "simulate_reference"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SolveIvpSettings:
    """Tolerances and method of the ``solve_ivp`` reference (defaults: tight DOP853)."""

    rtol: float = 1e-10
    atol: float = 1e-12
    solver: str = "DOP853"


class ReferenceSolution(NamedTuple):
    """The reference trajectories and the work they took."""

    q: FloatArray
    """``(V, T, n)`` joint positions [rad or m]."""
    n_evaluations: NDArray[np.int_]
    """``(V,)`` right-hand-side evaluations per vertex."""


def _options(
    settings: SimulationSettings | None, options: dict[str, Any]
) -> tuple[SolveIvpSettings, SimulationSettings]:
    """Split loose keywords into the solve_ivp tolerances and the simulation settings."""
    opts = dict(options)
    tol = opts.pop("tolerances", None) or SolveIvpSettings()
    tol_keys = {f.name for f in dataclasses.fields(SolveIvpSettings)}
    tol = dataclasses.replace(tol, **{k: opts.pop(k) for k in list(opts) if k in tol_keys})
    sim, _ = split_keywords(opts, settings, None)
    return tol, sim


def simulate_reference(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    t_eval: ArrayLike,
    *,
    K: control.StateSpace | control.TransferFunction | None = None,
    structure: str | None = None,
    gains: TrackingGains | None = None,
    settings: SimulationSettings | None = None,
    **options: Any,
) -> ReferenceSolution:
    """Reference solution: one ``scipy.integrate.solve_ivp`` per vertex, Python right-hand side.

    Slow by design (per-vertex loop, one RNEA and one ABA call per evaluation);
    used to check :func:`simulate_grid` and as the naive baseline of the benchmark.

    Parameters
    ----------
    t_eval
        Output times [s], starting at 0.
    K, structure, gains
        As for :func:`~scara_robust.sim.runner.simulate_grid`.
    settings
        Its ``x0`` and ``reference`` are used (also as keywords ``x0=``, ``reference=``).
    options
        ``rtol``, ``atol``, ``solver`` of :class:`SolveIvpSettings`, or ``tolerances=`` one.

    Returns
    -------
    ReferenceSolution
        ``q`` ``(V, T, n)`` joint positions and ``n_evaluations`` ``(V,)`` right-hand-side
        evaluation counts (unpacks as ``q, n_evaluations``).
    """
    tol, sim = _options(settings, options)
    x0, reference = sim.x0, sim.reference
    n = robot.n
    try:
        comp = coerce_compensator(K, n, structure)
    except ParameterError as exc:
        raise SimulationError(str(exc)) from exc
    gains_ = TrackingGains.coerce(gains, n)
    ref = default_reference(reference)
    t = np.asarray(t_eval, dtype=float)
    P = np.atleast_2d(np.asarray(params, dtype=float))
    nominal = robot.plant(box)
    ctc = ComputedTorque(nominal.model, nominal.friction, gains_)
    out = np.empty((P.shape[0], t.size, n))
    nfev = np.zeros(P.shape[0], dtype=int)
    for i, p in enumerate(P):
        plant: Plant = robot.plant(box, p)
        data = plant.model.createData()

        def rhs(
            time_s: float, z: FloatArray, plant: Plant = plant, data: object = data
        ) -> FloatArray:
            q, qd, xk = z[:n], z[n : 2 * n], z[2 * n :]
            r = np.broadcast_to(np.asarray(ref(time_s), dtype=float), (n,))
            yr = comp.C @ xk + comp.D_r @ r + comp.D_q @ q
            tau = ctc.torque(q, qd, yr)
            qdd = plant.forward_dynamics(q, qd, tau, data)
            dxk = comp.A @ xk + comp.B_r @ r + comp.B_q @ q
            return np.concatenate([qd, qdd, dxk])

        x0_ = np.zeros(2 * n) if x0 is None else np.asarray(x0, dtype=float)
        z0 = np.concatenate([x0_, np.zeros(comp.order)])
        sol = scipy.integrate.solve_ivp(
            rhs,
            (float(t[0]), float(t[-1])),
            z0,
            method=tol.solver,
            t_eval=t,
            rtol=tol.rtol,
            atol=tol.atol,
        )
        if not sol.success:
            raise SimulationError(f"reference solve_ivp failed at vertex {i}: {sol.message}")
        out[i] = sol.y[:n].T
        nfev[i] = sol.nfev
    return ReferenceSolution(out, nfev)


def check_accuracy(
    result: SimulationResult,
    robot: Robot,
    box: UncertaintyBox,
    vertices: Sequence[int],
    *,
    K: control.StateSpace | control.TransferFunction | None = None,
    gains: TrackingGains | None = None,
    tolerance: float = 1e-6,
    **options: Any,
) -> AccuracyReport:
    """Compare some vertices of a batched result with :func:`simulate_reference`.

    Pass the same ``K``, ``gains`` and (in ``options``) ``x0``, ``reference`` or ``settings``
    as to :func:`~scara_robust.sim.runner.simulate_grid`.
    ``tolerance`` [rad or m] is the bound on ``|q - q_reference|`` over time; ``options``
    (``rtol``, ``atol``, ``solver``) go to the ``solve_ivp`` reference.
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
        **options,
    )
    err = np.abs(result.q[list(idx)] - q_ref).max(axis=1)
    return AccuracyReport(idx, err, tolerance, bool(np.all(err <= tolerance)))
