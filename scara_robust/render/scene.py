"""The animated scene: meshcat commands that draw each arm and play its joint trajectory.

Every arm is a subtree ``/meshcat/scara/<arm>/j<joint>/<part>``: the joint nodes are animated
(one clip per moving joint, keyframes from Pinocchio's forward kinematics), the visual parts
(:mod:`scara_robust.render.geometry`) and the payload sit under their joint. Lines show the
tool's reference and actual paths; labels are text sprites drawn on a canvas by the viewer (no
markup). Keyframes are packed as ``Float32Array`` ``times`` / ``values`` (which three.js's
``KeyframeTrack.parse`` accepts), several times smaller and faster than meshcat's per-key dicts.
"""

from __future__ import annotations

import math
import time
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
import umsgpack
from numpy.typing import NDArray

from ..errors import RenderError
from ..model.robot import Robot
from .geometry import GeometrySettings, VisualPart, box_object, slug, visual_parts, with_opacity
from .tracks import Track

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # pyzmq's ioloop notice
    import meshcat.commands as mcc
    import meshcat.geometry as mcg
    import meshcat.path as mcp

__all__ = ["Scene", "SceneSettings", "build_scene", "quaternions_xyzw"]

_SCENE_ROOT = "scara"
_LABEL_SCALE = 1.2  # [m], side of a label sprite
_ALUMINIUM_DENSITY = 2700.0  # [kg/m^3], sets the drawn size of the payload cube


@dataclass(frozen=True)
class SceneSettings:
    """Clip and viewer options of a scene.

    Attributes
    ----------
    fps
        Frame rate of the clip [frames/s]; trajectories are linearly interpolated onto it and
        play back in real time.
    loop
        Repeat the clip forever (``False``: play once).
    max_frames
        Refuse clips with more frames than this.
    camera_position
        Initial camera position in meshcat's (three.js, y-up) camera frame [m]; default: far
        enough to see every arm.
    max_mesh_triangles
        A mesh with more triangles is drawn as its bounding box (with a warning).
    allow_outside_paths
        Permit COLLADA textures outside the DAE's folder.
    """

    fps: float = 30.0
    loop: bool = True
    max_frames: int = 100_000
    camera_position: tuple[float, float, float] | None = None
    max_mesh_triangles: int = 1_000_000
    allow_outside_paths: bool = False


class _TextTexture:
    """meshcat's ``_text`` texture: the viewer draws ``text`` on a canvas (no markup)."""

    field = "textures"

    def __init__(self, text: str, font_size: int = 48) -> None:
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
        self.uuid = str(uuid.uuid4())
        self.texture = _TextTexture(text)
        self.scale = scale

    def lower(self) -> dict[str, Any]:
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
class Scene:
    """meshcat commands that draw and animate the arms, and facts about them.

    Attributes
    ----------
    commands
        Lowered meshcat commands (``set_object``, ``set_transform``, ``set_property``, then one
        ``set_animation``), in order.
    n_frames
        Frames of the clip.
    duration
        Its length [s].
    warnings
        One sentence per stand-in or problem.
    timings
        Seconds spent: ``geometry``, ``kinematics``, ``scene``.
    """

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


def quaternions_xyzw(rot: NDArray[np.float64]) -> NDArray[np.float64]:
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


