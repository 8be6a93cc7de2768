"""``scara-robust simulate``: every grid vertex of a design, with and without K."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ...io.trajectories import TrajectoryFormat
from ...parallel import ParallelSettings
from ..simulations import SimulateOptions, simulate_design
from ._common import floats, package_map, split_names

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Simulate, write the results into ``--out`` and print the table (or ``--json``).

    The robot, its locked joints, packages and payload, and the case's reference come from the
    design file; the options override them (``--lock`` must match the design's).
    """
    options = SimulateOptions(
        levels=args.levels,
        reference=args.reference,
        x0=floats(args.x0, "--x0"),
        horizon=args.horizon,
        lock=None if args.lock is None else split_names(args.lock),
        package_map=package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
        parallel=ParallelSettings(scheduler=args.scheduler, chunk_size=args.chunk_size),
        fmt=TrajectoryFormat.full_rate() if args.full_rate else TrajectoryFormat(),
        memory_limit=None if args.memory_limit is None else int(args.memory_limit * 2**30),
    )
    doc = simulate_design(args.design, args.out, options, progress=not args.quiet)
    for w in doc.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        print(doc["table"])
        print(f"results written to {Path(args.out).resolve()}")
    return 0
