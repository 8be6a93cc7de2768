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

from .errors import ScaraRobustError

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
    from .robot import load_robot

    robot = load_robot(
        args.urdf,
        lock=_split_names(args.lock or ""),
        package_map=_package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
        allow_mimic=True,
    )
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


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for the docs and the tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Robust computed-torque control of SCARA robots (ISMCR 2018 method).",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("info", help="inspect a URDF: joints, axes, masses, SCARA verdict")
    p.add_argument("urdf", help="path of the URDF file")
    p.add_argument("--json", action="store_true", help="print the machine-readable document")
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
    p.set_defaults(func=_cmd_info)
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
