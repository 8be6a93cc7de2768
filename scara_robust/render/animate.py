"""Self-contained HTML animations of joint trajectories with meshcat's viewer.

The file written here opens from disk with no server and no network: meshcat's JavaScript viewer
(``main.min.js``) is inlined, and the scene (the robot's visual geometry, the payload, the tool's
reference and actual paths, labels and one animation clip per joint) is embedded as meshcat scene
commands, msgpack-encoded and base64'd inside a JSON data block, which a small loader script
feeds to ``viewer.handle_command_bytearray`` -- what meshcat's ``static_html()`` does with the
commands its server recorded, minus the server: the commands are built with
``meshcat.geometry`` / ``meshcat.commands`` and packed in-process, no port is ever bound.
Keyframes are packed as ``Float32Array`` ``times`` / ``values`` (which three.js's
``KeyframeTrack.parse`` accepts), several times smaller and faster than meshcat's per-key dicts.

Two levels:

* :func:`build_animation` turns a :class:`~scara_robust.robot.Robot` and a sequence of
  :class:`Track` (joint trajectories with an offset, a payload mass and an opacity) into the HTML
  text;
* :func:`animate_trajectories` reads a ``trajectories.npz`` (DESIGN.md), picks the views (nominal
  vertex, worst vertex without and with the compensator, optionally every vertex as a ghost) and
  writes the file, returning an :class:`AnimationResult`.

Safety:

* every string from a URDF or a results file (robot name, labels) reaches the page as data only:
  inside the base64 msgpack commands (labels are drawn on a canvas by the viewer) or in a JSON
  block whose ``<``, ``>``, ``&``, U+2028 and U+2029 are written as ``\\uXXXX`` escapes, and
  the loader puts it into the page with ``textContent``; the ``<title>`` is HTML-escaped;
  scene-tree path names are reduced to ``[A-Za-z0-9_.-]``;
* a Content-Security-Policy lets only the two scripts of the page run (by their SHA-256) and
  forbids every fetch (``default-src 'none'``), so even markup that slipped in could not act;
* meshes are embedded as the triangles Pinocchio loaded from the paths that
  :func:`~scara_robust.robot.load_robot` confined to the URDF's folder and the package map
  (``allow_outside_paths`` lifts that); the page never names a file or a URL.
"""

from __future__ import annotations

import base64
import hashlib
import html
import json
import math
import re
import time
import warnings as _warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import DesignFileError, RenderError
from ..model.bundled import bundled_urdf
from ..model.robot import Robot, load_robot

__all__ = [
    "CHROMIUM_HEADLESS_FLAGS",
    "DEFAULT_VIEWS",
    "AnimationResult",
    "Track",
    "ViewName",
    "animate_trajectories",
    "build_animation",
    "nominal_vertex",
    "tracks_for_views",
    "worst_vertex",
]

ViewName = Literal["nominal", "worst", "all"]

#: Views drawn by default (and by ``scara-robust reproduce``): the nominal vertex and the worst
#: vertex without and with the compensator, side by side.
DEFAULT_VIEWS: tuple[ViewName, ...] = ("worst", "nominal")

#: Flags with which headless Chromium (Debian's ``chromium`` 156, run as root, no GPU, closed
#: network) renders these files with software WebGL; used by the browser test.
CHROMIUM_HEADLESS_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
)

_SCENE_ROOT = "scara"
_DATA_ELEMENT_ID = "scara-robust-data"
_LABEL_SCALE = 1.2  # [m], side of a label sprite
_ALUMINIUM_DENSITY = 2700.0  # [kg/m^3], sets the drawn size of the payload cube
_ROT_Y_TO_Z = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)  # meshcat cylinders run along y, URDF/coal ones along z


# ----------------------------------------------------------------------------------------------
# Public data types
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Track:
    """One arm drawn in the animation: a joint trajectory and how to show it.

    Attributes
    ----------
    name
        Label shown next to the arm and in the page's legend (plain text, never markup).
    q
        Joint positions, shape ``(T, n)`` [rad or m], in the robot's joint order.
    t
        Sample times, shape ``(T,)`` [s], strictly increasing.
    offset
        Position of this arm's base in the world [m], so that several arms stand side by side
        (keep the group centred on the origin: the viewer orbits around it).
    payload_mass
        Mass of the drawn payload [kg] (sets the size of its cube); ``None`` for the nominal mass.
    opacity
        1 for a solid arm, less for a translucent ghost.
    q_reference
        Optional joint-space reference, shape ``(T, n)`` on the same times: the tool's path along
        it is drawn as a line (typically ``y_model``).
    show_label
        Draw ``name`` above the arm (ghosts usually do not), split into lines at its commas.
    show_path
        Draw the tool's actual path as a line as well.
    description
        Longer plain text for the page's legend (e.g. the vertex's parameter values).
    keyframe_fps
        Keyframes per second for this arm [1/s] (default: every frame of the animation); the
        viewer interpolates in between. Ghosts use fewer to keep the file small.
    simple_geometry
        Draw meshes as their bounding boxes (ghosts do, so that a mesh is embedded once per
        solid arm only).
    """

    name: str
    q: NDArray[np.float64]
    t: NDArray[np.float64]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload_mass: float | None = None
    opacity: float = 1.0
    q_reference: NDArray[np.float64] | None = None
    show_label: bool = True
    show_path: bool = True
    description: str = ""
    keyframe_fps: float | None = None
    simple_geometry: bool = False

    def __post_init__(self) -> None:
        q = np.array(self.q, dtype=float)
        t = np.array(self.t, dtype=float).reshape(-1)
        if q.ndim != 2 or q.shape[0] != t.shape[0] or t.shape[0] < 1:
            raise RenderError(
                f"track '{self.name}': q must have shape (T, n) and t shape (T,), got "
                f"{q.shape} and {t.shape}."
            )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
            raise RenderError(
                f"track '{self.name}' has non-finite joint positions or times (a diverged "
                "simulation?); drop it or cut it before the divergence."
            )
        if t.shape[0] > 1 and np.any(np.diff(t) <= 0):
            raise RenderError(f"track '{self.name}': times t must be strictly increasing.")
        offset = tuple(float(x) for x in self.offset)
        if len(offset) != 3 or not all(math.isfinite(x) for x in offset):
            raise RenderError(f"track '{self.name}': offset must be 3 finite numbers [m].")
        if not (0.0 < float(self.opacity) <= 1.0):
            raise RenderError(
                f"track '{self.name}': opacity must be in (0, 1], got {self.opacity}."
            )
        if self.keyframe_fps is not None and not (
            math.isfinite(self.keyframe_fps) and self.keyframe_fps > 0
        ):
            raise RenderError(f"track '{self.name}': keyframe_fps must be > 0 frames/s.")
        if self.payload_mass is not None and not (
            math.isfinite(self.payload_mass) and self.payload_mass > 0
        ):
            raise RenderError(f"track '{self.name}': payload_mass must be > 0 kg.")
        ref = None
        if self.q_reference is not None:
            ref = np.array(self.q_reference, dtype=float)
            if ref.shape != q.shape or not np.all(np.isfinite(ref)):
                raise RenderError(
                    f"track '{self.name}': q_reference must be finite with the shape of q "
                    f"{q.shape}, got {ref.shape}."
                )
            ref.setflags(write=False)
        q.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "offset", offset)
        object.__setattr__(self, "q_reference", ref)
        object.__setattr__(self, "name", str(self.name))


