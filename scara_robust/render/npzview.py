"""A ``trajectories.npz`` read lazily: only the arrays and the vertices the animation uses.

Large uncompressed members are mapped into memory instead of read, so that drawing the worst
and the nominal vertex of a 243-vertex file reads a few of its rows. Object arrays (pickles) are
refused.
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DesignFileError
from ..io.trajectories import open_trajectories

__all__ = ["LazyNpz", "urdf_of"]


class LazyNpz(Mapping[str, NDArray[Any]]):
    """Arrays of an open ``.npz``, read on first access (the unused ones are never read)."""

    def __init__(self, npz_path: Path) -> None:
        self._path = npz_path
        # the one reader checks the container, the required arrays and their shapes
        self._npz = open_trajectories(npz_path).npz
        self._cache: dict[str, NDArray[Any]] = {}

    def _memmap(self, key: str) -> NDArray[Any] | None:
        """Map an uncompressed member into memory (only the vertices used are then read)."""
        try:
            zf = self._npz.zip
            info = zf.getinfo(key + ".npy")
            if info.compress_type != zipfile.ZIP_STORED:
                return None
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
                else:
                    return None
                header_len = fh.tell()
            if dtype.hasobject or int(np.prod(shape)) * dtype.itemsize < (1 << 20):
                return None
            with open(self._path, "rb") as raw:
                raw.seek(info.header_offset)
                local = raw.read(30)
            if local[:4] != b"PK\x03\x04":
                return None
            name_len = int.from_bytes(local[26:28], "little")
            extra_len = int.from_bytes(local[28:30], "little")
            offset = info.header_offset + 30 + name_len + extra_len + header_len
            arr = np.memmap(
                self._path,
                dtype=dtype,
                mode="r",
                offset=offset,
                shape=shape,
                order="F" if fortran else "C",
            )
            return np.asarray(arr)
        except (KeyError, ValueError, OSError, EOFError, AttributeError, zipfile.BadZipFile):
            return None

    def __getitem__(self, key: str) -> NDArray[Any]:
        if key not in self._cache:
            mapped = self._memmap(key)
            if mapped is not None:
                self._cache[key] = mapped
                return mapped
            try:
                self._cache[key] = self._npz[key]
            except ValueError as exc:
                if "pickle" not in str(exc).lower():
                    raise DesignFileError(
                        f"cannot read array '{key}' of '{self._path}' ({exc}): the file is damaged."
                    ) from exc
                raise DesignFileError(
                    f"cannot read array '{key}' of '{self._path}' ({exc}); object arrays are "
                    "refused for safety."
                ) from exc
            except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
                raise DesignFileError(
                    f"cannot read array '{key}' of '{self._path}' ({exc or type(exc).__name__}): "
                    "the file is truncated or damaged."
                ) from exc
        return self._cache[key]

    def __iter__(self) -> Any:
        return iter(self._npz.files)

    def __len__(self) -> int:
        return len(self._npz.files)

    def __contains__(self, key: object) -> bool:
        return key in self._npz.files

    def close(self) -> None:
        self._cache.clear()
        self._npz.close()


def urdf_of(data: Mapping[str, NDArray[Any]], npz_path: Path) -> Path | None:
    """The URDF named in the file (relative paths: beside the file first), or ``None``."""
    if "urdf" not in data:
        return None
    raw = np.asarray(data["urdf"]).reshape(-1)
    if raw.size == 0 or not str(raw[0]):
        return None
    p = Path(str(raw[0])).expanduser()
    if not p.is_absolute():
        beside = npz_path.parent / p
        p = beside if beside.exists() else p
    return p
