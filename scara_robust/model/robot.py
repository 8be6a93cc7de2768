"""The robot: a URDF in Pinocchio, with its payload, its friction and its vertex models.

Load any fixed-base URDF whose movable joints are revolute, continuous or prismatic:

>>> from scara_robust.cases import sr60 as paper
>>> from scara_robust.model import robot
>>> arm = robot.load_robot(paper.sr60_urdf_path())
>>> arm.joint_names
('joint1', 'joint2', 'joint3', 'joint4')
>>> arm.scara.is_scara
True

:func:`load_robot` runs named steps: read the source (:mod:`~scara_robust.model.sources`), parse
it safely and check the tree (:mod:`~scara_robust.model.urdf_check`), normalise the joints,
resolve the meshes (visuals only), build the Pinocchio models, lock joints, attach the payload
and friction. Its knobs travel in :class:`LoadOptions`.

The :class:`Robot` keeps the arm's ``pin.Model`` *without* the payload (``arm_model``) and builds
models with a payload of any mass as copies (:meth:`Robot.model_with_payload`). A parameter vector
of an :class:`~scara_robust.model.uncertainty.UncertaintyBox` gives a :class:`Plant` (model +
viscous friction) with :meth:`Robot.plant`; the models held are never mutated.
"""

from __future__ import annotations

import dataclasses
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
from .joints import MOVABLE, JointInfo, LinkInfo, joint_infos, links_of, normalise_joints
from .packages import PackageResolver
from .payload import Payload, default_payload
from .sources import UrdfSource, read_urdf_source
from .uncertainty import UncertaintyBox
from .urdf_check import PhysicalLimits, check_urdf_tree
from .urdf_safety import MeshResolution, content_sha256, parse_urdf_xml, sanitize_meshes
from .verdict import DEFAULT_AXIS_TOLERANCE_DEG, ScaraVerdict, scara_verdict

__all__ = [
    "JointInfo",
    "LinkInfo",
    "LoadOptions",
    "Payload",
    "Plant",
    "Robot",
    "ScaraVerdict",
    "load_robot",
    "scara_verdict",
]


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

    Attributes
    ----------
    urdf_path
        The URDF file (``None`` for a URDF string).
    source
        How the URDF was named (a path, ``example-robot-data:ur5``, ``<URDF string>``).
    urdf_sha256
        sha256 of the URDF text as read [hex].
    content_sha256
        sha256 of its content, blind to comments and formatting
        (:func:`~scara_robust.model.urdf_safety.content_sha256`).
    package_roots
        The folders the URDF's ``package://`` names resolved to.
    urdf_text
        The URDF text as read (for xacro: as expanded).
    payload_is_default
        Whether the payload is the generic default (``payload="default"``), which a case may
        replace by its own.
    """

    name: str
    urdf_path: Path | None
    arm_model: pin.Model
    visual_model: pin.GeometryModel | None
    joints: tuple[JointInfo, ...]
    links: tuple[LinkInfo, ...]
    friction_nominal: NDArray[np.float64]
    payload: Payload | None
    locked: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    scara: ScaraVerdict = field(default_factory=lambda: ScaraVerdict(False, "not checked"))
    source: str = ""
    urdf_sha256: str = ""
    content_sha256: str = ""
    package_roots: Mapping[str, Path] = field(default_factory=dict)
    urdf_text: str = field(default="", repr=False)
    payload_is_default: bool = False

    @property
    def n(self) -> int:
        """Number of movable joints (length of ``q``)."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Movable joint names in ``q`` order."""
        return tuple(j.name for j in self.joints)

    def with_payload(self, payload: Payload | None) -> Robot:
        """The same arm with another payload (``None``: none)."""
        if payload is not None and payload.parent_joint not in self.joint_names:
            raise ParameterError(
                f"payload parent joint '{payload.parent_joint}' is not a movable joint; "
                f"choose one of {list(self.joint_names)}."
            )
        robot = dataclasses.replace(self, payload=payload, payload_is_default=False)
        _check_inertia(robot, 1e-9)
        return robot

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

    @property
    def arm_mass(self) -> float:
        """Mass of the links the joints move, payload excluded [kg]."""
        data = self.arm_model.createData()
        pin.computeSubtreeMasses(self.arm_model, data)
        return float(data.mass[1]) if self.arm_model.njoints > 1 else 0.0

    def info(self) -> dict[str, Any]:
        """The ``info --json`` document (``docs/contracts.md``)."""
        return {
            "name": self.name,
            "urdf": self.source or str(self.urdf_path),
            "sha256": self.urdf_sha256,
            "content_sha256": self.content_sha256,
            "package_roots": {k: str(v) for k, v in self.package_roots.items()},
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
            "scara_max_deviation_deg": None
            if math.isnan(self.scara.max_deviation_deg)
            else self.scara.max_deviation_deg,
            "axis_tolerance_deg": self.scara.tolerance_deg,
            "friction_nominal": self.friction_nominal.tolist(),
            "payload": None if self.payload is None else self.payload.to_dict(),
            "locked": list(self.locked),
            "warnings": list(self.warnings),
        }