@dataclass(frozen=True)
class AnimationResult:
    """What :func:`animate_trajectories` wrote.

    Attributes
    ----------
    path
        The HTML file.
    size_bytes
        Its size [bytes].
    n_frames
        Animation frames (at ``fps``).
    fps
        Frame rate of the clip [frames/s]; playback is in real time.
    views
        The views drawn, in order (``"worst"``, ``"nominal"``, ``"all"``).
    tracks
        Labels of the arms drawn (ghosts included), in order.
    warnings
        One sentence per problem met (missing meshes, diverged vertices, ...).
    timings
        Wall-clock time per stage [s]: ``load`` (npz, URDF, view selection), ``build`` (scene
        and page, of which ``kinematics`` and ``encode``), ``write``, ``total``.
    """

    path: Path
    size_bytes: int
    n_frames: int
    fps: float
    views: tuple[str, ...]
    tracks: tuple[str, ...]
    warnings: tuple[str, ...]
    timings: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))


# ----------------------------------------------------------------------------------------------
# Scene construction (meshcat objects)
# ----------------------------------------------------------------------------------------------


def _meshcat() -> Any:
    """meshcat's scene-building modules (its package import also loads, unused, its server)."""
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore", DeprecationWarning)  # pyzmq's ioloop notice
            import meshcat.commands as mc_commands
            import meshcat.geometry as mc_geometry
            import meshcat.path as mc_path
            import umsgpack
    except ImportError as exc:  # pragma: no cover - meshcat is a dependency
        raise RenderError(
            f"the HTML animation needs meshcat ({exc}); install it with `pip install meshcat`."
        ) from exc
    return mc_geometry, mc_commands, mc_path, umsgpack


def _slug(text: str, index: int) -> str:
    """A scene-tree path element: index plus the name reduced to ``[A-Za-z0-9_.-]``."""
    clean = re.sub(r"[^A-Za-z0-9_.-]+", "_", text)[:40].strip("_.") or "item"
    return f"{index:02d}_{clean}"


def _color_int(rgba: Sequence[float] | NDArray[np.float64]) -> int:
    rgb = [min(255, max(0, round(255 * float(c)))) for c in rgba[:3]]
    return (rgb[0] << 16) | (rgb[1] << 8) | rgb[2]


def _translation(xyz: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, 3] = xyz
    return m


def _geometry_of(
    geom_obj: Any,
    mcg: Any,
    warnings: list[str],
    *,
    simple: bool = False,
    max_triangles: int = 1_000_000,
) -> tuple[Any, NDArray[np.float64]]:
    """The meshcat geometry of a Pinocchio geometry object and its intrinsic transform.

    With ``simple``, meshes are replaced by their bounding boxes; so are meshes of more than
    ``max_triangles`` triangles (with a warning).
    """
    import coal

    shape = geom_obj.geometry
    name = str(geom_obj.name)
    if isinstance(shape, coal.Box):
        return mcg.Box((2.0 * np.asarray(shape.halfSide)).tolist()), np.eye(4)
    if isinstance(shape, coal.Sphere):
        return mcg.Sphere(float(shape.radius)), np.eye(4)
    if isinstance(shape, coal.Ellipsoid):
        return mcg.Sphere(1.0), np.diag([*np.asarray(shape.radii).tolist(), 1.0])
    if isinstance(shape, coal.Cylinder):
        return mcg.Cylinder(2.0 * float(shape.halfLength), float(shape.radius)), _ROT_Y_TO_Z
    if isinstance(shape, coal.Cone):
        # three.js: radiusTop at +y; coal's cone has its apex at +z.
        geo = mcg.Cylinder(
            2.0 * float(shape.halfLength), radiusTop=0.0, radiusBottom=float(shape.radius)
        )
        return geo, _ROT_Y_TO_Z
    if isinstance(shape, coal.BVHModelBase) and shape.num_tris > max_triangles and not simple:
        warnings.append(
            f"mesh of visual '{name}' has {shape.num_tris} triangles, more than "
            f"max_mesh_triangles={max_triangles}; drawn as its bounding box"
        )
        simple = True
    if isinstance(shape, coal.BVHModelBase) and shape.num_tris > 0 and not simple:
        vertices = np.asarray(shape.vertices(), dtype=float)
        tris = np.array(
            [
                [tri[0], tri[1], tri[2]]
                for tri in (shape.tri_indices(i) for i in range(shape.num_tris))
            ],
            dtype=np.int64,
        )
        # One vertex per triangle corner: the viewer computes flat (faceted) normals.
        corners = vertices[tris.reshape(-1)].astype(np.float32)
        faces = np.arange(corners.shape[0], dtype=np.uint32).reshape(-1, 3)
        return mcg.TriangularMeshGeometry(corners, faces), np.eye(4)
    # Capsules, convex hulls, planes...: the bounding box stands in.
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    if not (simple and isinstance(shape, coal.BVHModelBase)):
        warnings.append(
            f"visual '{name}' has a geometry of type {type(shape).__name__}, drawn as its "
            "bounding box"
        )
    return mcg.Box((hi - lo).tolist()), _translation(0.5 * (hi + lo))


class _TextTexture:
    """meshcat's ``_text`` texture: the viewer draws ``text`` on a canvas (no markup)."""

    field = "textures"

    def __init__(self, text: str, font_size: int = 48) -> None:
        import uuid

        self.uuid = str(uuid.uuid4())
        self.text = text
        self.font_size = font_size

    def lower(self, object_data: dict[str, Any]) -> dict[str, Any]:
        return {
            "uuid": self.uuid,
            "type": "_text",
            "text": self.text,
            "font_size": self.font_size,
            "font_face": "sans-serif",
        }

    def lower_in_object(self, object_data: dict[str, Any]) -> str:
        object_data.setdefault(self.field, []).append(self.lower(object_data))
        return self.uuid


