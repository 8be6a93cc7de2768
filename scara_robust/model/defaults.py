"""Defaults for an arm no case describes: the uncertainty box, derived from the arm itself.

* The payload mass varies by the paper's proportions, ``x [2/3, 4/3]`` (3 kg in [2, 4]).
* A joint whose URDF gives a viscous damping ``f`` varies by Table 1's proportions,
  ``x [0.4, 1.6]``.
* A joint without damping (most real URDFs have none) is never given a degenerate ``[0, 0]``
  interval. Its friction is taken as unknown in ``[0, f_max]`` with the nominal 0 that the URDF
  states (computed torque compensates none of it), where ``f_max = D_kk / T`` is the friction
  that would stop the joint, left free, with the time constant ``T`` (:data:`COAST_TIME_S`),
  ``D_kk`` its inertia at ``q = 0`` with the nominal payload. Under-compensated friction only adds
  damping, so this interval cannot make computed torque unstable.

:func:`default_box` returns the box with one sentence per derived interval, to be shown to the
user.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Robot
from .uncertainty import UncertaintyBox

__all__ = [
    "COAST_TIME_S",
    "FRICTION_SPREAD",
    "MASS_SPREAD",
    "DefaultBox",
    "default_box",
]

#: Payload mass interval as factors of the nominal (the paper's 3 kg in [2, 4]).
MASS_SPREAD = (2.0 / 3.0, 4.0 / 3.0)
#: Friction interval as factors of the URDF's nominal damping (Table 1's 0.5 in [0.2, 0.8]).
FRICTION_SPREAD = (0.4, 1.6)
#: Coast-down time constant that sets the friction range of a joint without damping [s].
COAST_TIME_S = 1.0


@dataclass(frozen=True, eq=False)
class DefaultBox:
    """The default uncertainty box of an arm and how each interval was chosen.

    Attributes
    ----------
    box
        The box (mass first, then one friction per joint in joint order).
    notes
        One sentence per interval that was derived rather than read from the URDF.
    """

    box: UncertaintyBox
    notes: tuple[str, ...]


def _unit(robot: Robot, k: int) -> str:
    return "N s/m" if robot.joints[k].type == "prismatic" else "N m s/rad"


def default_box(robot: Robot, *, coast_time_s: float = COAST_TIME_S) -> DefaultBox:
    """The uncertainty box for ``robot`` when the user gives none and no case applies.

    Parameters
    ----------
    robot
        The arm, with its payload and nominal friction.
    coast_time_s
        Coast-down time constant ``T`` that sets ``f_max = D_kk / T`` for joints without
        damping [s].
    """
    rows: list[tuple[str, float, float, float, str, int | None]] = []
    notes: list[str] = []
    if robot.payload is not None:
        m = robot.payload.mass_nominal
        rows.append(("m_payload", m, m * MASS_SPREAD[0], m * MASS_SPREAD[1], "mass", None))
    model = robot.model_with_payload()
    inertia = np.diag(pin.crba(model, model.createData(), np.zeros(model.nq)))
    bare = []
    for k, f in enumerate(robot.friction_nominal):
        name = f"Fv{k + 1}"
        if f > 0:
            rows.append(
                (name, float(f), FRICTION_SPREAD[0] * f, FRICTION_SPREAD[1] * f, "friction", k)
            )
            continue
        f_max = float(f"{inertia[k] / coast_time_s:.3g}")
        rows.append((name, 0.0, 0.0, f_max, "friction", k))
        bare.append(f"{robot.joints[k].name} in [0, {f_max:g}] {_unit(robot, k)}")
    if bare:
        notes.append(
            f"no <dynamics damping> in the URDF for {len(bare)} joint(s): their viscous friction "
            f"is taken as unknown between 0 (the URDF's value, compensated by nothing) and the "
            f"friction that stops the free joint with a {coast_time_s:g} s time constant "
            f"(inertia at q = 0 / {coast_time_s:g} s): "
            + "; ".join(bare)
            + ". Give a box (--box) with your arm's friction to change it."
        )
    return DefaultBox(UncertaintyBox.from_rows(rows), tuple(notes))
