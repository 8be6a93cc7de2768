"""Figures of merit of a simulated family, computed in one pass or chunk by chunk.

Against the reference model (``q - M r``): the worst vertex's RMS error, the final offset. The
uncertainty-only figures: the largest spread between vertices, and the error of every vertex
against the nominal parameter vector's own response in the same family (what the uncertainty
alone does, whatever ``M``). :class:`MetricsAccumulator` takes chunks of vertices, so the
figures of a streamed grid need no trajectory in memory.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import SimulationError
from ..model.structure import Family
from .results import SimulationResult

__all__ = [
    "JointMetrics",
    "MetricsAccumulator",
    "Reduction",
    "TrackingMetrics",
    "compare",
    "reduction",
    "simulation_summary",
    "tracking_metrics",
]

FloatArray = NDArray[np.float64]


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
    worst_rms_to_nominal
        Largest RMS over time of ``q_i - q_nominal`` among the vertices: the error the
        uncertainty alone causes against the nominal vertex's own response (NaN if unknown).
    max_error_to_nominal
        Largest ``|q_i - q_nominal|`` over vertices and time (NaN if unknown).
    """

    joint: str
    unit: str
    worst_rms_error: float
    max_spread: float
    final_offset: float
    worst_vertex: int
    worst_rms_to_nominal: float = math.nan
    max_error_to_nominal: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (the ``summary.json`` ``per_joint[]`` entry)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrackingMetrics:
    """Per-joint tracking figures of one family (one structure) against ``M r``."""

    structure: Family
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

    structure: Family
    joints: tuple[str, ...]
    worst_rms_error: tuple[float, ...]
    max_spread: tuple[float, ...]
    final_offset: tuple[float, ...]
    worst_rms_to_nominal: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (``simulation.reduction.<structure>``)."""
        return {
            "joints": list(self.joints),
            "worst_rms_error": list(self.worst_rms_error),
            "max_spread": list(self.max_spread),
            "final_offset": list(self.final_offset),
            "worst_rms_to_nominal": list(self.worst_rms_to_nominal),
        }


def _unit(joint_type: str) -> str:
    return "m" if joint_type == "prismatic" else "rad"


class MetricsAccumulator:
    """The figures of one family from chunks of vertices (in any order, each once).

    Parameters
    ----------
    y_model
        ``(T, n)`` reference-model output ``M r`` at the sample times.
    q_nominal
        ``(T, n)`` the nominal vector's response in this family, or ``None``.
    """

    def __init__(self, y_model: ArrayLike, q_nominal: ArrayLike | None = None) -> None:
        self.ym = np.asarray(y_model, dtype=float)
        if self.ym.ndim != 2:
            raise SimulationError(f"y_model must be (T, n), got shape {self.ym.shape}.")
        self.q_nom = None if q_nominal is None else np.asarray(q_nominal, dtype=float)
        if self.q_nom is not None and self.q_nom.shape != self.ym.shape:
            raise SimulationError(
                f"q_nominal has shape {self.q_nom.shape}, y_model {self.ym.shape}."
            )
        T, n = self.ym.shape
        self.q_max = np.full((T, n), -np.inf)
        self.q_min = np.full((T, n), np.inf)
        self.rows: list[
            tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray]
        ] = []
        self.diverged: list[tuple[NDArray[np.intp], FloatArray]] = []

    def add(self, first: int, q: ArrayLike, diverged_at: ArrayLike) -> None:
        """Take the vertices ``first, first + 1, ...``: ``q`` ``(v, T, n)``, ``diverged_at`` ``(v,)``."""
        qa = np.asarray(q, dtype=float)
        if qa.shape[1:] != self.ym.shape:
            raise SimulationError(
                f"q has shape {qa.shape}, expected (V, {self.ym.shape[0]}, {self.ym.shape[1]})."
            )
        div = np.asarray(diverged_at, dtype=float)
        idx = first + np.arange(qa.shape[0])
        bad = np.isfinite(div)
        self.diverged.append((idx[bad], div[bad]))
        ok = ~bad
        qo = qa[ok]
        if qo.shape[0] == 0:
            return
        err = qo - self.ym[None]
        rms = np.sqrt(np.mean(err**2, axis=1))
        np.maximum(self.q_max, qo.max(axis=0), out=self.q_max)
        np.minimum(self.q_min, qo.min(axis=0), out=self.q_min)
        if self.q_nom is not None:
            dev = qo - self.q_nom[None]
            rms_nom = np.sqrt(np.mean(dev**2, axis=1))
            max_nom = np.abs(dev).max(axis=1)
        else:
            rms_nom = max_nom = np.full_like(rms, np.nan)
        # a copy: a view of the last sample would keep the chunk's whole error array alive
        self.rows.append((idx[ok], rms, err[:, -1, :].copy(), rms_nom, max_nom))

    def result(
        self, structure: Family, joint_names: tuple[str, ...], joint_types: tuple[str, ...]
    ) -> TrackingMetrics:
        """The figures of every vertex taken so far (diverged vertices excluded and listed)."""
        if not self.rows:
            raise SimulationError(f"no finite trajectory of family '{structure}' to measure.")
        idx = np.concatenate([r[0] for r in self.rows])
        rms, final, rms_nom, max_nom = (
            np.concatenate([r[k] for r in self.rows]) for k in (1, 2, 3, 4)
        )
        spread = (self.q_max - self.q_min).max(axis=0)
        per = []
        for j, name in enumerate(joint_names):
            w = int(np.argmax(rms[:, j]))
            f = int(np.argmax(np.abs(final[:, j])))
            per.append(
                JointMetrics(
                    joint=name,
                    unit=_unit(joint_types[j]),
                    worst_rms_error=float(rms[w, j]),
                    max_spread=float(spread[j]),
                    final_offset=float(final[f, j]),
                    worst_vertex=int(idx[w]),
                    worst_rms_to_nominal=float(np.max(rms_nom[:, j])),
                    max_error_to_nominal=float(np.max(max_nom[:, j])),
                )
            )
        bad_idx = np.concatenate([d[0] for d in self.diverged])
        bad_at = np.concatenate([d[1] for d in self.diverged])
        order = np.argsort(bad_idx, kind="stable")
        return TrackingMetrics(
            structure=structure,
            per_joint=tuple(per),
            vertices=int(idx.size + bad_idx.size),
            diverged_vertices=tuple(int(i) for i in bad_idx[order]),
            diverged_at=tuple(float(t) for t in bad_at[order]),
        )


def tracking_metrics(result: SimulationResult, y_model: ArrayLike) -> TrackingMetrics:
    """Per-joint figures of a family against ``y_model`` (and against its nominal response).

    Diverged vertices are excluded from the figures and listed in the result. The figures
    against the nominal response use ``result.q_nominal`` (NaN when it is ``None``).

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
    acc = MetricsAccumulator(ym, result.q_nominal)
    acc.add(0, result.q, result.diverged_at)
    return acc.result(result.structure, result.joint_names, result.joint_types)


