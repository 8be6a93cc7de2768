"""Reading untrusted URDF files safely.

URDF files come from other people. This module turns one into an XML tree without resolving
external entities or expanding entity bombs (``defusedxml``), and resolves every mesh path it
references against the URDF's own folder and a user-supplied package map, refusing paths that
escape them unless the user explicitly allows it. Nothing here imports Pinocchio.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote, urlparse

import defusedxml
import defusedxml.ElementTree as DET

from ..errors import UnsafePathError, URDFError

__all__ = [
    "MAX_URDF_BYTES",
    "MeshResolution",
    "parse_urdf_xml",
    "read_urdf_text",
    "resolve_mesh_path",
    "sanitize_meshes",
]

#: Largest URDF accepted [bytes]; a robot description is a few hundred kB at most.
MAX_URDF_BYTES = 32 * 1024 * 1024


def read_urdf_text(path: str | Path, *, max_bytes: int = MAX_URDF_BYTES) -> tuple[Path, str]:
    """Read a URDF file as text, with clear errors for missing, oversized or binary files.

    Parameters
    ----------
    path
        Path of the ``.urdf`` file.
    max_bytes
        Refuse files larger than this [bytes].

    Returns
    -------
    (Path, str)
        The resolved absolute path and the file's text.
    """
    p = Path(path).expanduser()
    if not p.exists():
        raise URDFError(
            f"URDF file not found: '{p}'. Check the path (it is relative to '{Path.cwd()}')."
        )
    if not p.is_file():
        raise URDFError(f"'{p}' is not a file. Pass the path of a .urdf file.")
    size = p.stat().st_size
    if size > max_bytes:
        raise URDFError(
            f"URDF file '{p}' is {size} bytes, more than the {max_bytes}-byte limit; "
            "a robot description is much smaller: check that this is the right file."
        )
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise URDFError(
            f"URDF file '{p}' is not UTF-8 text ({exc}). Pass a .urdf XML file."
        ) from exc
    except OSError as exc:
        raise URDFError(f"cannot read URDF file '{p}': {exc.strerror}.") from exc
    return p.resolve(), text


def parse_urdf_xml(text: str, *, source: str = "<string>") -> ET.Element:
    """Parse URDF XML text safely and return the ``<robot>`` element.

    DTDs with entity declarations, external entities and entity expansion are refused
    (``defusedxml``), so a hostile file can neither read local files nor exhaust memory.

    Raises
    ------
    URDFError
        Malformed XML, forbidden XML features, or a root element other than ``<robot>``.
    """
    try:
        root = DET.fromstring(text, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    except defusedxml.DefusedXmlException as exc:
        raise URDFError(
            f"URDF '{source}' declares XML entities or external references ({type(exc).__name__}); "
            "they are refused for safety. Remove the <!DOCTYPE>/<!ENTITY> declarations."
        ) from exc
    except ET.ParseError as exc:
        raise URDFError(
            f"URDF '{source}' is not well-formed XML: {exc}. Fix the file (an XML linter shows where)."
        ) from exc
    if root.tag != "robot":
        raise URDFError(
            f"URDF '{source}' has root element <{root.tag}>, expected <robot>. "
            "Is this a xacro or SDF file? Expand xacro files to plain URDF first."
        )
    return root


@dataclass(frozen=True)
class MeshResolution:
    """Outcome of :func:`sanitize_meshes`.

    Attributes
    ----------
    resolved
        Map from the filename written in the URDF to the absolute path used.
    missing
        Filenames that resolved to a permitted location but do not exist (replaced by a box).
    warnings
        One human-readable sentence per problem.
    """

    resolved: Mapping[str, Path]
    missing: tuple[str, ...]
    warnings: tuple[str, ...]


def _is_within(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == r or r in path.parents for r in roots)


def resolve_mesh_path(
    filename: str,
    urdf_dir: Path,
    package_map: Mapping[str, str | Path] | None = None,
    *,
    allow_outside: bool = False,
) -> Path:
    """Resolve a mesh reference of a URDF to an absolute path, refusing escapes.

    Parameters
    ----------
    filename
        The ``filename`` attribute: a relative path, ``package://pkg/sub/file.stl``,
        ``file:///abs/path.stl`` or an absolute path.
    urdf_dir
        Folder of the URDF file; relative paths are resolved against it.
    package_map
        ``{package name: folder}`` for ``package://`` URIs. A package not in the map is looked for
        as a folder of that name in ``urdf_dir`` or one of its parents' children.
    allow_outside
        Permit paths outside ``urdf_dir`` and the package folders (absolute paths, ``../..``).

    Raises
    ------
    UnsafePathError
        The path escapes the allowed folders and ``allow_outside`` is false.
    URDFError
        A ``package://`` URI names a package that cannot be found, or an unsupported scheme.
    """
    urdf_dir = urdf_dir.resolve()
    package_map = dict(package_map or {})
    roots = [urdf_dir] + [Path(v).expanduser().resolve() for v in package_map.values()]
    parsed = urlparse(filename)
    if parsed.scheme == "package":
        pkg = parsed.netloc
        rel = unquote(parsed.path).lstrip("/")
        if pkg in package_map:
            base = Path(package_map[pkg]).expanduser().resolve()
        else:
            base = next(
                (
                    cand
                    for cand in [urdf_dir / pkg, *[p / pkg for p in urdf_dir.parents]]
                    if cand.is_dir()
                ),
                Path(),
            )
            if base == Path():
                # A ROS layout: <pkg>/urdf/robot.urdf with meshes in <pkg>/meshes.
                for parent in [urdf_dir, *urdf_dir.parents]:
                    if parent.name == pkg:
                        base = parent
                        break
            if base == Path():
                raise URDFError(
                    f"mesh '{filename}' refers to package '{pkg}', which is not in the package map "
                    f"and not found near '{urdf_dir}'. Pass package_map={{'{pkg}': '/path/to/{pkg}'}} "
                    "(CLI: --package NAME=DIR)."
                )
            # A folder found by name above the URDF's folder is taken for a package only if it has
            # a ROS manifest: otherwise 'package://home/...' or 'package://tmp/...' would open the
            # whole of /home or /tmp.
            if (
                not allow_outside
                and not _is_within(base, [urdf_dir])
                and not (base / "package.xml").is_file()
            ):
                raise UnsafePathError(
                    f"mesh '{filename}' names package '{pkg}', found as the folder '{base}' outside "
                    f"the URDF folder '{urdf_dir}'; that folder has no package.xml, so it is not "
                    f"taken for a package. Pass package_map={{'{pkg}': '/path/to/{pkg}'}} (CLI: "
                    "--package NAME=DIR) or allow it explicitly (allow_outside_paths=True, CLI "
                    "--allow-outside-paths)."
                )
            roots.append(base)
        candidate = (base / rel).resolve()
    elif parsed.scheme == "file":
        candidate = Path(unquote(parsed.path)).resolve()
    elif parsed.scheme == "" or (len(parsed.scheme) == 1 and filename[1:3] in (":/", ":\\")):
        p = Path(filename)
        candidate = (p if p.is_absolute() else urdf_dir / p).resolve()
    else:
        raise URDFError(
            f"mesh '{filename}' uses the unsupported scheme '{parsed.scheme}://'; "
            "use a relative path or package://."
        )
    if not allow_outside and not _is_within(candidate, roots):
        raise UnsafePathError(
            f"mesh '{filename}' resolves to '{candidate}', outside the URDF folder '{urdf_dir}' and "
            "the package folders. Move the mesh next to the URDF, add its package to the package map, "
            "or allow it explicitly (allow_outside_paths=True, CLI --allow-outside-paths)."
        )
    return candidate


def sanitize_meshes(
    root: ET.Element,
    urdf_dir: Path,
    package_map: Mapping[str, str | Path] | None = None,
    *,
    allow_outside: bool = False,
    placeholder_size: float = 0.05,
) -> MeshResolution:
    """Resolve every ``<mesh filename>`` of the tree in place; replace missing meshes by boxes.

    Each mesh reference is rewritten to its absolute resolved path (so that Pinocchio needs no
    package directories); a permitted but missing file becomes a ``<box>`` of edge
    ``placeholder_size`` [m] and a warning. Paths escaping the allowed folders raise
    :class:`UnsafePathError` (see :func:`resolve_mesh_path`).
    """
    resolved: dict[str, Path] = {}
    missing: list[str] = []
    warnings: list[str] = []
    for geometry in root.iter("geometry"):
        for mesh in list(geometry.findall("mesh")):
            filename = mesh.get("filename", "")
            if not filename:
                raise URDFError('a <mesh> element has no filename attribute; add filename="...".')
            path = resolve_mesh_path(filename, urdf_dir, package_map, allow_outside=allow_outside)
            if path.is_file():
                resolved[filename] = path
                mesh.set("filename", str(path))
            else:
                missing.append(filename)
                warnings.append(
                    f"mesh file '{filename}' not found (looked at '{path}'); drawn as a box"
                )
                geometry.remove(mesh)
                ET.SubElement(geometry, "box", {"size": " ".join([str(placeholder_size)] * 3)})
    return MeshResolution(resolved=resolved, missing=tuple(missing), warnings=tuple(warnings))
