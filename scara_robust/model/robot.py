"""Robot layer: a URDF in Pinocchio, joint roles, payload, friction and vertex models.

Load any fixed-base URDF whose movable joints are revolute, continuous or prismatic:

>>> from scara_robust.cases import sr60 as paper
>>> from scara_robust.model import robot
>>> arm = robot.load_robot(paper.sr60_urdf_path())
>>> arm.joint_names
('joint1', 'joint2', 'joint3', 'joint4')
>>> arm.scara.is_scara
True

The :class:`Robot` keeps the arm's ``pin.Model`` *without* the payload (``arm_model``) and builds
models with a payload of any mass as copies (:meth:`Robot.model_with_payload`). A parameter vector
of an :class:`~scara_robust.uncertainty.UncertaintyBox` gives a :class:`Plant` (model + viscous
friction) with :meth:`Robot.plant`; the shared models are never mutated.

Continuous joints are modelled as unbounded revolute joints (one coordinate, ``nq == nv``), so
that every joint quantity in this package is a plain vector of length ``n``.
"""

from __future__ import annotations

import math
import warnings as _warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import ParameterError, UnsupportedJointError, URDFError
from .uncertainty import UncertaintyBox
from .urdf_safety import parse_urdf_xml, read_urdf_text, sanitize_meshes

__all__ = [
    "JointInfo",
    "LinkInfo",
    "Payload",
    "Plant",
    "Robot",
    "ScaraVerdict",
    "load_robot",
    "scara_verdict",
]

JointType = Literal["revolute", "continuous", "prismatic"]

_MOVABLE = ("revolute", "continuous", "prismatic")
_SUPPORTED = (*_MOVABLE, "fixed")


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


@dataclass(frozen=True)
class ScaraVerdict:
    """Whether the movable joints form a SCARA, and why (not)."""

    is_scara: bool
    reason: str
    order: str = ""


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
        4x4 homogeneous transform of the payload frame in the joint frame.
    mass_nominal
        Nominal mass [kg].
    com
        Centre of mass in the payload frame [m].
    inertia_per_kg
        Rotational inertia about the centre of mass divided by the mass [m^2], 3x3 symmetric.
    """

    parent_joint: str
    placement: NDArray[np.float64]
    mass_nominal: float
    com: NDArray[np.float64]
    inertia_per_kg: NDArray[np.float64]

    def __post_init__(self) -> None:
        placement = np.array(self.placement, dtype=float)
        com = np.array(self.com, dtype=float).reshape(-1)
        ipk = np.array(self.inertia_per_kg, dtype=float)
        if placement.shape != (4, 4) or not np.all(np.isfinite(placement)):
            raise ParameterError("payload placement must be a finite 4x4 homogeneous matrix.")
        rot = placement[:3, :3]
        if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
            raise ParameterError("payload placement's 3x3 block must be a rotation matrix.")
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ParameterError("payload com must be a finite 3-vector [m].")
        if ipk.shape != (3, 3) or not np.all(np.isfinite(ipk)) or not np.allclose(ipk, ipk.T):
            raise ParameterError("payload inertia_per_kg must be a finite symmetric 3x3 matrix.")
        if np.linalg.eigvalsh(ipk).min() < -1e-15:
            raise ParameterError("payload inertia_per_kg must be positive semi-definite.")
        if not (math.isfinite(self.mass_nominal) and self.mass_nominal > 0):
            raise ParameterError(f"payload mass must be > 0 kg, got {self.mass_nominal}.")
        for name, arr in (("placement", placement), ("com", com), ("inertia_per_kg", ipk)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def inertia(self, mass: float) -> pin.Inertia:
        """The payload's spatial inertia for ``mass`` [kg], in the parent joint frame."""
        if not (math.isfinite(mass) and mass > 0):
            raise ParameterError(f"payload mass must be > 0 kg, got {mass}.")
        body = pin.Inertia(float(mass), self.com.copy(), float(mass) * self.inertia_per_kg)
        return pin.SE3(self.placement.copy()).act(body)

    def with_mass(self, mass: float) -> Payload:
        """A copy with another nominal mass."""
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
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(
                parent_joint=str(d["parent_joint"]),
                placement=np.array(d["placement"], dtype=float),
                mass_nominal=float(d["mass_nominal"]),
                com=np.array(d["com"], dtype=float),
                inertia_per_kg=np.array(d["inertia_per_kg"], dtype=float),
            )
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(
                f"bad payload description ({exc}); it needs parent_joint, placement (4x4), "
                "mass_nominal, com (3) and inertia_per_kg (3x3)."
            ) from exc


