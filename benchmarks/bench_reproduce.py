"""``scara-robust reproduce`` end to end, process start to exit (printed, never asserted).

Target (issue 13): <= 6 s wall on the 2-core machine with the defaults (243 vertices, both
structures, the animation). The command runs as a user runs it, in a fresh process, ``--repeat``
times; each stage's seconds come from the run's ``summary.json``. In the same run, interleaved,
two baselines are timed: ``python -c pass`` (the interpreter) and the import of the numerical
stack the command needs (Pinocchio, python-control, matplotlib, meshcat), so that a slower
machine or a loaded one shows in the baselines too. The stage budgets of the issue are printed
beside the measured stages.

    python benchmarks/bench_reproduce.py [--repeat 3] [--levels 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from bench_startup import wall_s

#: Stage budgets of the performance issue [s] (None: no budget of its own).
BUDGETS = {
    "linearize": None,
    "cover": 1.0,
    "synthesis:prefilter": None,
    "synthesis:two-dof": None,
    "robustness": 2.0,
    "simulation": 1.5,
    "trajectories": None,
    "figures": 0.6,
    "animation": None,
}

BASELINES = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "import the numerical stack": [
        sys.executable,
        "-c",
        "import pinocchio, control, slycot, matplotlib.figure, meshcat, scipy.signal",
    ],
}


def _reproduce(levels: int) -> tuple[float, dict[str, float]]:
    with tempfile.TemporaryDirectory() as folder:
        cmd = [sys.executable, "-m", "scara_robust", "reproduce", "--quiet", "--out", folder]
        wall = wall_s([*cmd, "--levels", str(levels)])
        timing = json.loads((Path(folder) / "summary.json").read_text())["timing_s"]
    return wall, timing


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each (default 3)")
    parser.add_argument("--levels", type=int, default=3, help="grid levels (default 3: 243)")
    args = parser.parse_args(argv)
    walls: list[float] = []
    stages: dict[str, list[float]] = {}
    base: dict[str, list[float]] = {name: [] for name in BASELINES}
    for _ in range(args.repeat):
        for name, cmd in BASELINES.items():
            base[name].append(wall_s(cmd))
        wall, timing = _reproduce(args.levels)
        walls.append(wall)
        for k, v in timing.items():
            stages.setdefault(k, []).append(v)
    med = {k: statistics.median(v) for k, v in stages.items()}
    wall = statistics.median(walls)
    print(f"reproduce --levels {args.levels}, median of {args.repeat} runs")
    print(f"{'stage':<24}{'seconds':>10}{'budget':>10}")
    for k, v in med.items():
        if k == "total":
            continue
        budget = BUDGETS.get(k)
        print(f"{k:<24}{v:>10.2f}{'' if budget is None else f'{budget:.1f}':>10}")
    inside = med.get("total", float("nan"))
    stage_sum = sum(v for k, v in med.items() if k != "total")
    print(f"{'sum of the stages':<24}{stage_sum:>10.2f}")
    print(f"{'inside reproduce()':<24}{inside:>10.2f}")
    print(f"{'start-up and exit':<24}{wall - inside:>10.2f}")
    print(f"{'wall, process':<24}{wall:>10.2f}{6.0:>10.1f}")
    print(
        "stages overlap in two processes (their sum exceeds the time inside reproduce); the "
        "simulation's seconds are both processes' (computed torque alone in a forked child), "
        "its budget the stand-alone stage's (bench_simulate.py)"
    )
    for name, ts in base.items():
        b = statistics.median(ts)
        print(f"baseline {name:<30}{b:>8.2f} s   reproduce = {wall / b:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
