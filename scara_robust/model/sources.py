"""Where a URDF comes from: a file, a URDF string, a robot of example-robot-data, or xacro.

Everywhere a URDF path is accepted, these work too:

* a path to a ``.urdf`` file;
* the URDF text itself (for example a ROS ``robot_description`` parameter), recognised by its
  leading ``<``; its relative mesh paths refer to the current folder unless told otherwise;
* ``example-robot-data:NAME`` for a robot of the example-robot-data package (``ur5``, ``panda``,
  ...), found in its installed data;
* a ``.xacro`` file, expanded with the ``xacro`` package. xacro evaluates Python expressions
  written in the file, so this is off unless the user allows it (``allow_xacro=True``, CLI
  ``--allow-xacro``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Literal

from ..errors import URDFError
from .urdf_safety import MAX_URDF_BYTES, read_urdf_text

__all__ = [
    "ERD_PREFIX",
    "SourceKind",
    "UrdfSource",
    "erd_robot_names",
    "erd_urdf_path",
    "read_urdf_source",
]

SourceKind = Literal["file", "string", "example-robot-data", "xacro"]

#: Prefix naming a robot of example-robot-data instead of a path.
ERD_PREFIX = "example-robot-data:"


@dataclass(frozen=True)
class UrdfSource:
    """A URDF's text and where it came from.

    Attributes
    ----------
    text
        The URDF XML as given (for xacro: as expanded).
    path
        The file it was read from, or ``None`` for a URDF string.
    base_dir
        Folder that relative mesh paths refer to.
    label
        How the user named it (a path, ``example-robot-data:ur5``, ``<URDF string>``).
    kind
        ``"file"``, ``"string"``, ``"example-robot-data"`` or ``"xacro"``.
    """

    text: str
    path: Path | None
    base_dir: Path
    label: str
    kind: SourceKind

    @property
    def sha256(self) -> str:
        """sha256 of the text (UTF-8) [hex]."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()


def _erd_robots_dir() -> Path | None:
    """The ``robots`` folder of the installed example-robot-data, or ``None``."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        s = str(f).replace("\\", "/")
        if s.endswith("/package.xml") and "/example-robot-data/" in s:
            robots = Path(str(dist.locate_file(f))).parent / "robots"
            if robots.is_dir():
                return robots.resolve()
    return None


def erd_robot_names() -> dict[str, Path]:
    """Every URDF of example-robot-data by name (file stem, and stem without ``_robot``)."""
    robots = _erd_robots_dir()
    if robots is None:
        return {}
    names: dict[str, Path] = {}
    for urdf in sorted(robots.glob("*/urdf/*.urdf")):
        names.setdefault(urdf.stem, urdf)
        if urdf.stem.endswith("_robot"):
            names.setdefault(urdf.stem[: -len("_robot")], urdf)
    for folder in sorted(robots.glob("*_description")):
        short = folder.name[: -len("_description")]
        if short not in names and (folder / "urdf" / f"{short}.urdf").is_file():
            names[short] = folder / "urdf" / f"{short}.urdf"
    return names


def erd_urdf_path(name: str) -> Path:
    """Path of robot ``name`` of example-robot-data (``ur5``, ``panda``, ``ur5_robot`` ...)."""
    names = erd_robot_names()
    if not names:
        raise URDFError(
            f"'{ERD_PREFIX}{name}' needs the example-robot-data package, which is not installed "
            "(pip install 'scara-robust[robots]' or pip install example-robot-data)."
        )
    if name not in names:
        near = sorted(n for n in names if name.lower() in n.lower()) or sorted(names)
        raise URDFError(
            f"example-robot-data has no robot '{name}'; try one of {', '.join(near[:20])}."
        )
    return names[name]


def _expand_xacro(path: Path) -> str:
    try:
        import xacro  # type: ignore[import-not-found]
    except ImportError:
        raise URDFError(
            f"'{path}' is a xacro file and the xacro package is not installed: pip install "
            "xacro (or expand it yourself: xacro FILE > robot.urdf)."
        ) from None
    try:
        doc = xacro.process_file(str(path))
        return str(doc.toprettyxml(indent="  "))
    except Exception as exc:  # xacro raises its own and arbitrary errors
        raise URDFError(f"xacro cannot expand '{path}': {type(exc).__name__}: {exc}.") from exc


def _is_xacro(path: Path) -> bool:
    return path.suffix.lower() == ".xacro"


def read_urdf_source(
    urdf: str | Path,
    *,
    allow_xacro: bool = False,
    base_dir: str | Path | None = None,
) -> UrdfSource:
    """Read a URDF from a path, a URDF string, ``example-robot-data:NAME`` or a xacro file.

    Parameters
    ----------
    urdf
        See the module docstring.
    allow_xacro
        Expand ``.xacro`` files with the ``xacro`` package (it evaluates expressions).
    base_dir
        Folder for the relative mesh paths of a URDF string (default: the current folder).

    Raises
    ------
    URDFError
        Missing, unreadable, oversized or unknown input, or xacro refused.
    """
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        if len(urdf) > MAX_URDF_BYTES:
            raise URDFError(
                f"the URDF string is {len(urdf)} characters, more than the {MAX_URDF_BYTES} limit."
            )
        folder = Path.cwd() if base_dir is None else Path(base_dir).expanduser()
        return UrdfSource(urdf, None, folder.resolve(), "<URDF string>", "string")
    if isinstance(urdf, str) and urdf.startswith(ERD_PREFIX):
        path, text = read_urdf_text(erd_urdf_path(urdf[len(ERD_PREFIX) :].strip()))
        return UrdfSource(text, path, path.parent, urdf, "example-robot-data")
    candidate = Path(urdf).expanduser()
    if _is_xacro(candidate):
        if not allow_xacro:
            raise URDFError(
                f"'{candidate}' is a xacro file; xacro evaluates expressions written in the file, "
                "so it is off by default. Pass allow_xacro=True (CLI --allow-xacro) if you trust "
                "the file, or expand it yourself (xacro FILE > robot.urdf)."
            )
        path, _ = read_urdf_text(candidate)  # existence, size, UTF-8
        return UrdfSource(_expand_xacro(path), path, path.parent, str(urdf), "xacro")
    path, text = read_urdf_text(candidate)
    return UrdfSource(text, path, path.parent, str(urdf), "file")
