"""The grid runner: validate, choose the step, check it, run the chunks, assemble the results.

:func:`simulate_families` simulates several families (computed torque alone and with each
compensator) on the same vertices in one batch, so that they share every Pinocchio call;
:func:`simulate_grid` is the one-family form. Chunks of vertices can run on an executor
(:mod:`scara_robust.parallel`) with results bit-identical to the in-process run, and can be
streamed to a sink instead of being kept in memory.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeAlias

import control
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from ..errors import DivergenceError, ParameterError, SimulationError
from ..lti.linearize import closed_loop_jacobians
from ..model.ctc import TrackingGains
from ..model.robot import Robot
from ..model.structure import FAMILIES, Compensator, coerce_compensator
from ..model.uncertainty import UncertaintyBox
from ..parallel import (
    ForkExecutor,
    ParallelSettings,
    chunk_slices,
    limit_blas_threads,
    open_executor,
    run_chunks,
    worker_count,
)
from .batch import ROW_BLOCK, BatchSpec, ClosedLoopBatch, fingerprint, vertex_frictions
from .exponential import linear_part
from .integrator import ChunkOutput, integrate
from .reference import Reference, sample_reference
from .results import FamilyResults, SimulationResult
from .schedule import Schedule, build_schedule, startup_level_count
from .settings import SimulationSettings, split_keywords

__all__ = [
    "ChunkSink",
    "compensators",
    "estimate_memory",
    "payload_masses",
    "simulate_families",
    "simulate_grid",
]

FloatArray = NDArray[np.float64]

#: RK4's stability interval on the negative real axis, |h lambda| < 2.785.
_RK4_STABILITY = 2.785

#: ``sink(vertices, signals, diverged_at, nominal)`` receives each chunk in vertex order when
#: streaming (the arrays are not kept): ``vertices`` the slice of the ``params`` rows,
#: ``signals[family][signal]`` ``(v, T, n)``, ``diverged_at[family]`` ``(v,)`` [s] and
#: ``nominal[family]`` ``(T, n)``, the nominal parameter vector's ``q`` (the same every call).
ChunkSink = Callable[
    [slice, dict[str, dict[str, FloatArray]], dict[str, FloatArray], dict[str, FloatArray]], None
]

#: Vertices per chunk when streaming in this process without a chunk size.
STREAM_CHUNK = 512

AnyK: TypeAlias = control.StateSpace | control.TransferFunction | None


def compensators(n: int, controllers: Mapping[str, AnyK]) -> tuple[Compensator, ...]:
    """Split each ``{family: K}`` (``None`` for ``"without"``) into a :class:`Compensator`."""
    out = []
    for name, K in controllers.items():
        try:
            out.append(coerce_compensator(K, n, name if name in FAMILIES else None))
        except ParameterError as exc:
            raise SimulationError(str(exc)) from exc
    return tuple(out)


@dataclass(frozen=True, eq=False)
class _Plan:
    """Validated inputs and what the step choice needs."""

    robot: Robot
    box: UncertaintyBox
    names: tuple[str, ...]
    comps: tuple[Compensator, ...]
    gains: TrackingGains
    P: FloatArray  # (V, P) as given
    x0: FloatArray
    P_run: FloatArray  # the nominal vector, then P
    modulus: FloatArray
    real: FloatArray
    omega: float
    rho: float


def _validate(
    robot: Robot, box: UncertaintyBox, params: ArrayLike, sim: SimulationSettings
) -> tuple[FloatArray, FloatArray]:
    n = robot.n
    robot.check_box(box)
    P = np.atleast_2d(np.asarray(params, dtype=float))
    if P.ndim != 2 or P.shape[1] != len(box) or P.shape[0] == 0:
        raise SimulationError(
            f"params must have shape (V, {len(box)}) with V >= 1 for parameters {box.names}, "
            f"got {np.shape(params)}."
        )
    for p in P:
        box.validate_vector(p)
    x0 = np.zeros(2 * n) if sim.x0 is None else np.asarray(sim.x0, dtype=float)
    if x0.shape != (2 * n,):
        raise SimulationError(
            f"initial state x0 has {x0.size} entries; it must be [q(0); qd(0)] with 2 n = "
            f"{2 * n} entries for this robot."
        )
    return P, x0


def _robot_loop_poles(
    robot: Robot, box: UncertaintyBox, params: FloatArray, gains: TrackingGains
) -> tuple[FloatArray, FloatArray]:
    """Per vertex: largest pole modulus [rad/s] and largest real part [1/s] of the linearized
    robot loop (``y_r -> q``, true plant + nominal computed torque) at ``q = 0``.

    The Jacobians are computed once per distinct payload mass; a vertex's friction enters
    ``A22`` as ``-M_i^-1 (F_i - F_ref)``.
    """
    n = robot.n
    nominal = robot.plant(box)
    mass_idx = box.mass_index
    masses = params[:, mass_idx] if mass_idx is not None else np.zeros(len(params))
    q0 = np.zeros(n)
    modulus = np.empty(len(params))
    real = np.empty(len(params))
    fr_all = vertex_frictions(robot, box, params)
    for m in np.unique(masses):
        idx = np.flatnonzero(masses == m)
        ref = robot.plant(box, params[idx[0]])
        A, _ = closed_loop_jacobians(ref, nominal.model, nominal.friction, gains, q0)
        Minv = np.array(pin.computeMinverse(ref.model, ref.model.createData(), q0))
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        Ab = np.repeat(A[None], len(idx), axis=0)
        Ab[:, n:, n:] -= Minv[None] * (fr_all[idx] - ref.friction[None, :])[:, None, :]
        poles = np.linalg.eigvals(Ab)
        modulus[idx] = np.abs(poles).max(axis=1)
        real[idx] = poles.real.max(axis=1)
    return modulus, real


def _plan(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    controllers: Mapping[str, AnyK],
    gains: TrackingGains | None,
    sim: SimulationSettings,
) -> _Plan:
    P, x0 = _validate(robot, box, params, sim)
    comps = compensators(robot.n, controllers)
    g = TrackingGains.coerce(gains, robot.n)
    P_run = np.vstack([box.nominal[None, :], P])  # row 0: the nominal vector
    modulus, real = _robot_loop_poles(robot, box, P_run, g)
    omega = float(modulus.max())
    ref = sim.reference
    if ref is None or hasattr(ref, "omega"):
        omega = max(omega, abs(float(getattr(ref, "omega", 1.0))))
    rho = max(
        float(np.abs(np.linalg.eigvals(linear_part(c, g.lambda0, g.lambda1)[0])).max())
        for c in comps
    )
    return _Plan(
        robot,
        box,
        tuple(c.structure for c in comps),
        comps,
        g,
        P,
        x0,
        P_run,
        modulus,
        real,
        omega,
        rho,
    )


def estimate_memory(vertices: int, samples: int, n: int, families: int, signals: int) -> int:
    """Bytes of the result arrays: ``families x signals x V x T x n`` float64, twice (a chunk is
    copied once when its rows are put back in order), plus the row padding."""
    rows = vertices + ROW_BLOCK
    return 2 * 8 * families * signals * rows * samples * n


def _check_memory(
    plan: _Plan, sim: SimulationSettings, par: ParallelSettings, streaming: bool
) -> None:
    """Refuse, before anything is allocated, results above ``sim.memory_limit``."""
    rows = plan.P_run.shape[0]
    if streaming:
        rows = min(rows, par.chunk_size or STREAM_CHUNK)
    T = max(1, math.ceil(sim.horizon / sim.output_dt - 1e-9)) + 1
    need = estimate_memory(rows, T, plan.robot.n, len(plan.comps), len(sim.store))
    if need > sim.memory_limit:
        per = need / max(1, rows)
        raise SimulationError(
            f"the simulation would hold about {need / 2**30:.3g} GiB of trajectories in memory "
            f"({rows} vertices x {len(plan.comps)} families x {T} samples, "
            f"{per / 2**10:.0f} KiB per vertex), above the limit of "
            f"{sim.memory_limit / 2**30:.3g} GiB. Stream the results to disk (chunked), store "
            "fewer signals, or raise memory_limit (--memory-limit)."
        )


def _schedule(plan: _Plan, sim: SimulationSettings, dt: float | None, span: float | None = None):
    integ = sim.integrator
    max_dt = integ.max_dt
    if integ.method == "rk4" and integ.dt is None:
        max_dt = min(max_dt, 0.5 * _RK4_STABILITY / max(plan.rho, 1e-12))
    dt_max = dt if dt is not None else min(max_dt, integ.step_factor / max(plan.omega, 1e-12))
    levels = 0
    if integ.method == "etdab":
        levels = startup_level_count(dt_max, plan.rho, integ)
        if integ.startup_levels is None and integ.settle_time > 0:
            levels = max(levels, 2)
    horizon = sim.horizon
    if span is not None and span < horizon:  # the step check's shorter run, same step grid
        n_out = max(1, math.ceil(horizon / sim.output_dt - 1e-9))
        out_dt = horizon / n_out
        horizon = max(1, math.ceil(span / out_dt - 1e-9)) * out_dt
        return build_schedule(horizon, out_dt, dt_max, levels, integ, sim.reference, plan.robot.n)
    return build_schedule(
        horizon, sim.output_dt, dt_max, levels, integ, sim.reference, plan.robot.n
    )


def _spec(plan: _Plan, par: ParallelSettings) -> BatchSpec:
    return BatchSpec(
        robot=dataclasses.replace(plan.robot, visual_model=None),  # what workers need
        box=plan.box,
        comps=plan.comps,
        gains=plan.gains,
        num_threads=par.threads_per_task(),
        fingerprint=fingerprint(plan.robot),
    )


def _run_chunk(
    spec: BatchSpec,
    sched: Schedule,
    params: FloatArray,
    x0: FloatArray,
    sim: SimulationSettings,
    blas_threads: int | None,
    pad: bool = True,
    progress: bool = False,
) -> ChunkOutput:
    """Integrate one chunk of vertices for every family (top level: executors pickle it).

    The reference is already sampled into ``sched``: ``sim`` may travel without it.
    """
    with limit_blas_threads(blas_threads):
        batch = ClosedLoopBatch(spec, params, pad=pad)
        bar = None
        if progress:
            total = sum(lv.end - lv.start for lv in sched.levels)
            names = "+".join(c.structure for c in spec.comps)
            bar = tqdm(total=total, desc=f"simulate {names}", unit="step", leave=False)
        try:
            return integrate(
                batch,
                sched,
                x0,
                store=sim.store,
                divergence_bound=sim.divergence_bound,
                tick=None if bar is None else bar.update,
            )
        finally:
            if bar is not None:
                bar.close()


def _pilot_vertices(plan: _Plan) -> list[int]:
    """Vertices for the step check: fastest and least damped robot loop, two extreme corners."""
    box, P = plan.box, plan.P_run
    width = np.where(box.high > box.low, box.high - box.low, 1.0)
    dev = ((P - box.nominal) / width).sum(axis=1)
    cand = [
        int(np.argmax(plan.modulus)),
        int(np.argmax(plan.real)),
        int(np.argmin(dev)),
        int(np.argmax(dev)),
    ]
    return sorted(set(cand))


def step_difference(coarse: ChunkOutput, fine: ChunkOutput) -> float:
    """Largest ``|q_coarse - q_fine|`` [rad or m] over families, vertices, time and joints.

    Vertices that diverged in both runs are left out; a vertex that diverged in only one of
    them makes the difference infinite (the coarse step is not trustworthy there). When every
    vertex diverged in both runs there is nothing a finer step would change: 0 (the divergence
    is reported by the run itself).
    """
    worst = -math.inf
    for qc, qf, dc, df in zip(
        (s["q"] for s in coarse.signals),
        (s["q"] for s in fine.signals),
        coarse.diverged_at,
        fine.diverged_at,
        strict=True,
    ):
        one = np.isfinite(dc) ^ np.isfinite(df)
        if one.any():
            return math.inf
        keep = ~(np.isfinite(dc) & np.isfinite(df))
        if keep.any():
            worst = max(worst, float(np.max(np.abs(qc[keep] - qf[keep]))))
    return worst if worst > -math.inf else 0.0


def _check_span(plan: _Plan, sim: SimulationSettings, sched: Schedule) -> Schedule:
    """The step check's shorter run on the step grid of ``sched``."""
    integ = sim.integrator
    span = sim.horizon if integ.step_check_horizon is None else integ.step_check_horizon
    return _schedule(plan, sim, sched.dt, span)


