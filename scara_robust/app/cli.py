"""The ``scara-robust`` command line.

Every failure the package anticipates is printed as one line ``scara-robust: error: ...`` on
standard error, with no traceback, and the command exits with status 1 (2 for usage errors, as
argparse does).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..cases import sr60
from ..errors import ScaraRobustError

__all__ = ["main"]

PROG = "scara-robust"


def _split_names(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


def _package_map(items: Sequence[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or ():
        if "=" not in item:
            raise ScaraRobustError(f"--package expects NAME=DIR, got '{item}'.")
        name, folder = item.split("=", 1)
        out[name.strip()] = folder.strip()
    return out


def _cmd_info(args: argparse.Namespace) -> int:
    robot = _load_robot_args(args, allow_mimic=True)
    doc = robot.info()
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"robot        {doc['name']}  ({doc['urdf']})")
    print(f"SCARA        {'yes' if doc['is_scara'] else 'no'}: {doc['scara_reason']}")
    print("joints")
    for j, fr in zip(doc["joints"], doc["friction_nominal"], strict=True):
        axis = ", ".join(f"{a:+.3f}" for a in j["axis"])
        print(f"  {j['name']:<24} {j['type']:<10} axis ({axis})  friction {fr:g}")
    print("links")
    for lk in doc["links"]:
        print(f"  {lk['name']:<24} {lk['mass']:g} kg")
    if doc["payload"] is not None:
        p = doc["payload"]
        print(f"payload      {p['mass_nominal']:g} kg on {p['parent_joint']}, com {p['com']}")
    for w in doc["warnings"]:
        print(f"warning      {w}")
    return 0


def _structures(value: str) -> list[str]:
    from .pipeline import STRUCTURES

    return list(STRUCTURES) if value == "both" else [value]


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .pipeline import reproduce

    doc = reproduce(
        args.out,
        levels=args.levels,
        structures=_structures(args.structure),
        progress=not args.quiet,
        animation=not args.no_animation,
    )
    print(f"results written to {Path(args.out).resolve()}")
    if not doc["passed"]:
        print(f"{PROG}: error: some verifications failed (see summary.json).", file=sys.stderr)
        return 1
    return 0


def _payload_arg(path: str | None, urdf: str) -> Any:
    """``--payload FILE``: a JSON payload description (``Payload.to_dict`` layout)."""
    if path is None:
        return sr60.sr60_payload() if sr60.is_sr60_urdf(urdf) else "default"
    from ..errors import ParameterError
    from ..io.files import read_json_object
    from ..model.robot import Payload

    return Payload.from_dict(read_json_object(path, "payload file", ParameterError))


def _load_robot_args(args: argparse.Namespace, **kwargs: Any) -> Any:
    from ..model.robot import load_robot

    return load_robot(
        args.urdf,
        lock=_split_names(args.lock or ""),
        package_map=_package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
        payload=_payload_arg(getattr(args, "payload", None), args.urdf),
        **kwargs,
    )


def _cmd_design(args: argparse.Namespace) -> int:
    from ..io.design import save_design
    from ..io.files import save_json
    from ..model.ctc import TrackingGains
    from ..model.uncertainty import load_box_file
    from .pipeline import default_box, format_summary, run_design, staged_output, summary_document

    robot = _load_robot_args(args, load_visuals=False)
    if not robot.scara.is_scara and not args.force:
        from ..errors import NotScaraError

        raise NotScaraError(
            f"'{args.urdf}' is not a SCARA: {robot.scara.reason} Pass --force to design anyway."
        )
    box = default_box(robot) if args.box is None else load_box_file(args.box, robot.joint_names)
    gains = None
    if args.lambda0 is not None or args.lambda1 is not None:
        gains = TrackingGains.uniform(robot.n, args.lambda0, args.lambda1)
    out = Path(args.out)
    design = run_design(
        robot,
        box,
        levels=args.levels,
        structures=_structures(args.structure),
        gains=gains,
        n_validation=args.validation,
        progress=not args.quiet,
    )
    doc = summary_document(design, None, None, dict(design.timings))
    doc["passed"] = design.passed
    with staged_output(out.parent if str(out.parent) else ".") as stage:
        save_design(design.to_design(out.parent.resolve()), stage / out.name)
        if args.summary:
            save_json(stage / Path(args.summary).name, doc)
    if args.json:
        import json

        print(json.dumps(doc, indent=2, default=str))
    else:
        print(format_summary(doc))
        print(f"design written to {out.resolve()}")
    if not design.passed:
        failed = [v.name for v in design.verifications if not v.passed]
        print(f"{PROG}: error: verifications failed: {', '.join(failed)}.", file=sys.stderr)
        return 1
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .pipeline import simulate_design

    doc = simulate_design(args.design, args.out, levels=args.levels, progress=not args.quiet)
    if args.json:
        import json

        print(json.dumps(doc, indent=2, default=str))
    else:
        print(doc["table"])
        print(f"results written to {Path(args.out).resolve()}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from ..render.animate import animate_trajectories

    out = Path(args.out) if args.out else Path(args.trajectories).with_name("animation.html")
    res = animate_trajectories(
        args.trajectories,
        out,
        view=args.view.split(",") if "," in args.view else args.view,
        fps=args.fps,
        package_map=_package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
    )
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(f"animation written to {Path(res.path).resolve()} ({res.size_bytes / 1e6:.2f} MB)")
    return 0


def _add_urdf_options(p: argparse.ArgumentParser, payload: bool = True) -> None:
    if payload:
        p.add_argument(
            "--payload",
            metavar="FILE",
            help="payload as JSON (parent_joint, placement 4x4, mass_nominal, com, "
            "inertia_per_kg 3x3); default: the paper's on the SR 60, 1 kg on the last joint",
        )
    p.add_argument("--lock", metavar="NAME[,NAME]", help="joints to fix at zero (gripper fingers)")
    p.add_argument(
        "--package",
        action="append",
        metavar="NAME=DIR",
        help="folder of a package:// mesh package (repeatable)",
    )
    p.add_argument(
        "--allow-outside-paths",
        action="store_true",
        help="allow mesh paths outside the URDF folder and the package folders",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Robust computed-torque control of SCARA robots (ISMCR 2018 method).",
    )
    from .._version import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("info", help="inspect a URDF: joints, axes, masses, SCARA verdict")
    p.add_argument("urdf", help="path of the URDF file")
    p.add_argument("--json", action="store_true", help="print the machine-readable document")
    _add_urdf_options(p)
    p.set_defaults(func=_cmd_info)

    structure_help = "compensator structure(s) to synthesize (default: both)"
    p = sub.add_parser(
        "reproduce", help="run the paper's case end to end on the bundled SR 60 and write results"
    )
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--levels", type=int, default=3, help="grid levels per parameter (default 3)")
    p.add_argument(
        "--structure", choices=["two-dof", "prefilter", "both"], default="both", help=structure_help
    )
    p.add_argument("--no-animation", action="store_true", help="skip animation.html")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("design", help="cover the uncertainty and synthesize K for your own URDF")
    p.add_argument("urdf", help="path of the URDF file")
    p.add_argument("--out", required=True, help="design file to write (design.json)")
    p.add_argument(
        "--box",
        help="uncertainty box as JSON or TOML (default: Table 1 for the SR 60, else the same "
        "proportions around the URDF's nominal values)",
    )
    p.add_argument("--levels", type=int, default=3, help="grid levels per parameter (default 3)")
    p.add_argument(
        "--structure", choices=["two-dof", "prefilter", "both"], default="both", help=structure_help
    )
    p.add_argument("--lambda0", type=float, help="position gain of the tracking law [1/s^2]")
    p.add_argument("--lambda1", type=float, help="velocity gain of the tracking law [1/s]")
    p.add_argument(
        "--validation", type=int, default=200, help="random interior samples for the checks"
    )
    p.add_argument("--summary", metavar="FILE", help="also write a summary.json beside the design")
    p.add_argument("--force", action="store_true", help="design even if the robot is no SCARA")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_urdf_options(p)
    p.set_defaults(func=_cmd_design)

    p = sub.add_parser(
        "simulate", help="simulate every grid vertex of a design, with and without K"
    )
    p.add_argument("design", help="design.json written by 'design' or 'reproduce'")
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--levels", type=int, help="grid levels (default: the design's)")
    p.add_argument("--json", action="store_true", help="print the simulation summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("animate", help="write a self-contained HTML animation of trajectories")
    p.add_argument("trajectories", help="trajectories.npz written by 'simulate' or 'reproduce'")
    p.add_argument("--out", help="HTML file (default: animation.html beside the trajectories)")
    p.add_argument(
        "--view",
        default="worst,nominal",
        help="worst, nominal, all (ghosts), or a comma-separated list (default: worst,nominal)",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    _add_urdf_options(p, payload=False)
    p.set_defaults(func=_cmd_animate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``scara-robust`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ScaraRobustError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(f"{PROG}: error: {exc.strerror or exc}{where}.", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
