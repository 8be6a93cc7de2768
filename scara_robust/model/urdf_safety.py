"""Reading untrusted URDF files safely.

URDF files come from other people. This module turns one into an XML tree without resolving
external entities or expanding entity bombs (``defusedxml``), and resolves every mesh path it
references against the URDF's own folder and its ROS packages
(:class:`~scara_robust.model.packages.PackageResolver`), refusing paths that escape them unless
the user explicitly allows it. Meshes are visuals only: a missing mesh or package is a warning
and a placeholder box, never an error. Nothing here imports Pinocchio.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

import defusedxml
import defusedxml.ElementTree as DET

from ..errors import UnsafePathError, URDFError
from .packages import PackageLookup, PackageResolver

__all__ = [
    "MAX_URDF_BYTES",
    "MeshProblem",
    "MeshResolution",
    "content_sha256",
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


class MeshProblem(Exception):
    """A mesh that will be drawn as a placeholder: not found, or its package not found."""

    def __init__(self, message: str, lookup: PackageLookup | None = None) -> None:
        super().__init__(message)
        self.lookup = lookup


@dataclass(frozen=True)
class MeshResolution:
    """Outcome of :func:`sanitize_meshes`.

    Attributes
    ----------
    resolved
        Map from the filename written in the URDF to the absolute path used.
    missing
        Filenames drawn as placeholder boxes (file or package not found, or refused when the
        meshes are not read).
    warnings
        One human-readable sentence per problem (one per missing package, not per mesh).
    packages
        The package roots used, by name.
    """

    resolved: Mapping[str, Path]
    missing: tuple[str, ...]
    warnings: tuple[str, ...]
    packages: Mapping[str, Path] = field(default_factory=dict)


def _is_within(path: Path, roots: Sequence[Path]) -> bool:
    return any(path == r or r in path.parents for r in roots)


def _package_base(filename: str, pkg: str, resolver: PackageResolver) -> Path:
    """The root of package ``pkg``; :class:`UnsafePathError` for a folder without a manifest."""
    lookup = resolver.find(pkg)
    if lookup.root is not None:
        return lookup.root
    if lookup.unmanifested is not None:
        raise UnsafePathError(
            f"mesh '{filename}' names package '{pkg}', found only as the folder "
            f"'{lookup.unmanifested}' outside the URDF folder '{resolver.urdf_dir}'; that folder "
            f"has no package.xml naming '{pkg}', so it is not taken for a package. Pass "
            f"package_map={{'{pkg}': '/path/to/{pkg}'}} (CLI: --package {pkg}=DIR) or allow it "
            "explicitly (allow_outside_paths=True, CLI --allow-outside-paths)."
        )
    raise MeshProblem(
        f"package '{pkg}' (of mesh '{filename}' and maybe others) was not found (looked in "
        f"{lookup.where_looked()}); its meshes are drawn as boxes: pass --package {pkg}=DIR "
        "(package_map) to draw them",
        lookup,
    )


def _resolve(filename: str, resolver: PackageResolver, allow_outside: bool) -> Path:
    urdf_dir = resolver.urdf_dir
    roots = [urdf_dir, *resolver.mapped_roots]
    parsed = urlparse(filename)
    if parsed.scheme == "package":
        base = _package_base(filename, parsed.netloc, resolver)
        roots.append(base)
        candidate = (base / unquote(parsed.path).lstrip("/")).resolve()
    elif parsed.scheme == "file":
        candidate = Path(unquote(parsed.path)).resolve()
    elif parsed.scheme == "" or (len(parsed.scheme) == 1 and filename[1:3] in (":/", ":\\")):
        p = Path(filename)
        candidate = (p if p.is_absolute() else urdf_dir / p).resolve()
    else:
        raise MeshProblem(
            f"mesh '{filename}' uses the unsupported scheme '{parsed.scheme}://' (use a relative "
            "path or package://)"
        )
    if not allow_outside and not _is_within(candidate, roots):
        raise UnsafePathError(
            f"mesh '{filename}' resolves to '{candidate}', outside the URDF folder '{urdf_dir}' and "
            "the package folders. Move the mesh next to the URDF, add its package to the package map, "
            "or allow it explicitly (allow_outside_paths=True, CLI --allow-outside-paths)."
        )
    return candidate


def resolve_mesh_path(
    filename: str,
    urdf_dir: Path,
    package_map: Mapping[str, str | Path] | None = None,
    *,
    allow_outside: bool = False,
    resolver: PackageResolver | None = None,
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
        ``{package name: folder}`` for ``package://`` URIs; other packages are found as ROS
        finds them (:class:`~scara_robust.model.packages.PackageResolver`).
    allow_outside
        Permit paths outside ``urdf_dir`` and the package folders (absolute paths, ``../..``).
    resolver
        A resolver to reuse (its cache); built from the arguments above when omitted.

    Raises
    ------
    UnsafePathError
        The path escapes the allowed folders and ``allow_outside`` is false (checked after the
        package is resolved), or the package was found only as a folder without a manifest.
    URDFError
        The package was not found, or the URI has an unsupported scheme.
    """
    if resolver is None:
        resolver = PackageResolver(urdf_dir, package_map, allow_outside=allow_outside)
    try:
        return _resolve(filename, resolver, allow_outside)
    except MeshProblem as exc:
        raise URDFError(f"{exc}.") from None


