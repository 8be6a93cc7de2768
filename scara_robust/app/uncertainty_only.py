"""Tracking figures caused by the uncertainty alone, for every family simulated.

The error against ``M r`` also contains ``G0 - M`` when the reference model is not the nominal
closed loop. These figures do not: per joint, the largest RMS distance of any vertex's
trajectory from the *nominal vertex's own* trajectory (the vertex nearest the box's nominal,
which is on the grid for odd levels), and the largest spread between vertices.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..model.uncertainty import UncertaintyBox

__all__ = ["uncertainty_only_figures"]


def _nominal_vertex(params: np.ndarray, box: UncertaintyBox) -> int:
    width = np.where(box.high > box.low, box.high - box.low, 1.0)
    return int(np.argmin(np.abs((params - box.nominal) / width).sum(axis=1)))


def uncertainty_only_figures(sims: Mapping[str, Any], box: UncertaintyBox) -> dict[str, Any]:
    """``{family: {nominal_vertex, at_nominal, per_joint: [{joint, worst_rms_vs_nominal,
    max_spread}]}}`` for every simulated family (diverged vertices left out)."""
    out: dict[str, Any] = {}
    for name, res in sims.items():
        params = np.asarray(res.params, dtype=float)
        k = _nominal_vertex(params, box)
        ok = ~np.asarray(res.diverged, dtype=bool)
        if not ok[k]:
            out[name] = None
            continue
        q = np.asarray(res.q)[ok]
        dev = np.sqrt(np.mean((q - np.asarray(res.q)[k][None]) ** 2, axis=1))  # (V_ok, n)
        spread = (q.max(axis=0) - q.min(axis=0)).max(axis=0)
        out[name] = {
            "nominal_vertex": k,
            "at_nominal": bool(np.allclose(params[k], box.nominal)),
            "per_joint": [
                {
                    "joint": j,
                    "worst_rms_vs_nominal": float(dev[:, i].max()),
                    "max_spread": float(spread[i]),
                }
                for i, j in enumerate(res.joint_names)
            ],
        }
    return out
