"""Reading a joint reference ``r(t)`` from a CSV or NPZ file (``simulate --reference FILE``).

* CSV: a header line, then one row per sample: ``t`` [s] followed by one column per joint
  [rad or m] (named after the joints or not; the order is the robot's).
* NPZ: arrays ``t`` ``(T,)`` and ``q_ref`` ``(T, n)``, read without pickles.

Times must start at 0, increase strictly and be finite; between samples the reference is
interpolated linearly, after the last sample it holds the last value.
"""

from __future__ import annotations

import csv
import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError

__all__ = ["MAX_REFERENCE_SAMPLES", "TabulatedReference", "load_reference_file"]

#: Largest number of samples read from a reference file.
MAX_REFERENCE_SAMPLES = 1_000_000


@dataclass(frozen=True, eq=False)
class TabulatedReference:
    """A sampled reference, linearly interpolated (callable of time [s]).

    Attributes
    ----------
    t
        ``(T,)`` sample times [s], from 0, strictly increasing.
    q
        ``(T, n)`` joint positions [rad or m].
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]

    @property
    def horizon(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t[-1])

    def __call__(self, time_s: float) -> NDArray[np.float64]:
        return np.array([np.interp(time_s, self.t, self.q[:, k]) for k in range(self.q.shape[1])])


def _read_csv(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise SimulationError(f"reference file '{path}' is not UTF-8 text.") from None
    rows = list(csv.reader(io.StringIO(text)))
    if len(rows) < 2:
        raise SimulationError(f"reference file '{path}' needs a header line and samples.")
    try:
        data = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=float)
    except ValueError as exc:
        raise SimulationError(
            f"reference file '{path}': {exc}; every cell must be a number."
        ) from None
    if data.ndim != 2 or data.shape[1] < 2:
        raise SimulationError(f"reference file '{path}' needs columns t, then one per joint.")
    return data[:, 0], data[:, 1:]


def _read_npz(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    try:
        with np.load(path, allow_pickle=False) as data:
            if "t" not in data or "q_ref" not in data:
                raise SimulationError(f"reference file '{path}' needs arrays t and q_ref.")
            return np.asarray(data["t"], dtype=float), np.asarray(data["q_ref"], dtype=float)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise SimulationError(
            f"reference file '{path}' is not a readable npz file ({exc})."
        ) from None


def load_reference_file(path: str | Path, n_joints: int) -> TabulatedReference:
    """Read a reference from a ``.csv`` or ``.npz`` file (see the module docstring).

    Raises
    ------
    SimulationError
        Missing or malformed file, wrong number of joints, bad times, non-finite values.
    """
    p = Path(path)
    if not p.is_file():
        raise SimulationError(f"reference file not found: '{p}'.")
    t, q = _read_npz(p) if p.suffix.lower() == ".npz" else _read_csv(p)
    q = q.reshape(len(t), -1) if q.ndim == 1 and n_joints == 1 else q
    if t.ndim != 1 or q.ndim != 2 or q.shape != (t.size, n_joints):
        raise SimulationError(
            f"reference file '{p}' has {q.shape} joint samples for {t.shape} times; expected "
            f"({t.size}, {n_joints}): one column per joint of the robot."
        )
    if not 2 <= t.size <= MAX_REFERENCE_SAMPLES:
        raise SimulationError(f"reference file '{p}' needs 2 to {MAX_REFERENCE_SAMPLES} samples.")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise SimulationError(f"reference file '{p}' holds non-finite values.")
    if t[0] != 0 or np.any(np.diff(t) <= 0):
        raise SimulationError(f"reference file '{p}': times must start at 0 and increase.")
    return TabulatedReference(t, q)
