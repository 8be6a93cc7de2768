"""``scara-robust info``: joints, axes, masses, the SCARA verdict, and what ``design`` will use."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ...cases import resolve_case
from ...model.robot import Robot
from ._common import load_robot_from_args

__all__ = ["run"]


def _design_defaults(robot: Robot, case_name: str | None) -> tuple[Robot, dict[str, Any]]:
    """The robot with the case's payload, and the case, box and gains ``design`` would use."""
    case = resolve_case(robot, case_name)
    if case.payload is not None and robot.payload_is_default:
        robot = robot.with_payload(case.payload)
    box = [
        {
            "name": p.name,
            "kind": p.kind,
            "joint": p.joint,
            "nominal": p.nominal,
            "low": p.low,
            "high": p.high,
        }
        for p in case.box.parameters
    ]
    gains = {"lambda0": case.gains.lambda0.tolist(), "lambda1": case.gains.lambda1.tolist()}
    return robot, {"case": case.name, "box": box, "gains": gains, "notes": list(case.notes)}


def run(args: argparse.Namespace) -> int:
    """Print the robot's description (``--json``: the machine-readable document)."""
    robot = load_robot_from_args(args, allow_mimic=True, load_visuals=False)
    robot, defaults = _design_defaults(robot, args.case)
    doc = {**robot.info(), **defaults}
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
    print(f"case         {doc['case']}")
    if doc["payload"] is not None:
        p = doc["payload"]
        print(f"payload      {p['mass_nominal']:g} kg on {p['parent_joint']}, com {p['com']}")
    print("box          (what design uses without --box)")
    for b in doc["box"]:
        print(f"  {b['name']:<12} {b['kind']:<9} {b['nominal']:g} in [{b['low']:g}, {b['high']:g}]")
    for note in doc["notes"]:
        print(f"note         {note}")
    for w in doc["warnings"]:
        print(f"warning      {w}")
    return 0
