"""Uncertain parameters, the uncertainty box, grids and random interior samples.

A parameter is either the payload mass (``kind="mass"``) or the viscous friction coefficient of
one joint (``kind="friction"``, with the joint's index). The box is the Cartesian product of the
parameter intervals; grids take any number of levels per axis (levels are equally spaced from
``low`` to ``high``; with an odd number of levels an interior nominal value is used as the middle
level, so that 3 levels are exactly ``(low, nominal, high)`` as in the paper). A grid's size is computed
before it is built and refused above :data:`MAX_GRID_VERTICES` unless the caller raises the limit.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BYTES_PER_VERTEX",
    "MAX_BOX_FILE_BYTES",
    "MAX_FRICTION",
    "MAX_GRID_VERTICES",
    "MAX_MASS_KG",
    "Parameter",
    "ParameterKind",
    "UncertaintyBox",
    "load_box_file",
]

ParameterKind = Literal["mass", "friction"]

#: Largest grid built without an explicit, higher ``max_vertices``: every vertex is linearized,
#: covered and simulated.
MAX_GRID_VERTICES = 20_000
#: Memory one vertex takes through a design and its 20 s simulation on a four-joint arm [bytes]
#: (trajectories of three families at 50 Hz, the linearized plant, the cover's responses):
#: what the refusal of a large grid quotes.
BYTES_PER_VERTEX = 300_000
#: Largest payload mass accepted in a box [kg].
MAX_MASS_KG = 1e4
#: Largest viscous friction accepted in a box [N m s/rad or N s/m].
MAX_FRICTION = 1e6
#: Largest box file read [bytes].
MAX_BOX_FILE_BYTES = 1 << 20


def _number(value: object, what: str) -> float:
    """A finite float from plain data; booleans and strings are not numbers."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ParameterError(f"{what} must be a number, got {value!r:.60}.")
    out = float(value)
    if not math.isfinite(out):
        raise ParameterError(f"{what} must be finite, got {out}.")
    return out