@dataclass(frozen=True, eq=False)
class Plant:
    """The true plant at one parameter vector: a Pinocchio model and viscous friction.

    ``tau = M(q) qdd + n(q, qd) + friction * qd``.
    """

    model: pin.Model
    friction: NDArray[np.float64]
    params: NDArray[np.float64]

    def forward_dynamics(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        tau: NDArray[np.float64],
        data: pin.Data | None = None,
    ) -> NDArray[np.float64]:
        """Joint accelerations ``qdd`` [rad/s^2 or m/s^2] under torques ``tau`` (ABA)."""
        d = data if data is not None else self.model.createData()
        return np.array(pin.aba(self.model, d, q, qd, tau - self.friction * qd))


@dataclass(frozen=True, eq=False)
class Robot:
    """A fixed-base arm loaded from a URDF, with its payload and nominal friction.

    Build with :func:`load_robot`. The models held here are never mutated: every method that
    changes a parameter returns a new ``pin.Model``.
    """

    name: str
    urdf_path: Path
    arm_model: pin.Model
    visual_model: pin.GeometryModel | None
    joints: tuple[JointInfo, ...]
    links: tuple[LinkInfo, ...]
    friction_nominal: NDArray[np.float64]
    payload: Payload | None
    locked: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    scara: ScaraVerdict = field(default_factory=lambda: ScaraVerdict(False, "not checked"))

    @property
    def n(self) -> int:
        """Number of movable joints (length of ``q``)."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Movable joint names in ``q`` order."""
        return tuple(j.name for j in self.joints)

    def payload_joint_id(self) -> int:
        """Pinocchio joint id carrying the payload."""
        if self.payload is None:
            raise ParameterError(
                "this robot has no payload attached; pass payload=... to load_robot."
            )
        return int(self.arm_model.getJointId(self.payload.parent_joint))

    def model_with_payload(self, mass: float | None = None) -> pin.Model:
        """A copy of the arm model with the payload of ``mass`` [kg] (default: nominal)."""
        model = self.arm_model.copy()
        if self.payload is not None:
            jid = self.payload_joint_id()
            m = self.payload.mass_nominal if mass is None else mass
            model.inertias[jid] = model.inertias[jid] + self.payload.inertia(m)
        elif mass is not None:
            raise ParameterError("a payload mass was given but the robot has no payload attached.")
        return model

    @property
    def nominal_model(self) -> pin.Model:
        """The arm with the nominal payload (a new copy at each access)."""
        return self.model_with_payload()

    def plant(
        self,
        box: UncertaintyBox | None = None,
        params: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> Plant:
        """The true plant at parameter vector ``params`` of ``box`` (nominal when omitted).

        A ``mass`` parameter sets the payload mass; a ``friction`` parameter sets the viscous
        coefficient of its joint. Parameters not in the box keep their nominal values.
        """
        friction = self.friction_nominal.copy()
        mass = None
        if box is None:
            if params is not None:
                raise ParameterError("params given without the box that names them.")
            p = np.zeros(0)
        else:
            p = box.validate_vector(box.nominal if params is None else params)
            for value, par in zip(p, box.parameters, strict=True):
                if par.kind == "mass":
                    mass = float(value)
                else:
                    assert par.joint is not None  # checked by Parameter
                    if par.joint >= self.n:
                        raise ParameterError(
                            f"parameter '{par.name}' acts on joint index {par.joint}, but the "
                            f"robot has {self.n} joints ({', '.join(self.joint_names)})."
                        )
                    friction[par.joint] = value
        friction.setflags(write=False)
        p = np.array(p, dtype=float)
        p.setflags(write=False)
        return Plant(model=self.model_with_payload(mass), friction=friction, params=p)

    def check_box(self, box: UncertaintyBox) -> None:
        """Raise :class:`ParameterError` if ``box`` does not fit this robot."""
        for par in box.parameters:
            if par.kind == "friction" and par.joint is not None and par.joint >= self.n:
                raise ParameterError(
                    f"parameter '{par.name}' acts on joint index {par.joint}, but the robot has "
                    f"{self.n} joints ({', '.join(self.joint_names)})."
                )
            if par.kind == "mass" and self.payload is None:
                raise ParameterError(
                    f"parameter '{par.name}' is a payload mass but no payload is attached."
                )

    def info(self) -> dict[str, Any]:
        """The ``info --json`` document (DESIGN.md)."""
        return {
            "name": self.name,
            "urdf": str(self.urdf_path),
            "joints": [
                {
                    "name": j.name,
                    "type": j.type,
                    "axis": list(j.axis),
                    "lower": j.lower if math.isfinite(j.lower) else None,
                    "upper": j.upper if math.isfinite(j.upper) else None,
                }
                for j in self.joints
            ],
            "links": [{"name": lk.name, "mass": lk.mass} for lk in self.links],
            "is_scara": self.scara.is_scara,
            "scara_reason": self.scara.reason,
            "friction_nominal": self.friction_nominal.tolist(),
            "payload": None if self.payload is None else self.payload.to_dict(),
            "locked": list(self.locked),
            "warnings": list(self.warnings),
        }


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------


def _float_attr(el: ET.Element | None, attr: str, default: float, what: str) -> float:
    if el is None or el.get(attr) is None:
        return default
    raw = el.get(attr, "")
    try:
        value = float(raw)
    except ValueError:
        raise URDFError(f"{what}: attribute {attr}='{raw}' is not a number.") from None
    if not math.isfinite(value):
        raise URDFError(f"{what}: attribute {attr}='{raw}' is not finite.")
    return value


def _check_and_normalise_joints(
    root: ET.Element, source: str, lock: Sequence[str], allow_mimic: bool
) -> tuple[dict[str, str], list[str]]:
    """Refuse unsupported joints; rewrite continuous joints as unbounded revolute ones.

    Mimic joints are refused unless they are locked or ``allow_mimic`` is set; in both cases
    the ``<mimic>`` tag is dropped, so Pinocchio sees an independent joint.
    """
    types: dict[str, str] = {}
    notes: list[str] = []
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        jtype = joint.get("type", "")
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
        mimic = joint.find("mimic")
        if mimic is not None and (name in lock or allow_mimic):
            joint.remove(mimic)
            if name not in lock:
                notes.append(
                    f"mimic joint '{name}' is treated as an independent joint (lock it for design)"
                )
        elif mimic is not None:
            raise UnsupportedJointError(
                f"joint '{name}' in '{source}' is a mimic joint, which is not supported: lock it "
                f"(--lock {name}) together with the joint it mimics, or remove the <mimic> tag."
            )
        if jtype in _MOVABLE:
            axis = joint.find("axis")
            if axis is not None:
                xyz = axis.get("xyz", "1 0 0").split()
                try:
                    vec = np.array([float(x) for x in xyz])
                except ValueError:
                    raise URDFError(
                        f"joint '{name}': axis '{axis.get('xyz')}' is not numeric."
                    ) from None
                if vec.shape != (3,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) < 1e-12:
                    raise URDFError(f"joint '{name}': axis '{axis.get('xyz')}' is not a 3-vector.")
            dyn = joint.find("dynamics")
            damping = _float_attr(dyn, "damping", 0.0, f"joint '{name}' <dynamics>")
            if damping < 0:
                raise URDFError(
                    f"joint '{name}': negative damping {damping}; viscous friction must be >= 0."
                )
        if jtype == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", "-1e10")
            limit.set("upper", "1e10")
            limit.set("effort", limit.get("effort", "1e10"))
            limit.set("velocity", limit.get("velocity", "1e10"))
        elif jtype in ("revolute", "prismatic") and joint.find("limit") is None:
            ET.SubElement(
                joint,
                "limit",
                {"lower": "-1e10", "upper": "1e10", "effort": "1e10", "velocity": "1e10"},
            )
        types[name] = jtype
    return types, notes


def _links(root: ET.Element) -> tuple[LinkInfo, ...]:
    out = []
    for link in root.findall("link"):
        name = link.get("name", "?")
        mass_el = link.find("inertial/mass")
        mass = _float_attr(mass_el, "value", 0.0, f"link '{name}' <mass>")
        if mass < 0:
            raise URDFError(f"link '{name}' has negative mass {mass}; masses must be >= 0 kg.")
        out.append(LinkInfo(name, mass))
    return tuple(out)


def _joint_axes_base(model: pin.Model) -> list[NDArray[np.float64]]:
    """Unit axis of every movable joint in the base frame at q = 0 (from the Jacobian)."""
    data = model.createData()
    q = np.zeros(model.nq)
    pin.computeJointJacobians(model, data, q)
    axes = []
    for jid in range(1, model.njoints):
        idx = model.joints[jid].idx_v
        J = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.LOCAL)
        rot = data.oMi[jid].rotation
        col = J[:, idx]
        ang, lin = col[3:], col[:3]
        vec = ang if np.linalg.norm(ang) > 1e-12 else lin
        vec = rot @ vec
        axes.append(vec / np.linalg.norm(vec))
    return axes


