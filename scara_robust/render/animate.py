"""Self-contained HTML animations of joint trajectories with meshcat's viewer.

The page opens from disk with no server and no network (:mod:`scara_robust.render.page`); it
shows the arms of :mod:`scara_robust.render.tracks` in the scene of
:mod:`scara_robust.render.scene`. Three ways in:

* :func:`make_animation` draws :class:`~scara_robust.render.tracks.Track` objects of a robot;
* :func:`animate_results` draws the views of simulation results held in memory, and
  :func:`animate_arrays` those of the arrays of a ``trajectories.npz``;
* :func:`animate_trajectories` reads a ``trajectories.npz`` and writes the page to a file.

Each returns or holds an :class:`Animation`: its ``html``, shown inline in Jupyter
(``_repr_html_``: a sandboxed ``iframe``), saved with :meth:`Animation.save`, or sent to a live
meshcat server with :meth:`Animation.serve` (:mod:`scara_robust.render.live`).

Names from a URDF or a results file never become markup or script (see the page module); mesh
paths were confined by :func:`~scara_robust.model.robot.load_robot` (``allow_outside_paths``
lifts that) and the page never names a file or a URL. No output may replace an input file.
"""

from __future__ import annotations

import dataclasses
import html
import json
import os
import time
import warnings as _warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import DesignFileError, OutputPathError, RenderError
from ..io.files import atomic_write_text
from ..model.bundled import bundled_urdf
from ..model.payload import Payload
from ..model.robot import Robot, load_robot
from .live import LiveViewer, serve_commands
from .npzview import LazyNpz, urdf_of
from .page import encode_commands, json_for_script, page_html
from .scene import SceneSettings, build_scene, quaternions_xyzw
from .tracks import (
    DEFAULT_VIEWS,
    Track,
    TrajectorySet,
    ViewName,
    ViewSettings,
    nominal_vertex,
    tracks_for_views,
    worst_vertex,
)

if TYPE_CHECKING:
    from ..sim.core import SimulationResult

__all__ = [
    "CHROMIUM_HEADLESS_FLAGS",
    "DEFAULT_VIEWS",
    "Animation",
    "AnimationResult",
    "AnimationSettings",
    "Track",
    "ViewName",
    "animate_arrays",
    "animate_results",
    "animate_trajectories",
    "build_animation",
    "json_for_script",
    "make_animation",
    "nominal_vertex",
    "quaternions_xyzw",
    "tracks_for_views",
    "worst_vertex",
]

#: Flags with which headless Chromium (Debian's ``chromium``, run as root, no GPU, closed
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


@dataclass(frozen=True)
class AnimationSettings:
    """Everything that shapes an animation, with the defaults of ``scara-robust reproduce``.

    Attributes
    ----------
    views
        ``"worst"`` (worst vertex without and with the compensator, side by side),
        ``"nominal"`` (the nominal vertex), ``"all"`` (``"worst"`` with every other vertex as a
        translucent ghost); several are drawn side by side.
    title
        Page title and heading (plain text); default: robot name and views.
    scene
        Clip and viewer options (frame rate, looping, camera, mesh limits).
    selection
        Choice and layout of the arms (compensator structure, mass parameter, ghosts).
    """

    views: tuple[ViewName, ...] = DEFAULT_VIEWS
    title: str | None = None
    scene: SceneSettings = field(default_factory=SceneSettings)
    selection: ViewSettings = field(default_factory=ViewSettings)

    def __post_init__(self) -> None:
        views = (self.views,) if isinstance(self.views, str) else tuple(self.views)
        if not views:
            raise RenderError("no view requested; pass views=('worst',), ('nominal',) or ('all',).")
        for view in views:
            if view not in ("nominal", "worst", "all"):
                raise RenderError(f"unknown view '{view}'; choose from 'worst', 'nominal', 'all'.")
        object.__setattr__(self, "views", views)

    def with_options(self, **options: Any) -> AnimationSettings:
        """A copy with fields of this object or of its ``scene`` / ``selection`` replaced.

        ``view=`` is accepted for ``views`` (one name or several).
        """
        if "view" in options:
            options["views"] = options.pop("view")
        own = {k: options.pop(k) for k in ("views", "title") if k in options}
        scene_names = set(SceneSettings.__dataclass_fields__)
        view_names = set(ViewSettings.__dataclass_fields__)
        unknown = sorted(set(options) - scene_names - view_names)
        if unknown:
            known = sorted({"view", "views", "title"} | scene_names | view_names)
            raise RenderError(f"unknown animation option(s) {unknown}; known: {known}.")
        scene = {k: v for k, v in options.items() if k in scene_names}
        selection = {k: v for k, v in options.items() if k in view_names}
        return dataclasses.replace(
            self,
            **own,
            scene=dataclasses.replace(self.scene, **scene),
            selection=dataclasses.replace(self.selection, **selection),
        )


