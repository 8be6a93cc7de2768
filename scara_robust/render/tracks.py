"""What the animation shows: :class:`Track` (one arm) and the choice of arms for a view.

A view picks vertices of a simulated family: ``"worst"`` (the vertex with the largest RMS
tracking error without the compensator, drawn without and with it, side by side),
``"nominal"`` (the vertex closest to the nominal parameters) and ``"all"`` (``"worst"`` plus
the other vertices as translucent ghosts). The family comes from a ``trajectories.npz`` or
straight from the simulation results (:meth:`TrajectorySet.from_results`).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DesignFileError, RenderError

if TYPE_CHECKING:
    from ..sim.core import SimulationResult

__all__ = [
    "DEFAULT_VIEWS",
    "Track",
    "TrajectorySet",
    "ViewName",
    "ViewSelection",
    "ViewSettings",
    "nominal_vertex",
    "tracks_for_views",
    "worst_vertex",
]

ViewName = Literal["nominal", "worst", "all"]

#: Views drawn by default (and by ``scara-robust reproduce``): the nominal vertex and the worst
#: vertex without and with the compensator, side by side.
DEFAULT_VIEWS: tuple[ViewName, ...] = ("worst", "nominal")

_WITH_KEYS = ("q_with", "q_with_two_dof", "q_with_prefilter")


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
class ViewSettings:
    """How the arms of a view are chosen and laid out.

    Attributes
    ----------
    structure
        Which compensated trajectories to use (``"two-dof"``, ``"prefilter"``); default the
        main one (``q_with``), else two-dof, else prefilter.
    mass_param
        Name of the payload-mass parameter; default: the file's ``payload_mass`` array if any,
        else a parameter named ``m``, ``m<digits>``, ``mass...`` or ``..._mass``.
    spacing
        Distance between the arms' bases [m] (they stand along the world y axis).
    max_ghosts
        At most this many ghosts per arm for ``"all"`` (spread over the range of errors).
    ghost_opacity
        Opacity of a ghost arm, in (0, 1].
    ghost_keyframe_fps
        Keyframes per second of a ghost [1/s] (the viewer interpolates in between).
    """

    structure: str | None = None
    mass_param: str | None = None
    spacing: float = 2.2
    max_ghosts: int = 24
    ghost_opacity: float = 0.18
    ghost_keyframe_fps: float = 10.0


@dataclass(frozen=True, eq=False)
class TrajectorySet:
    """A simulated family, as the views need it.

    Attributes
    ----------
    t
        ``(T,)`` sample times [s].
    q_without
        ``(V, T, n)`` joint positions without compensator [rad or m].
    q_with
        ``(V, T, n)`` with the compensator, or ``None``.
    with_label
        How the compensated arm is named (``"with compensator (two-dof)"``).
    y_model
        ``(T, n)`` reference-model output ``M r``.
    params, param_names
        ``(V, P)`` parameter vectors and their names.
    payload_mass
        ``(V,)`` payload mass per vertex [kg], or ``None`` (drawn at the nominal mass).
    nominal
        ``(P,)`` nominal parameter vector, or ``None`` (the centre of the vertices' box).
    warnings
        Problems met while reading the family.
    """

    t: NDArray[np.float64]
    q_without: NDArray[np.float64]
    q_with: NDArray[np.float64] | None
    with_label: str
    y_model: NDArray[np.float64]
    params: NDArray[np.float64]
    param_names: tuple[str, ...]
    payload_mass: NDArray[np.float64] | None = None
    nominal: NDArray[np.float64] | None = None
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        t, q, ym = self.t, self.q_without, self.y_model
        if q.ndim != 3 or q.shape[1] != t.shape[0] or ym.shape != q.shape[1:]:
            raise DesignFileError(
                f"inconsistent shapes: t {t.shape}, q_without {q.shape} (want (V, T, n)), "
                f"y_model {ym.shape} (want (T, n))."
            )
        if self.q_with is not None and self.q_with.shape != q.shape:
            raise DesignFileError(
                f"compensated trajectories have shape {self.q_with.shape}, q_without {q.shape}."
            )

    @property
    def n_vertices(self) -> int:
        """Number of vertices ``V``."""
        return int(self.q_without.shape[0])

    @classmethod
    def from_arrays(
        cls, data: Mapping[str, ArrayLike], settings: ViewSettings = ViewSettings()
    ) -> TrajectorySet:
        """The family in the arrays of a ``trajectories.npz`` (read lazily where possible).

        Raises
        ------
        DesignFileError
            A required array is missing, or the shapes disagree.
        """
        for key in ("t", "q_without", "y_model"):
            if key not in data:
                raise DesignFileError(
                    f"trajectories file lacks the array '{key}'; it needs t, params, "
                    "param_names, q_without, q_with (or q_with_<structure>), r and y_model."
                )
        t = np.asarray(data["t"], dtype=float).reshape(-1)
        q_without = np.asarray(data["q_without"], dtype=float)
        with_key = _with_key(data, settings.structure)
        q_with = None if with_key is None else np.asarray(data[with_key], dtype=float)
        n_vertices = q_without.shape[0] if q_without.ndim == 3 else 0
        params = (
            np.asarray(data["params"], dtype=float)
            if "params" in data
            else np.zeros((n_vertices, 0))
        )
        names = (
            tuple(str(x) for x in np.asarray(data["param_names"]).reshape(-1))
            if "param_names" in data
            else ()
        )
        warnings: list[str] = []
        masses = _masses(data, params, names, settings.mass_param, warnings)
        nominal = next(
            (
                np.asarray(data[k], dtype=float).reshape(-1)
                for k in ("params_nominal", "param_nominal", "nominal")
                if k in data
            ),
            None,
        )
        return cls(
            t=t,
            q_without=q_without,
            q_with=q_with,
            with_label=_with_label(data, with_key),
            y_model=np.asarray(data["y_model"], dtype=float),
            params=params,
            param_names=names,
            payload_mass=masses,
            nominal=nominal,
            warnings=tuple(warnings),
        )

    @classmethod
    def from_results(
        cls,
        without: SimulationResult,
        with_: Mapping[str, SimulationResult] | None,
        y_model: ArrayLike,
        settings: ViewSettings = ViewSettings(),
    ) -> TrajectorySet:
        """The family straight from the simulation results (nothing is written or read).

        Parameters
        ----------
        without
            The family without compensator.
        with_
            ``{structure: result}`` of the compensated families (may be empty).
        y_model
            ``(T, n)`` reference-model output at ``without.t``.
        settings
            ``structure`` picks the compensated family (default: two-dof, else the first).
        """
        families = dict(with_ or {})
        name = settings.structure
        if name is not None and name not in families:
            raise RenderError(
                f"no simulation with the '{name}' compensator; have {list(families)}."
            )
        if name is None:
            name = "two-dof" if "two-dof" in families else next(iter(families), None)
        masses = np.asarray(without.payload_mass, dtype=float).reshape(-1)
        ok = masses.shape == (without.q.shape[0],) and bool(
            np.all(np.isfinite(masses) & (masses > 0))
        )
        return cls(
            t=np.asarray(without.t, dtype=float),
            q_without=without.q,
            q_with=None if name is None else families[name].q,
            with_label="with compensator" + ("" if name is None else f" ({name})"),
            y_model=np.asarray(y_model, dtype=float),
            params=np.asarray(without.params, dtype=float),
            param_names=tuple(without.param_names),
            payload_mass=masses if ok else None,
        )


@dataclass(frozen=True)
class ViewSelection:
    """The arms chosen for some views.

    Attributes
    ----------
    tracks
        The arms, solid ones first (nominal, worst without, worst with), then the ghosts.
    warnings
        One sentence per problem met (diverged vertices, ghosts left out, ...).
    """

    tracks: tuple[Track, ...]
    warnings: tuple[str, ...] = field(default=())

    def __iter__(self) -> Any:
        # ``tracks, warnings = tracks_for_views(...)`` keeps working
        return iter((list(self.tracks), list(self.warnings)))


def _with_key(data: Mapping[str, Any], structure: str | None) -> str | None:
    if structure is None:
        return next((k for k in _WITH_KEYS if k in data), None)
    key = f"q_with_{structure.replace('-', '_')}"
    if key not in data:
        raise DesignFileError(f"trajectories file has no '{key}' (structure '{structure}').")
    return key


def _with_label(data: Mapping[str, Any], with_key: str | None) -> str:
    label = "with compensator"
    if with_key is not None and with_key != "q_with":
        return label + f" ({with_key.removeprefix('q_with_').replace('_', '-')})"
    if with_key == "q_with" and "q_with_structure" in data:
        main = str(np.asarray(data["q_with_structure"]).reshape(-1)[0])
        return label + (f" ({re.sub(r'[^A-Za-z0-9_-]+', '', main)[:20]})" if main else "")
    return label


def _masses(
    data: Mapping[str, Any],
    params: NDArray[np.float64],
    names: Sequence[str],
    mass_param: str | None,
    warnings: list[str],
) -> NDArray[np.float64] | None:
    """Payload mass per vertex [kg]: the file's array, else the mass parameter, else ``None``."""
    n_vertices = params.shape[0]
    if mass_param is None and "payload_mass" in data:
        masses = np.asarray(data["payload_mass"], dtype=float).reshape(-1)
        if masses.shape == (n_vertices,) and np.all(np.isfinite(masses) & (masses > 0)):
            return masses
        warnings.append("payload_mass in the file is not (V,) positive numbers; ignored")
    col = _mass_column(names, mass_param) if params.shape[1] else None
    if col is not None:
        return params[:, col]
    warnings.append(
        "no payload-mass parameter found in param_names; the payload is drawn at its nominal mass"
    )
    return None


@dataclass
class _Picker:
    """The views' choice of vertices, step by step (state shared by the steps)."""

    family: TrajectorySet
    settings: ViewSettings
    rms: NDArray[np.float64]
    warnings: list[str]
    skipped_with: list[int] = field(default_factory=list)

    def with_ok(self, v: int) -> bool:
        assert self.family.q_with is not None
        ok = bool(np.all(np.isfinite(self.family.q_with[v])))
        if not ok and v not in self.skipped_with:
            self.skipped_with.append(v)
        return ok

    def describe(self, v: int) -> str:
        fam = self.family
        if not fam.param_names or fam.params.shape[1] != len(fam.param_names):
            return f"vertex {v}"
        values = ", ".join(f"{nm}={fam.params[v, i]:.4g}" for i, nm in enumerate(fam.param_names))
        return f"vertex {v}: {values}"

    def solid_arms(self, views: Sequence[str]) -> list[tuple[str, int, bool]]:
        """``(name, vertex, compensated)``: the nominal arm, then worst without, worst with."""
        fam = self.family
        arms: list[tuple[str, int, bool]] = []
        if "nominal" in views:
            v_nom = nominal_vertex(fam.params, fam.nominal) if fam.params.shape[1] else 0
            if fam.q_with is not None and self.with_ok(v_nom):
                arms.append((f"nominal vertex, {fam.with_label}", v_nom, True))
            elif fam.q_with is None and np.isfinite(self.rms[v_nom]):
                arms.append(("nominal vertex, without compensator", v_nom, False))
        if "worst" in views or "all" in views:
            worst = _worst_of(self.rms)
            arms.append(("worst vertex, without compensator", worst, False))
            if fam.q_with is None:
                self.warnings.append(
                    "no compensated trajectories (q_with...) in the file: only 'without' is drawn"
                )
            elif self.with_ok(worst):
                arms.append((f"worst vertex, {fam.with_label}", worst, True))
        return arms

    def ghost_vertices(self, worst: int) -> list[int]:
        """The other vertices (by increasing error), at most ``max_ghosts`` spread over them."""
        finite = [int(v) for v in np.argsort(np.nan_to_num(self.rms, nan=-1.0))]
        order = [v for v in finite if np.isfinite(self.rms[v]) and v != worst]
        limit = self.settings.max_ghosts
        if len(order) > limit:
            self.warnings.append(
                f"{len(order)} other vertices; {limit} of them (spread over the error range) "
                "are drawn as ghosts (max_ghosts)"
            )
            picks = np.unique(np.round(np.linspace(0, len(order) - 1, limit)).astype(int))
            order = [order[i] for i in picks]
        return order

    def q(self, v: int, compensated: bool) -> NDArray[np.float64]:
        source = self.family.q_with if compensated else self.family.q_without
        assert source is not None
        return np.asarray(source[v], dtype=float)

    def mass(self, v: int) -> float | None:
        masses = self.family.payload_mass
        return None if masses is None else float(masses[v])


def _solid_and_ghost_tracks(
    picker: _Picker, arms: Sequence[tuple[str, int, bool]], views: Sequence[str]
) -> list[Track]:
    fam, s = picker.family, picker.settings
    offsets = [(0.0, (i - 0.5 * (len(arms) - 1)) * s.spacing, 0.0) for i in range(len(arms))]
    tracks = [
        Track(
            name=name,
            q=picker.q(v, comp),
            t=fam.t,
            offset=offsets[i],
            payload_mass=picker.mass(v),
            q_reference=fam.y_model,
            description=picker.describe(v),
        )
        for i, (name, v, comp) in enumerate(arms)
    ]
    if "all" not in views:
        return tracks
    worst = _worst_of(picker.rms)
    ghosts = picker.ghost_vertices(worst)
    for slot, (_, vertex, comp) in enumerate(arms):
        if vertex != worst:
            continue
        for v in ghosts:
            if comp and not picker.with_ok(v):
                continue
            tracks.append(
                Track(
                    name=f"ghost {picker.describe(v)} ({'with' if comp else 'without'})",
                    q=picker.q(v, comp),
                    t=fam.t,
                    offset=offsets[slot],
                    payload_mass=picker.mass(v),
                    opacity=s.ghost_opacity,
                    show_label=False,
                    show_path=False,
                    keyframe_fps=s.ghost_keyframe_fps,
                    simple_geometry=True,
                )
            )
    return tracks


def tracks_for_views(
    data: Mapping[str, ArrayLike] | TrajectorySet,
    views: Sequence[ViewName],
    *,
    settings: ViewSettings | None = None,
    **options: Any,
) -> ViewSelection:
    """The :class:`Track` list for ``views`` of a simulated family.

    Parameters
    ----------
    data
        A :class:`TrajectorySet`, or the arrays of a ``trajectories.npz`` (``t``, ``params``,
        ``param_names``, ``q_without``, ``q_with`` or ``q_with_<structure>``, ``y_model``).
    views
        ``"worst"``: the worst vertex without and with the compensator; ``"nominal"``: the
        vertex closest to the nominal parameters (with the compensator when available);
        ``"all"``: ``"worst"`` plus every other vertex as translucent ghosts on both arms.
    settings
        Choice and layout of the arms (:class:`ViewSettings`).
    **options
        Fields of :class:`ViewSettings` to override (``structure=``, ``max_ghosts=``, ...).

    Returns
    -------
    ViewSelection
        The tracks and warnings (unpacks as ``tracks, warnings``).

    Raises
    ------
    RenderError
        An unknown view or option, or nothing left to draw.
    DesignFileError
        Missing or inconsistent arrays.
    """
    s = _with_options(settings or ViewSettings(), options)
    family = data if isinstance(data, TrajectorySet) else TrajectorySet.from_arrays(data, s)
    view_set = list(dict.fromkeys(views))
    for view in view_set:
        if view not in ("nominal", "worst", "all"):
            raise RenderError(f"unknown view '{view}'; choose from 'worst', 'nominal', 'all'.")
    warnings = list(family.warnings)
    rms = _rms_error(family.q_without, family.y_model)  # nan where q_without diverged
    diverged = [int(v) for v in np.flatnonzero(~np.isfinite(rms))]
    if diverged:
        warnings.append(f"vertices {diverged} diverged without the compensator and are not drawn")
    picker = _Picker(family, s, rms, warnings)
    arms = picker.solid_arms(view_set)
    if not arms:
        raise RenderError("no trajectory left to draw (every selected vertex diverged).")
    tracks = _solid_and_ghost_tracks(picker, arms, view_set)
    if picker.skipped_with:
        warnings.append(
            f"vertices {sorted(picker.skipped_with)} diverged with the compensator and are not "
            "drawn"
        )
    return ViewSelection(tuple(tracks), tuple(warnings))


def _with_options(settings: ViewSettings, options: Mapping[str, Any]) -> ViewSettings:
    names = set(ViewSettings.__dataclass_fields__)
    unknown = sorted(set(options) - names)
    if unknown:
        raise RenderError(f"unknown view option(s) {unknown}; known: {sorted(names)}.")
    return dataclasses.replace(settings, **options) if options else settings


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