def _checked_schedule(
    plan: _Plan,
    sim: SimulationSettings,
    spec: BatchSpec,
    par: ParallelSettings,
    coarse: ChunkOutput | None = None,
) -> tuple[Schedule, float, float]:
    """The schedule after the step check, its error estimate [rad or m] and the check's time.

    ``coarse``: the pilot vertices' run on the unhalved step grid when it is known already (the
    main run's rows, see :func:`_pilot_rows`); otherwise it is run here first.
    """
    integ = sim.integrator
    sched = _schedule(plan, sim, integ.dt)
    tolerance = integ.step_tolerance
    if tolerance is None or not _step_checked(sim):
        return sched, math.nan, 0.0
    t0 = time.perf_counter()
    pilot = plan.P_run[_pilot_vertices(plan)]
    check = _check_span(plan, sim, sched)
    if coarse is None:
        coarse = _run_chunk(spec, check, pilot, plan.x0, sim, par.blas_threads, pad=False)
    estimate = math.inf
    for k in range(integ.max_halvings + 1):
        finer = check.halved(sim.reference, plan.robot.n)
        fine = _run_chunk(spec, finer, pilot, plan.x0, sim, par.blas_threads, pad=False)
        estimate = step_difference(coarse, fine)
        if estimate <= tolerance or k == integ.max_halvings:
            break
        sched, check, coarse = sched.halved(sim.reference, plan.robot.n), finer, fine
    return sched, estimate, time.perf_counter() - t0


