"""Benchmark of the simulation stage (printed, never asserted); every baseline from the same run.

The stage of ``scara-robust reproduce``: 243 vertices x 3 families (without, prefilter, two-dof
H-infinity compensators of a design file, or of a fresh SR 60 design), 20 s. Printed:

* ``stage``: :func:`scara_robust.sim.simulate_families` keeping ``q`` only as ``reproduce``
  does (``--store``), wall clock and CPU seconds (best of ``--repeat``), beside its **floor**:
  the same number of batched RNEA + ABA calls on the same columns with no integrator (best
  thread count), i.e. what the stage cannot go below. The two run back to back ``--repeat``
  times, in turns first (the machine's speed changes from one second to the next, by 10 % and
  more here: a pair sees one speed); the ratio printed is the median of the pairs' ratios,
  with their range, and the ratio of the best of each;
* ``naive``: one ``solve_ivp`` per vertex with a Python right-hand side
  (:func:`scara_robust.sim.simulate_reference`) at matched accuracy (the loosest ``rtol`` of
  ``1e-6 .. 1e-11`` whose deviation from a tight reference is no larger than the stage's), timed
  on ``--naive-vertices`` vertices per family and scaled to 243;
* accuracy: the deviation from ``solve_ivp`` at ``rtol = 1e-10`` on the worst vertices of every
  family, and the relative change of every summary metric against a run with every step
  divided by four;
* ``trajectories.npz``: the compact file against the full-rate float64 one;
* growth: 3,125 vertices (5 levels) on ``examples/compact_scara.urdf``, design and simulation
  wall clock and the memory per vertex.

Run: ``python benchmarks/bench_simulate.py [--design results/design.json] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from scara_robust.app.pipeline import run_design
from scara_robust.cases import sr60 as paper
from scara_robust.io.design import load_design
from scara_robust.io.trajectories import TrajectoryFormat, save_trajectories
from scara_robust.model.ctc import TrackingGains
from scara_robust.model.robot import Payload, load_robot
from scara_robust.model.uncertainty import load_box_file
from scara_robust.parallel import ParallelSettings
from scara_robust.sim import (
    IntegratorSettings,
    SimulationSettings,
    reference_model_response,
    simulate_families,
    simulate_reference,
    tracking_metrics,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def controllers(design: str | None) -> tuple[dict[str, Any], TrackingGains | None, str]:
    """The families' compensators: from a design file, or a fresh SR 60 design."""
    if design is not None:
        d = load_design(design)
        gains = TrackingGains(np.array(d.lambda0), np.array(d.lambda1))
        return {s: c.statespace() for s, c in d.controllers.items()}, gains, design
    res = run_design(paper.sr60_robot(), paper.table1_box())
    return {s: r.K for s, r in res.synthesis.items()}, res.gains, "fresh SR 60 design"


def floor(
    robot: Any,
    box: Any,
    params: np.ndarray,
    families: int,
    evals: int,
    threads=(1, 2),
    repeat: int = 1,
) -> float:
    """Seconds for ``evals`` batched RNEA + ABA calls on ``families`` x V columns (best of
    ``threads`` and of ``repeat`` runs), the Pinocchio work of the stage without any
    integrator."""
    V = params.shape[0] * families
    m_idx = box.mass_index
    order = np.argsort(np.tile(params[:, m_idx], families), kind="stable")
    masses = np.tile(params[:, m_idx], families)[order]
    rng = np.random.default_rng(0)
    q, qd, v = (np.asfortranarray(rng.normal(size=(robot.n, V))) for _ in range(3))
    tau, qdd = np.zeros((robot.n, V), order="F"), np.zeros((robot.n, V), order="F")
    best = np.inf
    for th in threads:
        nominal = pin.ModelPool(robot.plant(box).model, th)
        groups, start = [], 0
        for i in range(1, V + 1):
            if i == V or masses[i] != masses[start]:
                p = params[np.flatnonzero(params[:, m_idx] == masses[start])[0]]
                groups.append((start, i, pin.ModelPool(robot.plant(box, p).model, th)))
                start = i
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(evals):
                pin.rneaInParallel(th, nominal, q, qd, v, tau)
                for a, b, pool in groups:
                    pin.abaInParallel(th, pool, q[:, a:b], qd[:, a:b], tau[:, a:b], qdd[:, a:b])
            best = min(best, time.perf_counter() - t0)
    return best


