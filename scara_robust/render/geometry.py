"""The robot's visual geometry as meshcat scene objects, converted by Pinocchio.

The conversion is Pinocchio's own (``pinocchio.visualize.MeshcatVisualizer``), run against a
recording window instead of a meshcat server (nothing is started, no port is bound): boxes,
cylinders, spheres, ellipsoids, cones and capsules are drawn as themselves, convex shapes and
meshes Pinocchio loaded as their triangles, STL and OBJ files as the files themselves with the
URDF's mesh scale, COLLADA (DAE) files with their own materials and textures. Each part keeps
its placement in its parent joint's frame; the scene puts it under that joint.

COLLADA files are untrusted input, read by Pinocchio's converter and by the viewer: before the
converter sees one, it is parsed without DTDs or entities, and every texture it names must be a
file below the DAE's own folder (``allow_outside_paths`` lifts that). A DAE that fails these
checks is drawn as the triangles Pinocchio loaded from it, with a warning.
"""

from __future__ import annotations

import copy
import re
import warnings as _warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import coal
import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

with _warnings.catch_warnings():
    _warnings.simplefilter("ignore", DeprecationWarning)  # pyzmq's ioloop notice
    import meshcat
    import meshcat.geometry as mcg
    from pinocchio.visualize.meshcat_visualizer import MeshcatVisualizer

__all__ = [
    "GeometrySettings",
    "VisualPart",
    "box_object",
    "color_int",
    "slug",
    "visual_parts",
    "with_opacity",
]

_COLLADA_NS = "{http://www.collada.org/2005/11/COLLADASchema}"
#: Formats the viewer loads from the embedded file itself (the mesh scale goes in the placement).
_FILE_FORMATS = {"_meshfile", "_meshfile_geometry"}


@dataclass(frozen=True)
class GeometrySettings:
    """How visual geometry is converted.

    Attributes
    ----------
    simple
        Draw every mesh as its bounding box (for ghosts: a mesh is embedded once per solid arm).
    max_triangles
        A mesh with more triangles is drawn as its bounding box, with a warning (each triangle
        costs about 36 bytes of the page per solid arm).
    allow_outside_paths
        Permit DAE textures outside the DAE's folder.
    """

    simple: bool = False
    max_triangles: int = 1_000_000
    allow_outside_paths: bool = False


@dataclass(frozen=True)
class VisualPart:
    """One visual geometry object, ready to be put into the scene.

    Attributes
    ----------
    name
        Scene-tree name: index plus the geometry's name reduced to ``[A-Za-z0-9_.-]``.
    parent_joint
        Index of the joint it moves with.
    placement
        ``(4, 4)`` pose in the parent joint's frame [m], the mesh scale included where the viewer
        draws the file itself.
    obj
        The lowered meshcat object (three.js JSON: ``metadata``, ``geometries``, ``materials``,
        ``object``); copy it before changing it.
    rgba
        The URDF colour of the part.
    kind
        ``"shape"``, ``"mesh file"``, ``"collada"``, ``"triangles"`` or ``"bounding box"``.
    """

    name: str
    parent_joint: int
    placement: NDArray[np.float64]
    obj: Mapping[str, Any]
    rgba: tuple[float, ...]
    kind: str


class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: keeps the commands instead of sending them."""

    def __init__(self) -> None:
        self.commands: list[dict[str, Any]] = []

    def send(self, command: Any) -> None:
        self.commands.append(command.lower())


def slug(text: str, index: int) -> str:
    """A scene-tree path element: index plus the name reduced to ``[A-Za-z0-9_.-]``."""
    clean = re.sub(r"[^A-Za-z0-9_.-]+", "_", text)[:40].strip("_.") or "item"
    return f"{index:02d}_{clean}"


def color_int(rgba: Sequence[float] | NDArray[np.float64]) -> int:
    """``0xRRGGBB`` of an RGB(A) colour in [0, 1]."""
    rgb = [min(255, max(0, round(255 * float(c)))) for c in rgba[:3]]
    return (rgb[0] << 16) | (rgb[1] << 8) | rgb[2]


def box_object(size: Sequence[float], color: int, opacity: float = 1.0) -> dict[str, Any]:
    """The lowered meshcat object of a box [m] with a Lambert material."""
    material = mcg.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1.0)
    return mcg.Mesh(mcg.Box([float(s) for s in size]), material).lower()


def _collada_problem(path: Path, allow_outside: bool) -> str | None:
    """Why the DAE at ``path`` may not be given to the converter, or ``None`` if it may."""
    try:
        root = SafeET.parse(path, forbid_dtd=True).getroot()
    except Exception as exc:  # defusedxml's errors, ParseError, OSError: all mean "refuse"
        return f"cannot be parsed safely ({type(exc).__name__})"
    folder = path.resolve().parent
    images = root.iter(f"{_COLLADA_NS}library_images")  # what the converter embeds
    for element in (e for lib in images for e in lib.iter(f"{_COLLADA_NS}init_from")):
        text = (element.text or "").strip()
        if not text:
            continue
        if re.match(r"^[a-z][a-z0-9+.-]*:", text, flags=re.I):
            return f"names the texture '{text}' by URI; only relative files are embedded"
        texture = (folder / text).resolve()
        if not allow_outside and not texture.is_relative_to(folder):
            return f"names the texture '{text}' outside its folder (allow_outside_paths=True)"
        if not texture.is_file():
            return f"names the texture '{text}', which does not exist"
    return None


def _bounding_box(gobj: Any) -> tuple[dict[str, Any], NDArray[np.float64]]:
    shape = gobj.geometry
    shape.computeLocalAABB()
    lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
    pose = np.eye(4)
    pose[:3, 3] = 0.5 * (hi + lo)
    return box_object(hi - lo, color_int(gobj.meshColor)), pose


def _triangle_count(shape: Any) -> int:
    if isinstance(shape, coal.BVHModelBase):
        return int(shape.num_tris)
    if isinstance(shape, coal.ConvexBase):
        return int(getattr(shape, "num_polygons", 0))
    return 0


def _convert(
    viz: MeshcatVisualizer, window: _RecordingWindow, gobj: Any
) -> tuple[dict[str, Any] | None, list[str]]:
    """Pinocchio's conversion of one geometry object: its lowered object and its warnings."""
    window.commands.clear()
    with _warnings.catch_warnings(record=True) as caught:
        _warnings.simplefilter("always")
        viz.loadViewerGeometryObject(gobj, pin.GeometryType.VISUAL)
    objects = [c["object"] for c in window.commands if c.get("type") == "set_object"]
    messages = [str(w.message).splitlines()[0] for w in caught]
    return (objects[-1] if objects else None), messages


