"""``scara-robust reproduce``: the paper's case end to end."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import PROG
from ..reproduce import reproduce
from ._common import structures

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Run :func:`~scara_robust.app.reproduce.reproduce`; exit 1 if a verification failed."""
    doc = reproduce(
        args.out,
        levels=args.levels,
        structures=structures(args.structure),
        progress=not args.quiet,
        animation=not args.no_animation,
    )
    print(f"results written to {Path(args.out).resolve()}")
    if not doc["passed"]:
        failed = [v["name"] for v in doc["verifications"] if not v["passed"]]
        print(
            f"{PROG}: error: verifications failed: {', '.join(failed)} (see summary.json).",
            file=sys.stderr,
        )
        return 1
    return 0