def scara_verdict(joints: Sequence[JointInfo], *, tol: float = 1e-6) -> ScaraVerdict:
    """Decide whether ``joints`` form a SCARA.

    A SCARA has exactly four movable joints: three revolute (or continuous) with parallel axes and
    one prismatic with an axis parallel to them, in any order (RRPR, RRTR, RRRP, PRRR, ...).
    Anti-parallel axes count as parallel.

    Parameters
    ----------
    tol
        Tolerance on ``1 - |cos(angle)|`` between axes.
    """
    if len(joints) != 4:
        return ScaraVerdict(
            False,
            f"it has {len(joints)} movable joints and a SCARA has 4 (lock extra joints such as "
            "gripper fingers with --lock).",
        )
    letters = "".join("P" if j.type == "prismatic" else "R" for j in joints)
    n_p = letters.count("P")
    if n_p != 1:
        return ScaraVerdict(
            False,
            f"its joint sequence is {letters}; a SCARA has 3 revolute and 1 prismatic joint.",
            letters,
        )
    ref = np.array(joints[0].axis)
    for j in joints[1:]:
        c = abs(float(np.dot(ref, np.array(j.axis))))
        if 1.0 - c > tol:
            ang = math.degrees(math.acos(min(1.0, c)))
            return ScaraVerdict(
                False,
                f"the axis of joint '{j.name}' is {ang:.1f} deg away from that of joint "
                f"'{joints[0].name}'; a SCARA has all four axes parallel.",
                letters,
            )
    return ScaraVerdict(
        True,
        f"joint sequence {letters}: three parallel revolute axes and a parallel prismatic axis.",
        letters,
    )