@dataclass(frozen=True, eq=False)
class Animation:
    """A built animation: its page and what it shows.

    Attributes
    ----------
    html
        The self-contained page (UTF-8 when written).
    n_frames
        Frames of the clip (at ``fps``).
    fps
        Frame rate of the clip [frames/s]; playback is in real time.
    views
        The views drawn, in order.
    tracks
        Labels of the arms drawn (ghosts included), in order.
    warnings
        One sentence per problem met (stand-in geometry, diverged vertices, ...).
    timings
        Wall-clock time per stage [s] (``kinematics``, ``encode``, ``build``, ...).
    commands
        The meshcat scene commands the page replays (what :meth:`serve` sends).
    """

    html: str = field(repr=False)
    n_frames: int
    fps: float
    views: tuple[str, ...]
    tracks: tuple[str, ...]
    warnings: tuple[str, ...]
    timings: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    commands: tuple[Mapping[str, Any], ...] = field(default=(), repr=False)

    @property
    def size_bytes(self) -> int:
        """Size of the page in UTF-8 [bytes]."""
        return len(self.html.encode("utf-8"))

    def save(self, path: str | Path, *, inputs: Sequence[str | Path] = ()) -> Path:
        """Write the page to ``path`` atomically (its folder is created if needed).

        Parameters
        ----------
        path
            The HTML file.
        inputs
            Files that must not be replaced (the trajectories, the URDF, ...).

        Raises
        ------
        OutputPathError
            ``path`` is one of ``inputs``, a folder, or in a folder that cannot be written.
        RenderError
            The file cannot be written.
        """
        out = check_output(path, inputs)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            return atomic_write_text(out, self.html)
        except OSError as exc:
            raise RenderError(f"cannot write '{out}': {exc.strerror or exc}.") from exc

    def serve(self, *, open_browser: bool = False) -> LiveViewer:
        """Show the same scene in a live meshcat server on this machine (127.0.0.1).

        Returns the running :class:`~scara_robust.render.live.LiveViewer` (its ``url``; stop
        it with ``close()``).
        """
        return serve_commands(self.commands, open_browser=open_browser)

    def _repr_html_(self) -> str:
        return iframe_html(self.html)


