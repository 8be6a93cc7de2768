"""The payload: a rigid body fixed to one joint's body, of uncertain mass.

The arm's URDF does not contain the payload; :class:`Payload` describes it (frame, centre of mass,
rotational inertia per kilogram) so that a model with any payload mass can be built as a copy.
:func:`default_payload` is the body used for an arm no case describes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = [
    "DEFAULT_PAYLOAD_FRACTION",
    "DEFAULT_PAYLOAD_RADIUS_OF_GYRATION",
    "MAX_PAYLOAD_MASS_KG",
    "Payload",
    "default_payload",
]

#: Largest payload mass accepted [kg]: a SCARA carries a few kilograms, heavy arms a few hundred.
MAX_PAYLOAD_MASS_KG = 1e4

#: Default payload mass as a share of the mass of the arm's links (the SR 60 of the paper
#: carries 3 kg on 30 kg of moving links).
DEFAULT_PAYLOAD_FRACTION = 0.1

#: Radius of gyration of the default payload about its centre of mass [m]: a compact gripper load.
DEFAULT_PAYLOAD_RADIUS_OF_GYRATION = 0.05


def _check_mass(mass: object, what: str = "payload mass") -> float:
    if isinstance(mass, bool) or not isinstance(mass, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{what} must be a number [kg], got {mass!r}.")
    value = float(mass)
    if not (math.isfinite(value) and 0 < value <= MAX_PAYLOAD_MASS_KG):
        raise ParameterError(f"{what} must be in (0, {MAX_PAYLOAD_MASS_KG:g}] kg, got {value:g}.")
    return value


def _matrix(value: object, shape: tuple[int, ...], what: str) -> NDArray[np.float64]:
    """A finite float array of ``shape`` from plain data; booleans are not numbers."""

    def has_bool(v: object) -> bool:
        if isinstance(v, (bool, np.bool_)):
            return True
        return isinstance(v, (list, tuple)) and any(has_bool(x) for x in v)

    if has_bool(value) or isinstance(value, str):
        raise ParameterError(f"payload {what} must hold numbers, got {value!r}.")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"payload {what} must hold numbers ({exc}).") from None
    if arr.shape != shape and arr.size == math.prod(shape) and len(shape) == 1:
        arr = arr.reshape(shape)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        dims = "x".join(str(s) for s in shape)
        raise ParameterError(
            f"payload {what} must be a finite {dims} array, got shape {arr.shape}."
        )
    return arr


@dataclass(frozen=True, eq=False)
class Payload:
    """A rigid payload fixed to a joint's body.

    The body is ``pin.Inertia(m, com, m * inertia_per_kg)`` expressed in the frame ``placement``
    relative to the frame of ``parent_joint``.

    Attributes
    ----------
    parent_joint
        Name of the joint whose body carries the payload.
    placement
        4x4 homogeneous transform of the payload frame in the joint frame [m].
    mass_nominal
        Nominal mass [kg], in ``(0, MAX_PAYLOAD_MASS_KG]``.
    com
        Centre of mass in the payload frame [m].
    inertia_per_kg
        Rotational inertia about the centre of mass divided by the mass [m^2], 3x3 symmetric
        positive semi-definite, satisfying the triangle inequalities of a rigid body.
    """

    parent_joint: str
    placement: NDArray[np.float64]
    mass_nominal: float
    com: NDArray[np.float64]
    inertia_per_kg: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not isinstance(self.parent_joint, str) or not self.parent_joint:
            raise ParameterError("payload parent_joint must be a joint name (a string).")
        placement = _matrix(self.placement, (4, 4), "placement")
        com = _matrix(self.com, (3,), "com")
        ipk = _matrix(self.inertia_per_kg, (3, 3), "inertia_per_kg")
        rot = placement[:3, :3]
        if (
            not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9)
            or np.linalg.det(rot) < 0
            or not np.allclose(placement[3], [0, 0, 0, 1])
        ):
            raise ParameterError(
                "payload placement must be a homogeneous transform: a rotation matrix in the "
                "3x3 block and [0, 0, 0, 1] as the last row."
            )
        if np.abs(com).max() > 1e3 or np.abs(placement[:3, 3]).max() > 1e3:
            raise ParameterError("payload com and placement offsets must be within 1000 m.")
        if not np.allclose(ipk, ipk.T):
            raise ParameterError("payload inertia_per_kg must be symmetric.")
        principal = np.linalg.eigvalsh(0.5 * (ipk + ipk.T))
        scale = max(float(principal.max()), 1e-300)
        if principal.min() < -1e-12 * scale or principal.max() > 1e6:
            raise ParameterError(
                "payload inertia_per_kg must be positive semi-definite with entries below "
                f"1e6 m^2, got principal values {principal.tolist()}."
            )
        a, b, c = principal
        if a + b < c * (1 - 1e-9) - 1e-15:
            raise ParameterError(
                f"payload inertia_per_kg violates the triangle inequality of a rigid body "
                f"({a:g} + {b:g} < {c:g}); check the principal values."
            )
        object.__setattr__(self, "mass_nominal", _check_mass(self.mass_nominal))
        for name, arr in (("placement", placement), ("com", com), ("inertia_per_kg", ipk)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def inertia(self, mass: float) -> pin.Inertia:
        """The payload's spatial inertia for ``mass`` [kg], in the parent joint frame."""
        m = _check_mass(mass)
        body = pin.Inertia(m, self.com.copy(), m * self.inertia_per_kg)
        return pin.SE3(self.placement.copy()).act(body)

    def with_mass(self, mass: float) -> Payload:
        """A copy with another nominal mass [kg]."""
        return Payload(self.parent_joint, self.placement, mass, self.com, self.inertia_per_kg)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form used in ``design.json`` and ``info --json``."""
        return {
            "parent_joint": self.parent_joint,
            "placement": self.placement.tolist(),
            "mass_nominal": float(self.mass_nominal),
            "com": self.com.tolist(),
            "inertia_per_kg": self.inertia_per_kg.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Payload:
        """Inverse of :meth:`to_dict`; any malformed document raises :class:`ParameterError`."""
        if not isinstance(d, Mapping):
            raise ParameterError(f"a payload description must be a JSON object, got {d!r:.80}.")
        keys = ("parent_joint", "placement", "mass_nominal", "com", "inertia_per_kg")
        missing = [k for k in keys if k not in d]
        if missing:
            raise ParameterError(
                f"payload description lacks {missing}; it needs parent_joint, placement (4x4), "
                "mass_nominal [kg], com (3) [m] and inertia_per_kg (3x3) [m^2]."
            )
        return cls(
            parent_joint=d["parent_joint"],
            placement=d["placement"],
            mass_nominal=d["mass_nominal"],
            com=d["com"],
            inertia_per_kg=d["inertia_per_kg"],
        )


def default_payload(parent_joint: str, arm_mass: float) -> Payload:
    """The payload of an arm no case describes.

    A compact body (radius of gyration :data:`DEFAULT_PAYLOAD_RADIUS_OF_GYRATION`) at the origin
    of ``parent_joint``'s frame, of mass :data:`DEFAULT_PAYLOAD_FRACTION` times ``arm_mass``
    (rounded to two significant digits; 1 kg when the arm's links carry no mass).

    Parameters
    ----------
    parent_joint
        The joint carrying it (the last joint of the chain: the tool).
    arm_mass
        Mass of the links the joints move [kg].
    """
    mass = DEFAULT_PAYLOAD_FRACTION * float(arm_mass)
    if not (math.isfinite(mass) and mass > 0):
        mass = 1.0
    mass = float(f"{mass:.2g}")
    return Payload(
        parent_joint=parent_joint,
        placement=np.eye(4),
        mass_nominal=mass,
        com=np.zeros(3),
        inertia_per_kg=np.eye(3) * DEFAULT_PAYLOAD_RADIUS_OF_GYRATION**2,
    )
