"""Time to draw and save the figures of ``reproduce`` (printed, never asserted).

Target (issue 13): ``joints_without.png``, ``joints_with.png`` and ``cover.png`` in <= 0.6 s in
total. Timed as ``reproduce`` writes them: ``plot_joint_family`` twice and
``plot_cover_response`` one after the other ("sequential"), and with the cover drawn in a worker
thread while the joint figures are drawn ("overlapped", what ``reproduce`` does).
``robustness.png`` (``plot_robustness``, drawn last by ``reproduce``, on its critical path) is
timed apart.

Two baselines, read from git by ``_git_baseline.py`` and timed in the same process on the same
data, interleaved with the new code:

* the 0.1 figure code (commit ``da6d94c``, version 0.1.0: one ``LineCollection`` per panel,
  constrained layout, ``savefig`` defaults; it has no ``robustness.png``),
* the figure code before this round of work on it (commit ``d139851``: the ``render`` modules
  ``figures``, ``raster``, ``joint_plot``, ``cover_plot`` and ``robustness_plot``; the round
  before started from ``86afe2f``).

The median of ``--repeat`` runs is shown: wall clock, process CPU time (less sensitive to other
load on the machine), and the mean time spent in Python's garbage collector (a full
collection of every object the process holds, which the figures' objects trigger every few
figures; the figure functions pause the collector, see ``render.figures.write_figure``). The
strings the new and the previous code keep drawn (``render.figures.TEXT_CACHE_SIZE``) are
forgotten before each run of the figures, as in a fresh ``reproduce`` process.

The data have the reproduce shapes: 243 vertices x 1001 samples (20 s at the 0.02 s output
interval of ``SimulationSettings``) x 4 joints per family (``--samples 20001`` for a 1 kHz
record), a cover response of 243 members x 300 frequencies x 4 joints, and the robustness curves
over 300 frequencies with six μ curves (the fifth panel). They are synthetic (smooth responses
of second-order loops with spread parameters), so that the benchmark takes seconds, not a
reproduce run.

Run: ``python benchmarks/bench_figures.py [--repeat 5] [--samples 1001] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from scara_robust.cover import CoverResponse
from scara_robust.render.cover_plot import plot_cover_response
from scara_robust.render.figures import clear_text_cache
from scara_robust.render.joint_plot import plot_joint_family
from scara_robust.render.robustness_plot import RobustnessData, plot_robustness
from scara_robust.sim.core import SimulationResult
from scara_robust.synthesis.margins import DiskMargin, FamilyMargins, LoopMargins

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _git_baseline import load_baseline

#: Version 0.1.0: its figure code is the first baseline.
V01_COMMIT = "da6d94c"
#: The last commit before this round of work on the figures: the second baseline.
PREVIOUS_COMMIT = "d139851"
with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # 0.1 imports scara_robust.cover.core
    v01 = load_baseline(
        V01_COMMIT,
        {
            "scara_robust.render.joint_plot": "joint_plot",
            "scara_robust.render.cover_plot": "cover_plot",
        },
        "_figures_v01",
    )
previous = load_baseline(
    PREVIOUS_COMMIT,
    {
        "scara_robust.render.figures": "figures",
        "scara_robust.render.raster": "raster",
        "scara_robust.render.joint_plot": "joint_plot",
        "scara_robust.render.cover_plot": "cover_plot",
        "scara_robust.render.robustness_plot": "robustness_plot",
    },
    "_figures_previous",
)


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


def _disk_margin(point: str, w: np.ndarray, peak: float) -> DiskMargin:
    """A disk margin whose ``1/μ`` dips to ``1/peak`` near 10 rad/s, 4 channels."""
    mu = 0.5 + (peak - 0.5) / (1.0 + np.log10(w / 10.0) ** 2)
    lat = mu[:, None] * np.array([0.7, 0.8, 0.9, 0.6])
    return DiskMargin(
        point=point,
        loop_at_a_time=1.0 / lat.max(axis=0),
        loop_at_a_time_omega=np.full(4, 10.0),
        multiloop_lower=1.0 / peak,
        multiloop_upper=1.0 / peak,
        multiloop_omega=10.0,
        destabilizing_gains=np.full(4, 1.0 / peak, dtype=complex),
        destabilizing_residual=0.0,
        omega=w,
        mu_upper=mu,
        loop_at_a_time_curves=lat,
    )


def synthetic_robustness() -> tuple[RobustnessData, list[tuple[str, Any, Any, Any]]]:
    """Loop curves of a 4-joint loop with 10 rad/s bandwidth and six μ curves (three
    structures, two joint groups: what ``reproduce`` draws)."""
    w = np.geomspace(1e-3, 1e3, 300)
    s = 1j * w
    rows = np.stack([np.abs(s / (s + 10.0)), np.abs(s / (s + 7.0))])
    comp = np.abs(10.0 / (s + 10.0))
    margins = [
        LoopMargins(
            torque=_disk_margin("torque", w, peak),
            measurement=_disk_margin("measurement", w, 0.9 * peak),
            delay_margin_s=0.05,
            delay_margin_omega=10.0,
            delay_per_channel_s=np.full(4, 0.05),
            max_real_pole=-1.0,
        )
        for peak in (1.2, 1.5)
    ]
    data = RobustnessData(
        omega=w,
        S=rows,
        T=np.stack([comp, 1.1 * comp]),
        KS=10.0 * rows,
        E=0.1 * rows,
        inv_We=np.tile(np.abs((s + 1.0) / (s + 0.01))[:, None], (1, 4)),
        inv_W=np.tile(np.abs((s + 100.0) / (s + 1.0))[:, None], (1, 4)),
        inv_Wu=np.full((w.size, 4), 100.0),
        margins=FamilyMargins(
            nominal=margins[0],
            worst=margins[1],
            worst_index=7,
            worst_params=np.zeros(5),
            loop_at_a_time_min={"torque": np.ones(4), "measurement": np.ones(4)},
            bracketed=1,
            worst_proven=True,
        ),
        structure="two-dof",
    )
    mu_w = np.geomspace(1e-2, 1e3, 200)
    curves = [
        (f"{name} joint{k}", mu_w, 0.1 * (2 * i + k) + 0.2 / (1 + np.log10(mu_w / 10) ** 2), None)
        for i, name in enumerate(("computed torque", "prefilter", "two-dof"))
        for k in (1, 2)
    ]
    return data, curves


class _CollectorClock:
    """Seconds spent in Python's garbage collector (all generations), from ``gc.callbacks``."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._start = 0.0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.seconds += time.perf_counter() - self._start


