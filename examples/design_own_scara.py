"""Design a robust computed-torque controller for your own SCARA URDF.

Uses examples/compact_scara.urdf with its payload (compact_payload.json) and uncertainty box
(compact_box.toml); swap in your own files. Writes design.json and the simulation results.

    python examples/design_own_scara.py --out /tmp/compact [--levels 3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import scara_robust
from scara_robust.model.robot import Payload

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="compact_results")
    parser.add_argument("--levels", type=int, default=2)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    payload = Payload.from_dict(json.loads((HERE / "compact_payload.json").read_text()))
    robot = scara_robust.load_robot(HERE / "compact_scara.urdf", payload=payload)
    print(f"{robot.name}: {robot.scara.reason}")
    box = scara_robust.load_box_file(HERE / "compact_box.toml", robot.joint_names)

    settings = scara_robust.DesignSettings(levels=args.levels, n_validation=100)
    design = scara_robust.run_design(robot, box, settings)
    for note in design.notes:  # every default the run chose (case, gains, M)
        print(f"note {note}")
    for check in design.verifications:
        print(("ok   " if check.passed else "FAIL ") + check.detail)
    path = scara_robust.save_design(design.to_design(out), out / "design.json")
    print(f"design written to {path}")

    doc = scara_robust.simulate_design(path, out, progress=False)
    print(doc["table"])
    return 0 if design.passed else 1


if __name__ == "__main__":
    sys.exit(main())
