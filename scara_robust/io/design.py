"""``design.json``: saving and loading a design without loss.

``design.json`` (schema ``scara-robust/design/1``) holds everything needed to rebuild the
compensators and the cover without recomputing: the robot (URDF path and sha256, joints, nominal
friction, payload), the uncertainty box and grid, the tracking gains, the operating point, the
weights and the controllers' state-space matrices. Floats are written with ``repr`` precision, so
``load_design(save_design(d)) == d`` bit for bit. The file is written atomically.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import control
import numpy as np
from numpy.typing import NDArray

from ..errors import DesignFileError, ScaraRobustError
from ..lti.tf import TFCoeffs
from ..model.bundled import is_earlier_bundled
from ..model.payload import Payload
from ..model.robot import LoadOptions, Robot, load_robot
from ..model.uncertainty import UncertaintyBox
from .files import read_json_object, save_json, sha256_of, to_plain
from .schema import DESIGN_SCHEMA, SUMMARY_SCHEMA, validate

__all__ = [
    "DESIGN_SCHEMA",
    "SUMMARY_SCHEMA",
    "ControllerSpec",
    "Design",
    "RobotSpec",
    "load_design",
    "load_design_robot",
    "save_design",
]

TF = TFCoeffs

#: Inputs of each known compensator structure, per joint.
_INPUTS_PER_JOINT = {"prefilter": 1, "two-dof": 2}


@dataclass(frozen=True)
class RobotSpec:
    """The robot part of a design: enough to reload the arm and the payload.

    Attributes
    ----------
    urdf
        URDF path relative to the design file's folder (``urdf_base == "design"``), to the
        installed package (``"package"``), or absolute (``"absolute"``).
    urdf_base
        What ``urdf`` is relative to.
    sha256
        Hash of the URDF file when the design was made.
    joints
        Movable joint names in order.
    friction_nominal
        Nominal viscous friction per joint.
    payload
        ``Payload.to_dict()`` or ``None``.
    lock
        Joints locked at zero.
    content_sha256
        Hash of the URDF's content, blind to comments and formatting (what the SR 60 case is
        recognised by, and what a later step compares).
    package_roots
        The folders the URDF's ``package://`` names resolved to (absolute paths), so that later
        steps find the meshes without ``--package``.
    source
        How the URDF was named (a path, ``example-robot-data:NAME``, ``<URDF string>``).
    urdf_text
        The URDF itself, for a robot loaded from a URDF string (``urdf_base == "inline"``).
    """

    urdf: str
    urdf_base: str
    sha256: str
    joints: tuple[str, ...]
    friction_nominal: tuple[float, ...]
    payload: Mapping[str, Any] | None
    lock: tuple[str, ...] = ()
    content_sha256: str = ""
    package_roots: Mapping[str, str] = field(default_factory=dict)
    source: str = ""
    urdf_text: str | None = None

    def resolve(self, design_dir: Path) -> Path:
        """Absolute path of the URDF."""
        if self.urdf_base == "package":
            return Path(str(resources.files("scara_robust"))) / self.urdf
        if self.urdf_base == "design":
            return (design_dir / self.urdf).resolve()
        return Path(self.urdf)

    @classmethod
    def from_robot(cls, robot: Any, design_dir: Path) -> RobotSpec:
        """Describe a loaded :class:`~scara_robust.model.robot.Robot` relative to ``design_dir``."""
        extra: dict[str, Any] = {
            "content_sha256": str(getattr(robot, "content_sha256", "")),
            "package_roots": {k: str(v) for k, v in getattr(robot, "package_roots", {}).items()},
            "source": str(getattr(robot, "source", "")),
        }
        if robot.urdf_path is None:  # a URDF string: the design keeps the text itself
            text = str(robot.urdf_text)
            return cls(
                urdf="<URDF string>",
                urdf_base="inline",
                sha256=hashlib.sha256(text.encode("utf-8")).hexdigest(),
                joints=tuple(robot.joint_names),
                friction_nominal=tuple(float(v) for v in robot.friction_nominal),
                payload=None if robot.payload is None else robot.payload.to_dict(),
                lock=tuple(robot.locked),
                urdf_text=text,
                **extra,
            )
        path = Path(robot.urdf_path).resolve()
        pkg = Path(str(resources.files("scara_robust"))).resolve()
        if pkg in path.parents:
            urdf, base = path.relative_to(pkg).as_posix(), "package"
        else:
            try:
                urdf, base = Path(os.path.relpath(path, design_dir.resolve())).as_posix(), "design"
            except ValueError:  # another drive on Windows
                urdf, base = str(path), "absolute"
        return cls(
            urdf=urdf,
            urdf_base=base,
            sha256=sha256_of(path),
            joints=tuple(robot.joint_names),
            friction_nominal=tuple(float(v) for v in robot.friction_nominal),
            payload=None if robot.payload is None else robot.payload.to_dict(),
            lock=tuple(robot.locked),
            **extra,
        )


def _matrix(
    value: Any, field_: str, what: str, *, empty_shape: tuple[int, int]
) -> NDArray[np.float64]:
    """``value`` as a finite 2-D float array; ``[]`` only where ``empty_shape`` has a zero."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DesignFileError(
            f"{what}: {field_} is not a matrix of numbers (a list of rows of equal length)."
        ) from exc
    if arr.size == 0 and 0 in empty_shape:
        return np.zeros(empty_shape)
    if arr.ndim != 2 or arr.size == 0:
        raise DesignFileError(
            f"{what}: {field_} must be a matrix (a list of rows), got shape {arr.shape}."
        )
    if not np.isfinite(arr).all():
        raise DesignFileError(f"{what}: {field_} holds values that are not finite.")
    return arr


