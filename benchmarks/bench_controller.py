"""Per-call latency of the real-time controller (printed, never asserted).

Baseline in the same process: one bare ``pinocchio.rnea`` call on the same model (the floor of
any computed-torque controller). Target: median ``update`` <= 20 us on the 2-core machine.

    python benchmarks/bench_controller.py [design.json]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from scara_robust import load_controller
from scara_robust.app import pipeline
from scara_robust.cases import sr60 as paper
from scara_robust.io.design import save_design


def _design_path() -> Path:
    if len(sys.argv) > 1:
        return Path(sys.argv[1])
    folder = Path(tempfile.mkdtemp())
    result = pipeline.run_design(
        paper.sr60_robot(), paper.table1_box(), levels=2, n_validation=0, worst_case_starts=0
    )
    return save_design(result.to_design(folder), folder / "design.json")


def _median_us(fn, n: int = 20000) -> float:
    times = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        times[k] = time.perf_counter_ns() - t0
    return float(np.median(times)) / 1e3


def main() -> None:
    path = _design_path()
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(1000, 4))
    qds = rng.normal(size=(1000, 4))
    rs = rng.normal(size=(1000, 4))
    rows = []
    model = paper.sr60_robot().nominal_model
    data = model.createData()
    floor = _median_us(lambda k: pin.rnea(model, data, qs[k % 1000], qds[k % 1000], rs[k % 1000]))
    rows.append(("pinocchio.rnea alone (floor)", floor))
    for structure in (None, "prefilter", "two-dof"):
        ctrl = load_controller(path, structure=structure, dt=1e-3)
        ctrl.reset()
        med = _median_us(lambda k, c=ctrl: c.update(qs[k % 1000], qds[k % 1000], rs[k % 1000]))
        order = 0 if ctrl.compensator is None else ctrl.compensator.Ad.shape[0]
        rows.append((f"update, {structure or 'no compensator'} (K order {order})", med))
    print(f"{'call':<44}{'median [us]':>12}{'x floor':>9}")
    for name, med in rows:
        print(f"{name:<44}{med:>12.2f}{med / floor:>9.1f}")
    print("target: median update <= 20 us")


if __name__ == "__main__":
    main()
