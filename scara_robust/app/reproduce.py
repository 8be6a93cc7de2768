"""The paper's case end to end: design, simulate and write every result file.

:func:`reproduce` runs :func:`~.pipeline.run_design` and :func:`~.simulations.run_simulations`
on the bundled SR 60 with Table 1 and writes ``summary.json``, ``design.json``,
``trajectories.npz``, the three figures and ``animation.html`` through one staging folder.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import sim as simulate
from ..cases import sr60 as paper
from ..io.design import save_design
from ..io.files import save_json
from ..model.robot import Robot
from ..parallel import ForkedCall, ParallelSettings
from ..render import animate, cover_plot
from .controller_fit import write_robustness_png
from .pipeline import STRUCTURES, LinearizedDesign, SynthesizedDesign, run_design
from .simulations import run_simulations, write_simulation_files
from .staging import check_outputs, staged_output
from .summary import (
    SummaryDocument,
    format_summary,
    simulation_checks,
    summary_document,
    verification_entries,
)

__all__ = ["REPRODUCE_FILES", "reproduce"]

#: The files :func:`reproduce` writes (``animation.html`` only with ``animation=True``).
REPRODUCE_FILES = (
    "summary.json",
    "design.json",
    "trajectories.npz",
    "joints_without.png",
    "joints_with.png",
    "cover.png",
    "robustness.png",
    "animation.html",
)


def reproduce(
    out_dir: str | Path = "results",
    *,
    levels: int = 3,
    structures: Sequence[str] = STRUCTURES,
    progress: bool = True,
    animation: bool = True,
    echo: Callable[[str], None] | None = print,
) -> SummaryDocument:
    """Run the paper's case end to end on the bundled SR 60 and write every result file.

    Files: ``summary.json``, ``design.json``, ``trajectories.npz``, ``joints_without.png``, ``robustness.png``,
    ``joints_with.png``, ``cover.png``, ``animation.html``. They are written into a staging
    folder and moved into ``out_dir`` only when everything succeeded.

    Parameters
    ----------
    out_dir
        Output folder (created if needed).
    levels
        Grid levels per parameter (3: the paper's 243 vertices).
    structures
        Compensator structures to design and simulate.
    progress
        Show tqdm bars.
    animation
        Write ``animation.html``.
    echo
        Where the plain-text summary goes (``None``: nowhere).

    Returns
    -------
    SummaryDocument
        The ``summary.json`` document (a ``dict``); ``doc["passed"]`` tells whether every
        verification passed.
    """
    t0 = time.perf_counter()
    names = [f for f in REPRODUCE_FILES if animation or f != "animation.html"]
    check_outputs([Path(out_dir) / f for f in names], [paper.sr60_urdf_path()])
    with staged_output(out_dir) as stage, _Early(stage, progress, animation) as early:
        design = run_design(
            paper.sr60_robot(),
            paper.table1_box(),
            levels=levels,
            structures=tuple(structures),
            progress=progress,
            alongside=early,
            after_linearization=early.linearized,
            after_late=lambda late: _robustness_png(late, stage / "robustness.png"),
        )
        save_design(design.to_design(Path(out_dir)), stage / "design.json")
        timings = {**design.timings, **early.timings}
        timings["figures"] += timings.pop("after_late", 0.0)
        timings["total"] = time.perf_counter() - t0
        doc = summary_document(design, early.sims, early.metrics, timings)
        sim_checks = simulation_checks(design.synthesis.keys(), doc.get("simulation", {}))
        doc["verifications"] += verification_entries(sim_checks)
        doc["passed"] = design.passed and all(c.passed for c in sim_checks)
        save_json(stage / "summary.json", doc)
    if echo is not None:
        echo(format_summary(doc))
    return doc


def _robustness_png(late: Any, path: Path) -> None:
    """``robustness.png``, drawn where the late stages ran (beside this process's files)."""
    write_robustness_png(late, path)


class _Early:
    """What ``reproduce`` does beside the design.

    Right after the linearization (:meth:`linearized`) a forked child simulates computed torque
    alone, which needs no compensator, while this process fits the cover and synthesizes.
    Then, while the design's robustness and controller stages run (in a forked child, see
    :func:`~.pipeline.run_design`), this process simulates every vertex with each compensator,
    and writes ``trajectories.npz``, the joint figures, ``cover.png`` (in a worker thread: its
    frequency responses are numpy work that releases the GIL, and each thread draws its own
    Agg figure) and the animation into the staging folder. Every vertex is simulated on its
    own: splitting the families between two processes changes the results by rounding only
    (1e-11 relative in ``summary.json``, measured).

    The animation is built from the results in memory, not from the file just written. A
    context manager: leaving it kills a child nobody waited for.
    """

    def __init__(self, stage: Path, progress: bool, animation: bool) -> None:
        self.stage, self.progress, self.animation = stage, progress, animation
        self.sims: dict[str, Any] = {}
        self.metrics: dict[str, Any] = {}
        self.timings: dict[str, float] = {}
        self._without: ForkedCall | None = None

    def linearized(self, lin: LinearizedDesign) -> None:
        """Start simulating computed torque alone in a forked child (no progress bar there).

        One OpenMP thread in the child: GNU libgomp hangs in a forked child's first parallel
        region of more threads when the parent has run one (seen when ``reproduce`` runs twice
        in one process); one thread never starts a team.
        """
        alone = ParallelSettings(num_threads=1)
        self._without = ForkedCall(lambda: _simulate_alone(lin, alone))

    def __call__(self, draft: SynthesizedDesign) -> None:
        if self._without is None:  # not started after the linearization: here, first
            self._without = ForkedCall(lambda: _simulate_alone(draft, None), inline=True)
        t0 = time.perf_counter()
        sims = run_simulations(draft, families=tuple(draft.synthesis), progress=self.progress)
        alone, child_s = self._without.result()
        self.sims = {**alone, **sims}
        t1 = time.perf_counter()
        r, y_model = simulate.reference_model_response(self.sims["without"].t, draft.robot.n)
        self.metrics = {k: simulate.tracking_metrics(v, y_model) for k, v in self.sims.items()}
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="cover-png") as pool:
            cover = pool.submit(_write_cover, self.stage / "cover.png", draft)
            files = write_simulation_files(
                self.stage, self.sims, r, y_model, figure_suffix=" (paper's figure {})"
            )
            t2 = time.perf_counter()
            cover.result()
        self.timings = {
            "simulation": t1 - t0 + child_s,
            "trajectories": files.trajectories,
            "figures": files.figures + time.perf_counter() - t2,
        }
        if self.animation:
            self.timings["animation"] = _write_animation(
                self.stage / "animation.html", draft.robot, self.sims, y_model
            )

    def __enter__(self) -> _Early:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._without is not None:
            self._without.close()


def _simulate_alone(
    lin: LinearizedDesign, parallel: ParallelSettings | None
) -> tuple[dict[str, Any], float]:
    """Every vertex with computed torque alone, and the seconds it took."""
    t0 = time.perf_counter()
    sims = run_simulations(lin, families=("without",), parallel=parallel)
    return sims, time.perf_counter() - t0


def _write_animation(
    path: Path, robot: Robot, sims: Mapping[str, Any], y_model: NDArray[np.float64]
) -> float:
    """``animation.html`` of the simulated families; seconds."""
    t0 = time.perf_counter()
    with_ = {k: v for k, v in sims.items() if k != "without"}
    animate.animate_results(robot, sims["without"], with_, y_model=y_model).save(path)
    return time.perf_counter() - t0


def _write_cover(path: Path, design: SynthesizedDesign) -> Path:
    """``cover.png`` of the design's cover on its family, with the paper's weights."""
    return cover_plot.plot_cover(
        design.cover,
        design.family.G0,
        design.family.systems,
        path,
        reference_w1=paper.PAPER_W1,
        reference_w2=paper.PAPER_W2,
    )
