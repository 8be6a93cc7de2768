"""``scara-robust animate``: a self-contained HTML animation of saved trajectories."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...render.animate import animate_trajectories
from ..staging import check_outputs
from ._common import package_map

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Write the animation (default ``animation.html`` beside the trajectories)."""
    out = Path(args.out) if args.out else Path(args.trajectories).with_name("animation.html")
    check_outputs([out], [args.trajectories])
    res = animate_trajectories(
        args.trajectories,
        out,
        view=args.view.split(",") if "," in args.view else args.view,
        fps=args.fps,
        package_map=package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
    )
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"animation written to {Path(res.path).resolve()} ({res.size_bytes / 1e6:.2f} MB)")
    if getattr(args, "serve", False) and res.animation is not None:
        with res.animation.serve() as viewer:
            print(f"live viewer at {viewer.url} (Ctrl-C to stop)", flush=True)
            viewer.wait()
    return 0
