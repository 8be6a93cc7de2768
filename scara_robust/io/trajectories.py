"""The ``trajectories.npz`` file (DESIGN.md): writing it atomically and reading it back.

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
``r``                     ``(T, n)``       joint reference
``y_model``               ``(T, n)``       reference-model output ``M r``
``payload_mass``          ``(V,)``         payload mass of each vertex [kg] (to rebuild the robot)
``urdf``                  ``()``           URDF path of the robot (string)
``joint_names``           ``(n,)``         joint names; ``joint_types`` their types
``diverged_<family>``     ``(V,)``         whether a vertex diverged (its samples after
                                           ``diverged_at_<family>`` [s] are NaN)
``qd_*``                  ``(V, T, n)``    joint velocities, when written with ``include_qd``
========================  ===============  ========================================================

``<family>`` is ``without`` or a structure with ``-`` written ``_``. The file is written to a
temporary file in the same folder and moved into place with ``os.replace``, so a reader never sees
a half-written file. It is read with ``allow_pickle=False``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DesignFileError, SimulationError
from .files import atomic_write

if TYPE_CHECKING:
    from ..sim.core import SimulationResult

__all__ = ["family_key", "load_trajectories", "save_trajectories", "write_npz_atomic"]

REQUIRED = ("t", "params", "param_names", "q_without", "r", "y_model")


def family_key(structure: str) -> str:
    """``"two-dof"`` -> ``"two_dof"`` (the spelling used in array names)."""
    return structure.replace("-", "_")


def write_npz_atomic(path: str | Path, arrays: Mapping[str, ArrayLike]) -> Path:
    """Write ``arrays`` into the ``.npz`` file ``path`` atomically (temporary file + rename)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:  # a file object: np.savez would append ".npz" to a path
            np.savez(fh, **{k: np.asarray(v) for k, v in arrays.items()})  # type: ignore[arg-type]

    return atomic_write(target, write)


def save_trajectories(
    path: str | Path,
    *,
    without: SimulationResult,
    with_: Mapping[str, SimulationResult] | None = None,
    r: ArrayLike,
    y_model: ArrayLike,
    include_qd: bool = False,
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
    **extra
        More arrays to store (e.g. ``params_nominal``).

    Raises
    ------
    SimulationError
        Families simulated on different vertices or time grids, or badly shaped ``r``/``y_model``.
    """
    with_ = dict(with_ or {})
    t = without.t
    r_ = np.asarray(r, dtype=float)
    ym = np.asarray(y_model, dtype=float)
    shape = without.q.shape[1:]
    if r_.shape != shape or ym.shape != shape:
        raise SimulationError(
            f"r {r_.shape} and y_model {ym.shape} must have shape (T, n) = {shape}."
        )
    for name, res in with_.items():
        if res.q.shape != without.q.shape or not np.array_equal(res.t, t):
            raise SimulationError(
                f"family '{name}' has q {res.q.shape} on another time grid than the family "
                f"without compensator {without.q.shape}; simulate them on the same vertices, "
                "horizon and output_dt."
            )
        if not np.array_equal(res.params, without.params):
            raise SimulationError(f"family '{name}' was simulated on other vertices.")
    arrays: dict[str, Any] = {
        "t": t,
        "params": without.params,
        "param_names": np.array(without.param_names, dtype=str),
        "q_without": without.q,
        "r": r_,
        "y_model": ym,
        "payload_mass": without.payload_mass,
        "urdf": np.array(without.urdf),
        "joint_names": np.array(without.joint_names, dtype=str),
        "joint_types": np.array(without.joint_types, dtype=str),
        "diverged_without": without.diverged,
        "diverged_at_without": without.diverged_at,
    }
    if include_qd:
        arrays["qd_without"] = without.qd
    for name, res in with_.items():
        key = family_key(name)
        arrays[f"q_with_{key}"] = res.q
        arrays[f"diverged_{key}"] = res.diverged
        arrays[f"diverged_at_{key}"] = res.diverged_at
        if include_qd:
            arrays[f"qd_with_{key}"] = res.qd
    main = "two-dof" if "two-dof" in with_ else next(iter(with_), None)
    if main is not None:
        arrays["q_with"] = with_[main].q
        arrays["q_with_structure"] = np.array(main)
    for key, value in extra.items():
        if key in arrays:
            raise SimulationError(f"extra array '{key}' would overwrite a standard array.")
        arrays[key] = value
    return write_npz_atomic(path, arrays)


def load_trajectories(path: str | Path) -> dict[str, NDArray[Any]]:
    """Read a ``trajectories.npz`` into a dict of arrays (no pickles).

    Raises
    ------
    DesignFileError
        Missing or unreadable file, or a required array missing.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise DesignFileError(f"cannot read trajectories file '{p}': {exc}.") from exc
    missing = [k for k in REQUIRED if k not in out]
    if missing:
        raise DesignFileError(
            f"trajectories file '{p}' lacks {missing}; it needs {', '.join(REQUIRED)} (DESIGN.md)."
        )
    return out
