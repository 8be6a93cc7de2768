"""The setting of a design: which case applies, and the box, gains and weights it gives.

The user's choices win; what they leave open comes from the case (named with ``case=``, or
recognised from the URDF's content), or from the defaults derived from the arm. Every choice that
was not the user's is said in ``notes``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..cases import GENERIC_NAME, Case, reference_model, resolve_case
from ..cases.generic import generic_case
from ..errors import NotScaraError
from ..lti.gains import GainsChoice, check_gains, ctc_stable, stabilizing_gains
from ..lti.linearize import FamilySettings
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from ..model.uncertainty import UncertaintyBox
from ..synthesis.weights import PerformanceWeights

__all__ = ["Setting", "resolve_setting"]


@dataclass(frozen=True, eq=False)
class Setting:
    """What a design run works with.

    Attributes
    ----------
    robot
        The arm, with the case's payload where the user gave none.
    case
        The case that supplied the defaults.
    box, gains, weights
        The uncertainty box, tracking gains and performance weights.
    gains_choice
        What ``gains="auto"`` found, or ``None``.
    notes
        One sentence per choice the user did not make.
    """

    robot: Robot
    case: Case
    box: UncertaintyBox
    gains: TrackingGains
    weights: PerformanceWeights
    gains_choice: GainsChoice | None
    notes: tuple[str, ...]


def _check_scara(robot: Robot, force: bool) -> list[str]:
    if robot.scara.is_scara:
        return []
    if not force:
        raise NotScaraError(
            f"'{robot.source}' is not a SCARA: {robot.scara.reason} Pass force=True (CLI --force) "
            "to design anyway."
        )
    note = f"not a SCARA ({robot.scara.reason}); designing anyway (force)"
    if robot.n > 4:
        note += (
            f": the {robot.n} joints get the generic per-joint weights; pass weights per joint "
            "(DesignSettings.weights) to choose them, or lock the joints you do not control "
            "(--lock)"
        )
    return [note]


def _m_note(weights: PerformanceWeights, gains: TrackingGains) -> list[str]:
    """A note when ``M`` is not ``G0`` of the gains (the error then contains ``G0 - M``)."""
    s = np.array([0.1j, 1j, 10j])
    for k, (M, ref) in enumerate(zip(weights.M, reference_model(gains), strict=True)):
        g0 = ref[0][0] / (s**2 + ref[1][1] * s + ref[1][2])
        if not np.allclose(np.asarray(M(s)).reshape(-1), g0, rtol=1e-6, atol=1e-12):
            return [
                f"the reference model M differs from G0 = lambda0/(s^2 + lambda1 s + lambda0) of "
                f"the tracking gains (first on joint {k + 1}): the error against M r then "
                "contains G0 - M besides the uncertainty; leave M out to have it follow the gains"
            ]
    return []


def resolve_setting(
    robot: Robot,
    box: UncertaintyBox | None,
    *,
    case: str | None = None,
    gains: TrackingGains | Literal["auto"] | None = None,
    weights: PerformanceWeights | None = None,
    force: bool = False,
    family: FamilySettings | None = None,
) -> Setting:
    """The setting of a design (see the module docstring).

    ``gains="auto"`` starts from the case's gains and raises the bandwidth of the joints that
    need it until computed torque is stable with margin at every vertex of ``family``'s grid.
    """
    notes = _check_scara(robot, force)
    chosen = resolve_case(robot, case, gains if isinstance(gains, TrackingGains) else None)
    if chosen.payload is not None and robot.payload_is_default:
        robot = robot.with_payload(chosen.payload)
    if chosen.name != GENERIC_NAME:
        how = "named" if case else "recognised from the URDF's content"
        notes.append(f"case '{chosen.name}' ({how}): {chosen.title}")
    box = chosen.box if box is None else box
    if box is chosen.box:
        notes.extend(chosen.notes)
    robot.check_box(box)
    choice = None
    fam = dataclasses.replace(family or FamilySettings(), gains=None)
    if (
        gains is None
        and chosen.name == GENERIC_NAME
        and not ctc_stable(robot, box, chosen.gains, fam)
    ):
        gains = "auto"
        notes.append(
            "the default gains leave computed torque unstable at some vertex (friction "
            "over-compensation on a light joint), so the smallest stable gains are chosen as with "
            "gains='auto' (--gains auto); give --lambda0/--lambda1 to choose them yourself"
        )
    if isinstance(gains, str):
        choice = stabilizing_gains(robot, box, chosen.gains, settings=fam)
        notes.append(f"gains auto: {choice.describe(robot.joint_names)}")
        g = choice.gains
    else:
        g = check_gains(TrackingGains.coerce(chosen.gains if gains is None else gains, robot.n))
    if chosen.name == GENERIC_NAME:  # the generic weights sit at each joint's bandwidth
        chosen = generic_case(robot, g)
    w = chosen.weights(g) if weights is None else weights
    notes.extend(_m_note(w, g))
    return Setting(robot, chosen, box, g, w, choice, tuple(notes))