def iframe_html(page: str, height_px: int = 600) -> str:
    """``page`` inside a sandboxed ``iframe`` (scripts run, nothing else: no same origin)."""
    return (
        f'<iframe srcdoc="{html.escape(page, quote=True)}" sandbox="allow-scripts" '
        f'style="width: 100%; height: {int(height_px)}px; border: 0" '
        'title="scara-robust animation"></iframe>'
    )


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
    animation
        The animation itself (its ``html``, :meth:`Animation.serve`).
    """

    path: Path
    size_bytes: int
    n_frames: int
    fps: float
    views: tuple[str, ...]
    tracks: tuple[str, ...]
    warnings: tuple[str, ...]
    timings: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    animation: Animation | None = field(default=None, repr=False, compare=False)

    def _repr_html_(self) -> str:
        page = self.animation.html if self.animation is not None else self.path.read_text("utf-8")
        return iframe_html(page)


def check_output(path: str | Path, inputs: Sequence[str | Path]) -> Path:
    """``path`` as an output file, refused if it is a folder or (the same file as) an input.

    Raises
    ------
    OutputPathError
        With what to do instead.
    """
    out = Path(path)
    if out.is_dir():
        raise OutputPathError(f"the output '{out}' is a folder; name an .html file.")
    target = out.resolve()
    for given in inputs:
        src = Path(given)
        same = src.resolve() == target
        if not same and out.exists() and src.exists():
            same = os.path.samefile(out, src)
        if same:
            raise OutputPathError(
                f"the output '{out}' is the input file '{src}'; write the animation to another "
                "file (for example animation.html beside it)."
            )
    folder = target.parent
    existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
    if existing is None or not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(
            f"cannot write '{out}': folder '{existing or folder}' is not writable."
        )
    return out


def make_animation(
    robot: Robot, tracks: Sequence[Track], settings: AnimationSettings | None = None
) -> Animation:
    """The animation of ``tracks`` of ``robot``.

    Parameters
    ----------
    robot
        The arm (its ``visual_model`` is drawn; mesh paths were vetted by ``load_robot``).
    tracks
        The arms to draw, each with its own trajectory, offset, payload mass and opacity.
    settings
        Title and scene options (``settings.views`` only names the page).

    Raises
    ------
    RenderError
        Empty ``tracks``, joint counts that do not match the robot, a bad ``fps``, too many frames.
    """
    s = settings or AnimationSettings()
    t0 = time.perf_counter()
    scene = build_scene(robot, tracks, s.scene)
    te = time.perf_counter()
    encoded = encode_commands(scene.commands)
    meta = {
        "robot": robot.name,
        "fps": s.scene.fps,
        "n_frames": scene.n_frames,
        "duration_s": scene.duration,
    }
    legend = [(tr.name, tr.description) for tr in tracks if tr.show_label]
    title = s.title if s.title is not None else robot.name
    page = page_html(title, legend, encoded, meta)
    t1 = time.perf_counter()
    timings = {**scene.timings, "encode": t1 - te, "build": t1 - t0}
    return Animation(
        html=page,
        n_frames=scene.n_frames,
        fps=float(s.scene.fps),
        views=tuple(s.views),
        tracks=tuple(tr.name for tr in tracks),
        warnings=tuple(dict.fromkeys(scene.warnings)),
        timings=MappingProxyType(timings),
        commands=tuple(scene.commands),
    )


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
    """The HTML page animating ``tracks`` of ``robot`` (see :func:`make_animation`).

    Parameters
    ----------
    robot, tracks
        As for :func:`make_animation`.
    fps
        Frame rate of the clip [frames/s].
    title
        Page title and heading (plain text); default: the robot's name.
    loop
        Repeat the clip forever (``False``: play once).
    max_frames
        Refuse animations with more frames than this.
    camera_position
        Initial camera position in meshcat's (three.js, y-up) camera frame [m].
    max_mesh_triangles
        A mesh with more triangles is drawn as its bounding box (with a warning).

    Warns
    -----
    UserWarning
        For geometry drawn by a stand-in (too many triangles, unsupported shape).
    """
    scene = SceneSettings(
        fps=fps,
        loop=loop,
        max_frames=max_frames,
        camera_position=None if camera_position is None else tuple(camera_position),  # type: ignore[arg-type]
        max_mesh_triangles=max_mesh_triangles,
    )
    animation = make_animation(robot, tracks, AnimationSettings(title=title, scene=scene))
    for message in animation.warnings:
        if message not in robot.warnings:
            _warnings.warn(message, UserWarning, stacklevel=2)
    return animation.html


def _views_animation(
    robot: Robot, family: TrajectorySet, settings: AnimationSettings, t_start: float
) -> Animation:
    selection = tracks_for_views(family, settings.views, settings=settings.selection)
    title = settings.title or f"{robot.name}: {', '.join(settings.views)}"
    t_loaded = time.perf_counter()
    animation = make_animation(robot, selection.tracks, dataclasses.replace(settings, title=title))
    timings = {"load": t_loaded - t_start, **animation.timings}
    warnings = tuple(dict.fromkeys([*animation.warnings, *selection.warnings]))
    return dataclasses.replace(animation, warnings=warnings, timings=MappingProxyType(timings))


def animate_results(
    robot: Robot,
    without: SimulationResult,
    with_: Mapping[str, SimulationResult] | None = None,
    *,
    y_model: ArrayLike,
    settings: AnimationSettings | None = None,
) -> Animation:
    """The animation of simulation results held in memory (nothing is written or read).

    Parameters
    ----------
    robot
        The robot the results were simulated on.
    without
        The family without compensator.
    with_
        ``{structure: result}`` of the compensated families.
    y_model
        ``(T, n)`` reference-model output ``M r`` at ``without.t``.
    settings
        Views, title, scene and selection options.

    Raises
    ------
    RenderError
        Trajectories of another joint count, an unknown structure, nothing to draw.
    """
    t0 = time.perf_counter()
    s = settings or AnimationSettings()
    _check_joints(robot, tuple(without.joint_names), "the simulation results")
    family = TrajectorySet.from_results(without, with_, y_model, s.selection)
    return _views_animation(robot, family, s, t0)


def animate_arrays(
    robot: Robot, arrays: Mapping[str, ArrayLike], settings: AnimationSettings | None = None
) -> Animation:
    """The animation of the arrays of a ``trajectories.npz`` (held in memory or read lazily).

    Raises
    ------
    DesignFileError
        Missing or inconsistent arrays, or trajectories of another robot's joints.
    """
    t0 = time.perf_counter()
    s = settings or AnimationSettings()
    if "joint_names" in arrays:
        names = tuple(str(x) for x in np.asarray(arrays["joint_names"]).reshape(-1))
        _check_joints(robot, names, "the trajectories")
    family = TrajectorySet.from_arrays(arrays, s.selection)
    return _views_animation(robot, family, s, t0)


def _check_joints(robot: Robot, joints: tuple[str, ...], what: str) -> None:
    if joints and joints != robot.joint_names:
        raise DesignFileError(
            f"{what} hold trajectories of joints {list(joints)}, but the robot '{robot.name}' "
            f"({robot.urdf_path}) has {list(robot.joint_names)}; pass the URDF the simulation "
            "used (urdf=...)."
        )


def _strings(data: Mapping[str, Any], key: str) -> list[str]:
    return [str(x) for x in np.asarray(data[key]).reshape(-1)] if key in data else []


def _robot_of_npz(
    data: Mapping[str, Any],
    urdf_path: Path,
    package_map: Mapping[str, str | Path] | None,
    allow_outside_paths: bool,
) -> Robot:
    """The simulated robot: locked joints, package roots and payload as the file records them
    (``lock``, ``package_names``/``package_roots``, ``payload_json``); ``package_map`` adds to
    the recorded packages."""
    names, roots = _strings(data, "package_names"), _strings(data, "package_roots")
    payload_json = "".join(_strings(data, "payload_json"))
    payload: Any = "default"
    if payload_json:
        payload = Payload.from_dict(json.loads(payload_json))
    return load_robot(
        urdf_path,
        lock=_strings(data, "lock"),
        package_map={**dict(zip(names, roots, strict=False)), **dict(package_map or {})},
        allow_outside_paths=allow_outside_paths,
        payload=payload,
    )


def animate_trajectories(
    npz_path: str | Path,
    out_html: str | Path,
    settings: AnimationSettings | None = None,
    *,
    package_map: Mapping[str, str | Path] | None = None,
    allow_outside_paths: bool = False,
    urdf: str | Path | None = None,
    **options: Any,
) -> AnimationResult:
    """Write a self-contained HTML animation of a ``trajectories.npz``.

    Parameters
    ----------
    npz_path
        The results file (``t``, ``params``, ``param_names``, ``q_without``, ``q_with`` /
        ``q_with_<structure>``, ``r``, ``y_model``, optionally ``urdf``).
    out_html
        The HTML file to write (its folder is created if needed); it may not be an input file.
    settings
        Views, title, scene and selection options (:class:`AnimationSettings`).
    package_map
        ``{package: folder}`` for ``package://`` mesh URIs of the URDF.
    allow_outside_paths
        Permit mesh paths (and COLLADA textures) outside the URDF's folder and the package
        folders.
    urdf
        The robot's URDF; default: the file's ``urdf`` entry, else the bundled SR 60.
    **options
        Fields of :class:`AnimationSettings` or of its parts to override: ``view=``, ``fps=``,
        ``loop=``, ``structure=``, ``mass_param=``, ``max_ghosts=``, ...

    Returns
    -------
    AnimationResult

    Raises
    ------
    OutputPathError
        The output is an input file, a folder or not writable (checked before any work).
    RenderError
        The animation cannot be drawn.
    DesignFileError
        The npz is missing, unreadable or inconsistent.
    UnsafePathError
        A mesh path escapes the allowed folders (see ``allow_outside_paths``).
    URDFError
        The robot cannot be loaded.
    """
    t_start = time.perf_counter()
    s = (settings or AnimationSettings()).with_options(**options)
    s = s.with_options(allow_outside_paths=allow_outside_paths or s.scene.allow_outside_paths)
    npz, out = Path(npz_path), Path(out_html)
    inputs: list[Path] = [npz] + ([Path(urdf)] if urdf is not None else [])
    check_output(out, inputs)
    data = LazyNpz(npz)
    try:
        urdf_path = Path(urdf) if urdf is not None else (urdf_of(data, npz) or bundled_urdf())
        inputs.append(urdf_path)
        check_output(out, inputs)
        robot = _robot_of_npz(data, urdf_path, package_map, s.scene.allow_outside_paths)
        check_output(out, inputs + _mesh_files(robot))
        animation = animate_arrays(robot, data, s)
    finally:
        data.close()
    t_built = time.perf_counter()
    animation.save(out, inputs=inputs)
    t_end = time.perf_counter()
    timings = {**animation.timings, "write": t_end - t_built, "total": t_end - t_start}
    timings["load"] = t_built - t_start - animation.timings.get("build", 0.0)
    return AnimationResult(
        path=out,
        size_bytes=out.stat().st_size,
        n_frames=animation.n_frames,
        fps=animation.fps,
        views=animation.views,
        tracks=animation.tracks,
        warnings=animation.warnings,
        timings=MappingProxyType(timings),
        animation=animation,
    )


def _mesh_files(robot: Robot) -> list[Path]:
    visual = robot.visual_model
    if visual is None:
        return []
    return [Path(str(g.meshPath)) for g in visual.geometryObjects if str(g.meshPath)]
