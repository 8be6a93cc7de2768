"""The setting for an arm no case describes, derived from the arm itself.

* Payload and box: :func:`~scara_robust.model.defaults.default_box` (the paper's proportions
  around the URDF's values; a physical friction range where the URDF has none).
* Gains: the paper's ``lambda0 = 4``, ``lambda1 = 3.2`` unless given.
* Weights: on every joint the shape of the paper's joint-1 weights at the joint's own bandwidth
  ``omega_k = sqrt(lambda0_k)``: ``We = 1000 omega_k / (s + 2 omega_k)``,
  ``Wu = 40 (s + 10 omega_k)^2 / (s + 200 omega_k)^2``; ``M`` follows the gains (``M = G0``).
* Simulation: a unit sine ``offset + amplitude sin t`` that stays inside each joint's limits
  (amplitude 1 rad or m, less if the range is smaller: 80 % of the half range about its
  middle), starting on the reference, for 20 s.
"""

from __future__ import annotations

import math

from ..lti.tf import TFCoeffs
from ..model.ctc import TrackingGains
from ..model.defaults import default_box
from ..model.robot import Robot
from .base import Case, OffsetSineReference

__all__ = ["GENERIC_NAME", "generic_case", "generic_reference", "generic_weights"]

GENERIC_NAME = "generic"
#: Share of the half range of a joint's limits the default reference sweeps.
_RANGE_SHARE = 0.8


def generic_weights(gains: TrackingGains) -> tuple[tuple[TFCoeffs, ...], tuple[TFCoeffs, ...]]:
    """``(We, Wu)`` per joint at each joint's bandwidth ``sqrt(lambda0)``."""
    We, Wu = [], []
    for l0 in gains.lambda0:
        w = math.sqrt(float(l0))
        We.append(((1000.0 * w,), (1.0, 2.0 * w)))
        a, b = 10.0 * w, 200.0 * w
        Wu.append(((40.0, 80.0 * a, 40.0 * a * a), (1.0, 2.0 * b, b * b)))
    return tuple(We), tuple(Wu)


def _sweep(lo: float, hi: float) -> tuple[float, float]:
    """``(offset, amplitude)`` of a sine inside ``[lo, hi]`` (unit amplitude where it fits)."""
    reach = 1.0 / _RANGE_SHARE
    if min(-lo, hi) >= reach:  # a unit sine about 0 stays well inside
        return 0.0, 1.0
    if math.isfinite(lo) and math.isfinite(hi):
        return 0.5 * (lo + hi), min(1.0, _RANGE_SHARE * 0.5 * (hi - lo))
    return (lo + reach, 1.0) if math.isfinite(lo) else (hi - reach, 1.0)


def generic_reference(robot: Robot) -> OffsetSineReference:
    """A unit sine per joint, shrunk and centred where needed to stay inside its limits."""
    sweeps = [_sweep(j.lower, j.upper) for j in robot.joints]
    return OffsetSineReference(tuple(o for o, _ in sweeps), tuple(a for _, a in sweeps))


def generic_case(robot: Robot, gains: TrackingGains | None = None) -> Case:
    """The setting for ``robot`` when no case describes it (see the module docstring)."""
    g = TrackingGains.uniform(robot.n) if gains is None else gains
    derived = default_box(robot)
    We, Wu = generic_weights(g)
    reference = generic_reference(robot)
    return Case(
        name=GENERIC_NAME,
        title=f"defaults derived from '{robot.name}'",
        payload=robot.payload,
        box=derived.box,
        gains=g,
        We=We,
        Wu=Wu,
        reference=reference,
        x0=reference.x0(),
        horizon_s=20.0,
        notes=derived.notes,
    )
