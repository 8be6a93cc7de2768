"""What several subcommands share: loading the robot from the URDF options."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...errors import ParameterError, ScaraRobustError
from ...io.files import read_json_object
from ...model.ctc import DEFAULT_LAMBDA0, DEFAULT_LAMBDA1, TrackingGains
from ...model.robot import Payload, Robot, load_robot
from ...model.verdict import DEFAULT_AXIS_TOLERANCE_DEG
from ..pipeline import STRUCTURES

__all__ = [
    "floats",
    "gains_from_args",
    "load_robot_from_args",
    "package_map",
    "split_names",
    "structures",
]


def split_names(value: str) -> list[str]:
    """``"a, b,"`` -> ``["a", "b"]``."""
    return [v.strip() for v in value.split(",") if v.strip()]


def package_map(items: Sequence[str] | None) -> dict[str, str]:
    """``--package NAME=DIR`` options as a mapping."""
    out: dict[str, str] = {}
    for item in items or ():
        if "=" not in item:
            raise ScaraRobustError(f"--package expects NAME=DIR, got '{item}'.")
        name, folder = item.split("=", 1)
        out[name.strip()] = folder.strip()
    return out


def structures(value: str) -> list[str]:
    """``--structure`` as a list of structure names (``both``: all of them)."""
    return list(STRUCTURES) if value == "both" else [value]


def _payload(path: str | None) -> Any:
    """``--payload FILE``: a JSON payload description (``Payload.to_dict`` layout).

    Without it the payload is the default, which the case (named or recognised) replaces by its
    own (:func:`~scara_robust.app.setting.resolve_setting`).
    """
    if path is None:
        return "default"
    return Payload.from_dict(read_json_object(path, "payload file", ParameterError))


def floats(value: str | None, option: str) -> list[float] | None:
    """``"4"`` or ``"4,4,16,4"`` as floats (one for every joint, or one per joint)."""
    if value is None:
        return None
    try:
        out = [float(v) for v in split_names(value)]
    except ValueError:
        raise ParameterError(
            f"{option} expects numbers separated by commas, got '{value}'."
        ) from None
    if not out:
        raise ParameterError(f"{option} expects at least one number.")
    return out


#: ``--robust``'s targets (issue defaults: docs/robust_design.md)
ROBUST_TORQUE_DISK_MARGIN = 0.4
ROBUST_STABILITY_MARGIN = 1.5


def robust_targets(args: argparse.Namespace, n: int) -> dict[str, Any]:
    """``DesignSettings`` fields of ``--torque-disk-margin``, ``--stability-margin``,
    ``--robust``, ``--joint-emphasis`` and ``--disturbance-emphasis``."""
    robust = getattr(args, "robust", False)
    alpha, k = args.torque_disk_margin, args.stability_margin
    if robust:
        alpha = ROBUST_TORQUE_DISK_MARGIN if alpha is None else alpha
        k = ROBUST_STABILITY_MARGIN if k is None else k
    je = floats(getattr(args, "joint_emphasis", None), "--joint-emphasis")
    de = getattr(args, "disturbance_emphasis", None)
    if alpha is None and (je is not None or de is not None):
        raise ParameterError(
            "--joint-emphasis and --disturbance-emphasis shape the robust design: give "
            "--robust or --torque-disk-margin too."
        )
    if je is not None and len(je) not in (1, n):
        raise ParameterError(
            f"--joint-emphasis has {len(je)} values; give one for every joint or one per "
            f"joint ({n})."
        )
    return {
        "torque_disk_margin": alpha,
        "stability_margin": k,
        "joint_emphasis": None if je is None else tuple(np.broadcast_to(je, (n,))),
        "disturbance_emphasis": de,
    }


def gains_from_args(args: argparse.Namespace, n: int) -> TrackingGains | str | None:
    """``--gains auto`` or ``--lambda0``/``--lambda1`` (one value, or one per joint)."""
    if getattr(args, "gains", None) == "auto":
        if args.lambda0 is not None or args.lambda1 is not None:
            raise ParameterError("--gains auto chooses lambda0 and lambda1; do not give them too.")
        return "auto"
    l0 = floats(args.lambda0, "--lambda0")
    l1 = floats(args.lambda1, "--lambda1")
    if l0 is None and l1 is None:
        return None
    values = []
    for given, default, name in (
        (l0, DEFAULT_LAMBDA0, "--lambda0"),
        (l1, DEFAULT_LAMBDA1, "--lambda1"),
    ):
        given = [default] if given is None else given
        if len(given) not in (1, n):
            raise ParameterError(
                f"{name} has {len(given)} values; give one for every joint or one per joint ({n})."
            )
        values.append(np.broadcast_to(np.asarray(given, dtype=float), (n,)).copy())
    return TrackingGains(values[0], values[1])


def load_robot_from_args(args: argparse.Namespace, **kwargs: Any) -> Robot:
    """The robot of the URDF options (``urdf``, ``--lock``, ``--package``, ``--payload``, ...)."""
    return load_robot(
        args.urdf,
        lock=split_names(args.lock or ""),
        package_map=package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
        payload=_payload(getattr(args, "payload", None)),
        allow_xacro=getattr(args, "allow_xacro", False),
        axis_tolerance_deg=getattr(args, "axis_tolerance_deg", DEFAULT_AXIS_TOLERANCE_DEG),
        **kwargs,
    )