def _placeholder(geometry: ET.Element, mesh: ET.Element, size: float) -> None:
    geometry.remove(mesh)
    ET.SubElement(geometry, "box", {"size": " ".join([str(size)] * 3)})


def sanitize_meshes(
    root: ET.Element,
    urdf_dir: Path,
    package_map: Mapping[str, str | Path] | None = None,
    *,
    allow_outside: bool = False,
    placeholder_size: float = 0.05,
    read: bool = True,
    resolver: PackageResolver | None = None,
) -> MeshResolution:
    """Resolve every ``<mesh filename>`` of the tree in place; missing meshes become boxes.

    Each mesh reference is rewritten to its absolute resolved path (so that Pinocchio needs no
    package directories). A mesh whose file or package is not found becomes a ``<box>`` of edge
    ``placeholder_size`` [m], with one warning per file or package.

    Parameters
    ----------
    read
        Whether the meshes will be read (visuals are built). Then a path escaping the allowed
        folders raises :class:`UnsafePathError` (see :func:`resolve_mesh_path`). When they will not
        be read, an escape is only a warning and nothing outside the allowed folders is touched.
    resolver
        The package resolver (default: one from ``urdf_dir``, ``package_map``, the environment).
    """
    if resolver is None:
        resolver = PackageResolver(urdf_dir, package_map, allow_outside=allow_outside)
    resolved: dict[str, Path] = {}
    missing: list[str] = []
    warnings: dict[str, None] = {}
    packages: dict[str, Path] = {}
    for geometry in root.iter("geometry"):
        for mesh in list(geometry.findall("mesh")):
            filename = mesh.get("filename", "")
            try:
                if not filename:
                    raise MeshProblem("a <mesh> element has no filename attribute")
                path = _resolve(filename, resolver, allow_outside)
            except MeshProblem as exc:
                missing.append(filename)
                if exc.lookup is not None:  # one warning per package, not per mesh
                    key = f"package '{exc.lookup.name}' "
                    if not any(w.startswith(key) for w in warnings):
                        warnings[str(exc)] = None
                else:
                    warnings[f"{exc}; drawn as a box"] = None
                _placeholder(geometry, mesh, placeholder_size)
                continue
            except UnsafePathError as exc:
                if read:
                    raise
                missing.append(filename)
                warnings[f"{str(exc).split('. ')[0]}; it is not read"] = None
                _placeholder(geometry, mesh, placeholder_size)
                continue
            pkg = urlparse(filename)
            if pkg.scheme == "package":
                lookup = resolver.find(pkg.netloc)
                if lookup.root is not None:
                    packages[pkg.netloc] = lookup.root
            if path.is_file():
                resolved[filename] = path
                mesh.set("filename", str(path))
            else:
                missing.append(filename)
                warnings[
                    f"mesh file '{filename}' not found (looked at '{path}'); drawn as a box"
                ] = None
                _placeholder(geometry, mesh, placeholder_size)
    return MeshResolution(
        resolved=resolved, missing=tuple(missing), warnings=tuple(warnings), packages=packages
    )


def _canonical_token(token: str) -> str:
    try:
        return repr(float(token))
    except ValueError:
        return token


def content_sha256(root: ET.Element) -> str:
    """sha256 of a URDF's content, blind to comments, whitespace and how numbers are written.

    Two files with the same elements, attributes and numbers (``0.50`` and ``5e-1`` are the
    same number) have the same hash; Pinocchio builds the same model from both. Computed on the
    tree as parsed, before any rewriting.
    """
    h = hashlib.sha256()

    def visit(el: ET.Element) -> None:
        h.update(f"<{el.tag}".encode())
        for key in sorted(el.attrib):
            value = " ".join(_canonical_token(t) for t in el.attrib[key].split())
            h.update(f" {key}={value!r}".encode())
        text = (el.text or "").strip()
        h.update(f">{' '.join(text.split())}".encode())
        for child in el:
            visit(child)
        h.update(f"</{el.tag}>".encode())

    visit(root)
    return h.hexdigest()
