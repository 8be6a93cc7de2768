"""Named cases: complete settings of the method on one arm (the paper's SR 60), and the default.

:func:`get_case` returns a case by name (``sr60-ismcr2018``); :func:`case_for_robot` recognises
the paper's arm by its URDF's content; :func:`resolve_case` is what the commands use: the named
case if one was asked for, else the recognised one, else the defaults derived from the arm.
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ParameterError
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from . import sr60
from .base import Case, OffsetSineReference, reference_model
from .generic import GENERIC_NAME, generic_case

__all__ = [
    "CASES",
    "GENERIC_NAME",
    "Case",
    "OffsetSineReference",
    "case_for_robot",
    "case_names",
    "get_case",
    "reference_model",
    "resolve_case",
]

#: Named cases by name.
CASES: dict[str, Callable[[], Case]] = {sr60.CASE_NAME: sr60.sr60_case}


def case_names() -> tuple[str, ...]:
    """The names :func:`get_case` accepts."""
    return tuple(CASES)


def get_case(name: str) -> Case:
    """The case called ``name``."""
    if name not in CASES:
        raise ParameterError(
            f"unknown case '{name}'; known cases: {', '.join(case_names())} (or none, for the "
            "defaults derived from the URDF)."
        )
    return CASES[name]()


def case_for_robot(robot: Robot) -> Case | None:
    """The named case whose arm ``robot`` is, recognised by the URDF's content, or ``None``."""
    return sr60.sr60_case() if sr60.is_sr60_robot(robot) else None


def resolve_case(robot: Robot, name: str | None = None, gains: TrackingGains | None = None) -> Case:
    """The case to use: ``name`` if given, else the recognised one, else the arm's defaults.

    A named case must fit the robot (same joints); ``gains`` only matter for the defaults.
    """
    case = get_case(name) if name is not None else case_for_robot(robot)
    if case is None:
        return generic_case(robot, gains)
    if case.gains.n != robot.n:
        raise ParameterError(
            f"case '{case.name}' is for a {case.gains.n}-joint arm; '{robot.name}' has {robot.n} "
            f"joints ({', '.join(robot.joint_names)})."
        )
    return case
