"""The ``trajectories.npz`` file: one writer (whole results or chunk by chunk) and one reader.

Arrays (``V`` vertices, ``T`` samples, ``n`` joints, ``P`` parameters):

========================  ===============  ========================================================
name                      shape            content
========================  ===============  ========================================================
``t``                     ``(T,)``         sample times [s]
``params``                ``(V, P)``       parameter vector of each vertex
``param_names``           ``(P,)``         their names (unicode strings)
``q_without``             ``(V, T, n)``    joint positions without compensator [rad or m]
``q_with_<structure>``    ``(V, T, n)``    with each computed compensator (``q_with_two_dof``,
                                           ``q_with_prefilter``)
``q_with``                ``(V, T, n)``    the two-dof family if computed, else the prefilter one
``q_with_structure``      ``()``           which structure ``q_with`` holds
``r``                     ``(T, n)``       joint reference
``y_model``               ``(T, n)``       reference-model output ``M r``
``payload_mass``          ``(V,)``         payload mass of each vertex [kg] (to rebuild the robot)
``urdf``                  ``()``           URDF path of the robot (string)
``joint_names``           ``(n,)``         joint names; ``joint_types`` their types
``diverged_<family>``     ``(V,)``         whether a vertex diverged (its samples from
                                           ``diverged_at_<family>`` [s] on are NaN)
``qd_*``                  ``(V, T, n)``    joint velocities, when written with ``include_qd``
``storage``               ``()``           how the trajectories were stored (see below)
========================  ===============  ========================================================

``<family>`` is ``without`` or a structure with ``-`` written ``_``.

Storage (:class:`TrajectoryFormat`): by default the trajectories are stored at every second
output sample (25 Hz for the default 0.02 s output interval; the animation draws at 30 fps
and interpolates) as float32, whose rounding error is at most ``6e-8`` relative (``3e-8`` rad
on a 1 rad motion, below the integrator's own error): 243 vertices x 3 families take 8 MB
instead of 31 MB. The figures and the summary metrics are computed from the full-rate float64
results before they are written. ``TrajectoryFormat.full_rate()`` (``--full-rate``) keeps every
sample in float64.

The file is written to a temporary file in the same folder and moved into place with
``os.replace``, so a reader never sees a half-written file; chunks of a large grid are staged in
temporary ``.npy`` files beside it (bounded memory). It is read with ``allow_pickle=False``;
:func:`open_trajectories` checks the container and every array's shape before returning.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DesignFileError, SimulationError
from ..model.structure import family_key
from ..sim.metrics import MetricsAccumulator, TrackingMetrics
from .files import atomic_write

if TYPE_CHECKING:
    from ..sim.results import SimulationResult

__all__ = [
    "REQUIRED",
    "TrajectoryFile",
    "TrajectoryFormat",
    "TrajectoryStream",
    "TrajectoryWriter",
    "family_key",
    "load_trajectories",
    "open_trajectories",
    "save_trajectories",
    "trajectory_header",
    "write_npz_atomic",
]

#: Arrays every ``trajectories.npz`` has.
REQUIRED = ("t", "params", "param_names", "q_without", "r", "y_model")

_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_COPY_BLOCK = 1 << 24  # bytes per copy when assembling the zip


@dataclass(frozen=True)
class TrajectoryFormat:
    """How trajectories are stored.

    Attributes
    ----------
    dtype
        ``"float32"`` (default; relative rounding error <= 6e-8) or ``"float64"`` (exact).
    every
        Keep every ``every``-th output sample (default 2; 1 keeps all). The last sample is
        kept when the count allows (``(T - 1) % every == 0``).
    include_qd
        Also store the joint velocities ``qd_without``, ``qd_with_<structure>``.
    """

    dtype: Literal["float32", "float64"] = "float32"
    every: int = 2
    include_qd: bool = False

    def __post_init__(self) -> None:
        if self.dtype not in ("float32", "float64"):
            raise SimulationError(f"dtype must be 'float32' or 'float64', got {self.dtype!r}.")
        if not (isinstance(self.every, int) and self.every >= 1):
            raise SimulationError(f"every must be an integer >= 1, got {self.every!r}.")

    @classmethod
    def full_rate(cls, include_qd: bool = False) -> TrajectoryFormat:
        """Every output sample in float64 (exactly the simulated arrays)."""
        return cls("float64", 1, include_qd)

    def samples(self, T: int) -> slice:
        """The kept samples of ``T``."""
        return slice(0, T, self.every)

    def describe(self) -> str:
        """The ``storage`` string written into the file."""
        return f"{self.dtype}, every {self.every} output sample(s)"


def write_npz_atomic(path: str | Path, arrays: Mapping[str, ArrayLike]) -> Path:
    """Write ``arrays`` into the ``.npz`` file ``path`` atomically (temporary file + rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:  # a file object: np.savez would append ".npz" to a path
            np.savez(fh, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]

    return atomic_write(target, write)


class TrajectoryWriter:
    """Writes ``trajectories.npz`` from chunks of vertices, in bounded memory.

    Use as a context manager: the chunks go to temporary ``.npy`` files beside ``path``; on a
    clean exit they are assembled into the ``.npz`` (atomically), on an error everything
    temporary is removed and ``path`` is untouched.

    Parameters
    ----------
    path
        Output file.
    header
        The small arrays: ``t`` (full-rate sample times), ``params``, ``param_names``, ``r``,
        ``y_model`` (full rate), ``payload_mass``, ``urdf``, ``joint_names``, ``joint_types``
        and any extra arrays.
    families
        The family names (``"without"`` first), e.g. ``("without", "prefilter", "two-dof")``.
    fmt
        :class:`TrajectoryFormat`.
    """

    def __init__(
        self,
        path: str | Path,
        header: Mapping[str, ArrayLike],
        families: Sequence[str],
        fmt: TrajectoryFormat | None = None,
    ) -> None:
        self.path = Path(path)
        self.fmt = fmt or TrajectoryFormat()
        missing = [k for k in ("t", "params", "r", "y_model", "joint_names") if k not in header]
        if missing:
            raise SimulationError(f"trajectory header lacks {missing}.")
        if not families or families[0] != "without":
            raise SimulationError(f"families must start with 'without', got {list(families)}.")
        self.families = tuple(families)
        t = np.asarray(header["t"], dtype=float)
        self.T_full = t.size
        self.keep = self.fmt.samples(self.T_full)
        self.V = int(np.shape(header["params"])[0])
        self.n = int(np.size(header["joint_names"]))
        self.header = {k: np.asarray(v) for k, v in header.items()}
        for k in ("t", "r", "y_model"):
            self.header[k] = np.asarray(self.header[k])[self.keep]
        self.T = int(self.header["t"].size)
        self.written = np.zeros(self.V, dtype=bool)
        self._dir: Path | None = None
        self._arrays: dict[str, Any] = {}

    def __enter__(self) -> TrajectoryWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._dir = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        shape = (self.V, self.T, self.n)
        names = [f"q_{self._name(f)}" for f in self.families]
        if self.fmt.include_qd:
            names += [f"qd_{self._name(f)}" for f in self.families]
        for name in names:
            self._arrays[name] = np.lib.format.open_memmap(
                self._dir / f"{name}.npy", mode="w+", dtype=self.fmt.dtype, shape=shape
            )
        for f in self.families:
            self._arrays[f"diverged_at_{family_key(f)}"] = np.full(self.V, np.nan)
        return self

    @staticmethod
    def _name(family: str) -> str:
        return "without" if family == "without" else f"with_{family_key(family)}"

    def write(
        self,
        first: int,
        q: Mapping[str, ArrayLike],
        diverged_at: Mapping[str, ArrayLike],
        qd: Mapping[str, ArrayLike] | None = None,
    ) -> None:
        """Store vertices ``first, first + 1, ...``: per family ``q`` ``(v, T_full, n)``, ``(v,)``."""
        if self._dir is None:
            raise SimulationError("TrajectoryWriter.write outside its 'with' block.")
        for f in self.families:
            a = np.asarray(q[f])
            rows = slice(first, first + a.shape[0])
            if a.shape[1:] != (self.T_full, self.n) or rows.stop > self.V:
                raise SimulationError(
                    f"chunk of family '{f}' has shape {a.shape} at vertex {first}; expected "
                    f"(v, {self.T_full}, {self.n}) within {self.V} vertices."
                )
            self._arrays[f"q_{self._name(f)}"][rows] = a[:, self.keep]
            if self.fmt.include_qd and qd is not None:
                self._arrays[f"qd_{self._name(f)}"][rows] = np.asarray(qd[f])[:, self.keep]
            self._arrays[f"diverged_at_{family_key(f)}"][rows] = np.asarray(diverged_at[f])
            self.written[rows] = True

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            if exc_type is None:
                self._finish()
        finally:
            for a in self._arrays.values():
                if isinstance(a, np.memmap):
                    a._mmap.close()  # type: ignore[attr-defined]
            self._arrays.clear()
            if self._dir is not None:
                shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None

    def _finish(self) -> None:
        if not self.written.all():
            raise SimulationError(
                f"{int((~self.written).sum())} of {self.V} vertices were never written."
            )
        small: dict[str, NDArray[Any]] = dict(self.header)
        small["storage"] = np.array(self.fmt.describe())
        for f in self.families:
            at = self._arrays[f"diverged_at_{family_key(f)}"]
            small[f"diverged_at_{family_key(f)}"] = at
            small[f"diverged_{family_key(f)}"] = np.isfinite(at)
        big = {k: v for k, v in self._arrays.items() if isinstance(v, np.memmap)}
        for v in big.values():
            v.flush()
        main = "two-dof" if "two-dof" in self.families else next(iter(self.families[1:]), None)
        members: list[tuple[str, Any]] = list(big.items())
        if main is not None:
            members.append(("q_with", big[f"q_{self._name(main)}"]))
            small["q_with_structure"] = np.array(main)

        def write(tmp: Path) -> None:
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
                for key, arr in small.items():
                    with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                        np.lib.format.write_array(fh, np.asarray(arr), allow_pickle=False)
                for key, arr in members:
                    with zf.open(f"{key}.npy", "w", force_zip64=True) as fh:
                        _copy_npy(fh, arr)

        atomic_write(self.path, write)


def _copy_npy(fh: Any, arr: np.memmap) -> None:
    """Write a memory-mapped array as a ``.npy`` member, block by block."""
    header = {
        "descr": np.lib.format.dtype_to_descr(arr.dtype),
        "fortran_order": False,
        "shape": arr.shape,
    }
    np.lib.format.write_array_header_2_0(fh, header)
    flat = arr.reshape(-1)
    step = max(1, _COPY_BLOCK // arr.dtype.itemsize)
    for i in range(0, flat.size, step):
        fh.write(np.ascontiguousarray(flat[i : i + step]).tobytes())


def save_trajectories(
    path: str | Path,
    *,
    without: SimulationResult,
    with_: Mapping[str, SimulationResult] | None = None,
    r: ArrayLike,
    y_model: ArrayLike,
    include_qd: bool = False,
    fmt: TrajectoryFormat | None = None,
    **extra: ArrayLike,
) -> Path:
    """Write the families into ``trajectories.npz`` (atomically).

    Parameters
    ----------
    path
        Output file.
    without
        The family without compensator.
    with_
        ``{structure: result}`` for each compensated family.
    r, y_model
        ``(T, n)`` reference and reference-model output at the results' times.
    include_qd
        Also store the joint velocities ``qd_without``, ``qd_with_<structure>``.
    fmt
        :class:`TrajectoryFormat` (default :meth:`TrajectoryFormat.full_rate`: the arrays as
        simulated; the command line writes the compact default ``TrajectoryFormat()``).
        ``include_qd`` overrides its field when true.
    **extra
        More arrays to store (e.g. ``params_nominal``).

    Raises
    ------
    SimulationError
        Families simulated on different vertices or time grids, or badly shaped ``r``/``y_model``.
    """
    fams = {"without": without, **dict(with_ or {})}
    fmt = fmt or TrajectoryFormat.full_rate()
    if include_qd and not fmt.include_qd:
        fmt = TrajectoryFormat(fmt.dtype, fmt.every, True)
    header = trajectory_header(without, r, y_model)
    for name, res in fams.items():
        if res.q.shape != without.q.shape or not np.array_equal(res.t, without.t):
            raise SimulationError(
                f"family '{name}' has q {res.q.shape} on another time grid than the family "
                f"without compensator {without.q.shape}; simulate them on the same vertices, "
                "horizon and output_dt."
            )
        if not np.array_equal(res.params, without.params):
            raise SimulationError(f"family '{name}' was simulated on other vertices.")
    for key, value in extra.items():
        if key in header:
            raise SimulationError(f"extra array '{key}' would overwrite a standard array.")
        header[key] = np.asarray(value)
    with TrajectoryWriter(path, header, list(fams), fmt) as w:
        w.write(
            0,
            {k: v.q for k, v in fams.items()},
            {k: v.diverged_at for k, v in fams.items()},
            {k: v.qd for k, v in fams.items()} if fmt.include_qd else None,
        )
    return Path(path)


def trajectory_header(
    without: SimulationResult, r: ArrayLike, y_model: ArrayLike
) -> dict[str, NDArray[Any]]:
    """The small arrays of a ``trajectories.npz`` from a family's result (full rate)."""
    r_ = np.asarray(r, dtype=float)
    ym = np.asarray(y_model, dtype=float)
    shape = (without.t.size, len(without.joint_names))
    if r_.shape != shape or ym.shape != shape:
        raise SimulationError(
            f"r {r_.shape} and y_model {ym.shape} must have shape (T, n) = {shape}."
        )
    return {
        "t": without.t,
        "params": without.params,
        "param_names": np.array(without.param_names, dtype=str),
        "r": r_,
        "y_model": ym,
        "payload_mass": without.payload_mass,
        "urdf": np.array(without.urdf),
        "joint_names": np.array(without.joint_names, dtype=str),
        "joint_types": np.array(without.joint_types, dtype=str),
    }


def _header_of(zf: zipfile.ZipFile, name: str, path: Path) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """Shape and dtype of member ``name`` from its ``.npy`` header (nothing else is read)."""
    try:
        with zf.open(name) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise DesignFileError(
            f"trajectories file '{path}': array '{name[:-4]}' is damaged ({exc}); write the "
            "file again (scara-robust simulate)."
        ) from exc
    if dtype.hasobject:
        raise DesignFileError(
            f"trajectories file '{path}': array '{name[:-4]}' holds Python objects, which are "
            "refused for safety (no pickles); write the file again."
        )
    return tuple(int(d) for d in shape), dtype


def _expected_shapes(shapes: Mapping[str, tuple[int, ...]]) -> dict[str, tuple[int, ...]]:
    V, P = (shapes["params"] + (0, 0))[:2]
    T = shapes["t"][0] if shapes["t"] else 0
    n = shapes["r"][1] if len(shapes["r"]) == 2 else 0
    want: dict[str, tuple[int, ...]] = {
        "t": (T,),
        "params": (V, P),
        "param_names": (P,),
        "r": (T, n),
        "y_model": (T, n),
        "payload_mass": (V,),
        "joint_names": (n,),
        "joint_types": (n,),
        "urdf": (),
    }
    for key in shapes:
        if key.startswith(("q_", "qd_")) and key != "q_with_structure":
            want[key] = (V, T, n)
        elif key.startswith("diverged"):
            want[key] = (V,)
    return want


class TrajectoryFile(Mapping[str, NDArray[Any]]):
    """A checked ``trajectories.npz``: arrays read on first access (no pickles).

    Build it with :func:`open_trajectories`; close it (or use ``with``) when done.
    """

    def __init__(self, path: Path, npz: Any, shapes: dict[str, tuple[int, ...]]) -> None:
        self.path = path
        self._npz = npz
        self.shapes = shapes
        self._cache: dict[str, NDArray[Any]] = {}

    def __getitem__(self, key: str) -> NDArray[Any]:
        if key not in self.shapes:
            raise KeyError(key)
        if key not in self._cache:
            try:
                self._cache[key] = self._npz[key]
            except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
                raise DesignFileError(
                    f"trajectories file '{self.path}': array '{key}' cannot be read ({exc}); "
                    "write the file again."
                ) from exc
        return self._cache[key]

    @property
    def npz(self) -> Any:
        """The open ``numpy`` ``NpzFile`` (``allow_pickle=False``) behind this mapping."""
        return self._npz

    def __iter__(self) -> Iterator[str]:
        return iter(self.shapes)

    def __len__(self) -> int:
        return len(self.shapes)

    def close(self) -> None:
        """Close the underlying file."""
        self._npz.close()

    def __enter__(self) -> TrajectoryFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _open_zip(p: Path) -> zipfile.ZipFile:
    """The zip container of ``p``, or the one error that says what is wrong with the file."""
    if not p.exists():
        raise DesignFileError(f"trajectories file not found: '{p}'.")
    if not p.is_file():
        raise DesignFileError(f"'{p}' is a folder, not a trajectories .npz file.")
    try:
        with p.open("rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise DesignFileError(f"cannot read trajectories file '{p}': {exc.strerror}.") from exc
    if not head:
        raise DesignFileError(f"trajectories file '{p}' is empty; write it again.")
    if head.startswith(_NPY_MAGIC):
        raise DesignFileError(f"'{p}' is a single .npy array, not a .npz of trajectories.")
    if not head.startswith(_ZIP_MAGIC):
        raise DesignFileError(
            f"'{p}' is not a .npz file (it does not start like a zip archive); give the "
            "trajectories.npz written by 'simulate' or 'reproduce'."
        )
    try:
        return zipfile.ZipFile(p)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise DesignFileError(
            f"trajectories file '{p}' is truncated or damaged ({exc}); write it again."
        ) from exc


def open_trajectories(path: str | Path) -> TrajectoryFile:
    """Open and check a ``trajectories.npz``; arrays are read when first used.

    Checked before anything is returned: the file is a complete zip of ``.npy`` arrays (not
    empty, not truncated, not another format), no array holds Python objects, the arrays of
    :data:`REQUIRED` are present, and every array has the shape its name requires.

    Raises
    ------
    DesignFileError
        The first problem found, with the file and the array named.
    """
    p = Path(path)
    zf = _open_zip(p)
    with zf:
        names = [m for m in zf.namelist() if m.endswith(".npy")]
        shapes = {m[:-4]: _header_of(zf, m, p)[0] for m in names}
    missing = [k for k in REQUIRED if k not in shapes]
    if missing:
        raise DesignFileError(
            f"trajectories file '{p}' lacks {missing}; it needs {', '.join(REQUIRED)}."
        )
    for key, shape in _expected_shapes(shapes).items():
        if key in shapes and shapes[key] != shape:
            raise DesignFileError(
                f"trajectories file '{p}': array '{key}' has shape {shapes[key]}, expected "
                f"{shape} from t, params and r; write the file again."
            )
    try:
        npz = np.load(p, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise DesignFileError(f"cannot read trajectories file '{p}': {exc}.") from exc
    return TrajectoryFile(p, npz, shapes)


def load_trajectories(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a whole ``trajectories.npz`` into a dict of arrays (checked, no pickles).

    Raises
    ------
    DesignFileError
        See :func:`open_trajectories`; also a damaged array.
    """
    with open_trajectories(path) as f:
        return {k: f[k] for k in f}


class TrajectoryStream:
    """A simulation sink: each chunk to a :class:`TrajectoryWriter`, into the metrics, and a
    subset of the vertices kept for the figures; no chunk is kept otherwise.

    Parameters
    ----------
    writer
        The open writer (inside its ``with`` block).
    y_model
        ``(T, n)`` full-rate reference-model output (the metrics' reference).
    keep_every
        Keep every ``keep_every``-th vertex's ``q`` for the figures.
    """

    def __init__(self, writer: TrajectoryWriter, y_model: ArrayLike, keep_every: int = 1) -> None:
        self.writer = writer
        self.y_model = np.asarray(y_model, dtype=float)
        self.keep_every = max(1, int(keep_every))
        self.accumulators: dict[str, MetricsAccumulator] = {}
        self.kept: dict[str, list[NDArray[Any]]] = {}
        self.kept_rows: list[NDArray[np.intp]] = []

    def __call__(
        self,
        rows: slice,
        signals: Mapping[str, Mapping[str, NDArray[Any]]],
        diverged_at: Mapping[str, NDArray[Any]],
        nominal: Mapping[str, NDArray[Any]],
    ) -> None:
        q = {f: s["q"] for f, s in signals.items()}
        self.writer.write(rows.start, q, diverged_at)
        idx = np.arange(rows.start, rows.stop)
        pick = idx % self.keep_every == 0
        self.kept_rows.append(idx[pick])
        for f, qf in q.items():
            if f not in self.accumulators:
                self.accumulators[f] = MetricsAccumulator(self.y_model, nominal.get(f))
            self.accumulators[f].add(rows.start, qf, diverged_at[f])
            self.kept.setdefault(f, []).append(np.array(qf[pick]))

    def metrics(
        self, joint_names: tuple[str, ...], joint_types: tuple[str, ...]
    ) -> dict[str, TrackingMetrics]:
        """The figures of every family over every vertex streamed."""
        return {
            f: acc.result(f, joint_names, joint_types)  # type: ignore[arg-type]
            for f, acc in self.accumulators.items()
        }

    def subset(self) -> tuple[NDArray[np.intp], dict[str, NDArray[Any]]]:
        """The kept vertex indices and their ``q`` per family (for figures)."""
        rows = np.concatenate(self.kept_rows) if self.kept_rows else np.empty(0, dtype=np.intp)
        return rows, {f: np.concatenate(v) for f, v in self.kept.items()}
