"""``scara-robust animate``: a self-contained HTML animation of saved trajectories."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...errors import DesignFileError
from ...io.trajectories import load_trajectories
from ...render.animate import animate_trajectories
from ..staging import check_outputs
from ._common import package_map, split_names

__all__ = ["run"]


def _check_lock(npz: Path, lock: list[str]) -> None:
    """``--lock`` must match the locked joints the trajectories were simulated with."""
    data = load_trajectories(npz)
    recorded = [str(x) for x in data["lock"].reshape(-1)] if "lock" in data else []
    if recorded and recorded != lock:
        raise DesignFileError(
            f"'{npz}' was simulated with locked joints {recorded}, not {lock}; drop --lock (the "
            "file records them) or simulate again."
        )


def run(args: argparse.Namespace) -> int:
    """Write the animation (default ``animation.html`` beside the trajectories)."""
    out = Path(args.out) if args.out else Path(args.trajectories).with_name("animation.html")
    check_outputs([out], [args.trajectories])
    if args.lock is not None:
        _check_lock(Path(args.trajectories), split_names(args.lock))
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
