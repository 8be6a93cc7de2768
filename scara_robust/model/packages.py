"""Finding the folder of a ROS package named in a ``package://NAME/...`` URI, as ROS does.

A folder is a package root if it holds a ``package.xml`` whose ``<name>`` is ``NAME``,
whatever the folder itself is called. :class:`PackageResolver` looks, in order:

1. in the user's package map (``--package NAME=DIR``, ``package_map={NAME: DIR}``);
2. at the URDF's folder and its ancestors, nearest first (a URDF inside its own package);
3. at a folder ``NAME`` beside the URDF's folder or one of its ancestors (a workspace ``src/``);
4. in every entry of ``ROS_PACKAGE_PATH`` (ROS 1), crawled to a bounded depth;
5. in ``share/NAME`` of every entry of ``AMENT_PREFIX_PATH`` (ROS 2).

A folder called ``NAME`` without a matching manifest is a package root only inside the URDF's
own folder (which may be read anyway) or when the user allowed paths outside it. Every lookup
records where it looked, so that warnings and errors can say so.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as DET

__all__ = ["PackageLookup", "PackageResolver", "is_package_root", "package_name"]

#: Largest ``package.xml`` read [bytes]; manifests are a few kB.
_MAX_MANIFEST_BYTES = 1 << 20
#: Bounds of the ``ROS_PACKAGE_PATH`` crawl: folder depth below an entry, folders per entry.
_CRAWL_DEPTH = 6
_CRAWL_FOLDERS = 20000
_IGNORE_MARKERS = ("CATKIN_IGNORE", "COLCON_IGNORE", "AMENT_IGNORE")


def _ament_indexed(folder: Path) -> bool:
    """Whether ``folder`` is ``PREFIX/share/NAME`` of a package in PREFIX's ament index."""
    marker = folder.parent / "ament_index" / "resource_index" / "packages" / folder.name
    return folder.parent.name == "share" and marker.is_file()


def is_package_root(folder: Path, name: str) -> bool:
    """Whether ``folder`` is the root of ROS package ``name``.

    True when its ``package.xml`` names ``name``, or when it is ``PREFIX/share/NAME`` of an
    installed package registered in PREFIX's ament resource index (as ROS 2 finds packages).
    """
    return package_name(folder) == name or (folder.name == name and _ament_indexed(folder))


def package_name(folder: Path) -> str | None:
    """The ``<name>`` of ``folder/package.xml``, or ``None`` if there is no readable manifest."""
    manifest = folder / "package.xml"
    try:
        if not manifest.is_file() or manifest.stat().st_size > _MAX_MANIFEST_BYTES:
            return None
        root = DET.fromstring(manifest.read_bytes())
    except (OSError, ET.ParseError, defusedxml.DefusedXmlException, ValueError):
        return None
    name = root.find("name")
    if root.tag != "package" or name is None or not (name.text or "").strip():
        return None
    return (name.text or "").strip()


@dataclass(frozen=True)
class PackageLookup:
    """Where a package was found, and where it was looked for.

    Attributes
    ----------
    name
        The package name.
    root
        Its folder, or ``None`` if it was not found.
    how
        How it was found (``"package map"``, ``"package.xml above the URDF"``, ...).
    looked
        Every place looked, in order, for messages.
    unmanifested
        A folder called ``name`` that was *not* taken for the package because it has no
        ``package.xml`` naming it (outside the URDF's folder), or ``None``.
    """

    name: str
    root: Path | None
    how: str = ""
    looked: tuple[str, ...] = ()
    unmanifested: Path | None = None

    def where_looked(self) -> str:
        """The places looked, as one phrase."""
        return "; ".join(self.looked) if self.looked else "nowhere"


def _within(path: Path, root: Path) -> bool:
    return path == root or root in path.parents


def _split_env(value: str | None) -> list[Path]:
    return [Path(p).expanduser() for p in (value or "").split(os.pathsep) if p.strip()]


