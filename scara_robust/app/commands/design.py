"""``scara-robust design``: cover the uncertainty and synthesize K for a URDF."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ...io.design import save_design
from ...io.files import save_json
from ...model.uncertainty import load_box_file
from ...parallel import ParallelSettings
from ...render import cover_plot
from ..cli import PROG
from ..controller_fit import write_robustness_png
from ..pipeline import DesignResult, DesignSettings, run_design
from ..staging import check_outputs, staged_output
from ..summary import format_summary, summary_document
from ._common import gains_from_args, load_robot_from_args, robust_targets, structures

__all__ = ["run"]


def _write_cover_png(design: DesignResult, path: Path) -> None:
    """``cover.png``: the paper's printed weights are drawn only for the paper's case."""
    ref = None if design.case is None else design.case.cover_reference
    cover_plot.plot_cover(
        design.cover,
        design.family.G0,
        design.family.systems,
        path,
        reference_w1=None if ref is None else ref[0],
        reference_w2=None if ref is None else ref[1],
    )


def run(args: argparse.Namespace) -> int:
    """Design, write ``--out`` and ``cover.png`` beside it (and ``--summary``); exit 1 if a
    verification failed."""
    out = Path(args.out)
    outputs = [out, out.parent / "cover.png", out.parent / "robustness.png"]
    if args.summary:
        outputs.append(out.parent / Path(args.summary).name)
    urdf_file = None if args.urdf.lstrip().startswith("<") else args.urdf  # not a URDF string
    check_outputs(outputs, [urdf_file, args.box, args.payload])
    robot = load_robot_from_args(args, load_visuals=False)
    box = None if args.box is None else load_box_file(args.box, robot.joint_names)
    settings = DesignSettings(
        levels=args.levels,
        structures=tuple(structures(args.structure or ("two-dof" if args.robust else "both"))),
        gains=gains_from_args(args, robot.n),  # type: ignore[arg-type]
        n_validation=args.validation,
        parallel=ParallelSettings(scheduler=args.scheduler, chunk_size=args.chunk_size),
        case=args.case,
        force=args.force,
        max_vertices=args.max_vertices,
        certificate=args.certificate,
        dt=args.dt,
        **robust_targets(args, robot.n),
    )
    design = run_design(robot, box, settings, progress=not args.quiet)
    doc = summary_document(design, None, None, dict(design.timings))
    doc["passed"] = design.passed
    doc["notes"] = list(design.notes)
    with staged_output(out.parent if str(out.parent) else ".") as stage:
        save_design(design.to_design(out.parent.resolve()), stage / out.name)
        _write_cover_png(design, stage / "cover.png")
        write_robustness_png(design, stage / "robustness.png")
        if args.summary:
            save_json(stage / Path(args.summary).name, doc)
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        for note in design.notes:
            print(f"note: {note}")
        print("box used:")
        for par in design.box.parameters:
            joint = "" if par.joint is None else f" on {design.robot.joint_names[par.joint]}"
            print(
                f"  {par.name:<12} {par.kind}{joint}: {par.nominal:g} in [{par.low:g}, {par.high:g}]"
            )
        print(format_summary(doc))
        print(f"design written to {out.resolve()} (cover.png, robustness.png beside it)")
    if not design.passed:
        failed = [v.name for v in design.failed]
        print(f"{PROG}: error: verifications failed: {', '.join(failed)}.", file=sys.stderr)
        return 1
    return 0
