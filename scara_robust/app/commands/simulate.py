"""``scara-robust simulate``: every grid vertex of a design, with and without K."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ...io.trajectories import TrajectoryFormat
from ...parallel import ParallelSettings
from ..simulations import simulate_design

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Simulate, write the results into ``--out`` and print the table (or ``--json``)."""
    parallel = ParallelSettings(scheduler=args.scheduler, chunk_size=args.chunk_size)
    fmt = TrajectoryFormat.full_rate() if args.full_rate else TrajectoryFormat()
    doc = simulate_design(
        args.design,
        args.out,
        levels=args.levels,
        progress=not args.quiet,
        parallel=parallel,
        fmt=fmt,
        memory_limit=None if args.memory_limit is None else int(args.memory_limit * 2**30),
    )
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        print(doc["table"])
        print(f"results written to {Path(args.out).resolve()}")
    return 0
