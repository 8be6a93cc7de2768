"""Benchmark of the H-infinity synthesis on the paper's problem (prints, never asserts).

Times :func:`scara_robust.synthesis.synthesize` per structure (plain and D-scaled, per-joint
split and full 4x4 MIMO problem) and compares, in the same process, with python-control's
``hinfsyn`` (SLICOT ``sb10ad``) on the full 44-state MIMO augmented plant; for the baseline it
also prints whether its controller is stable and correctly normed.

Usage::

    python benchmarks/bench_synthesis.py [--repeat 3] [--blas-threads 1] [--quick]

``--blas-threads`` sets ``OPENBLAS_NUM_THREADS``/``OMP_NUM_THREADS`` before numpy is imported
(default 1: the matrices are small and, on a loaded 2-core machine, BLAS threads only contend;
pass 0 to keep the environment's setting). ``--quick`` runs the baseline on the joint-1
subproblem instead of the full plant (the full one takes 10 s or more).
"""

from __future__ import annotations

import argparse
import os
import sys
import time


def _parse() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per case (best is shown)")
    ap.add_argument("--blas-threads", type=int, default=1, help="0 keeps the environment")
    ap.add_argument("--quick", action="store_true", help="baseline on joint 1 only")
    return ap.parse_args()


def main() -> None:
    args = _parse()
    if args.blas_threads > 0:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
    import control
    import numpy as np

    from scara_robust import synthesis as sy
    from scara_robust.cases import sr60 as paper
    from scara_robust.synthesis import hinf

    print(f"python {sys.version.split()[0]}, control {control.__version__}, numpy {np.__version__}")
    print(f"BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS', 'environment default')}")
    W1, W2 = paper.paper_cover_weights()
    w = paper.paper_weights()
    G0 = w.M

    def best_of(fn, repeat: int):
        best, best_out = float("inf"), None
        for _ in range(repeat):
            t = time.perf_counter()
            out = fn()
            t = time.perf_counter() - t
            if t < best:
                best, best_out = t, out
        return best, best_out

    sy.synthesize(G0, W1, W2, w, "two-dof", dscale=False)  # warm-up (imports, caches)
    rows = []
    ours_total: dict[str, float] = {}
    for st in sy.STRUCTURES:
        for method in ("per-joint", "mimo"):
            for dscale in (False, True):
                rep = args.repeat if method == "per-joint" else 1
                t, r = best_of(
                    lambda st=st, method=method, dscale=dscale: sy.synthesize(
                        G0, W1, W2, w, st, dscale=dscale, method=method
                    ),
                    rep,
                )
                rows.append((st, method, dscale, t, r))
                if method == "per-joint" and dscale:
                    ours_total[st] = t

    print()
    print(
        f"{'structure':10s} {'method':9s} {'dscale':6s} {'time [s]':>9s} {'gamma':>10s} "
        f"{'gamma_plain':>11s} {'verified':>10s} {'order':>5s} {'d':>8s}  per-joint gamma"
    )
    for st, method, dscale, t, r in rows:
        pj = " ".join(f"{j.gamma:.4g}" for j in r.per_joint)
        print(
            f"{st:10s} {method:9s} {dscale!s:6s} {t:9.3f} {r.gamma:10.5g} {r.gamma_plain:11.5g} "
            f"{r.verified_norm:10.5g} {r.order:5d} {r.dscaling[0]:8.4g}  {pj}"
        )
        if method == "per-joint" and dscale:
            tm = r.timings
            print(
                f"{'':10s} timings: build {tm.build_s:.3f}  plain {tm.plain_s:.3f}  "
                f"D-K {tm.dscale_s:.3f}  verify {tm.verify_s:.3f}  total {tm.total_s:.3f} "
                f"(target <= 0.5 s) ; D-K gammas {', '.join(f'{g:.4g}' for g in r.dk_gammas)}"
            )

    print()
    print("baseline: python-control hinfsyn (sb10ad), same process")
    for st in sy.STRUCTURES:
        if args.quick:
            P = sy.build_augmented_plant(G0[0], W1[0], W2[0], w.M[0], w.We[0], w.Wu[0], st)
            nmeas, ncon, label = (1 if st == "prefilter" else 2), 1, "joint 1"
            t_ours, _ = best_of(lambda P=P, nmeas=nmeas: hinf.hinfsyn(P, nmeas, 1), args.repeat)
        else:
            P = sy.build_augmented_plant_mimo(G0, W1, W2, w, st)
            nmeas, ncon, label = (4 if st == "prefilter" else 8), 4, "full 4x4"
            t_ours = next(t for s, m, d, t, _ in rows if s == st and m == "per-joint" and not d)
        t0 = time.perf_counter()
        try:
            _K, CL, gam, _ = control.hinfsyn(P, nmeas, ncon)
        except Exception as exc:  # the baseline may fail; report it
            print(
                f"  {st:10s} {label}: hinfsyn failed after {time.perf_counter() - t0:.2f} s: {exc}"
            )
            continue
        t_base = time.perf_counter() - t0
        A, B, C, D = (np.asarray(M, float) for M in (CL.A, CL.B, CL.C, CL.D))
        pole = float(np.linalg.eigvals(A).real.max())
        true = hinf.hinf_norm(A, B, C, D)[0] if pole < 0 else float("inf")
        print(
            f"  {st:10s} {label}: {t_base:7.3f} s, reported gamma {gam:.5g}, closed-loop max "
            f"pole {pole:+.3g}, true norm {true:.5g}; ours (plain, per-joint) {t_ours:.3f} s "
            f"-> speed-up x{t_base / t_ours:.1f}"
        )
    print()
    for st, t in ours_total.items():
        print(f"total per structure with D-scaling ({st}): {t:.3f} s (target <= 0.5 s)")


if __name__ == "__main__":
    main()