def naive_matched(robot, box, P, K, gains, t, q_stage, vertices, n_naive) -> dict[str, float]:
    """solve_ivp per vertex at the loosest rtol as accurate as the stage, timed and scaled."""
    tight, _ = simulate_reference(
        robot, box, P[vertices], t, K=K, gains=gains, x0=paper.SIM_X0, rtol=1e-12, atol=1e-14
    )
    err_stage = float(np.abs(q_stage[vertices] - tight).max())
    rtol, err = 1e-11, np.nan
    for r in (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
        q, _ = simulate_reference(
            robot, box, P[vertices], t, K=K, gains=gains, x0=paper.SIM_X0, rtol=r, atol=r * 1e-2
        )
        err = float(np.abs(q - tight).max())
        if err <= err_stage:
            rtol = r
            break
    times = []
    for i in np.linspace(0, len(P) - 1, n_naive).round().astype(int):
        t0 = time.perf_counter()
        simulate_reference(
            robot,
            box,
            P[i : i + 1],
            t,
            K=K,
            gains=gains,
            x0=paper.SIM_X0,
            rtol=rtol,
            atol=rtol * 1e-2,
        )
        times.append(time.perf_counter() - t0)
    return {
        "rtol": rtol,
        "err_naive": err,
        "err_stage": err_stage,
        "total": float(np.median(times)) * len(P),
    }


def stage(
    robot, box, P, Ks, gains, repeat, integrator=None, store=("q",), threads=None
) -> tuple[Any, float, float]:
    """Best wall clock and CPU seconds of ``repeat`` runs; ``store=("q",)`` as ``reproduce``."""
    settings = SimulationSettings(
        x0=tuple(paper.SIM_X0), integrator=integrator or IntegratorSettings(), store=store
    )
    best, cpu, res = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        res = simulate_families(
            robot,
            box,
            P,
            Ks,
            gains=gains,
            settings=settings,
            parallel=ParallelSettings(num_threads=threads),
        )
        best = min(best, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return res, best, cpu


def report_stage(args, robot, box, P, Ks, gains) -> Any:
    # the stage and its floor back to back, in turns first: a pair sees one speed of the
    # machine (its phases come and go within seconds here)
    th = (1, 2) if args.threads is None else (args.threads,)
    wall, cpu, fl, res, ratios, unchecked = np.inf, np.inf, np.inf, None, [], []
    evals = None
    for k in range(args.repeat):
        f_first = np.inf
        if k % 2 and evals is not None:
            f_first = floor(robot, box, P, len(Ks), evals, th, 1)
        res, w, c = stage(
            robot, box, P, Ks, gains, 1, store=tuple(args.store), threads=args.threads
        )
        evals = next(iter(res.values())).n_evaluations
        f = f_first if np.isfinite(f_first) else floor(robot, box, P, len(Ks), evals, th, 1)
        wall, cpu, fl = min(wall, w), min(cpu, c), min(fl, f)
        ratios.append(w / f)
        unchecked.append((w - next(iter(res.values())).timings["step_check_s"]) / f)
    first = next(iter(res.values()))
    print(
        f"stage  {len(P)} vertices x {len(Ks)} families, {first.n_evaluations} evaluations/vertex "
        f"(main step {first.dt * 1e3:.3g} ms, step-check estimate {first.step_error_estimate:.2e})"
    )
    print(
        f"  wall {wall:.2f} s (CPU {cpu:.2f} s, signals {'+'.join(args.store)})   Pinocchio floor "
        f"{fl:.2f} s   ratio to floor {np.median(ratios):.2f}x (median of {len(ratios)} pairs, "
        f"{min(ratios):.2f}-{max(ratios):.2f}; best over best {wall / fl:.2f}x)   "
        f"(target <= 1.5 s, <= 1.3x floor)"
    )
    print(
        f"  of which the step check {first.timings['step_check_s']:.2f} s (its pilot run; "
        f"without it {np.median(unchecked):.2f}x the floor), Pinocchio inside the stage "
        f"{first.timings['pinocchio_s']:.2f} s (the last run)"
    )
    if args.no_naive:
        return res
    _, ym = reference_model_response(first.t, robot.n)
    for name, r in res.items():
        worst = sorted({m.worst_vertex for m in tracking_metrics(r, ym).per_joint})
        nv = naive_matched(robot, box, P, Ks[name], gains, r.t, r.q, worst, args.naive_vertices)
        # the stage's share for this family: its columns of the batch
        share = wall / len(Ks)
        print(
            f"  {name:<10} naive solve_ivp {nv['total']:7.1f} s (rtol {nv['rtol']:.0e})  "
            f"speed-up {nv['total'] / share:6.1f}x (target >= 30x)  worst vertices {worst}: "
            f"max |q - solve_ivp| {nv['err_stage']:.2e} (target <= 1e-6)"
        )
    return res


def report_metrics(robot, box, P, Ks, gains, res) -> None:
    fine_int = IntegratorSettings(dt=next(iter(res.values())).dt / 4, step_tolerance=None)
    fine, _, _ = stage(robot, box, P, Ks, gains, 1, fine_int)
    _, ym = reference_model_response(fine["without"].t, robot.n)
    worst = 0.0
    for name in res:
        a, b = tracking_metrics(res[name], ym), tracking_metrics(fine[name], ym)
        for ja, jb in zip(a.per_joint, b.per_joint, strict=True):
            for key in ("worst_rms_error", "max_spread", "final_offset", "worst_rms_to_nominal"):
                x, y = getattr(ja, key), getattr(jb, key)
                worst = max(worst, abs(x - y) / max(abs(y), 1e-300))
    print(f"summary metrics vs every step / 4: largest relative change {worst:.2e} (target < 1e-6)")


def report_file(res) -> None:
    fams = dict(res)
    r, ym = reference_model_response(fams["without"].t, 4)
    sizes = {}
    for label, fmt in (
        ("compact", TrajectoryFormat()),
        ("full rate", TrajectoryFormat.full_rate()),
    ):
        path = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_traj_{os.getpid()}.npz"
        t0 = time.perf_counter()
        save_trajectories(
            path,
            without=fams["without"],
            with_={k: v for k, v in fams.items() if k != "without"},
            r=r,
            y_model=ym,
            fmt=fmt,
        )
        sizes[label] = (path.stat().st_size / 1e6, time.perf_counter() - t0)
        path.unlink()
    (c, tc), (f, tf) = sizes["compact"], sizes["full rate"]
    print(
        f"trajectories.npz  compact {c:.1f} MB ({tc:.2f} s)  full-rate float64 {f:.1f} MB "
        f"({tf:.2f} s)  (target <= 12 MB)"
    )


def report_growth(levels: int) -> None:
    payload = Payload.from_dict(json.loads((EXAMPLES / "compact_payload.json").read_text()))
    robot = load_robot(EXAMPLES / "compact_scara.urdf", payload=payload, load_visuals=False)
    box = load_box_file(EXAMPLES / "compact_box.toml", robot.joint_names)
    t0 = time.perf_counter()
    design = run_design(robot, box, levels=levels)
    t_design = time.perf_counter() - t0
    P = box.grid(levels)
    Ks = {"without": None, **{s: r.K for s, r in design.synthesis.items()}}
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    simulate_families(robot, box, P, Ks, gains=design.gains)
    t_sim = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(
        f"growth  {len(P)} vertices (compact_scara, {levels} levels): design {t_design:.1f} s + "
        f"simulate {t_sim:.1f} s = {t_design + t_sim:.1f} s (target <= 60 s); peak RSS growth "
        f"{(rss - rss0) / 1024:.0f} MB = {(rss - rss0) / len(P):.0f} KiB per vertex"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", help="design.json whose H-infinity compensators to use")
    ap.add_argument("--naive-vertices", type=int, default=3)
    ap.add_argument(
        "--repeat", type=int, default=5, help="stage and floor pairs (best and median ratio)"
    )
    ap.add_argument("--quick", action="store_true", help="skip the metric check and growth")
    ap.add_argument("--no-naive", action="store_true", help="skip the solve_ivp baselines")
    ap.add_argument(
        "--threads", type=int, help="Pinocchio threads of the stage and the floor (default: chosen)"
    )
    ap.add_argument(
        "--store",
        nargs="+",
        default=["q"],
        choices=["q", "qd", "y_r"],
        help="signals kept (reproduce keeps q only)",
    )
    args = ap.parse_args()
    print(
        f"scara-robust simulation benchmark ({os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f})"
    )
    robot, box = paper.sr60_robot(), paper.table1_box()
    Kc, gains, source = controllers(args.design)
    print(f"compensators: {source}")
    P = box.grid(3)
    Ks = {"without": None, **Kc}
    res = report_stage(args, robot, box, P, Ks, gains)
    report_file(res)
    if not args.quick:
        report_metrics(robot, box, P, Ks, gains, res)
        report_growth(5)


if __name__ == "__main__":
    main()