class _Sprite:
    """A camera-facing label (three.js ``Sprite``) carrying a :class:`_TextTexture`."""

    def __init__(self, text: str, scale: float) -> None:
        import uuid

        self.uuid = str(uuid.uuid4())
        self.texture = _TextTexture(text)
        self.scale = scale

    def lower(self) -> dict[str, Any]:
        import uuid

        data: dict[str, Any] = {
            "metadata": {"version": 4.5, "type": "Object"},
            "geometries": [],
            "materials": [],
        }
        material = {
            "uuid": str(uuid.uuid4()),
            "type": "SpriteMaterial",
            "color": 0xFFFFFF,
            "transparent": True,
            "depthTest": False,
            "map": self.texture.lower_in_object(data),
        }
        data["materials"].append(material)
        data["object"] = {
            "uuid": self.uuid,
            "type": "Sprite",
            "material": material["uuid"],
            "matrix": np.diag([self.scale, self.scale, self.scale, 1.0]).flatten().tolist(),
        }
        return data


@dataclass
class _Scene:
    commands: list[dict[str, Any]]
    n_frames: int
    duration: float
    warnings: list[str]
    timings: dict[str, float]


def _frame_times(tracks: Sequence[Track], fps: float, max_frames: int) -> NDArray[np.float64]:
    duration = max(float(tr.t[-1] - tr.t[0]) for tr in tracks)
    n_frames = math.floor(duration * fps + 1e-9) + 1
    if n_frames > max_frames:
        raise RenderError(
            f"{n_frames} frames ({duration:.1f} s at {fps} fps) exceed max_frames={max_frames}; "
            "lower fps or shorten the trajectories."
        )
    return np.arange(n_frames) / fps


def _resample(tr: Track, times: NDArray[np.float64], key: str = "q") -> NDArray[np.float64]:
    values = tr.q if key == "q" else tr.q_reference
    assert values is not None
    rel = tr.t - tr.t[0]
    return np.column_stack([np.interp(times, rel, values[:, j]) for j in range(values.shape[1])])


def _placements(
    model: Any, q_frames: NDArray[np.float64], tool: tuple[int, NDArray[np.float64]]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World pose of every joint per frame ``(F, njoints, 4, 4)`` and the tool point ``(F, 3)``."""
    import pinocchio as pin

    data = model.createData()
    n_frames = q_frames.shape[0]
    poses = np.empty((n_frames, model.njoints, 4, 4))
    tool_xyz = np.empty((n_frames, 3))
    jid, local = tool
    for k in range(n_frames):
        pin.forwardKinematics(model, data, q_frames[k])
        for j in range(model.njoints):
            poses[k, j] = data.oMi[j].homogeneous
        tool_xyz[k] = poses[k, jid, :3, :3] @ local + poses[k, jid, :3, 3]
    return poses, tool_xyz


def _key_frames(n_frames: int, fps: float, keyframe_fps: float | None) -> NDArray[np.int64]:
    """Indices of the frames that get a keyframe (every frame unless ``keyframe_fps < fps``)."""
    stride = 1 if keyframe_fps is None else max(1, round(fps / keyframe_fps))
    idx = np.arange(0, n_frames, stride)
    if idx[-1] != n_frames - 1:
        idx = np.append(idx, n_frames - 1)
    return idx


def _clip(
    path: str,
    fps: float,
    frames: NDArray[np.int64],
    position: NDArray[np.float64],
    quaternion: NDArray[np.float64],
) -> dict[str, Any]:
    """One entry of meshcat's ``set_animation`` command, keyframes packed as Float32Array.

    meshcat's Python side writes each keyframe as ``{"time", "value"}``; three.js's
    ``KeyframeTrack.parse`` also takes flat ``times`` / ``values`` arrays, which msgpack carries
    as typed arrays (meshcat's extension 0x17): several times smaller and faster to pack.
    """
    *_, umsgpack = _meshcat()

    def f32(x: NDArray[Any]) -> Any:
        return umsgpack.Ext(0x17, np.ascontiguousarray(x, dtype="<f4").tobytes())

    return {
        "path": path,
        "clip": {
            "fps": float(fps),
            "name": "default",
            "tracks": [
                {
                    "name": ".position",
                    "type": "vector3",
                    "times": f32(frames),
                    "values": f32(position),
                },
                {
                    "name": ".quaternion",
                    "type": "quaternion",
                    "times": f32(frames),
                    "values": f32(quaternion),
                },
            ],
        },
    }


def _quaternions_xyzw(rot: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternions ``(F, 4)`` in three.js order (x, y, z, w), sign-continuous along frames."""
    m = np.asarray(rot, dtype=float)
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    # Shepperd's method: pivot on the largest of (trace, m00, m11, m22) for accuracy.
    pivot = np.argmax(np.column_stack([trace, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]]), axis=1)
    quats = np.empty((m.shape[0], 4))  # x, y, z, w
    for case in range(4):
        sel = pivot == case
        if not np.any(sel):
            continue
        r = m[sel]
        if case == 0:
            s4 = 2.0 * np.sqrt(1.0 + trace[sel])
            q = [
                (r[:, 2, 1] - r[:, 1, 2]) / s4,
                (r[:, 0, 2] - r[:, 2, 0]) / s4,
                (r[:, 1, 0] - r[:, 0, 1]) / s4,
                0.25 * s4,
            ]
        else:
            i = case - 1
            j, k = (i + 1) % 3, (i + 2) % 3
            s4 = 2.0 * np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k])
            q = [np.empty_like(s4) for _ in range(4)]
            q[i] = 0.25 * s4
            q[j] = (r[:, j, i] + r[:, i, j]) / s4
            q[k] = (r[:, k, i] + r[:, i, k]) / s4
            q[3] = (r[:, k, j] - r[:, j, k]) / s4
        quats[sel] = np.column_stack(q)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    # keep each quaternion in the hemisphere of the previous one: s_k = s_(k-1) sign(q_k . q_(k-1))
    dots = np.einsum("ij,ij->i", quats[1:], quats[:-1])
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return quats * signs[:, None]


