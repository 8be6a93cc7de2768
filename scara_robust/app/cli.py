"""The ``scara-robust`` command line.

Every failure the package anticipates is printed as one line ``scara-robust: error: ...`` on
standard error, with no traceback, and the command exits with status 1 (2 for usage errors, as
argparse does; 130 after Ctrl-C). The parser is built without importing the numerical stack;
each subcommand runs in its handler module, imported by path when it is chosen (see
:mod:`scara_robust._lazy`).
"""

from __future__ import annotations

import argparse
import gc
import sys
from collections.abc import Callable, Sequence

from .. import _lazy
from .._version import __version__
from ..errors import ScaraRobustError
from .supervise import run_supervised

__all__ = ["PROG", "build_parser", "console", "main"]

PROG = "scara-robust"


def _handler(command: str) -> str:
    """Import path of the handler of ``command``."""
    return f"{__package__}.commands.{command}:run"


def _add_urdf_options(p: argparse.ArgumentParser, payload: bool = True) -> None:
    if payload:
        p.add_argument(
            "--payload",
            metavar="FILE",
            help="payload as JSON (parent_joint, placement 4x4, mass_nominal, com, "
            "inertia_per_kg 3x3); default: the case's (the paper's on the SR 60), else 10%% of "
            "the arm's mass on the last joint",
        )
        p.add_argument(
            "--case",
            metavar="NAME",
            help="named setting to use (sr60-ismcr2018); default: recognised from the URDF's "
            "content, else defaults derived from the arm",
        )
        p.add_argument(
            "--axis-tolerance-deg",
            type=float,
            default=0.5,
            metavar="DEG",
            help="axes within this angle count as parallel in the SCARA verdict (default 0.5)",
        )
        p.add_argument(
            "--allow-xacro",
            action="store_true",
            help="expand .xacro input with the xacro package (it evaluates expressions)",
        )
    p.add_argument("--lock", metavar="NAME[,NAME]", help="joints to fix at zero (gripper fingers)")
    p.add_argument(
        "--package",
        action="append",
        metavar="NAME=DIR",
        help="folder of a package:// mesh package (repeatable); default: found as ROS does",
    )
    p.add_argument(
        "--allow-outside-paths",
        action="store_true",
        help="allow mesh paths outside the URDF folder and the package folders",
    )


def _add_gain_options(p: argparse.ArgumentParser) -> None:
    """Tracking gains (one value or one per joint, or ``auto``) and the grid-size limit."""
    p.add_argument(
        "--lambda0", metavar="L[,L...]", help="position gain(s) of the tracking law [1/s^2]"
    )
    p.add_argument(
        "--lambda1", metavar="L[,L...]", help="velocity gain(s) of the tracking law [1/s]"
    )
    p.add_argument(
        "--gains",
        choices=["auto"],
        help="auto: the smallest per-joint gains that keep computed torque stable at every vertex",
    )
    p.add_argument(
        "--max-vertices",
        type=int,
        default=20000,
        help="refuse grids with more vertices than this (default 20000)",
    )


def _add_setting_options(p: argparse.ArgumentParser) -> None:
    """What ``simulate`` may change of the design's case: reference, initial state, horizon."""
    p.add_argument(
        "--reference",
        metavar="FILE",
        help="joint reference as CSV (t, then one column per joint) or NPZ (t, q_ref); "
        "default: the design's case (sin t for the paper's)",
    )
    p.add_argument(
        "--x0", metavar="Q,..,QD,..", help="initial state [q; qd], 2n comma-separated values"
    )
    p.add_argument("--horizon", type=float, help="simulated time [s] (default: the case's, 20 s)")


_URDF_HELP = "URDF file, URDF text, example-robot-data:NAME, or .xacro (with --allow-xacro)"


