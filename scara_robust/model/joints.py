"""Joints and links of a URDF: what the package supports, and what it reports about them.

Movable joints may be revolute, continuous or prismatic; fixed joints are folded into their
parent. Continuous joints become unbounded revolute joints (one coordinate, ``nq == nv``), so
that every joint quantity in this package is a plain vector of length ``n``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import UnsupportedJointError, URDFError
from .urdf_check import PhysicalLimits, float_attr, vector_attr

__all__ = [
    "MOVABLE",
    "JointInfo",
    "JointType",
    "LinkInfo",
    "joint_axes_base",
    "joint_infos",
    "links_of",
    "normalise_joints",
]

JointType = Literal["revolute", "continuous", "prismatic"]

MOVABLE = ("revolute", "continuous", "prismatic")
_SUPPORTED = (*MOVABLE, "fixed")
#: Position limit written for joints without one (Pinocchio needs finite numbers) [rad or m].
_UNBOUNDED = 1e10


@dataclass(frozen=True)
class JointInfo:
    """A movable joint of the model.

    Attributes
    ----------
    name
        URDF joint name.
    type
        ``"revolute"``, ``"continuous"`` or ``"prismatic"`` (as written in the URDF).
    axis
        Unit axis in the base frame at the zero configuration.
    index
        Position in ``q`` (and ``v``), 0-based.
    lower, upper
        Position limits [rad or m] (``-inf``/``inf`` for continuous joints).
    """

    name: str
    type: JointType
    axis: tuple[float, float, float]
    index: int
    lower: float
    upper: float


@dataclass(frozen=True)
class LinkInfo:
    """A URDF link with its mass [kg] (0 for links without ``<inertial>``)."""

    name: str
    mass: float


def _check_type(name: str, jtype: str, source: str) -> None:
    if jtype in ("floating", "planar"):
        raise UnsupportedJointError(
            f"joint '{name}' in '{source}' is of type '{jtype}': only fixed-base arms are "
            "supported. Remove the floating/planar joint (the base is fixed to the world)."
        )
    if jtype not in _SUPPORTED:
        raise UnsupportedJointError(
            f"joint '{name}' in '{source}' has unsupported type '{jtype}'; supported are "
            f"{', '.join(_SUPPORTED)}."
        )


def _drop_mimic(joint: ET.Element, name: str, source: str, lock: Sequence[str], allow: bool) -> str:
    """Remove a ``<mimic>`` tag the user accepted; refuse it otherwise. Returns a note or ``""``."""
    mimic = joint.find("mimic")
    if mimic is None:
        return ""
    if name not in lock and not allow:
        raise UnsupportedJointError(
            f"joint '{name}' in '{source}' is a mimic joint, which is not supported: lock it "
            f"(--lock {name}) together with the joint it mimics, or remove the <mimic> tag."
        )
    joint.remove(mimic)
    if name in lock:
        return ""
    return f"mimic joint '{name}' is treated as an independent joint (lock it for design)"


def _check_movable(joint: ET.Element, name: str, limits: PhysicalLimits) -> None:
    axis = joint.find("axis")
    vec = vector_attr(axis, "xyz", (1, 0, 0), f"joint '{name}' <axis>")
    if np.linalg.norm(vec) < 1e-12:
        raise URDFError(f"joint '{name}': axis {vec.tolist()} is zero; give a direction.")
    damping = float_attr(joint.find("dynamics"), "damping", 0.0, f"joint '{name}' <dynamics>")
    if damping < 0:
        raise URDFError(
            f"joint '{name}': negative damping {damping}; viscous friction must be >= 0."
        )
    if damping > limits.max_damping:
        raise URDFError(
            f"joint '{name}': damping {damping:g} is beyond the valid range [0, "
            f"{limits.max_damping:g}]."
        )
    limit = joint.find("limit")
    lo = float_attr(limit, "lower", 0.0, f"joint '{name}' <limit>")
    hi = float_attr(limit, "upper", 0.0, f"joint '{name}' <limit>")
    if lo > hi:
        raise URDFError(f"joint '{name}': limit lower {lo:g} > upper {hi:g}; swap them.")


def _unbounded_limit(joint: ET.Element, jtype: str) -> None:
    """Continuous joints become unbounded revolute ones; a missing ``<limit>`` is unbounded."""
    limit = joint.find("limit")
    if limit is None:
        limit = ET.SubElement(joint, "limit", {"lower": str(-_UNBOUNDED), "upper": str(_UNBOUNDED)})
    if jtype == "continuous":
        joint.set("type", "revolute")
        limit.set("lower", str(-_UNBOUNDED))
        limit.set("upper", str(_UNBOUNDED))
    limit.set("effort", limit.get("effort", str(_UNBOUNDED)))
    limit.set("velocity", limit.get("velocity", str(_UNBOUNDED)))


def normalise_joints(
    root: ET.Element,
    source: str,
    lock: Sequence[str],
    *,
    allow_mimic: bool = False,
    limits: PhysicalLimits | None = None,
) -> tuple[dict[str, str], tuple[str, ...]]:
    """Refuse unsupported joints and rewrite the tree into what Pinocchio should load.

    Continuous joints become unbounded revolute ones. Mimic joints are refused unless they are
    locked or ``allow_mimic`` is set; in both cases the ``<mimic>`` tag is dropped, so Pinocchio
    sees an independent joint.

    Returns
    -------
    types, notes
        The type of every joint as written in the URDF (by name), and warnings.
    """
    limits = PhysicalLimits() if limits is None else limits
    types: dict[str, str] = {}
    notes: list[str] = []
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        jtype = joint.get("type", "")
        _check_type(name, jtype, source)
        note = _drop_mimic(joint, name, source, lock, allow_mimic)
        if note:
            notes.append(note)
        if jtype in MOVABLE:
            _check_movable(joint, name, limits)
            _unbounded_limit(joint, jtype)
        types[name] = jtype
    return types, tuple(notes)


def links_of(root: ET.Element) -> tuple[LinkInfo, ...]:
    """Every link with its mass [kg] (the tree was checked by ``check_urdf_tree``)."""
    out = []
    for link in root.findall("link"):
        name = link.get("name", "?")
        mass = float_attr(link.find("inertial/mass"), "value", 0.0, f"link '{name}' <mass>")
        if mass < 0:
            raise URDFError(f"link '{name}' has negative mass {mass}; masses must be >= 0 kg.")
        out.append(LinkInfo(name, mass))
    return tuple(out)


def joint_axes_base(model: pin.Model) -> list[NDArray[np.float64]]:
    """Unit axis of every movable joint in the base frame at q = 0 (from the Jacobian)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, np.zeros(model.nq))
    axes = []
    for jid in range(1, model.njoints):
        J = np.asarray(pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)).reshape(
            6, -1
        )
        col = J[:, model.joints[jid].idx_v]
        ang, lin = col[3:], col[:3]
        vec = data.oMi[jid].rotation @ (ang if np.linalg.norm(ang) > 1e-12 else lin)
        axes.append(vec / np.linalg.norm(vec))
    return axes


def joint_infos(model: pin.Model, types: dict[str, str]) -> tuple[JointInfo, ...]:
    """The movable joints of a (reduced) model, with their URDF types, axes and limits."""
    axes = joint_axes_base(model)
    joints = []
    for jid in range(1, model.njoints):
        name = model.names[jid]
        idx = model.joints[jid].idx_q
        jtype = types.get(name, "revolute")
        lo = float(model.lowerPositionLimit[idx])
        hi = float(model.upperPositionLimit[idx])
        axis = axes[jid - 1]
        joints.append(
            JointInfo(
                name=name,
                type=jtype,  # type: ignore[arg-type]
                axis=(float(axis[0]), float(axis[1]), float(axis[2])),
                index=int(idx),
                lower=-math.inf if jtype == "continuous" or abs(lo) >= 1e9 else lo,
                upper=math.inf if jtype == "continuous" or abs(hi) >= 1e9 else hi,
            )
        )
    return tuple(joints)
