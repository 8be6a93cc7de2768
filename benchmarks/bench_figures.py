"""Time to draw and save the three PNGs of ``reproduce`` (printed, never asserted).

Target (issue 13): ``joints_without.png``, ``joints_with.png`` and ``cover.png`` in <= 0.6 s in
total. Timed as ``reproduce`` writes them: ``plot_joint_family`` twice and
``plot_cover_response`` one after the other ("sequential"), and with the cover drawn in a worker
thread while the joint figures are drawn ("overlapped", what ``reproduce`` does). The baseline
is the 0.1 figure code (``_figures_baseline.py``: one ``LineCollection`` per panel, constrained
layout, ``savefig`` defaults), timed in the same process on the same data, interleaved with the
new code; the median of ``--repeat`` runs is shown, wall clock and process CPU time (the CPU
time is less sensitive to other load on the machine).

The data have the reproduce shapes: 243 vertices x 1001 samples (20 s at the 0.02 s output
interval of ``SimulationSettings``) x 4 joints per family (``--samples 20001`` for a 1 kHz
record), and a cover response of 243 members x 300 frequencies x 4 joints. They are synthetic
(smooth responses of second-order loops with spread parameters), so that the benchmark takes
seconds, not a reproduce run.

Run: ``python benchmarks/bench_figures.py [--repeat 3] [--samples 1001] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from scara_robust.cover import CoverResponse
from scara_robust.render.cover_plot import plot_cover_response
from scara_robust.render.joint_plot import plot_joint_family
from scara_robust.sim.core import SimulationResult

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _figures_baseline as baseline


def synthetic_family(
    structure: str, spread: float, seed: int, n_samples: int = 1001
) -> SimulationResult:
    """243 damped responses to ``sin t`` around ``M r``, ``(243, n_samples, 4)`` over 20 s."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, n_samples)
    n_vertices, n = 243, 4
    r = np.sin(t)[:, None] * np.ones(n)
    gain = rng.uniform(-spread, spread, (n_vertices, 1, n))
    rate = rng.uniform(0.2, 0.6, (n_vertices, 1, n))
    q = r[None] + gain * (np.sin(1.7 * t)[None, :, None] * np.exp(-rate * t[None, :, None]) + 0.3)
    params = rng.uniform(size=(n_vertices, 5))
    return SimulationResult(
        t=t,
        q=q,
        qd=q,
        y_r=q,
        r=r,
        params=params,
        param_names=("m4", "Fv1", "Fv2", "Fv3", "Fv4"),
        payload_mass=2.0 + 2.0 * params[:, 0],
        diverged=np.zeros(n_vertices, dtype=bool),
        diverged_at=np.full(n_vertices, np.nan),
        structure=structure,  # type: ignore[arg-type]
        method="exponential",  # type: ignore[arg-type]
        dt=1e-3,
        n_steps=t.size,
        n_evaluations=t.size,
        joint_names=("joint1", "joint2", "joint3", "joint4"),
        joint_types=("revolute", "revolute", "prismatic", "revolute"),
        urdf="",
    )


def synthetic_cover(seed: int = 1) -> CoverResponse:
    """|E| of 243 members over 300 frequencies: high-pass relative errors of spread size."""
    rng = np.random.default_rng(seed)
    w = np.geomspace(1e-3, 1e3, 300)
    size = rng.uniform(0.01, 1.0, (243, 1, 4))
    corner = rng.uniform(0.3, 3.0, (243, 1, 4))
    s = 1j * w[None, :, None]
    err = np.abs(size * s / (s + corner))
    bound = err.max(axis=0) * 1.3
    return CoverResponse(
        omega=w,
        error_diag=err,
        error_row=err * 1.05,
        bound=bound,
        optimum_omega=w[::10],
        optimum=bound[::10] / 1.2,
        paper=bound * 2.0,
        max_ratio=err.max(axis=(0, 2)) / bound.max(axis=1),
    )


def timed(fn: Callable[[], object]) -> tuple[float, float]:
    """Wall-clock and process CPU seconds of ``fn()``."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def median(runs: list[tuple[float, float]]) -> tuple[float, float]:
    """Median wall and CPU seconds of ``runs``."""
    return statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each (median is shown)")
    parser.add_argument("--samples", type=int, default=1001, help="samples per trajectory")
    parser.add_argument("--keep", type=Path, default=None, help="write the PNGs into this folder")
    args = parser.parse_args()
    without = synthetic_family("without", 0.4, 0, args.samples)
    with_ = synthetic_family("two-dof", 0.05, 1, args.samples)
    ym = without.r
    cover = synthetic_cover()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        jobs: dict[str, Callable[[], object]] = {
            "joints_without.png": lambda: plot_joint_family(
                without, ym, folder / "joints_without.png", title="without compensator"
            ),
            "joints_with.png": lambda: plot_joint_family(
                with_, ym, folder / "joints_with.png", title="with the two-dof compensator"
            ),
            "cover.png": lambda: plot_cover_response(cover, folder / "cover.png"),
        }

        def sequential() -> dict[str, tuple[float, float]]:
            return {name: timed(job) for name, job in jobs.items()}

        def overlapped() -> None:
            with ThreadPoolExecutor(max_workers=1) as pool:
                done = pool.submit(jobs["cover.png"])
                jobs["joints_without.png"]()
                jobs["joints_with.png"]()
                done.result()

        def old() -> None:
            baseline.joint_family_png(without, ym, folder / "old_joints_without.png", "without")
            baseline.joint_family_png(with_, ym, folder / "old_joints_with.png", "with")
            baseline.cover_png(cover, folder / "old_cover.png")

        sequential()  # warm-up: fonts, caches
        runs_old, runs_seq, runs_ovl, parts = [], [], [], []
        for _ in range(max(1, args.repeat)):
            runs_old.append(timed(old))
            w0, c0 = time.perf_counter(), time.process_time()
            parts.append(sequential())
            runs_seq.append((time.perf_counter() - w0, time.process_time() - c0))
            runs_ovl.append(timed(overlapped))
    print(
        f"three PNGs of reproduce (243 vertices x {args.samples} samples x 4 joints; "
        f"cover 243 x 300), median of {len(runs_seq)} runs"
    )
    for name in parts[0]:
        wall, cpu = median([p[name] for p in parts])
        print(f"  {name:20s} {wall:6.3f} s wall  {cpu:6.3f} s CPU")
    seq, ovl, base = median(runs_seq), median(runs_ovl), median(runs_old)
    verdict = "ok" if min(seq[0], ovl[0]) <= 0.6 else "OVER TARGET"
    print(f"new, sequential       {seq[0]:6.3f} s wall  {seq[1]:6.3f} s CPU")
    print(f"new, overlapped       {ovl[0]:6.3f} s wall  {ovl[1]:6.3f} s CPU  [{verdict}]")
    print(f"baseline 0.1 (total)  {base[0]:6.3f} s wall  {base[1]:6.3f} s CPU")
    print(
        f"speed-up (sequential) {base[0] / seq[0]:6.1f}x wall  {base[1] / seq[1]:6.1f}x CPU; "
        f"overlapped {base[0] / ovl[0]:.1f}x wall"
    )


if __name__ == "__main__":
    main()