COLLECTOR = _CollectorClock()

#: (wall, process CPU, garbage collection) seconds of one call.
Times = tuple[float, float, float]


def timed(fn: Callable[[], object]) -> Times:
    """Wall-clock, process CPU and garbage-collection seconds of ``fn()``."""
    w0, c0, g0 = time.perf_counter(), time.process_time(), COLLECTOR.seconds
    fn()
    return time.perf_counter() - w0, time.process_time() - c0, COLLECTOR.seconds - g0


def median(runs: list[Times]) -> Times:
    """Median wall and CPU seconds of ``runs``, and their mean garbage-collection seconds (a
    full collection comes every few figures: the median would not show it)."""
    wall, cpu = (statistics.median(r[i] for r in runs) for i in range(2))
    return wall, cpu, statistics.fmean(r[2] for r in runs)


def _jobs(folder: Path, samples: int) -> dict[str, dict[str, Callable[[], object]]]:
    """Per code version (new, previous, 0.1), figure name -> the call that writes it."""
    without = synthetic_family("without", 0.4, 0, samples)
    with_ = synthetic_family("two-dof", 0.05, 1, samples)
    ym, cover = without.r, synthetic_cover()
    robustness, mu = synthetic_robustness()
    titles = {"without": "without compensator", "with": "with the two-dof compensator"}
    jobs: dict[str, dict[str, Callable[[], object]]] = {}
    for version, (joint, cover_plot, robust) in {
        "new": (plot_joint_family, plot_cover_response, plot_robustness),
        "previous": (
            previous.joint_plot.plot_joint_family,
            previous.cover_plot.plot_cover_response,
            previous.robustness_plot.plot_robustness,
        ),
        "0.1": (v01.joint_plot.plot_joint_family, v01.cover_plot.plot_cover_response, None),
    }.items():
        tag = version.replace(".", "")
        jobs[version] = {
            "joints_without.png": lambda j=joint, t=tag: j(
                without, ym, folder / f"{t}_joints_without.png", title=titles["without"]
            ),
            "joints_with.png": lambda j=joint, t=tag: j(
                with_, ym, folder / f"{t}_joints_with.png", title=titles["with"]
            ),
            "cover.png": lambda c=cover_plot, t=tag: c(cover, folder / f"{t}_cover.png"),
        }
        if robust is not None:
            jobs[version]["robustness.png"] = lambda r=robust, t=tag: r(
                robustness, folder / f"{t}_robustness.png", mu_curves=mu
            )
    return jobs