def _joint_index(value: object, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ParameterError(
            f"{what}: joint must be an index (integer) or a name, got {value!r:.60}."
        )
    return int(value)


@dataclass(frozen=True)
class Parameter:
    """One uncertain parameter with its nominal value and interval.

    Attributes
    ----------
    name
        Name used in files and plots (e.g. ``"m4"``, ``"Fv1"``).
    nominal, low, high
        Nominal value and interval, in SI units (kg; N m s/rad or N s/m).
    kind
        ``"mass"`` (payload mass, must be > 0) or ``"friction"`` (viscous, must be >= 0).
    joint
        Joint index (0-based, Pinocchio velocity order) for friction parameters, else ``None``.
    """

    name: str
    nominal: float
    low: float
    high: float
    kind: ParameterKind
    joint: int | None = None

    def __post_init__(self) -> None:
        for attr in ("nominal", "low", "high"):
            value = _number(getattr(self, attr), f"parameter '{self.name}': {attr}")
            object.__setattr__(self, attr, value)
        object.__setattr__(self, "joint", _joint_index(self.joint, f"parameter '{self.name}'"))
        limit = MAX_MASS_KG if self.kind == "mass" else MAX_FRICTION
        if self.kind in ("mass", "friction") and max(abs(self.low), abs(self.high)) > limit:
            unit = "kg" if self.kind == "mass" else "N m s/rad or N s/m"
            raise ParameterError(
                f"parameter '{self.name}': [{self.low:g}, {self.high:g}] is beyond the valid range "
                f"of a {self.kind} parameter, [0, {limit:g}] {unit}."
            )
        if self.low > self.high:
            raise ParameterError(
                f"parameter '{self.name}': min {self.low} > max {self.high}; swap them."
            )
        if not self.low <= self.nominal <= self.high:
            raise ParameterError(
                f"parameter '{self.name}': nominal {self.nominal} is outside [{self.low}, "
                f"{self.high}]; the nominal value must lie in the interval."
            )
        if self.kind == "mass":
            if self.low <= 0:
                raise ParameterError(
                    f"parameter '{self.name}': a mass must be > 0 kg, got min {self.low}."
                )
            if self.joint is not None:
                raise ParameterError(f"parameter '{self.name}': a mass parameter has no joint.")
        elif self.kind == "friction":
            if self.low < 0:
                raise ParameterError(
                    f"parameter '{self.name}': viscous friction must be >= 0, got min {self.low}."
                )
            if self.joint is None or self.joint < 0:
                raise ParameterError(
                    f"parameter '{self.name}': a friction parameter needs its joint index (>= 0)."
                )
        else:
            raise ParameterError(
                f"parameter '{self.name}': unknown kind '{self.kind}', use 'mass' or 'friction'."
            )

    @property
    def width(self) -> float:
        """Interval width ``high - low``."""
        return self.high - self.low

    def levels(self, n: int) -> NDArray[np.float64]:
        """``n`` grid levels from ``low`` to ``high``.

        For odd ``n`` the nominal is the middle level, unless it sits at an end of the interval
        (then the levels are equally spaced, so that no level repeats).
        """
        if n < 1:
            raise ParameterError(f"parameter '{self.name}': need at least 1 level, got {n}.")
        if n == 1:
            return np.array([self.nominal])
        if n % 2 == 1 and self.low < self.nominal < self.high:
            k = n // 2
            below = np.linspace(self.low, self.nominal, k + 1)
            above = np.linspace(self.nominal, self.high, k + 1)[1:]
            return np.concatenate([below, above])
        return np.linspace(self.low, self.high, n)


@dataclass(frozen=True)
class UncertaintyBox:
    """The box ``Q = Q1 x ... x QN`` of uncertain parameters.

    At most one ``mass`` parameter is allowed (the payload) and at most one friction parameter
    per joint. By convention (``design.json``) the mass parameter comes first.
    """

    parameters: tuple[Parameter, ...]

    def __post_init__(self) -> None:
        if not self.parameters:
            raise ParameterError("the uncertainty box is empty; give at least one parameter.")
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ParameterError(f"parameter names must be unique, got {names}.")
        masses = [p for p in self.parameters if p.kind == "mass"]
        if len(masses) > 1:
            raise ParameterError("only one mass (payload) parameter is supported.")
        joints = [p.joint for p in self.parameters if p.kind == "friction"]
        if len(set(joints)) != len(joints):
            raise ParameterError(f"two friction parameters act on the same joint: {joints}.")

    @classmethod
    def from_rows(
        cls, rows: Iterable[Sequence[object]] | Iterable[Mapping[str, object]]
    ) -> UncertaintyBox:
        """Build a box from ``(name, nominal, low, high, kind, joint)`` rows or mappings."""
        params = []
        for row in rows:
            try:
                if isinstance(row, Mapping):
                    fields = [row[k] for k in ("name", "nominal", "low", "high", "kind")]
                    fields.append(row.get("joint"))
                else:
                    fields = list(row)
                    if len(fields) != 6:
                        raise ValueError(f"{len(fields)} entries instead of 6")
            except (KeyError, TypeError, ValueError) as exc:
                raise ParameterError(
                    f"bad parameter row {row!r:.100}: {exc}. Each parameter needs name, nominal, "
                    "low, high, kind ('mass' or 'friction') and joint (index, or null for the mass)."
                ) from None
            name, nominal, low, high, kind, joint = fields
            if not isinstance(name, str) or not name:
                raise ParameterError(
                    f"parameter name must be a non-empty string, got {name!r:.60}."
                )
            params.append(Parameter(name, nominal, low, high, kind, joint))  # type: ignore[arg-type]
        return cls(tuple(params))

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in order."""
        return tuple(p.name for p in self.parameters)

    @property
    def nominal(self) -> NDArray[np.float64]:
        """Nominal parameter vector."""
        return np.array([p.nominal for p in self.parameters])

    @property
    def low(self) -> NDArray[np.float64]:
        """Lower corner of the box."""
        return np.array([p.low for p in self.parameters])

    @property
    def high(self) -> NDArray[np.float64]:
        """Upper corner of the box."""
        return np.array([p.high for p in self.parameters])

    @property
    def mass_index(self) -> int | None:
        """Index of the payload-mass parameter, or ``None``."""
        return next((i for i, p in enumerate(self.parameters) if p.kind == "mass"), None)

    def __len__(self) -> int:
        return len(self.parameters)

    def _levels_per_axis(self, levels: int | Sequence[int]) -> list[int]:
        if isinstance(levels, (int, np.integer)) and not isinstance(levels, bool):
            per_axis = [int(levels)] * len(self)
        else:
            if isinstance(levels, (bool, str)) or not isinstance(levels, Sequence):
                raise ParameterError(
                    f"levels must be an integer or one per parameter, got {levels!r}."
                )
            if any(isinstance(n, bool) or not isinstance(n, (int, np.integer)) for n in levels):
                raise ParameterError(f"levels must be integers, got {list(levels)!r:.80}.")
            per_axis = [int(n) for n in levels]
            if len(per_axis) != len(self):
                raise ParameterError(
                    f"got {len(per_axis)} level counts for {len(self)} parameters; give one per "
                    "parameter or a single integer."
                )
        if any(n < 1 for n in per_axis):
            raise ParameterError(f"grid levels must be >= 1, got {per_axis}.")
        return per_axis

    def grid_size(self, levels: int | Sequence[int] = 3) -> int:
        """Number of grid vertices for ``levels``, computed without building the grid."""
        return math.prod(self._levels_per_axis(levels))

    def check_grid_size(
        self, levels: int | Sequence[int] = 3, *, max_vertices: int = MAX_GRID_VERTICES
    ) -> int:
        """The grid size, or :class:`ParameterError` if it exceeds ``max_vertices``."""
        size = self.grid_size(levels)
        if size > max_vertices:
            per_axis = self._levels_per_axis(levels)
            shown = str(per_axis[0]) if len(set(per_axis)) == 1 else str(per_axis)
            raise ParameterError(
                f"the grid would have {size:.4g} vertices ({shown} levels over {len(self)} "
                f"parameters, about {size * BYTES_PER_VERTEX / 1e9:.3g} GB to design and simulate), "
                f"more than the limit of {max_vertices}: every vertex is linearized, covered and "
                "simulated. Use fewer levels (2 gives the corners) or fewer parameters, or raise "
                "the limit (max_vertices=..., CLI --max-vertices)."
            )
        return size

    def grid(
        self, levels: int | Sequence[int] = 3, *, max_vertices: int = MAX_GRID_VERTICES
    ) -> NDArray[np.float64]:
        """All vertices of a grid over the box, shape ``(V, P)``, last parameter fastest.

        Parameters
        ----------
        levels
            Levels per axis (one int for all, or one per parameter). 3 gives the paper's
            (min, nominal, max); 2 gives the corners.
        max_vertices
            Refuse (before allocating) a grid with more vertices than this.
        """
        self.check_grid_size(levels, max_vertices=max_vertices)
        per_axis = self._levels_per_axis(levels)
        axes = [p.levels(n) for p, n in zip(self.parameters, per_axis, strict=True)]
        return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, len(self))

    def corners(self) -> NDArray[np.float64]:
        """The ``2**P`` corners of the box, shape ``(2**P, P)``."""
        return self.grid(2)

    def sample(self, n: int, seed: int | None = 0) -> NDArray[np.float64]:
        """``n`` points drawn uniformly in the box interior, shape ``(n, P)``, reproducible."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParameterError(f"sample count must be an integer >= 0, got {n!r}.")
        if n > MAX_GRID_VERTICES * 10:
            raise ParameterError(
                f"{n} samples is more than the limit of {MAX_GRID_VERTICES * 10}; use fewer."
            )
        rng = np.random.default_rng(seed)
        return self.low + rng.random((n, len(self))) * (self.high - self.low)

    def contains(self, p: NDArray[np.float64], *, tol: float = 1e-12) -> bool:
        """Whether the parameter vector lies in the box (with an absolute tolerance)."""
        p = np.asarray(p, dtype=float)
        return bool(np.all(p >= self.low - tol) and np.all(p <= self.high + tol))

    def validate_vector(self, p: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """Return ``p`` as a float array after checking its length and finiteness."""
        arr = np.asarray(p, dtype=float)
        if arr.shape != (len(self),):
            raise ParameterError(
                f"parameter vector has shape {arr.shape}, expected ({len(self)},) for "
                f"parameters {self.names}."
            )
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"parameter vector {arr.tolist()} has non-finite entries.")
        for value, par in zip(arr, self.parameters, strict=True):
            if par.kind == "mass" and value <= 0:
                raise ParameterError(f"{par.name} = {value}: a mass must be > 0 kg.")
            if par.kind == "friction" and value < 0:
                raise ParameterError(f"{par.name} = {value}: viscous friction must be >= 0.")
        return arr


def _read_box_document(p: Path) -> Any:
    if p.is_dir():
        raise ParameterError(f"box file '{p}' is a folder; pass the path of a .json or .toml file.")
    if not p.is_file():
        raise ParameterError(f"uncertainty box file not found: '{p}'.")
    if p.stat().st_size > MAX_BOX_FILE_BYTES:
        raise ParameterError(
            f"box file '{p}' is larger than {MAX_BOX_FILE_BYTES} bytes; a box is a few lines."
        )
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"box file '{p}' is not UTF-8 text ({exc.reason}).") from None
    except OSError as exc:
        raise ParameterError(f"cannot read box file '{p}': {exc.strerror}.") from None
    try:
        if p.suffix.lower() == ".toml":
            return tomllib.loads(text)
        return json.loads(text)
    except RecursionError:
        raise ParameterError(f"box file '{p}' is nested too deeply to be a box.") from None
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ParameterError(f"box file '{p}' cannot be parsed: {exc}.") from None


