"""Uncertain parameters, the uncertainty box, grids and random interior samples.

A parameter is either the payload mass (``kind="mass"``) or the viscous friction coefficient of
one joint (``kind="friction"``, with the joint's index). The box is the Cartesian product of the
parameter intervals; grids take any number of levels per axis (levels are equally spaced from
``low`` to ``high``; with an odd number of levels the nominal value is used as the middle level,
so that 3 levels are exactly ``(low, nominal, high)`` as in the paper).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = ["Parameter", "ParameterKind", "UncertaintyBox", "load_box_file"]

ParameterKind = Literal["mass", "friction"]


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
        vals = (self.nominal, self.low, self.high)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            raise ParameterError(
                f"parameter '{self.name}': nominal/low/high must be finite numbers, got {vals}."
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
        """``n`` grid levels from ``low`` to ``high`` (the nominal in the middle for odd ``n``)."""
        if n < 1:
            raise ParameterError(f"parameter '{self.name}': need at least 1 level, got {n}.")
        if n == 1:
            return np.array([self.nominal])
        if n % 2 == 1:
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
        cls, rows: Iterable[Sequence[object]] | Iterable[dict[str, object]]
    ) -> UncertaintyBox:
        """Build a box from ``(name, nominal, low, high, kind, joint)`` rows or dicts."""
        params = []
        for row in rows:
            try:
                if isinstance(row, dict):
                    params.append(
                        Parameter(
                            name=str(row["name"]),
                            nominal=float(row["nominal"]),  # type: ignore[arg-type]
                            low=float(row["low"]),  # type: ignore[arg-type]
                            high=float(row["high"]),  # type: ignore[arg-type]
                            kind=row["kind"],  # type: ignore[arg-type]
                            joint=None if row.get("joint") is None else int(row["joint"]),  # type: ignore[call-overload]
                        )
                    )
                else:
                    name, nominal, low, high, kind, joint = row
                    params.append(
                        Parameter(
                            str(name),
                            float(nominal),  # type: ignore[arg-type]
                            float(low),  # type: ignore[arg-type]
                            float(high),  # type: ignore[arg-type]
                            kind,  # type: ignore[arg-type]
                            None if joint is None else int(joint),  # type: ignore[call-overload]
                        )
                    )
            except (KeyError, TypeError, ValueError) as exc:
                if isinstance(exc, ParameterError):
                    raise
                raise ParameterError(
                    f"bad parameter row {row!r}: {exc}. Each parameter needs name, nominal, low, "
                    "high, kind ('mass' or 'friction') and joint (index, or null for the mass)."
                ) from exc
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

    def grid(self, levels: int | Sequence[int] = 3) -> NDArray[np.float64]:
        """All vertices of a grid over the box, shape ``(V, P)``, last parameter fastest.

        Parameters
        ----------
        levels
            Levels per axis (one int for all, or one per parameter). 3 gives the paper's
            (min, nominal, max); 2 gives the corners.
        """
        if isinstance(levels, (int, np.integer)):
            per_axis = [int(levels)] * len(self)
        else:
            per_axis = [int(n) for n in levels]
            if len(per_axis) != len(self):
                raise ParameterError(
                    f"got {len(per_axis)} level counts for {len(self)} parameters; give one per "
                    "parameter or a single integer."
                )
        axes = [p.levels(n) for p, n in zip(self.parameters, per_axis, strict=True)]
        return np.array(list(itertools.product(*axes)), dtype=float)

    def corners(self) -> NDArray[np.float64]:
        """The ``2**P`` corners of the box, shape ``(2**P, P)``."""
        return self.grid(2)

    def sample(self, n: int, seed: int | None = 0) -> NDArray[np.float64]:
        """``n`` points drawn uniformly in the box interior, shape ``(n, P)``, reproducible."""
        if n < 0:
            raise ParameterError(f"sample count must be >= 0, got {n}.")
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
    """
    import json

    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"uncertainty box file not found: '{p}'.")
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() == ".toml":
            try:
                import tomllib
            except ModuleNotFoundError:  # Python 3.10
                raise ParameterError(
                    "TOML box files need Python >= 3.11; write the box as JSON instead."
                ) from None
            doc = tomllib.loads(text)
        else:
            doc = json.loads(text)
    except ValueError as exc:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise ParameterError(f"box file '{p}' cannot be parsed: {exc}.") from exc
    rows = doc.get("parameters") if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not rows:
        raise ParameterError(
            f"box file '{p}' needs a non-empty list 'parameters' of tables with name, nominal, "
            "low, high, kind and joint."
        )
    fixed = []
    for row in rows:
        if not isinstance(row, dict):
            raise ParameterError(f"box file '{p}': every parameter must be a table, got {row!r}.")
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
    return UncertaintyBox.from_rows(fixed)
