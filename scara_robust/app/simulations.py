"""The paper's section-3 experiment: every grid vertex simulated without and with each K.

:func:`run_simulations` simulates a fresh :class:`~.pipeline.DesignResult`;
:func:`simulate_design` does the same from a saved ``design.json`` and writes
``trajectories.npz``, the paper's figures 3 and 4 and ``simulation.json``.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import sim as simulate
from ..cases import sr60 as paper
from ..io.design import SUMMARY_SCHEMA, load_design
from ..io.files import save_json
from ..io.trajectories import (
    TrajectoryFormat,
    TrajectoryStream,
    TrajectoryWriter,
    save_trajectories,
)
from ..lti import linearize
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from ..model.uncertainty import UncertaintyBox
from ..parallel import ParallelSettings
from ..realtime.controller import robot_from_design
from ..render.joint_plot import plot_joint_family
from .pipeline import DesignResult
from .staging import check_outputs, staged_output

__all__ = [
    "SIMULATION_FILES",
    "SimulationFileTimings",
    "run_simulations",
    "simulate_design",
    "write_simulation_files",
]


#: Grids larger than this are streamed: each chunk of vertices goes to ``trajectories.npz``
#: and into the metrics, then is dropped (memory bounded by the chunk size); the figures show
#: an evenly spaced subset of at most :data:`FIGURE_VERTICES` vertices.
STREAM_VERTICES = 4096
#: Vertices drawn in the figures of a streamed grid.
FIGURE_VERTICES = 729

#: The files :func:`simulate_design` writes.
SIMULATION_FILES = ("trajectories.npz", "joints_without.png", "joints_with.png", "simulation.json")


def run_simulations(
    design: DesignResult,
    *,
    params: NDArray[np.float64] | None = None,
    horizon: float = paper.SIM_HORIZON_S,
    x0: Sequence[float] = paper.SIM_X0,
    executor: Any = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Section 3's experiment: every vertex without and with each compensator.

    Parameters
    ----------
    design
        The design run (its grid and compensators).
    params
        ``(V, P)`` parameter vectors to simulate instead of the design's grid vertices.
    horizon
        Simulated time [s].
    x0
        Initial state ``[q; qd]``.
    executor
        A ``concurrent.futures``-like executor (or a ``dask.distributed`` client).
    progress
        Show tqdm bars.

    Returns
    -------
    dict
        ``{"without": SimulationResult, "<structure>": SimulationResult, ...}``.
    """
    P = design.family.params[: len(design.family) // max(1, _n_operating_points(design.family))]
    P = P if params is None else np.asarray(params, dtype=float)
    controllers = {s: res.K for s, res in design.synthesis.items()}
    return _simulate_all(
        design.robot,
        design.box,
        P,
        design.gains,
        controllers,
        horizon=horizon,
        x0=x0,
        executor=executor,
        progress=progress,
    )


def _n_operating_points(family: linearize.Family) -> int:
    """Number of operating points the family was linearized at."""
    return len({tuple(q) for q in family.q0.tolist()})


def _simulate_all(
    robot: Robot,
    box: UncertaintyBox,
    params: NDArray[np.float64],
    gains: TrackingGains,
    controllers: Mapping[str, Any],
    *,
    horizon: float = paper.SIM_HORIZON_S,
    x0: Sequence[float] = paper.SIM_X0,
    executor: Any = None,
    progress: bool = False,
    parallel: ParallelSettings | None = None,
    memory_limit: int | None = None,
) -> dict[str, Any]:
    """Simulate ``params`` without compensator and with each of ``controllers`` (by structure),
    all families in one batch (:func:`~scara_robust.sim.runner.simulate_families`)."""
    settings = simulate.SimulationSettings(
        horizon=horizon,
        x0=tuple(x0),
        progress=progress,
        memory_limit=memory_limit or simulate.DEFAULT_MEMORY_LIMIT,
        store=("q",),  # what the files, figures and metrics use
    )
    par = parallel or ParallelSettings(executor=executor)
    families: dict[str, Any] = {"without": None, **controllers}
    return dict(
        simulate.simulate_families(
            robot, box, params, families, gains=gains, settings=settings, parallel=par
        )
    )


@dataclass(frozen=True)
class SimulationFileTimings:
    """Seconds spent writing the simulation's files.

    Attributes
    ----------
    trajectories
        ``trajectories.npz`` [s].
    figures
        ``joints_without.png`` and ``joints_with.png`` [s].
    """

    trajectories: float
    figures: float


def write_simulation_files(
    stage: Path,
    sims: Mapping[str, Any],
    r: NDArray[np.float64],
    y_model: NDArray[np.float64],
    *,
    figure_suffix: str = "",
    fmt: TrajectoryFormat | None = None,
) -> SimulationFileTimings:
    """Write ``trajectories.npz`` and the figures 3 and 4 (``joints_without/with.png``) into
    ``stage``.

    Parameters
    ----------
    stage
        Output (staging) folder.
    sims
        ``run_simulations`` output.
    r, y_model
        ``(T, n)`` reference and reference-model response.
    figure_suffix
        Appended to the figure titles; ``{}`` is replaced by the paper's figure number.
    fmt
        How ``trajectories.npz`` stores the trajectories (default the compact
        :class:`~scara_robust.io.trajectories.TrajectoryFormat`; the figures use the full-rate
        results either way).
    """
    t0 = time.perf_counter()
    save_trajectories(
        stage / "trajectories.npz",
        without=sims["without"],
        with_={k: v for k, v in sims.items() if k != "without"},
        r=r,
        y_model=y_model,
        fmt=fmt or TrajectoryFormat(),
    )
    t1 = time.perf_counter()
    _draw(stage, sims, y_model, figure_suffix)
    return SimulationFileTimings(trajectories=t1 - t0, figures=time.perf_counter() - t1)


def simulate_design(
    design_path: str | Path,
    out_dir: str | Path,
    *,
    levels: int | Sequence[int] | None = None,
    progress: bool = True,
    parallel: ParallelSettings | None = None,
    fmt: TrajectoryFormat | None = None,
    memory_limit: int | None = None,
) -> dict[str, Any]:
    """Simulate every grid vertex of a saved design without and with each stored compensator.

    Writes ``trajectories.npz``, ``joints_without.png``, ``joints_with.png`` and
    ``simulation.json`` into ``out_dir`` (atomically, all or nothing) and returns the simulation
    summary with a plain-text ``table``. ``parallel`` says where the chunks run (a Dask
    scheduler, ``local:N``, a chunk size); ``fmt`` how ``trajectories.npz`` stores them;
    ``memory_limit`` [bytes] the largest trajectories held in memory (default
    :data:`~scara_robust.sim.settings.DEFAULT_MEMORY_LIMIT`).
    """
    path = Path(design_path)
    d = load_design(path)
    outputs = [Path(out_dir) / f for f in SIMULATION_FILES]
    check_outputs(outputs, [path, d.robot.resolve(path.parent)])
    robot = robot_from_design(d, path)
    gains = TrackingGains(np.array(d.lambda0), np.array(d.lambda1))
    grid_levels = d.levels if levels is None else levels
    P = d.box.grid(grid_levels)
    controllers = {s: c.statespace() for s, c in d.controllers.items()}
    M = d.tf("M") if "M" in d.weights else None
    if len(P) > STREAM_VERTICES:
        return _simulate_streamed(
            robot, d.box, P, gains, controllers, out_dir, M, (progress, parallel, fmt, memory_limit)
        )
    sims = _simulate_all(
        robot,
        d.box,
        P,
        gains,
        controllers,
        progress=progress,
        parallel=parallel,
        memory_limit=memory_limit,
    )
    r, y_model = simulate.reference_model_response(sims["without"].t, robot.n, M=M)
    metrics = {k: simulate.tracking_metrics(v, y_model) for k, v in sims.items()}
    doc = simulate.simulation_summary(metrics)
    doc["diverged"] = {k: int(np.count_nonzero(v.diverged)) for k, v in sims.items()}
    with staged_output(out_dir) as stage:
        write_simulation_files(stage, sims, r, y_model, fmt=fmt)
        save_json(stage / "simulation.json", {"schema": SUMMARY_SCHEMA, "simulation": doc})
    doc["table"] = simulate.format_table(metrics)
    return doc


def _simulate_streamed(
    robot: Robot,
    box: UncertaintyBox,
    P: NDArray[np.float64],
    gains: TrackingGains,
    controllers: Mapping[str, Any],
    out_dir: str | Path,
    M: Any,
    options: tuple[bool, ParallelSettings | None, TrajectoryFormat | None, int | None],
) -> dict[str, Any]:
    """:func:`simulate_design` for a large grid: chunks streamed to the file and the metrics."""
    progress, parallel, fmt, memory_limit = options
    settings = simulate.SimulationSettings(
        x0=tuple(paper.SIM_X0),
        progress=progress,
        memory_limit=memory_limit or simulate.DEFAULT_MEMORY_LIMIT,
        store=("q",),
    )
    t = simulate.output_times(settings.horizon, settings.output_dt)
    r, y_model = simulate.reference_model_response(t, robot.n, M=M)
    families: dict[str, Any] = {"without": None, **controllers}
    header = {
        "t": t,
        "params": P,
        "param_names": np.array(box.names, dtype=str),
        "r": r,
        "y_model": y_model,
        "payload_mass": simulate.payload_masses(robot, box, P),
        "urdf": np.array(str(robot.urdf_path)),
        "joint_names": np.array(robot.joint_names, dtype=str),
        "joint_types": np.array([j.type for j in robot.joints], dtype=str),
    }
    with staged_output(out_dir) as stage:
        with TrajectoryWriter(stage / "trajectories.npz", header, list(families), fmt) as w:
            stream = TrajectoryStream(w, y_model, keep_every=-(-len(P) // FIGURE_VERTICES))
            res = simulate.simulate_families(
                robot,
                box,
                P,
                families,
                gains=gains,
                settings=settings,
                parallel=parallel or ParallelSettings(),
                sink=stream,
            )
        types = tuple(j.type for j in robot.joints)
        metrics = stream.metrics(robot.joint_names, types)
        rows, kept = stream.subset()
        figures = {
            f: dataclasses.replace(
                res[f],
                q=kept[f],
                params=P[rows],
                payload_mass=header["payload_mass"][rows],
                diverged=np.isnan(kept[f]).any(axis=(1, 2)),
                diverged_at=np.full(rows.size, np.nan),
            )
            for f in families
        }
        _draw(stage, figures, y_model, f" ({rows.size} of {len(P)} vertices)")
        doc = simulate.simulation_summary(metrics)
        doc["diverged"] = {k: m.diverged for k, m in metrics.items()}
        save_json(stage / "simulation.json", {"schema": SUMMARY_SCHEMA, "simulation": doc})
    doc["table"] = simulate.format_table(metrics)
    return doc


def _draw(stage: Path, sims: Mapping[str, Any], y_model: NDArray[np.float64], note: str) -> None:
    """The figures 3 and 4 of ``sims`` into ``stage``; ``{}`` in ``note`` is the figure number."""
    plot_joint_family(
        sims["without"],
        y_model,
        stage / "joints_without.png",
        title=f"without compensator{note.format(3)}",
    )
    with_key = "two-dof" if "two-dof" in sims else next((k for k in sims if k != "without"), None)
    if with_key is not None:
        plot_joint_family(
            sims[with_key],
            y_model,
            stage / "joints_with.png",
            title=f"with the {with_key} compensator{note.format(4)}",
        )
