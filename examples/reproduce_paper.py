"""Reproduce the ISMCR 2018 paper on the bundled Bosch Turboscara SR 60.

Writes summary.json, design.json, trajectories.npz, the paper's figures 3 and 4
(joints_without.png, joints_with.png), cover.png and animation.html into --out.

    python examples/reproduce_paper.py --out results            # the paper: 243 vertices
    python examples/reproduce_paper.py --out /tmp/quick --quick  # 32 corners, no animation
"""

from __future__ import annotations

import argparse
import sys

import scara_robust


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results")
    parser.add_argument("--quick", action="store_true", help="2-level grid, no animation")
    args = parser.parse_args(argv)
    doc = scara_robust.reproduce(
        args.out,
        levels=2 if args.quick else 3,
        animation=not args.quick,
        progress=False,
    )
    return 0 if doc["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