@dataclass(frozen=True)
class LoadOptions:
    """How :func:`load_robot` reads a URDF and what it attaches.

    Attributes
    ----------
    lock
        Names of movable joints to fix at their zero position (e.g. a gripper's fingers).
    friction
        Viscous friction per movable joint (sequence in joint order, or ``{name: value}``)
        [N m s/rad or N s/m], overriding the URDF's ``<dynamics damping>``.
    payload
        The payload to attach; ``"default"`` is :func:`~scara_robust.model.payload.default_payload`
        on the last joint (a case such as the paper's SR 60 passes its own); ``None`` attaches
        nothing.
    package_map
        ``{package: folder}`` for ``package://`` URIs; other packages are found as ROS finds them
        (:class:`~scara_robust.model.packages.PackageResolver`).
    allow_outside_paths
        Permit mesh paths outside the URDF folder and the package folders.
    load_visuals
        Build the visual ``pin.GeometryModel`` (reads the meshes). Without it no mesh is read and
        no mesh problem is more than a warning.
    allow_mimic
        Load unlocked mimic joints as independent joints (with a warning) instead of refusing
        them; meant for inspection (``info``), not for control design.
    allow_xacro
        Expand ``.xacro`` input with the ``xacro`` package (it evaluates expressions).
    base_dir
        Folder that the relative mesh paths of a URDF string refer to (default: current folder).
    axis_tolerance_deg
        Tolerance of the SCARA verdict on the angle between axes [deg].
    inertia_tol
        A joint whose diagonal mass-matrix entry is below this [kg or kg m^2] at random
        configurations moves no inertia: the mass matrix is singular and loading fails.
    limits
        Largest physically sensible numbers in the URDF.
    environ
        Environment for ``ROS_PACKAGE_PATH`` / ``AMENT_PREFIX_PATH`` (default ``os.environ``).
    """

    lock: Sequence[str] = ()
    friction: Sequence[float] | Mapping[str, float] | None = None
    payload: Payload | Literal["default"] | None = "default"
    package_map: Mapping[str, str | Path] | None = None
    allow_outside_paths: bool = False
    load_visuals: bool = True
    allow_mimic: bool = False
    allow_xacro: bool = False
    base_dir: str | Path | None = None
    axis_tolerance_deg: float = DEFAULT_AXIS_TOLERANCE_DEG
    inertia_tol: float = 1e-9
    limits: PhysicalLimits = field(default_factory=PhysicalLimits)
    environ: Mapping[str, str] | None = None