def _ratio(a: float, b: float) -> float:
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return math.inf if b == 0 and a > 0 else (1.0 if b == 0 else a / b)


def reduction(without: TrackingMetrics, with_: TrackingMetrics) -> Reduction:
    """Reduction ratios ``without / with`` per joint (> 1: the compensator helps)."""
    if without.structure != "without":
        raise SimulationError(
            f"first argument must be the family without compensator, got '{without.structure}'."
        )
    a, b = without.per_joint, with_.per_joint
    if [m.joint for m in a] != [m.joint for m in b]:
        raise SimulationError("the two metrics are for different joints.")
    pairs = list(zip(a, b, strict=True))
    return Reduction(
        structure=with_.structure,
        joints=tuple(m.joint for m in a),
        worst_rms_error=tuple(_ratio(x.worst_rms_error, y.worst_rms_error) for x, y in pairs),
        max_spread=tuple(_ratio(x.max_spread, y.max_spread) for x, y in pairs),
        final_offset=tuple(_ratio(abs(x.final_offset), abs(y.final_offset)) for x, y in pairs),
        worst_rms_to_nominal=tuple(
            _ratio(x.worst_rms_to_nominal, y.worst_rms_to_nominal) for x, y in pairs
        ),
    )


#: The former name of :func:`reduction`.
compare = reduction


def simulation_summary(metrics: Mapping[str, TrackingMetrics]) -> dict[str, Any]:
    """The ``summary.json`` ``simulation`` section from metrics keyed by structure.

    ``simulation.<without|structure>`` holds :meth:`TrackingMetrics.to_dict`; when the
    ``"without"`` family is present, ``simulation.reduction.<structure>`` holds the ratios of
    :func:`reduction` (``without / with`` per joint).
    """
    out: dict[str, Any] = {key: m.to_dict() for key, m in metrics.items()}
    base = metrics.get("without")
    if base is not None:
        out["reduction"] = {
            key: reduction(base, m).to_dict() for key, m in metrics.items() if key != "without"
        }
    return out