def _default_payload(last_joint: str) -> Payload:
    """A compact 1 kg body on the last joint: the payload of an arm no case describes."""
    return Payload(
        parent_joint=last_joint,
        placement=np.eye(4),
        mass_nominal=1.0,
        com=np.zeros(3),
        inertia_per_kg=np.eye(3) * 0.05**2,
    )


def load_robot(
    urdf: str | Path,
    *,
    lock: Sequence[str] = (),
    friction: Sequence[float] | Mapping[str, float] | None = None,
    payload: Payload | Literal["default"] | None = "default",
    package_map: Mapping[str, str | Path] | None = None,
    allow_outside_paths: bool = False,
    load_visuals: bool = True,
    allow_mimic: bool = False,
    inertia_tol: float = 1e-9,
) -> Robot:
    """Load a fixed-base URDF into Pinocchio.

    Parameters
    ----------
    urdf
        Path of the URDF file.
    lock
        Names of movable joints to fix at their zero position (e.g. a gripper's fingers).
    friction
        Viscous friction per movable joint (sequence in joint order, or ``{name: value}``),
        overriding the URDF's ``<dynamics damping>``.
    payload
        The payload to attach; ``"default"`` is a compact 1 kg body on the last joint (a case
        such as the paper's SR 60 passes its own); ``None`` attaches nothing.
    package_map
        ``{package: folder}`` to resolve ``package://`` mesh URIs.
    allow_outside_paths
        Permit mesh paths outside the URDF folder and the package folders.
    load_visuals
        Build the visual ``pin.GeometryModel`` (needs meshes to load).
    allow_mimic
        Load unlocked mimic joints as independent joints (with a warning) instead of refusing
        them; meant for inspection (``info``), not for control design.
    inertia_tol
        A joint whose diagonal mass-matrix entry is below this [kg or kg m^2] at random
        configurations moves no inertia: the mass matrix is singular and loading fails.

    Raises
    ------
    URDFError, UnsupportedJointError, UnsafePathError, ParameterError
        With a message saying what is wrong and how to fix it.
    """
    path, text = read_urdf_text(urdf)
    source = str(path)
    root = parse_urdf_xml(text, source=source)
    types, notes = _check_and_normalise_joints(root, source, lock, allow_mimic)
    links = _links(root)
    if not any(t in _MOVABLE for t in types.values()):
        raise URDFError(
            f"URDF '{source}' has no movable joint (revolute, continuous or prismatic); there is "
            "nothing to control."
        )
    resolution = sanitize_meshes(root, path.parent, package_map, allow_outside=allow_outside_paths)
    xml = ET.tostring(root, encoding="unicode")
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore")
            full_model = pin.buildModelFromXML(xml)
    except (ValueError, RuntimeError) as exc:
        raise URDFError(
            f"Pinocchio cannot build a model from '{source}': {exc}. Check links, joints and "
            "inertias (each joint needs an existing parent and child link)."
        ) from exc
    full_visual = None
    if load_visuals:
        try:
            full_visual = pin.buildGeomFromUrdfString(full_model, xml, pin.GeometryType.VISUAL)
        except (ValueError, RuntimeError) as exc:
            raise URDFError(f"cannot load the visual geometry of '{source}': {exc}.") from exc

    movable_names = [full_model.names[j] for j in range(1, full_model.njoints)]
    unknown = [name for name in lock if name not in movable_names]
    if unknown:
        raise URDFError(
            f"cannot lock {unknown}: not movable joints of '{source}'. Movable joints are "
            f"{movable_names}."
        )
    if lock:
        lock_ids = [full_model.getJointId(name) for name in lock]
        q_ref = np.zeros(full_model.nq)
        if full_visual is not None:
            model, visual = pin.buildReducedModel(full_model, full_visual, lock_ids, q_ref)
        else:
            model, visual = pin.buildReducedModel(full_model, lock_ids, q_ref), None
    else:
        model, visual = full_model, full_visual
    if model.njoints <= 1:
        raise URDFError(f"locking {list(lock)} leaves no movable joint in '{source}'.")
    if model.nq != model.nv:
        raise UnsupportedJointError(
            f"'{source}' has joints with nq != nv ({model.nq} vs {model.nv}); only 1-dof "
            "revolute, continuous and prismatic joints are supported."
        )

    axes = _joint_axes_base(model)
    joints = []
    for jid in range(1, model.njoints):
        name = model.names[jid]
        idx = model.joints[jid].idx_q
        jtype = types.get(name, "revolute")
        lo = float(model.lowerPositionLimit[idx])
        hi = float(model.upperPositionLimit[idx])
        if jtype == "continuous" or abs(lo) >= 1e9:
            lo = -math.inf
        if jtype == "continuous" or abs(hi) >= 1e9:
            hi = math.inf
        joints.append(
            JointInfo(
                name=name,
                type=jtype,  # type: ignore[arg-type]
                axis=(float(axes[jid - 1][0]), float(axes[jid - 1][1]), float(axes[jid - 1][2])),
                index=int(idx),
                lower=lo,
                upper=hi,
            )
        )
    names = [j.name for j in joints]

    fric = np.array(model.damping, dtype=float).copy()
    if friction is not None:
        if isinstance(friction, Mapping):
            for key, value in friction.items():
                if key not in names:
                    raise ParameterError(
                        f"friction given for unknown joint '{key}'; joints: {names}."
                    )
                fric[names.index(key)] = float(value)
        else:
            arr = np.asarray(friction, dtype=float)
            if arr.shape != (len(names),):
                raise ParameterError(
                    f"friction has {arr.size} entries, the robot has {len(names)} joints ({names})."
                )
            fric = arr.copy()
    if not np.all(np.isfinite(fric)) or np.any(fric < 0):
        raise ParameterError(f"viscous friction must be finite and >= 0, got {fric.tolist()}.")
    fric.setflags(write=False)

    if payload == "default":
        payload_obj: Payload | None = _default_payload(names[-1])
    else:
        payload_obj = payload  # type: ignore[assignment]
    if payload_obj is not None and payload_obj.parent_joint not in names:
        raise ParameterError(
            f"payload parent joint '{payload_obj.parent_joint}' is not a movable joint; "
            f"choose one of {names}."
        )

    name = root.get("name", path.stem)
    robot = Robot(
        name=name,
        urdf_path=path,
        arm_model=model,
        visual_model=visual,
        joints=tuple(joints),
        links=links,
        friction_nominal=fric,
        payload=payload_obj,
        locked=tuple(lock),
        warnings=(*notes, *resolution.warnings),
        scara=scara_verdict(joints),
    )
    _check_inertia(robot, inertia_tol)
    return robot


def _check_inertia(robot: Robot, tol: float) -> None:
    """Refuse a model whose mass matrix is singular (a joint that moves no inertia)."""
    model = robot.model_with_payload()
    data = model.createData()
    rng = np.random.default_rng(12345)
    for trial in range(3):
        q = np.zeros(model.nq) if trial == 0 else rng.uniform(-1.0, 1.0, model.nq)
        M = pin.crba(model, data, q)
        diag = np.diag(M)
        bad = [robot.joints[i].name for i in range(robot.n) if diag[i] < tol]
        if bad:
            raise URDFError(
                f"joint(s) {bad} of '{robot.urdf_path}' move no inertia, so the mass matrix is "
                "singular: give the links they move an <inertial> with mass and inertia, attach a "
                "payload to them, or lock them (--lock)."
            )
        M = 0.5 * (M + M.T)
        if np.linalg.eigvalsh(M).min() <= tol * max(1.0, float(np.max(diag))):
            raise URDFError(
                f"the mass matrix of '{robot.urdf_path}' is singular at q = {q.round(3).tolist()}: "
                "some joint moves no inertia of its own; add inertials or lock the joint."
            )