def _build_scene(
    robot: Robot,
    tracks: Sequence[Track],
    fps: float,
    *,
    loop: bool,
    max_frames: int,
    camera_position: Sequence[float] | None,
    max_mesh_triangles: int,
) -> _Scene:
    mcg, mcc, mcp, _ = _meshcat()
    warnings: list[str] = list(robot.warnings)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if not tracks:
        raise RenderError("nothing to animate: pass at least one Track.")
    if not (math.isfinite(fps) and fps > 0):
        raise RenderError(f"fps must be a positive number of frames per second, got {fps}.")
    model = robot.arm_model
    for tr in tracks:
        if tr.q.shape[1] != model.nq:
            raise RenderError(
                f"track '{tr.name}' has {tr.q.shape[1]} joint columns, the robot "
                f"'{robot.name}' has {model.nq} joints ({', '.join(robot.joint_names)})."
            )
    times = _frame_times(tracks, fps, max_frames)
    n_frames = times.shape[0]

    payload = robot.payload
    if payload is not None:
        payload_jid = robot.payload_joint_id()
        tool = (payload_jid, payload.placement[:3, :3] @ payload.com + payload.placement[:3, 3])
    else:
        tool = (model.njoints - 1, np.zeros(3))

    root = mcp.Path(("meshcat", _SCENE_ROOT))
    commands: list[dict[str, Any]] = []
    clips: list[dict[str, Any]] = []
    visual = robot.visual_model
    geometry_sets: dict[bool, list[tuple[Any, Any, NDArray[np.float64], int, str]]] = {}
    if visual is not None:
        for simple in sorted({tr.simple_geometry for tr in tracks}):
            entries = []
            for gi, gobj in enumerate(visual.geometryObjects):
                geo, intrinsic = _geometry_of(
                    gobj, mcg, warnings, simple=simple, max_triangles=max_mesh_triangles
                )
                placement = gobj.placement.homogeneous @ intrinsic
                entries.append((gobj, geo, placement, int(gobj.parentJoint), _slug(gobj.name, gi)))
            geometry_sets[simple] = entries
    else:
        warnings.append(f"robot '{robot.name}' has no visual model; only the paths are drawn")
    timings["geometry"] = time.perf_counter() - t0

    t_kin = 0.0
    for ti, tr in enumerate(tracks):
        tk = time.perf_counter()
        arm = root.append(_slug(tr.name, ti))
        commands.append(mcc.SetTransform(_translation(tr.offset), arm).lower())
        key_frames = _key_frames(n_frames, fps, tr.keyframe_fps)
        poses, tool_xyz = _placements(model, _resample(tr, times[key_frames]), tool)
        t_kin += time.perf_counter() - tk
        for j in range(model.njoints):
            node = arm.append(f"j{j:02d}")
            moving = j > 0
            if moving:
                clips.append(
                    _clip(
                        node.lower(),
                        fps,
                        key_frames,
                        poses[:, j, :3, 3],
                        _quaternions_xyzw(poses[:, j, :3, :3]),
                    )
                )
            commands.append(mcc.SetTransform(poses[0, j], node).lower())
            for gobj, geo, placement, parent, slug in geometry_sets.get(tr.simple_geometry, []):
                if parent != j:
                    continue
                rgba = np.asarray(gobj.meshColor, dtype=float)
                opacity = float(tr.opacity) * float(rgba[3])
                material = mcg.MeshLambertMaterial(
                    color=_color_int(rgba), opacity=opacity, transparent=opacity < 1.0
                )
                if opacity < 1.0:
                    material.properties["depthWrite"] = False
                geom_path = node.append(slug)
                commands.append(mcc.SetObject(geo, material, geom_path).lower())
                commands.append(mcc.SetTransform(placement, geom_path).lower())
            if payload is not None and j == tool[0]:
                mass = payload.mass_nominal if tr.payload_mass is None else tr.payload_mass
                side = (mass / _ALUMINIUM_DENSITY) ** (1.0 / 3.0)
                material = mcg.MeshLambertMaterial(
                    color=0xB22222, opacity=tr.opacity, transparent=tr.opacity < 1.0
                )
                pl_path = node.append("payload")
                commands.append(mcc.SetObject(mcg.Box([side] * 3), material, pl_path).lower())
                pl_pose = np.asarray(payload.placement) @ _translation(np.asarray(payload.com))
                commands.append(mcc.SetTransform(pl_pose, pl_path).lower())
        lines: list[tuple[str, NDArray[np.float64], int]] = []
        if tr.q_reference is not None:
            _, ref_xyz = _placements(model, _resample(tr, times[key_frames], "q_reference"), tool)
            lines.append(("reference_path", ref_xyz, 0x202020))
        if tr.show_path:
            lines.append(("tool_path", tool_xyz, 0xD62728))
        for line_name, xyz, color in lines:
            line = mcg.Line(
                mcg.PointsGeometry(xyz.T.astype(np.float32)),
                mcg.LineBasicMaterial(color=color, opacity=min(1.0, 0.3 + tr.opacity)),
            )
            commands.append(mcc.SetObject(line, path=arm.append(line_name)).lower())
        if tr.show_label:
            top = float(np.max(poses[0, :, 2, 3])) if model.njoints else 0.0
            lines_text = [x.strip() for x in tr.name.split(",") if x.strip()] or [tr.name]
            for li, text in enumerate(lines_text):
                label_path = arm.append(f"label{li}")
                sprite = _Sprite(text, _LABEL_SCALE)
                commands.append(
                    {"type": "set_object", "object": sprite.lower(), "path": label_path.lower()}
                )
                height = top + 0.35 + 0.16 * _LABEL_SCALE * (len(lines_text) - 1 - li)
                commands.append(
                    mcc.SetTransform(_translation((0.0, 0.0, height)), label_path).lower()
                )
    timings["kinematics"] = t_kin

    te = time.perf_counter()
    commands.append(mcc.SetProperty("visible", False, mcp.Path(("Axes",))).lower())
    background = mcp.Path(("Background",))
    commands.append(mcc.SetProperty("top_color", [0.97, 0.97, 0.98], background).lower())
    commands.append(mcc.SetProperty("bottom_color", [0.70, 0.74, 0.80], background).lower())
    if camera_position is None:
        offsets = np.array([tr.offset for tr in tracks])
        span = float(np.ptp(offsets[:, 1])) if len(tracks) > 1 else 0.0
        dist = 1.7 + 0.7 * span
        # meshcat's camera frame is three.js's (y up): (x, y, z)_camera = (x, z, -y)_world.
        camera_position = (dist, 0.5 * dist, 0.15 * dist)
    cam = mcp.Path(("Cameras", "default", "rotated", "<object>"))
    commands.append(mcc.SetProperty("position", [float(x) for x in camera_position], cam).lower())
    commands.append(
        {
            "type": "set_animation",
            "animations": clips,
            "options": {"play": True, "repetitions": math.inf if loop else 1},
            "path": "",
        }
    )
    timings["scene"] = time.perf_counter() - te
    return _Scene(
        commands=commands,
        n_frames=n_frames,
        duration=float(times[-1]),
        warnings=warnings,
        timings=timings,
    )


# ----------------------------------------------------------------------------------------------
# HTML
# ----------------------------------------------------------------------------------------------


