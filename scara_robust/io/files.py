"""Files written without loss and never half-written.

Every file is written atomically (a temporary file in the same folder, then ``os.replace``): a
reader never sees a half-written file. JSON documents keep floats at full ``repr`` precision.
Temporary paths are announced to a supervising process when there is one
(:func:`announce_temporaries_to`), so that a run killed by Ctrl-C leaves none of them behind.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DesignFileError, OutputPathError, ScaraRobustError

__all__ = [
    "announce_temporaries_to",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "read_json_object",
    "save_json",
    "sha256_of",
    "temporary_path",
    "to_plain",
]

#: Write end of the supervisor's pipe (``None``: no supervisor).
_announce_fd: int | None = None


def announce_temporaries_to(fd: int | None) -> None:
    """Report every temporary path of this process to a supervisor through the pipe ``fd``.

    Each message is ``b"+" + path + b"\\0"`` when the path appears (a file, or a folder to remove
    with its content), ``b"?" + path + b"\\0"`` for a folder to remove only if it is left empty,
    and ``b"-" + path + b"\\0"`` when it is gone or became a result. ``None`` stops reporting.
    """
    global _announce_fd
    _announce_fd = fd


def _announce(kind: bytes, path: Path) -> None:
    if _announce_fd is None:
        return
    try:
        os.write(_announce_fd, kind + os.fsencode(path.absolute()) + b"\0")
    except OSError:  # the supervisor is gone; nothing to report to
        pass


@contextmanager
def temporary_path(path: Path, *, only_if_empty: bool = False) -> Iterator[Path]:
    """Announce ``path`` as temporary for the duration of the block (see
    :func:`announce_temporaries_to`); the block itself removes or keeps it."""
    _announce(b"?" if only_if_empty else b"+", path)
    try:
        yield path
    finally:
        _announce(b"-", path)


def atomic_write(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then rename it onto ``path``.

    The temporary file is removed if ``write`` fails, so ``path`` is either untouched or complete.

    Raises
    ------
    DesignFileError
        The folder of ``path`` does not exist.
    OutputPathError
        The file cannot be written (permissions, a full disk, ...).
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise DesignFileError(
            f"cannot write '{target}': folder '{folder}' does not exist. Create it or pick another "
            "output folder."
        )
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputPathError(f"cannot write into '{folder}': {exc.strerror or exc}.") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    with temporary_path(tmp):
        try:
            write(tmp)
            # mkstemp creates the file 0600; give it the permissions a plain open() would have.
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, target)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputPathError(f"cannot write '{target}': {exc.strerror or exc}.") from exc
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def to_plain(obj: Any) -> Any:
    """Convert numpy scalars/arrays and tuples to JSON-ready Python objects (floats kept exact)."""
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        if not math.isfinite(value):
            return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
        return value
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def save_json(path: str | Path, doc: Mapping[str, Any]) -> Path:
    """Write a JSON document atomically (numpy values converted, floats at full precision)."""
    text = json.dumps(to_plain(doc), indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)


def sha256_of(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


#: Largest JSON input file read [bytes]; a design file of any grid is well below 1 MiB.
MAX_JSON_BYTES = 64 * 2**20


def _not_json(constant: str) -> Any:
    raise ValueError(f"{constant} is not a JSON number")


def read_json_object(
    path: str | Path, what: str, error: type[ScaraRobustError], hint: str = ""
) -> dict[str, Any]:
    """Read a file holding one JSON object, raising ``error`` with a clear message otherwise.

    Strict JSON: ``NaN`` and ``Infinity`` are refused, and so are files larger than
    :data:`MAX_JSON_BYTES` and nesting deeper than Python's recursion limit.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for the messages (``"design file"``).
    error
        Exception class to raise.
    hint
        Sentence appended to the "not found" message (how to get the file).
    """
    p = Path(path)
    if p.is_dir():
        raise error(f"{what} '{p}' is a folder, not a file.")
    if not p.is_file():
        raise error(f"{what} not found: '{p}'.{' ' + hint if hint else ''}")
    try:
        size = p.stat().st_size
        if size > MAX_JSON_BYTES:
            raise error(
                f"{what} '{p}' has {size} bytes, more than the {MAX_JSON_BYTES} a {what} can "
                "have; is it the right file?"
            )
        doc = json.loads(p.read_text(encoding="utf-8"), parse_constant=_not_json)
    except OSError as exc:
        raise error(f"cannot read {what} '{p}': {exc.strerror}.") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{what} '{p}' is not UTF-8 text ({exc.reason} at byte {exc.start}).") from exc
    except RecursionError as exc:
        raise error(f"{what} '{p}' is nested too deeply to be a {what}.") from exc
    except ValueError as exc:  # json.JSONDecodeError, or NaN / Infinity
        raise error(f"{what} '{p}' is not valid JSON: {exc}.") from exc
    if not isinstance(doc, dict):
        raise error(f"{what} '{p}' does not hold a JSON object.")
    return doc