def _step_checked(sim: SimulationSettings) -> bool:
    """Whether the automatic step is verified (``etdab`` without a given ``dt``)."""
    integ = sim.integrator
    return integ.dt is None and integ.method == "etdab" and integ.step_tolerance is not None


def _pilot_rows(plan: _Plan, got: _Collected, check: Schedule) -> ChunkOutput:
    """The pilot vertices' samples of the step check's span, taken from the main run ``got``.

    The main run used the step grid of the check's coarse run, so these are that run's
    samples (up to the last bits: other row positions); a divergence after the span is none.
    """
    rows = np.array(_pilot_vertices(plan))
    T = check.n_out
    horizon = (T - 1) * check.output_dt
    ends = np.cumsum([o.diverged_at[0].size for o in got.outs])
    chunk = np.searchsorted(ends, rows, side="right")  # the chunk of each row (row order)
    local = rows - np.concatenate([[0], ends[:-1]])[chunk]
    signals, diverged = [], []
    for f in range(len(plan.names)):
        q = np.stack(
            [got.outs[c].signals[f]["q"][i, :T] for c, i in zip(chunk, local, strict=True)]
        )
        d = np.array([got.outs[c].diverged_at[f][i] for c, i in zip(chunk, local, strict=True)])
        diverged.append(np.where(d <= horizon + 1e-9 * check.output_dt, d, np.nan))
        signals.append({"q": q})
    return ChunkOutput(tuple(signals), tuple(diverged), 0.0, 0.0, 0)


