"""Benchmark of the batched grid simulation (printed, never asserted).

Measured in the same run, for the three families of the paper's experiment (243 vertices:
without compensator, with the prefilter, with the two-dof compensator):

* ``batched``: :func:`scara_robust.simulate.simulate_grid` (wall clock);
* ``floor``: the raw cost of the same number of batched Pinocchio evaluations (one
  ``rneaInParallel`` on the nominal model plus one ``abaInParallel`` per payload mass, per
  evaluation, on the same arrays and thread count), i.e. what the integrator cannot go below;
* ``naive``: one ``scipy.integrate.solve_ivp`` per vertex with a Python right-hand side
  (:func:`scara_robust.simulate.simulate_reference`) at *matched accuracy*: the loosest ``rtol``
  of ``1e-6 .. 1e-11`` whose deviation from a tight reference (``rtol = 1e-12``) at the check
  vertices is no larger than the batched run's. It is timed vertex by vertex on
  ``--naive-vertices`` vertices and its median scaled to the family (per-vertex solves are
  independent).

The batched run and the floor are the best of two runs. The batched time includes everything
(set-up and the step check).

Then the time per vertex at 32, 243 and 3125 vertices (2, 3 and 5 grid levels).

Compensators: the simple stabilizing test compensators of
:func:`scara_robust.simulate.example_compensator` (a 500 rad/s roll-off makes them stiff), or
the H-infinity compensators of a design file with ``--design results/design.json``.

Run: ``python benchmarks/bench_simulate.py [--quick] [--design FILE] [--threads 1]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Any

import numpy as np
import pinocchio as pin

from scara_robust.cases import sr60 as paper
from scara_robust.model.ctc import TrackingGains
from scara_robust.sim import core as simulate


def _controllers(design: str | None) -> tuple[dict[str, Any], TrackingGains | None, str]:
    if design is None:
        return (
            {s: simulate.example_compensator(s, 4) for s in ("prefilter", "two-dof")},
            None,
            "example_compensator (test compensators, 500 rad/s roll-off)",
        )
    from scara_robust.io.design import load_design

    d = load_design(design)
    gains = TrackingGains(np.array(d.lambda0), np.array(d.lambda1))
    return {s: c.statespace() for s, c in d.controllers.items()}, gains, f"H-infinity from {design}"


def floor_time(robot: Any, box: Any, params: np.ndarray, n_evals: int, threads: int) -> float:
    """Seconds for ``n_evals`` batched RNEA + ABA evaluations of every vertex (no integrator)."""
    n = robot.n
    V = params.shape[0]
    m_idx = box.mass_index
    masses = params[:, m_idx]
    order = np.argsort(masses, kind="stable")
    sm = masses[order]
    nominal = robot.plant(box)
    pool_nom = pin.ModelPool(nominal.model, threads)
    groups = []
    start = 0
    for i in range(1, V + 1):
        if i == V or sm[i] != sm[start]:
            groups.append(
                (start, i, pin.ModelPool(robot.plant(box, params[order][start]).model, threads))
            )
            start = i
    rng = np.random.default_rng(0)
    q = np.asfortranarray(rng.normal(size=(n, V)))
    qd = np.asfortranarray(rng.normal(size=(n, V)))
    v = np.asfortranarray(rng.normal(size=(n, V)))
    tau = np.zeros((n, V), order="F")
    qdd = np.zeros((n, V), order="F")
    t0 = time.perf_counter()
    for _ in range(n_evals):
        pin.rneaInParallel(threads, pool_nom, q, qd, v, tau)
        for a, b, pool in groups:
            pin.abaInParallel(threads, pool, q[:, a:b], qd[:, a:b], tau[:, a:b], qdd[:, a:b])
    return time.perf_counter() - t0


def loop_floor_per_eval(robot: Any, box: Any, reps: int = 20000) -> float:
    """Seconds per single-vertex ``pin.rnea`` + ``pin.aba`` pair called from a Python loop."""
    nominal = robot.plant(box)
    plant = robot.plant(box, box.low)
    dn, dt = nominal.model.createData(), plant.model.createData()
    q, qd, v = np.full(4, 0.1), np.full(4, 0.2), np.full(4, 0.3)
    t0 = time.perf_counter()
    for _ in range(reps):
        tau = pin.rnea(nominal.model, dn, q, qd, v)
        pin.aba(plant.model, dt, q, qd, tau)
    return (time.perf_counter() - t0) / reps


def matched_naive(
    robot: Any,
    box: Any,
    params: np.ndarray,
    K: Any,
    gains: Any,
    batched: simulate.SimulationResult,
    check: list[int],
    n_naive: int,
    horizon: float,
) -> dict[str, Any]:
    """Accuracy of the batched run and the naive per-vertex solve_ivp at matched accuracy."""
    t = batched.t
    Pc = params[check]
    q_tight, _ = simulate.simulate_reference(
        robot, box, Pc, t, K=K, gains=gains, rtol=1e-12, atol=1e-14
    )
    err_batched = float(np.abs(batched.q[check] - q_tight).max())
    chosen = None
    for rtol in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
        q, _ = simulate.simulate_reference(
            robot, box, Pc, t, K=K, gains=gains, rtol=rtol, atol=rtol * 1e-2
        )
        err = float(np.abs(q - q_tight).max())
        if err <= err_batched:
            chosen = (rtol, err)
            break
    if chosen is None:
        chosen = (1e-11, err)
    rtol = chosen[0]
    idx = np.linspace(0, len(params) - 1, n_naive).round().astype(int)
    times, nfev = [], []
    for i in idx:  # timed one by one; the median resists the load of a shared machine
        t0 = time.perf_counter()
        _, nf = simulate.simulate_reference(
            robot, box, params[i : i + 1], t, K=K, gains=gains, rtol=rtol, atol=rtol * 1e-2
        )
        times.append(time.perf_counter() - t0)
        nfev.append(int(nf[0]))
    per_vertex = float(np.median(times))
    return {
        "err_batched": err_batched,
        "naive_rtol": rtol,
        "err_naive": chosen[1],
        "naive_s_per_vertex": per_vertex,
        "naive_nfev_mean": float(np.mean(nfev)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", help="design.json whose H-infinity compensators to use")
    ap.add_argument("--threads", type=int, default=1, help="Pinocchio threads (default 1)")
    ap.add_argument("--naive-vertices", type=int, default=4)
    ap.add_argument("--quick", action="store_true", help="short horizon, skip 3125 vertices")
    args = ap.parse_args()

    robot, box = paper.sr60_robot(), paper.table1_box()
    controllers, gains, source = _controllers(args.design)
    horizon = 5.0 if args.quick else paper.SIM_HORIZON_S
    print(
        f"scara-robust simulate benchmark  ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}, threads {args.threads})"
    )
    print(
        f"compensators: {source}; horizon {horizon} s; loop floor "
        f"{loop_floor_per_eval(robot, box) * 1e6:.2f} us per rnea+aba pair from Python\n"
    )

    P = box.grid(3)
    check = [0, 242]  # two opposite corners (the nominal vertex is trivial for the batched run)
    families: list[tuple[str, Any]] = [("without", None), *controllers.items()]
    rows = []
    for name, K in families:
        walls = []
        for _ in range(2):  # best of two: the machine may be shared
            t0 = time.perf_counter()
            res = simulate.simulate_grid(
                robot, box, P, K=K, gains=gains, horizon=horizon, num_threads=args.threads
            )
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        floor = min(floor_time(robot, box, P, res.n_evaluations, args.threads) for _ in range(2))
        nv = matched_naive(robot, box, P, K, gains, res, check, args.naive_vertices, horizon)
        naive_total = nv["naive_s_per_vertex"] * len(P)
        rows.append((name, res, wall, floor, nv, naive_total))
        print(
            f"[{name}] batched {wall:.2f} s ({res.n_evaluations} evaluations/vertex, dt "
            f"{res.dt * 1e3:.3g} ms, pinocchio {res.timings['pinocchio_s']:.2f} s), floor "
            f"{floor:.2f} s, naive {naive_total:.1f} s (rtol {nv['naive_rtol']:.0e}, "
            f"{nv['naive_nfev_mean']:.0f} evaluations/vertex); max error vs rtol-1e-12 "
            f"reference: batched {nv['err_batched']:.2e}, naive {nv['err_naive']:.2e}"
        )

    print(
        "\n243 vertices   batched[s]  floor[s]  naive[s]  vs naive  vs floor  evals/vertex "
        "(naive)  error batched  error naive"
    )
    for name, res, wall, floor, nv, naive_total in rows:
        print(
            f"{name:<12} {wall:11.2f} {floor:9.2f} {naive_total:9.1f} {naive_total / wall:8.1f}x "
            f"{wall / floor:8.2f}x {res.n_evaluations:7d} ({nv['naive_nfev_mean']:7.0f}) "
            f"{nv['err_batched']:14.2e} {nv['err_naive']:12.2e}"
        )

    print("\nscaling        vertices  wall[s]  per vertex[ms]  evals/vertex")
    for levels in (2, 3) if args.quick else (2, 3, 5):
        Pl = box.grid(levels)
        for name, K in (families[0], families[-1]):
            t0 = time.perf_counter()
            res = simulate.simulate_grid(
                robot, box, Pl, K=K, gains=gains, horizon=horizon, num_threads=args.threads
            )
            wall = time.perf_counter() - t0
            print(
                f"{name:<14} {len(Pl):8d} {wall:8.2f} {wall / len(Pl) * 1e3:15.3f} "
                f"{res.n_evaluations:13d}"
            )
    if not args.quick:
        import concurrent.futures
        import multiprocessing

        Pl = box.grid(5)
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
            t0 = time.perf_counter()
            res = simulate.simulate_grid(
                robot,
                box,
                Pl,
                gains=gains,
                horizon=horizon,
                executor=pool,
                chunk_size=len(Pl) // 2 + 1,
            )
            wall = time.perf_counter() - t0
        print(
            f"{'without, 2 procs':<14} {len(Pl):8d} {wall:8.2f} {wall / len(Pl) * 1e3:15.3f} "
            f"{res.n_evaluations:13d}"
        )


if __name__ == "__main__":
    main()