@dataclass
class PackageResolver:
    """Resolve ROS package names to folders (see the module docstring for the order).

    Parameters
    ----------
    urdf_dir
        Folder of the URDF (for a URDF string: the folder its relative paths refer to).
    package_map
        ``{name: folder}`` given by the user; always wins.
    environ
        Environment to read ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` from (default
        ``os.environ``).
    allow_outside
        Also accept a folder called ``NAME`` without a manifest outside the URDF's folder.
    """

    urdf_dir: Path
    package_map: Mapping[str, str | Path] | None = None
    environ: Mapping[str, str] | None = None
    allow_outside: bool = False
    _cache: dict[str, PackageLookup] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.urdf_dir = Path(self.urdf_dir).expanduser().resolve()
        self.package_map = {
            str(k): Path(v).expanduser().resolve() for k, v in (self.package_map or {}).items()
        }

    @property
    def mapped_roots(self) -> list[Path]:
        """The folders of the package map."""
        return [Path(v) for v in (self.package_map or {}).values()]

    def find(self, name: str) -> PackageLookup:
        """Look up package ``name`` (results are cached per resolver)."""
        if name not in self._cache:
            self._cache[name] = self._find(name)
        return self._cache[name]

    def _find(self, name: str) -> PackageLookup:
        looked: list[str] = []
        assert self.package_map is not None  # set in __post_init__
        if name in self.package_map:
            return PackageLookup(
                name, Path(self.package_map[name]), "package map", ("package map",)
            )
        looked.append(f"the package map ({', '.join(sorted(self.package_map)) or 'empty'})")
        ancestors = [self.urdf_dir, *self.urdf_dir.parents]
        for folder in ancestors:
            if is_package_root(folder, name):
                return PackageLookup(name, folder, "package.xml above the URDF", tuple(looked))
        looked.append(f"package.xml in '{self.urdf_dir}' and its parents")
        for folder in ancestors:
            if is_package_root(folder / name, name):
                return PackageLookup(name, folder / name, "package beside the URDF", tuple(looked))
        looked.append(f"folders '{name}' with a package.xml beside them")
        env = os.environ if self.environ is None else self.environ
        found = self._search_ros_package_path(name, _split_env(env.get("ROS_PACKAGE_PATH")))
        looked.append(f"ROS_PACKAGE_PATH ({env.get('ROS_PACKAGE_PATH') or 'unset'})")
        if found is not None:
            return PackageLookup(name, found, "ROS_PACKAGE_PATH", tuple(looked))
        for prefix in _split_env(env.get("AMENT_PREFIX_PATH")):
            if is_package_root(prefix / "share" / name, name):
                return PackageLookup(
                    name, prefix / "share" / name, "AMENT_PREFIX_PATH", tuple(looked)
                )
        looked.append(f"AMENT_PREFIX_PATH/share/{name} ({env.get('AMENT_PREFIX_PATH') or 'unset'})")
        return self._by_folder_name(name, ancestors, tuple(looked))

    def _by_folder_name(
        self, name: str, ancestors: list[Path], looked: tuple[str, ...]
    ) -> PackageLookup:
        """A folder called ``name`` without a manifest: accepted inside the URDF folder only."""
        candidates = [f for f in ancestors if f.name == name]
        candidates += [f / name for f in ancestors if (f / name).is_dir()]
        for folder in candidates:
            if _within(folder, self.urdf_dir) or self.allow_outside:
                how = "folder name" + (
                    "" if _within(folder, self.urdf_dir) else " (allowed outside)"
                )
                return PackageLookup(name, folder, how, looked)
        return PackageLookup(name, None, "", looked, candidates[0] if candidates else None)

    @staticmethod
    def _search_ros_package_path(name: str, entries: list[Path]) -> Path | None:
        """Crawl each entry like rospack: stop at package folders, skip ignored folders."""
        for entry in entries:
            visited = 0
            stack: list[tuple[Path, int]] = [(entry, 0)]
            while stack and visited < _CRAWL_FOLDERS:
                folder, depth = stack.pop()
                visited += 1
                found = package_name(folder)
                if found == name:
                    return folder
                if found is not None or depth >= _CRAWL_DEPTH:
                    continue
                try:
                    subs = sorted(p for p in folder.iterdir() if p.is_dir())
                except OSError:
                    continue
                if any((folder / m).exists() for m in _IGNORE_MARKERS):
                    continue
                stack.extend((p, depth + 1) for p in reversed(subs) if not p.name.startswith("."))
        return None