THREE = ("joints_without.png", "joints_with.png", "cover.png")


def _overlapped(jobs: dict[str, Callable[[], object]]) -> None:
    """The three figures as ``reproduce`` draws them: the cover in a worker thread."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        done = pool.submit(jobs["cover.png"])
        jobs["joints_without.png"]()
        jobs["joints_with.png"]()
        done.result()


def _report(runs: dict[str, list[dict[str, Times]]], header: str) -> None:
    """Per figure and version the median wall/CPU/GC time, the totals and the verdict."""
    print(header)
    print(f"  {'':20s}" + "".join(f"{v:>22s}" for v in runs) + "   (wall / CPU / GC [s])")
    for name in (*THREE, "robustness.png", "three, sequential", "three, overlapped"):
        cells = []
        for version in runs:
            got = [r[name] for r in runs[version] if name in r]
            wall, cpu, collect = median(got) if got else (0.0, 0.0, 0.0)
            cells.append(f"{wall:6.3f} /{cpu:6.3f} /{collect:6.3f}" if got else f"{'-':>20s}")
        print(f"  {name:20s}" + "".join(f"{c:>22s}" for c in cells))
    new = {k: median([r[k] for r in runs["new"]]) for k in runs["new"][0]}
    best = min(new["three, sequential"][0], new["three, overlapped"][0])
    verdict = "ok" if best <= 0.6 else "OVER TARGET"
    print(f"three PNGs, new: {best:.3f} s wall (target 0.6 s) [{verdict}]")
    for version in list(runs)[1:]:
        old = {k: median([r[k] for r in runs[version]]) for k in runs[version][0]}
        seq, now = old["three, sequential"], new["three, sequential"]
        extra = ""
        if "robustness.png" in old:
            ratio = old["robustness.png"][0] / new["robustness.png"][0]
            extra = f"; robustness.png {ratio:4.1f}x wall"
        print(
            f"speed-up against {version:8s}: three, sequential {seq[0] / now[0]:4.1f}x wall "
            f"{seq[1] / now[1]:4.1f}x CPU{extra}"
        )


def _forget_text() -> None:
    """Forget the strings kept drawn by the new and the previous figure code."""
    clear_text_cache()
    previous.figures.clear_text_cache()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs of each (median is shown)")
    parser.add_argument("--samples", type=int, default=1001, help="samples per trajectory")
    parser.add_argument("--keep", type=Path, default=None, help="write the PNGs into this folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        jobs = _jobs(folder, args.samples)
        for figures in jobs.values():  # warm-up: fonts, caches
            for job in figures.values():
                job()
        runs: dict[str, list[dict[str, Times]]] = {v: [] for v in jobs}
        for _ in range(max(1, args.repeat)):
            for version, figures in jobs.items():
                _forget_text()  # each run draws its strings anew, as a fresh process does
                run = {name: timed(job) for name, job in figures.items()}
                three = [run[name] for name in THREE]
                run["three, sequential"] = (
                    sum(t[0] for t in three),
                    sum(t[1] for t in three),
                    sum(t[2] for t in three),
                )
                _forget_text()
                run["three, overlapped"] = timed(lambda f=figures: _overlapped(f))
                runs[version].append(run)
    _report(
        runs,
        f"figures of reproduce (243 vertices x {args.samples} samples x 4 joints; cover "
        f"243 x 300; robustness 300 frequencies, 5 panels), median of {len(runs['new'])} runs",
    )


if __name__ == "__main__":
    main()
