"""Run the robust controller in a 1 kHz loop, as you would on the robot.

The "robot" here is the SR 60 at a corner of the uncertainty box (2 kg payload, lowest friction),
advanced by ``scara_robust.controller.run_sampled_loop`` (torque held over each period, RK4). Prints the tracking error
against the reference model M r, with and without the compensator, and the controller's
per-call time.

    python examples/controller_loop_1khz.py results/design.json [--seconds 10]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy.signal import lsim

import scara_robust
from scara_robust.cases import sr60 as paper
from scara_robust.realtime.controller import run_sampled_loop


def run(ctrl, plant, seconds: float):
    """The sampled loop, and the median time of one ``update`` call [us]."""
    calls = []

    def timed_update(q, qd, r, _update=ctrl.update):
        t0 = time.perf_counter_ns()
        tau = _update(q, qd, r)
        calls.append(time.perf_counter_ns() - t0)
        return tau

    ctrl.update = timed_update
    _, log = run_sampled_loop(ctrl, plant, seconds)
    return log, float(np.median(calls)) / 1e3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design", help="design.json from 'scara-robust reproduce' or 'design'")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--dt", type=float, default=1e-3)
    args = parser.parse_args(argv)

    box = paper.table1_box()
    robot = paper.sr60_robot()
    plant = robot.plant(box, box.low)
    t = np.arange(round(args.seconds / args.dt) + 1) * args.dt
    r = np.sin(t)
    _, y_model, _ = lsim(([4.0], [1.0, 3.2, 4.0]), r, t)
    print(f"{'structure':<16}{'RMS error per joint (q - M r)':<44}{'median call':>12}")
    for structure in (None, "prefilter", "two-dof"):
        ctrl = scara_robust.load_controller(args.design, structure=structure, dt=args.dt)
        log, call_us = run(ctrl, plant, args.seconds)
        rms = np.sqrt(np.mean((log - y_model[:, None]) ** 2, axis=0))
        print(f"{structure or 'none':<16}{np.array2string(rms, precision=4):<44}{call_us:>9.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
