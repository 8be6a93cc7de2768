"""Tracking gains: their valid range, and the smallest gains that keep computed torque stable.

Computed torque on a nominal model is stable on the nominal plant for any positive gains, but not
on every vertex: over-compensated friction on a light joint acts as negative damping
``(F_nom - F_true) / D_kk`` that ``lambda1`` must exceed. :func:`stabilizing_gains` raises the
bandwidth of the joints whose modes are unstable (or too little damped) until every member of
the family has its poles left of a margin, by the smallest factor found by bisection, keeping
each joint's damping ratio (``lambda0 -> s^2 lambda0``, ``lambda1 -> s lambda1``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, UnstableVertexError
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from ..model.uncertainty import UncertaintyBox
from .linearize import Family, FamilySettings, linearize_family

__all__ = [
    "MAX_BANDWIDTH_RAD_S",
    "GainsChoice",
    "check_gains",
    "ctc_stable",
    "linearize_stable_family",
    "stabilizing_gains",
]

#: Largest tracking bandwidth ``sqrt(lambda0)`` accepted [rad/s]: a loop this fast needs a
#: sample rate of tens of kHz; beyond it no controller can run the law.
MAX_BANDWIDTH_RAD_S = 1e4
_MAX_SCALE = 64.0


def check_gains(gains: TrackingGains) -> TrackingGains:
    """``gains`` if every joint's loop can be sampled, else :class:`ParameterError`.

    The valid range is ``0 < lambda0 <= MAX_BANDWIDTH_RAD_S^2`` [1/s^2] and
    ``0 < lambda1 <= 2 MAX_BANDWIDTH_RAD_S`` [1/s].
    """
    w_max = MAX_BANDWIDTH_RAD_S
    if np.any(gains.lambda0 > w_max**2) or np.any(gains.lambda1 > 2 * w_max):
        raise ParameterError(
            f"tracking gains lambda0={gains.lambda0.tolist()}, lambda1={gains.lambda1.tolist()} "
            f"put the tracking loop at up to {math.sqrt(float(gains.lambda0.max())):.3g} rad/s, "
            f"beyond any control sample rate; the valid range is 0 < lambda0 <= {w_max**2:g} "
            f"1/s^2 and 0 < lambda1 <= {2 * w_max:g} 1/s (bandwidth up to {w_max:g} rad/s)."
        )
    return gains


@dataclass(frozen=True, eq=False)
class GainsChoice:
    """Gains found by :func:`stabilizing_gains`.

    Attributes
    ----------
    gains
        The gains (the starting ones where no change was needed).
    scale
        Per joint, the factor applied to the bandwidth (1: unchanged).
    worst_real_pole
        Largest real part of the family's poles with these gains [1/s].
    margin
        The margin required: every pole's real part below ``-margin`` [1/s].
    """

    gains: TrackingGains
    scale: tuple[float, ...]
    worst_real_pole: float
    margin: float

    def describe(self, joint_names: tuple[str, ...]) -> str:
        """One sentence: which joints changed, and the CLI options that give these gains."""
        changed = [f"{n} x{s:.3g}" for n, s in zip(joint_names, self.scale, strict=True) if s > 1]
        l0 = ",".join(f"{v:.4g}" for v in self.gains.lambda0)
        l1 = ",".join(f"{v:.4g}" for v in self.gains.lambda1)
        what = f"bandwidth raised on {', '.join(changed)}" if changed else "no joint needed more"
        return (
            f"{what}: --lambda0 {l0} --lambda1 {l1} (every pole's real part "
            f"<= {self.worst_real_pole:.3g} < -{self.margin:.3g} 1/s)"
        )


def _scaled(base: TrackingGains, scale: NDArray[np.float64]) -> TrackingGains:
    return TrackingGains(base.lambda0 * scale**2, base.lambda1 * scale)


@dataclass
class _Search:
    """The family evaluations of :func:`stabilizing_gains` (worst pole for a bandwidth scale)."""

    robot: Robot
    box: UncertaintyBox
    params: NDArray[np.float64]
    settings: FamilySettings
    base: TrackingGains

    def worst(self, scale: NDArray[np.float64]) -> float:
        gains = _scaled(self.base, scale)
        if np.any(gains.lambda0 > MAX_BANDWIDTH_RAD_S**2):
            return math.inf
        settings = dataclasses.replace(self.settings, gains=gains, check_stability=False)
        fam = linearize_family(self.robot, self.box, settings, params=self.params)
        return float(fam.max_real_pole.max())

    def with_joint(self, scale: NDArray[np.float64], k: int, s: float) -> NDArray[np.float64]:
        out = scale.copy()
        out[k] = s
        return out


def _raise_joint(search: _Search, scale: NDArray[np.float64], k: int, margin: float) -> float:
    """Smallest factor on joint ``k`` that brings the worst pole below ``-margin`` (by doubling
    then bisection); where no factor up to the limit does, the best factor found."""
    start = float(scale[k])
    tried = {start: search.worst(scale)}
    s = start
    while tried[s] >= -margin and s < _MAX_SCALE * start:
        s *= 2
        tried[s] = search.worst(search.with_joint(scale, k, s))
    if tried[s] >= -margin:
        return min(tried, key=lambda x: tried[x])
    lo, hi = s / 2, s
    for _ in range(8):  # the factor to 0.3 %
        mid = math.sqrt(lo * hi)
        ok = search.worst(search.with_joint(scale, k, mid)) < -margin
        lo, hi = (lo, mid) if ok else (mid, hi)
    rounded = float(f"{hi:.3g}")
    return rounded if search.worst(search.with_joint(scale, k, rounded)) < -margin else hi


def _search(search: _Search, margin: float, n: int) -> NDArray[np.float64]:
    """Greedy: raise the joint whose doubling helps most, until the margin is met."""
    scale = np.ones(n)
    for _ in range(n):
        worst = search.worst(scale)
        if worst < -margin:
            break
        gains_if_doubled = [
            search.worst(search.with_joint(scale, k, 2 * scale[k])) for k in range(n)
        ]
        k = int(np.argmin(gains_if_doubled))
        if gains_if_doubled[k] >= worst:
            break  # no joint's bandwidth helps
        scale[k] = _raise_joint(search, scale, k, margin)
    return scale


def stabilizing_gains(
    robot: Robot,
    box: UncertaintyBox,
    gains: TrackingGains | None = None,
    *,
    settings: FamilySettings | None = None,
    margin: float | None = None,
) -> GainsChoice:
    """The smallest bandwidth increase per joint that makes every grid member stable with margin.

    The search runs on the box's corners and nominal (where friction and mass mismatch are
    largest), then the result is checked on the whole grid of ``settings`` (and the search
    repeated there if needed). Joints are raised greedily: each round raises, by the smallest
    factor found by bisection, the joint whose doubled bandwidth helps most.

    Parameters
    ----------
    robot, box
        The arm and its uncertainty box.
    gains
        Starting gains (default the paper's); joints that need nothing keep them.
    settings
        The family to make stable (grid levels, operating points).
    margin
        Every pole's real part must end below ``-margin`` [1/s]; default a tenth of the
        slowest nominal pole, ``0.1 min(lambda1) / 2``.

    Raises
    ------
    UnstableVertexError
        No bandwidth up to 64 times the starting one (or the sample-rate limit) is enough.
    """
    base = check_gains(TrackingGains.coerce(gains, robot.n))
    settings = settings or FamilySettings()
    margin = 0.1 * float(base.lambda1.min()) / 2 if margin is None else float(margin)
    corners = np.vstack([box.corners(), box.nominal[None, :]])
    grid = box.grid(settings.levels, max_vertices=settings.max_vertices)
    scale = _search(_Search(robot, box, corners, settings, base), margin, robot.n)
    full = _Search(robot, box, grid, settings, _scaled(base, scale))
    extra = _search(full, margin, robot.n)
    scale = scale * extra
    worst = full.worst(extra)
    if worst >= -margin:
        raise UnstableVertexError(
            f"no tracking bandwidth up to {_MAX_SCALE:g} times the given one makes computed torque "
            f"stable at every vertex (worst pole real part {worst:.3g}); shrink the box or check "
            "the model's inertias and friction."
        )
    return GainsChoice(check_gains(_scaled(base, scale)), tuple(map(float, scale)), worst, margin)


def ctc_stable(
    robot: Robot, box: UncertaintyBox, gains: TrackingGains, settings: FamilySettings | None = None
) -> bool:
    """Whether computed torque with ``gains`` is stable at every corner of the box and its
    nominal (a cheap first look; the design checks the whole grid)."""
    params = np.vstack([box.corners(), box.nominal[None, :]])
    search = _Search(robot, box, params, settings or FamilySettings(), gains)
    return search.worst(np.ones(robot.n)) < 0


def linearize_stable_family(
    robot: Robot,
    box: UncertaintyBox,
    settings: FamilySettings | None = None,
) -> Family:
    """:func:`~scara_robust.lti.linearize.linearize_family` whose instability error also says
    which gains would fix it (from :func:`stabilizing_gains`)."""
    settings = settings or FamilySettings()
    gains = check_gains(TrackingGains.coerce(settings.gains, robot.n))
    try:
        return linearize_family(robot, box, dataclasses.replace(settings, gains=gains))
    except UnstableVertexError as exc:
        try:
            choice = stabilizing_gains(robot, box, gains, settings=settings)
            hint = f" Smallest gains that fix it: {choice.describe(robot.joint_names)}."
        except UnstableVertexError as inner:
            hint = f" Raising the gains does not fix it: {inner}"
        raise UnstableVertexError(
            f"{exc}{hint}", vertex=exc.vertex, poles=exc.poles, joint=exc.joint
        ) from None
