"""Files: atomic writes, ``design.json``, ``trajectories.npz`` and the shipped JSON Schemas."""

from __future__ import annotations

from .design import (
    DESIGN_SCHEMA,
    SUMMARY_SCHEMA,
    ControllerSpec,
    Design,
    RobotSpec,
    load_design,
    save_design,
)
from .files import (
    atomic_write,
    atomic_write_bytes,
    atomic_write_text,
    read_json_object,
    save_json,
    sha256_of,
    to_plain,
)
from .schema import load_schema, validate
from .trajectories import (
    TrajectoryFile,
    TrajectoryFormat,
    TrajectoryWriter,
    family_key,
    load_trajectories,
    open_trajectories,
    save_trajectories,
    write_npz_atomic,
)

__all__ = [
    "DESIGN_SCHEMA",
    "SUMMARY_SCHEMA",
    "ControllerSpec",
    "Design",
    "RobotSpec",
    "TrajectoryFile",
    "TrajectoryFormat",
    "TrajectoryWriter",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "family_key",
    "load_design",
    "load_schema",
    "load_trajectories",
    "open_trajectories",
    "read_json_object",
    "save_design",
    "save_json",
    "save_trajectories",
    "sha256_of",
    "to_plain",
    "validate",
    "write_npz_atomic",
]
