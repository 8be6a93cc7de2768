"""``scara-robust design``: cover the uncertainty and synthesize K for a URDF."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ...errors import NotScaraError
from ...io.design import save_design
from ...io.files import save_json
from ...model.ctc import TrackingGains
from ...model.uncertainty import load_box_file
from ...parallel import ParallelSettings
from ..cli import PROG
from ..pipeline import DesignSettings, default_box, run_design
from ..staging import check_outputs, staged_output
from ..summary import format_summary, summary_document
from ._common import load_robot_from_args, structures

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Design, write ``--out`` (and ``--summary``); exit 1 if a verification failed."""
    out = Path(args.out)
    outputs = [out] if not args.summary else [out, out.parent / Path(args.summary).name]
    check_outputs(outputs, [args.urdf, args.box, args.payload])
    robot = load_robot_from_args(args, load_visuals=False)
    if not robot.scara.is_scara and not args.force:
        raise NotScaraError(
            f"'{args.urdf}' is not a SCARA: {robot.scara.reason} Pass --force to design anyway."
        )
    box = default_box(robot) if args.box is None else load_box_file(args.box, robot.joint_names)
    gains = None
    if args.lambda0 is not None or args.lambda1 is not None:
        gains = TrackingGains.uniform(robot.n, args.lambda0, args.lambda1)
    settings = DesignSettings(
        levels=args.levels,
        structures=tuple(structures(args.structure)),
        gains=gains,
        n_validation=args.validation,
        parallel=ParallelSettings(scheduler=args.scheduler, chunk_size=args.chunk_size),
    )
    design = run_design(robot, box, settings, progress=not args.quiet)
    doc = summary_document(design, None, None, dict(design.timings))
    doc["passed"] = design.passed
    with staged_output(out.parent if str(out.parent) else ".") as stage:
        save_design(design.to_design(out.parent.resolve()), stage / out.name)
        if args.summary:
            save_json(stage / Path(args.summary).name, doc)
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        print(format_summary(doc))
        print(f"design written to {out.resolve()}")
    if not design.passed:
        failed = [v.name for v in design.failed]
        print(f"{PROG}: error: verifications failed: {', '.join(failed)}.", file=sys.stderr)
        return 1
    return 0