def _viewer_js() -> str:
    """meshcat's bundled viewer (``main.min.js``), checked to be safe to inline."""
    from importlib import resources

    try:
        src = (resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text("utf-8")
    except (FileNotFoundError, OSError) as exc:
        raise RenderError(
            f"meshcat's viewer script main.min.js is missing ({exc}); reinstall meshcat "
            "(`pip install --force-reinstall meshcat`)."
        ) from exc
    if re.search(r"</script|<!--", src, flags=re.IGNORECASE):
        raise RenderError(
            "meshcat's main.min.js contains '</script' or '<!--' and cannot be inlined safely; "
            "use the meshcat version this package was tested with (0.3.2)."
        )
    return src


def _json_for_script(value: Any) -> str:
    """JSON text safe inside an HTML ``<script>`` element.

    ``<``, ``>``, ``&``, U+2028 and U+2029 are written as ``\\uXXXX`` escapes, so no string can
    close the element or start a comment, whatever it contains.
    """
    text = json.dumps(value, ensure_ascii=True, allow_nan=False, separators=(",", ":"))
    for ch, esc in (
        ("<", "\\u003c"),
        (">", "\\u003e"),
        ("&", "\\u0026"),
        ("\u2028", "\\u2028"),
        ("\u2029", "\\u2029"),
    ):
        text = text.replace(ch, esc)
    return text


_LOADER_JS = """
(function () {
  "use strict";
  var root = document.documentElement;
  var data = JSON.parse(document.getElementById("%(data_id)s").textContent);
  document.getElementById("scara-title").textContent = data.title;
  var legend = document.getElementById("scara-legend");
  data.tracks.forEach(function (entry) {
    var li = document.createElement("li");
    li.textContent = entry.description ? entry.name + ": " + entry.description : entry.name;
    legend.appendChild(li);
  });
  try {
    var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
    window.viewer = viewer;
    data.commands.forEach(function (b64) {
      var bin = atob(b64);
      var bytes = new Uint8Array(bin.length);
      for (var i = 0; i < bin.length; i++) { bytes[i] = bin.charCodeAt(i); }
      viewer.handle_command_bytearray(bytes);
    });
    root.setAttribute("data-scara-clips", String(viewer.animator.actions.length));
    root.setAttribute("data-scara-duration", String(viewer.animator.duration));
    root.setAttribute("data-scara-status", "ready");
    // Show the animation controls (play / pause / time) with the scene tree folded.
    var folders = viewer.gui.__folders || {};
    if (folders.Scene) { folders.Scene.close(); }
    viewer.gui.open();
    window.setInterval(function () {
      root.setAttribute("data-scara-time", viewer.animator.time.toFixed(2));
    }, 250);
  } catch (err) {
    root.setAttribute("data-scara-status", "error");
    document.getElementById("scara-error").textContent =
      "The 3D viewer could not start (" + err + "). It needs a browser with WebGL enabled.";
  }
})();
"""

_PAGE = """<!DOCTYPE html>
<html lang="en" data-scara-status="loading">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy" content="%(csp)s">
<meta name="generator" content="scara-robust">
<title>%(title)s</title>
<style>
body { margin: 0; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#scara-info { position: absolute; left: 8px; top: 8px; padding: 6px 10px; color: #fff;
  background: rgba(0, 0, 0, 0.45); border-radius: 4px; font-size: 13px; max-width: 45vw; }
#scara-info h1 { font-size: 15px; margin: 0 0 4px 0; }
#scara-info ul { margin: 0; padding-left: 18px; }
#scara-error { color: #ffb0b0; }
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="scara-info"><h1 id="scara-title"></h1><ul id="scara-legend"></ul>
<div>Black line: reference path of the tool; red: its actual path. Translucent arms: other
vertices. Controls (top right): Animations &rarr; play / pause / reset / time / timeScale.</div>
<div id="scara-error"></div>
<noscript>This animation needs JavaScript and WebGL.</noscript></div>
<script>%(viewer_js)s</script>
<script type="application/json" id="%(data_id)s">%(data_json)s</script>
<script>%(loader_js)s</script>
</body>
</html>
"""


def _render_html(
    title: str, tracks: Sequence[Track], encoded: Sequence[str], meta: Mapping[str, Any]
) -> str:
    data = {
        "title": title,
        "tracks": [
            {"name": tr.name, "description": tr.description} for tr in tracks if tr.show_label
        ],
        "meta": dict(meta),
        "commands": list(encoded),
    }
    viewer_js = _viewer_js()
    loader_js = _LOADER_JS % {"data_id": _DATA_ELEMENT_ID}
    # Only these two scripts may run (by hash): even markup that slipped into the page could not
    # execute, and nothing may be fetched (default-src 'none').
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(js.encode("utf-8")).digest()).decode() + "'"
        for js in (viewer_js, loader_js)
    )
    csp = f"default-src 'none'; script-src {hashes}; style-src 'unsafe-inline'; img-src data: blob:"
    return _PAGE % {
        "csp": csp,
        "title": html.escape(title, quote=True)
        .replace("\u2028", "&#8232;")
        .replace("\u2029", "&#8233;"),
        "viewer_js": viewer_js,
        "data_id": _DATA_ELEMENT_ID,
        "data_json": _json_for_script(data),
        "loader_js": loader_js,
    }


def _encode(commands: Sequence[Mapping[str, Any]]) -> list[str]:
    *_, umsgpack = _meshcat()
    return [
        base64.b64encode(umsgpack.packb(cmd, force_float_precision="single")).decode("ascii")
        for cmd in commands
    ]


def _build(
    robot: Robot,
    tracks: Sequence[Track],
    fps: float,
    *,
    title: str | None,
    loop: bool,
    max_frames: int,
    camera_position: Sequence[float] | None,
    max_mesh_triangles: int,
) -> tuple[str, _Scene]:
    scene = _build_scene(
        robot,
        tracks,
        fps,
        loop=loop,
        max_frames=max_frames,
        camera_position=camera_position,
        max_mesh_triangles=max_mesh_triangles,
    )
    te = time.perf_counter()
    encoded = _encode(scene.commands)
    meta = {
        "robot": robot.name,
        "fps": fps,
        "n_frames": scene.n_frames,
        "duration_s": scene.duration,
    }
    page = _render_html(title if title is not None else robot.name, tracks, encoded, meta)
    scene.timings["encode"] = time.perf_counter() - te
    return page, scene


def build_animation(
    robot: Robot,
    tracks: Sequence[Track],
    fps: float = 30.0,
    *,
    title: str | None = None,
    loop: bool = True,
    max_frames: int = 100_000,
    camera_position: Sequence[float] | None = None,
    max_mesh_triangles: int = 1_000_000,
) -> str:
    """Build the self-contained HTML page animating ``tracks`` of ``robot``.

    Parameters
    ----------
    robot
        The arm (its ``visual_model`` is drawn; mesh paths were vetted by ``load_robot``).
    tracks
        The arms to draw, each with its own trajectory, offset, payload mass and opacity.
    fps
        Frame rate of the animation clip [frames/s]; trajectories are linearly interpolated onto
        it and play back in real time.
    title
        Page title and heading (plain text); default: the robot's name.
    loop
        Repeat the clip forever (``False``: play once).
    max_frames
        Refuse animations with more frames than this.
    camera_position
        Initial camera position in meshcat's (three.js, y-up) camera frame [m]; default: far
        enough to see every track.
    max_mesh_triangles
        A mesh with more triangles is drawn as its bounding box (with a warning), to keep the
        file small (each triangle costs 36 bytes before base64, per solid arm).

    Returns
    -------
    str
        The HTML text (UTF-8 when written), with meshcat's viewer inlined.

    Raises
    ------
    RenderError
        Empty ``tracks``, joint counts that do not match the robot, a bad ``fps``, too many frames.

    Warns
    -----
    UserWarning
        For geometry drawn by a stand-in (too many triangles, unsupported shape).
    """
    page, scene = _build(
        robot,
        tracks,
        fps,
        title=title,
        loop=loop,
        max_frames=max_frames,
        camera_position=camera_position,
        max_mesh_triangles=max_mesh_triangles,
    )
    for message in scene.warnings:
        if message not in robot.warnings:  # the robot's own are in robot.warnings already
            _warnings.warn(message, UserWarning, stacklevel=2)
    return page