def _slices(V: int, par: ParallelSettings, executor: Any, streaming: bool) -> list[slice]:
    """Chunks of the ``V`` rows: ``chunk_size``; :data:`STREAM_CHUNK` rows when streamed;
    else one per worker, or one in this process."""
    if par.chunk_size is not None:
        return chunk_slices(V, par.chunk_size)
    if streaming:  # the chunks are what is held in memory at a time
        return chunk_slices(V, STREAM_CHUNK)
    if executor is not None:
        return chunk_slices(V, None, worker_count(executor))
    return chunk_slices(V, None)


@dataclass
class _Collected:
    """What the chunks gave: their outputs (unless streamed), the nominal rows, time sums."""

    outs: list[ChunkOutput]
    nominal: dict[str, FloatArray]
    integrate_s: float = 0.0
    pinocchio_s: float = 0.0
    evaluations: int = 0
    #: per family, ``{row of plan.P_run: divergence time}`` of the rows that diverged
    diverged: list[dict[int, float]] = dataclasses.field(default_factory=list)

    def take(self, plan: _Plan, out: ChunkOutput, first: bool, start: int = 0) -> None:
        if first:  # row 0 is the nominal vector
            for nm, sig in zip(plan.names, out.signals, strict=True):
                self.nominal[nm] = sig["q"][0]
        if not self.diverged:
            self.diverged = [{} for _ in plan.names]
        for f, d in enumerate(out.diverged_at):
            for i in np.flatnonzero(np.isfinite(d)):
                self.diverged[f][start + int(i)] = float(d[i])
        self.integrate_s += out.integrate_s
        self.pinocchio_s += out.pinocchio_s
        self.evaluations = out.evaluations  # the same in every chunk


