"""Nonlinear simulation of the closed loop at every grid vertex, and its metrics.

Modules: :mod:`~.reference` (``r(t)``, ``M r``), :mod:`~.settings` (the knobs),
:mod:`~.exponential` and :mod:`~.schedule` (the exponential integrator's matrices and steps),
:mod:`~.batch` (the batched closed loops), :mod:`~.integrator` (one chunk),
:mod:`~.runner` (the grid: step check, chunks, streaming), :mod:`~.naive` (the ``solve_ivp``
reference), :mod:`~.metrics` and :mod:`~.tables` (figures of merit), :mod:`~.compensators`
(a test compensator).
"""

from __future__ import annotations

from ..model.structure import Compensator, coerce_compensator
from .compensators import example_compensator
from .metrics import (
    JointMetrics,
    MetricsAccumulator,
    Reduction,
    TrackingMetrics,
    compare,
    reduction,
    simulation_summary,
    tracking_metrics,
)
from .naive import ReferenceSolution, SolveIvpSettings, check_accuracy, simulate_reference
from .reference import (
    ModelResponse,
    Reference,
    SineReference,
    reference_model_response,
    sample_reference,
)
from .results import AccuracyReport, FamilyResults, SimulationResult
from .runner import (
    ChunkSink,
    estimate_memory,
    payload_masses,
    simulate_families,
    simulate_grid,
    step_difference,
)
from .schedule import output_times
from .settings import DEFAULT_MEMORY_LIMIT, IntegratorSettings, SimulationSettings
from .tables import format_summary_table, format_table

__all__ = [
    "DEFAULT_MEMORY_LIMIT",
    "AccuracyReport",
    "ChunkSink",
    "Compensator",
    "FamilyResults",
    "IntegratorSettings",
    "JointMetrics",
    "MetricsAccumulator",
    "ModelResponse",
    "Reduction",
    "Reference",
    "ReferenceSolution",
    "SimulationResult",
    "SimulationSettings",
    "SineReference",
    "SolveIvpSettings",
    "TrackingMetrics",
    "check_accuracy",
    "coerce_compensator",
    "compare",
    "estimate_memory",
    "example_compensator",
    "format_summary_table",
    "format_table",
    "output_times",
    "payload_masses",
    "reduction",
    "reference_model_response",
    "sample_reference",
    "simulate_families",
    "simulate_grid",
    "simulate_reference",
    "simulation_summary",
    "step_difference",
    "tracking_metrics",
]
