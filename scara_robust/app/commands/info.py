"""``scara-robust info``: joints, axes, masses and the SCARA verdict of a URDF."""

from __future__ import annotations

import argparse
import json

from ._common import load_robot_from_args

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    """Print the robot's description (``--json``: the machine-readable document)."""
    robot = load_robot_from_args(args, allow_mimic=True)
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
