"""Run the robust controller in a 1 kHz loop, as you would on the robot.

The "robot" here is the SR 60 at a corner of the uncertainty box (2 kg payload, lowest friction),
integrated with RK4 between samples, torque held over each period. Prints the tracking error
against the reference model M r, with and without the compensator, and the controller's
per-call time.

    python examples/controller_loop_1khz.py results/design.json [--seconds 10]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pinocchio as pin
from scipy.signal import lsim

import scara_robust
from scara_robust import paper


def run(ctrl, plant, seconds: float, dt: float):
    model, data, F = plant.model, plant.model.createData(), plant.friction
    n = model.nv
    q, qd = np.array(paper.SIM_X0[:n]), np.array(paper.SIM_X0[n:])
    steps = round(seconds / dt)
    log = np.zeros((steps + 1, n))
    log[0] = q
    call = np.zeros(steps)

    def f(q_, qd_, tau):
        return qd_, pin.aba(model, data, q_, qd_, tau - F * qd_)

    ctrl.reset()
    for k in range(steps):
        r = np.full(n, np.sin(k * dt))
        t0 = time.perf_counter_ns()
        tau = ctrl.update(q, qd, r).copy()
        call[k] = time.perf_counter_ns() - t0
        k1 = f(q, qd, tau)
        k2 = f(q + dt / 2 * k1[0], qd + dt / 2 * k1[1], tau)
        k3 = f(q + dt / 2 * k2[0], qd + dt / 2 * k2[1], tau)
        k4 = f(q + dt * k3[0], qd + dt * k3[1], tau)
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        log[k + 1] = q
    return log, np.median(call) / 1e3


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
        log, call_us = run(ctrl, plant, args.seconds, args.dt)
        rms = np.sqrt(np.mean((log - y_model[:, None]) ** 2, axis=0))
        print(f"{structure or 'none':<16}{np.array2string(rms, precision=4):<44}{call_us:>9.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