def _options(options: LoadOptions | None, overrides: Mapping[str, Any]) -> LoadOptions:
    opts = LoadOptions() if options is None else options
    known = {f.name for f in dataclasses.fields(LoadOptions)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise TypeError(f"load_robot() got unexpected keyword arguments {unknown}")
    if overrides:
        opts = dataclasses.replace(opts, **overrides)
    if isinstance(opts.lock, str):
        opts = dataclasses.replace(opts, lock=(opts.lock,))
    return dataclasses.replace(opts, lock=tuple(opts.lock))


def _build_models(
    xml: str, source: str, load_visuals: bool
) -> tuple[pin.Model, pin.GeometryModel | None, tuple[str, ...]]:
    """Pinocchio models from checked XML; a mesh that cannot be read becomes a warning."""
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore")
            model = pin.buildModelFromXML(xml)
    except (ValueError, RuntimeError) as exc:
        raise URDFError(
            f"Pinocchio cannot build a model from '{source}': {exc}. Check links, joints and "
            "inertias (each joint needs an existing parent and child link)."
        ) from exc
    if not load_visuals:
        return model, None, ()
    try:
        return model, pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL), ()
    except (ValueError, RuntimeError) as exc:
        first_error = str(exc)
    root = ET.fromstring(xml)  # our own serialisation of a checked tree
    notes = []
    for geometry in root.iter("geometry"):
        for mesh in list(geometry.findall("mesh")):
            if not _mesh_loads(model, mesh):
                notes.append(f"mesh file '{mesh.get('filename')}' cannot be read; drawn as a box")
                geometry.remove(mesh)
                ET.SubElement(geometry, "box", {"size": "0.05 0.05 0.05"})
    try:
        visual = pin.buildGeomFromUrdfString(
            model, ET.tostring(root, "unicode"), pin.GeometryType.VISUAL
        )
    except (ValueError, RuntimeError):
        notes.append(
            f"the visual geometry of '{source}' cannot be built ({first_error}); none drawn"
        )
        visual = pin.GeometryModel()
    return model, visual, tuple(notes)


def _mesh_loads(model: pin.Model, mesh: ET.Element) -> bool:
    """Whether Pinocchio can read one mesh (on a one-link robot of its own)."""
    probe = (
        '<robot name="probe"><link name="probe"><visual><geometry>'
        f"{ET.tostring(mesh, 'unicode')}</geometry></visual></link></robot>"
    )
    try:
        pin.buildGeomFromUrdfString(pin.buildModelFromXML(probe), probe, pin.GeometryType.VISUAL)
    except (ValueError, RuntimeError):
        return False
    return True


def _lock(
    model: pin.Model, visual: pin.GeometryModel | None, lock: Sequence[str], source: str
) -> tuple[pin.Model, pin.GeometryModel | None]:
    movable = [model.names[j] for j in range(1, model.njoints)]
    unknown = [name for name in lock if name not in movable]
    if unknown:
        raise URDFError(
            f"cannot lock {unknown}: not movable joints of '{source}'. Movable joints are "
            f"{movable}."
        )
    if lock:
        ids = [model.getJointId(name) for name in lock]
        q_ref = np.zeros(model.nq)
        if visual is not None:
            model, visual = pin.buildReducedModel(model, visual, ids, q_ref)
        else:
            model = pin.buildReducedModel(model, ids, q_ref)
    if model.njoints <= 1:
        raise URDFError(f"locking {list(lock)} leaves no movable joint in '{source}'.")
    if model.nq != model.nv:
        raise UnsupportedJointError(
            f"'{source}' has joints with nq != nv ({model.nq} vs {model.nv}); only 1-dof "
            "revolute, continuous and prismatic joints are supported."
        )
    return model, visual


def _friction(
    model: pin.Model, names: Sequence[str], friction: Sequence[float] | Mapping[str, float] | None
) -> NDArray[np.float64]:
    fric = np.array(model.damping, dtype=float).copy()
    try:
        if isinstance(friction, Mapping):
            for key, value in friction.items():
                if key not in names:
                    raise ParameterError(
                        f"friction given for unknown joint '{key}'; joints: {list(names)}."
                    )
                fric[list(names).index(key)] = float(value)
        elif friction is not None:
            arr = np.asarray(friction, dtype=float)
            if arr.shape != (len(names),):
                raise ParameterError(
                    f"friction has {arr.size} entries, the robot has {len(names)} joints "
                    f"({list(names)})."
                )
            fric = arr.copy()
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(f"friction must be numbers, one per joint ({exc}).") from None
    if not np.all(np.isfinite(fric)) or np.any(fric < 0):
        raise ParameterError(f"viscous friction must be finite and >= 0, got {fric.tolist()}.")
    fric.setflags(write=False)
    return fric


