"""Output staging: a run's files appear in the output folder all together or not at all.

:func:`check_outputs` runs before any work: it refuses an output that would replace an input
and an output folder that cannot be written. :func:`staged_output` then collects the files in a
hidden staging folder inside the output folder and moves them into place only when the whole
run succeeded; on any failure (or Ctrl-C) the staging folder, and any folder it had to create,
are removed and the output folder is left as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from ..errors import OutputPathError
from ..io.files import temporary_path

__all__ = ["check_outputs", "staged_output"]


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name the same file (links and relative paths resolved)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except OSError:
        return False


def _nearest_existing(folder: Path) -> Path:
    """``folder`` or its nearest ancestor that exists."""
    current = folder.absolute()
    while not current.exists() and current != current.parent:
        current = current.parent
    return current


def _check_folder(folder: Path) -> None:
    """Refuse a folder that is a file or that cannot be created or written."""
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise OutputPathError(
            f"cannot create the output folder '{folder}': '{existing}' is a file, not a folder. "
            "Pick another --out."
        )
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise OutputPathError(
            f"cannot write into the output folder '{folder}' ('{existing}': {exc.strerror}). "
            "Pick a writable --out."
        ) from exc


def check_outputs(outputs: Iterable[str | Path], inputs: Iterable[str | Path | None] = ()) -> None:
    """Refuse, before any work, outputs that would replace an input or cannot be written.

    Parameters
    ----------
    outputs
        Every file the command will write.
    inputs
        Every file the command reads (``None`` entries are skipped).

    Raises
    ------
    OutputPathError
        An output names an input file, names an existing folder, appears twice, or lies in a
        folder that is a file or cannot be written.
    """
    ins = [Path(p) for p in inputs if p is not None]
    seen: list[Path] = []
    for out in map(Path, outputs):
        for src in ins:
            if _same_file(out, src):
                raise OutputPathError(
                    f"refusing to write '{out}': it is the input file '{src}'. Pick another "
                    "output name; inputs are never overwritten."
                )
        if out.is_dir():
            raise OutputPathError(f"cannot write '{out}': it is a folder. Name a file.")
        if any(_same_file(out, other) for other in seen):
            raise OutputPathError(f"'{out}' is named as two different outputs; pick two names.")
        seen.append(out)
        _check_folder(out.parent)


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """A staging folder whose files are moved into ``out_dir`` only if the block succeeds.

    ``out_dir`` is created if needed; on failure nothing in it is touched, the staging folder is
    removed, and so are the folders created for it, so no half-written result set is left
    behind.
    """
    out = Path(out_dir)
    created = _missing_folders(out)
    with ExitStack() as announced:
        for folder in created:
            announced.enter_context(temporary_path(folder, only_if_empty=True))
        ok = False
        try:
            stage = _make_stage(out)
            with temporary_path(stage):
                try:
                    yield stage
                    for f in sorted(stage.iterdir()):
                        f.replace(out / f.name)
                    ok = True
                finally:
                    shutil.rmtree(stage, ignore_errors=True)
        finally:
            if not ok:
                _remove_if_empty(created)


def _missing_folders(out: Path) -> list[Path]:
    """``out`` and its ancestors that do not exist yet, outermost first."""
    missing = []
    current = out.absolute()
    while not current.exists() and current != current.parent:
        missing.append(current)
        current = current.parent
    return missing[::-1]


def _make_stage(out: Path) -> Path:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(
            f"cannot create the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc
    try:
        return Path(tempfile.mkdtemp(prefix=".scara-robust-", dir=out))
    except OSError as exc:
        raise OutputPathError(
            f"cannot write into the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc


def _remove_if_empty(folders: list[Path]) -> None:
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            return