#: in this process, at least this many vertex-families (vertices times families) are split
#: between forked children, one per core (see :func:`_run`)
FORK_MIN_ROWS = 1000
#: at most this many children share such a run (the machine's cores, at most this)
FORK_MAX_WORKERS = 2


def _fork_workers(plan: _Plan, par: ParallelSettings) -> int:
    """How many processes share an in-process run (1: no split).

    Only the default in-process run splits (no executor, scheduler, chunk size or thread
    count chosen) and only when it is large: the per-step numpy work holds one core whatever
    Pinocchio's threads do. A streamed run's chunks go to the children in turn, one child per
    core at a time.
    """
    if par.executor is not None or par.scheduler is not None:
        return 1
    if par.chunk_size is not None or par.num_threads is not None or not hasattr(os, "fork"):
        return 1
    if plan.P_run.shape[0] * len(plan.names) < FORK_MIN_ROWS:
        return 1
    return max(1, min(FORK_MAX_WORKERS, os.cpu_count() or 1, plan.P_run.shape[0]))


def _run(
    plan: _Plan,
    sched: Schedule,
    spec: BatchSpec,
    sim: SimulationSettings,
    par: ParallelSettings,
    sink: ChunkSink | None,
) -> _Collected:
    """Every chunk of ``plan.P_run``, in this process or on the executor, in row order.

    A large default run (:func:`_fork_workers`) goes to forked children, one per core and one
    OpenMP thread each (a forked child must: GNU libgomp is not fork-safe, and the cores are
    taken anyway); chunks do not change a vertex's trajectory, so the results are those of the
    one-chunk run.
    """
    workers = _fork_workers(plan, par)
    if workers > 1:
        par = dataclasses.replace(par, executor=ForkExecutor(workers))
        spec = dataclasses.replace(spec, num_threads=1)
    got = _Collected([], {})
    V = plan.P_run.shape[0]
    with open_executor(par) as executor:
        slices = _slices(V, par, executor, sink is not None)
        single = executor is None and len(slices) == 1
        window = None  # every chunk submitted at once, unless results are streamed
        if executor is not None and (sink is not None or workers > 1):
            # a streamed chunk is held until it is written; a forked child per chunk out
            window = workers if workers > 1 else 2 * worker_count(executor)
        shipped = dataclasses.replace(sim, reference=None)  # sampled into sched already
        tasks = [
            (
                spec,
                sched,
                plan.P_run[s],
                plan.x0,
                shipped,
                par.blas_threads,
                True,
                sim.progress and single,
            )
            for s in slices
        ]
        bar = None
        if sim.progress and not single:
            bar = tqdm(total=len(slices), desc="simulate", unit="chunk", leave=False)

        def take(i: int, out: ChunkOutput) -> None:
            got.take(plan, out, i == 0, slices[i].start)
            if sink is not None:
                _send(sink, plan, slices[i], out, got.nominal)
            else:
                got.outs.append(out)
            if bar is not None:
                bar.update()

        try:
            run_chunks(executor, _run_chunk, tasks, on_result=take, window=window)
        finally:
            if bar is not None:
                bar.close()
    return got