def _translation(xyz: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    m = np.eye(4)
    m[:3, 3] = xyz
    return m


def _check(robot: Robot, tracks: Sequence[Track], settings: SceneSettings) -> None:
    if not tracks:
        raise RenderError("nothing to animate: pass at least one Track.")
    fps = settings.fps
    if not (math.isfinite(fps) and fps > 0):
        raise RenderError(f"fps must be a positive number of frames per second, got {fps}.")
    nq = robot.arm_model.nq
    for tr in tracks:
        if tr.q.shape[1] != nq:
            raise RenderError(
                f"track '{tr.name}' has {tr.q.shape[1]} joint columns, the robot "
                f"'{robot.name}' has {nq} joints ({', '.join(robot.joint_names)})."
            )


def _tool(robot: Robot) -> tuple[int, NDArray[np.float64]]:
    """Joint and local point [m] whose path is drawn: the payload's centre, else the last joint."""
    payload = robot.payload
    if payload is None:
        return robot.arm_model.njoints - 1, np.zeros(3)
    local = payload.placement[:3, :3] @ payload.com + payload.placement[:3, 3]
    return robot.payload_joint_id(), np.asarray(local, dtype=float)


def _part_sets(
    robot: Robot, tracks: Sequence[Track], settings: SceneSettings, warnings: list[str]
) -> dict[bool, list[VisualPart]]:
    """Visual parts, detailed and simplified (for ghosts), as far as some track needs them."""
    if robot.visual_model is None:
        warnings.append(f"robot '{robot.name}' has no visual model; only the paths are drawn")
        return {}
    return {
        simple: visual_parts(
            robot.arm_model,
            robot.visual_model,
            GeometrySettings(
                simple=simple,
                max_triangles=settings.max_mesh_triangles,
                allow_outside_paths=settings.allow_outside_paths,
            ),
            warnings,
        )
        for simple in sorted({tr.simple_geometry for tr in tracks})
    }


@dataclass
class _Arm:
    """What one arm's commands need: its track, path, sampled poses and tool path."""

    track: Track
    path: Any  # meshcat.path.Path
    key_frames: NDArray[np.int64]
    poses: NDArray[np.float64]
    tool_xyz: NDArray[np.float64]


def _joint_commands(
    arm: _Arm, robot: Robot, parts: Sequence[VisualPart], fps: float, tool_joint: int
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Per joint: its clip, its initial pose, its visual parts and (on the tool joint) payload."""
    tr = arm.track
    commands: list[dict[str, Any]] = []
    clips: list[dict[str, Any]] = []
    for j in range(robot.arm_model.njoints):
        node = arm.path.append(f"j{j:02d}")
        if j > 0:
            rot = arm.poses[:, j, :3, :3]
            clips.append(
                _clip(
                    node.lower(), fps, arm.key_frames, arm.poses[:, j, :3, 3], quaternions_xyzw(rot)
                )
            )
        commands.append(mcc.SetTransform(arm.poses[0, j], node).lower())
        for part in parts:
            if part.parent_joint != j:
                continue
            path = node.append(part.name).lower()
            obj = with_opacity(part.obj, float(tr.opacity))
            commands.append({"type": "set_object", "object": obj, "path": path})
            commands.append(
                {"type": "set_transform", "matrix": _matrix(part.placement), "path": path}
            )
        if robot.payload is not None and j == tool_joint:
            commands.extend(_payload_commands(robot, tr, node))
    return commands, clips


def _matrix(pose: NDArray[np.float64]) -> list[float]:
    """A 4x4 pose in meshcat's column-major order."""
    return [float(x) for x in np.asarray(pose, dtype=float).T.reshape(-1)]


def _payload_commands(robot: Robot, tr: Track, node: Any) -> list[dict[str, Any]]:
    payload = robot.payload
    assert payload is not None
    mass = payload.mass_nominal if tr.payload_mass is None else tr.payload_mass
    side = (mass / _ALUMINIUM_DENSITY) ** (1.0 / 3.0)
    path = node.append("payload").lower()
    pose = np.asarray(payload.placement) @ _translation(np.asarray(payload.com))
    return [
        {
            "type": "set_object",
            "object": box_object([side] * 3, 0xB22222, tr.opacity),
            "path": path,
        },
        {"type": "set_transform", "matrix": _matrix(pose), "path": path},
    ]


def _line_commands(arm: _Arm, reference_xyz: NDArray[np.float64] | None) -> list[dict[str, Any]]:
    tr = arm.track
    lines: list[tuple[str, NDArray[np.float64], int]] = []
    if reference_xyz is not None:
        lines.append(("reference_path", reference_xyz, 0x202020))
    if tr.show_path:
        lines.append(("tool_path", arm.tool_xyz, 0xD62728))
    commands = []
    for name, xyz, color in lines:
        line = mcg.Line(
            mcg.PointsGeometry(xyz.T.astype(np.float32)),
            mcg.LineBasicMaterial(color=color, opacity=min(1.0, 0.3 + tr.opacity)),
        )
        commands.append(mcc.SetObject(line, path=arm.path.append(name)).lower())
    return commands


def _label_commands(arm: _Arm) -> list[dict[str, Any]]:
    tr = arm.track
    if not tr.show_label:
        return []
    top = float(np.max(arm.poses[0, :, 2, 3])) if arm.poses.shape[1] else 0.0
    texts = [x.strip() for x in tr.name.split(",") if x.strip()] or [tr.name]
    commands = []
    for li, text in enumerate(texts):
        path = arm.path.append(f"label{li}")
        sprite = _Sprite(text, _LABEL_SCALE)
        commands.append({"type": "set_object", "object": sprite.lower(), "path": path.lower()})
        height = top + 0.35 + 0.16 * _LABEL_SCALE * (len(texts) - 1 - li)
        commands.append(mcc.SetTransform(_translation((0.0, 0.0, height)), path).lower())
    return commands


def _viewer_commands(
    tracks: Sequence[Track], clips: list[dict[str, Any]], settings: SceneSettings
) -> list[dict[str, Any]]:
    """Background, camera and the animation of every clip."""
    commands = [mcc.SetProperty("visible", False, mcp.Path(("Axes",))).lower()]
    background = mcp.Path(("Background",))
    commands.append(mcc.SetProperty("top_color", [0.97, 0.97, 0.98], background).lower())
    commands.append(mcc.SetProperty("bottom_color", [0.70, 0.74, 0.80], background).lower())
    camera = settings.camera_position
    if camera is None:
        offsets = np.array([tr.offset for tr in tracks])
        span = float(np.ptp(offsets[:, 1])) if len(tracks) > 1 else 0.0
        dist = 1.7 + 0.7 * span
        # meshcat's camera frame is three.js's (y up): (x, y, z)_camera = (x, z, -y)_world.
        camera = (dist, 0.5 * dist, 0.15 * dist)
    cam = mcp.Path(("Cameras", "default", "rotated", "<object>"))
    commands.append(mcc.SetProperty("position", [float(x) for x in camera], cam).lower())
    commands.append(
        {
            "type": "set_animation",
            "animations": clips,
            "options": {"play": True, "repetitions": math.inf if settings.loop else 1},
            "path": "",
        }
    )
    return commands


def build_scene(robot: Robot, tracks: Sequence[Track], settings: SceneSettings) -> Scene:
    """The meshcat commands that draw ``tracks`` of ``robot`` and play them.

    Raises
    ------
    RenderError
        No track, joint counts that do not match the robot, a bad ``fps``, too many frames.
    """
    t0 = time.perf_counter()
    _check(robot, tracks, settings)
    warnings: list[str] = list(robot.warnings)
    times = _frame_times(tracks, settings.fps, settings.max_frames)
    parts = _part_sets(robot, tracks, settings, warnings)
    timings = {"geometry": time.perf_counter() - t0, "kinematics": 0.0}
    model = robot.arm_model
    tool = _tool(robot)
    root = mcp.Path(("meshcat", _SCENE_ROOT))
    commands: list[dict[str, Any]] = []
    clips: list[dict[str, Any]] = []
    references: dict[tuple[int, int, int], NDArray[np.float64]] = {}
    for ti, tr in enumerate(tracks):
        tk = time.perf_counter()
        key_frames = _key_frames(times.shape[0], settings.fps, tr.keyframe_fps)
        poses, tool_xyz = _placements(model, _resample(tr, times[key_frames]), tool)
        reference = None
        if tr.q_reference is not None:  # arms usually share one reference: its path once
            key = (id(tr.q_reference), id(tr.t), key_frames.size)
            if key not in references:
                sampled = _resample(tr, times[key_frames], "q_reference")
                references[key] = _placements(model, sampled, tool)[1]
            reference = references[key]
        timings["kinematics"] += time.perf_counter() - tk
        arm = _Arm(tr, root.append(slug(tr.name, ti)), key_frames, poses, tool_xyz)
        commands.append(mcc.SetTransform(_translation(tr.offset), arm.path).lower())
        joint_commands, joint_clips = _joint_commands(
            arm, robot, parts.get(tr.simple_geometry, []), settings.fps, tool[0]
        )
        commands += joint_commands + _line_commands(arm, reference) + _label_commands(arm)
        clips += joint_clips
    te = time.perf_counter()
    commands += _viewer_commands(tracks, clips, settings)
    timings["scene"] = time.perf_counter() - te
    return Scene(commands, int(times.shape[0]), float(times[-1]), warnings, timings)