def _payload(
    payload: Payload | Literal["default"] | None, names: Sequence[str], model: pin.Model
) -> Payload | None:
    if isinstance(payload, str):
        if payload != "default":
            raise ParameterError(f"payload must be a Payload, 'default' or None, got {payload!r}.")
        data = model.createData()
        pin.computeSubtreeMasses(model, data)
        return default_payload(names[-1], float(data.mass[1]))
    if payload is not None and payload.parent_joint not in names:
        raise ParameterError(
            f"payload parent joint '{payload.parent_joint}' is not a movable joint; "
            f"choose one of {list(names)}."
        )
    return payload


def _parse(source: UrdfSource, opts: LoadOptions) -> tuple[ET.Element, str]:
    """The checked XML tree and its content hash."""
    root = parse_urdf_xml(source.text, source=source.label)
    check_urdf_tree(root, source.label, opts.limits)
    return root, content_sha256(root)


def _meshes(root: ET.Element, source: UrdfSource, opts: LoadOptions) -> MeshResolution:
    resolver = PackageResolver(
        source.base_dir,
        opts.package_map,
        environ=opts.environ,
        allow_outside=opts.allow_outside_paths,
    )
    return sanitize_meshes(
        root,
        source.base_dir,
        allow_outside=opts.allow_outside_paths,
        read=opts.load_visuals,
        resolver=resolver,
    )


def load_robot(urdf: str | Path, options: LoadOptions | None = None, **overrides: Any) -> Robot:
    """Load a fixed-base URDF into Pinocchio.

    Parameters
    ----------
    urdf
        A path, a URDF string, ``example-robot-data:NAME`` or (when allowed) a ``.xacro`` file
        (:func:`~scara_robust.model.sources.read_urdf_source`).
    options
        How to load it (:class:`LoadOptions`).
    **overrides
        Fields of :class:`LoadOptions` given directly (``lock=``, ``payload=``, ...).

    Raises
    ------
    URDFError, UnsupportedJointError, UnsafePathError, ParameterError
        With a message saying what is wrong and how to fix it.
    """
    opts = _options(options, overrides)
    source = read_urdf_source(urdf, allow_xacro=opts.allow_xacro, base_dir=opts.base_dir)
    root, content_hash = _parse(source, opts)
    types, notes = normalise_joints(
        root, source.label, opts.lock, allow_mimic=opts.allow_mimic, limits=opts.limits
    )
    if not any(t in MOVABLE for t in types.values()):
        raise URDFError(
            f"URDF '{source.label}' has no movable joint (revolute, continuous or prismatic); "
            "there is nothing to control."
        )
    meshes = _meshes(root, source, opts)
    full, full_visual, visual_notes = _build_models(
        ET.tostring(root, encoding="unicode"), source.label, opts.load_visuals
    )
    model, visual = _lock(full, full_visual, opts.lock, source.label)
    joints = joint_infos(model, types)
    names = [j.name for j in joints]
    robot = Robot(
        name=root.get("name") or (source.path.stem if source.path else "robot"),
        urdf_path=source.path,
        arm_model=model,
        visual_model=visual,
        joints=joints,
        links=links_of(root),
        friction_nominal=_friction(model, names, opts.friction),
        payload=_payload(opts.payload, names, model),
        locked=tuple(opts.lock),
        warnings=(*notes, *meshes.warnings, *visual_notes),
        scara=scara_verdict(joints, tolerance_deg=opts.axis_tolerance_deg),
        source=source.label,
        urdf_sha256=source.sha256,
        content_sha256=content_hash,
        package_roots=dict(meshes.packages),
        urdf_text=source.text,
        payload_is_default=isinstance(opts.payload, str),
    )
    _check_inertia(robot, opts.inertia_tol)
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
                f"joint(s) {bad} of '{robot.source}' move no inertia, so the mass matrix is "
                "singular: give the links they move an <inertial> with mass and inertia, attach a "
                "payload to them, or lock them (--lock)."
            )
        M = 0.5 * (M + M.T)
        if np.linalg.eigvalsh(M).min() <= tol * max(1.0, float(np.max(diag))):
            raise URDFError(
                f"the mass matrix of '{robot.source}' is singular at q = {q.round(3).tolist()}: "
                "some joint moves no inertia of its own; add inertials or lock the joint."
            )