def _spurious_divergence(
    plan: _Plan,
    sched: Schedule,
    spec: BatchSpec,
    sim: SimulationSettings,
    par: ParallelSettings,
    got: _Collected,
) -> list[int]:
    """Rows of ``plan.P_run`` whose divergence the halved step does not reproduce.

    A vertex that diverges physically diverges at about the same time with half the step; one
    that diverges because the step is outside the method's stability region (explicit Adams
    methods of high order, stiff mismatch terms) does not, or much later. Each diverged row is
    re-run with every step halved; a row that diverged in one run only, or at times more than
    10 % (plus one output interval) apart, is numerical.
    """
    rows = sorted(set().union(*got.diverged)) if got.diverged else []
    if not rows:
        return []
    finer = sched.halved(sim.reference, plan.robot.n)
    shipped = dataclasses.replace(sim, reference=None)
    fine = _run_chunk(spec, finer, plan.P_run[rows], plan.x0, shipped, par.blas_threads, False)
    bad = set()
    for f, d_fine in enumerate(fine.diverged_at):
        for j, r in enumerate(rows):
            tc, tf = got.diverged[f].get(r, math.nan), float(d_fine[j])
            if math.isfinite(tc) != math.isfinite(tf):
                bad.add(r)
            elif math.isfinite(tc) and abs(tc - tf) > 0.1 * max(tc, tf) + sched.output_dt:
                bad.add(r)
    return sorted(bad)


def _run_confirmed(
    plan: _Plan,
    sched: Schedule,
    spec: BatchSpec,
    sim: SimulationSettings,
    par: ParallelSettings,
    sink: ChunkSink | None,
) -> tuple[_Collected, Schedule]:
    """:func:`_run`, then every divergence confirmed with the halved step (see
    :func:`_spurious_divergence`); a numerical one halves every step and runs again."""
    got = _run(plan, sched, spec, sim, par, sink)
    most = sim.integrator.max_halvings
    for halvings in range(most + 1):
        spurious = _spurious_divergence(plan, sched, spec, sim, par, got)
        if not spurious:
            return got, sched
        if sink is not None or halvings == most:  # streamed already, or no halving left
            break
        sched = sched.halved(sim.reference, plan.robot.n)
        got = _run(plan, sched, spec, sim, par, sink)
    raise SimulationError(
        f"{len(spurious)} vertices diverged with the step {sched.dt:.3g} s but not with half of "
        f"it (the {sched.method} method of order {sched.order} is numerically unstable there, "
        "not the closed loop); pass a smaller dt (--dt) or a lower order."
    )


def _checked_run(
    plan: _Plan,
    sim: SimulationSettings,
    spec: BatchSpec,
    par: ParallelSettings,
    sink: ChunkSink | None,
) -> tuple[_Collected, Schedule, float, float]:
    """The step check and the confirmed run: results, schedule, error estimate, check time.

    When the results are kept, the main run goes first and serves as the check's coarse run
    (only the halved one is extra); should the check halve the step, or the run show a
    numerical divergence, the check runs on its own and the run is repeated from its step (as
    when streaming, where a run cannot be repeated: there the check always goes first).
    """
    if sink is not None or not _step_checked(sim):
        sched, estimate, t_check = _checked_schedule(plan, sim, spec, par)
        got, sched = _run_confirmed(plan, sched, spec, sim, par, sink)
        return got, sched, estimate, t_check
    first = _schedule(plan, sim, None)
    got = _run(plan, first, spec, sim, par, sink)
    if not _spurious_divergence(plan, first, spec, sim, par, got):
        coarse = _pilot_rows(plan, got, _check_span(plan, sim, first))
        sched, estimate, t_check = _checked_schedule(plan, sim, spec, par, coarse)
        if sched.dt == first.dt:  # the check kept the step: this run is the result
            return got, first, estimate, t_check
    else:  # a numerical divergence: the check first, on its own, then the confirmed run
        sched, estimate, t_check = _checked_schedule(plan, sim, spec, par)
    got, ran = _run_confirmed(plan, sched, spec, sim, par, sink)
    return got, ran, estimate, t_check