def _kind_of(obj: Mapping[str, Any], shape: Any) -> str:
    inner = obj.get("object", {}).get("type", "")
    geometries = obj.get("geometries") or [{}]
    if inner == "_meshfile_object":
        return "collada"
    if geometries[0].get("type") in _FILE_FORMATS:
        return "mesh file"
    if isinstance(shape, (coal.BVHModelBase, coal.ConvexBase)):
        return "triangles"
    return "shape"


def _part(
    viz: MeshcatVisualizer,
    window: _RecordingWindow,
    gobj: Any,
    index: int,
    settings: GeometrySettings,
    warnings: list[str],
) -> VisualPart:
    name = str(gobj.name)
    shape = gobj.geometry
    is_mesh = isinstance(shape, (coal.BVHModelBase, coal.ConvexBase))
    simple = settings.simple and is_mesh
    if is_mesh and not simple and _triangle_count(shape) > settings.max_triangles:
        warnings.append(
            f"mesh of visual '{name}' has {_triangle_count(shape)} triangles, more than "
            f"max_mesh_triangles={settings.max_triangles}; drawn as its bounding box"
        )
        simple = True
    obj = None
    if not simple:
        candidate = gobj
        mesh_path = Path(str(gobj.meshPath)) if gobj.meshPath else None
        if mesh_path is not None and mesh_path.suffix.lower() == ".dae":
            problem = _collada_problem(mesh_path, settings.allow_outside_paths)
            if problem is not None:
                warnings.append(
                    f"the COLLADA file of visual '{name}' {problem}; drawn as its triangles"
                )
                candidate = gobj.copy()
                candidate.meshPath = ""  # the converter then uses the triangles Pinocchio loaded
        obj, messages = _convert(viz, window, candidate)
        warnings.extend(f"visual '{name}': {m}" for m in messages)
    rgba = tuple(float(c) for c in np.asarray(gobj.meshColor, dtype=float))
    placement = np.asarray(gobj.placement.homogeneous, dtype=float)
    if obj is None:
        if not simple:
            warnings.append(f"visual '{name}' cannot be converted; drawn as its bounding box")
        box, pose = _bounding_box(gobj)
        return VisualPart(
            slug(name, index), int(gobj.parentJoint), placement @ pose, box, rgba, "bounding box"
        )
    kind = _kind_of(obj, shape)
    if kind in ("mesh file", "collada"):  # the viewer draws the file unscaled
        placement = placement @ np.diag([*np.asarray(gobj.meshScale, dtype=float), 1.0])
    return VisualPart(slug(name, index), int(gobj.parentJoint), placement, obj, rgba, kind)


def visual_parts(
    model: pin.Model,
    visual_model: pin.GeometryModel,
    settings: GeometrySettings,
    warnings: list[str],
) -> list[VisualPart]:
    """Every visual geometry object of ``visual_model`` as a :class:`VisualPart`.

    Parameters
    ----------
    model
        The kinematic model the geometry belongs to.
    visual_model
        The visual geometry (from :func:`scara_robust.model.robot.load_robot`, whose mesh paths
        were confined to the URDF's folder and the package map).
    settings
        Simplification and path rules.
    warnings
        Sentences describing stand-ins (bounding boxes, refused files) are appended here.
    """
    window = _RecordingWindow()
    viz = MeshcatVisualizer(model, None, visual_model)
    viz.initViewer(viewer=meshcat.Visualizer(window=window))
    viz.viewerVisualGroupName = "visuals"
    return [
        _part(viz, window, gobj, i, settings, warnings)
        for i, gobj in enumerate(visual_model.geometryObjects)
    ]


def with_opacity(obj: Mapping[str, Any], opacity: float) -> dict[str, Any]:
    """A copy of a lowered object whose materials have ``opacity`` times their own."""
    out = copy.deepcopy(dict(obj))
    if opacity >= 1.0:
        return out
    for material in out.get("materials", []):
        material["opacity"] = float(material.get("opacity", 1.0)) * opacity
        material["transparent"] = True
        material["depthWrite"] = False
    return out
