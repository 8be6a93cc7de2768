"""Benchmark of the uncertainty cover on 243 4x4 vertex systems (8 states each).

Prints, never asserts. Baselines run in the same process:

* frequency responses: python-control's ``frequency_response`` system by system vs.
  :func:`scara_robust.cover.batch_freqresp`;
* per-frequency optimum: one cvxpy/Clarabel SDP per frequency (dkpy's formulation,
  ``min tr X1 + tr X2  s.t. [X1 E^H; E X2] ⪰ 0`` for every vertex) on a subset of the fit
  frequencies vs. :func:`scara_robust.cover.optimal_scalings` on all of them; the optimal
  traces are compared too;
* the whole :func:`scara_robust.cover.fit_cover` (per-frequency optimum, rational fits,
  verification on the check grid and on 200 interior samples), with its stage timings.

The family is the real SR 60 family (``paper.sr60_robot`` + ``linearize.linearize_family``).

Run: ``/work/venv/bin/python benchmarks/bench_cover.py [--baseline-freqs 6]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from scara_robust.cases import sr60 as paper
from scara_robust.cover import core as cv


def _family() -> tuple[str, object, list, list, float]:
    from scara_robust.cases import sr60 as paper
    from scara_robust.lti import linearize

    t = time.perf_counter()
    arm = paper.sr60_robot()
    box = paper.table1_box()
    fam = linearize.linearize_family(arm, box, levels=3)
    t_lin = time.perf_counter() - t
    val = linearize.linearize_family(arm, box, params=box.sample(200, seed=0))
    return "SR 60 (robot + linearize)", fam.G0, list(fam.systems), list(val.systems), t_lin


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _cvxpy_trace(E_f: np.ndarray) -> float:
    import cvxpy as cp

    _, p, m = E_f.shape
    x1 = cp.Variable(m, nonneg=True)
    x2 = cp.Variable(p, nonneg=True)
    cons = [cp.bmat([[cp.diag(x1), E.conj().T], [E, cp.diag(x2)]]) >> 0 for E in E_f]
    prob = cp.Problem(cp.Minimize(cp.sum(x1) + cp.sum(x2)), cons)
    prob.solve(solver=cp.CLARABEL)
    return float(prob.value)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-freqs", type=int, default=6, help="frequencies for cvxpy")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    name, G0, fam, val, t_lin = _family()
    print(
        f"family: {name}, {len(fam)} vertices, {fam[0].nstates} states, "
        f"{fam[0].noutputs}x{fam[0].ninputs}; {len(val)} validation samples"
    )
    print(
        f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f} "
        "(timings are wall clock; other processes inflate them)"
    )
    print(f"linearization of {len(fam)} vertices: {t_lin:.3f} s")

    omega = np.geomspace(1e-3, 1e3, 61)

    # --- frequency responses -------------------------------------------------------------
    t_ours, R = _best(lambda: cv.batch_freqresp(fam, omega), args.repeat)

    def baseline_fr() -> np.ndarray:
        return np.stack([np.moveaxis(g.frequency_response(omega).complex, -1, 0) for g in fam])

    t_base, Rb = _best(baseline_fr, 1)
    err = float(np.max(np.abs(np.asarray(R) - Rb)))
    print(
        f"\nfreqresp 243 x 61: python-control {t_base:.3f} s, batch_freqresp {t_ours:.4f} s "
        f"-> {t_base / t_ours:.0f}x faster, max |diff| {err:.1e}"
    )

    # --- per-frequency optimum ---------------------------------------------------------------
    E = cv.relative_errors(G0, fam, omega)
    t_opt, (w1, w2) = _best(lambda: cv.optimal_scalings(E), args.repeat)
    sel = np.linspace(5, omega.size - 1, args.baseline_freqs).round().astype(int)
    t = time.perf_counter()
    ref = [_cvxpy_trace(E[:, f]) for f in sel]
    t_cvx = time.perf_counter() - t
    ours = (w1**2).sum(axis=1)[sel] + (w2**2).sum(axis=1)[sel]
    rel = np.max(np.abs(ours - np.asarray(ref)) / np.asarray(ref))
    per_cvx = t_cvx / sel.size
    per_ours = t_opt / omega.size
    print(
        f"\nper-frequency optimum (243 vertices, 4x4): cvxpy/Clarabel {per_cvx * 1e3:.0f} ms per "
        f"frequency ({sel.size} frequencies in {t_cvx:.2f} s); ours {per_ours * 1e3:.2f} ms per "
        f"frequency ({omega.size} in {t_opt:.3f} s) -> {per_cvx / per_ours:.0f}x faster; "
        f"extrapolated cvxpy for all {omega.size}: {per_cvx * omega.size:.1f} s"
    )
    print(
        f"  optimal trace, max relative difference ours vs cvxpy: {rel:.1e} "
        f"(ours is strictly feasible: >= optimum)"
    )

    # --- full fit ----------------------------------------------------------------------------
    t_fit, res = _best(lambda: cv.fit_cover(G0, fam), args.repeat)
    c0 = time.process_time()
    cv.fit_cover(G0, fam)
    cpu_fit = time.process_time() - c0
    res = cv.fit_cover(G0, fam, validation_family=val)
    print(
        f"\nfit_cover (243 vertices, order 2, no validation): {t_fit:.3f} s wall (best of "
        f"{args.repeat}), {cpu_fit:.3f} s CPU of this process"
    )
    print(
        "  with 200 validation samples, stage timings [s]: "
        + ", ".join(f"{k} {v:.3f}" for k, v in res.timings.items())
    )
    print(f"  linearization + fit: {t_lin + t_fit:.3f} s (team target < 1 s)")
    assert res.validation is not None
    print(
        f"  covered fraction {res.covered_fraction:.4f} ({res.check.n_points} points, "
        f"{res.check.omega.size} check frequencies incl. DC and {res.check.omega.max():g} rad/s), "
        f"max ratio {res.max_ratio:.4f}, DC {res.check.dc_max_ratio:.2e}, "
        f"HF {res.check.hf_max_ratio:.3f}"
    )
    print(
        f"  validation: covered {res.validation.covered_fraction:.4f}, "
        f"max ratio {res.validation.max_ratio:.4f}"
    )
    print(
        f"  conservatism (median gap to the per-frequency optimum) {res.conservatism_db:.2f} dB, "
        f"per joint {', '.join(f'{c:.2f}' for c in res.conservatism_db_per_entry)}; "
        f"median slack {res.slack_db:.2f} dB; refits {res.refits}"
    )
    print("\n|W1,kk W2,kk| ours / paper:")
    print(paper.compare_with_paper(res).to_markdown())


if __name__ == "__main__":
    main()