def load_box_file(path: str | Path, joint_names: Sequence[str]) -> UncertaintyBox:
    """Read an uncertainty box from a JSON or TOML file.

    The file holds a list ``parameters`` of tables with ``name``, ``nominal``, ``low``, ``high``,
    ``kind`` (``"mass"`` or ``"friction"``) and, for friction, ``joint`` (a joint name or a
    0-based index)::

        [[parameters]]
        name = "m4"
        nominal = 3.0
        low = 2.0
        high = 4.0
        kind = "mass"

        [[parameters]]
        name = "Fv1"
        nominal = 0.5
        low = 0.2
        high = 0.8
        kind = "friction"
        joint = "joint1"

    Raises
    ------
    ParameterError
        For every malformed file (missing, a folder, not UTF-8, not JSON/TOML, too deep, wrong
        types, booleans for numbers, values out of range), naming the file.
    """
    p = Path(path)
    doc = _read_box_document(p)
    rows = doc.get("parameters") if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ParameterError(
            f"box file '{p}' needs a non-empty list 'parameters' of tables with name, nominal, "
            "low, high, kind and joint."
        )
    fixed = []
    for row in rows:
        if not isinstance(row, dict):
            raise ParameterError(
                f"box file '{p}': every parameter must be a table, got {row!r:.80}."
            )
        row = dict(row)
        joint = row.get("joint")
        if isinstance(joint, str):
            if joint not in joint_names:
                raise ParameterError(
                    f"box file '{p}': parameter '{row.get('name')}' names joint '{joint}', "
                    f"which is not one of {list(joint_names)}."
                )
            row["joint"] = list(joint_names).index(joint)
        fixed.append(row)
    try:
        return UncertaintyBox.from_rows(fixed)
    except ParameterError as exc:
        raise ParameterError(f"box file '{p}': {exc}") from None
