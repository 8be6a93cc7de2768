"""Plain-text tables of the simulation figures (the command line's summary)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .metrics import JointMetrics, TrackingMetrics, reduction

__all__ = ["format_summary_table", "format_table"]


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
        red = reduction(base, m) if base is not None and key != "without" else None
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