def _send(
    sink: ChunkSink, plan: _Plan, rows: slice, out: ChunkOutput, nominal: dict[str, FloatArray]
) -> None:
    """Give one chunk to the sink, without the nominal row 0 (``params`` row = row - 1)."""
    skip = 1 if rows.start == 0 else 0
    if rows.stop - rows.start <= skip:
        return
    signals = {
        nm: {k: a[skip:] for k, a in sig.items()}
        for nm, sig in zip(plan.names, out.signals, strict=True)
    }
    div = {nm: d[skip:] for nm, d in zip(plan.names, out.diverged_at, strict=True)}
    sink(slice(rows.start + skip - 1, rows.stop - 1), signals, div, nominal)


def payload_masses(robot: Robot, box: UncertaintyBox, params: FloatArray) -> FloatArray:
    """``(V,)`` payload mass [kg] of each parameter vector (the robot's own if not uncertain)."""
    P = np.atleast_2d(np.asarray(params, dtype=float))
    if box.mass_index is not None:
        out: FloatArray = P[:, box.mass_index].copy()
        return out
    return np.full(P.shape[0], robot.payload.mass_nominal if robot.payload else math.nan)


def _concat(got: _Collected, f: int, key: str, shape: tuple[int, int, int]) -> FloatArray:
    """Family ``f``'s ``key`` over the chunks, without the nominal row 0 (empty if not kept)."""
    V, T, n = shape
    if not got.outs:
        return np.empty((0, T, n))
    if key not in got.outs[0].signals[f]:
        return np.empty((V, 0, n))
    if len(got.outs) == 1:
        return got.outs[0].signals[f][key][1:]
    return np.concatenate([o.signals[f][key] for o in got.outs])[1:]


def _assemble(
    plan: _Plan,
    sched: Schedule,
    got: _Collected,
    timings: dict[str, float],
    step_estimate: float,
    reference: Reference | None,
) -> FamilyResults:
    """One :class:`SimulationResult` per family (rows of ``params`` only)."""
    robot, box, P = plan.robot, plan.box, plan.P
    V = P.shape[0]
    payload_mass = payload_masses(robot, box, P)
    r = sample_reference(reference, robot.n, sched.t_out)
    results = {}
    T, n = sched.n_out, robot.n
    for f, name in enumerate(plan.names):
        sig = {k: _concat(got, f, k, (V, T, n)) for k in ("q", "qd", "y_r")}
        div = np.concatenate([o.diverged_at[f] for o in got.outs])[1:] if got.outs else np.empty(0)
        results[name] = SimulationResult(
            t=sched.t_out,
            q=sig["q"],
            qd=sig["qd"],
            y_r=sig["y_r"],
            r=r,
            params=P.copy(),
            param_names=box.names,
            payload_mass=payload_mass,
            diverged=np.isfinite(div),
            diverged_at=div,
            structure=plan.comps[f].structure,
            method=sched.method,  # type: ignore[arg-type]
            dt=sched.dt,
            n_steps=sched.n_steps,
            n_evaluations=got.evaluations or sched.n_evaluations,
            joint_names=robot.joint_names,
            joint_types=tuple(j.type for j in robot.joints),
            urdf=str(robot.urdf_path),
            timings=timings,
            step_error_estimate=step_estimate,
            q_nominal=got.nominal.get(name),
        )
    return FamilyResults(results, timings)


