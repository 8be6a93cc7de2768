"""What several subcommands share: loading the robot from the URDF options."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from ...cases import sr60
from ...errors import ParameterError, ScaraRobustError
from ...io.files import read_json_object
from ...model.robot import Payload, Robot, load_robot
from ..pipeline import STRUCTURES

__all__ = ["load_robot_from_args", "package_map", "split_names", "structures"]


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


def _payload(path: str | None, urdf: str) -> Any:
    """``--payload FILE``: a JSON payload description (``Payload.to_dict`` layout)."""
    if path is None:
        return sr60.sr60_payload() if sr60.is_sr60_urdf(urdf) else "default"
    return Payload.from_dict(read_json_object(path, "payload file", ParameterError))


def load_robot_from_args(args: argparse.Namespace, **kwargs: Any) -> Robot:
    """The robot of the URDF options (``urdf``, ``--lock``, ``--package``, ``--payload``, ...)."""
    return load_robot(
        args.urdf,
        lock=split_names(args.lock or ""),
        package_map=package_map(args.package),
        allow_outside_paths=args.allow_outside_paths,
        payload=_payload(getattr(args, "payload", None), args.urdf),
        **kwargs,
    )