# ----------------------------------------------------------------------------------------------
# trajectories.npz -> views
# ----------------------------------------------------------------------------------------------


def _rms_error(q: NDArray[np.float64], y_model: NDArray[np.float64]) -> NDArray[np.float64]:
    """RMS of ``q - y_model`` over time and joints, per vertex ``(V,)``; ``nan`` if diverged."""
    rms = np.empty(q.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        for v in range(q.shape[0]):  # one vertex at a time: no (V, T, n) temporaries
            err = np.asarray(q[v], dtype=float) - y_model
            rms[v] = math.sqrt(float(np.einsum("ij,ij->", err, err)) / max(1, err.size))
    rms[~np.isfinite(rms)] = np.nan
    return rms


def worst_vertex(q_without: NDArray[np.float64], y_model: NDArray[np.float64]) -> int:
    """Index of the vertex with the largest RMS of ``q_without - y_model`` over all joints.

    Vertices whose trajectory is not finite (diverged) are skipped.

    Raises
    ------
    RenderError
        Every vertex diverged.
    """
    return _worst_of(_rms_error(np.asarray(q_without), np.asarray(y_model, dtype=float)))


def _worst_of(rms: NDArray[np.float64]) -> int:
    if not np.any(np.isfinite(rms)):
        raise RenderError("every vertex trajectory is non-finite (diverged): nothing to animate.")
    return int(np.nanargmax(rms))


def nominal_vertex(
    params: NDArray[np.float64], nominal: Sequence[float] | NDArray[np.float64] | None = None
) -> int:
    """Index of the vertex closest to the nominal parameters.

    Distances are measured with each parameter scaled by its range over the vertices.

    Parameters
    ----------
    params
        ``(V, P)`` parameter vectors of the vertices.
    nominal
        The nominal vector; default: the centre of the vertices' box (Table 1's nominal values are
        the centres of their intervals).
    """
    p = np.asarray(params, dtype=float)
    if p.ndim != 2 or p.shape[0] == 0:
        raise RenderError(f"params must have shape (V, P) with V >= 1, got {p.shape}.")
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = 0.5 * (lo + hi) if nominal is None else np.asarray(nominal, dtype=float)
    scale = np.where(hi > lo, hi - lo, 1.0)
    return int(np.argmin(np.sum(((p - centre) / scale) ** 2, axis=1)))


def _mass_column(param_names: Sequence[str], mass_param: str | None) -> int | None:
    names = list(param_names)
    if mass_param is not None:
        if mass_param not in names:
            raise RenderError(f"mass parameter '{mass_param}' is not in param_names {names}.")
        return names.index(mass_param)
    for i, name in enumerate(names):
        if re.fullmatch(r"m\d*|mass.*|.*_mass", name.lower()):
            return i
    return None


def tracks_for_views(
    data: Mapping[str, NDArray[Any]],
    views: Sequence[ViewName],
    *,
    structure: str | None = None,
    mass_param: str | None = None,
    spacing: float = 2.2,
    max_ghosts: int = 24,
    ghost_opacity: float = 0.18,
    ghost_keyframe_fps: float = 10.0,
) -> tuple[list[Track], list[str]]:
    """The :class:`Track` list for ``views`` of a ``trajectories.npz`` content.

    Parameters
    ----------
    data
        Arrays of the file (``t``, ``params``, ``param_names``, ``q_without``, ``q_with`` or
        ``q_with_<structure>``, ``y_model``).
    views
        ``"worst"``: the worst vertex without and with the compensator; ``"nominal"``: the
        vertex closest to the nominal parameters (with the compensator when available);
        ``"all"``: ``"worst"`` plus every other vertex as translucent ghosts on both arms.
    structure
        Which compensated trajectories to use (``"two_dof"``, ``"prefilter"``); default
        ``q_with``, else ``q_with_two_dof``, else ``q_with_prefilter``.
    mass_param
        Name of the payload-mass parameter in ``param_names``; default: the file's
        ``payload_mass`` ``(V,)`` array if any, else the paper's mass parameter (``m4``) or a
        name like ``m``, ``m<digits>``, ``mass...``.
    spacing
        Distance between the arms' bases [m] (they stand along the world y axis).
    max_ghosts
        At most this many ghosts per arm (spread over the range of errors).
    ghost_opacity
        Opacity of a ghost arm.
    ghost_keyframe_fps
        Keyframes per second of a ghost [1/s] (the viewer interpolates in between).

    Returns
    -------
    (list of Track, list of str)
        The tracks and warnings.
    """
    warnings: list[str] = []
    for key in ("t", "q_without", "y_model"):
        if key not in data:
            raise DesignFileError(
                f"trajectories file lacks the array '{key}'; it needs t, params, param_names, "
                "q_without, q_with (or q_with_<structure>), r and y_model (DESIGN.md)."
            )
    t = np.asarray(data["t"], dtype=float).reshape(-1)
    q_without = np.asarray(data["q_without"], dtype=float)
    y_model = np.asarray(data["y_model"], dtype=float)
    if (
        q_without.ndim != 3
        or q_without.shape[1] != t.shape[0]
        or y_model.shape != q_without.shape[1:]
    ):
        raise DesignFileError(
            f"inconsistent shapes: t {t.shape}, q_without {q_without.shape} (want (V, T, n)), "
            f"y_model {y_model.shape} (want (T, n))."
        )
    n_vertices = q_without.shape[0]
    if structure is not None:
        key = f"q_with_{structure.replace('-', '_')}"
        if key not in data:
            raise DesignFileError(f"trajectories file has no '{key}' (structure '{structure}').")
        with_key: str | None = key
    else:
        with_key = next(
            (k for k in ("q_with", "q_with_two_dof", "q_with_prefilter") if k in data), None
        )
    q_with = None
    if with_key is not None:
        q_with = np.asarray(data[with_key], dtype=float)
        if q_with.shape != q_without.shape:
            raise DesignFileError(
                f"'{with_key}' has shape {q_with.shape}, q_without {q_without.shape}."
            )
    with_label = "with compensator"
    if with_key is not None and with_key != "q_with":
        with_label += f" ({with_key.removeprefix('q_with_').replace('_', '-')})"
    elif with_key == "q_with" and "q_with_structure" in data:
        main = str(np.asarray(data["q_with_structure"]).reshape(-1)[0])
        with_label += f" ({re.sub(r'[^A-Za-z0-9_-]+', '', main)[:20]})" if main else ""

    params = (
        np.asarray(data["params"], dtype=float) if "params" in data else np.zeros((n_vertices, 0))
    )
    names = (
        [str(x) for x in np.asarray(data["param_names"]).reshape(-1)]
        if "param_names" in data
        else []
    )
    masses: NDArray[np.float64] | None = None
    if mass_param is None and "payload_mass" in data:
        masses = np.asarray(data["payload_mass"], dtype=float).reshape(-1)
        if masses.shape != (n_vertices,) or not np.all(np.isfinite(masses) & (masses > 0)):
            warnings.append("payload_mass in the file is not (V,) positive numbers; ignored")
            masses = None
    if masses is None:
        mass_col = _mass_column(names, mass_param) if params.shape[1] else None
        if mass_col is not None:
            masses = params[:, mass_col]
        else:
            warnings.append(
                "no payload-mass parameter found in param_names; the payload is drawn at its "
                "nominal mass"
            )

    def mass_of(v: int) -> float | None:
        return None if masses is None else float(masses[v])

    def describe(v: int) -> str:
        if not names or params.shape[1] != len(names):
            return f"vertex {v}"
        return f"vertex {v}: " + ", ".join(f"{nm}={params[v, i]:.4g}" for i, nm in enumerate(names))

    view_set = list(dict.fromkeys(views))
    for view in view_set:
        if view not in ("nominal", "worst", "all"):
            raise RenderError(f"unknown view '{view}'; choose from 'worst', 'nominal', 'all'.")
    rms = _rms_error(q_without, y_model)  # nan where q_without diverged
    diverged = [int(v) for v in np.flatnonzero(~np.isfinite(rms))]
    if diverged:
        warnings.append(f"vertices {diverged} diverged without the compensator and are not drawn")
    skipped_with: list[int] = []

    def with_ok(v: int) -> bool:
        assert q_with is not None
        ok = bool(np.all(np.isfinite(q_with[v])))
        if not ok and v not in skipped_with:
            skipped_with.append(v)
        return ok

    # (name, vertex, compensated); the nominal arm comes first, then without, then with
    arms: list[tuple[str, int, bool]] = []
    if "nominal" in view_set:
        nominal = None
        for key in ("params_nominal", "param_nominal", "nominal"):
            if key in data:
                nominal = np.asarray(data[key], dtype=float).reshape(-1)
        v_nom = nominal_vertex(params, nominal) if params.shape[1] else 0
        if q_with is not None and with_ok(v_nom):
            arms.append((f"nominal vertex, {with_label}", v_nom, True))
        elif q_with is None and np.isfinite(rms[v_nom]):
            arms.append(("nominal vertex, without compensator", v_nom, False))
    worst = None
    if "worst" in view_set or "all" in view_set:
        worst = _worst_of(rms)
        arms.append(("worst vertex, without compensator", worst, False))
        if q_with is None:
            warnings.append(
                "no compensated trajectories (q_with...) in the file: only 'without' is drawn"
            )
        elif with_ok(worst):
            arms.append((f"worst vertex, {with_label}", worst, True))
    ghosts: list[tuple[int, int]] = []  # (arm slot, vertex)
    if "all" in view_set:
        order = [int(v) for v in np.argsort(np.nan_to_num(rms, nan=-1.0)) if np.isfinite(rms[v])]
        order = [v for v in order if v != worst]
        if len(order) > max_ghosts:
            warnings.append(
                f"{len(order)} other vertices; {max_ghosts} of them (spread over the error range) "
                "are drawn as ghosts (max_ghosts)"
            )
            picks = np.unique(np.round(np.linspace(0, len(order) - 1, max_ghosts)).astype(int))
            order = [order[i] for i in picks]
        for slot, (_, vertex, _) in enumerate(arms):
            if vertex == worst:
                ghosts.extend((slot, v) for v in order)

    if not arms:
        raise RenderError("no trajectory left to draw (every selected vertex diverged).")

    def q_of(v: int, compensated: bool) -> NDArray[np.float64]:
        source = q_with if compensated else q_without
        assert source is not None
        return np.asarray(source[v], dtype=float)

    offsets = [(0.0, (i - 0.5 * (len(arms) - 1)) * spacing, 0.0) for i in range(len(arms))]
    tracks = [
        Track(
            name=name,
            q=q_of(v, comp),
            t=t,
            offset=offsets[i],
            payload_mass=mass_of(v),
            q_reference=y_model,
            description=describe(v),
        )
        for i, (name, v, comp) in enumerate(arms)
    ]
    for slot, v in ghosts:
        comp = arms[slot][2]
        if comp and not with_ok(v):
            continue
        tracks.append(
            Track(
                name=f"ghost {describe(v)} ({'with' if comp else 'without'})",
                q=q_of(v, comp),
                t=t,
                offset=offsets[slot],
                payload_mass=mass_of(v),
                opacity=ghost_opacity,
                show_label=False,
                show_path=False,
                keyframe_fps=ghost_keyframe_fps,
                simple_geometry=True,
            )
        )
    if skipped_with:
        warnings.append(
            f"vertices {sorted(skipped_with)} diverged with the compensator and are not drawn"
        )
    return tracks, warnings


class _NpzArrays(Mapping[str, NDArray[Any]]):
    """Arrays of an open ``.npz``, read on first access (the unused ones are never read)."""

    def __init__(self, npz_path: Path) -> None:
        if not npz_path.is_file():
            raise DesignFileError(f"trajectories file not found: '{npz_path}'.")
        self._path = npz_path
        try:
            self._npz = np.load(npz_path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise DesignFileError(f"cannot read '{npz_path}' as a .npz file ({exc}).") from exc
        if not hasattr(self._npz, "files"):
            raise DesignFileError(f"'{npz_path}' is a single .npy array, not a .npz of arrays.")
        self._cache: dict[str, NDArray[Any]] = {}

    def _memmap(self, key: str) -> NDArray[Any] | None:
        """Map an uncompressed member into memory (only the vertices used are then read)."""
        import zipfile

        try:
            zf = self._npz.zip
            info = zf.getinfo(key + ".npy")
            if info.compress_type != zipfile.ZIP_STORED:
                return None
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                else:
                    return None
                header_len = fh.tell()
            if dtype.hasobject or int(np.prod(shape)) * dtype.itemsize < (1 << 20):
                return None
            with open(self._path, "rb") as raw:
                raw.seek(info.header_offset)
                local = raw.read(30)
            if local[:4] != b"PK\x03\x04":
                return None
            name_len = int.from_bytes(local[26:28], "little")
            extra_len = int.from_bytes(local[28:30], "little")
            offset = info.header_offset + 30 + name_len + extra_len + header_len
            arr = np.memmap(
                self._path,
                dtype=dtype,
                mode="r",
                offset=offset,
                shape=shape,
                order="F" if fortran else "C",
            )
            return np.asarray(arr)
        except (KeyError, ValueError, OSError, AttributeError):
            return None

    def __getitem__(self, key: str) -> NDArray[Any]:
        if key not in self._cache:
            mapped = self._memmap(key)
            if mapped is not None:
                self._cache[key] = mapped
                return mapped
            try:
                self._cache[key] = self._npz[key]
            except ValueError as exc:
                raise DesignFileError(
                    f"cannot read array '{key}' of '{self._path}' ({exc}); object arrays are "
                    "refused for safety."
                ) from exc
        return self._cache[key]

    def __iter__(self) -> Any:
        return iter(self._npz.files)

    def __len__(self) -> int:
        return len(self._npz.files)

    def __contains__(self, key: object) -> bool:
        return key in self._npz.files

    def close(self) -> None:
        self._cache.clear()
        self._npz.close()


def _urdf_from_npz(data: Mapping[str, NDArray[Any]], npz_path: Path) -> Path | None:
    if "urdf" not in data:
        return None
    raw = np.asarray(data["urdf"]).reshape(-1)
    if raw.size == 0 or not str(raw[0]):
        return None
    p = Path(str(raw[0])).expanduser()
    if not p.is_absolute():
        beside = npz_path.parent / p
        p = beside if beside.exists() else p
    return p


def animate_trajectories(
    npz_path: str | Path,
    out_html: str | Path,
    *,
    view: ViewName | Sequence[ViewName] = DEFAULT_VIEWS,
    fps: float = 30.0,
    package_map: Mapping[str, str | Path] | None = None,
    allow_outside_paths: bool = False,
    urdf: str | Path | None = None,
    structure: str | None = None,
    mass_param: str | None = None,
    max_ghosts: int = 24,
    loop: bool = True,
) -> AnimationResult:
    """Write a self-contained HTML animation of a ``trajectories.npz``.

    Parameters
    ----------
    npz_path
        The results file (DESIGN.md contract: ``t``, ``params``, ``param_names``, ``q_without``,
        ``q_with`` / ``q_with_<structure>``, ``r``, ``y_model``, optionally ``urdf``).
    out_html
        The HTML file to write (its folder is created if needed).
    view
        One view or several: ``"worst"`` (worst vertex without and with the compensator, side by
        side), ``"nominal"`` (the nominal vertex), ``"all"`` (``"worst"`` with every vertex as a
        translucent ghost). Default :data:`DEFAULT_VIEWS` (worst pair plus nominal).
    fps
        Frame rate of the clip [frames/s]; playback is in real time.
    package_map
        ``{package: folder}`` for ``package://`` mesh URIs of the URDF.
    allow_outside_paths
        Permit mesh paths outside the URDF's folder and the package folders.
    urdf
        The robot's URDF; default: the file's ``urdf`` entry, else the bundled SR 60.
    structure, mass_param, max_ghosts
        See :func:`tracks_for_views`.
    loop
        Repeat the clip forever.

    Returns
    -------
    AnimationResult

    Raises
    ------
    DesignFileError
        The npz is missing, unreadable or inconsistent.
    UnsafePathError
        A mesh path escapes the allowed folders (see ``allow_outside_paths``).
    URDFError, RenderError
        The robot cannot be loaded or drawn.
    """

    t_start = time.perf_counter()
    npz = Path(npz_path)
    out = Path(out_html)
    data = _NpzArrays(npz)
    try:
        return _animate(
            data,
            npz,
            out,
            urdf,
            view,
            fps,
            package_map,
            allow_outside_paths,
            structure,
            mass_param,
            max_ghosts,
            loop,
            t_start,
        )
    finally:
        data.close()


def _animate(
    data: _NpzArrays,
    npz: Path,
    out: Path,
    urdf: str | Path | None,
    view: ViewName | Sequence[ViewName],
    fps: float,
    package_map: Mapping[str, str | Path] | None,
    allow_outside_paths: bool,
    structure: str | None,
    mass_param: str | None,
    max_ghosts: int,
    loop: bool,
    t_start: float,
) -> AnimationResult:
    urdf_path = Path(urdf) if urdf is not None else _urdf_from_npz(data, npz)
    warnings: list[str] = []
    if urdf_path is None:
        urdf_path = bundled_urdf()
    robot = load_robot(urdf_path, package_map=package_map, allow_outside_paths=allow_outside_paths)
    views: tuple[ViewName, ...] = (view,) if isinstance(view, str) else tuple(view)  # type: ignore[assignment]
    if not views:
        raise RenderError("no view requested; pass view='worst', 'nominal' or 'all'.")
    if "joint_names" in data:
        file_joints = tuple(str(x) for x in np.asarray(data["joint_names"]).reshape(-1))
        if file_joints != robot.joint_names:
            raise DesignFileError(
                f"'{npz}' holds trajectories of joints {list(file_joints)}, but the robot "
                f"'{robot.name}' ({robot.urdf_path}) has {list(robot.joint_names)}; pass the "
                "URDF the simulation used (urdf=...)."
            )
    tracks, view_warnings = tracks_for_views(
        data, views, structure=structure, mass_param=mass_param, max_ghosts=max_ghosts
    )
    warnings.extend(view_warnings)
    t_loaded = time.perf_counter()
    page, scene = _build(
        robot,
        tracks,
        fps,
        title=f"{robot.name}: {', '.join(views)}",
        loop=loop,
        max_frames=100_000,
        camera_position=None,
        max_mesh_triangles=1_000_000,
    )
    t_built = time.perf_counter()
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise RenderError(f"cannot write '{out}': {exc.strerror}.") from exc
    t_end = time.perf_counter()
    timings = {
        "load": t_loaded - t_start,
        "kinematics": scene.timings.get("kinematics", 0.0),
        "encode": scene.timings.get("encode", 0.0),
        "build": t_built - t_loaded,
        "write": t_end - t_built,
        "total": t_end - t_start,
    }
    all_warnings = tuple(dict.fromkeys([*scene.warnings, *warnings]))
    return AnimationResult(
        path=out,
        size_bytes=out.stat().st_size,
        n_frames=scene.n_frames,
        fps=float(fps),
        views=tuple(views),
        tracks=tuple(tr.name for tr in tracks),
        warnings=all_warnings,
        timings=MappingProxyType(timings),
    )
