"""Output staging: a run's files appear in the output folder all together or not at all.

Files are written into a hidden staging folder inside the output folder and moved into place
only when the whole run succeeded; on any failure (or Ctrl-C) the staging folder is removed and
the output folder is left as it was.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from ..errors import ScaraRobustError

__all__ = ["staged_output"]


@contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """A staging folder whose files are moved into ``out_dir`` only if the block succeeds.

    ``out_dir`` is created if needed; on failure nothing in it is touched and the staging folder
    is removed, so no half-written result set is left behind.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScaraRobustError(
            f"cannot create the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc
    try:
        stage = Path(tempfile.mkdtemp(prefix=".scara-robust-", dir=out))
    except OSError as exc:
        raise ScaraRobustError(
            f"cannot write into the output folder '{out}': {exc.strerror}. Pick a writable --out."
        ) from exc
    try:
        yield stage
        for f in sorted(stage.iterdir()):
            f.replace(out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