def _add_design_file_options(p: argparse.ArgumentParser) -> None:
    """What ``design`` proves and writes: the certificate, the summary, the control period,
    the robust design's targets."""
    _add_target_options(p)
    p.add_argument(
        "--certificate",
        choices=["configuration", "frozen", "off"],
        default="configuration",
        help="robust-stability certificate: over the box and the configurations the inertia "
        "depends on (default), over the box at the operating point only, or none",
    )
    p.add_argument("--summary", metavar="FILE", help="also write a summary.json beside the design")
    p.add_argument(
        "--dt",
        type=float,
        metavar="SECONDS",
        help="control period the controller is made for: the reduced, discretized compensator "
        "must keep every vertex stable in the sampled loop at it (load_controller's default)",
    )


def _add_target_options(p: argparse.ArgumentParser) -> None:
    """The robust design's targets (``docs/robust_design.md``)."""
    p.add_argument(
        "--torque-disk-margin",
        type=float,
        metavar="ALPHA",
        help="robust design (docs/robust_design.md): the multiloop disk margin at the torque "
        "every vertex must keep, e.g. 0.4 (default: the paper's problem)",
    )
    p.add_argument(
        "--stability-margin",
        type=float,
        metavar="K",
        help="target of the certified stability margin, checked (e.g. 1.5)",
    )
    p.add_argument(
        "--robust",
        action="store_true",
        help="the robust design with the default targets: --torque-disk-margin 0.4 "
        "--stability-margin 1.5 (each may still be given)",
    )
    p.add_argument(
        "--joint-emphasis",
        metavar="E[,E...]",
        help="robust design: how much more performance each joint is asked for (default: the "
        "case's, else 1)",
    )
    p.add_argument(
        "--disturbance-emphasis",
        type=float,
        metavar="X",
        help="robust design: factor on the disturbance channel (default: the case's, else 1)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Robust computed-torque control of SCARA robots (ISMCR 2018 method).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("info", help="inspect a URDF: joints, axes, masses, SCARA verdict")
    p.add_argument("urdf", help=_URDF_HELP)
    p.add_argument("--json", action="store_true", help="print the machine-readable document")
    _add_urdf_options(p)
    p.set_defaults(handler=_handler("info"))

    p = sub.add_parser(
        "reproduce", help="run the paper's case end to end on the bundled SR 60 and write results"
    )
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--levels", type=int, default=3, help="grid levels per parameter (default 3)")
    _add_structure_option(p, "both", "")
    p.add_argument("--no-animation", action="store_true", help="skip animation.html")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(handler=_handler("reproduce"))

    p = sub.add_parser("design", help="cover the uncertainty and synthesize K for your own URDF")
    p.add_argument("urdf", help=_URDF_HELP)
    p.add_argument("--out", required=True, help="design file to write (design.json)")
    p.add_argument(
        "--box",
        help="uncertainty box as JSON or TOML (default: the case's, Table 1 for the SR 60, "
        "else derived from the URDF; info shows it)",
    )
    p.add_argument("--levels", type=int, default=3, help="grid levels per parameter (default 3)")
    _add_structure_option(p, None, " (with --robust: two-dof)")
    _add_gain_options(p)
    p.add_argument(
        "--validation", type=int, default=200, help="random interior samples for the checks"
    )
    _add_design_file_options(p)
    p.add_argument("--force", action="store_true", help="design even if the robot is no SCARA")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_parallel_options(p)
    _add_urdf_options(p)
    p.set_defaults(handler=_handler("design"))

    p = sub.add_parser(
        "simulate", help="simulate every grid vertex of a design, with and without K"
    )
    p.add_argument("design", help="design.json written by 'design' or 'reproduce'")
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--levels", type=int, help="grid levels (default: the design's)")
    _add_setting_options(p)
    p.add_argument("--json", action="store_true", help="print the simulation summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _add_simulation_options(p)
    _add_urdf_options(p, payload=False)
    p.set_defaults(handler=_handler("simulate"))

    p = sub.add_parser("animate", help="write a self-contained HTML animation of trajectories")
    p.add_argument("trajectories", help="trajectories.npz written by 'simulate' or 'reproduce'")
    p.add_argument("--out", help="HTML file (default: animation.html beside the trajectories)")
    p.add_argument(
        "--view",
        default="worst,nominal",
        help="worst, nominal, all (ghosts), or a comma-separated list (default: worst,nominal)",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument(
        "--serve",
        action="store_true",
        help="also show the scene in meshcat's live viewer on 127.0.0.1 until Ctrl-C",
    )
    _add_urdf_options(p, payload=False)
    p.set_defaults(handler=_handler("animate"))
    return parser


def _add_structure_option(p: argparse.ArgumentParser, default: str | None, extra: str) -> None:
    p.add_argument(
        "--structure",
        choices=["two-dof", "prefilter", "both"],
        default=default,
        help=f"compensator structure(s) to synthesize (default: both){extra}",
    )


def _add_simulation_options(p: argparse.ArgumentParser) -> None:
    """Where the simulation runs, how ``trajectories.npz`` stores it, its memory limit."""
    _add_parallel_options(p)
    p.add_argument(
        "--full-rate",
        action="store_true",
        help="store every sample in float64 in trajectories.npz (default: float32, every 2nd)",
    )
    p.add_argument(
        "--memory-limit",
        type=float,
        metavar="GIB",
        help="largest trajectories held in memory [GiB] (default 4)",
    )


def _add_parallel_options(p: argparse.ArgumentParser) -> None:
    """``--scheduler`` and ``--chunk-size`` (:class:`scara_robust.parallel.ParallelSettings`)."""
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the chunks on a Dask scheduler (tcp://host:8786) or on 'local:N' workers",
    )
    p.add_argument("--chunk-size", type=int, metavar="N", help="vertices per chunk")


def main(argv: Sequence[str] | None = None, *, supervised: bool = False) -> int:
    """Run the ``scara-robust`` command ``argv`` (default ``sys.argv[1:]``); the exit status.

    Parameters
    ----------
    argv
        The arguments.
    supervised
        Run the command in a child process that Ctrl-C stops within a second, whatever it is
        doing (:mod:`scara_robust.app.supervise`); what the console script does.
    """
    args = build_parser().parse_args(argv)
    if supervised:
        return run_supervised(lambda: _run(args), report=_report_from_supervisor)
    return _run(args)


def console() -> int:
    """Entry point of the ``scara-robust`` console script and of ``python -m scara_robust``."""
    try:
        return main(supervised=True)
    except KeyboardInterrupt:  # while the arguments were parsed
        _report_interrupted()
        return 130


def _run(args: argparse.Namespace) -> int:
    """The chosen handler; anticipated failures become one line on stderr and exit status 1."""
    try:
        return int(_import_handler(args.handler)(args))
    except ScaraRobustError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(f"{PROG}: error: {exc.strerror or exc}{where}.", file=sys.stderr)
        return 1
    except MemoryError:
        print(
            f"{PROG}: error: out of memory; choose a smaller problem (fewer --levels or "
            "parameters).",
            file=sys.stderr,
        )
        return 1
    except KeyboardInterrupt:
        _report_interrupted()
        return 130


def _import_handler(path: str) -> Callable[[argparse.Namespace], int]:
    """The subcommand's handler, imported with the cyclic garbage collector paused: importing
    the numerical stack creates hundreds of thousands of objects, none of them garbage, and
    three full collections among them took 0.1-0.3 s of every command."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        handler: Callable[[argparse.Namespace], int] = _lazy.resolve(path)
        return handler
    finally:
        if enabled:
            gc.enable()


def _report_interrupted() -> None:
    print(f"{PROG}: interrupted", file=sys.stderr)


def _report_from_supervisor(what: str) -> None:
    if what == "interrupted":
        _report_interrupted()
    else:
        print(
            f"{PROG}: error: the command died of {what}; this is a bug, please report it with "
            "the input that caused it.",
            file=sys.stderr,
        )


if __name__ == "__main__":  # pragma: no cover
    sys.exit(console())