def simulate_families(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    controllers: Mapping[str, AnyK],
    *,
    gains: TrackingGains | None = None,
    settings: SimulationSettings | None = None,
    parallel: ParallelSettings | None = None,
    sink: ChunkSink | None = None,
) -> FamilyResults:
    """Simulate the nonlinear closed loop of every family at every parameter vector, batched.

    The families share every Pinocchio call and one step schedule (chosen for the fastest of
    them and verified by the step check).

    Parameters
    ----------
    robot, box
        The arm and the uncertainty box that names the parameters.
    params
        ``(V, P)`` parameter vectors (e.g. ``box.grid(3)``).
    controllers
        ``{family: K}``: ``"without": None`` for computed torque alone, and per structure a
        continuous-time compensator with output ``y_r`` and input ``[r; q]`` (two-dof) or ``r``
        (prefilter). Compensators start at zero state.
    gains
        Tracking gains of ``v = lambda0 (y_r - q) - lambda1 qd`` (default
        :meth:`TrackingGains.uniform`).
    settings
        :class:`SimulationSettings` (horizon, sampling, initial state, reference, integrator).
    parallel
        :class:`~scara_robust.parallel.ParallelSettings` (executor or scheduler, chunk size).
    sink
        Stream the chunks to this callable (see :data:`ChunkSink`) instead of keeping them:
        the results then hold no trajectories (``q`` of ``V = 0`` rows) but every other field.

    Returns
    -------
    FamilyResults
        ``{family: SimulationResult}`` plus the shared timings.

    Raises
    ------
    SimulationError
        Bad sizes (initial state, parameters, compensator), bad settings, non-finite reference,
        or a memory estimate above ``settings.memory_limit``.
    DivergenceError
        Every vertex of a family diverged.
    """
    t_start = time.perf_counter()
    sim = settings or SimulationSettings()
    par = parallel or ParallelSettings()
    if not controllers:
        raise SimulationError("controllers is empty; pass at least {'without': None}.")
    plan = _plan(robot, box, params, controllers, gains, sim)
    _check_memory(plan, sim, par, sink is not None)
    spec = _spec(plan, par)
    t_setup = time.perf_counter()
    got, sched, estimate, t_check = _checked_run(plan, sim, spec, par, sink)
    timings = {
        "setup_s": t_setup - t_start,
        "step_check_s": t_check,
        "integrate_s": got.integrate_s,
        "pinocchio_s": got.pinocchio_s,
        "total_s": time.perf_counter() - t_start,
    }
    out = _assemble(plan, sched, got, timings, estimate, sim.reference)
    for name, res in out.items():
        if res.n_vertices and res.diverged.all():
            raise DivergenceError(
                f"every one of the {res.n_vertices} vertices diverged ({name}, first at "
                f"t = {np.nanmin(res.diverged_at):.4g} s); check the gains, the compensator's "
                "stability and the divergence_bound."
            )
    return out


def simulate_grid(
    robot: Robot,
    box: UncertaintyBox,
    params: ArrayLike,
    *,
    K: AnyK = None,
    structure: str | None = None,
    gains: TrackingGains | None = None,
    settings: SimulationSettings | None = None,
    parallel: ParallelSettings | None = None,
    **options: Any,
) -> SimulationResult:
    """Simulate one family (computed torque alone, or with the compensator ``K``).

    ``structure`` (``"without"``, ``"prefilter"``, ``"two-dof"``) is inferred from ``K`` when
    omitted. ``options`` are fields of :class:`SimulationSettings`,
    :class:`IntegratorSettings` or :class:`~scara_robust.parallel.ParallelSettings` given
    loosely (``horizon=5.0``, ``dt=0.01``, ``x0=...``, ``executor=pool``, ``chunk_size=3``);
    see :func:`simulate_families` for the rest.
    """
    sim, par = split_keywords(options, settings, parallel)
    name = structure or compensators(robot.n, {"?": K})[0].structure
    return simulate_families(
        robot, box, params, {name: K}, gains=gains, settings=sim, parallel=par
    )[name]