@dataclass(frozen=True, eq=False)
class ControllerSpec:
    """A compensator as stored in ``design.json``.

    ``y_r = C x + D u``, ``x' = A x + B u`` with ``u = [r; q]`` (``two-dof``) or ``u = r``
    (``prefilter``).
    """

    structure: str
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    gamma: float
    verified_norm: float
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form."""
        return {
            "A": to_plain(self.A),
            "B": to_plain(self.B),
            "C": to_plain(self.C),
            "D": to_plain(self.D),
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "gamma": float(self.gamma),
            "verified_norm": float(self.verified_norm),
            **{k: to_plain(v) for k, v in self.extra.items()},
        }

    @classmethod
    def from_dict(
        cls, structure: str, d: Mapping[str, Any], *, what: str = "design document"
    ) -> ControllerSpec:
        """Inverse of :meth:`to_dict`; refuses matrices whose shapes do not fit together.

        Raises
        ------
        DesignFileError
            A matrix is ragged, not finite, or of the wrong shape (the field is named).
        """
        field_ = f"controllers.{structure}"
        nu, ny = len(d["inputs"]), len(d["outputs"])
        A = _matrix(d["A"], f"{field_}.A", what, empty_shape=(0, 0))
        nx = A.shape[0]
        if A.shape != (nx, nx):
            raise DesignFileError(
                f"{what}: {field_}.A has shape {A.shape}; it must be square (states x states)."
            )
        expected = {"A": (nx, nx), "B": (nx, nu), "C": (ny, nx), "D": (ny, nu)}
        mats = {"A": A}
        for key in "BCD":
            mats[key] = _matrix(d[key], f"{field_}.{key}", what, empty_shape=expected[key])
        for key, shape in expected.items():
            if mats[key].shape != shape:
                raise DesignFileError(
                    f"{what}: {field_}.{key} has shape {mats[key].shape}, expected {shape} "
                    f"({nx} states, {nu} inputs, {ny} outputs). Regenerate the design with "
                    "scara-robust design or reproduce."
                )
        known = {"A", "B", "C", "D", "inputs", "outputs", "gamma", "verified_norm"}
        return cls(
            structure=structure,
            A=mats["A"],
            B=mats["B"],
            C=mats["C"],
            D=mats["D"],
            inputs=tuple(d["inputs"]),
            outputs=tuple(d["outputs"]),
            gamma=float(d["gamma"]),
            verified_norm=float(d["verified_norm"]),
            extra={k: v for k, v in d.items() if k not in known},
        )

    def statespace(self) -> Any:
        """The compensator as a ``control.StateSpace`` with named signals."""
        return control.ss(
            self.A, self.B, self.C, self.D, inputs=list(self.inputs), outputs=list(self.outputs)
        )


@dataclass(frozen=True, eq=False)
class Design:
    """Everything ``design.json`` holds. Compare designs with ``a.to_dict() == b.to_dict()``."""

    robot: RobotSpec
    box: UncertaintyBox
    levels: int | tuple[int, ...]
    n_vertices: int
    lambda0: tuple[float, ...]
    lambda1: tuple[float, ...]
    operating_point_q: tuple[float, ...]
    operating_point_qd: tuple[float, ...]
    weights: Mapping[str, tuple[TF, ...]]
    controllers: Mapping[str, ControllerSpec]
    version: str
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The ``design.json`` document."""
        return {
            "schema": DESIGN_SCHEMA,
            "version": self.version,
            "robot": {
                "urdf": self.robot.urdf,
                "urdf_base": self.robot.urdf_base,
                "sha256": self.robot.sha256,
                "joints": list(self.robot.joints),
                "lock": list(self.robot.lock),
                "content_sha256": self.robot.content_sha256,
                "package_roots": dict(self.robot.package_roots),
                "source": self.robot.source,
                **({} if self.robot.urdf_text is None else {"urdf_text": self.robot.urdf_text}),
                "friction_nominal": [float(v) for v in self.robot.friction_nominal],
                "payload": to_plain(self.robot.payload),
            },
            "parameters": {
                "names": list(self.box.names),
                "nominal": to_plain(self.box.nominal),
                "low": to_plain(self.box.low),
                "high": to_plain(self.box.high),
                "kinds": [p.kind for p in self.box.parameters],
                "joints": [p.joint for p in self.box.parameters],
            },
            "grid": {
                "levels": to_plain(self.levels),
                "vertices": int(self.n_vertices),
            },
            "ctc": {"lambda0": list(self.lambda0), "lambda1": list(self.lambda1)},
            "operating_point": {
                "q": list(self.operating_point_q),
                "qd": list(self.operating_point_qd),
            },
            "weights": {
                name: [{"num": list(num), "den": list(den)} for num, den in entries]
                for name, entries in self.weights.items()
            },
            "controllers": {s: c.to_dict() for s, c in self.controllers.items()},
            **{k: to_plain(v) for k, v in self.extra.items()},
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], *, what: str = "design document") -> Design:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        doc
            The parsed ``design.json``.
        what
            What the document is, for the messages (``"design file 'd.json'"``).

        Raises
        ------
        DesignFileError
            Of an unknown schema, not valid under the shipped JSON Schema (the schema's message,
            with the field), or with sizes that do not fit together (the field is named).
        """
        if not isinstance(doc, Mapping) or doc.get("schema") != DESIGN_SCHEMA:
            found = doc.get("schema") if isinstance(doc, Mapping) else None
            raise DesignFileError(
                f"{what}: unknown design schema {found!r}; expected '{DESIGN_SCHEMA}'. "
                "Was this file written by scara-robust design?"
            )
        validate(doc, DESIGN_SCHEMA, f"{what} is malformed: it", DesignFileError)
        _check_sizes(doc, what)
        try:
            box = UncertaintyBox.from_rows(_box_rows(doc["parameters"]))
        except ScaraRobustError as exc:
            raise DesignFileError(f"{what}: parameters: {exc}") from exc
        levels = doc["grid"]["levels"]
        return cls(
            robot=_robot_spec(doc["robot"]),
            box=box,
            levels=levels if isinstance(levels, int) else tuple(levels),
            n_vertices=int(doc["grid"]["vertices"]),
            lambda0=_floats(doc["ctc"]["lambda0"]),
            lambda1=_floats(doc["ctc"]["lambda1"]),
            operating_point_q=_floats(doc["operating_point"]["q"]),
            operating_point_qd=_floats(doc["operating_point"]["qd"]),
            weights={
                name: tuple((_floats(e["num"]), _floats(e["den"])) for e in entries)
                for name, entries in doc["weights"].items()
            },
            controllers={
                s: ControllerSpec.from_dict(s, c, what=what) for s, c in doc["controllers"].items()
            },
            version=str(doc.get("version", "")),
            extra={k: v for k, v in doc.items() if k not in _DESIGN_KEYS},
        )

    def tf(self, name: str) -> tuple[Any, ...]:
        """The per-joint weights ``name`` (``W1``, ``W2``, ``M``, ``We``, ``Wu``) as transfer functions."""
        if name not in self.weights:
            raise DesignFileError(f"design has no weight '{name}'; it has {sorted(self.weights)}.")
        return tuple(control.tf(list(num), list(den)) for num, den in self.weights[name])

    def controller(self, structure: str) -> ControllerSpec:
        """The stored compensator of ``structure``."""
        if structure not in self.controllers:
            raise DesignFileError(
                f"design has no '{structure}' controller; it has {sorted(self.controllers)}. "
                "Re-run the design with --structure both."
            )
        return self.controllers[structure]


_DESIGN_KEYS = frozenset(
    {
        "schema",
        "version",
        "robot",
        "parameters",
        "grid",
        "ctc",
        "operating_point",
        "weights",
        "controllers",
    }
)


def _floats(values: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _robot_spec(r: Mapping[str, Any]) -> RobotSpec:
    return RobotSpec(
        urdf=str(r["urdf"]),
        urdf_base=str(r.get("urdf_base", "design")),
        sha256=str(r["sha256"]),
        joints=tuple(r["joints"]),
        friction_nominal=_floats(r["friction_nominal"]),
        payload=r.get("payload"),
        lock=tuple(r.get("lock", ())),
        content_sha256=str(r.get("content_sha256", "")),
        package_roots={str(k): str(v) for k, v in r.get("package_roots", {}).items()},
        source=str(r.get("source", "")),
        urdf_text=None if r.get("urdf_text") is None else str(r["urdf_text"]),
    )


def _box_rows(par: Mapping[str, Any]) -> list[dict[str, Any]]:
    keys = ("names", "nominal", "low", "high", "kinds", "joints")
    return [
        {"name": n, "nominal": nom, "low": lo, "high": hi, "kind": k, "joint": j}
        for n, nom, lo, hi, k, j in zip(*(par[key] for key in keys), strict=True)
    ]


def _check_sizes(doc: Mapping[str, Any], what: str) -> None:
    """Per-joint and per-parameter lists of one length each (the schema cannot say so)."""
    n = len(doc["robot"]["joints"])
    per_joint = {
        "robot.friction_nominal": doc["robot"]["friction_nominal"],
        "ctc.lambda0": doc["ctc"]["lambda0"],
        "ctc.lambda1": doc["ctc"]["lambda1"],
        "operating_point.q": doc["operating_point"]["q"],
        "operating_point.qd": doc["operating_point"]["qd"],
        **{f"weights.{k}": v for k, v in doc["weights"].items()},
        **{f"controllers.{k}.outputs": c["outputs"] for k, c in doc["controllers"].items()},
    }
    for name, values in per_joint.items():
        if len(values) != n:
            raise DesignFileError(
                f"{what}: {name} has {len(values)} entries; robot.joints has {n}. Regenerate "
                "the design with scara-robust design or reproduce."
            )
    for s, c in doc["controllers"].items():
        if s in _INPUTS_PER_JOINT and len(c["inputs"]) != _INPUTS_PER_JOINT[s] * n:
            raise DesignFileError(
                f"{what}: controllers.{s}.inputs has {len(c['inputs'])} entries; a {s} "
                f"compensator of {n} joints has {_INPUTS_PER_JOINT[s] * n}."
            )
    par = doc["parameters"]
    lengths = {k: len(par[k]) for k in ("names", "nominal", "low", "high", "kinds", "joints")}
    if len(set(lengths.values())) > 1:
        raise DesignFileError(
            f"{what}: the parameters lists differ in length "
            f"({', '.join(f'{k} {v}' for k, v in lengths.items())}); give one entry per parameter."
        )


def save_design(design: Design, path: str | Path) -> Path:
    """Write ``design`` to ``path`` atomically."""
    return save_json(path, design.to_dict())


def load_design(path: str | Path) -> Design:
    """Read a ``design.json`` file.

    Raises
    ------
    DesignFileError
        The file is missing, not JSON, not valid under the shipped schema
        ``scara-robust/design/1`` (the schema's message, in one line), or inconsistent.
    """
    doc = read_json_object(
        path,
        "design file",
        DesignFileError,
        f"Run 'scara-robust design URDF --out {path}' or 'scara-robust reproduce' first.",
    )
    return Design.from_dict(doc, what=f"design file '{path}'")


def load_design_robot(
    design: Design,
    design_path: str | Path,
    *,
    check_hash: bool = True,
    lock: Sequence[str] | None = None,
    options: LoadOptions | None = None,
) -> Robot:
    """Rebuild exactly the robot a design was made for, from what the design file records.

    The URDF (its path, or its text for a URDF string), the locked joints, the package roots,
    the payload and the nominal friction come from the file, so no flag has to be repeated.

    Parameters
    ----------
    design, design_path
        The design and the file it was read from (relative paths refer to its folder).
    check_hash
        Refuse a URDF whose content changed since the design was made.
    lock
        Joints to lock; refused if it differs from the design's (that would be another robot).
    options
        Further load options (``package_map`` entries override the recorded package roots,
        ``allow_outside_paths``, ``load_visuals``).

    Raises
    ------
    DesignFileError
        The URDF is missing or changed, or an override contradicts the design.
    """
    spec = design.robot
    path = Path(design_path)
    if lock is not None and tuple(lock) != tuple(spec.lock):
        raise DesignFileError(
            f"the design was made with locked joints {list(spec.lock)}, not {list(lock)}; "
            "another set of locked joints is another robot: drop --lock or re-run the design."
        )
    urdf: str | Path
    if spec.urdf_base == "inline":
        urdf = str(spec.urdf_text or "")
    else:
        urdf = spec.resolve(path.parent)
        if not Path(urdf).is_file():
            raise DesignFileError(
                f"the design's URDF '{urdf}' does not exist; move it back or edit robot.urdf in "
                f"'{path}'."
            )
    opts = options or LoadOptions(load_visuals=False)
    packages = {**spec.package_roots, **dict(opts.package_map or {})}
    robot = load_robot(
        urdf,
        opts,
        lock=spec.lock,
        friction=list(spec.friction_nominal),
        payload=None if spec.payload is None else Payload.from_dict(spec.payload),
        package_map=packages,
    )
    recorded = spec.content_sha256 or spec.sha256
    current = robot.content_sha256 if spec.content_sha256 else robot.urdf_sha256
    if check_hash and recorded != current and not is_earlier_bundled(robot.urdf_path, recorded):
        raise DesignFileError(
            f"the URDF '{robot.source}' changed since the design was made (its content hash "
            "differs); re-run the design, or pass check_hash=False if the change does not affect "
            "the dynamics."
        )
    if robot.joint_names != spec.joints:
        raise DesignFileError(
            f"the URDF's joints {robot.joint_names} differ from the design's {spec.joints}."
        )
    return robot
