"""The SCARA verdict: do the movable joints form a SCARA, and why (not)?

A SCARA has four movable joints, three revolute (or continuous) and one prismatic, in any order,
with all four axes parallel (anti-parallel counts as parallel). Hand-written URDFs round their
angles (``rpy="3.14 0 0"``, ``1.5708``), so axes count as parallel within a tolerance; the
verdict states the largest deviation found. The verdict never changes the dynamics: the model
uses the URDF exactly as written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from ..errors import ParameterError
from .joints import JointInfo

__all__ = ["DEFAULT_AXIS_TOLERANCE_DEG", "ScaraVerdict", "axis_angle_deg", "scara_verdict"]

#: Default tolerance on the angle between axes [deg]: accepts the round-off of hand-written
#: ``rpy`` values (3.14 for pi is 0.09 deg off, 1.57 for pi/2 is 0.05 deg off).
DEFAULT_AXIS_TOLERANCE_DEG = 0.5


@dataclass(frozen=True)
class ScaraVerdict:
    """Whether the movable joints form a SCARA, and why (not).

    Attributes
    ----------
    is_scara
        The verdict.
    reason
        One sentence.
    order
        Joint letters in ``q`` order (``"RRPR"``); empty when the count is wrong.
    max_deviation_deg
        Largest angle between two joint axes, anti-parallel folded onto parallel [deg]
        (``nan`` when the axes were not compared).
    tolerance_deg
        The tolerance used [deg].
    """

    is_scara: bool
    reason: str
    order: str = ""
    max_deviation_deg: float = math.nan
    tolerance_deg: float = DEFAULT_AXIS_TOLERANCE_DEG


def axis_angle_deg(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle between two axes as lines [deg], in ``[0, 90]`` (anti-parallel gives 0)."""
    u = np.asarray(a, dtype=float)
    v = np.asarray(b, dtype=float)
    # atan2 of |u x v| and |u . v| stays accurate near 0, where acos loses half the digits
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(u, v))), abs(float(u @ v))))


def scara_verdict(
    joints: Sequence[JointInfo], *, tolerance_deg: float = DEFAULT_AXIS_TOLERANCE_DEG
) -> ScaraVerdict:
    """Decide whether ``joints`` form a SCARA.

    Parameters
    ----------
    joints
        The movable joints in ``q`` order (axes in the base frame at ``q = 0``).
    tolerance_deg
        Largest angle between any two axes that still counts as parallel [deg], in ``[0, 45)``.
    """
    if not (isinstance(tolerance_deg, (int, float)) and 0 <= tolerance_deg < 45):
        raise ParameterError(
            f"axis tolerance must be in [0, 45) deg, got {tolerance_deg!r}; the default is "
            f"{DEFAULT_AXIS_TOLERANCE_DEG} deg."
        )
    tol = float(tolerance_deg)
    if len(joints) != 4:
        return ScaraVerdict(
            False,
            f"it has {len(joints)} movable joints and a SCARA has 4 (lock extra joints such as "
            "gripper fingers with --lock).",
            tolerance_deg=tol,
        )
    letters = "".join("P" if j.type == "prismatic" else "R" for j in joints)
    if letters.count("P") != 1:
        return ScaraVerdict(
            False,
            f"its joint sequence is {letters}; a SCARA has 3 revolute and 1 prismatic joint.",
            letters,
            tolerance_deg=tol,
        )
    worst, pair = -1.0, (joints[0], joints[1])
    for a, b in combinations(joints, 2):
        angle = axis_angle_deg(a.axis, b.axis)
        if angle > worst + 1e-9:  # ties: the first pair, nearest the base
            worst, pair = angle, (a, b)
    if worst > tol:
        return ScaraVerdict(
            False,
            f"the axis of joint '{pair[1].name}' is {worst:.3g} deg away from that of joint "
            f"'{pair[0].name}' (tolerance {tol:g} deg, --axis-tolerance-deg); a SCARA has all "
            "four axes parallel.",
            letters,
            worst,
            tol,
        )
    return ScaraVerdict(
        True,
        f"joint sequence {letters}: three parallel revolute axes and a parallel prismatic axis "
        f"(largest deviation {worst:.2g} deg, tolerance {tol:g} deg).",
        letters,
        worst,
        tol,
    )
